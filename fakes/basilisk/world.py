"""A truth world on Basilisk's physics, behind the interface of :class:`fakes.world.World`.

The same :class:`fakes.world.WorldConfig` (start, TLE, initial attitude and rates, the
satellite as built, which torques act, wheels or not) is flown by Basilisk's modules:

* the orbit and attitude: ``spacecraft`` (hub with the tensor about the centre of mass and
  the centre of mass's offset from the box's centre, RK4), Earth's gravity with J2 from
  the GGM03S file, started from the TLE's state (SGP4) at its epoch and flown by Basilisk
  to the start;
* the field: ``magneticFieldWMM`` (WMM2025, valid 2025.0–2030.0: the start must lie there);
  coils (× their gain) and the residual dipole through ``MtbEffector``;
* torques: ``GravityGradientEffector``, ``facetSRPDynamicEffector`` on the box's plates
  (absorbed, specular, diffuse), ``facetDragDynamicEffector`` in NRLMSISE-00
  (``msisAtmosphere``, a moderately active day: Ap 15, F10.7 150), each as the
  configuration asks;
* light: ``eclipse`` (conical), the ``albedo`` module on the CERES 1° map with one
  instrument per face (its output, the ratio of albedo to solar flux, times the solar
  flux at the satellite);
* wheels: ``reactionWheelStateEffector`` with three balanced wheels on SCB X, Y, Z.

The Sun and the Earth's orientation are written from :mod:`fakes.basilisk.ephemeris`
(no SPICE kernels here). What Basilisk has no module for is taken from the other world and
said so: the faces' temperatures (:class:`fakes.world.thermal.FaceThermalModel`, on
Basilisk's Sun, eclipse and albedo). The crustal and external field the other world adds
to IGRF (``field_error_nt``) and the day's clouds on the albedo map (``albedo_weather``)
are not flown: Basilisk's field is WMM's main field, its albedo the annual map.

The modules are not run by Basilisk's scheduler but updated in order each sub-step, so
that a step may end at any instant the firmware's seconds and the OBC's transactions
cut (the spacecraft integrates from its last call to the next, whatever the gap).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import import_module
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from sgp4.api import Satrec

from fakes.basilisk import ephemeris
from fakes.world.orbit import MAX_JUMP_S
from fakes.world.spacecraft import FACE_NORMALS
from fakes.world.thermal import FaceThermalModel
from fakes.world.vec import body_from_inertial
from fakes.world.world import WorldConfig, WorldState, step_inputs

DATA = Path(__file__).with_name("data")
WMM_FILE = DATA / "WMM2025.COF"
GRAVITY_FILE = DATA / "GGM03S-J2-only.txt"
ALBEDO_MAP = Path(__file__).parents[1] / "world" / "data" / "Earth_ALB_2018_CERES_All_1x1.csv"
WMM_VALID = (2025.0, 2030.0)
WHEEL_SPIN_INERTIA_KG_M2 = 1.0e-6  # a CubeSat wheel: 1 mN·m·s at ~9,500 rpm
ORBIT_ONLY_STEP_S = 10.0
SPACE_WEATHER_AP = 15.0  # a moderately active day: NRLMSISE-00's geomagnetic index ...
SPACE_WEATHER_F107 = 150.0  # ... and solar flux (sfu)  # the run from the TLE's epoch to the start
SOLAR_FLUX_1AU_W_M2 = 1361.0
AU_M = 149_597_870_700.0
NS = 1_000_000_000


class BasiliskUnavailable(ImportError):
    """``bsk`` is not installed (the ``basilisk`` extra)."""


_MODULES = {
    "messaging": "Basilisk.architecture.messaging",
    **{
        name: f"Basilisk.simulation.{name}"
        for name in (
            "spacecraft",
            "GravityGradientEffector",
            "MtbEffector",
            "albedo",
            "eclipse",
            "msisAtmosphere",
            "facetDragDynamicEffector",
            "facetSRPDynamicEffector",
            "magneticFieldWMM",
            "reactionWheelStateEffector",
        )
    },  # fmt: skip
    "simIncludeGravBody": "Basilisk.utilities.simIncludeGravBody",
    "simIncludeRW": "Basilisk.utilities.simIncludeRW",
    "rbk": "Basilisk.utilities.RigidBodyKinematics",
}


def _import() -> SimpleNamespace:
    """Basilisk's modules this world uses, by their names."""
    try:
        return SimpleNamespace(**{k: import_module(v) for k, v in _MODULES.items()})
    except ImportError as exc:
        raise BasiliskUnavailable(
            "the Basilisk world needs the 'basilisk' extra (pip install -e '.[basilisk]')"
        ) from exc


