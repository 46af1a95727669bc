"""Analog sensor front ends of the attitude board (ADS report ch. 5), physical in, volts out.

Each model takes physical quantities (sun direction and irradiance in SCB, albedo
irradiance per face, face temperatures, field in SCB, coil currents) and gives the voltage
at the ADC input, with the imperfections the report measured and a seeded random
generator, so the same seed gives the same volts. :class:`SensorFrontEnds` bundles them
into the :class:`hal.pic.board.AnalogInputs` the emulated PIC samples.

Faults (for the error-vector and reliability tests) are plain attributes: a stuck or
shorted sensor, a failed reference.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from hal.icd import board as hw
from hal.pic.board import Strap

if TYPE_CHECKING:
    from fakes.world.spacecraft import SensorTruth

# The parts' data sheets, as the truth's own: what a unit does before any calibration.
SILONEX_SHORT_CIRCUIT_A = 1.3e-3  # SLCD-61N8 at the flux below (ADS §5.2.2)
SILONEX_REFERENCE_FLUX_W_M2 = 1428.0
SILONEX_TEMPERATURE_COEFFICIENT = -0.00233  # per °C, from 25 °C
SILONEX_REFERENCE_TEMPERATURE_C = 25.0
BETATHERM_10K3A1A = (1.129241e-3, 2.341077e-4, 8.775468e-8)  # Steinhart-Hart A, B, C

# Angular response of a cosine photodiode behind its window, relative to cos θ, 0° to 90°
# in 10° steps: the typical unit as TH2.1 measured it (an error growing to ~2.6° at 45-60°,
# RMS 1.84°), with the Fresnel loss of the window and the rim's shade at grazing light. A
# table, read by linear interpolation: the flight software inverts its own fitted form
# (θ + a·sin 2θ), which this is not. Each unit multiplies it by a smooth random ripple
# (:func:`unit_angular_response`).
ANGULAR_RESPONSE_DEG = np.arange(0.0, 91.0, 10.0)
ANGULAR_RESPONSE_REL = np.array(
    [1.000, 0.997, 0.989, 0.977, 0.962, 0.944, 0.927, 0.906, 0.866, 0.727]
)


def unit_angular_response(rng: np.random.Generator, ripple: float = 0.02) -> np.ndarray:
    """One unit's measured-style table: the typical curve times ``1 + ripple·ε(θ)``, ε a
    smooth random curve (two seeded terms), 0 with zero slope at normal incidence."""
    theta = np.radians(ANGULAR_RESPONSE_DEG)
    a, b = rng.normal(size=2)
    eps = np.sin(theta) ** 2 * (a + b * np.cos(2 * theta))  # flat at normal incidence
    return ANGULAR_RESPONSE_REL * (1 + ripple * eps)


VOLTS_PER_COUNT = hw.ADC_VOLTS_PER_COUNT


class NormalPool:
    """Gaussian noise drawn in blocks from a seeded generator (one call per few hundred
    samples instead of one per conversion burst); ``normal`` as ``Generator.normal``."""

    def __init__(self, rng: np.random.Generator, block: int = 4096) -> None:
        self.rng, self.block = rng, block
        self._buffer = rng.standard_normal(block)
        self._next = 0

    def normal(self, loc: float, scale: float, size: int) -> np.ndarray:
        if self._next + size > self.block:
            self._buffer = self.rng.standard_normal(max(self.block, size))
            self._next = 0
        out = self._buffer[self._next : self._next + size] * scale
        self._next += size
        return out + loc if loc else out


NormalSource = NormalPool | np.random.Generator  # what the sensor models draw noise from


def _rails(v: np.ndarray) -> np.ndarray:
    """An amplifier output between its 0 V and 5 V rails (in place)."""
    return np.minimum(np.maximum(v, 0.0, out=v), hw.ADC_FULL_SCALE_V, out=v)


@dataclass
class Environment:
    """What the sensors are exposed to at one instant (SI units, SCB frame)."""

    sun_body: np.ndarray  # unit vector to the Sun
    solar_irradiance_w_m2: float  # already reduced by eclipse
    albedo_w_m2: np.ndarray  # Earth-reflected irradiance on each of the 6 faces
    face_temperature_c: np.ndarray  # 6 sun-sensor temperatures
    b_body_t: np.ndarray  # geomagnetic field


def constant_environment() -> Environment:
    """A fixed, plausible sunlit scene: used by ``sim://`` until a world drives it."""
    sun = np.array([0.6, 0.3, 0.74])
    return Environment(
        sun_body=sun / np.linalg.norm(sun),
        solar_irradiance_w_m2=1367.0,
        albedo_w_m2=np.array([0.0, 0.0, 0.0, 0.0, 0.0, 180.0]),
        face_temperature_c=np.array([35.0, 5.0, 20.0, 10.0, 30.0, 0.0]),
        b_body_t=np.array(
            [1.18e-5, -0.67e-5, 1.85e-5]
        ),  # 23 µT: a strength the model gives on the default orbit
    )


