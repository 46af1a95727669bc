"""Frames: TEME (what SGP4 gives, this project's ECI) and ECEF, related by GMST IAU-82.

Polar motion (< 0.5″, ~15 m on the ground) is neglected; so is UT1 − UTC.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from flightsw.ads.models.timescales import jd2000_days, julian_centuries


def gmst_iau82(unix_time: float) -> float:
    """Greenwich mean sidereal time, rad (IAU-82, Vallado eq. 3-47)."""
    t = float(julian_centuries(unix_time))
    seconds = (
        67310.54841
        + (876600.0 * 3600.0 + 8640184.812866) * t
        + 0.093104 * t * t
        - 6.2e-6 * t * t * t
    )
    return math.radians((seconds % 86400.0) / 240.0)


def rotation_z(angle: float) -> np.ndarray:
    """Frame rotation about z by ``angle`` (vectors appear rotated by −angle)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


@lru_cache(maxsize=8)
def teme_to_ecef(unix_time: float) -> np.ndarray:
    """3×3 matrix taking TEME vectors into ECEF: ``r_ecef = M @ r_teme`` (read-only: the
    few instants of a tick ask for it several times and share one)."""
    m = rotation_z(gmst_iau82(unix_time))
    m.flags.writeable = False
    return m


def ecef_to_teme(unix_time: float) -> np.ndarray:
    """Inverse of :func:`teme_to_ecef`."""
    return teme_to_ecef(unix_time).T


def earth_rotation_rate() -> float:
    """Mean angular velocity of the Earth, rad/s (for velocities between the frames)."""
    return 7.292115146706979e-5


__all__ = [
    "gmst_iau82",
    "teme_to_ecef",
    "ecef_to_teme",
    "rotation_z",
    "earth_rotation_rate",
    "jd2000_days",
]
