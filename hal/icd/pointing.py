"""What the OBC and the PIC agree on about the pointing laws (ADS report §3.2, ch. 6).

The PIC flies the PD laws of PS and CAM on the reference the OBC writes to module 2; the
OBC models the torque they make (wheel momentum, disturbance feed-forward). Both take the
body axes pointed, the gain law and its defaults from here; the values flown are in the
configuration's ``[control]`` section, from which the emulated PIC is configured too. The
satellite's design inertia (eq. 6.2) and orbit size only size default gains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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
# PS: measured on the honest truth (hal.pic.control.CrossProductPD, docs/honest_truth.md).
MAGNETORQUER_NATURAL_FREQUENCY_RAD_S = 0.0035
# CAM lasts minutes, not orbits, and the free roll about the camera axis leaves the coils
# only the pointing to do: its loop can be fifty times stiffer (hal.pic.control).
MAGNETORQUER_CAMERA_NATURAL_FREQUENCY_RAD_S = 0.15
MAGNETORQUER_DAMPING = 1.0
# Weight of the rotation about the pointed axis against the two pointing axes when the
# magnetorquer laws choose the torque they can make (hal.pic.control.prioritised_torque):
# 1 is the plain cross-product law; below 1 the pointing gets the coils first. PS's, and
# CAM's (whose roll is left free by the OBC's reference).
MAGNETORQUER_ROLL_WEIGHT = 0.02
MAGNETORQUER_CAMERA_ROLL_WEIGHT = 0.05
# PS: while the field is within this angle (deg) of the plane across the Sun corner, the roll
# is only given torque that brakes it (hal.pic.control.passive_roll_torque). 0: never, the
# default (docs/honest_truth.md, "A roll the priority pumps").
MAGNETORQUER_PASSIVE_ROLL_FIELD_DEG = 0.0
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


@dataclass(frozen=True)
class PointingGains:
    """The pointing laws' tuning as one record: the PIC flies it, the OBC models it, and
    both are given it from the configuration's ``[control]`` section."""

    magnetorquer_natural_frequency_rad_s: float = MAGNETORQUER_NATURAL_FREQUENCY_RAD_S
    magnetorquer_camera_natural_frequency_rad_s: float = MAGNETORQUER_CAMERA_NATURAL_FREQUENCY_RAD_S
    magnetorquer_damping: float = MAGNETORQUER_DAMPING
    wheel_natural_frequency_rad_s: float = WHEEL_NATURAL_FREQUENCY_RAD_S
    wheel_damping: float = WHEEL_DAMPING
    max_wheel_torque_nm: float = WHEEL_MAX_TORQUE_NM
    magnetorquer_roll_weight: float = MAGNETORQUER_ROLL_WEIGHT
    magnetorquer_camera_roll_weight: float = MAGNETORQUER_CAMERA_ROLL_WEIGHT
    magnetorquer_passive_roll_field_deg: float = MAGNETORQUER_PASSIVE_ROLL_FIELD_DEG
    inertia_kg_m2: float = MEAN_INERTIA_KG_M2  # the gains are sized for this inertia

    def __post_init__(self) -> None:
        for name in ("magnetorquer_roll_weight", "magnetorquer_camera_roll_weight"):
            weight = getattr(self, name)
            if not 0.0 < weight <= 1.0:
                raise ValueError(f"{name} = {weight!r}: expected 0 < weight <= 1")
        band = self.magnetorquer_passive_roll_field_deg
        if not band >= 0.0:
            raise ValueError(
                f"magnetorquer_passive_roll_field_deg = {band!r}: expected 0 (off) or an angle"
            )

    @property
    def passive_roll_band_sine(self) -> float:
        """``sin`` of ``magnetorquer_passive_roll_field_deg``: PS's passive roll applies
        while ``|b̂·â|`` is below it (0: never)."""
        return math.sin(math.radians(self.magnetorquer_passive_roll_field_deg))

    def roll_weight(self, camera: bool = False) -> float:
        """The magnetorquer laws' weight of the rotation about the pointed axis in PS (or
        CAM)."""
        return self.magnetorquer_camera_roll_weight if camera else self.magnetorquer_roll_weight

    def magnetorquer(self, camera: bool = False) -> tuple[float, float]:
        """``(k_p, k_d)`` of the magnetorquer PD in PS, or in CAM (its stiffer loop)."""
        frequency = (
            self.magnetorquer_camera_natural_frequency_rad_s
            if camera
            else self.magnetorquer_natural_frequency_rad_s
        )
        return pd_gains(frequency, self.magnetorquer_damping, self.inertia_kg_m2)

    def wheel(self) -> tuple[float, float]:
        """``(k_p, k_d)`` of the reaction-wheel PD."""
        return pd_gains(self.wheel_natural_frequency_rad_s, self.wheel_damping, self.inertia_kg_m2)
