"""Small-vector helpers of the truth world (``np.cross`` costs ~10 µs a call on 3-vectors).

The world keeps its own: it must not share a line of arithmetic with the flight software it
judges (a bug in one would hide in both).
"""

from __future__ import annotations

import math

import numpy as np


def cross3(a, b) -> np.ndarray:
    """Cross product of two 3-vectors, in plain floats."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of 3-vectors or of rows of (N, 3) arrays."""
    if np.ndim(a) == 1 and np.ndim(b) == 1:
        return cross3(a, b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def norm(v) -> float:
    """Euclidean length of a 3-vector (``math.hypot``: no numpy call)."""
    return math.hypot(float(v[0]), float(v[1]), float(v[2]))


def body_from_inertial(q) -> np.ndarray:
    """The direction-cosine matrix of a unit quaternion ``[q1, q2, q3, q4]`` (scalar last),
    taking inertial vectors into the body: the rotation by ``−θ`` about the axis, built from
    Rodrigues' formula ``cos θ I − sin θ [e×] + (1 − cos θ) e eᵀ``."""
    q1, q2, q3, q4 = float(q[0]), float(q[1]), float(q[2]), float(q[3])
    v = np.array([q1, q2, q3])
    skew = np.array([[0.0, -q3, q2], [q3, 0.0, -q1], [-q2, q1, 0.0]])
    # cos θ = q4² − |v|², sin θ e = 2 q4 v, (1 − cos θ) e eᵀ = 2 v vᵀ
    return (q4 * q4 - v @ v) * np.eye(3) - 2.0 * q4 * skew + 2.0 * np.outer(v, v)


def small_rotation(rotation_vector_rad) -> np.ndarray:
    """The rotation matrix of a rotation vector (axis × angle), by Rodrigues' formula."""
    r = np.asarray(rotation_vector_rad, dtype=float)
    angle = float(np.linalg.norm(r))
    if angle == 0:
        return np.eye(3)
    e = r / angle
    skew = np.array([[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]])
    return (
        math.cos(angle) * np.eye(3)
        + math.sin(angle) * skew
        + (1 - math.cos(angle)) * np.outer(e, e)
    )
