"""Rigid-body attitude dynamics and the torques that act on the satellite.

Conventions (DESIGN §4): quaternions scalar-last ``[q1, q2, q3, q4]``; ``A(q)`` maps ECI
vectors into the body (SCB) frame; ``ω`` is the body rate relative to ECI in SCB.

* Euler's equations in SCB with the full inertia tensor ``J_scb = Aᵀ J_p A``, where ``J_p``
  is the principal inertia of eq. 6.2 and ``A = A_SCB^SCP`` the rotation of eq. 6.3
  (orthonormalised: the printed matrix is rounded to four decimals).
* Quaternion kinematics ``q̇ = ½ Ω(ω) q``.
* Fixed-step RK4 (:mod:`flightsw.ads.dynamics`, shared with the on-board filter); the
  quaternion is renormalised after every step. External torques are held over a step
  (they change on the time scale of the orbit, not of a 0.1 s step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flightsw.ads.dynamics import (
    A_SCB_TO_SCP,
    A_SCB_TO_SCP_PRINTED,
    FACE_NORMALS,
    INERTIA_SCB,
    MU_EARTH,
    PRINCIPAL_INERTIA,
    SOLAR_PRESSURE_N_M2,
    Box,
    as_lists,
    gravity_gradient_torque,
    nearest_rotation,
    rk4_step,
)
from flightsw.ads.quaternion import attitude_matrix
from flightsw.vec import cross3, norm

__all__ = [
    "A_SCB_TO_SCP",
    "A_SCB_TO_SCP_PRINTED",
    "INERTIA_SCB",
    "MU_EARTH",
    "PRINCIPAL_INERTIA",
    "nearest_rotation",
    "RigidBody",
    "SurfaceModel",
    "gravity_gradient_torque",
    "exponential_density",
    "FACE_NORMALS",
    "SOLAR_PRESSURE_N_M2",
]


@dataclass
class RigidBody:
    """Attitude state of the truth world, stepped with the shared RK4 kernel."""

    q: np.ndarray  # ECI -> body, scalar last
    w: np.ndarray  # rad/s, SCB
    inertia: np.ndarray = field(default_factory=lambda: INERTIA_SCB.copy())

    def __post_init__(self) -> None:
        self.q = np.asarray(self.q, dtype=float) / norm(self.q)
        self.w = np.asarray(self.w, dtype=float)
        self._j = as_lists(self.inertia)
        self._ji = as_lists(np.linalg.inv(self.inertia))

    def step(self, dt: float, torque: np.ndarray, wheel_momentum: np.ndarray | None = None) -> None:
        """Advance by ``dt`` with the body torque ``torque`` (N·m) held constant (and the
        wheels' momentum, N·m·s, for their gyroscopic coupling)."""
        hw = (0.0, 0.0, 0.0) if wheel_momentum is None else wheel_momentum
        q, w = rk4_step(self.q, self.w, torque, dt, self._j, self._ji, hw)
        self.q, self.w = np.array(q), np.array(w)

    def angular_momentum_eci(self) -> np.ndarray:
        return attitude_matrix(self.q).T @ (self.inertia @ self.w)

    def kinetic_energy(self) -> float:
        return 0.5 * float(self.w @ self.inertia @ self.w)


# --- surface forces -------------------------------------------------------------------------


@dataclass
class SurfaceModel:
    """A box of six faces; forces act at the face centres, torque about the centre of mass."""

    size_m: tuple[float, float, float] = (0.1, 0.1, 0.1)
    centre_of_mass_m: tuple[float, float, float] = (0.002, -0.003, 0.004)  # from the centre
    drag_coefficient: float = 2.2
    specular: float = 0.1  # specular reflectivity of the faces (rest absorbed)

    def __post_init__(self) -> None:
        self.box = Box(self.size_m, self.specular)  # the faces, as the flight software has them
        self.areas = self.box.areas
        half = np.asarray(self.size_m, dtype=float) / 2
        self.arms = FACE_NORMALS * half - np.asarray(self.centre_of_mass_m)

    def solar_radiation_torque(self, sun_body: np.ndarray, pressure_n_m2: float) -> np.ndarray:
        """``F × d`` of :meth:`flightsw.ads.dynamics.Box.solar_radiation_force`, ``d`` the
        centre of mass from the box's centre (the faces' forces have no moment about it)."""
        if pressure_n_m2 <= 0:
            return np.zeros(3)
        force = self.box.solar_radiation_force(sun_body, pressure_n_m2)
        return cross3(force, np.asarray(self.centre_of_mass_m, dtype=float))

    def aerodynamic_torque(self, v_rel_body_m_s: np.ndarray, density_kg_m3: float) -> np.ndarray:
        """Each facing face takes ``−½ ρ C_D v² A_i cos_i v̂``: all along ``v̂``, so the torque
        is ``(Σ A_i cos_i r_i) × (−½ ρ C_D v² v̂)``."""
        speed = float(norm(v_rel_body_m_s))
        if speed == 0 or density_kg_m3 <= 0:
            return np.zeros(3)
        v_hat = v_rel_body_m_s / speed
        w = self.areas * np.maximum(FACE_NORMALS @ v_hat, 0.0)
        return cross3(
            w @ self.arms, -0.5 * density_kg_m3 * self.drag_coefficient * speed**2 * v_hat
        )


def exponential_density(altitude_m: float) -> float:
    """A simple exponential atmosphere (Vallado table 8-4 bands around 500-900 km)."""
    bands = [  # base altitude km, density kg/m³, scale height km
        (450, 1.585e-12, 60.828), (500, 6.967e-13, 63.822), (600, 1.454e-13, 71.835),
        (700, 3.614e-14, 88.667), (800, 1.170e-14, 124.64), (900, 5.245e-15, 181.05),
        (1000, 3.019e-15, 268.00),
    ]  # fmt: skip
    h = altitude_m / 1e3
    base, rho0, scale = bands[0]
    for band in bands:
        if h >= band[0]:
            base, rho0, scale = band
    return rho0 * math.exp(-(h - base) / scale)