def _mrp_from_q(rbk, q) -> list[float]:
    """Our quaternion (ECI -> body, scalar last) as Basilisk's σ_BN (its EP: scalar first)."""
    x, y, z, w = (float(v) for v in q)
    return list(rbk.EP2MRP([w, x, y, z]))


def _q_from_mrp(rbk, sigma) -> np.ndarray:
    w, x, y, z = rbk.MRP2EP(np.asarray(sigma, dtype=float).reshape(3))
    return np.array([x, y, z, w])


@dataclass
class _Messages:
    """The messages this world writes (kept alive here: Basilisk holds only pointers)."""

    sun: object
    earth: object
    epoch: object
    mtb_params: object
    mtb_command: object
    wheel_command: object | None


class BasiliskWorld:
    """The simulated satellite and its surroundings, on Basilisk."""

    def __init__(self, config: WorldConfig | None = None) -> None:
        self.config = c = config or WorldConfig()
        self.bsk = bsk = _import()
        year = ephemeris.fractional_year(c.start_unix)
        if not WMM_VALID[0] <= year < WMM_VALID[1]:
            raise ValueError(
                f"the Basilisk world's field (WMM2025) is valid {WMM_VALID[0]:.0f}–"
                f"{WMM_VALID[1]:.0f}: a start in {year:.1f} is outside it"
            )
        if c.tle is None:
            from fakes.world.orbit import make_tle

            self.tle = make_tle(c.start_unix)  # the configuration's default orbit
        else:
            self.tle = c.tle
        craft = c.spacecraft
        self.spacecraft = craft
        self.t = c.start_unix
        self._ns = 0
        messaging = bsk.messaging
        self._coil_gain = np.asarray(craft.sensors.coil_gain, dtype=float)
        self._residual = np.asarray(craft.residual_dipole_am2, dtype=float)
        self.thermal = FaceThermalModel()

        # --- the hub -----------------------------------------------------------------
        sc = bsk.spacecraft.Spacecraft()
        sc.ModelTag = "cubesat"
        sc.hub.mHub = craft.mass_kg
        sc.hub.r_BcB_B = [[x] for x in craft.centre_of_mass_m]
        sc.hub.IHubPntBc_B = [list(row) for row in craft.inertia]
        r0, v0 = self._state_at_start(self.tle, c.start_unix)
        sc.hub.r_CN_NInit = [[x] for x in r0]
        sc.hub.v_CN_NInit = [[x] for x in v0]
        sc.hub.sigma_BNInit = [[x] for x in _mrp_from_q(bsk.rbk, c.q0)]
        sc.hub.omega_BN_BInit = [[x] for x in c.w0_rad_s]
        self.sc = sc

        # --- the Sun and the Earth ----------------------------------------------------
        earth_msg = messaging.SpicePlanetStateMsg()
        sun_msg = messaging.SpicePlanetStateMsg()
        grav = bsk.simIncludeGravBody.gravBodyFactory()
        earth = grav.createEarth()
        earth.isCentralBody = True
        earth.useSphericalHarmonicsGravityModel(str(GRAVITY_FILE), 2)
        earth.planetBodyInMsg.subscribeTo(earth_msg)
        grav.addBodiesTo(sc)
        self._grav = grav
        self._earth = earth
        start = datetime.fromtimestamp(c.start_unix, UTC)
        epoch = messaging.EpochMsgPayload()
        epoch.year, epoch.month, epoch.day = start.year, start.month, start.day
        epoch.hours, epoch.minutes = start.hour, start.minute
        epoch.seconds = start.second + start.microsecond / 1e6
        epoch_msg = messaging.EpochMsg().write(epoch)

        # --- environment ----------------------------------------------------------------
        self.field = bsk.magneticFieldWMM.MagneticFieldWMM()
        self.field.ModelTag = "WMM"
        self.field.configureWMMFile(str(WMM_FILE))
        self.field.epochInMsg.subscribeTo(epoch_msg)
        self.field.planetPosInMsg.subscribeTo(earth_msg)
        self.field.addSpacecraftToModel(sc.scStateOutMsg)
        self.shadow = bsk.eclipse.Eclipse()
        self.shadow.sunInMsg.subscribeTo(sun_msg)
        self.shadow.addPlanetToModel(earth_msg)
        self.shadow.addSpacecraftToModel(sc.scStateOutMsg)
        self.atmosphere = bsk.msisAtmosphere.MsisAtmosphere()
        self.atmosphere.ModelTag = "nrlmsise00"
        self.atmosphere.planetPosInMsg.subscribeTo(earth_msg)
        self.atmosphere.epochInMsg.subscribeTo(epoch_msg)
        self.atmosphere.addSpacecraftToModel(sc.scStateOutMsg)
        weather = []
        for k in range(23):  # 21 ap indices, then the two F10.7 (the order of msisAtmosphere)
            payload = messaging.SwDataMsgPayload()
            payload.dataValue = SPACE_WEATHER_AP if k < 21 else SPACE_WEATHER_F107
            weather.append(messaging.SwDataMsg().write(payload))
            self.atmosphere.swDataInMsgs[k].subscribeTo(weather[-1])
        self._weather = weather
        self.albedo = None
        self._albedo_t = -math.inf
        self._albedo_ratio = np.zeros(6)
        if c.albedo_enabled:
            alb = bsk.albedo.Albedo()
            alb.ModelTag = "albedo"
            alb.spacecraftStateInMsg.subscribeTo(sc.scStateOutMsg)
            alb.sunPositionInMsg.subscribeTo(sun_msg)
            if c.albedo_map is None:
                alb.addPlanetandAlbedoAverageModel(earth_msg, c.albedo_reflectivity, 90, 180)
            else:
                path = Path(c.albedo_map)
                alb.addPlanetandAlbedoDataModel(earth_msg, str(path.parent) + "/", path.name)
            for n in FACE_NORMALS:
                alb.addInstrumentConfig(math.radians(90.0), list(n), [0.0, 0.0, 0.0])
            self.albedo = alb

        # --- torques ---------------------------------------------------------------------
        mtb = bsk.MtbEffector.MtbEffector()
        mtb.ModelTag = "coils"
        params = messaging.MTBArrayConfigMsgPayload()
        params.numMTB = 3
        params.GtMatrix_B = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        params.maxMtbDipoles = [1e3, 1e3, 1e3]  # the board limits the coils, not Basilisk
        params_msg = messaging.MTBArrayConfigMsg().write(params)
        command_msg = messaging.MTBCmdMsg()
        mtb.mtbParamsInMsg.subscribeTo(params_msg)
        mtb.mtbCmdInMsg.subscribeTo(command_msg)
        mtb.magInMsg.subscribeTo(self.field.envOutMsgs[0])
        sc.addDynamicEffector(mtb)
        self.mtb = mtb
        self.effectors: dict[str, object] = {"magnetic": mtb}
        if c.gravity_gradient:
            gg = bsk.GravityGradientEffector.GravityGradientEffector()
            gg.ModelTag = "gravityGradient"
            gg.addPlanetName(earth.planetName)
            sc.addDynamicEffector(gg)
            self.effectors["gravity_gradient"] = gg
        if c.solar_radiation:
            srp = bsk.facetSRPDynamicEffector.FacetSRPDynamicEffector()
            srp.ModelTag = "srp"
            srp.setNumFacets(len(craft.faces))
            srp.setNumArticulatedFacets(0)
            for f in craft.faces:
                srp.addFacet(
                    f.area_m2, np.eye(3).tolist(), list(f.normal), [0.0, 0.0, 0.0],
                    list(f.centre_m), f.diffuse, f.specular,
                )  # fmt: skip
            srp.sunInMsg.subscribeTo(sun_msg)
            srp.sunEclipseInMsg.subscribeTo(self.shadow.eclipseOutMsgs[0])
            sc.addDynamicEffector(srp)
            self.effectors["solar_radiation"] = srp
        if c.aerodynamic:
            drag = bsk.facetDragDynamicEffector.FacetDragDynamicEffector()
            drag.ModelTag = "drag"
            for f in craft.faces:
                drag.addFacet(f.area_m2, craft.drag_coefficient, list(f.normal), list(f.centre_m))
            drag.atmoDensInMsg.subscribeTo(self.atmosphere.envOutMsgs[0])
            sc.addDynamicEffector(drag)
            self.effectors["aerodynamic"] = drag
        wheel_msg = None
        self.wheels = None
        if c.reaction_wheels:
            factory = bsk.simIncludeRW.rwFactory()
            for axis in np.eye(3):
                factory.create(
                    "custom", list(axis), Js=WHEEL_SPIN_INERTIA_KG_M2, Omega=0.0,
                    RWModel=messaging.BalancedWheels, u_max=1.0, maxMomentum=1.0,
                )  # fmt: skip
            wheels = bsk.reactionWheelStateEffector.ReactionWheelStateEffector()
            wheels.ModelTag = "wheels"
            factory.addToSpacecraft("wheels", wheels, sc)
            wheel_msg = messaging.ArrayMotorTorqueMsg()
            wheels.rwMotorCmdInMsg.subscribeTo(wheel_msg)
            self.wheels = wheels
            self._wheel_factory = factory
        self._msgs = _Messages(sun_msg, earth_msg, epoch_msg, params_msg, command_msg, wheel_msg)

        # --- start ---------------------------------------------------------------------
        self._write_bodies(c.start_unix)
        self._write_commands(np.zeros(3), np.zeros(3))
        modules = [sc, self.field, self.shadow, self.atmosphere, *self.effectors.values()]
        if self.albedo is not None:
            modules.append(self.albedo)
        if self.wheels is not None:
            modules.append(self.wheels)
        for m in modules:
            m.SelfInit()
        for m in modules:
            m.Reset(0)
        self._update_environment(0, albedo=True)
        self._state = self._snapshot({})

    # --- set-up -------------------------------------------------------------------------

    @staticmethod
    def _state_at_start(tle, start_unix: float) -> tuple[np.ndarray, np.ndarray]:
        """The TLE's state at its epoch (SGP4, TEME), flown by Basilisk's gravity to the
        start: the orbit a satellite on that TLE flies, not SGP4's."""
        satrec = Satrec.twoline2rv(*tle)
        epoch_unix = (satrec.jdsatepoch - ephemeris.UNIX_EPOCH_JD) * 86400.0 + (
            satrec.jdsatepochF * 86400.0
        )
        error, r, v = satrec.sgp4(satrec.jdsatepoch, satrec.jdsatepochF)
        if error:
            raise ValueError(f"SGP4 error {error} at the TLE's epoch")
        r, v = np.array(r) * 1e3, np.array(v) * 1e3
        gap = start_unix - epoch_unix
        if abs(gap) < 1e-3:
            return r, v
        if gap < 0:
            raise ValueError("the Basilisk world starts after its TLE's epoch only")
        if gap > MAX_JUMP_S:
            raise ValueError(
                f"the TLE's epoch is {gap / 86400:.0f} days before the start: the Basilisk "
                f"world flies its orbit from that epoch, at most {MAX_JUMP_S / 86400:.0f} "
                "days; give it a TLE of its start"
            )
        return _fly_orbit(r, v, epoch_unix, gap)

    # --- messages ------------------------------------------------------------------------

    def _write_bodies(self, t: float) -> None:
        messaging = self.bsk.messaging
        ns = self._ns
        sun = messaging.SpicePlanetStateMsgPayload()
        sun.PlanetName = "sun"
        sun.PositionVector = list(ephemeris.sun_teme_m(t))
        self._msgs.sun.write(sun, ns)
        earth = messaging.SpicePlanetStateMsgPayload()
        earth.PlanetName = "earth"
        earth.PositionVector = [0.0, 0.0, 0.0]
        m, m_dot = ephemeris.earth_fixed_from_teme(t)
        earth.J20002Pfix, earth.J20002Pfix_dot = m.tolist(), m_dot.tolist()
        self._msgs.earth.write(earth, ns)

    def _write_commands(self, coil: np.ndarray, motor: np.ndarray) -> None:
        messaging = self.bsk.messaging
        cmd = messaging.MTBCmdMsgPayload()
        cmd.mtbDipoleCmds = list(self._coil_gain * coil + self._residual)
        self._msgs.mtb_command.write(cmd, self._ns)
        if self._msgs.wheel_command is not None:
            wheel = messaging.ArrayMotorTorqueMsgPayload()
            wheel.motorTorque = list(motor)
            self._msgs.wheel_command.write(wheel, self._ns)

    def _update_environment(self, ns: int, albedo: bool) -> None:
        self.field.UpdateState(ns)
        self.shadow.UpdateState(ns)
        self.atmosphere.UpdateState(ns)
        for e in self.effectors.values():
            e.UpdateState(ns) if hasattr(e, "UpdateState") else None
        if albedo and self.albedo is not None:
            self.albedo.UpdateState(ns)
            self._albedo_t = self.t
            self._albedo_ratio = np.array(
                [self.albedo.albOutMsgs[i].read().albedoAtInstrument for i in range(6)]
            )  # of the solar flux, on each face: read once per update

    # --- stepping -------------------------------------------------------------------------

    @property
    def wheel_momentum(self) -> np.ndarray:
        """The wheels' angular momentum, SCB, N·m·s (0 without wheels)."""
        if self.wheels is None:
            return np.zeros(3)
        speeds = np.array(self.wheels.rwSpeedOutMsg.read().wheelSpeeds[:3])
        return WHEEL_SPIN_INERTIA_KG_M2 * speeds

    def step(
        self,
        dt: float,
        coil_dipole_am2: np.ndarray | None = None,
        wheel_torque_nm: np.ndarray | None = None,
    ) -> WorldState:
        """Advance ``dt`` seconds with the coil dipole (SCB, A·m²) and the wheel motor
        torque (N·m) held; return the state."""
        c = self.config
        coil, motor, n, h = step_inputs(c, dt, coil_dipole_am2, wheel_torque_nm)
        self._write_commands(coil, motor)
        if self.wheels is not None:
            self.wheels.UpdateState(self._ns)
        for _ in range(n):
            self._thermal_step(h, self._state)
            self.t += h
            self._ns = round((self.t - c.start_unix) * NS)
            self.sc.UpdateState(self._ns)
            self._write_bodies(self.t)
            due = self.t >= self._albedo_t + c.environment_interval_s - 1e-9
            self._update_environment(self._ns, albedo=due)
            if self.wheels is not None:
                self.wheels.UpdateState(self._ns)
            self._state = self._snapshot({})
        self._state.torques = self._torques()
        return self._state

    def state(self) -> WorldState:
        return self._state

    def _torques(self) -> dict[str, np.ndarray]:
        """Each effector's torque about the centre of mass (Basilisk's are about the box's
        centre B: ``τ_C = τ_B − c × F``)."""
        c = np.asarray(self.spacecraft.centre_of_mass_m, dtype=float)
        out = {}
        for name, e in self.effectors.items():
            tau = np.array(e.torqueExternalPntB_B, dtype=float).reshape(3)
            force = np.array(e.forceExternal_B, dtype=float).reshape(3)
            out[name] = tau - np.cross(c, force)
        return out

    def _sc_state(self):
        return self.sc.scStateOutMsg.read()

    def _thermal_step(self, h: float, s: WorldState) -> None:
        direct = s.solar_irradiance_w_m2 * np.maximum(FACE_NORMALS @ s.sun_body, 0.0)
        distance = float(np.linalg.norm(s.r_eci_m))
        nadir_body = -(body_from_inertial(s.q) @ s.r_eci_m) / distance
        earth_radius = 6_378_137.0
        view = (earth_radius / distance) ** 2 * np.maximum(FACE_NORMALS @ nadir_body, 0.0)
        self.thermal.step(h, direct + s.albedo_w_m2, view)

    def _snapshot(self, torques: dict[str, np.ndarray]) -> WorldState:
        st = self._sc_state()
        r = np.array(st.r_BN_N, dtype=float)
        v = np.array(st.v_BN_N, dtype=float)
        a = np.asarray(self.bsk.rbk.MRP2C(st.sigma_BN))
        sun_pos = np.array(self._msgs.sun.read().PositionVector, dtype=float) - r
        distance = float(np.linalg.norm(sun_pos))
        sun = sun_pos / distance
        fraction = float(self.shadow.eclipseOutMsgs[0].read().shadowFactor)  # 1: sunlit
        flux = SOLAR_FLUX_1AU_W_M2 * (AU_M / distance) ** 2
        b_eci = np.array(self.field.envOutMsgs[0].read().magField_N, dtype=float)
        albedo = flux * self._albedo_ratio
        return WorldState(
            t=self.t,
            r_eci_m=r,
            v_eci_m_s=v,
            q=_q_from_mrp(self.bsk.rbk, st.sigma_BN),
            w_body=np.array(st.omega_BN_B, dtype=float),
            b_eci_t=b_eci,
            b_body_t=a @ b_eci,
            sun_eci=sun,
            sun_body=a @ sun,
            sun_distance_m=distance,
            eclipse_fraction=fraction,
            solar_irradiance_w_m2=flux * fraction,
            albedo_w_m2=albedo,
            face_temperature_c=self.thermal.temperatures_c.copy(),
            torques=torques,
        )


