"""Measurement processing (S3): raw housekeeping counts to physical values and vectors.

Every step is a small function next to the equation it implements; :func:`process`
chains them for one housekeeping frame. Blacklisted sensors (S2.2) are left out and the
vectors rebuilt from what remains; each vector carries a validity flag and the reason
when it is not valid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from flightsw import constants as k
from flightsw.ads.config import ProcessingConfig
from flightsw.ads.models.albedo import albedo_visible
from flightsw.vec import norm
from hal.icd import board as hw
from hal.icd.protocol import Housekeeping, Mode

# Solar panels (S1.4) sit on the five faces other than +X, the camera face: panel i lies
# on the face of sun sensor PANEL_FACES[i].
PANEL_FACES = (1, 2, 3, 4, 5)


@dataclass(frozen=True)
class VectorMeasurement:
    """A unit vector in SCB, or the reason there is none."""

    vector: np.ndarray | None
    reason: str = ""
    degraded: str = ""  # built with a substitute (e.g. a solar panel for a sun sensor)

    @property
    def valid(self) -> bool:
        return self.vector is not None


@dataclass(frozen=True)
class Measurements:
    temperatures_c: np.ndarray  # six sun-sensor temperatures (nan where unusable)
    sun_currents_a: np.ndarray  # calibrated, temperature-compensated (nan: unusable)
    sun: VectorMeasurement
    field_body_t: np.ndarray | None  # calibrated field in SCB, tesla
    field: VectorMeasurement
    eclipse: bool
    albedo_visible: bool
    notes: tuple[str, ...] = ()
    # With a sun sensor missing: the sun components the sensors do measure (units of full
    # sun, nan where unknown), for a filter to use instead of a rebuilt vector.
    sun_partial: np.ndarray | None = None


# --- S3.1 temperatures ----------------------------------------------------------------------


def steinhart_hart_c(resistance_ohm: np.ndarray) -> np.ndarray:
    """Eq. 5.3: ``T = 1 / (A + B ln R + C (ln R)³) − 273.15``."""
    ln_r = np.log(resistance_ohm)
    return (
        1.0 / (k.STEINHART_HART_A + k.STEINHART_HART_B * ln_r + k.STEINHART_HART_C * ln_r**3)
        - 273.15
    )


def temperatures_c(counts: np.ndarray, offset_c: float) -> np.ndarray:
    """S3.1: thermistor counts to °C, with the calibration offset of §5.3.4."""
    t = steinhart_hart_c(hw.thermistor_chain_ohm(hw.counts_to_volts(counts))) + offset_c
    return np.where((t > -60) & (t < 100), t, np.nan)  # outside: no thermistor answers so


# --- S3.2-S3.4 sun sensors and solar panels ----------------------------------------------------


def _finite_or_zero(x) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.where(np.isnan(x), 0.0, x)


def sun_sensor_currents_a(counts: np.ndarray) -> np.ndarray:
    """Zero-bias amplifier of §5.2.3 inverted: 0-5 V is 0-1.7 mA."""
    return hw.sun_amplifier_amps(hw.counts_to_volts(counts))


def calibrate(currents_a: np.ndarray, factors: tuple[float, ...]) -> np.ndarray:
    """S3.2 / S3.3: per-sensor photo-sensitivity factors."""
    return np.asarray(currents_a) * np.asarray(factors)


def temperature_compensate(currents_a: np.ndarray, temperatures: np.ndarray) -> np.ndarray:
    """S3.4: undo the −0.233 %/°C of §5.2.2, ``I₂₅ = I / (1 + TC (T − 25))``. A sensor
    whose temperature is unknown is left uncompensated."""
    dt = _finite_or_zero(np.asarray(temperatures) - k.SUN_REFERENCE_TEMPERATURE_C)
    return np.asarray(currents_a) / (1.0 + k.SUN_TEMPERATURE_COEFFICIENT * dt)


def full_sun_current_a(sun_distance_au: float = 1.0) -> float:
    """Short-circuit current of a sensor facing the Sun squarely (1361 W/m² at 1 AU)."""
    return k.SUN_SHORT_CIRCUIT_A * 1361.0 / sun_distance_au**2 / k.SOLAR_FLUX_MAX_W_M2


# --- S3.6 sun vector ---------------------------------------------------------------------------

# Below this fraction of full sun the response is not inverted but scaled: a face reading
# nothing may be dark or just past the angle where the sensor stops responding.
RESPONSE_INVERSION_MIN = 0.1


@lru_cache(maxsize=4)
def _response_table(cosine_error_deg: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(reading, cos θ) of a sensor whose incidence θ reads as θ + a·sin 2θ, readings
    increasing (the response is monotonic while |a| < 28°), and the factor that scales
    readings below :data:`RESPONSE_INVERSION_MIN`."""
    theta = np.linspace(0.0, math.pi / 2, 1801)
    seen = np.minimum(theta + math.radians(cosine_error_deg) * np.sin(2 * theta), math.pi / 2)
    reading, cos_theta = np.cos(seen)[::-1].copy(), np.cos(theta)[::-1].copy()
    low = RESPONSE_INVERSION_MIN
    return reading, cos_theta, float(np.interp(low, reading, cos_theta)) / low


