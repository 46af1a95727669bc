"""Truth-world albedo: the Earth as a Lambertian sphere of measured reflectivity (the CERES
1° annual mean map, :data:`CERES_1DEG`) with a day's weather on top, integrated over the
visible sunlit cap.

Every cell ``dA`` of the visible cap, lit by the Sun at ``cos θ_s = n̂·ŝ``, has radiance
``L = ρ E_sun cos θ_s / π``; a plate of outward normal ``f`` at distance ``d`` receives
``dE = L cos θ_e cos θ_f dA / d²`` with ``cos θ_e = n̂·d̂`` at the cell and
``cos θ_f = −f·d̂`` at the plate (``d̂`` from the cell to the satellite). The cap's angle from
the sub-satellite point is integrated by Gauss-Legendre quadrature (``rings`` nodes, area
``R² sin γ w dγ dβ``), the angle about it by ``sectors`` equal steps, offset by half a step
on every other ring.

Weather: a smooth seeded field of cloud-sized features (a sum of plane waves on the sphere)
whose phases drift so the pattern is a different one a day later, added to the map's
reflectivity with amplitude ``weather``. Uniform Earth (``map=None``) for the tests that
need one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from fakes.world.vec import cross3, norm

EARTH_MEAN_RADIUS_M = 6_371_000.0
CERES_1DEG = Path(__file__).parent / "data" / "Earth_ALB_2018_CERES_All_1x1.csv"
DAY_S = 86400.0


@lru_cache(maxsize=4)
def load_map(path: Path) -> np.ndarray:
    """A reflectivity grid: rows from 90° S northward, columns from 180° W eastward."""
    grid = np.loadtxt(path, delimiter=",")
    if grid.ndim != 2 or grid.shape[1] != 2 * grid.shape[0]:
        raise ValueError(f"{path}: not a latitude × longitude grid ({grid.shape})")
    if not np.all((grid >= 0) & (grid <= 1)):
        raise ValueError(f"{path}: reflectivity outside 0-1")
    grid.flags.writeable = False
    return grid


def map_lookup(grid: np.ndarray, unit_ecef: np.ndarray) -> np.ndarray:
    """The map's value of the cell holding each row of ``unit_ecef`` (N, 3)."""
    rows, cols = grid.shape
    lat = np.arcsin(np.minimum(np.maximum(unit_ecef[:, 2], -1.0), 1.0))
    lon = np.arctan2(unit_ecef[:, 1], unit_ecef[:, 0])
    # ((lat + π/2) / π · rows) and the same for lon, in place (no temporaries)
    lat += math.pi / 2
    lat /= math.pi
    lat *= rows
    lon += math.pi
    lon /= 2 * math.pi
    lon *= cols
    i = np.minimum(np.maximum(lat.astype(int), 0), rows - 1)
    j = np.minimum(np.maximum(lon.astype(int), 0), cols - 1)
    return grid[i, j]


