"""Time scales. The OBC clock is UTC Unix time in seconds (DESIGN §4).

UT1 − UTC (< 0.9 s) is neglected: it moves the Earth's rotation angle by < 0.004°.
"""

from __future__ import annotations

import datetime as dt

import numpy as np

UNIX_EPOCH_JD = 2440587.5  # 1970-01-01T00:00:00 UTC
J2000_JD = 2451545.0  # 2000-01-01T12:00:00
SECONDS_PER_DAY = 86400.0
DAYS_PER_JULIAN_CENTURY = 36525.0


def julian_date(unix_time: float | np.ndarray) -> np.ndarray:
    """Julian date of a Unix time (one float: ~20 µs resolution, enough for attitude)."""
    return UNIX_EPOCH_JD + np.asarray(unix_time, dtype=float) / SECONDS_PER_DAY


def julian_date_split(unix_time: float) -> tuple[float, float]:
    """Julian date as (whole day at midnight, fraction), for full precision (sgp4, erfa)."""
    days = unix_time / SECONDS_PER_DAY
    whole = np.floor(days)
    return UNIX_EPOCH_JD + whole, float(days - whole)


def jd2000_days(unix_time: float | np.ndarray) -> np.ndarray:
    """Days since J2000.0."""
    return julian_date(unix_time) - J2000_JD


def julian_centuries(unix_time: float | np.ndarray) -> np.ndarray:
    """Julian centuries since J2000.0 (the T of IAU-82 and of the Sun model)."""
    return jd2000_days(unix_time) / DAYS_PER_JULIAN_CENTURY


def decimal_year(unix_time: float) -> float:
    """Calendar year with its fraction (the time argument of IGRF)."""
    t = dt.datetime.fromtimestamp(unix_time, tz=dt.UTC)
    start = dt.datetime(t.year, 1, 1, tzinfo=dt.UTC).timestamp()
    end = dt.datetime(t.year + 1, 1, 1, tzinfo=dt.UTC).timestamp()
    return t.year + (unix_time - start) / (end - start)


def unix_time(
    year: int, month: int, day: int, hour: int = 0, minute: int = 0, second: float = 0.0
) -> float:
    """Unix time of a UTC calendar date."""
    whole = dt.datetime(year, month, day, hour, minute, tzinfo=dt.UTC).timestamp()
    return whole + second
