"""Earth albedo on the sun sensors, and the two on-board corrections (S4.4, ADS §8.2).

The physics, used by the truth world on a fine grid and on board on a coarse one: every
surface element of the cap visible from the satellite reflects as a Lambertian surface,
radiance ``L = ρ E_sun max(0, n·ŝ) / π``; a face of normal ``f`` receives from an element
``dA`` at distance ``d`` (``d̂`` from the element to the satellite)::

    dE = L · max(0, n·d̂) · max(0, −f·d̂) · dA / d²

Corrections (:class:`flightsw.ads.config.AlbedoCorrection`):

* ``report`` (§8.2.2): the *reference* sun vector gets 30 % of the nadir vector added.
* ``model``: the albedo irradiance on each face is predicted from the on-board orbit and
  sun models and the last known attitude, turned into sensor current, and removed from
  the measured currents before the sun vector is formed.

Both are switched off when the sensors show no albedo (the report's own recommendation,
§8.2.2): no face reads light that the Sun alone cannot explain.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path

import numpy as np

from flightsw import constants as k
from flightsw.vec import cross3, norm
from hal.icd import board as hw

SOLAR_FLUX_W_M2 = 1361.0
# The Earth's reflectivity on a 5° grid (36 × 72 numbers, rows from 90° S, columns from
# 180° W): NASA CERES EBAF 2018 annual all-sky mean, public domain (data/README.md).
REFLECTIVITY_MAP = Path(__file__).parent / "data" / "Earth_ALB_2018_CERES_All_5x5.csv"


@lru_cache(maxsize=2)
def reflectivity_grid(path: Path = REFLECTIVITY_MAP) -> np.ndarray:
    grid = np.loadtxt(path, delimiter=",")
    if (
        grid.ndim != 2
        or grid.shape[1] != 2 * grid.shape[0]
        or not np.all((grid >= 0) & (grid <= 1))
    ):
        raise ValueError(f"{path}: not a latitude × longitude reflectivity grid")
    grid.flags.writeable = False
    return grid


def map_reflectivity(ecef_from_eci: np.ndarray, grid: np.ndarray | None = None):
    """The map's reflectivity as a function of cells' unit vectors in ECI (nearest cell)."""
    g = reflectivity_grid() if grid is None else grid
    rows, cols = g.shape

    def at(points_eci: np.ndarray) -> np.ndarray:
        p = points_eci @ ecef_from_eci.T
        lat = np.arcsin(np.minimum(np.maximum(p[:, 2], -1.0), 1.0))
        lon = np.arctan2(p[:, 1], p[:, 0])
        i = np.minimum(((lat + math.pi / 2) * (rows / math.pi)).astype(int), rows - 1)
        j = np.minimum(((lon + math.pi) * (cols / (2 * math.pi))).astype(int), cols - 1)
        return g[i, j]

    return at


@lru_cache(maxsize=8)
def _cap_template(
    rings: int, sectors: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Ring mid-angles and edges as fractions of the cap; cos and sin of the sector angles."""
    edges = np.linspace(0.0, 1.0, rings + 1)
    mids = 0.5 * (edges[:-1] + edges[1:])
    beta = (np.arange(sectors) + 0.5) * (2 * math.pi / sectors)
    return mids, edges, np.cos(beta), np.sin(beta)


