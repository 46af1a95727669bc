"""What the flight software believes of the sensors and of the Earth.

The board's design (ADC, amplifiers, mounting, coils) is in :mod:`hal.icd.board` and the
pointing laws' common definition in :mod:`hal.icd.pointing`; here are the sensors' data-sheet
physics the processing inverts (ADS report ch. 5) and the Earth figures of the on-board
models. Calibrated values that differ per unit belong in the configuration. SI units unless
the name says otherwise.
"""

from __future__ import annotations

# --- the Earth (WGS-84) -------------------------------------------------------------------
EARTH_RADIUS_M = 6_378_137.0  # equatorial radius
MU_EARTH_M3_S2 = 3.986004418e14

# --- sun sensors (§5.2) -------------------------------------------------------------------
SUN_SHORT_CIRCUIT_A = 1.3e-3  # at the maximum solar flux (§5.2.2)
SOLAR_FLUX_MAX_W_M2 = 1428.0  # winter solstice (§5.2.1)
SUN_TEMPERATURE_COEFFICIENT = -0.00233  # per °C; output falls as temperature rises
SUN_REFERENCE_TEMPERATURE_C = 25.0

# --- thermistors (§5.3): BetaTherm 10K3A1A, Steinhart-Hart eq. 5.3 -----------------------
# The maker's published coefficients for the 10K3A1A curve (R in ohm, T in kelvin).
STEINHART_HART_A = 1.129241e-3
STEINHART_HART_B = 2.341077e-4
STEINHART_HART_C = 8.775468e-8
THERMISTOR_CALIBRATION_OFFSET_C = -1.0  # §5.3.4
