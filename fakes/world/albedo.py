"""Earth albedo seen by each face, integrated over the visible, sunlit Earth (ADS ch. 8).

Every surface element of the visible cap reflects as a Lambertian surface of reflectivity
ρ: radiance ``L = ρ E_sun max(0, n·ŝ) / π``. A face of normal ``f`` at the satellite
receives from an element ``dA`` at distance ``d`` (unit vector ``d̂`` from the element to
the satellite)::

    dE = L · max(0, n·d̂) · max(0, −f·d̂) · dA / d²

The cap (every point the satellite can see) is gridded in rings about the sub-satellite
point, so no cell is wasted on the far side of the Earth. ρ may vary over the globe: a
seeded smooth pattern of cells stands for clouds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fakes.world.ephemeris import EARTH_RADIUS_M


@dataclass
class AlbedoModel:
    reflectivity: float = 0.30
    cloud_variation: float = 0.0  # ± amplitude of the seeded pattern (0 = uniform Earth)
    seed: int = 0
    rings: int = 40
    sectors: int = 72
    _pattern: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not 0 <= self.reflectivity <= 1:
            raise ValueError(f"reflectivity must be 0-1, got {self.reflectivity}")
        rng = np.random.default_rng(self.seed)
        # Sum of random plane waves on the unit sphere: smooth, cloud-sized features.
        self._pattern = rng.normal(size=(24, 3)) * rng.uniform(2.0, 8.0, size=(24, 1))
        self._phase = rng.uniform(0, 2 * math.pi, 24)

    def reflectivity_at(self, unit_points_ecef: np.ndarray) -> np.ndarray:
        if self.cloud_variation == 0:
            return np.full(len(unit_points_ecef), self.reflectivity)
        waves = np.sin(unit_points_ecef @ self._pattern.T + self._phase).mean(axis=1)
        scaled = waves / 0.2  # mean of 24 unit sines has σ ≈ 0.14
        return np.clip(self.reflectivity + self.cloud_variation * np.tanh(scaled), 0.0, 1.0)

    def irradiance(self, r_sat_ecef_m: np.ndarray, sun_dir_ecef: np.ndarray, solar_flux_w_m2: float,
                   face_normals_ecef: np.ndarray) -> np.ndarray:  # fmt: skip
        """Albedo irradiance (W/m²) on each face (normals as rows, ECEF)."""
        r_sat = np.asarray(r_sat_ecef_m, dtype=float)
        dist = float(np.linalg.norm(r_sat))
        zenith = r_sat / dist
        if float(np.dot(zenith, sun_dir_ecef)) < -math.sin(math.acos(EARTH_RADIUS_M / dist)) - 1e-9:
            return np.zeros(len(face_normals_ecef))  # the whole visible cap is at night
        points, weights = self._cap(zenith, dist)
        cos_sun = points @ sun_dir_ecef
        lit = cos_sun > 0
        if not np.any(lit):
            return np.zeros(len(face_normals_ecef))
        points, weights, cos_sun = points[lit], weights[lit], cos_sun[lit]
        to_sat = r_sat - EARTH_RADIUS_M * points
        d = np.linalg.norm(to_sat, axis=1)
        d_hat = to_sat / d[:, None]
        cos_emit = np.clip(np.einsum("ij,ij->i", points, d_hat), 0.0, None)
        radiance = self.reflectivity_at(points) * solar_flux_w_m2 * cos_sun / math.pi
        per_element = radiance * cos_emit * weights / (d * d)
        cos_face = np.clip(-(face_normals_ecef @ d_hat.T), 0.0, None)  # (faces, elements)
        return cos_face @ per_element

    def _cap(self, zenith: np.ndarray, dist: float) -> tuple[np.ndarray, np.ndarray]:
        """Unit vectors and areas (m²) of the cells of the cap visible from ``dist``."""
        gamma_max = math.acos(EARTH_RADIUS_M / dist)
        edges = np.linspace(0.0, gamma_max, self.rings + 1)
        gamma = 0.5 * (edges[:-1] + edges[1:])
        beta = (np.arange(self.sectors) + 0.5) * (2 * math.pi / self.sectors)
        ring_area = 2 * math.pi * EARTH_RADIUS_M**2 * (np.cos(edges[:-1]) - np.cos(edges[1:]))
        helper = np.array([1.0, 0.0, 0.0]) if abs(zenith[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(zenith, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(zenith, e1)
        sg, cg = np.sin(gamma)[:, None], np.cos(gamma)[:, None]
        cb, sb = np.cos(beta)[None, :], np.sin(beta)[None, :]
        pts = cg[..., None] * zenith + sg[..., None] * (cb[..., None] * e1 + sb[..., None] * e2)
        weights = np.repeat(ring_area / self.sectors, self.sectors)
        return pts.reshape(-1, 3), weights
