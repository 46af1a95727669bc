"""Truth-world albedo: the Lambertian integral of :mod:`flightsw.ads.models.albedo` on a
fine grid of the visible cap, with an optional seeded cloud pattern on the reflectivity.

The on-board model integrates the same physics on a coarse grid with a uniform Earth;
the truth differs from it by resolution, clouds, and (in flight) the attitude and orbit it
is evaluated at.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flightsw.ads.models.albedo import face_irradiance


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
        # A sum of random plane waves on the unit sphere: smooth, cloud-sized features.
        self._pattern = rng.normal(size=(24, 3)) * rng.uniform(2.0, 8.0, size=(24, 1))
        self._phase = rng.uniform(0, 2 * math.pi, 24)

    def reflectivity_at(self, unit_points_ecef: np.ndarray) -> np.ndarray:
        if self.cloud_variation == 0:
            return np.full(len(unit_points_ecef), self.reflectivity)
        waves = np.sin(unit_points_ecef @ self._pattern.T + self._phase).mean(axis=1)
        scaled = waves / 0.2  # a mean of 24 unit sines has σ ≈ 0.14
        return np.clip(self.reflectivity + self.cloud_variation * np.tanh(scaled), 0.0, 1.0)

    def irradiance(
        self,
        r_sat_ecef_m: np.ndarray,
        sun_dir_ecef: np.ndarray,
        solar_flux_w_m2: float,
        face_normals_ecef: np.ndarray,
    ) -> np.ndarray:
        """Albedo irradiance (W/m²) on each face (normals as rows, ECEF)."""
        rho = self.reflectivity if self.cloud_variation == 0 else self.reflectivity_at
        return face_irradiance(
            r_sat_ecef_m,
            sun_dir_ecef,
            solar_flux_w_m2,
            face_normals_ecef,
            rho,
            self.rings,
            self.sectors,
        )
