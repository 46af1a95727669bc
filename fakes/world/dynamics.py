"""Rigid-body attitude dynamics and the torques that act on the satellite, the truth's own.

Conventions (DESIGN §4): quaternions scalar-last ``[q1, q2, q3, q4]``; the attitude matrix
maps ECI vectors into the body (SCB) frame; ``ω`` is the body rate relative to ECI in SCB.

* Euler's equations with the wheels' momentum ``h``: ``J ω̇ = τ − ω × (J ω + h)``;
  kinematics ``q̇ = ½ Ω(ω) q``; classical RK4 with the torque held over a step, the
  quaternion renormalised after it. The inertia is the full tensor of the satellite as built
  (:class:`fakes.world.spacecraft.Spacecraft`).
* Surface forces plate by plate, each acting at its plate's centre, the torque taken about
  the centre of mass: solar radiation with absorbed, specular and diffuse parts (Wertz,
  *Spacecraft Attitude Determination and Control*, eq. 17-12), and free-molecular drag on
  the plates facing the flow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from fakes.world.spacecraft import FACE_NORMALS, Spacecraft
from fakes.world.vec import body_from_inertial, cross, cross3, norm

MU_EARTH = 3.986004418e14  # m³/s² (EGM96 / WGS84)
SOLAR_PRESSURE_1AU_N_M2 = 1361.0 / 299_792_458.0  # total solar irradiance / c

__all__ = [
    "FACE_NORMALS",
    "MU_EARTH",
    "RigidBody",
    "SOLAR_PRESSURE_1AU_N_M2",
    "SurfaceModel",
    "exponential_density",
    "gravity_gradient_torque",
]


def _rates(q, w, tau, j, ji, h):
    """(q̇, ω̇) in plain floats."""
    w1, w2, w3 = w
    l1 = j[0][0] * w1 + j[0][1] * w2 + j[0][2] * w3 + h[0]
    l2 = j[1][0] * w1 + j[1][1] * w2 + j[1][2] * w3 + h[1]
    l3 = j[2][0] * w1 + j[2][1] * w2 + j[2][2] * w3 + h[2]
    m1 = tau[0] + w3 * l2 - w2 * l3
    m2 = tau[1] + w1 * l3 - w3 * l1
    m3 = tau[2] + w2 * l1 - w1 * l2
    dw = (
        ji[0][0] * m1 + ji[0][1] * m2 + ji[0][2] * m3,
        ji[1][0] * m1 + ji[1][1] * m2 + ji[1][2] * m3,
        ji[2][0] * m1 + ji[2][1] * m2 + ji[2][2] * m3,
    )
    q1, q2, q3, q4 = q
    dq = (
        0.5 * (q4 * w1 - q3 * w2 + q2 * w3),
        0.5 * (q3 * w1 + q4 * w2 - q1 * w3),
        0.5 * (-q2 * w1 + q1 * w2 + q4 * w3),
        -0.5 * (q1 * w1 + q2 * w2 + q3 * w3),
    )
    return dq, dw


def _axpy(x, a, y):
    return tuple(xi + a * yi for xi, yi in zip(x, y, strict=True))


class RigidBody:
    """Attitude state of the truth world."""

    def __init__(self, q, w, inertia: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        self.q = q / float(np.linalg.norm(q))
        self.w = np.asarray(w, dtype=float)
        self.inertia = np.asarray(inertia, dtype=float)
        self._j = self.inertia.tolist()
        self._ji = np.linalg.inv(self.inertia).tolist()

    def step(self, dt: float, torque: np.ndarray, wheel_momentum: np.ndarray | None = None) -> None:
        """Advance by ``dt`` with the body torque (N·m) and the wheels' momentum (N·m·s)
        held over the step."""
        h = (0.0, 0.0, 0.0) if wheel_momentum is None else tuple(map(float, wheel_momentum))
        tau = tuple(map(float, torque))
        q0, w0 = tuple(map(float, self.q)), tuple(map(float, self.w))
        j, ji = self._j, self._ji
        a_q, a_w = _rates(q0, w0, tau, j, ji, h)
        b_q, b_w = _rates(_axpy(q0, dt / 2, a_q), _axpy(w0, dt / 2, a_w), tau, j, ji, h)
        c_q, c_w = _rates(_axpy(q0, dt / 2, b_q), _axpy(w0, dt / 2, b_w), tau, j, ji, h)
        d_q, d_w = _rates(_axpy(q0, dt, c_q), _axpy(w0, dt, c_w), tau, j, ji, h)
        s = dt / 6.0
        q = [
            x + s * (a + 2 * b + 2 * c + d)
            for x, a, b, c, d in zip(q0, a_q, b_q, c_q, d_q, strict=True)
        ]
        w = [
            x + s * (a + 2 * b + 2 * c + d)
            for x, a, b, c, d in zip(w0, a_w, b_w, c_w, d_w, strict=True)
        ]
        length = math.sqrt(sum(x * x for x in q))
        self.q = np.array(q) / length
        self.w = np.array(w)

    def angular_momentum_eci(self) -> np.ndarray:
        return body_from_inertial(self.q).T @ (self.inertia @ self.w)

    def kinetic_energy(self) -> float:
        return 0.5 * float(self.w @ self.inertia @ self.w)


def gravity_gradient_torque(r_body_m: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """``3 μ / r⁵ · r × (J r)``, ``r`` the geocentric position in the body frame."""
    r = norm(r_body_m)
    return 3.0 * MU_EARTH / r**5 * cross3(r_body_m, inertia @ r_body_m)


# --- surface forces ---------------------------------------------------------------------------


@dataclass
class SurfaceModel:
    """The plates of a :class:`Spacecraft`, as arrays for the force sums."""

    spacecraft: Spacecraft

    def __post_init__(self) -> None:
        faces = self.spacecraft.faces
        self.normals = np.array([f.normal for f in faces], dtype=float)
        self.areas = np.array([f.area_m2 for f in faces])
        self.specular = np.array([f.specular for f in faces])
        self.diffuse = np.array([f.diffuse for f in faces])
        com = np.asarray(self.spacecraft.centre_of_mass_m, dtype=float)
        self.arms = np.array([f.centre_m for f in faces], dtype=float) - com

    def solar_radiation_torque(self, sun_body: np.ndarray, pressure_n_m2: float) -> np.ndarray:
        """Each lit plate: ``F = −P A cos θ [(1 − s) ŝ + 2 (s cos θ + d/3) n̂]``."""
        if pressure_n_m2 <= 0:
            return np.zeros(3)
        s_hat = np.asarray(sun_body, dtype=float)
        cos = self.normals @ s_hat
        lit = cos > 0
        if not lit.any():
            return np.zeros(3)
        c, a = cos[lit], self.areas[lit]
        spec, diff = self.specular[lit], self.diffuse[lit]
        along_sun = (1.0 - spec) * c * a
        along_normal = 2.0 * (spec * c + diff / 3.0) * c * a
        forces = -pressure_n_m2 * (
            along_sun[:, None] * s_hat[None, :] + along_normal[:, None] * self.normals[lit]
        )
        return cross(self.arms[lit], forces).sum(axis=0)

    def aerodynamic_torque(self, v_rel_body_m_s: np.ndarray, density_kg_m3: float) -> np.ndarray:
        """Each plate facing the flow: ``F = −½ ρ C_D v² A cos θ v̂`` at its centre."""
        speed = norm(v_rel_body_m_s)
        if speed == 0 or density_kg_m3 <= 0:
            return np.zeros(3)
        v_hat = np.asarray(v_rel_body_m_s, dtype=float) / speed
        projected = self.areas * np.maximum(self.normals @ v_hat, 0.0)
        q = 0.5 * density_kg_m3 * self.spacecraft.drag_coefficient * speed**2
        return cross3(projected @ self.arms, -q * v_hat)


def exponential_density(altitude_m: float) -> float:
    """An exponential atmosphere (Vallado, table 8-4, the bands from 450 to 1000 km)."""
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
