"""Rigid-body attitude dynamics and the torques that act on the satellite.

Conventions (DESIGN §4): quaternions scalar-last ``[q1, q2, q3, q4]``; ``A(q)`` maps ECI
vectors into the body (SCB) frame; ``ω`` is the body rate relative to ECI in SCB.

* Euler's equations in SCB with the full inertia tensor ``J_scb = Aᵀ J_p A``, where ``J_p``
  is the principal inertia of eq. 6.2 and ``A = A_SCB^SCP`` the rotation of eq. 6.3
  (orthonormalised: the printed matrix is rounded to four decimals).
* Quaternion kinematics ``q̇ = ½ Ω(ω) q``.
* Fixed-step RK4; the quaternion is renormalised after every step. External torques are
  held over a step (they change on the time scale of the orbit, not of a 0.1 s step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fakes.world.vec import cross
from flightsw.ads.quaternion import attitude_matrix

MU_EARTH = 3.986004418e14  # m³/s²

# eq. 6.2, g·mm² -> kg·m²
PRINCIPAL_INERTIA = np.array([1983221.309, 2100895.792, 1882314.372]) * 1e-9
# eq. 6.3: rotates SCB vectors into SCP
A_SCB_TO_SCP_PRINTED = np.array(
    [[0.9790, 0.2031, -0.0183], [-0.2031, 0.9791, 0.0001], [0.0179, 0.0037, 0.9998]]
)


def nearest_rotation(m: np.ndarray) -> np.ndarray:
    """The rotation matrix closest to ``m`` (polar decomposition by SVD)."""
    u, _, vt = np.linalg.svd(m)
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r


A_SCB_TO_SCP = nearest_rotation(A_SCB_TO_SCP_PRINTED)
INERTIA_SCB = A_SCB_TO_SCP.T @ np.diag(PRINCIPAL_INERTIA) @ A_SCB_TO_SCP


def gravity_gradient_torque(r_body_m: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """``3 μ / r³ · r̂ × (J r̂)`` with ``r̂`` the geocentric position in the body frame."""
    r = float(np.linalg.norm(r_body_m))
    u = r_body_m / r
    return 3.0 * MU_EARTH / r**3 * cross(u, inertia @ u)


@dataclass
class RigidBody:
    """Attitude state and its RK4 integrator (pure-float kernel for speed)."""

    q: np.ndarray  # ECI -> body, scalar last
    w: np.ndarray  # rad/s, SCB
    inertia: np.ndarray = field(default_factory=lambda: INERTIA_SCB.copy())

    def __post_init__(self) -> None:
        self.q = np.asarray(self.q, dtype=float) / np.linalg.norm(self.q)
        self.w = np.asarray(self.w, dtype=float)
        self._j = [list(map(float, row)) for row in self.inertia]
        self._ji = [list(map(float, row)) for row in np.linalg.inv(self.inertia)]

    def _deriv(self, q, w, tau):
        j, ji = self._j, self._ji
        w1, w2, w3 = w
        h1 = j[0][0] * w1 + j[0][1] * w2 + j[0][2] * w3
        h2 = j[1][0] * w1 + j[1][1] * w2 + j[1][2] * w3
        h3 = j[2][0] * w1 + j[2][1] * w2 + j[2][2] * w3
        # J ω̇ = τ − ω × (J ω)
        r1 = tau[0] - (w2 * h3 - w3 * h2)
        r2 = tau[1] - (w3 * h1 - w1 * h3)
        r3 = tau[2] - (w1 * h2 - w2 * h1)
        dw = (
            ji[0][0] * r1 + ji[0][1] * r2 + ji[0][2] * r3,
            ji[1][0] * r1 + ji[1][1] * r2 + ji[1][2] * r3,
            ji[2][0] * r1 + ji[2][1] * r2 + ji[2][2] * r3,
        )
        q1, q2, q3, q4 = q
        # q̇ = ½ Ω(ω) q, scalar last
        dq = (
            0.5 * (w3 * q2 - w2 * q3 + w1 * q4),
            0.5 * (-w3 * q1 + w1 * q3 + w2 * q4),
            0.5 * (w2 * q1 - w1 * q2 + w3 * q4),
            0.5 * (-w1 * q1 - w2 * q2 - w3 * q3),
        )
        return dq, dw

    def step(self, dt: float, torque: np.ndarray) -> None:
        """Advance by ``dt`` with the body torque ``torque`` (N·m) held constant."""
        tau = tuple(float(x) for x in torque)
        q0 = tuple(float(x) for x in self.q)
        w0 = tuple(float(x) for x in self.w)
        h = dt
        k1q, k1w = self._deriv(q0, w0, tau)
        q = tuple(a + 0.5 * h * b for a, b in zip(q0, k1q, strict=True))
        w = tuple(a + 0.5 * h * b for a, b in zip(w0, k1w, strict=True))
        k2q, k2w = self._deriv(q, w, tau)
        q = tuple(a + 0.5 * h * b for a, b in zip(q0, k2q, strict=True))
        w = tuple(a + 0.5 * h * b for a, b in zip(w0, k2w, strict=True))
        k3q, k3w = self._deriv(q, w, tau)
        q = tuple(a + h * b for a, b in zip(q0, k3q, strict=True))
        w = tuple(a + h * b for a, b in zip(w0, k3w, strict=True))
        k4q, k4w = self._deriv(q, w, tau)
        s = h / 6
        qn = [a + s * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(q0, k1q, k2q, k3q, k4q)]  # noqa: B905
        wn = [a + s * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(w0, k1w, k2w, k3w, k4w)]  # noqa: B905
        norm = math.sqrt(sum(x * x for x in qn))
        self.q = np.array([x / norm for x in qn])
        self.w = np.array(wn)

    def angular_momentum_eci(self) -> np.ndarray:
        return attitude_matrix(self.q).T @ (self.inertia @ self.w)

    def kinetic_energy(self) -> float:
        return 0.5 * float(self.w @ self.inertia @ self.w)


# --- surface forces -------------------------------------------------------------------------

FACE_NORMALS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float
)
SOLAR_PRESSURE_N_M2 = 4.56e-6  # at 1 AU, absorbed


@dataclass
class SurfaceModel:
    """A box of six faces; forces act at the face centres, torque about the centre of mass."""

    size_m: tuple[float, float, float] = (0.1, 0.1, 0.1)
    centre_of_mass_m: tuple[float, float, float] = (0.002, -0.003, 0.004)  # from the centre
    drag_coefficient: float = 2.2
    specular: float = 0.1  # specular reflectivity of the faces (rest absorbed)

    def __post_init__(self) -> None:
        sx, sy, sz = self.size_m
        half = np.array([sx, sy, sz]) / 2
        self.areas = np.array([sy * sz, sy * sz, sx * sz, sx * sz, sx * sy, sx * sy])
        self.arms = FACE_NORMALS * half - np.asarray(self.centre_of_mass_m)

    def solar_radiation_torque(self, sun_body: np.ndarray, pressure_n_m2: float) -> np.ndarray:
        cos = FACE_NORMALS @ sun_body
        lit = cos > 0
        if pressure_n_m2 <= 0 or not np.any(lit):
            return np.zeros(3)
        c = cos[lit][:, None]
        n = FACE_NORMALS[lit]
        a = self.areas[lit][:, None]
        spec = self.specular
        force = -pressure_n_m2 * a * c * ((1 - spec) * sun_body + 2 * spec * c * n)
        return cross(self.arms[lit], force).sum(axis=0)

    def aerodynamic_torque(self, v_rel_body_m_s: np.ndarray, density_kg_m3: float) -> np.ndarray:
        speed = float(np.linalg.norm(v_rel_body_m_s))
        if speed == 0 or density_kg_m3 <= 0:
            return np.zeros(3)
        v_hat = v_rel_body_m_s / speed
        cos = FACE_NORMALS @ v_hat
        facing = cos > 0
        force = (
            -0.5
            * density_kg_m3
            * self.drag_coefficient
            * speed**2
            * (self.areas[facing] * cos[facing])[:, None]
            * v_hat
        )
        return cross(self.arms[facing], force).sum(axis=0)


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
