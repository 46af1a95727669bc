"""Orbits for the truth world: a numerical propagator from a TLE's state, SGP4, and TLEs.

* :class:`PropagatedOrbit` is the truth's orbit: the TLE's state at its epoch (SGP4 there),
  integrated numerically with J2 and drag, so the on-board SGP4 of the same TLE has the
  real, growing error of an aging TLE.
* :class:`Sgp4Orbit` wraps the ``sgp4`` package (TEME, km -> m).
* :func:`make_tle` builds a TLE from orbital elements through ``sgp4init`` and the
  package's exporter (so checksums and column layout are the library's, not ours).
* :class:`NumericalOrbit` integrates formation-report eq. 4.1: two-body (4.2) + J2
  (4.12–4.14) + drag ``F = −u |v| v`` (4.4) + solar radiation pressure
  (4.6, :func:`solar_radiation_acceleration`), with RK4, for
  many satellites at once (a state array of shape (N, 6)). Eq. 4.14 as printed ends in
  ``−3 z/r⁵``; the gradient of the J2 potential gives ``−9 z/r⁵``, which is used here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from sgp4.api import WGS72, Satrec
from sgp4.exporter import export_tle

from fakes.world.dynamics import exponential_density
from fakes.world.frames import julian_date as julian_date_split

SOLAR_PRESSURE_N_M2 = 4.56e-6  # P = F_s / c at 1 AU (formation report eq. 4.5)

MU_EARTH = 3.986004418e14
J2 = 1.08262668e-3
EARTH_EQUATORIAL_RADIUS_M = 6378137.0
EARTH_ROTATION_RAD_S = 7.292115146706979e-5
SUN_SYNC_NODE_RATE = 2 * math.pi / (365.2421897 * 86400.0)  # rad/s


class OrbitError(RuntimeError):
    """SGP4 reported a propagation error (decayed orbit, bad elements)."""


class Sgp4Orbit:
    """TEME position and velocity (m, m/s) from a TLE."""

    def __init__(self, line1: str, line2: str) -> None:
        self.line1, self.line2 = line1, line2
        self.satrec = Satrec.twoline2rv(line1, line2)

    def position_velocity(self, unix_time: float) -> tuple[np.ndarray, np.ndarray]:
        jd, fr = julian_date_split(unix_time)
        error, r, v = self.satrec.sgp4(jd, fr)
        if error:
            raise OrbitError(f"SGP4 error {error} at unix time {unix_time}")
        return np.array(r) * 1e3, np.array(v) * 1e3


def sun_synchronous_inclination(altitude_m: float) -> float:
    """Inclination (rad) whose J2 nodal precession follows the mean Sun (circular orbit)."""
    a = EARTH_EQUATORIAL_RADIUS_M + altitude_m
    n = math.sqrt(MU_EARTH / a**3)
    cos_i = -SUN_SYNC_NODE_RATE / (1.5 * n * J2 * (EARTH_EQUATORIAL_RADIUS_M / a) ** 2)
    return math.acos(cos_i)


def make_tle(
    epoch_unix: float,
    altitude_m: float = 700e3,
    inclination_rad: float | None = None,
    raan_rad: float = 0.0,
    eccentricity: float = 1e-4,
    arg_perigee_rad: float = 0.0,
    mean_anomaly_rad: float = 0.0,
    bstar: float = 2e-5,
    satnum: int = 27846,
) -> tuple[str, str]:
    """A TLE for the given mean elements (sun-synchronous by default)."""
    if inclination_rad is None:
        inclination_rad = sun_synchronous_inclination(altitude_m)
    two_pi = 2 * math.pi
    raan_rad, arg_perigee_rad, mean_anomaly_rad = (
        x % two_pi for x in (raan_rad, arg_perigee_rad, mean_anomaly_rad)
    )
    a = EARTH_EQUATORIAL_RADIUS_M + altitude_m
    n_rad_min = math.sqrt(MU_EARTH / a**3) * 60.0
    jd, fr = julian_date_split(epoch_unix)
    sat = Satrec()
    epoch_days_since_1949 = jd + fr - 2433281.5
    sat.sgp4init(
        WGS72,
        "i",
        satnum,
        epoch_days_since_1949,
        bstar,
        0.0,
        0.0,
        eccentricity,
        arg_perigee_rad,
        inclination_rad,
        mean_anomaly_rad,
        n_rad_min,
        raan_rad,
    )
    return export_tle(sat)


# --- numerical propagation (formation report eq. 4.1–4.14) ---------------------------------


def two_body_j2_acceleration(r: np.ndarray, j2: bool = True) -> np.ndarray:
    """Gravity of eq. 4.2 plus the J2 terms of eq. 4.12–4.14; ``r`` of shape (N, 3), m."""
    x, y, z = r[:, 0], r[:, 1], r[:, 2]
    r2 = x * x + y * y + z * z
    rn = np.sqrt(r2)
    r3 = r2 * rn
    a = -MU_EARTH * r / r3[:, None]
    if j2:
        a_j2 = 0.5 * J2 * EARTH_EQUATORIAL_RADIUS_M**2  # A_J2
        r5 = r3 * r2
        r7 = r5 * r2
        z2 = z * z
        a[:, 0] += MU_EARTH * a_j2 * (15 * x * z2 / r7 - 3 * x / r5)
        a[:, 1] += MU_EARTH * a_j2 * (15 * y * z2 / r7 - 3 * y / r5)
        a[:, 2] += MU_EARTH * a_j2 * (15 * z * z2 / r7 - 9 * z / r5)
    return a


def solar_radiation_acceleration(
    sun_dir: np.ndarray,
    area_m2: float,
    mass_kg: float,
    absorption: float = 1.0,
    lit: np.ndarray | None = None,
) -> np.ndarray:
    """Eq. 4.6: ``F = C_a P A r̂_sun→sat``, pushing each satellite away from the Sun;
    ``lit`` (0-1 per satellite) scales it in eclipse. Returns (N, 3) accelerations."""
    direction = -np.asarray(sun_dir, dtype=float) / np.linalg.norm(sun_dir)
    magnitude = absorption * SOLAR_PRESSURE_N_M2 * area_m2 / mass_kg
    factor = np.ones(1) if lit is None else np.asarray(lit, dtype=float)
    return (factor * magnitude)[:, None] * direction[None, :]


@dataclass
class NumericalOrbit:
    """RK4 propagation of N satellites in an inertial frame.

    ``drag_u(t, states)`` gives u = ½ ρ C_D A (kg/m) per satellite for eq. 4.4 (None: no
    drag); ``srp(t, states)`` the radiation-pressure acceleration (N, 3) (None: none).
    Drag acts on the velocity relative to the rotating atmosphere when ``corotate``.
    """

    states: np.ndarray  # (N, 6): position m, velocity m/s
    mass_kg: float | np.ndarray = 1.0
    j2: bool = True
    drag_u: Callable[[float, np.ndarray], np.ndarray] | None = None
    srp: Callable[[float, np.ndarray], np.ndarray] | None = None
    corotate: bool = False
    t: float = 0.0

    def __post_init__(self) -> None:
        self.states = np.atleast_2d(np.asarray(self.states, dtype=float)).copy()

    def derivative(self, t: float, s: np.ndarray) -> np.ndarray:
        r, v = s[:, :3], s[:, 3:]
        a = two_body_j2_acceleration(r, self.j2)
        if self.drag_u is not None:
            v_rel = v
            if self.corotate:
                v_rel = v - np.cross(np.array([0.0, 0.0, EARTH_ROTATION_RAD_S]), r)
            speed = np.linalg.norm(v_rel, axis=1)
            u = np.asarray(self.drag_u(t, s), dtype=float)
            a = a - (u * speed / np.asarray(self.mass_kg))[:, None] * v_rel  # eq. 4.4
        if self.srp is not None:
            a = a + self.srp(t, s)
        return np.hstack([v, a])

    def step(self, dt: float) -> None:
        s, t = self.states, self.t
        k1 = self.derivative(t, s)
        k2 = self.derivative(t + dt / 2, s + dt / 2 * k1)
        k3 = self.derivative(t + dt / 2, s + dt / 2 * k2)
        k4 = self.derivative(t + dt, s + dt * k3)
        self.states = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        self.t = t + dt


MAX_JUMP_S = 60 * 86400.0  # how far ahead of what it has flown the truth's orbit is asked


class PropagatedOrbit:
    """The truth's orbit: from the TLE's epoch state, J2 + drag (eq. 4.1, 4.4, 4.12–4.14),
    RK4 every ``step_s`` in TEME (taken as inertial: it turns with the precession of the
    equator, < 0.02″ in a day), cubic Hermite between the nodes (< 1 mm at 10 s).

    ``drag_area_m2`` / ``mass_kg`` with ``drag_coefficient`` and the exponential atmosphere
    of :func:`fakes.world.dynamics.exponential_density`; the air turns with the Earth.
    """

    def __init__(
        self, line1: str, line2: str, drag_area_m2: float = 0.015, mass_kg: float = 1.0,
        drag_coefficient: float = 2.2, step_s: float = 10.0,
    ) -> None:  # fmt: skip
        self.line1, self.line2 = line1, line2
        sgp4 = Sgp4Orbit(line1, line2)
        sat = sgp4.satrec
        self.epoch_unix = (sat.jdsatepoch - 2440587.5 + sat.jdsatepochF) * 86400.0
        r, v = sgp4.position_velocity(self.epoch_unix)
        u = 0.5 * drag_coefficient * drag_area_m2

        def drag(_t: float, states: np.ndarray) -> np.ndarray:
            height = np.linalg.norm(states[:, :3], axis=1) - EARTH_EQUATORIAL_RADIUS_M
            return np.array([u * exponential_density(float(h)) for h in height])

        self._integrator = NumericalOrbit(
            np.hstack([r, v]), mass_kg=mass_kg, drag_u=drag, corotate=True, t=self.epoch_unix
        )
        self.step_s = step_s
        self._nodes: list[np.ndarray] = [self._integrator.states[0].copy()]
        self._first = 0  # node index of _nodes[0]

    def _node(self, index: int) -> np.ndarray:
        if index < self._first:
            raise ValueError("the truth's orbit runs forward only (from the start it was asked)")
        while self._first + len(self._nodes) <= index:
            self._integrator.step(self.step_s)
            self._nodes.append(self._integrator.states[0].copy())
            if len(self._nodes) > 4096:  # keep the last hours only
                del self._nodes[:2048]
                self._first += 2048
        return self._nodes[index - self._first]

    def position_velocity(self, unix_time: float) -> tuple[np.ndarray, np.ndarray]:
        x = (unix_time - self.epoch_unix) / self.step_s
        if x < 0:
            raise ValueError(f"unix time {unix_time} is before the TLE's epoch {self.epoch_unix}")
        ahead_s = (x - (self._first + len(self._nodes))) * self.step_s
        if ahead_s > MAX_JUMP_S:
            days = (unix_time - self.epoch_unix) / 86400.0
            raise ValueError(
                f"the TLE's epoch is {days:.0f} days before {unix_time:.0f}: the truth flies "
                f"its orbit step by step from that epoch, at most {MAX_JUMP_S / 86400:.0f} "
                "days at once; give the world a TLE of its start"
            )
        i = int(math.floor(x))
        s0, s1 = self._node(i), self._node(i + 1)
        h = self.step_s
        f = x - i
        p0, v0, p1, v1 = s0[:3], s0[3:], s1[:3], s1[3:]
        f2, f3 = f * f, f * f * f
        pos = (
            (2 * f3 - 3 * f2 + 1) * p0 + (f3 - 2 * f2 + f) * h * v0
            + (-2 * f3 + 3 * f2) * p1 + (f3 - f2) * h * v1
        )  # fmt: skip
        vel = (
            (6 * f2 - 6 * f) * p0 / h + (3 * f2 - 4 * f + 1) * v0
            + (-6 * f2 + 6 * f) * p1 / h + (3 * f2 - 2 * f) * v1
        )  # fmt: skip
        return pos, vel