def _fly_orbit(r: np.ndarray, v: np.ndarray, t0: float, duration: float):
    """Basilisk's point mass in J2 gravity from ``(r, v)`` at ``t0`` for ``duration`` s."""
    bsk = _import()
    messaging = bsk.messaging
    sc = bsk.spacecraft.Spacecraft()
    sc.hub.r_CN_NInit = [[x] for x in r]
    sc.hub.v_CN_NInit = [[x] for x in v]
    grav = bsk.simIncludeGravBody.gravBodyFactory()
    earth = grav.createEarth()
    earth.isCentralBody = True
    earth.useSphericalHarmonicsGravityModel(str(GRAVITY_FILE), 2)
    earth_msg = messaging.SpicePlanetStateMsg()
    earth.planetBodyInMsg.subscribeTo(earth_msg)
    grav.addBodiesTo(sc)
    payload = messaging.SpicePlanetStateMsgPayload()
    payload.PlanetName = "earth"

    def write(t: float, ns: int) -> None:
        payload.J20002Pfix = ephemeris.earth_fixed_from_teme(t)[0].tolist()
        earth_msg.write(payload, ns)

    write(t0, 0)
    sc.SelfInit()
    sc.Reset(0)
    n = max(1, math.ceil(duration / ORBIT_ONLY_STEP_S))
    h = duration / n
    for k in range(1, n + 1):
        ns = round(k * h * NS)
        sc.UpdateState(ns)
        write(t0 + k * h, ns)
    st = sc.scStateOutMsg.read()
    return np.array(st.r_BN_N, dtype=float), np.array(st.v_BN_N, dtype=float)