@lru_cache(maxsize=8)
def _cap_cells(rings: int, sectors: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [0, 1] (fractions of the cap's angle), one per
    ring, and the cos and sin of each cell's angle about the zenith, flattened ring by ring."""
    x, w = np.polynomial.legendre.leggauss(rings)
    nodes, weights = (x + 1) / 2, w / 2
    offset = 0.5 * (np.arange(rings) % 2)
    beta = (np.arange(sectors)[None, :] + 0.5 + offset[:, None]) * (2 * math.pi / sectors)
    return nodes, weights, np.cos(beta).ravel(), np.sin(beta).ravel()


@dataclass
class AlbedoModel:
    """``map``: a reflectivity grid file (None: a uniform Earth of ``reflectivity``);
    ``weather``: ± amplitude of the drifting cloud pattern added to it."""

    reflectivity: float = 0.30
    weather: float = 0.0
    seed: int = 0
    rings: int = 40
    sectors: int = 72
    map: Path | None = CERES_1DEG
    _grid: np.ndarray | None = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        if not 0 <= self.reflectivity <= 1:
            raise ValueError(f"reflectivity must be 0-1, got {self.reflectivity}")
        if not 0 <= self.weather <= 1:
            raise ValueError(f"weather amplitude must be 0-1, got {self.weather}")
        if self.map is not None:
            self._grid = load_map(Path(self.map))
        rng = np.random.default_rng([self.seed, 31])
        self._waves = rng.normal(size=(24, 3)) * rng.uniform(2.0, 8.0, size=(24, 1))
        self._phase = rng.uniform(0, 2 * math.pi, 24)
        # a feature crosses its own size in about a day: the weather of tomorrow is new
        self._drift = rng.uniform(-1.0, 1.0, 24) * 2 * math.pi / DAY_S
        self._waves_t = np.ascontiguousarray(self._waves.T)

    def reflectivity_at(self, unit_ecef: np.ndarray, t_s: float = 0.0) -> np.ndarray:
        """Reflectivity at the rows of ``unit_ecef`` (N, 3), ``t_s`` after the start."""
        if self._grid is None:
            rho = np.full(len(unit_ecef), self.reflectivity)
        else:
            rho = map_lookup(self._grid, unit_ecef)
        if self.weather:
            # sin(n·k + φ + ω t), built in place: (N, 24) temporaries cost more than the adds
            waves = unit_ecef @ self._waves_t
            waves += self._phase
            waves += self._drift * t_s
            np.sin(waves, out=waves)
            rho = rho + self.weather * np.tanh(waves.mean(axis=1) / 0.2)
        return np.clip(rho, 0.0, 1.0)

    def irradiance(
        self,
        r_sat_ecef_m: np.ndarray,
        sun_dir_ecef: np.ndarray,
        solar_flux_w_m2: float,
        face_normals_ecef: np.ndarray,
        t_s: float = 0.0,
    ) -> np.ndarray:
        """Albedo irradiance (W/m²) on each plate (normals as rows, Earth-fixed)."""
        r_sat = np.asarray(r_sat_ecef_m, dtype=float)
        dist = norm(r_sat)
        zenith = r_sat / dist
        cos_max = EARTH_MEAN_RADIUS_M / dist
        helper = np.array([1.0, 0.0, 0.0]) if abs(zenith[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = cross3(zenith, helper)
        e1 /= norm(e1)
        e2 = cross3(zenith, e1)
        nodes, weights, cb, sb = _cap_cells(self.rings, self.sectors)
        gamma_max = math.acos(cos_max)
        cos_r, sin_r = np.cos(nodes * gamma_max), np.sin(nodes * gamma_max)  # per ring
        ring_area = (
            EARTH_MEAN_RADIUS_M**2 * sin_r * weights * gamma_max * (2 * math.pi / self.sectors)
        )
        cos_g, sin_g, cell_area = (np.repeat(x, self.sectors) for x in (cos_r, sin_r, ring_area))
        n = np.multiply.outer(cos_g, zenith)  # the cells' outward normals, in place
        n += np.multiply.outer(sin_g * cb, e1)
        n += np.multiply.outer(sin_g * sb, e2)
        cos_sun = n @ np.asarray(sun_dir_ecef, dtype=float)
        lit = cos_sun > 0
        if not lit.any():
            return np.zeros(len(face_normals_ecef))
        n, cos_sun, cell_area = n[lit], cos_sun[lit], cell_area[lit]
        to_sat = r_sat[None, :] - EARTH_MEAN_RADIUS_M * n
        d = np.linalg.norm(to_sat, axis=1)
        d_hat = to_sat / d[:, None]
        cos_emit = np.maximum(np.einsum("ij,ij->i", n, d_hat), 0.0)
        rho = self.reflectivity_at(n, t_s)
        radiance = rho  # ρ E_sun / π · cos θ_s · cos θ_e · dA / d², in place, left to right
        radiance *= solar_flux_w_m2
        radiance /= math.pi
        radiance *= cos_sun
        radiance *= cos_emit
        radiance *= cell_area
        radiance /= d**2
        cos_face = np.maximum(-(np.asarray(face_normals_ecef, dtype=float) @ d_hat.T), 0.0)
        return cos_face @ radiance