def _cap_frame(zenith: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing ``zenith`` to a right-handed frame."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(zenith[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = cross3(zenith, helper)
    e1 /= norm(e1)
    return e1, cross3(zenith, e1)


def face_irradiance(
    r_sat_m: np.ndarray,
    sun_dir: np.ndarray,
    solar_flux_w_m2: float,
    face_normals: np.ndarray,
    reflectivity: float | Callable[[np.ndarray], np.ndarray],
    rings: int = 16,
    sectors: int = 32,
) -> np.ndarray:
    """Albedo irradiance (W/m²) on each face (normals as rows, same frame as the inputs).

    ``reflectivity`` is a number or a function of the cells' unit vectors.

    The cap of the Earth the satellite sees is cut into ``rings`` of equal angular width
    about the sub-satellite point and ``sectors`` of equal angle; each cell sits at its
    ring's mid-angle. The sum is taken in the cap's own frame (e1, e2, zenith): a cell at
    ring angle γ and sector angle β is at ``R·(sγ cβ, sγ sβ, cγ)`` and the satellite at
    ``(0, 0, D)``, so the cell's distance ``d² = R² + D² − 2RD cγ`` and its
    emission cosine ``(D cγ − R)/d`` depend on the ring alone, and the face cosine
    ``−f·d̂ = (R sγ (f₁ cβ + f₂ sβ) − f_z (D − R cγ)) / d`` is separable.
    """
    r_sat = np.asarray(r_sat_m, dtype=float)
    dist = float(norm(r_sat))
    zenith = r_sat / dist
    sin_cap = math.sqrt(max(0.0, 1.0 - (k.EARTH_RADIUS_M / dist) ** 2))
    if float(zenith @ sun_dir) < -sin_cap:
        return np.zeros(len(face_normals))  # the whole visible cap is at night
    gamma_max = math.acos(k.EARTH_RADIUS_M / dist)
    mids, edges, cos_b, sin_b = _cap_template(rings, sectors)
    gamma = mids * gamma_max
    sg, cg = np.sin(gamma), np.cos(gamma)
    cos_edges = np.cos(edges * gamma_max)
    area = (2 * math.pi * k.EARTH_RADIUS_M**2 / sectors) * (cos_edges[:-1] - cos_edges[1:])
    e1, e2 = _cap_frame(zenith)
    basis = np.array([e1, e2, zenith])
    s1, s2, s3 = basis @ sun_dir
    cos_sun = sg[:, None] * (s1 * cos_b + s2 * sin_b) + (cg * s3)[:, None]  # (rings, sectors)
    np.maximum(cos_sun, 0.0, out=cos_sun)
    if not cos_sun.any():
        return np.zeros(len(face_normals))
    d = np.sqrt(k.EARTH_RADIUS_M**2 + dist * dist - 2.0 * k.EARTH_RADIUS_M * dist * cg)
    cos_emit = np.maximum((dist * cg - k.EARTH_RADIUS_M) / d, 0.0)
    if callable(reflectivity):
        points = (
            cg[:, None, None] * zenith
            + sg[:, None, None] * (cos_b[:, None] * e1 + sin_b[:, None] * e2)[None, :, :]
        )
        rho: np.ndarray | float = reflectivity(points.reshape(-1, 3)).reshape(rings, sectors)
    else:
        rho = reflectivity
    per_cell = (solar_flux_w_m2 / math.pi) * rho * cos_sun * (cos_emit * area / (d * d))[:, None]
    f = np.asarray(face_normals, dtype=float) @ basis.T  # (faces, 3) in the cap's frame
    around = f[:, 0, None] * cos_b + f[:, 1, None] * sin_b  # (faces, sectors)
    cos_face = (k.EARTH_RADIUS_M * sg / d)[None, :, None] * around[:, None, :] - (
        f[:, 2, None] * ((dist - k.EARTH_RADIUS_M * cg) / d)[None, :]
    )[:, :, None]
    np.maximum(cos_face, 0.0, out=cos_face)
    return cos_face.reshape(len(f), -1) @ per_cell.ravel()


def report_correction(
    sun_eci: np.ndarray, r_eci_m: np.ndarray, fraction: float = 0.30
) -> np.ndarray:
    """§8.2.2: the modelled sun vector plus ``fraction`` of the nadir vector, normalised."""
    nadir = -np.asarray(r_eci_m) / norm(r_eci_m)
    v = np.asarray(sun_eci) + fraction * nadir
    return v / norm(v)


def predicted_albedo_currents_a(
    r_eci_m: np.ndarray,
    sun_eci: np.ndarray,
    body_from_eci: np.ndarray,
    reflectivity: float | Callable[[np.ndarray], np.ndarray],
    solar_flux_w_m2: float = SOLAR_FLUX_W_M2,
) -> np.ndarray:
    """Predicted albedo short-circuit current on each of the six sun sensors, A.

    ``body_from_eci`` is ``A(q)`` of the attitude believed in (the last estimate);
    ``reflectivity`` a number or :func:`map_reflectivity`.
    """
    normals_eci = (body_from_eci.T @ hw.SUN_SENSOR_NORMALS_SCB.T).T
    e = face_irradiance(r_eci_m, sun_eci, solar_flux_w_m2, normals_eci, reflectivity)
    return k.SUN_SHORT_CIRCUIT_A * e / k.SOLAR_FLUX_MAX_W_M2


def albedo_visible(
    face_currents_a: np.ndarray, available: np.ndarray, lit_threshold_a: float
) -> bool:
    """Do the sensors show albedo? Direct sunlight lights at most three faces, never two
    opposite ones; a fourth lit face, or both of an opposite pair, is Earth light."""
    lit = (face_currents_a > lit_threshold_a) & available
    if int(lit.sum()) > 3:
        return True
    return any(lit[2 * i] and lit[2 * i + 1] for i in range(3))


# A face's predicted albedo must reach this fraction of the full-sun current to count.
SCALE_MIN_FRACTION = 0.02
# A face counts as turned away from the Sun when its normal is this far past 90° (cosine).
SCALE_DARK_COSINE = -0.2


class AlbedoScale:
    """How much brighter the Earth is than the model's reflectivity, as the sensors see it.

    A face turned away from the Sun reads the albedo alone, so its current against the
    model's prediction for it measures the ratio: ``k = Σ mᵢpᵢ / Σ pᵢ²`` over such faces,
    both sums low-passed with ``time_constant_s``. The model's prediction is multiplied by
    ``k`` (within ``bounds``); 1 until a face has seen the Earth in the Sun's shade.
    """

    def __init__(self, time_constant_s: float, bounds: tuple[float, float] = (0.25, 4.0)) -> None:
        self.time_constant_s = time_constant_s
        self.bounds = bounds
        self._num = self._den = 0.0

    @property
    def scale(self) -> float:
        if self._den <= 0.0:
            return 1.0
        return min(max(self._num / self._den, self.bounds[0]), self.bounds[1])

    def apply(self, predicted_a: np.ndarray | None) -> np.ndarray | None:
        """The model's prediction (reflectivity scale 1) scaled; None stays None."""
        return None if predicted_a is None else self.scale * predicted_a

    def update(
        self,
        measured_a: np.ndarray,
        predicted_a: np.ndarray,
        sun_body: np.ndarray,
        full_sun_a: float,
        dt: float,
    ) -> None:
        """``measured_a``: the six currents (nan where not read); ``predicted_a``: the
        model's albedo currents at reflectivity scale 1; ``sun_body``: at the attitude the
        prediction was made for."""
        m = np.asarray(measured_a, dtype=float)
        p = np.asarray(predicted_a, dtype=float)
        use = (
            (hw.SUN_SENSOR_NORMALS_SCB @ sun_body < SCALE_DARK_COSINE)
            & np.isfinite(m)
            & (p > SCALE_MIN_FRACTION * full_sun_a)
        )
        if not use.any() or self.time_constant_s <= 0:
            return
        a = min(1.0, dt / self.time_constant_s) if self._den > 0 else 1.0
        self._num += a * (float(m[use] @ p[use]) - self._num)
        self._den += a * (float(p[use] @ p[use]) - self._den)


# A face's gain is learnt only where the Sun is this close to its normal (cosine): there the
# direct light dominates and the angular response and the attitude's error matter least.
GAIN_MIN_COSINE = 0.7


class SunSensorGains:
    """Each sun sensor's gain against ground's calibration, learnt on board while the flown
    filter has converged in sunlight: ``g_i = Σ w m_i p_i / Σ w p_i²`` (weights ``w`` fading
    over ``time_constant_s``) of the measured current against the one predicted from the Sun's
    direction at the believed attitude (through the sensors' calibrated angular response)
    and the predicted albedo. 1 until a face has been seen near its normal for
    ``min_seen_s``; within ``bounds``."""

    def __init__(
        self,
        time_constant_s: float = 3000.0,
        min_seen_s: float = 300.0,
        bounds: tuple[float, float] = (0.8, 1.25),
    ) -> None:
        self.time_constant_s, self.min_seen_s, self.bounds = time_constant_s, min_seen_s, bounds
        self._num, self._den = np.zeros(6), np.zeros(6)
        self._seen = np.zeros(6)

    @property
    def gains(self) -> np.ndarray:
        g = np.ones(6)
        ready = (self._seen >= self.min_seen_s) & (self._den > 0)
        low, high = self.bounds
        g[ready] = np.minimum(np.maximum(self._num[ready] / self._den[ready], low), high)
        return g

    def apply(self, currents_a: np.ndarray) -> np.ndarray:
        return np.asarray(currents_a, dtype=float) / self.gains

    def update(
        self,
        measured_a: np.ndarray,
        sun_body: np.ndarray,
        albedo_a: np.ndarray | None,
        full_sun_a: float,
        cosine_error_deg: float,
        dt: float,
    ) -> None:
        """``measured_a``: the six currents before this calibration (nan where not read)."""
        cos = hw.SUN_SENSOR_NORMALS_SCB @ np.asarray(sun_body, dtype=float)
        theta = np.arccos(np.minimum(np.maximum(cos, -1.0), 1.0))
        reading = np.cos(theta + np.radians(cosine_error_deg) * np.sin(2 * theta))
        predicted = full_sun_a * np.maximum(reading, 0.0)
        if albedo_a is not None:
            predicted = predicted + np.asarray(albedo_a, dtype=float)
        m = np.asarray(measured_a, dtype=float)
        use = (cos > GAIN_MIN_COSINE) & np.isfinite(m)
        if not use.any() or self.time_constant_s <= 0:
            return
        # Least squares with exponential forgetting: every sample weighs the same when it
        # comes, older ones fade over time_constant_s (a low-pass started from the first
        # sample would keep that one sample at ~90 % of the estimate for its first 300 s).
        keep = 1.0 - min(1.0, dt / self.time_constant_s)
        self._num[use] = keep * self._num[use] + m[use] * predicted[use]
        self._den[use] = keep * self._den[use] + predicted[use] ** 2
        self._seen[use] += dt
