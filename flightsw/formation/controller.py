"""Formation control by differential drag (formation report ch. 4, DESIGN §5).

The angle θ between two satellites on one orbit obeys ``θ̈ = C·u`` (eq. 4.21–4.25) with
``C = 3 ω₀² R₀ / m`` and ``u = u₂ − u₁`` the difference of their drag parameters
(``F = −u |v| v``, eq. 4.4; ``u = ½ ρ C_D A``). An LQR on ``s = [θ − θ_ref, θ̇]`` with
``Q = diag((π/3)⁻², 0)`` and ``R = u_max⁻²`` (eq. 4.26–4.28) gives ``u = −K s``; measured θ
and θ̇ pass a second-order low-pass filter first.

For a ring of n satellites:

* **global**: the n−1 neighbour laws give every difference ``u_{i+1} − u_i``; with "the
  smallest of all u is u_min" the n unknowns are fixed;
* **distributed**: satellite 1 flies ``u_medium``; satellite i adds the law of its angle to
  satellite i−1 to ``u_{i−1}`` (optionally with the derivative gain times 1.25).

Every u is saturated to ``[u_min, u_max]``.

The report's step to the reference asks, at the start, for ``K₁·60° = u_max`` of
differential drag when only ``u_max − u_min`` exists: the report's own gain saturates, and
the angle overshoots by 5 % and is inside ±2 % only after about 330 days (its "2·10⁷ s" is
where the curve of its fig. 4.10 peaks). Optionally (:func:`plan_angle`) each angle follows a
planned path instead: a smooth move that asks for a share of the differential drag there is,
flown by feedforward, with the same LQR acting on the departure from the path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightsw.constants import EARTH_RADIUS_M, MU_EARTH_M3_S2

U_MIN = 7.27e-16  # kg/m: ½ ρ C_D A at 100 cm² (ρ = 1.454e-13 kg/m³, C_D = 1)
U_MAX = 1.888e-15  # kg/m: at the report's 259.8 cm²


def drag_sensitivity(radius_m: float, mass_kg: float) -> float:
    """``C = 3 ω₀² R₀ / m`` (eq. 4.25, appendix C.11)."""
    omega0_sq = MU_EARTH_M3_S2 / radius_m**3
    return 3.0 * omega0_sq * radius_m / mass_kg


def lqr_gain(c: float, q_angle: float, r: float) -> np.ndarray:
    """LQR gain of the double integrator ``θ̈ = C u`` in closed form.

    With ``Q = diag(q, 0)`` and scalar ``R = r`` the Riccati equation gives
    ``K₁ = √(q/r)`` and ``K₂ = √(2 K₁ / C)`` (damping ratio 1/√2)."""
    k1 = math.sqrt(q_angle / r)
    return np.array([k1, math.sqrt(2.0 * k1 / c)])


def lqr_gain_riccati(c: float, q_angle: float, r: float) -> np.ndarray:
    """The same gain from ``scipy.linalg.solve_continuous_are`` (a check of the closed form).

    u is scaled to order one first: with R ~ 1e30 the solver is ill-conditioned."""
    from scipy.linalg import solve_continuous_are

    scale = 1.0 / math.sqrt(r)  # u = scale · ũ
    a = np.array([[0.0, 1.0], [0.0, 0.0]])
    b = np.array([[0.0], [c * scale]])
    p = solve_continuous_are(a, b, np.diag([q_angle, 0.0]), np.array([[1.0]]))
    return (b.T @ p).ravel() * scale  # K = s · K̃ since ũ = −K̃ x and u = s ũ


@dataclass
class LowPass2:
    """Second-order low-pass filter (critically damped, cut-off ``f_c``), discretised
    exactly for a sample period; one per filtered signal."""

    cutoff_hz: float
    period_s: float
    value: float | None = None
    rate: float = 0.0

    def update(self, x: float) -> float:
        if self.value is None:
            self.value = x
            return x
        w = 2 * math.pi * self.cutoff_hz
        # ÿ = w²(x − y) − 2 w ẏ, integrated over the period in small sub-steps
        n = max(1, int(math.ceil(self.period_s * w / 0.1)))
        h = self.period_s / n
        for _ in range(n):
            acc = w * w * (x - self.value) - 2 * w * self.rate
            self.rate += acc * h
            self.value += self.rate * h
        return self.value


@dataclass(frozen=True)
class FormationConfig:
    spacing_deg: float = 45.0
    u_min: float = U_MIN
    u_max: float = U_MAX
    radius_m: float = EARTH_RADIUS_M + 600e3  # ρ = 1.454e-13 is the 600 km density
    mass_kg: float = 1.0
    derivative_factor: float = 1.0  # the report's 1.25 for the distributed algorithm
    q_angle: float = (math.pi / 3) ** -2  # eq. 4.27
    r_weight: float | None = None  # None: eq. 4.28, u_max⁻²
    cutoff_hz: float = 2e-5  # low-pass on θ and θ̇: well below the orbit frequency
    period_s: float = 600.0  # control sample period
    # planned path instead of a step: the share of the differential drag (u_max − u_min)
    # the path may ask for; the rest is left to the feedback (density error, J2)
    plan_share: float | None = None

    @property
    def c(self) -> float:
        return drag_sensitivity(self.radius_m, self.mass_kg)

    @property
    def u_medium(self) -> float:
        return 0.5 * (self.u_min + self.u_max)

    def gain(self) -> np.ndarray:
        r = self.r_weight if self.r_weight is not None else self.u_max**-2
        k = lqr_gain(self.c, self.q_angle, r)
        return np.array([k[0], k[1] * self.derivative_factor])

    def plan_acceleration(self, sats: int) -> float:
        """Peak angular acceleration a planned path may ask of one neighbour pair: its share
        of ``C (u_max − u_min)``, divided among the n−1 pairs, whose differences add up
        along the ring (global) or the chain (distributed)."""
        if self.plan_share is None:
            raise ValueError("no plan_share configured: the reference is a step")
        return self.plan_share * self.c * (self.u_max - self.u_min) / (sats - 1)


@dataclass(frozen=True)
class AnglePlan:
    """A cycloidal move of one neighbour angle from ``start`` to ``target`` beginning at
    ``t0``: the acceleration is one period of a sine, so the drag command the path asks for
    starts and ends at zero, never jumps, and peaks at the planned acceleration."""

    start: float
    target: float
    t0: float
    duration_s: float

    def at(self, t: float) -> tuple[float, float, float]:
        """Angle, rate and acceleration of the path at time t."""
        span = self.target - self.start
        if self.duration_s <= 0.0 or t >= self.t0 + self.duration_s:
            return self.target, 0.0, 0.0
        s = max(0.0, (t - self.t0) / self.duration_s)
        w = 2.0 * math.pi
        angle = self.start + span * (s - math.sin(w * s) / w)
        rate = span / self.duration_s * (1.0 - math.cos(w * s))
        accel = span * w / self.duration_s**2 * math.sin(w * s)
        return angle, rate, accel


def plan_angle(start: float, target: float, t0: float, max_accel: float) -> AnglePlan:
    """The quickest cycloidal move whose peak acceleration ``2π |Δθ| / T²`` is
    ``max_accel``: ``T = √(2π |Δθ| / a)``."""
    if max_accel <= 0.0:
        raise ValueError(f"the planned acceleration must be positive, got {max_accel}")
    duration = math.sqrt(2.0 * math.pi * abs(target - start) / max_accel)
    return AnglePlan(start, target, t0, duration)


def neighbour_law(gain: np.ndarray, angle_error: np.ndarray, angle_rate: np.ndarray) -> np.ndarray:
    """``u_{i+1} − u_i = −K [θ_i − θ_ref, θ̇_i]`` for every neighbour pair."""
    return -(gain[0] * angle_error + gain[1] * angle_rate)


def global_allocation(differences: np.ndarray, u_min: float, u_max: float) -> np.ndarray:
    """n−1 differences plus "min u = u_min": cumulative sums shifted so the smallest is
    u_min, then saturated."""
    u = np.concatenate([[0.0], np.cumsum(differences)])
    u = u - u.min() + u_min
    return np.clip(u, u_min, u_max)


def distributed_allocation(
    differences: np.ndarray, u_medium: float, u_min: float, u_max: float
) -> np.ndarray:
    """Satellite 1 at u_medium; each next one from its predecessor's (saturated) value."""
    u = np.empty(len(differences) + 1)
    u[0] = u_medium
    for i, d in enumerate(differences):
        u[i + 1] = min(u_max, max(u_min, u[i] + d))
    return u


def stacked_closed_loop(n: int, c: float, gain: np.ndarray) -> np.ndarray:
    """``A − B K_s`` of §4.6 for n satellites (n−1 neighbour angles)."""
    m = n - 1
    a = np.zeros((2 * m, 2 * m))
    a[:m, m:] = np.eye(m)
    b = np.zeros((2 * m, m))
    b[m:, :] = c * np.eye(m)
    k_s = np.hstack([gain[0] * np.eye(m), gain[1] * np.eye(m)])
    return a - b @ k_s


def stable(n: int, c: float, gain: np.ndarray) -> bool:
    """§4.6: every eigenvalue of ``A − B K_s`` has a negative real part."""
    return bool(np.all(np.linalg.eigvals(stacked_closed_loop(n, c, gain)).real < 0))