def invert_angular_response(
    face_currents_a: np.ndarray, full_sun_a: float, cosine_error_deg: float
) -> np.ndarray:
    """The currents an ideal cosine sensor would give, from what sensors with the measured
    angular response read (``δ(θ) = a·sin 2θ``, ground calibration): ``cos θ`` is found
    from the reading ``cos(θ + δ(θ))`` by the calibration table. Faces below
    :data:`RESPONSE_INVERSION_MIN` of full sun are scaled by the factor at that level."""
    if cosine_error_deg == 0.0:
        return face_currents_a
    reading, cos_theta, at_low = _response_table(cosine_error_deg)
    c = np.asarray(face_currents_a, dtype=float) / full_sun_a
    ideal = np.where(c < RESPONSE_INVERSION_MIN, c * at_low, np.interp(c, reading, cos_theta))
    ideal = np.where(c > 1.0, c, ideal)  # square on (δ(0) = 0), or brighter than full sun
    return np.where(np.isfinite(c), ideal, c) * full_sun_a


REBUILT_AXIS_MIN = 0.5  # of full sun: the smallest component rebuilt for a missing face
# A face read alone must leave the vector within this fraction of the full-sun magnitude.
SINGLE_FACE_MAGNITUDE_TOLERANCE = 0.2


def sun_vector_body(
    face_currents_a: np.ndarray, available: np.ndarray, full_sun_a: float
) -> VectorMeasurement:
    """S3.6: ``s ∝ [I₁ − I₂, I₃ − I₄, I₅ − I₆]`` for cosine sensors on ±X, ±Y, ±Z.

    With one sensor of an opposite pair unavailable, the axis comes from the other one
    when it is lit; when it is dark, the light must fall on the missing face, and that
    component is rebuilt from the full-sun magnitude: ``s_i² = I_full² − Σ_{j≠i} s_j²``.
    A present face lit only a little may be seeing the Earth's albedo while the Sun is on
    the missing one: when taking it leaves the vector far short of the full-sun magnitude
    and the rebuilt component would be large, the light is put on the missing face.
    """
    components = np.zeros(3)
    unknown = []
    single: tuple[int, float] | None = None  # (axis, sign of the missing face) of a face read alone
    for axis in range(3):
        plus, minus = 2 * axis, 2 * axis + 1
        have_p, have_m = bool(available[plus]), bool(available[minus])
        ip, im = face_currents_a[plus], face_currents_a[minus]
        if have_p and have_m:
            components[axis] = ip - im
        elif have_p or have_m:
            present, sign = (ip, 1.0) if have_p else (im, -1.0)
            if present > 0.05 * full_sun_a:
                components[axis] = sign * present
                single = (axis, -sign)
            else:
                unknown.append((axis, -sign))
        else:
            unknown.append((axis, 0.0))
    if len(unknown) > 1 or (unknown and unknown[0][1] == 0.0):
        return VectorMeasurement(None, f"sun sensors missing on axes {[u[0] for u in unknown]}")
    degraded = ""
    if not unknown and single is not None:
        axis, missing_sign = single
        others = float(components @ components) - components[axis] ** 2
        taken = math.sqrt(float(components @ components))
        alternative = math.sqrt(max(0.0, full_sun_a**2 - others))
        if (
            abs(taken - full_sun_a) > SINGLE_FACE_MAGNITUDE_TOLERANCE * full_sun_a
            and alternative >= REBUILT_AXIS_MIN * full_sun_a
            and abs(components[axis]) < alternative
        ):
            components[axis] = 0.0
            unknown.append((axis, missing_sign))
    if unknown:
        axis, sign = unknown[0]
        rest = float(components @ components)
        rebuilt = math.sqrt(max(0.0, full_sun_a**2 - rest))
        # ds = −r·dr/s: an error dr in what the other faces read (albedo, cosine error)
        # grows as the rebuilt component s shrinks. Below half of full sun (the Sun more
        # than 60° off the missing face) it would be a guess of tens of degrees.
        if rebuilt < REBUILT_AXIS_MIN * full_sun_a:
            return VectorMeasurement(
                None, f"axis {axis} cannot be rebuilt: the Sun is too far off its missing face"
            )
        components[axis] = sign * rebuilt
        degraded = f"axis {axis} rebuilt from the full-sun magnitude"
    magnitude = norm(components)
    if magnitude < 0.05 * full_sun_a:
        return VectorMeasurement(None, "too little light for a direction")
    return VectorMeasurement(components / magnitude, degraded=degraded)


