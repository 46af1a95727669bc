"""On-board magnetometer calibration, attitude-independent (Alonso and Shuster, "TWOSTEP:
a fast robust algorithm for attitude-independent magnetometer-bias determination", 2002,
and its extension to scale and non-orthogonality, "Complete linear attitude-independent
magnetometer calibration", 2002).

The sensor reads ``B_k = (I + D) H_k + b + ε`` with ``H_k`` the true field in the sensor's
axes, ``b`` a bias (the satellite's own field, what set/reset cannot remove) and ``D``
symmetric (scale factors and non-orthogonality; the antisymmetric part is a rotation no
attitude-independent method can see). Whatever the attitude, ``|H_k|`` is the model's field
strength, so the nine parameters solve ``|(I + D)⁻¹ (B_k − b)|² = |H_model,k|²`` over an
orbit of samples. The linear centred estimate (TWOSTEP's first step) starts a few
Gauss-Newton iterations on the full problem; the solution is taken only when the fit is
well conditioned, clearly better than no calibration, and within bounds.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from flightsw.vec import SYMMETRIC_UNITS


@dataclass(frozen=True)
class MagCalSolution:
    bias_t: np.ndarray  # b, sensor axes, tesla
    d: np.ndarray  # D, symmetric 3×3
    residual_rms_t: float  # of |corrected| − |model| over the samples
    uncorrected_rms_t: float  # the same without the calibration
    samples: int

    def apply(self, b_t: np.ndarray) -> np.ndarray:
        """The corrected field of one reading (3,) or of rows (N, 3)."""
        b = np.asarray(b_t, dtype=float) - self.bias_t
        return np.linalg.solve(np.eye(3) + self.d, b.T).T


def _matrix(x: np.ndarray) -> np.ndarray:
    return np.einsum("k,kij->ij", x[3:], SYMMETRIC_UNITS)


def _residuals(x: np.ndarray, b: np.ndarray, h2: np.ndarray) -> np.ndarray:
    corrected = np.linalg.solve(np.eye(3) + _matrix(x), (b - x[:3]).T).T
    return np.einsum("ij,ij->i", corrected, corrected) - h2


def solve(
    b_t: np.ndarray,
    model_strength_t: np.ndarray,
    iterations: int = 6,
    prior: tuple[float, float, float] | None = None,
) -> tuple[np.ndarray, float]:
    """The nine parameters ``(b, D's six)`` in tesla and the condition number of the fit
    to the samples (without the prior).

    ``prior``: ``(bias σ in T, D's σ, the strength's σ in T)``: the parameters are drawn
    towards 0 with the first two (what a magnetometer is known to be before calibration),
    against the samples weighed by the third (noise and the model's own error). A short
    arc then cannot trade a bias for a scale along a direction it has hardly seen; a long
    one outweighs the prior."""
    b = np.asarray(b_t, dtype=float)
    h2 = np.asarray(model_strength_t, dtype=float) ** 2
    scale = float(np.sqrt(np.mean(h2)))
    bn, h2n = b / scale, h2 / scale**2  # work in units of the mean field
    weights = None
    if prior is not None:  # rows of 1/σ: |B|² − |H|² ≈ 2|H| δ|B|, so σ_r = 2 σ_|B| / scale
        bias_sigma, d_sigma, strength_sigma = prior
        weights = (
            scale / (2.0 * strength_sigma),
            np.array([scale / bias_sigma] * 3 + [1.0 / d_sigma] * 6),
        )
    # TWOSTEP's linear start (bias only, centred): |B|² − |H|² = 2 B·b − |b|²
    z = np.einsum("ij,ij->i", bn, bn) - h2n
    centred = bn - bn.mean(axis=0)
    bias, *_ = np.linalg.lstsq(2 * centred, z - z.mean(), rcond=None)
    x = np.concatenate([bias, np.zeros(6)])
    condition = np.inf
    for _ in range(iterations):
        r = _residuals(x, bn, h2n)
        jac = np.empty((len(bn), 9))
        for k in range(9):
            step = np.zeros(9)
            step[k] = 1e-6
            jac[:, k] = (_residuals(x + step, bn, h2n) - r) / 1e-6
        condition = float(np.linalg.cond(jac))  # of the samples alone: what they determine
        if weights is not None:  # the prior's rows below the samples'
            jac = np.vstack([jac * weights[0], np.diag(weights[1])])
            r = np.concatenate([r * weights[0], x * weights[1]])
        dx, *_ = np.linalg.lstsq(jac, -r, rcond=None)
        x = x + dx
        if float(np.max(np.abs(dx))) < 1e-10:
            break
    out = x.copy()
    out[:3] *= scale
    return out, condition


class MagnetometerCalibration:
    """Collects ``(B measured, |B| model)`` pairs and solves over the last ``window`` of
    them, from ``min_samples`` on, each time a tenth more have come (at least
    ``solve_every``); :attr:`solution` is the latest accepted one (None: none yet, the
    readings go through as they are). Early solutions from a few minutes of tumbling are
    taken as soon as they pass the checks (an uncalibrated 1 µT bias is 2-3° of the field's
    direction, more than all else the filter has), and the longer arcs replace them."""

    def __init__(
        self,
        window: int = 6000,
        solve_every: int = 100,
        min_samples: int = 400,
        max_bias_t: float = 10e-6,
        max_d: float = 0.15,
        max_condition: float = 1e4,
        min_gain: float = 0.7,
        model_floor_t: float = 150e-9,
        prior_bias_t: float = 1e-6,
        prior_d: float = 0.02,
        correlated_samples: int = 300,
    ) -> None:
        self.window, self.solve_every, self.min_samples = window, solve_every, min_samples
        self.max_bias_t, self.max_d, self.max_condition = max_bias_t, max_d, max_condition
        # a solution must cut the strength residual to this fraction of the uncalibrated
        # one: less is the model's own error (crustal and external fields) being fitted
        self.min_gain = min_gain
        self._b: deque[np.ndarray] = deque(maxlen=window)
        self._h: deque[float] = deque(maxlen=window)
        self._since = 0
        # The model's own 1σ error of the field strength: ``model_fraction`` of it (the
        # on-board IGRF's truncation, set with the configuration) and ``model_floor_t``
        # (the crustal and external fields no model on board has). A solution is looked
        # for only where the readings are clearly worse than the model.
        self.model_fraction = 0.0
        self.model_floor_t = model_floor_t
        # What the magnetometer may be before calibration, 1σ: its bias (the satellite's own
        # field at the sensor, ±1 µT) and D's elements (scale ±2 %, non-orthogonality).
        self.prior_bias_t, self.prior_d = prior_bias_t, prior_d
        # The model's error is not white: a crustal anomaly or the external field stays for
        # minutes along the track, so this many consecutive samples carry about one
        # sample's worth of news against the prior. Counted as independent, a short,
        # slowly turning arc fitted the crustal field as a bias 2 µT wrong (TS5.3c
        # dispersed, seed 3: 5° of the field's direction through its first eclipse).
        self.correlated_samples = correlated_samples
        self.solution: MagCalSolution | None = None
        self.rejected = 0  # solutions refused (ill conditioned, out of bounds, no better)

    def add(self, field_t: np.ndarray, model_strength_t: float) -> None:
        """One reading and the model's field strength there."""
        field_t = np.asarray(field_t, dtype=float)
        if not (np.all(np.isfinite(field_t)) and np.isfinite(model_strength_t)):
            return
        self._b.append(field_t)
        self._h.append(float(model_strength_t))
        self._since += 1
        due = max(self.solve_every, len(self._b) // 10)
        if self._since >= due and len(self._b) >= self.min_samples:
            self._since = 0
            self._solve()

    def _solve(self) -> None:
        b, h = np.array(self._b), np.array(self._h)
        try:
            strength_sigma = math.hypot(h[-1] * self.model_fraction, self.model_floor_t)
            weight_sigma = strength_sigma * math.sqrt(min(self.correlated_samples, len(b)))
            x, condition = solve(b, h, prior=(self.prior_bias_t, self.prior_d, weight_sigma))
        except np.linalg.LinAlgError:
            self.rejected += 1
            return
        d = _matrix(x)
        before = float(np.sqrt(np.mean((np.linalg.norm(b, axis=1) - h) ** 2)))
        candidate = MagCalSolution(x[:3].copy(), d, 0.0, before, len(b))
        after = float(np.sqrt(np.mean((np.linalg.norm(candidate.apply(b), axis=1) - h) ** 2)))
        ok = (
            np.isfinite(condition)
            and condition < self.max_condition
            and float(np.linalg.norm(x[:3])) < self.max_bias_t
            and float(np.max(np.abs(d))) < self.max_d
            and after < self.min_gain * before
            and before > 2.0 * math.hypot(self._h[-1] * self.model_fraction, self.model_floor_t)
        )
        if not ok:
            self.rejected += 1
            return
        self.solution = MagCalSolution(x[:3].copy(), d, after, before, len(b))

    def apply(self, field_t: np.ndarray) -> np.ndarray:
        return field_t if self.solution is None else self.solution.apply(field_t)
