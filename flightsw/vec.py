"""Small-vector arithmetic for the per-tick paths (``np.cross`` costs ~10 µs on 3-vectors,
most of it argument handling; this is ~1 µs)."""

from __future__ import annotations

import math

import numpy as np


def cross3(a, b) -> np.ndarray:
    """Cross product of two 3-vectors."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def norm(v) -> float:
    """Euclidean norm (Frobenius for a matrix), as ``np.linalg.norm(v)`` without its
    argument handling."""
    if isinstance(v, np.ndarray) and v.ndim == 1:
        return math.sqrt(float(v @ v))
    flat = np.asarray(v, dtype=float).ravel()
    return math.sqrt(float(flat @ flat))