def _lit_faces(face_currents_a: np.ndarray, available: np.ndarray) -> np.ndarray:
    """The currents with the lesser face of each read opposite pair set to 0: the Sun
    lights one face of a pair at most, and after the albedo correction the other reads
    only the model's error (``sun_lit_faces_only``)."""
    face = np.array(face_currents_a, dtype=float)
    for axis in range(3):
        plus, minus = 2 * axis, 2 * axis + 1
        if available[plus] and available[minus]:
            face[minus if face[plus] >= face[minus] else plus] = 0.0
    return face


def sun_components_partial(
    face_currents_a: np.ndarray, available: np.ndarray, full_sun_a: float
) -> np.ndarray | None:
    """The body sun components that the available faces measure, in units of full sun:
    ``I₊ − I₋`` where both faces are read; where one is missing, the other only when it is
    brightly lit (half of full sun: more than albedo can give), else unknown (nan). None
    unless at least two components are known."""
    z = np.full(3, np.nan)
    for axis in range(3):
        plus, minus = 2 * axis, 2 * axis + 1
        if available[plus] and available[minus]:
            z[axis] = (face_currents_a[plus] - face_currents_a[minus]) / full_sun_a
        elif available[plus] and face_currents_a[plus] > 0.5 * full_sun_a:
            z[axis] = face_currents_a[plus] / full_sun_a
        elif available[minus] and face_currents_a[minus] > 0.5 * full_sun_a:
            z[axis] = -face_currents_a[minus] / full_sun_a
    return z if np.count_nonzero(~np.isnan(z)) >= 2 else None


# --- S3.5 magnetometer ---------------------------------------------------------------------


def magnetometer_field_mag_t(
    counts: np.ndarray, scale: tuple[float, ...], offset_t: tuple[float, ...]
) -> np.ndarray:
    """S3.5: ``B = s·(c − 2048)·488 µG − o`` per axis (scale, hard-iron offset), in the
    magnetometer frame A, B, C."""
    raw = hw.counts_to_tesla(counts)
    return np.asarray(scale) * raw - np.asarray(offset_t)


def field_body_t(b_mag_t: np.ndarray) -> np.ndarray:
    """Mounting of §6.3.3 (DESIGN §6: the text, not eq. 6.4): ``B_scb = M B_mag``."""
    return hw.MAG_TO_SCB @ b_mag_t


# --- one frame ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class Readings:
    """One housekeeping frame in SI, calibrated (S3.1-S3.5), before any sensor is left out:
    the first stage of the ADS, done once per tick."""

    mode: Mode  # the PIC's mode when it sampled (which coils were driven)
    temperatures_c: np.ndarray  # six sun-sensor temperatures (nan where unusable)
    sun_currents_a: np.ndarray  # calibrated, temperature-compensated
    panel_currents_a: np.ndarray | None  # calibrated solar-panel currents from the DHCS
    field_mag_t: np.ndarray  # calibrated field in the magnetometer frame A, B, C
    coil_currents_a: np.ndarray  # measured mid-drive, X, Y, Z


def calibrate_frame(
    hk: Housekeeping, config: ProcessingConfig, panel_readings: np.ndarray | None = None
) -> Readings:
    """Counts to calibrated SI values. ``panel_readings``: the five solar-panel currents
    from the DHCS (S1.4, amperes), to stand in for blacklisted sun sensors (TS1.4)."""
    temps = temperatures_c(np.array(hk.temp), config.thermistor_offset_c)
    currents = calibrate(sun_sensor_currents_a(np.array(hk.sun)), config.sun_calibration)
    panels = None
    if panel_readings is not None:
        panels = calibrate(np.asarray(panel_readings, dtype=float), config.panel_calibration)
    return Readings(
        hk.mode,
        temps,
        temperature_compensate(currents, temps),
        panels,
        magnetometer_field_mag_t(np.array(hk.mag), config.mag_scale, config.mag_offset_t),
        hw.counts_to_amps(np.array(hk.current)),
    )


def process(
    hk: Housekeeping,
    config: ProcessingConfig,
    panel_readings: np.ndarray | None = None,
    albedo_currents_a: np.ndarray | None = None,
    **context,
) -> Measurements:
    """One housekeeping frame: :func:`calibrate_frame`, then :func:`measure` (``context``:
    its keyword arguments)."""
    readings = calibrate_frame(hk, config, panel_readings)
    return measure(readings, config, albedo_currents_a, **context)


