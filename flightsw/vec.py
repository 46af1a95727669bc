"""Small-vector arithmetic for the per-tick paths (``np.cross`` costs ~10 µs on 3-vectors,
most of it argument handling; this is ~1 µs)."""

from __future__ import annotations

import math

import numpy as np


def floats(v) -> list[float]:
    """The components of a vector as Python floats: arithmetic on numpy scalars costs
    several times more than on floats."""
    if type(v) is np.ndarray:
        return v.tolist()
    return [float(x) for x in v]


def cross3(a, b) -> np.ndarray:
    """Cross product of two 3-vectors."""
    a0, a1, a2 = floats(a)
    b0, b1, b2 = floats(b)
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def norm(v) -> float:
    """Euclidean norm (Frobenius for a matrix), as ``np.linalg.norm(v)`` without its
    argument handling."""
    if type(v) is np.ndarray and v.ndim == 1:
        return math.hypot(*v.tolist())
    flat = np.asarray(v, dtype=float).ravel()
    return math.sqrt(float(flat @ flat))


# The six symmetric unit matrices (three diagonal, three off-diagonal pairs): the basis a
# symmetric 3×3 matrix is estimated in (the inertia's error, a magnetometer's scale and
# non-orthogonality).
SYMMETRIC_UNITS = np.array(
    [
        [[1, 0, 0], [0, 0, 0], [0, 0, 0]],
        [[0, 0, 0], [0, 1, 0], [0, 0, 0]],
        [[0, 0, 0], [0, 0, 0], [0, 0, 1]],
        [[0, 1, 0], [1, 0, 0], [0, 0, 0]],
        [[0, 0, 1], [0, 0, 0], [1, 0, 0]],
        [[0, 0, 0], [0, 0, 1], [0, 1, 0]],
    ],
    dtype=float,
)
SYMMETRIC_UNITS.flags.writeable = False