# --- sun sensors (§5.2) ---------------------------------------------------------------------


@dataclass
class SunSensor:
    """Silonex cosine photodiode with its zero-bias amplifier (0-1.7 mA -> 0-5 V).

    Short-circuit current ``I = g · I_sc · (E_sun cos θ · R(θ) + E_albedo)/1428 ·
    (1 + TC·(T − 25))`` with TC = −0.233 %/°C, ``R(θ)`` the unit's angular response table
    (interpolated; not the form the flight software inverts), ``g`` the unit's gain against
    the data sheet. White noise of ``noise_counts`` σ per conversion (the report's ±100 bit
    peak-to-peak ~ 6σ).
    """

    normal: np.ndarray
    response: np.ndarray = field(default_factory=lambda: ANGULAR_RESPONSE_REL.copy())
    short_circuit_a: float = SILONEX_SHORT_CIRCUIT_A
    temperature_coefficient: float = SILONEX_TEMPERATURE_COEFFICIENT
    noise_counts: float = 100.0 / 6.0
    shorted: bool = False  # fault: output at the positive rail
    dead: bool = False  # fault: no output
    gain: float = 1.0  # against the data sheet; a drift out of calibration moves it

    def current_a(self, env: Environment, face: int) -> float:
        cos_theta = float(np.dot(self.normal, env.sun_body))
        direct = 0.0
        if cos_theta > 0 and env.solar_irradiance_w_m2 > 0:
            theta_deg = math.degrees(math.acos(min(1.0, cos_theta)))
            relative = float(np.interp(theta_deg, ANGULAR_RESPONSE_DEG, self.response))
            direct = env.solar_irradiance_w_m2 * cos_theta * relative
        flux = direct + float(env.albedo_w_m2[face])
        temp = float(env.face_temperature_c[face]) - SILONEX_REFERENCE_TEMPERATURE_C
        return (
            self.gain
            * self.short_circuit_a
            * flux
            / SILONEX_REFERENCE_FLUX_W_M2
            * (1 + self.temperature_coefficient * temp)
        )

    def volts(self, env: Environment, face: int, n: int, rng: NormalSource) -> np.ndarray:
        if self.shorted:
            return np.full(n, 4.9)
        if self.dead:
            return np.zeros(n)
        v = hw.sun_amplifier_volts(self.current_a(env, face))
        v = v + rng.normal(0.0, self.noise_counts * VOLTS_PER_COUNT, n)
        return _rails(v)


# --- thermistors (§5.3) ---------------------------------------------------------------------


def thermistor_resistance(temperature_c: float | np.ndarray) -> float | np.ndarray:
    """Inverse of Steinhart-Hart eq. 5.3: solve ``C x³ + B x + A − 1/T = 0`` for ``x = ln R``.

    Cardano's formula for the depressed cubic (one real root since B, C > 0).
    """
    one = isinstance(temperature_c, float | int)
    xp = math if one else np  # one sensor: math is ten times cheaper than 0-d numpy
    t = temperature_c if one else np.asarray(temperature_c, dtype=float)
    sh_a, sh_b, sh_c = BETATHERM_10K3A1A
    p = sh_b / sh_c
    q = (sh_a - 1.0 / (t + 273.15)) / sh_c
    root = xp.sqrt(q * q / 4 + p**3 / 27)
    return xp.exp(xp.cbrt(-q / 2 + root) + xp.cbrt(-q / 2 - root))


