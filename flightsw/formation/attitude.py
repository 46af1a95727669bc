"""From a drag command to an attitude the ADCS can fly (DESIGN §5-6).

``u = ½ ρ C_D A``, so a command ``u`` asks for the projected area ``A = 2u/(ρ C_D)``. A box
of sides (a, b, c) seen along the unit direction d (body frame) shows
``A(d) = |d_x| b c + |d_y| a c + |d_z| a b``. For a 1U cube that is 100 cm² face-on and
√3·100 ≈ 173 cm² corner-on (not the report's hexagon of 259.8 cm²); commands beyond the
geometry are clipped. The flown attitude puts the velocity on the direction d found along
the arc from the +X face towards the (1, 1, 1) corner.
"""

from __future__ import annotations

import math

import numpy as np

RHO_600KM = 1.454e-13
CD = 1.0


def area_for_drag(u: float, density: float = RHO_600KM, cd: float = CD) -> float:
    return 2.0 * u / (density * cd)


def drag_for_area(area_m2: float, density: float = RHO_600KM, cd: float = CD) -> float:
    return 0.5 * density * cd * area_m2


def projected_area(direction: np.ndarray, dims_m: tuple[float, float, float]) -> float:
    d = np.abs(np.asarray(direction, dtype=float) / np.linalg.norm(direction))
    a, b, c = dims_m
    return float(d[0] * b * c + d[1] * a * c + d[2] * a * b)


def area_range(dims_m: tuple[float, float, float]) -> tuple[float, float]:
    """Smallest (a face) and largest (along the body diagonal weighted by the faces) area."""
    a, b, c = dims_m
    faces = np.array([b * c, a * c, a * b])
    return float(faces.min()), float(np.linalg.norm(faces))


def velocity_direction_for_area(area_m2: float, dims_m=(0.1, 0.1, 0.1)) -> np.ndarray:
    """A body direction showing ``area_m2`` to the flow (bisection along face -> maximum)."""
    a, b, c = dims_m
    faces = np.array([b * c, a * c, a * b])
    smallest = int(np.argmin(faces))
    start = np.zeros(3)
    start[smallest] = 1.0
    end = faces / np.linalg.norm(faces)  # the direction of the largest projected area
    lo, hi = 0.0, 1.0
    low_area, high_area = area_range(dims_m)
    target = min(max(area_m2, low_area), high_area)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        d = (1 - mid) * start + mid * end
        if projected_area(d, dims_m) < target:
            lo = mid
        else:
            hi = mid
    d = (1 - hi) * start + hi * end
    return d / np.linalg.norm(d)


def drag_quaternion(u: float, dims_m=(0.1, 0.1, 0.1), density: float = RHO_600KM) -> np.ndarray:
    """Quaternion (scalar last) of the rotation from the body +X axis to the direction
    that must face the velocity for drag ``u`` — the pointing reference relative to a frame
    whose x axis is the velocity."""
    d = velocity_direction_for_area(area_for_drag(u, density), dims_m)
    x = np.array([1.0, 0.0, 0.0])
    axis = np.cross(x, d)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return np.array([0.0, 0.0, 0.0, 1.0])
    angle = math.atan2(s, float(x @ d))
    return np.concatenate([axis / s * math.sin(angle / 2), [math.cos(angle / 2)]])
