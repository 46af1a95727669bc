"""The attitude board's design, shared by the OBC and the PIC (ADS report ch. 5-6).

The ADC and its multiplexers, the amplifiers in front of them, the sensors' mounting, the
coils and their drivers: what both computers must agree on to turn a count into a volt, a
volt into an ampere or a tesla, and a dipole into a duty cycle. The sensors' own physics
(how a sun sensor's current follows the flux, a thermistor's curve) is not here: the flight
software holds what it believes of them (:mod:`flightsw.constants`), the truth world what
they really do. SI units unless the name says otherwise.
"""

from __future__ import annotations

import math
from typing import overload

import numpy as np

# --- ADC of the PIC16C774 (§5.5) --------------------------------------------------------
ADC_BITS = 12
ADC_COUNTS = 1 << ADC_BITS  # 4096
ADC_MAX = ADC_COUNTS - 1
ADC_FULL_SCALE_V = 5.0
ADC_MID = ADC_COUNTS // 2  # 2048: 0 G on the magnetometer, 0 A on the current sense
OVERSAMPLING = 16  # every multiplexed channel is averaged over 16 conversions (§5.6.1)

# --- multiplexers (§5.5): two 8-channel muxes on shared select lines ---------------------
# Channel x (0-5) carries sun sensor x+1 on one and thermistor x+1 on the other; the spare
# channel 6 carries the reference, channel 7 is tied to ground (a zero check).
# DESIGN leaves the numbering of table G.3's "multiplexor 1/2" open: this project calls the
# sun-sensor mux (with the 1.22 V reference, error bit 11) multiplexer 1 and the
# thermistor mux (2.5 V reference, bit 12) multiplexer 2.
MUX_CHANNELS = 8
MUX_SENSOR_CHANNELS = 6
MUX_REFERENCE_CHANNEL = 6
MUX_GROUND_CHANNEL = 7
SUN_MUX_REFERENCE_V = 1.22
TEMP_MUX_REFERENCE_V = 2.5

# --- sun-sensor amplifiers (§5.2) ---------------------------------------------------------
SUN_FULL_SCALE_A = 1.7e-3  # zero-bias amplifier: 0-1.7 mA -> 0-5 V (§5.2.3)
# Face normals in SCB of sun sensors 1-6 (one per face). Solar panels sit on the five
# faces other than +X, the camera face (§6.3, fig. 6.1).
SUN_SENSOR_NORMALS_SCB = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float
)

# --- thermistor dividers (§5.3) -----------------------------------------------------------
THERMISTOR_DIVIDER_V = 1.2  # low voltage against self-heating (§5.3.3)
THERMISTOR_FIXED_OHM = 10_000.0  # divider resistor; output rises with temperature
THERMISTOR_AMP_GAIN = 4.0  # 1.2 V divider span -> at most 4.8 V at the ADC

# --- magnetometer (§5.4): HMC1001 (C axis) + HMC1002 (A, B axes) --------------------------
GAUSS = 1e-4  # tesla
MAG_FULL_SCALE_T = 1.0 * GAUSS  # ±1 G over the ADC range (§5.4.3)
MAG_ZERO_V = 2.5
# The bridge's data-sheet sensitivity the amplifier was designed for: 16 mV/G at a 5 V
# bridge (§5.4.2).
MAG_SENSITIVITY_V_PER_T = 16e-3 / GAUSS
MAG_AMP_GAIN = MAG_ZERO_V / (MAG_SENSITIVITY_V_PER_T * MAG_FULL_SCALE_T)  # ±16 mV -> ±2.5 V
MAG_TESLA_PER_COUNT = MAG_FULL_SCALE_T / ADC_MID  # 488 µG per count
# Mounting, §6.3.3 text (authoritative, DESIGN §6): A_mag = Y_scb, B_mag = -X_scb,
# C_mag = Z_scb. So B_scb = MAG_TO_SCB @ B_mag. Eq. 6.4 prints the transpose of this.
MAG_TO_SCB = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=float)
# Set/reset timing (§5.6.2), microseconds.
SET_RESET_DEAD_TIME_US = 10
SET_RESET_SETTLE_US = 30
SET_RESET_RECHARGE_US = 500