def measure(
    readings: Readings,
    config: ProcessingConfig,
    albedo_currents_a: np.ndarray | None = None,
    sun_distance_au: float = 1.0,
    model_field_t: float | None = None,
    previous_field_body_t: np.ndarray | None = None,
    model_eclipse: bool | None = None,
) -> Measurements:
    """The measurement vectors of calibrated ``readings`` under ``config``'s blacklist (S2.2,
    S3.2-S3.6): cheap, so the ADS redoes it with a new albedo prediction or a sensor left out.

    ``albedo_currents_a``: predicted albedo current per face, subtracted before the sun
    vector is formed (the model correction). ``model_field_t``: the modelled field strength,
    to rebuild a blacklisted magnetometer axis, whose sign follows ``previous_field_body_t``.
    ``model_eclipse``: the on-board orbit and sun models' verdict, needed when blacklisted
    faces leave the sensors unable to tell darkness from a Sun shining on a face nobody
    reads.
    """
    bl = config.blacklist
    notes: list[str] = []
    temps = readings.temperatures_c
    currents = readings.sun_currents_a.copy()
    available = np.array([i not in bl.sun for i in range(6)])
    read_by_sensor = available.copy()
    panels = readings.panel_currents_a
    if panels is not None:
        for p_index, panel_face in enumerate(PANEL_FACES):
            if (
                not available[panel_face]
                and p_index not in bl.panel
                and np.isfinite(panels[p_index])
            ):
                currents[panel_face] = panels[p_index]  # TS1.4: the panel stands in
                available[panel_face] = True
                notes.append(f"solar panel {p_index + 1} replaces sun sensor {panel_face + 1}")
    currents = np.where(available, currents, np.nan)

    lit_sum = float(np.nansum(currents))
    dark = lit_sum < config.sunlight_threshold_a  # S2.8
    covered = bool(available.all())
    if covered:
        eclipse = dark
    elif model_eclipse is not None:
        eclipse = model_eclipse
    else:
        eclipse = False  # cannot be told; a dark reading then gives no sun vector below
    seen_albedo = albedo_visible(_finite_or_zero(currents), available, config.lit_threshold_a)
    face = _finite_or_zero(currents)
    if albedo_currents_a is not None:
        face = np.clip(face - albedo_currents_a, 0.0, None)
    full_sun = full_sun_current_a(sun_distance_au)
    if config.sun_cosine_error_deg and available.all():
        # The calibrated response is the sun sensors'; a solar panel standing in keeps its own.
        # With a face missing its component is rebuilt from the full-sun magnitude, and there
        # the inversion was measured to do harm (docs/sun_sensor_response.md): full sets only.
        inverted = invert_angular_response(face, full_sun, config.sun_cosine_error_deg)
        face = np.where(read_by_sensor, inverted, face)
    if albedo_currents_a is not None and config.sun_lit_faces_only:
        face = _lit_faces(face, available)
    if eclipse:
        sun = VectorMeasurement(None, "eclipse: summed sun signal below the sunlight threshold")
    elif dark and not covered and model_eclipse is None:
        sun = VectorMeasurement(
            None, "the sun may be on a face whose sensor is missing; no eclipse model given"
        )
    else:
        sun = sun_vector_body(face, available, full_sun)
    partial = None
    if not available.all() and not eclipse and not (dark and model_eclipse is None):
        partial = sun_components_partial(face, available, full_sun)

    b_mag = readings.field_mag_t
    b_body: np.ndarray | None
    if bl.mag:
        b_body, field_meas = _field_without(b_mag, bl.mag, model_field_t, previous_field_body_t)
    else:
        b_body = field_body_t(b_mag)
        magnitude = norm(b_body)
        field_meas = (
            VectorMeasurement(b_body / magnitude)
            if magnitude > 1e-7
            else VectorMeasurement(None, f"field of {magnitude * 1e9:.0f} nT is implausibly weak")
        )
    return Measurements(
        temps, currents, sun, b_body, field_meas, eclipse, seen_albedo, tuple(notes), partial
    )


def _field_without(
    b_mag: np.ndarray,
    missing: frozenset[int],
    model_field_t: float | None,
    previous: np.ndarray | None,
) -> tuple[np.ndarray | None, VectorMeasurement]:
    if len(missing) > 1:
        return None, VectorMeasurement(None, f"magnetometer axes {sorted(missing)} blacklisted")
    if model_field_t is None or previous is None:
        return None, VectorMeasurement(
            None,
            "a magnetometer axis is blacklisted and there is "
            "no model strength and previous field to rebuild it",
        )
    axis = next(iter(missing))
    b = b_mag.copy()
    b[axis] = 0.0
    magnitude = math.sqrt(max(0.0, model_field_t**2 - float(b @ b)))
    previous_mag = hw.MAG_TO_SCB.T @ previous
    b[axis] = math.copysign(magnitude, previous_mag[axis])
    body = field_body_t(b)
    return body, VectorMeasurement(
        body / norm(body), degraded=f"axis {axis} rebuilt from the model strength"
    )
