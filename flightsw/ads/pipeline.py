"""The ADS for one tick: housekeeping in, attitude and rate out (S3–S5).

    housekeeping ─► on-board models (orbit, frames, IGRF, Sun, eclipse, albedo)
                 ─► measurement processing ─► selector (deterministic / EKF) ─► estimate

The albedo model correction is evaluated at the attitude the ADS believed in at the last
tick: the one attitude the flight software has.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from flightsw.ads import plausibility, processing
from flightsw.ads.config import AlbedoCorrection, ProcessingConfig
from flightsw.ads.deterministic import DeterministicEstimator
from flightsw.ads.dynamics import (
    INERTIA_SCB,
    PRINCIPAL_INERTIA,
    SOLAR_PRESSURE_N_M2,
    Box,
    gravity_gradient_torque,
    inertia_tensor,
)
from flightsw.ads.ekf import EkfConfig, Mekf
from flightsw.ads.magcal import MagnetometerCalibration
from flightsw.ads.models import albedo, frames, igrf, sun
from flightsw.ads.models.igrf import truncation_error_deg
from flightsw.ads.models.orbit import Orbit
from flightsw.ads.models.timescales import decimal_year
from flightsw.ads.observations import KnownInputs, Observations
from flightsw.ads.quaternion import attitude_matrix
from flightsw.ads.selector import Estimate, Selector, SelectorConfig
from flightsw.constants import EARTH_RADIUS_M
from flightsw.vec import cross3, norm
from hal.icd import board as hw
from hal.icd.protocol import Housekeeping, Mode

# The PIC drives no coil in these modes (INIT's self-test pulses are momentary, FS turns
# the coils off). The current senses still read their noise and the half-count offset of
# the mid-scale code: taken for current, ~1e-4 A·m², ~2e-9 N·m in the field, ten times the
# gravity gradient, a random torque that would cost the EKF its trust in the dynamics.
COILS_OFF_MODES = frozenset({Mode.INIT, Mode.FS})
EARTH_SPIN_ECI = np.array([0.0, 0.0, frames.earth_rotation_rate()])  # rad/s


@dataclass(frozen=True)
class ReferenceVectors:
    r_eci_m: np.ndarray
    v_eci_m_s: np.ndarray
    field_eci_t: np.ndarray
    sun_eci: np.ndarray
    eclipse: bool
    sun_distance_au: float = 1.0
    ecef_from_eci: np.ndarray | None = None  # the Earth's rotation at the instant


@dataclass(frozen=True)
class AdsOutput:
    estimate: Estimate
    measurements: processing.Measurements
    references: ReferenceVectors
    sun_reference: np.ndarray | None  # after the report correction, when it is on
    implausible: tuple[str, ...] = ()  # what the plausibility checks kept out, and why
    suspects: tuple[tuple[str, int], ...] = ()  # sensors they point at
    albedo_scale: float = 1.0  # how much brighter the Earth reads than the albedo model
    inertia: np.ndarray = field(default_factory=lambda: INERTIA_SCB)  # believed (SCB, kg·m²)


def reference_vectors(orbit: Orbit, unix_time: float, igrf_degree: int) -> ReferenceVectors:
    """S4: position, field and Sun in ECI (TEME), and a cylindrical-shadow eclipse."""
    r_km, v_km = orbit.position_velocity(unix_time)
    r = r_km * 1e3
    m = frames.teme_to_ecef(unix_time)
    b_ecef = igrf.field_ecef(m @ r, decimal_year(unix_time), igrf_degree) * 1e-9
    s = sun.sun_direction(unix_time)
    along = float(r @ s)
    eclipse = along < 0 and float(norm(r - along * s)) < EARTH_RADIUS_M
    return ReferenceVectors(
        r, v_km * 1e3, m.T @ b_ecef, s, eclipse, sun.sun_distance_au(unix_time), m
    )


def coil_torques_body(
    readings: processing.Readings,
    field_body_t: np.ndarray | None,
    residual_dipole_am2=(0.0, 0.0, 0.0),
    dipole_estimated: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 11.18: ``n = n·A·I × B`` with the measured coil currents and field, plus the
    satellite's own (ground-calibrated) residual dipole in the same field; and the coils'
    part whose gain error the EKF's narrow rate noise counts. The currents are sampled
    mid-drive; the coils are off in the magnetometer window, so the mean dipole over the
    second is that times :data:`~flightsw.constants.COIL_DRIVEN_FRACTION`.

    ``dipole_estimated``: the EKF's dipole states carry what calibration left of the
    dipole. The PIC's laws cancel the calibrated dipole with the coils, so most of what
    they drive is a constant ``−m_cal``, and a gain error on it is a constant dipole
    error, which those states carry (a gain estimated beside them learnt wrong, sun
    pointing 2026-12-24): the part counted is then the coils' torque beyond cancelling
    it, ``(m_coils + m_cal) × B``."""
    if field_body_t is None:
        return np.zeros(3), np.zeros(3)
    dipole = np.asarray(residual_dipole_am2, dtype=float)
    coils = counted = np.zeros(3)
    if readings.mode not in COILS_OFF_MODES:
        coils = hw.COIL_DRIVEN_FRACTION * hw.COIL_TURNS * hw.COIL_AREA_M2 * readings.coil_currents_a
        counted = coils + dipole if dipole_estimated else coils
        dipole = dipole + coils
    return cross3(dipole, field_body_t), cross3(counted, field_body_t)


