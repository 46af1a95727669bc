"""Seeded dispersions of the truth: the satellite as built and the geometry it flies in.

:func:`load` reads a TOML table per parameter (the shipped defaults in
``dispersions.toml`` are the ranges CubeSat teams use: inertia ±10 % per axis and products
up to 5 % of the trace, centre of mass ±5 mm, residual dipole up to 5e-3 A·m² per axis,
magnetometer bias ±1 µT, scale ±2 %, misalignment ±1°, sun-sensor gain ±5 % and mounting
±1°, thermistor bias 1 ± 1 °C, coil gain ±5 %; the season, the orbit plane, the TLE's age,
the initial attitude and rates). :func:`draw` turns one seed into a :class:`Draw`: every
parameter has a random stream of its own (``[seed, index]``), so adding a parameter does
not move the others.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fakes.world.spacecraft import (
    DESIGN_BODY_TO_PRINCIPAL_PRINTED,
    DESIGN_PRINCIPAL_INERTIA_KG_M2,
    SensorTruth,
    Spacecraft,
    orthonormalised,
)

DEFAULTS = Path(__file__).parent / "dispersions.toml"
DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "sigma"), "choice": ("values",)}
# parameter -> how many values it draws
PARAMETERS = {
    "inertia_scale": 3,
    "inertia_products": 3,
    "centre_of_mass_m": 3,
    "residual_dipole_am2": 3,
    "mag_bias_t": 3,
    "mag_scale": 3,
    "mag_misalignment_deg": 6,
    "sun_gain": 6,
    "sun_mounting_deg": 18,
    "thermistor_bias_c": 6,
    "coil_gain": 3,
    "start_offset_days": 1,
    "orbit_plane_deg": 1,
    "tle_age_days": 1,
    "initial_rate_deg_s": 3,
}


class DispersionError(ValueError):
    """A dispersion file that cannot be drawn from."""


def load(path: str | Path = DEFAULTS) -> dict[str, dict[str, Any]]:
    """The dispersion tables of ``path``; a parameter missing from it is not dispersed."""
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise DispersionError(f"{path}: {exc}") from None
    for name, spec in data.items():
        if name not in PARAMETERS:
            raise DispersionError(f"{path}: unknown parameter [{name}]: {', '.join(PARAMETERS)}")
        kind = spec.get("distribution") if isinstance(spec, dict) else None
        if kind not in DISTRIBUTIONS:
            raise DispersionError(f"{path}: [{name}] needs distribution = {list(DISTRIBUTIONS)}")
        if set(spec) != {"distribution", *DISTRIBUTIONS[kind]}:
            raise DispersionError(f"{path}: [{name}] {kind} takes {DISTRIBUTIONS[kind]}")
    return data


def sample(spec: dict[str, Any], rng: np.random.Generator, n: int) -> np.ndarray:
    kind = spec["distribution"]
    if kind == "uniform":
        return rng.uniform(float(spec["low"]), float(spec["high"]), n)
    if kind == "normal":
        return rng.normal(float(spec["mean"]), float(spec["sigma"]), n)
    values = np.asarray(spec["values"], dtype=float)
    return values[rng.integers(len(values), size=n)]


@dataclass(frozen=True)
class Draw:
    """One seed's truth: the satellite as built and the geometry (offsets from a scenario's
    own start, orbit plane and attitude)."""

    spacecraft: Spacecraft
    start_offset_s: float
    orbit_plane_rad: float
    tle_age_s: float
    q0: tuple[float, float, float, float]
    w0_rad_s: tuple[float, float, float]
    values: dict[str, list[float]]  # every drawn number, by parameter, for the run's JSON

    def as_dict(self) -> dict[str, Any]:
        craft = asdict(self.spacecraft)
        craft.pop("faces")
        return {"drawn": self.values, "spacecraft": craft}


NOMINAL = {  # what a parameter is when it is not dispersed
    "inertia_scale": 0.0, "inertia_products": 0.0, "centre_of_mass_m": None,
    "residual_dipole_am2": None, "mag_bias_t": 0.0, "mag_scale": 0.0,
    "mag_misalignment_deg": 0.0, "sun_gain": 0.0, "sun_mounting_deg": 0.0,
    "thermistor_bias_c": 1.0, "coil_gain": 0.0, "start_offset_days": 0.0,
    "orbit_plane_deg": 0.0, "tle_age_days": 0.0, "initial_rate_deg_s": None,
}  # fmt: skip


def _inertia(scale: np.ndarray, products: np.ndarray) -> np.ndarray:
    a = orthonormalised(DESIGN_BODY_TO_PRINCIPAL_PRINTED)
    j = a.T @ np.diag(np.asarray(DESIGN_PRINCIPAL_INERTIA_KG_M2) * (1 + scale)) @ a
    trace = float(np.trace(j))
    for (r, c), p in zip(((0, 1), (0, 2), (1, 2)), products, strict=True):
        j[r, c] = j[c, r] = j[r, c] + p * trace
    return j


def _rigid(j: np.ndarray) -> bool:
    m = np.linalg.eigvalsh(j)
    return bool(m.min() > 0 and 2 * m.max() < m.sum())


def draw(seed: int, tables: dict[str, dict[str, Any]] | None = None) -> Draw:
    """The truth of ``seed`` under ``tables`` (None: the shipped defaults)."""
    tables = load() if tables is None else tables
    values: dict[str, list[float]] = {}

    def get(name: str, tries: int = 0) -> np.ndarray | None:
        n = PARAMETERS[name]
        if name not in tables:
            nominal = NOMINAL[name]
            return None if nominal is None else np.full(n, float(nominal))
        index = list(PARAMETERS).index(name)
        v = sample(tables[name], np.random.default_rng([seed, index, tries]), n)
        values[name] = [float(x) for x in v]
        return v

    scale, products = get("inertia_scale"), get("inertia_products")
    assert scale is not None and products is not None
    j = _inertia(scale, products)
    tries = 0
    while not _rigid(j):  # a draw no rigid body can have: draw the products again
        tries += 1
        if tries > 100:
            raise DispersionError("inertia dispersions too wide for a rigid body")
        products = get("inertia_products", tries)
        assert products is not None
        j = _inertia(scale, products)
    base = Spacecraft()
    com, dipole = get("centre_of_mass_m"), get("residual_dipole_am2")
    mis = np.radians(get("mag_misalignment_deg"))  # type: ignore[arg-type]
    e = np.zeros((3, 3))
    e[0, 1], e[0, 2], e[1, 0], e[1, 2], e[2, 0], e[2, 1] = mis
    mounting = np.radians(get("sun_mounting_deg")).reshape(6, 3)  # type: ignore[union-attr]
    sensors = SensorTruth(
        sun_gain=tuple(1.0 + get("sun_gain")),  # type: ignore[operator]
        sun_mounting_rad=tuple(map(tuple, mounting)),
        mag_scale=tuple(1.0 + get("mag_scale")),  # type: ignore[operator]
        mag_misalignment=tuple(map(tuple, e)),
        mag_bias_t=tuple(get("mag_bias_t")),  # type: ignore[arg-type]
        thermistor_bias_c=tuple(get("thermistor_bias_c")),  # type: ignore[arg-type]
        coil_gain=tuple(1.0 + get("coil_gain")),  # type: ignore[operator]
    )
    craft = Spacecraft(
        inertia_kg_m2=tuple(map(tuple, j)),
        centre_of_mass_m=base.centre_of_mass_m if com is None else tuple(com),
        residual_dipole_am2=base.residual_dipole_am2 if dipole is None else tuple(dipole),
        sensors=sensors,
    )
    attitude_rng = np.random.default_rng([seed, 0xA77])
    q = attitude_rng.normal(size=4)
    q /= np.linalg.norm(q)
    rates = get("initial_rate_deg_s")
    w = (0.0, 0.0, 0.0) if rates is None else tuple(np.radians(rates))
    return Draw(
        spacecraft=craft,
        start_offset_s=float(get("start_offset_days")[0]) * 86400.0,  # type: ignore[index]
        orbit_plane_rad=math.radians(float(get("orbit_plane_deg")[0])),  # type: ignore[index]
        tle_age_s=float(get("tle_age_days")[0]) * 86400.0,  # type: ignore[index]
        q0=tuple(map(float, q)),  # type: ignore[arg-type]
        w0_rad_s=tuple(map(float, w)),  # type: ignore[arg-type]
        values=values,
    )