@dataclass
class Thermistor:
    """BetaTherm 10K3A1A in a 1.2 V divider whose output rises with temperature, amplified.

    ``bias_c`` is the systematic error of the prototype chain that the report's −1 °C
    calibration offset removes (§5.3.4); noise of about one count.
    """

    bias_c: float = 1.0
    noise_counts: float = 1.0

    def volts(self, temperature_c: float, n: int, rng: NormalSource) -> np.ndarray:
        r = float(thermistor_resistance(temperature_c + self.bias_c))
        v = hw.thermistor_chain_volts(r) + rng.normal(0.0, self.noise_counts * VOLTS_PER_COUNT, n)
        return _rails(v)


# --- magnetometer (§5.4) --------------------------------------------------------------------


@dataclass
class MagnetoresistiveBridge:
    """One HMC1001/1002 axis with its instrumentation amplifier (2.5 V = 0 G, ±1 G = 0-5 V).

    Bridge output ``strap · S · f(B) + offset``: the set/reset pulse flips the sign of the
    field term, not of the bridge offset (fig. 5.7), which is why eq. 5.4 cancels it. The
    bridge offset (−60…+30 mV, typically −15 mV) is trimmed at assembly with R_trim to the
    nearest ``trim_step_v``; what remains is amplified with the signal. ``f`` carries the
    linearity error, an odd bend of ``linearity`` × full scale. Saturation at the rails.
    A film of unknown magnetisation (no pulse yet) behaves as set.
    """

    bridge_offset_v: float = -15e-3
    trim_step_v: float = 1e-3
    linearity: float = 0.0
    noise_v: float = 29e-9 * 4  # 29 nV bridge noise, some amplifier noise
    stuck_v: float | None = None  # fault: output frozen at this voltage
    gain: float = 1.0  # sensitivity relative to the calibrated one (a drift moves it)

    @property
    def residual_offset_v(self) -> float:
        trimmed = round(self.bridge_offset_v / self.trim_step_v) * self.trim_step_v
        return self.bridge_offset_v - trimmed

    def volts(self, b_axis_t: float, strap: Strap, n: int, rng: NormalSource) -> np.ndarray:
        if self.stuck_v is not None:
            return np.full(n, self.stuck_v)
        fs = hw.MAG_FULL_SCALE_T
        b = b_axis_t + self.linearity * fs * math.sin(math.pi * b_axis_t / fs)
        sign = -1.0 if strap is Strap.RESET else 1.0
        bridge = sign * self.gain * hw.MAG_SENSITIVITY_V_PER_T * b + self.residual_offset_v
        bridge = bridge + rng.normal(0.0, self.noise_v, n)
        return _rails(hw.MAG_ZERO_V + hw.MAG_AMP_GAIN * bridge)


# --- coil current sense, references -----------------------------------------------------------


@dataclass
class CurrentSense:
    """Shunt and amplifier: 2.5 V at 0 A, 10 V/A."""

    noise_counts: float = 1.0

    def volts(self, amps: float, n: int, rng: NormalSource) -> np.ndarray:
        v = hw.amps_to_volts(amps)
        v = v + rng.normal(0.0, self.noise_counts * VOLTS_PER_COUNT, n)
        return _rails(v)


@dataclass
class VoltageReference:
    """A band-gap reference with slow drift (ppm per day) and a little noise."""

    nominal_v: float
    drift_ppm_per_day: float = 5.0
    noise_v: float = 0.3e-3
    failed_v: float | None = None  # fault: the reference reads this instead

    def volts(self, t: float, n: int, rng: NormalSource) -> np.ndarray:
        if self.failed_v is not None:
            return np.full(n, self.failed_v)
        v = self.nominal_v * (1 + self.drift_ppm_per_day * 1e-6 * t / 86400.0)
        return v + rng.normal(0.0, self.noise_v, n)


