"""Quaternions, scalar last ``[q1, q2, q3, q4]`` (DESIGN §4, as in the ADS report).

``attitude_matrix(q)`` is ``A(q)``: it maps ECI vectors into the body frame,
``v_body = A(q) @ v_eci``. The product convention is Markley's: ``A(q ⊗ p) = A(q) A(p)``.
"""

from __future__ import annotations

import math

import numpy as np

from flightsw.vec import cross3, floats, norm


def attitude_matrix(q: np.ndarray) -> np.ndarray:
    """``A(q)``, ECI -> body, for a unit scalar-last quaternion."""
    q1, q2, q3, q4 = floats(q)
    return np.array([
        [q1*q1 - q2*q2 - q3*q3 + q4*q4, 2*(q1*q2 + q3*q4), 2*(q1*q3 - q2*q4)],
        [2*(q1*q2 - q3*q4), -q1*q1 + q2*q2 - q3*q3 + q4*q4, 2*(q2*q3 + q1*q4)],
        [2*(q1*q3 + q2*q4), 2*(q2*q3 - q1*q4), -q1*q1 - q2*q2 + q3*q3 + q4*q4],
    ])  # fmt: skip


def multiply(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``q ⊗ p`` such that ``A(q ⊗ p) = A(q) A(p)`` (rotation p first, then q)."""
    q1, q2, q3, q4 = floats(q)
    p1, p2, p3, p4 = floats(p)
    return np.array([
        q4 * p1 + q3 * p2 - q2 * p3 + q1 * p4,
        -q3 * p1 + q4 * p2 + q1 * p3 + q2 * p4,
        q2 * p1 - q1 * p2 + q4 * p3 + q3 * p4,
        -q1 * p1 - q2 * p2 - q3 * p3 + q4 * p4,
    ])  # fmt: skip


def conjugate(q: np.ndarray) -> np.ndarray:
    q1, q2, q3, q4 = floats(q)
    return np.array([-q1, -q2, -q3, q4])


def from_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Quaternion of a frame rotation by ``angle`` about ``axis`` (as eq. 8.6 writes them)."""
    axis = np.asarray(axis, dtype=float) / norm(axis)
    return np.concatenate([axis * math.sin(angle / 2), [math.cos(angle / 2)]])


def angle_between(q: np.ndarray, p: np.ndarray) -> float:
    """Rotation angle (rad) taking attitude ``p`` to attitude ``q`` (atan2 form: exact
    to rounding even for angles of 1e-9°, where ``2 acos(q·p)`` is not)."""
    d = multiply(q, conjugate(p))
    return 2.0 * math.atan2(float(norm(d[:3])), abs(float(d[3])))


def vector_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between two vectors, accurate at small angles."""
    return math.atan2(float(norm(cross3(a, b))), float(np.dot(a, b)))
