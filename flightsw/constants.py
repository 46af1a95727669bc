"""Constants shared by the OBC software, the PIC emulator and the sensor models.

Everything here is a design value of the attitude board (ADS report ch. 5–6) or a decision
of ``DESIGN.md``; calibrated values that differ per unit belong in the configuration.
SI units unless the name says otherwise.
"""

from __future__ import annotations

import math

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

# --- sun sensors (§5.2) -----------------------------------------------------------------
SUN_FULL_SCALE_A = 1.7e-3  # zero-bias amplifier: 0-1.7 mA -> 0-5 V (§5.2.3)
SUN_SHORT_CIRCUIT_A = 1.3e-3  # at the maximum solar flux (§5.2.2)
SOLAR_FLUX_MAX_W_M2 = 1428.0  # winter solstice (§5.2.1)
SUN_TEMPERATURE_COEFFICIENT = -0.00233  # per °C; output falls as temperature rises
SUN_REFERENCE_TEMPERATURE_C = 25.0
# Face normals in SCB of sun sensors 1-6 (one per face). Solar panels sit on the five
# faces other than +X, the camera face (§6.3, fig. 6.1).
SUN_SENSOR_NORMALS_SCB = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float
)

# --- thermistors (§5.3): BetaTherm 10K3A1A, Steinhart-Hart eq. 5.3 -----------------------
# The maker's published coefficients for the 10K3A1A curve (R in ohm, T in kelvin).
STEINHART_HART_A = 1.129241e-3
STEINHART_HART_B = 2.341077e-4
STEINHART_HART_C = 8.775468e-8
THERMISTOR_DIVIDER_V = 1.2  # low voltage against self-heating (§5.3.3)
THERMISTOR_FIXED_OHM = 10_000.0  # divider resistor; output rises with temperature
THERMISTOR_AMP_GAIN = 4.0  # 1.2 V divider span -> at most 4.8 V at the ADC
THERMISTOR_CALIBRATION_OFFSET_C = -1.0  # §5.3.4

# --- magnetometer (§5.4): HMC1001 (C axis) + HMC1002 (A, B axes) --------------------------
GAUSS = 1e-4  # tesla
MAG_FULL_SCALE_T = 1.0 * GAUSS  # ±1 G over the ADC range (§5.4.3)
MAG_ZERO_V = 2.5
MAG_SENSITIVITY_V_PER_T = 16e-3 / GAUSS  # 16 mV/G at 5 V bridge (§5.4.2)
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
# The body axis each pointing mode puts on its target (ADS report §3.2, fig. 3.2): in PS
# the corner shared by the solar-panel faces −X, +Y and +Z (every face but the camera's
# +X carries panels) on the Sun; in CAM the camera axis +X on the ground target.
SUN_CORNER_BODY = np.array([-1.0, 1.0, 1.0]) / math.sqrt(3.0)
CAMERA_AXIS_BODY = np.array([1.0, 0.0, 0.0])
# Satellite (ADS report ch. 6): principal inertia of eq. 6.2, g·mm² -> kg·m²; a 700 km orbit.
PRINCIPAL_INERTIA_KG_M2 = (1983221.309e-9, 2100895.792e-9, 1882314.372e-9)
MU_EARTH_M3_S2 = 3.986004418e14
ORBIT_RATE_RAD_S = (MU_EARTH_M3_S2 / (6_378_137.0 + 700e3) ** 3) ** 0.5
MEAN_INERTIA_KG_M2 = sum(PRINCIPAL_INERTIA_KG_M2) / 3

# PS/CAM pointing laws: the PIC flies them, the OBC models them (wheel torque for the EKF,
# disturbance feed-forward); both take these defaults (configurable in [control]).
MAGNETORQUER_NATURAL_FREQUENCY_RAD_S = 0.003
# CAM lasts minutes, not orbits, and the free roll about the camera axis leaves the coils
# only the pointing to do: its loop can be fifty times stiffer (hal.pic.control).
MAGNETORQUER_CAMERA_NATURAL_FREQUENCY_RAD_S = 0.15
MAGNETORQUER_DAMPING = 1.0
# Weight of the rotation about the pointed axis against the two pointing axes when the
# magnetorquer laws choose the torque they can make (hal.pic.control.prioritised_torque):
# 1 is the plain cross-product law; below 1 the pointing gets the coils first.
MAGNETORQUER_ROLL_WEIGHT = 0.05
WHEEL_NATURAL_FREQUENCY_RAD_S = 0.1
WHEEL_DAMPING = 0.9
WHEEL_MAX_TORQUE_NM = 1.0e-4


def pd_gains(
    natural_frequency_rad_s: float, damping: float, inertia_kg_m2: float = MEAN_INERTIA_KG_M2
) -> tuple[float, float]:
    """``(k_p, k_d)`` for ``τ = −k_p δq₁₋₃ − k_d δω``: with ``δq₁₋₃ ≈ θ/2`` the loop
    ``J θ̈ + k_d θ̇ + k_p θ/2 = 0`` has ``ω_n² = k_p / 2J`` and ``2 ζ ω_n = k_d / J``."""
    wn = natural_frequency_rad_s
    return 2.0 * inertia_kg_m2 * wn * wn, 2.0 * damping * inertia_kg_m2 * wn


def pd_torque(dq_vector, dw, gains: tuple[float, float]) -> np.ndarray:
    """The PD torque ``−k_p δq₁₋₃ − k_d δω`` of the pointing laws (the PIC's, and the OBC's
    model of it)."""
    kp, kd = gains
    return -kp * np.asarray(dq_vector, dtype=float) - kd * np.asarray(dw, dtype=float)


CURRENT_SENSE_V_PER_A = 10.0  # 2.5 V = 0 A, ±0.25 A over the ADC range
CURRENT_SENSE_ZERO_V = 2.5


ADC_COUNTS_PER_VOLT = ADC_COUNTS / ADC_FULL_SCALE_V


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
