"""Small-vector helpers for the hot loops (``np.cross`` costs ~10 µs a call on 3-vectors)."""

from __future__ import annotations

import numpy as np

from flightsw.vec import cross3


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product of 3-vectors or of rows of (N, 3) arrays."""
    if np.ndim(a) == 1 and np.ndim(b) == 1:
        return cross3(a, b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)