def _with_excluded(config: ProcessingConfig, sensors) -> ProcessingConfig:
    """``config`` with ``sensors`` (("sun", i) / ("mag", i)) added to its blacklist."""
    bl = config.blacklist
    sun = bl.sun | {i for kind, i in sensors if kind == "sun"}
    mag = bl.mag | {i for kind, i in sensors if kind == "mag"}
    return dataclasses.replace(config, blacklist=dataclasses.replace(bl, sun=sun, mag=mag))


def sensor_family_lost(config: ProcessingConfig) -> str | None:
    """The sensor family the blacklist leaves unable to give its vector, if any: two or
    more magnetometer axes (one is rebuilt from the model strength), or both faces of one
    axis with neither sensor nor solar panel (one missing face is rebuilt from the full-sun
    magnitude, a pair is not)."""
    bl = config.blacklist
    if len(bl.mag) >= 2:
        return "magnetometer"

    def face_lost(face: int) -> bool:
        panel = processing.PANEL_FACES.index(face) if face in processing.PANEL_FACES else None
        return face in bl.sun and (panel is None or panel in bl.panel)

    if any(face_lost(2 * axis) and face_lost(2 * axis + 1) for axis in range(3)):
        return "sun sensors"
    return None


def believed_inertia(config: ProcessingConfig) -> np.ndarray:
    """The inertia the flight software flies with (SCB, kg·m²): ground's measurement
    (``inertia_kg_m2``) or the design's."""
    if config.inertia_kg_m2 is None:
        return INERTIA_SCB
    j = inertia_tensor(config.inertia_kg_m2)
    j.flags.writeable = False
    return j


def filter_settings(
    config: ProcessingConfig, ekf_config: EkfConfig | None = None
) -> tuple[EkfConfig, float]:
    """What a selector is built from: the EKF's tuning and the deterministic sun weight,
    following the configured errors: ``a_i ∝ 1/σ_i²`` (Markley's weights) and ``R =
    diag(σ_b², σ_s²)`` (eq. 11.32); the rate process noise of Q (eq. 11.31) grows by the
    unmodelled torque's ``(σ_τ/J_min)²``, by the eclipse torque's once the filter has
    settled with the Sun out of view, or by the settled torque's once it has settled at all
    (and, with ``settled_torque_after_s``, has stayed settled that long)."""
    sb, ss = math.radians(config.field_sigma()), math.radians(config.sun_sigma_deg)
    sun_weight = (1 / ss**2) / (1 / sb**2 + 1 / ss**2)
    base = ekf_config or EkfConfig()
    if config.inertia_kg_m2 is None:  # the design's smallest moment as printed (eq. 6.2)
        j_min = float(np.min(PRINCIPAL_INERTIA))
    else:
        j_min = float(np.linalg.eigvalsh(believed_inertia(config))[0])
    q_rate = base.q_rate + (config.unmodelled_torque_nm / j_min) ** 2
    q_rate_eclipse = None
    if config.eclipse_torque_nm is not None:
        q_rate_eclipse = base.q_rate + (config.eclipse_torque_nm / j_min) ** 2
    q_rate_settled = None
    if config.settled_torque_nm is not None:
        q_rate_settled = base.q_rate + (config.settled_torque_nm / j_min) ** 2
    q_dipole = base.q_residual_dipole
    if config.residual_dipole_drift_am2 is not None:  # a random walk: its variance an hour
        q_dipole = config.residual_dipole_drift_am2**2 / 3600.0
    ekf = EkfConfig(
        **{
            **base.__dict__,
            "sigma_field": sb,
            "sigma_sun": ss,
            "q_rate": q_rate,
            "q_rate_eclipse": q_rate_eclipse,
            "q_rate_settled": q_rate_settled,
            "narrow_after_settled_s": config.settled_torque_after_s,
            "estimate_residual_dipole": config.estimate_residual_dipole,
            "estimate_centre_of_mass": config.estimate_centre_of_mass,
            "estimate_inertia": config.estimate_inertia,
            "inertia_scale_held": config.inertia_scale_held,
            "p0_inertia": config.inertia_uncertainty**2,
            "p0_residual_dipole": config.residual_dipole_sigma_am2**2,
            "q_residual_dipole": q_dipole,
            "estimate_mag_alignment": config.estimate_mag_alignment,
            "p0_mag_alignment": math.radians(config.mag_alignment_uncertainty_deg) ** 2,
            "coil_gain_sigma": config.coil_gain_sigma,
        }
    )
    return ekf, min(0.95, max(0.05, sun_weight))


