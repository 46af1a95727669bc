"""Time and Earth rotation for the truth world, from ERFA (``pyerfa``, the SOFA library).

* UTC as a two-part Julian date from Unix seconds, TT through ERFA's leap-second table.
* TEME -> Earth-fixed by the Greenwich mean sidereal time of IAU 1982 (``erfa.gmst82``):
  that angle is what defines TEME (Vallado, "Revisiting Spacetrack Report #3", 2006).
  UT1 is taken as UTC (|UT1 − UTC| < 0.9 s, 0.004° of longitude) and polar motion
  (< 0.5″) is left out.
"""

from __future__ import annotations

import math
import warnings
from datetime import UTC, datetime
from functools import lru_cache

import erfa
import numpy as np

UNIX_EPOCH_JD = 2440587.5
DAY_S = 86400.0


def julian_date(unix_time: float) -> tuple[float, float]:
    """UTC Julian date in two parts (whole day at midnight, fraction of the day)."""
    days, seconds = divmod(float(unix_time), DAY_S)
    return UNIX_EPOCH_JD + days, seconds / DAY_S


def terrestrial_time(unix_time: float) -> tuple[float, float]:
    utc1, utc2 = julian_date(unix_time)
    with warnings.catch_warnings():
        # Beyond ERFA's leap-second table the UTC-TAI offset is extrapolated ("dubious
        # year"): a second at most.
        warnings.simplefilter("ignore", erfa.ErfaWarning)
        tai1, tai2 = erfa.utctai(utc1, utc2)
    return erfa.taitt(tai1, tai2)


def rotation_about_z(angle: float) -> np.ndarray:
    """The frame rotation by ``angle`` about z (a vector's coordinates turn by −angle)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


@lru_cache(maxsize=16)
def teme_to_earth_fixed(unix_time: float) -> np.ndarray:
    """``r_ecef = M @ r_teme`` (read-only: the instants of a step ask for it several times)."""
    ut1, ut2 = julian_date(unix_time)
    m = rotation_about_z(float(erfa.gmst82(ut1, ut2)))
    m.flags.writeable = False
    return m


def as_datetime(unix_time: float) -> datetime:
    return datetime.fromtimestamp(float(unix_time), UTC).replace(tzinfo=None)


def calendar_unix(year: int, month: int, day: int, hour: int = 0, minute: int = 0) -> float:
    return datetime(year, month, day, hour, minute, tzinfo=UTC).timestamp()
