"""Deterministic attitude determination (ADS report ch. 10, S5.1–S5.2).

:func:`optimal_two_observation` is Markley's optimal two-observation quaternion estimator
(eq. 10.21–10.24): the attitude ``A(q)`` that maps the reference vectors ``r`` (ECI) into
the body vectors ``b`` (SCB), minimising Wahba's loss with weights ``a1``, ``a2``. SVD,
Davenport's q-method and TRIAD are kept alongside as references.

:class:`DeterministicEstimator` is what runs on board: it holds the last attitude through
collinear observations or missing data (S5.2, flagged), and avoids the breakdown of
§10.10.2 (the body and reference frames rotated by 180°) by solving for references turned
by 180° about an axis normal to the reference pair and turning the answer back — Markley's
sequential rotation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightsw.ads.quaternion import attitude_matrix, conjugate, multiply
from flightsw.vec import cross3, norm


class DegenerateGeometry(ValueError):
    """The observations cannot fix the attitude uniquely (or the formula breaks down)."""


def _unit(v: np.ndarray) -> np.ndarray:
    return np.asarray(v, dtype=float) / norm(v)


def optimal_two_observation(
    b1: np.ndarray,
    b2: np.ndarray,
    r1: np.ndarray,
    r2: np.ndarray,
    a1: float = 0.5,
    a2: float = 0.5,
    min_angle_deg: float = 2.0,
) -> np.ndarray:
    """Markley's optimal two-observation quaternion, ``[q1, q2, q3, q4]`` (eq. 10.21–10.24).

    Raises :class:`DegenerateGeometry` when either pair is within ``min_angle_deg`` of
    collinear, or when ``1 + b_n·r_n`` vanishes (frames rotated by 180°, §10.10.2).
    """
    b1, b2, r1, r2 = (_unit(v) for v in (b1, b2, r1, r2))
    cross_b, cross_r = cross3(b1, b2), cross3(r1, r2)
    limit = math.sin(math.radians(min_angle_deg))
    if norm(cross_b) < limit or norm(cross_r) < limit:
        raise DegenerateGeometry(
            f"observations within {min_angle_deg}° of collinear "
            f"(body {math.degrees(math.asin(min(1.0, norm(cross_b)))):.2f}°, "
            f"reference {math.degrees(math.asin(min(1.0, norm(cross_r)))):.2f}°)"
        )
    b_n = cross_b / norm(cross_b)  # eq. 10.21
    r_n = cross_r / norm(cross_r)
    one_plus = 1.0 + float(b_n @ r_n)
    if one_plus < 1e-6:
        raise DegenerateGeometry("body and reference frames rotated by 180° (§10.10.2)")
    weighted_cross = a1 * cross3(b1, r1) + a2 * cross3(b2, r2)
    alpha = one_plus * (a1 * float(b1 @ r1) + a2 * float(b2 @ r2)) + float(
        cross3(b_n, r_n) @ weighted_cross
    )  # eq. 10.23
    beta = float((b_n + r_n) @ weighted_cross)  # eq. 10.24
    gamma = math.hypot(alpha, beta)
    if alpha >= 0:
        scale = 1.0 / (2.0 * math.sqrt(gamma * (gamma + alpha) * one_plus))
        vec = (gamma + alpha) * cross3(b_n, r_n) + beta * (b_n + r_n)
        q = np.concatenate([vec, [(gamma + alpha) * one_plus]]) * scale
    else:
        scale = 1.0 / (2.0 * math.sqrt(gamma * (gamma - alpha) * one_plus))
        vec = beta * cross3(b_n, r_n) + (gamma - alpha) * (b_n + r_n)
        q = np.concatenate([vec, [beta * one_plus]]) * scale
    q = q / norm(q)
    return q if q[3] >= 0 else -q


# --- references --------------------------------------------------------------------------


def quaternion_from_matrix(a: np.ndarray) -> np.ndarray:
    """The scalar-last quaternion of attitude matrix ``a`` (Shepperd's method)."""
    tr = float(np.trace(a))
    candidates = [tr, a[0, 0], a[1, 1], a[2, 2]]
    i = int(np.argmax(candidates))
    if i == 0:
        q4 = 0.5 * math.sqrt(1 + tr)
        q = np.array([(a[1, 2] - a[2, 1]), (a[2, 0] - a[0, 2]), (a[0, 1] - a[1, 0]), 0]) / (4 * q4)
        q[3] = q4
    elif i == 1:
        q1 = 0.5 * math.sqrt(1 + 2 * a[0, 0] - tr)
        q = np.array([0, a[0, 1] + a[1, 0], a[0, 2] + a[2, 0], a[1, 2] - a[2, 1]]) / (4 * q1)
        q[0] = q1
    elif i == 2:
        q2 = 0.5 * math.sqrt(1 + 2 * a[1, 1] - tr)
        q = np.array([a[0, 1] + a[1, 0], 0, a[1, 2] + a[2, 1], a[2, 0] - a[0, 2]]) / (4 * q2)
        q[1] = q2
    else:
        q3 = 0.5 * math.sqrt(1 + 2 * a[2, 2] - tr)
        q = np.array([a[0, 2] + a[2, 0], a[1, 2] + a[2, 1], 0, a[0, 1] - a[1, 0]]) / (4 * q3)
        q[2] = q3
    q = q / norm(q)
    return q if q[3] >= 0 else -q


def svd_wahba(bodies: list[np.ndarray], refs: list[np.ndarray], weights: list[float]) -> np.ndarray:
    """Wahba's problem by SVD of ``B = Σ a_i b_i r_iᵀ`` (eq. 10.7): ``A = U diag(1,1,d) Vᵀ``."""
    b: np.ndarray = sum(  # type: ignore[assignment]  # of arrays: an array
        a * np.outer(_unit(x), _unit(y)) for a, x, y in zip(weights, bodies, refs, strict=True)
    )
    u, _, vt = np.linalg.svd(b)
    d = np.linalg.det(u) * np.linalg.det(vt)
    return quaternion_from_matrix(u @ np.diag([1.0, 1.0, d]) @ vt)


def davenport_q(
    bodies: list[np.ndarray], refs: list[np.ndarray], weights: list[float]
) -> np.ndarray:
    """Davenport's q-method: the eigenvector of K for its largest eigenvalue (eq. 10.8)."""
    b: np.ndarray = sum(  # type: ignore[assignment]  # of arrays: an array
        a * np.outer(_unit(x), _unit(y)) for a, x, y in zip(weights, bodies, refs, strict=True)
    )
    s = b + b.T
    z = np.array([b[1, 2] - b[2, 1], b[2, 0] - b[0, 2], b[0, 1] - b[1, 0]])
    sigma = float(np.trace(b))
    k = np.zeros((4, 4))
    k[:3, :3] = s - sigma * np.eye(3)
    k[:3, 3] = z
    k[3, :3] = z
    k[3, 3] = sigma
    values, vectors = np.linalg.eigh(k)
    q = vectors[:, int(np.argmax(values))]
    return q if q[3] >= 0 else -q


def triad(b1: np.ndarray, b2: np.ndarray, r1: np.ndarray, r2: np.ndarray) -> np.ndarray:
    """TRIAD (eq. 10.1–10.4): exact on the first pair, the second fixes the rotation."""

    def frame(v1, v2):
        t1 = _unit(v1)
        t2 = _unit(cross3(v1, v2))
        return np.column_stack([t1, t2, cross3(t1, t2)])

    return quaternion_from_matrix(frame(b1, b2) @ frame(r1, r2).T)


# --- on board ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class DeterministicResult:
    q: np.ndarray | None
    held: bool  # the last attitude, kept because this tick could not determine one (S5.2)
    reason: str = ""


class DeterministicEstimator:
    """Deterministic attitude each tick, holding the last one when it cannot (S5.2)."""

    def __init__(self, sun_weight: float = 0.1, min_angle_deg: float = 5.0) -> None:
        if not 0 < sun_weight < 1:
            raise ValueError(f"sun_weight must be in (0, 1), got {sun_weight}")
        self.sun_weight = sun_weight
        self.min_angle_deg = min_angle_deg
        self.last: np.ndarray | None = None
        self.held_ticks = 0

    def solve(self, b_body, s_body, b_ref, s_ref) -> np.ndarray:
        """Attitude from the field (pair 1) and the Sun (pair 2); never fails on frames."""
        a1, a2 = 1.0 - self.sun_weight, self.sun_weight
        try:
            return optimal_two_observation(b_body, s_body, b_ref, s_ref, a1, a2, self.min_angle_deg)
        except DegenerateGeometry as exc:
            if "180" not in str(exc):
                raise
        # Sequential rotation: turn the references by 180° about an axis normal to r_n.
        r_n = _unit(cross3(b_ref, s_ref))
        axis = _unit(cross3(r_n, [1.0, 0.0, 0.0] if abs(r_n[0]) < 0.9 else [0.0, 1.0, 0.0]))
        flip = np.concatenate([axis, [0.0]])  # 180° about axis
        a_flip = attitude_matrix(flip)
        q_rot = optimal_two_observation(
            b_body, s_body, a_flip @ b_ref, a_flip @ s_ref, a1, a2, self.min_angle_deg
        )
        q = multiply(q_rot, flip)  # A(q) = A(q_rot) A(flip)
        q = q / norm(q)
        return q if q[3] >= 0 else -q

    def update(self, b_body, s_body, b_ref, s_ref) -> DeterministicResult:
        """One tick; any vector may be None (eclipse, blacklist, invalid measurement)."""
        missing = [
            n
            for n, v in (
                ("field", b_body),
                ("sun", s_body),
                ("field model", b_ref),
                ("sun model", s_ref),
            )
            if v is None
        ]
        if missing:
            return self._hold(f"no {', '.join(missing)}")
        try:
            q = self.solve(b_body, s_body, b_ref, s_ref)
        except DegenerateGeometry as exc:
            return self._hold(str(exc))
        self.last, self.held_ticks = q, 0
        return DeterministicResult(q, False)

    def _hold(self, reason: str) -> DeterministicResult:
        self.held_ticks += 1
        return DeterministicResult(self.last, True, reason)


class RateEstimator:
    """Body rate from successive attitudes: the rotation vector of ``q_k ⊗ q_{k−1}⁻¹``
    over Δt (not the Euler-angle differences of eq. 10.26), smoothed by an α filter."""

    def __init__(self, alpha: float = 0.2) -> None:
        self.alpha = alpha
        self.previous: np.ndarray | None = None
        self.rate: np.ndarray | None = None

    def update(self, q: np.ndarray | None, dt: float) -> np.ndarray | None:
        if q is None or dt <= 0:
            return self.rate
        if self.previous is not None:
            dq = multiply(q, conjugate(self.previous))
            if dq[3] < 0:
                dq = -dq
            angle = 2 * math.atan2(float(norm(dq[:3])), float(dq[3]))
            axis = dq[:3] / norm(dq[:3]) if angle > 1e-12 else np.zeros(3)
            # A(dq) = A(q_k) A(q_{k-1})ᵀ takes the old body frame into the new one; for a
            # body turning at ω it is I − [ωΔt×] ≈ I − 2[dq×], so dq ≈ [ωΔt/2, 1].
            measured = axis * angle / dt
            self.rate = (
                measured
                if self.rate is None
                else (self.alpha * measured + (1 - self.alpha) * self.rate)
            )
        self.previous = q
        return self.rate