# --- magnetorquers and their H-bridge drivers ----------------------------------------------
# The coil design is in the attitude-control report, not in the ADS report; these are
# assumptions of this project for a 1U CubeSat, configurable in the emulator.
COIL_TURNS = 100
COIL_AREA_M2 = 0.08 * 0.08
COIL_RESISTANCE_OHM = 30.0
COIL_SUPPLY_V = 5.0
COIL_MAX_CURRENT_A = COIL_SUPPLY_V / COIL_RESISTANCE_OHM
COIL_MAX_DIPOLE_AM2 = COIL_TURNS * COIL_AREA_M2 * COIL_MAX_CURRENT_A
# The PIC turns the coils off for the magnetometer window at the start of each firmware
# second (1 s) and drives them for the rest. What turns the body is the mean dipole over the
# second: the driven dipole (what the current sense reads mid-drive) times this fraction.
MAGNETOMETER_WINDOW_S = 0.020
COIL_DRIVEN_FRACTION = 1.0 - MAGNETOMETER_WINDOW_S / 1.0
COIL_MAX_MEAN_DIPOLE_AM2 = COIL_MAX_DIPOLE_AM2 * COIL_DRIVEN_FRACTION
# Coil current sense: 2.5 V = 0 A, ±0.25 A over the ADC range.
CURRENT_SENSE_V_PER_A = 10.0
CURRENT_SENSE_ZERO_V = 2.5

ADC_COUNTS_PER_VOLT = ADC_COUNTS / ADC_FULL_SCALE_V
ADC_VOLTS_PER_COUNT = ADC_FULL_SCALE_V / ADC_COUNTS


@overload
def volts_to_counts(volts: float) -> float: ...
@overload
def volts_to_counts(volts: np.ndarray) -> np.ndarray: ...
def volts_to_counts(volts: float | np.ndarray) -> float | np.ndarray:
    """12-bit ADC transfer: 0-5 V onto 0-4095, clipped at the rails (a float for a float:
    the single conversions of the magnetometer sequence need no array)."""
    if isinstance(volts, float):
        return float(min(max(math.floor(volts * ADC_COUNTS_PER_VOLT), 0), ADC_MAX))
    counts = np.floor(np.asarray(volts, dtype=float) * ADC_COUNTS_PER_VOLT)
    return np.minimum(np.maximum(counts, 0.0), ADC_MAX)


def counts_to_volts(counts: float | np.ndarray) -> np.ndarray:
    """Mid-code voltage of an ADC count (the inverse of :func:`volts_to_counts`)."""
    return (np.asarray(counts, dtype=float) + 0.5) * ADC_FULL_SCALE_V / ADC_COUNTS


@overload
def counts_to_amps(counts: float) -> float: ...
@overload
def counts_to_amps(counts: np.ndarray) -> np.ndarray: ...
def counts_to_amps(counts: float | np.ndarray) -> float | np.ndarray:
    """The coil current a current-sense count stands for (a float for a float)."""
    if isinstance(counts, int | float):
        return (float(counts_to_volts(counts)) - CURRENT_SENSE_ZERO_V) / CURRENT_SENSE_V_PER_A
    return (counts_to_volts(counts) - CURRENT_SENSE_ZERO_V) / CURRENT_SENSE_V_PER_A


def amps_to_volts(amps: float | np.ndarray) -> float | np.ndarray:
    """The current sense's output for a coil current, before the ADC."""
    return CURRENT_SENSE_ZERO_V + CURRENT_SENSE_V_PER_A * amps


def counts_to_tesla(counts) -> np.ndarray:
    """Magnetometer counts (bridge axes A, B, C) as the field along those axes, T."""
    return (np.asarray(counts, dtype=float) - ADC_MID) * MAG_TESLA_PER_COUNT


def sun_amplifier_volts(amps: float | np.ndarray) -> float | np.ndarray:
    """The zero-bias amplifier of §5.2.3: 0-1.7 mA of photocurrent onto 0-5 V."""
    return amps / SUN_FULL_SCALE_A * ADC_FULL_SCALE_V


def sun_amplifier_amps(volts: np.ndarray) -> np.ndarray:
    """:func:`sun_amplifier_volts` inverted."""
    return volts / ADC_FULL_SCALE_V * SUN_FULL_SCALE_A


def thermistor_chain_volts(resistance_ohm: float) -> float:
    """The thermistor's divider and amplifier (§5.3.3): ``V = G·1.2·R_f/(R_f + R)``."""
    divider = THERMISTOR_DIVIDER_V * THERMISTOR_FIXED_OHM / (THERMISTOR_FIXED_OHM + resistance_ohm)
    return THERMISTOR_AMP_GAIN * divider


def thermistor_chain_ohm(volts: np.ndarray) -> np.ndarray:
    """:func:`thermistor_chain_volts` inverted: the thermistor's resistance, nan where the
    reading is outside what the divider can produce (an open or shorted thermistor)."""
    divider = np.asarray(volts, dtype=float) / THERMISTOR_AMP_GAIN
    ok = (divider > 0) & (divider < THERMISTOR_DIVIDER_V)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = THERMISTOR_FIXED_OHM * (THERMISTOR_DIVIDER_V / divider - 1.0)
    return np.where(ok, r, np.nan)