def selector_inputs(config: ProcessingConfig) -> tuple:
    """Everything of ``config`` that a selector is built from (and reads only then): when
    an upload changes any of it, the running selector is not what the upload says."""
    return (*filter_settings(config), config.inertia_kg_m2, config.operation)


def build_selector(
    config: ProcessingConfig,
    selector_config: SelectorConfig | None = None,
    ekf_config: EkfConfig | None = None,
) -> Selector:
    """A selector built from :func:`filter_settings` and the believed inertia."""
    ekf, sun_weight = filter_settings(config, ekf_config)
    return Selector(
        selector_config or SelectorConfig(operation=config.operation),
        Mekf(ekf, believed_inertia(config)),
        DeterministicEstimator(sun_weight=sun_weight),
    )


class AttitudeDetermination:
    """Everything the ADS does in one tick, wired once."""

    def __init__(
        self, config: ProcessingConfig, orbit: Orbit, selector: Selector | None = None
    ) -> None:
        self.albedo_scale = albedo.AlbedoScale(config.albedo_scale_time_s)
        self.mag_calibration = MagnetometerCalibration()
        self.sun_gains = albedo.SunSensorGains()
        self.config = config
        self.orbit = orbit
        self.selector = selector or build_selector(config)
        self._last_field_body: np.ndarray | None = None
        self._last_t: float | None = None
        self._last_measurements: processing.Measurements | None = None
        self._converged = False  # the EKF had converged at the last tick
        self.implausible_ticks = 0

    @property
    def config(self) -> ProcessingConfig:
        return self._config

    @config.setter
    def config(self, config: ProcessingConfig) -> None:
        """A new configuration (an upload): what its blacklist leaves of the sensors is
        judged here, once, not every tick."""
        self._config = config
        self.inertia = believed_inertia(config)
        self.albedo_scale.time_constant_s = config.albedo_scale_time_s
        self._family_lost = sensor_family_lost(config)
        # the on-board IGRF's truncation: what of the strength the calibration may not fit
        self.mag_calibration.model_fraction = math.radians(truncation_error_deg(config.igrf_degree))
        self._box = Box(config.satellite_size_m, config.surface_specular)

    def _predicted_albedo(self, refs: ReferenceVectors, body_from_eci) -> np.ndarray | None:
        """The albedo current on each face at ``body_from_eci`` (A of an attitude), when the
        model correction is on, at the model's reflectivity (:attr:`albedo_scale` applies
        what the sensors have shown of it)."""
        c = self.config
        if c.albedo_correction is not AlbedoCorrection.MODEL or body_from_eci is None:
            return None
        if refs.eclipse:
            return None
        reflectivity: float | Callable[[np.ndarray], np.ndarray] = c.albedo_reflectivity
        if c.albedo_map and refs.ecef_from_eci is not None:
            reflectivity = albedo.map_reflectivity(refs.ecef_from_eci)
        return albedo.predicted_albedo_currents_a(
            refs.r_eci_m, refs.sun_eci, body_from_eci, reflectivity
        )

    def _albedo_sigma(self, predicted_albedo: np.ndarray | None, full_sun_a: float) -> float:
        """1σ of what the albedo leaves in the sun vector (rad): the predicted albedo's part
        of the vector (opposite faces' differences, units of full sun) times how well the
        Earth's reflectivity is known."""
        if predicted_albedo is None or full_sun_a <= 0:
            return 0.0
        p = np.asarray(predicted_albedo, dtype=float)
        part = np.array([p[0] - p[1], p[2] - p[3], p[4] - p[5]]) / full_sun_a
        return self.config.albedo_uncertainty * float(norm(part))

    def _measure(self, readings, refs, predicted_albedo, config=None):
        """The measurement vectors with ``predicted_albedo`` removed."""
        c = config or self.config
        return processing.measure(
            readings,
            c,
            predicted_albedo,
            sun_distance_au=refs.sun_distance_au,
            model_field_t=float(norm(refs.field_eci_t)),
            previous_field_body_t=self._last_field_body,
            model_eclipse=refs.eclipse,
        )

    def _isolate(
        self, m, refs: ReferenceVectors, a_believed: np.ndarray, predicted_albedo, full_sun_a
    ):
        """The one sensor (if any) that disagrees with the converged filter's prediction:
        sun currents from the predicted Sun direction and albedo, field components from
        the model field at the believed attitude."""
        expected_sun = None
        if not refs.eclipse:
            cos = np.clip(hw.SUN_SENSOR_NORMALS_SCB @ (a_believed @ refs.sun_eci), 0.0, None)
            expected_sun = full_sun_a * cos
            if predicted_albedo is not None:
                expected_sun = expected_sun + predicted_albedo
        expected_field = hw.MAG_TO_SCB.T @ (a_believed @ refs.field_eci_t)
        return plausibility.isolate_single_fault(
            m, expected_sun, expected_field, full_sun_a=full_sun_a
        )

    def tick(
        self,
        unix_time: float,
        hk: Housekeeping,
        panel_readings=None,
        actuator_torque_body: np.ndarray | None = None,
    ) -> AdsOutput:
        """One tick. ``actuator_torque_body``: torque of actuators the housekeeping does
        not report (reaction wheels), over the interval since the last tick, N·m."""
        c = self.config
        refs = reference_vectors(self.orbit, unix_time, c.igrf_degree)
        believed = self.selector.believed_attitude
        a_believed = None if believed is None else attitude_matrix(believed)
        albedo_model = self._predicted_albedo(refs, a_believed)  # at the model's reflectivity
        albedo_now = self.albedo_scale.apply(albedo_model)
        readings = processing.calibrate_frame(hk, c, panel_readings)  # counts to SI, once
        if c.mag_calibration:  # on-board, attitude-independent (flightsw.ads.magcal)
            if not c.blacklist.mag:
                self.mag_calibration.add(readings.field_mag_t, float(norm(refs.field_eci_t)))
            readings = dataclasses.replace(
                readings, field_mag_t=self.mag_calibration.apply(readings.field_mag_t)
            )
        sun_uncalibrated = readings.sun_currents_a  # before the gains learnt on board
        if c.sun_gain_calibration:
            readings = dataclasses.replace(
                readings, sun_currents_a=self.sun_gains.apply(readings.sun_currents_a)
            )
        m = self._measure(readings, refs, albedo_now)
        if (
            believed is None
            and c.albedo_correction is AlbedoCorrection.MODEL
            and m.sun.valid
            and m.field.valid
        ):
            # No attitude to predict the albedo at yet: solve once without, then again
            # with the albedo predicted at that first solution.
            try:
                first = self.selector.deterministic.solve(
                    m.field.vector, m.sun.vector, refs.field_eci_t, refs.sun_eci
                )
                albedo_first = self.albedo_scale.apply(
                    self._predicted_albedo(refs, attitude_matrix(first))
                )
                m = self._measure(readings, refs, albedo_first)
            except ValueError:
                pass
        dt = 1.0 if self._last_t is None else unix_time - self._last_t
        model_field = float(norm(refs.field_eci_t))
        field_ref = refs.field_eci_t / model_field
        full_sun = processing.full_sun_current_a(refs.sun_distance_au)
        isolated: tuple[tuple[str, int], ...] = ()
        if c.plausibility and a_believed is not None and self._converged:
            isolated = self._isolate(m, refs, a_believed, albedo_now, full_sun)
            if isolated:  # leave the named sensors out of this tick, as a blacklist would
                m = self._measure(readings, refs, albedo_now, _with_excluded(c, isolated))
        model_angle = math.degrees(math.acos(max(-1.0, min(1.0, float(field_ref @ refs.sun_eci)))))
        verdict = plausibility.screen(
            hk, m, c, model_field, self._last_measurements, dt, isolated, model_angle, full_sun
        )
        m = verdict.measurements
        # The scale learns only at an attitude that is right: where the flown filter had
        # converged at the last tick (also while the acquisition bank still runs).
        if albedo_model is not None and m.sun.valid and self.selector.filter_converged:
            self.albedo_scale.update(
                m.sun_currents_a,
                albedo_model,
                a_believed @ refs.sun_eci,
                full_sun,
                dt,
            )
        if (
            c.sun_gain_calibration
            and a_believed is not None
            and m.sun.valid
            and not refs.eclipse
            and self.selector.filter_converged
        ):
            usable = np.isfinite(m.sun_currents_a)  # read, not black-listed or kept out
            self.sun_gains.update(
                np.where(usable, sun_uncalibrated, np.nan),
                a_believed @ refs.sun_eci,
                albedo_now,
                full_sun,
                c.sun_cosine_error_deg,
                dt,
            )
        self.implausible_ticks += bool(verdict.flags)
        self._last_measurements = m
        if m.field_body_t is not None:
            self._last_field_body = m.field_body_t
        sun_ref = refs.sun_eci
        if c.albedo_correction is AlbedoCorrection.REPORT and (
            m.albedo_visible or not c.albedo_auto_off
        ):
            sun_ref = albedo.report_correction(refs.sun_eci, refs.r_eci_m, c.albedo_fraction)
        self._last_t = unix_time
        if self._family_lost:
            self.selector.fall_back(unix_time, self._family_lost)
        field_for_torque = m.field_body_t
        if field_for_torque is None and a_believed is not None:  # kept out: the model's
            field_for_torque = a_believed @ refs.field_eci_t
        torque, coils = coil_torques_body(
            readings, field_for_torque, c.residual_dipole_am2, c.estimate_residual_dipole
        )
        if actuator_torque_body is not None:
            torque = torque + actuator_torque_body
        surface_force = None
        if a_believed is not None:  # gravity gradient is known too: the orbit gives r
            torque = torque + gravity_gradient_torque(a_believed @ refs.r_eci_m, self.inertia)
            if not refs.eclipse:  # and the solar pressure, the Sun's direction in the body
                surface_force = self._box.solar_radiation_force(
                    a_believed @ refs.sun_eci, SOLAR_PRESSURE_N_M2 / refs.sun_distance_au**2
                )  # about the centre of mass ground measured; the EKF adds its error's
                torque = torque + cross3(surface_force, c.centre_of_mass_m)
            if c.drag_density_kg_m3 > 0.0:  # and the drag, sunlit or not
                v_air = refs.v_eci_m_s - cross3(EARTH_SPIN_ECI, refs.r_eci_m)  # the air turns
                drag = self._box.aerodynamic_force(a_believed @ v_air, c.drag_density_kg_m3)
                torque = torque + cross3(drag, c.centre_of_mass_m)
                surface_force = drag if surface_force is None else surface_force + drag
        observations = Observations(
            m.field.vector,
            field_ref,
            m.sun.vector,
            sun_ref if m.sun.valid or m.sun_partial is not None else None,
            m.eclipse,
            m.field_body_t,
            m.sun_partial,
            self._albedo_sigma(albedo_now, full_sun) if m.sun.valid else 0.0,
        )
        estimate = self.selector.step(
            unix_time, dt, observations, KnownInputs(torque, surface_force, coils)
        )
        self._converged = estimate.ekf_converged
        return AdsOutput(
            estimate, m, refs, sun_ref, verdict.flags, verdict.suspects,
            self.albedo_scale.scale, self.inertia,
        )  # fmt: skip
