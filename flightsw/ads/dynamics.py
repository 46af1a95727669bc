"""Rigid-body attitude dynamics of the satellite (ADS report §6.2 and eq. 11.2).

Shared by the truth world and the on-board filter (with its own parameters):

* the inertia of eq. 6.2 in the principal frame, and ``A = A_SCB^SCP`` of eq. 6.3
  (orthonormalised: the printed matrix is rounded to four decimals), so the inertia in the
  body frame is ``J_scb = Aᵀ J_p A``;
* Euler's equations ``J ω̇ = τ − ω × Jω`` and the kinematics ``q̇ = ½ Ω(ω) q`` (scalar
  last, ``A(q)`` ECI -> body), integrated by one fixed RK4 step with the torque held.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flightsw import constants as k
from flightsw.vec import cross3, floats, norm
from hal.icd import pointing

MU_EARTH = k.MU_EARTH_M3_S2  # m³/s²

# eq. 6.2
PRINCIPAL_INERTIA = np.array(pointing.PRINCIPAL_INERTIA_KG_M2)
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


def inertia_tensor(elements) -> np.ndarray:
    """The symmetric 3×3 tensor of six elements ``(Ixx, Iyy, Izz, Ixy, Ixz, Iyz)``, the
    order of :data:`flightsw.vec.SYMMETRIC_UNITS`."""
    xx, yy, zz, xy, xz, yz = elements
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def is_rigid(j: np.ndarray) -> bool:
    """A rigid body's inertia: positive principal moments, each less than the other two
    together."""
    moments = np.linalg.eigvalsh(j)
    return not (moments.min() <= 0 or 2 * moments.max() >= moments.sum())


def gravity_gradient_torque(r_body_m: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """``3 μ / r³ · r̂ × (J r̂)`` with ``r̂`` the geocentric position in the body frame."""
    r = float(norm(r_body_m))
    u = r_body_m / r
    return 3.0 * MU_EARTH / r**3 * cross3(u, inertia @ u)


def _deriv(q, w, tau, j, ji, hw=(0.0, 0.0, 0.0)):
    w1, w2, w3 = w
    h1 = j[0][0] * w1 + j[0][1] * w2 + j[0][2] * w3 + hw[0]
    h2 = j[1][0] * w1 + j[1][1] * w2 + j[1][2] * w3 + hw[1]
    h3 = j[2][0] * w1 + j[2][1] * w2 + j[2][2] * w3 + hw[2]
    # J ω̇ = τ − ω × (J ω + h_wheels)   (eq. 11.2; with wheels eq. 5.11–5.12)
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


def rk4_step(
    q, w, tau, dt: float, j, ji, wheel_momentum=(0.0, 0.0, 0.0)
) -> tuple[list[float], list[float]]:
    """One RK4 step of attitude and rate (plain floats for speed; ``j``, ``ji`` as nested
    lists); the quaternion comes back normalised. ``wheel_momentum`` (N·m·s, SCB, held
    over the step) adds the wheels' gyroscopic coupling; their motor torque is in ``tau``."""
    hw, q0, w0, tau = floats(wheel_momentum), floats(q), floats(w), floats(tau)
    h = dt
    k1q, k1w = _deriv(q0, w0, tau, j, ji, hw)
    qa = [a + 0.5 * h * b for a, b in zip(q0, k1q)]  # noqa: B905
    wa = [a + 0.5 * h * b for a, b in zip(w0, k1w)]  # noqa: B905
    k2q, k2w = _deriv(qa, wa, tau, j, ji, hw)
    qa = [a + 0.5 * h * b for a, b in zip(q0, k2q)]  # noqa: B905
    wa = [a + 0.5 * h * b for a, b in zip(w0, k2w)]  # noqa: B905
    k3q, k3w = _deriv(qa, wa, tau, j, ji, hw)
    qa = [a + h * b for a, b in zip(q0, k3q)]  # noqa: B905
    wa = [a + h * b for a, b in zip(w0, k3w)]  # noqa: B905
    k4q, k4w = _deriv(qa, wa, tau, j, ji, hw)
    s = h / 6
    qn = [a + s * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(q0, k1q, k2q, k3q, k4q)]  # noqa: B905
    wn = [a + s * (b + 2 * c + 2 * d + e) for a, b, c, d, e in zip(w0, k1w, k2w, k3w, k4w)]  # noqa: B905
    norm = math.sqrt(sum(x * x for x in qn))
    return [x / norm for x in qn], wn


def as_lists(m: np.ndarray) -> list[list[float]]:
    return [list(map(float, row)) for row in m]


# --- solar radiation pressure on a box --------------------------------------------------------

DRAG_COEFFICIENT = 2.2  # a flat plate in free-molecular flow, the usual CubeSat figure
FACE_NORMALS = np.array(
    [[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], dtype=float
)
SOLAR_PRESSURE_N_M2 = 4.56e-6  # P = F_s / c at 1 AU (formation report eq. 4.5)


@dataclass(frozen=True)
class Box:
    """The satellite as a box of ``size_m`` (m, along SCB) whose faces reflect ``specular``
    of the light specularly and absorb the rest; ``areas`` (m²) of its faces, in the order
    of :data:`FACE_NORMALS`."""

    size_m: tuple[float, ...] = (0.1, 0.1, 0.1)
    specular: float = 0.0
    areas: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        sx, sy, sz = floats(self.size_m)
        areas = np.array([sy * sz, sy * sz, sx * sz, sx * sz, sx * sy, sx * sy])
        object.__setattr__(self, "areas", areas)

    def aerodynamic_force(self, v_rel_body_m_s: np.ndarray, density_kg_m3: float) -> np.ndarray:
        """The drag (N, SCB) of air met at ``v_rel_body_m_s``: each face facing the flow
        (``c_i = n_i·v̂ > 0``) takes ``F_i = −½ ρ C_D v² A_i c_i v̂`` at its centre. As the
        absorbed light's, these forces have no moment about the box's centre, so the torque
        about a centre of mass at ``d`` is ``F × d``."""
        speed = float(norm(v_rel_body_m_s))
        if speed == 0.0:
            return np.zeros(3)
        v_hat = v_rel_body_m_s / speed
        projected = float(self.areas @ np.maximum(FACE_NORMALS @ v_hat, 0.0))
        return -0.5 * density_kg_m3 * DRAG_COEFFICIENT * speed * speed * projected * v_hat

    def solar_radiation_force(self, sun_body: np.ndarray, pressure_n_m2: float) -> np.ndarray:
        """The force (N, SCB) lit from ``sun_body`` (unit): each lit face ``i``
        (``c_i = n_i·ŝ > 0``) takes ``F_i = −P A_i c_i [(1−s) ŝ + 2 s c_i n_i]`` at its centre.

        The faces' forces have no moment about the box's centre: the absorbed parts sum to
        ``(V/2) Σ c_i n_i × ŝ = (V/2) ŝ × ŝ`` (the lit face of axis ``k`` shows ``A_k |s_k|``
        at ``h_k``, and ``A_k h_k`` is half the volume ``V`` for every axis), the reflected
        parts lie along the normals through it. About a centre of mass at ``d`` from the
        centre the torque is therefore ``F × d``: linear in ``d``, which the EKF estimates."""
        c = np.maximum(FACE_NORMALS @ sun_body, 0.0)
        w = pressure_n_m2 * self.areas * c
        s = self.specular
        return -float(np.sum(w) * (1.0 - s)) * sun_body - (2.0 * s * w * c) @ FACE_NORMALS
