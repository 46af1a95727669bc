"""The truth world: one ``World.step(dt, coil_dipole)`` returns what the front ends need.

Per sub-step (``substep_s``, default 0.1 s): the orbit's position, the geomagnetic field
(interpolated between knots), eclipse, the torques (coil and residual dipole × field,
gravity gradient, solar radiation, aerodynamic drag), one RK4 step of the attitude, one
step of the face thermal model. The Sun and the albedo are evaluated every
``environment_interval_s`` (the sensors sample once a second). Everything random is drawn
from ``seed``: the same configuration gives the same world.

The world is its own: its orbit, field, albedo, frames and dynamics share no code or
model constant with the flight software (``tests/test_imports.py`` fails if it imports
one), and the satellite it flies is :class:`fakes.world.spacecraft.Spacecraft`, the one
as built.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fakes.frontends import Environment
from fakes.world.albedo import CERES_1DEG, AlbedoModel
from fakes.world.dynamics import (
    SOLAR_PRESSURE_1AU_N_M2,
    RigidBody,
    SurfaceModel,
    exponential_density,
    gravity_gradient_torque,
)
from fakes.world.ephemeris import (
    AU_M,
    EARTH_RADIUS_M,
    eclipse_fraction,
    solar_flux,
    sun_position_teme,
)
from fakes.world.field import MAX_DEGREE, FieldAlongOrbit, FieldDisturbance
from fakes.world.frames import calendar_unix, teme_to_earth_fixed
from fakes.world.orbit import EARTH_ROTATION_RAD_S, PropagatedOrbit, Sgp4Orbit, make_tle
from fakes.world.spacecraft import FACE_NORMALS, Spacecraft
from fakes.world.thermal import FaceThermalModel
from fakes.world.vec import body_from_inertial, cross, norm

ORBIT_MODELS = ("propagated", "sgp4")
ENGINES = ("own", "basilisk")  # who flies the configuration: this module, or Basilisk

TABLE_11_1_START = calendar_unix(2003, 6, 21, 12, 45)  # ADS report table 11.1


@dataclass
class WorldConfig:
    start_unix: float = TABLE_11_1_START
    tle: tuple[str, str] | None = None  # None: a 700 km sun-synchronous orbit at the start
    q0: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)  # ECI -> body
    w0_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    substep_s: float = 0.1
    environment_interval_s: float = 1.0
    field_interval_s: float | None = None  # field knots (None: the environment interval)
    sun_interval_s: float | None = None  # Sun knots, interpolated (None: at every refresh)
    orbit_model: str = "propagated"  # J2 + drag from the TLE's state; "sgp4": the TLE itself
    igrf_degree: int = 13
    field_error_nt: float = 150.0  # RMS of the crustal and external part IGRF leaves out
    albedo_map: Path | None = CERES_1DEG  # reflectivity grid (None: uniform Earth)
    albedo_reflectivity: float = 0.30  # the uniform Earth's (with no map)
    albedo_weather: float = 0.12  # ± amplitude of the day's clouds on the map
    albedo_enabled: bool = True
    albedo_grid: tuple[int, int] = (40, 72)  # rings × sectors of the visible cap
    gravity_gradient: bool = True
    solar_radiation: bool = True
    aerodynamic: bool = True
    spacecraft: Spacecraft = field(default_factory=Spacecraft)
    reaction_wheels: bool = False  # three wheels along SCB X, Y, Z (formation report §5.1)
    seed: int = 0
    engine: str = "own"  # "basilisk": flown by fakes.basilisk (fakes.simworld.make_world)

    def __post_init__(self) -> None:
        if not self.substep_s > 0 or not self.environment_interval_s > 0:
            raise ValueError("substep_s and environment_interval_s must be positive")
        if not 1 <= self.igrf_degree <= MAX_DEGREE:
            raise ValueError(f"igrf_degree must be 1-{MAX_DEGREE}, got {self.igrf_degree}")
        if self.orbit_model not in ORBIT_MODELS:
            raise ValueError(f"orbit_model must be one of {ORBIT_MODELS}, got {self.orbit_model!r}")
        if self.engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, got {self.engine!r}")
        if self.field_error_nt < 0:
            raise ValueError("field_error_nt must not be negative")

    @property
    def residual_dipole_am2(self) -> tuple[float, float, float]:
        return self.spacecraft.residual_dipole_am2


@dataclass
class WorldState:
    t: float  # unix seconds
    r_eci_m: np.ndarray  # TEME
    v_eci_m_s: np.ndarray
    q: np.ndarray  # ECI -> body, scalar last
    w_body: np.ndarray  # rad/s
    b_eci_t: np.ndarray
    b_body_t: np.ndarray
    sun_eci: np.ndarray  # unit
    sun_body: np.ndarray
    sun_distance_m: float
    eclipse_fraction: float
    solar_irradiance_w_m2: float  # at the satellite, after eclipse
    albedo_w_m2: np.ndarray  # on each of the six faces
    face_temperature_c: np.ndarray
    torques: dict[str, np.ndarray]

    def environment(self) -> Environment:
        """What the analog front ends need (:class:`fakes.frontends.Environment`)."""
        return Environment(
            sun_body=self.sun_body,
            solar_irradiance_w_m2=self.solar_irradiance_w_m2,
            albedo_w_m2=self.albedo_w_m2,
            face_temperature_c=self.face_temperature_c,
            b_body_t=self.b_body_t,
        )


def step_inputs(
    config: WorldConfig,
    dt: float,
    coil_dipole_am2: np.ndarray | None,
    wheel_torque_nm: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray, int, float]:
    """A step's inputs as every world takes them: the coil dipole and the wheels' motor
    torque (zero when not given; a torque without wheels refused), and the number and
    length of its sub-steps."""
    coil = np.zeros(3) if coil_dipole_am2 is None else np.asarray(coil_dipole_am2, float)
    motor = np.zeros(3)
    if wheel_torque_nm is not None:
        if not config.reaction_wheels:
            raise ValueError("wheel torque given to a world without reaction wheels")
        motor = np.asarray(wheel_torque_nm, dtype=float)
    n = max(1, round(dt / config.substep_s))
    return coil, motor, n, dt / n


class LinearKnots:
    """``evaluate(t)`` on a grid ``step`` apart from ``start``, linearly in between; each
    knot evaluated once (the end of one interval starts the next)."""

    def __init__(self, evaluate, start: float, step: float) -> None:
        self.evaluate, self.start, self.step = evaluate, start, step
        self._knots: tuple[float, np.ndarray, np.ndarray] | None = None

    def at(self, t: float) -> np.ndarray:
        t0 = self.start + math.floor((t - self.start) / self.step + 1e-9) * self.step
        if self._knots is None or self._knots[0] != t0:
            if self._knots is not None and self._knots[0] + self.step == t0:
                v0 = self._knots[2]
            else:
                v0 = self.evaluate(t0)
            self._knots = (t0, v0, self.evaluate(t0 + self.step))
        t0, v0, v1 = self._knots
        f = (t - t0) / self.step
        return (1 - f) * v0 + f * v1


class _LastValue:
    """What was last made, for the key it was made for: a step asks again for what it has
    already had (its end is the next step's start). Arrays are kept read-only."""

    _NONE = object()

    def __init__(self) -> None:
        self._key: object = self._NONE
        self._value: object = None

    def get(self, key, make):
        if self._key is self._NONE or self._key != key:
            value = make()
            if isinstance(value, np.ndarray):
                value.flags.writeable = False
            self._key, self._value = key, value
        return self._value


class World:
    """The simulated satellite and its surroundings."""

    def __init__(self, config: WorldConfig | None = None) -> None:
        self.config = c = config or WorldConfig()
        if c.engine != "own":
            raise ValueError(f"a {c.engine} configuration: fly it with fakes.simworld.make_world")
        tle = c.tle or make_tle(c.start_unix)
        craft = c.spacecraft
        if c.orbit_model == "sgp4":
            self.orbit: PropagatedOrbit | Sgp4Orbit = Sgp4Orbit(*tle)
        else:
            mean_area = float(sum(f.area_m2 for f in craft.faces)) / 4  # tumbling average
            self.orbit = PropagatedOrbit(
                *tle, drag_area_m2=mean_area, mass_kg=craft.mass_kg,
                drag_coefficient=craft.drag_coefficient,
            )  # fmt: skip
        self.spacecraft = craft
        self.surface = SurfaceModel(craft)
        self._coil_gain = np.asarray(craft.sensors.coil_gain, dtype=float)
        self._residual = np.asarray(craft.residual_dipole_am2, dtype=float)
        self.body = RigidBody(q=np.array(c.q0), w=np.array(c.w0_rad_s), inertia=craft.inertia)
        self.thermal = FaceThermalModel()
        self.albedo_model = AlbedoModel(
            reflectivity=c.albedo_reflectivity, weather=c.albedo_weather, seed=c.seed,
            rings=c.albedo_grid[0], sectors=c.albedo_grid[1], map=c.albedo_map,
        )  # fmt: skip
        self.wheel_momentum = np.zeros(3)  # N·m·s, SCB (stays 0 without wheels)
        self.t = c.start_unix
        self._env_t: float | None = None
        # the orbit, attitude matrix, field and eclipse fraction: each made once for its key
        self._pv, self._a, self._field, self._fraction = (_LastValue() for _ in range(4))
        field_step = c.field_interval_s or c.environment_interval_s
        self.field_model = FieldAlongOrbit(
            lambda t: self.orbit.position_velocity(t)[0], c.start_unix, field_step,
            c.igrf_degree, FieldDisturbance(c.field_error_nt, c.seed),
        )  # fmt: skip
        self._sun_knots = (
            None
            if c.sun_interval_s is None
            else LinearKnots(self._sun_knot, c.start_unix, c.sun_interval_s)
        )
        self._refresh_environment(force=True)
        self._state = self._snapshot(np.zeros(3), {})

    # --- environment ------------------------------------------------------------------------

    def field_eci_t(self, t: float, r_eci_m: np.ndarray) -> np.ndarray:
        """Truth geomagnetic field at ``r_eci_m`` (TEME, m) and time ``t``, tesla, TEME."""
        return self.field_model.field_teme_t(np.array([t]), np.atleast_2d(r_eci_m))[0]

    def _position_velocity(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The orbit at ``t``; a step asks for one instant up to three times (its start,
        the environment, the state it returns), the orbit is evaluated once."""
        r, v = self._pv.get(t, lambda: self.orbit.position_velocity(t))
        return r.copy(), v.copy()

    def _interpolated_field(self, t: float) -> np.ndarray:
        return self._field.get(t, lambda: self.field_model.at(t))

    def _body_from_inertial(self) -> np.ndarray:
        """The body's attitude matrix now."""
        return self._a.get(self.body.q.tolist(), lambda: body_from_inertial(self.body.q))

    def _eclipse_fraction(self, r: np.ndarray) -> float:
        """The visible fraction of the Sun now (``r``: the orbit's position now; the Sun
        the one refreshed at ``_env_t``)."""
        return self._fraction.get(
            (self.t, self._env_t),
            lambda: eclipse_fraction(r, self._sun_eci, self._sun_distance),
        )

    def _sun_knot(self, t: float) -> np.ndarray:
        _, v = self.orbit.position_velocity(t)
        direction, distance = sun_position_teme(t, v)
        return np.array([*direction, distance])

    def _sun(self, t: float, v: np.ndarray) -> tuple[np.ndarray, float]:
        """The apparent Sun, at ``t`` or linearly between knots ``sun_interval_s`` apart
        (the direction turns 0.04″/s, the satellite's aberration a few 0.01″ per 10 s)."""
        if self._sun_knots is None:
            return sun_position_teme(t, v)
        sun = self._sun_knots.at(t)
        return sun[:3] / norm(sun[:3]), float(sun[3])

    def _refresh_environment(self, force: bool = False) -> None:
        step = self.config.environment_interval_s
        if not force and self._env_t is not None and self.t < self._env_t + step - 1e-9:
            return
        self._env_t = self.t
        r, v = self._position_velocity(self.t)
        self._sun_eci, self._sun_distance = self._sun(self.t, v)
        self._flux = solar_flux(self._sun_distance)
        self._albedo = np.zeros(6)
        if self.config.albedo_enabled:
            m = teme_to_earth_fixed(self.t)
            normals_ecef = (m @ self._body_from_inertial().T @ FACE_NORMALS.T).T
            self._albedo = self.albedo_model.irradiance(
                m @ r, m @ self._sun_eci, self._flux, normals_ecef,
                self.t - self.config.start_unix,
            )  # fmt: skip

    # --- stepping ---------------------------------------------------------------------------

    def step(
        self,
        dt: float,
        coil_dipole_am2: np.ndarray | None = None,
        wheel_torque_nm: np.ndarray | None = None,
    ) -> WorldState:
        """Advance ``dt`` seconds with the coil dipole (SCB, A·m²) and the wheel motor
        torque (N·m, only with ``reaction_wheels``) held; return the state.

        Wheels (eq. 5.11–5.13): the motor torque spins the wheels up, ``ḣ = τ_motor``, and
        acts on the body as ``N_c = −τ_motor``; the wheels' momentum adds the gyroscopic
        coupling ``−ω × h`` of eq. 5.12, integrated with the body in the RK4 step."""
        c = self.config
        coil, motor, n, h = step_inputs(c, dt, coil_dipole_am2, wheel_torque_nm)
        torques: dict[str, np.ndarray] = {}
        for _ in range(n):
            r, v = self._position_velocity(self.t)
            a = self._body_from_inertial()
            fraction = self._eclipse_fraction(r)
            torque, torques = self._torques(coil, r, v, a, fraction)
            hw = None
            if c.reaction_wheels:
                torques["wheels"] = -motor
                torque = torque - motor
                hw = self.wheel_momentum + 0.5 * h * motor  # mid-step
            self._thermal_step(h, r, a, fraction)
            self.body.step(h, torque, hw)
            if c.reaction_wheels:
                self.wheel_momentum = self.wheel_momentum + motor * h
            self.t += h
            self._refresh_environment()
        self._state = self._snapshot(coil, torques)
        return self._state

    def state(self) -> WorldState:
        return self._state

    def _torques(
        self, coil: np.ndarray, r: np.ndarray, v: np.ndarray, a: np.ndarray, fraction: float
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        c = self.config
        b_body = a @ self._interpolated_field(self.t)
        t: dict[str, np.ndarray] = {
            "magnetic": cross(self._coil_gain * coil + self._residual, b_body)
        }
        if c.gravity_gradient:
            t["gravity_gradient"] = gravity_gradient_torque(a @ r, self.body.inertia)
        if c.solar_radiation and fraction > 0:
            pressure = SOLAR_PRESSURE_1AU_N_M2 * (AU_M / self._sun_distance) ** 2 * fraction
            t["solar_radiation"] = self.surface.solar_radiation_torque(a @ self._sun_eci, pressure)
        if c.aerodynamic:
            v_rel = v - cross(np.array([0.0, 0.0, EARTH_ROTATION_RAD_S]), r)
            density = exponential_density(float(norm(r)) - EARTH_RADIUS_M)
            t["aerodynamic"] = self.surface.aerodynamic_torque(a @ v_rel, density)
        return sum(t.values()), t

    def _thermal_step(self, h: float, r: np.ndarray, a: np.ndarray, fraction: float) -> None:
        direct = self._flux * fraction * np.maximum(FACE_NORMALS @ (a @ self._sun_eci), 0.0)
        distance = float(norm(r))
        nadir_body = -(a @ r) / distance
        view = (EARTH_RADIUS_M / distance) ** 2 * np.maximum(FACE_NORMALS @ nadir_body, 0.0)
        self.thermal.step(h, direct + self._albedo, view)

    def _snapshot(self, coil: np.ndarray, torques: dict[str, np.ndarray]) -> WorldState:
        r, v = self._position_velocity(self.t)
        a = self._body_from_inertial()
        b_eci = self._interpolated_field(self.t)
        fraction = self._eclipse_fraction(r)
        return WorldState(
            t=self.t,
            r_eci_m=r,
            v_eci_m_s=v,
            q=self.body.q.copy(),
            w_body=self.body.w.copy(),
            b_eci_t=b_eci,
            b_body_t=a @ b_eci,
            sun_eci=self._sun_eci,
            sun_body=a @ self._sun_eci,
            sun_distance_m=self._sun_distance,
            eclipse_fraction=fraction,
            solar_irradiance_w_m2=self._flux * fraction,
            albedo_w_m2=self._albedo.copy(),
            face_temperature_c=self.thermal.temperatures_c.copy(),
            torques=torques,
        )