# --- the whole board's inputs -----------------------------------------------------------------


@dataclass
class SensorFrontEnds:
    """All analog inputs of the attitude board, driven by an environment over time.

    ``environment(t)`` gives the physical inputs at time ``t``; the firmware calls
    :meth:`update` at the start of each of its seconds. ``truth`` is the sensors as built
    (gains, mounting, magnetometer scale, misalignment and hard-iron bias, thermistor
    biases; :class:`fakes.world.spacecraft.SensorTruth`, None: the data sheet's); the
    per-unit variations no one calibrates (angular response, bridge offsets, linearity) are
    drawn from ``seed`` unless given.
    """

    environment: Callable[[float], Environment] = field(default=lambda t: constant_environment())
    seed: int = 0
    sun: list[SunSensor] = field(default_factory=list)
    thermistors: list[Thermistor] = field(default_factory=list)
    magnetometer: list[MagnetoresistiveBridge] = field(default_factory=list)
    current_sense: list[CurrentSense] = field(default_factory=list)
    references: dict[str, VoltageReference] = field(default_factory=dict)
    truth: SensorTruth | None = None

    def __post_init__(self) -> None:
        self.rng = NormalPool(np.random.default_rng(self.seed))
        unit = np.random.default_rng([self.seed, 1])  # per-unit build variation
        t = self.truth
        if not self.sun:
            self.sun = [
                SunSensor(
                    normal=(
                        hw.SUN_SENSOR_NORMALS_SCB[i]
                        if t is None
                        else t.sun_normal(i, hw.SUN_SENSOR_NORMALS_SCB[i])
                    ),
                    response=unit_angular_response(unit),
                    gain=1.0 if t is None else float(t.sun_gain[i]),
                )
                for i in range(6)
            ]
        if not self.thermistors:
            bias = (1.0,) * 6 if t is None else t.thermistor_bias_c
            self.thermistors = [Thermistor(bias_c=float(b)) for b in bias]
        if not self.magnetometer:
            self.magnetometer = [
                MagnetoresistiveBridge(
                    bridge_offset_v=float(unit.uniform(-60e-3, 30e-3)),
                    linearity=float(unit.uniform(-5e-4, 5e-4)),  # typical 0.05 % FS
                )
                for _ in range(3)
            ]
        if not self.current_sense:
            self.current_sense = [CurrentSense() for _ in range(3)]
        if not self.references:
            self.references = {
                "1v22": VoltageReference(hw.SUN_MUX_REFERENCE_V),
                "2v5": VoltageReference(hw.TEMP_MUX_REFERENCE_V),
            }
        # SCB -> what the bridges A, B, C sense: the mounting, then the unit's own axes
        self._mag_matrix = hw.MAG_TO_SCB.T
        self._mag_bias = np.zeros(3)
        if t is not None:
            self._mag_matrix = t.mag_matrix() @ hw.MAG_TO_SCB.T
            self._mag_bias = np.asarray(t.mag_bias_t, dtype=float)
        self.t = 0.0
        self.env = self.environment(0.0)
        self._b_mag = self._mag_matrix @ self.env.b_body_t + self._mag_bias

    def update(self, t: float) -> None:
        self.t = t
        self.env = self.environment(t)
        self._b_mag = self._mag_matrix @ self.env.b_body_t + self._mag_bias

    def sun_sensor_volts(self, index: int, n: int) -> np.ndarray:
        return self.sun[index].volts(self.env, index, n, self.rng)

    def thermistor_volts(self, index: int, n: int) -> np.ndarray:
        return self.thermistors[index].volts(float(self.env.face_temperature_c[index]), n, self.rng)

    def reference_volts(self, which: str, n: int) -> np.ndarray:
        return self.references[which].volts(self.t, n, self.rng)

    def magnetometer_volts(self, axis: int, strap: Strap, n: int) -> np.ndarray:
        return self.magnetometer[axis].volts(float(self._b_mag[axis]), strap, n, self.rng)

    def current_sense_volts(self, axis: int, amps: float, n: int) -> np.ndarray:
        return self.current_sense[axis].volts(amps, n, self.rng)
