"""On-board Sun model (S4.3): ADS report eq. 8.1–8.4.

The low-precision solar coordinates (mean anomaly, ecliptic longitude with the equation of
centre, obliquity of the ecliptic) good to about 0.01° over 1950–2050, in the equator and
mean equinox of date, which differs from TEME by less than nutation (< 0.005°).
"""

from __future__ import annotations

import math

import numpy as np

from flightsw.ads.models.timescales import jd2000_days


def sun_direction(unix_time: float) -> np.ndarray:
    """Unit vector from the Earth to the Sun, TEME."""
    n = float(jd2000_days(unix_time))
    m = math.radians((357.528 + 0.9856003 * n) % 360.0)  # eq. 8.1
    v = math.radians(
        (280.461 + 0.9856474 * n + 1.915 * math.sin(m) + 0.020 * math.sin(2 * m)) % 360.0
    )  # eq. 8.2
    eps = math.radians(23.4393 - 0.0000004 * n)  # eq. 8.3
    return np.array(
        [math.cos(v), math.cos(eps) * math.sin(v), math.sin(eps) * math.sin(v)]
    )  # eq. 8.4


def sun_distance_au(unix_time: float) -> float:
    """Earth-Sun distance in AU, from the same mean anomaly (the Astronomical Almanac's
    low-precision formula, good to about 0.0003 AU)."""
    n = float(jd2000_days(unix_time))
    m = math.radians((357.528 + 0.9856003 * n) % 360.0)  # eq. 8.1
    return 1.00014 - 0.01671 * math.cos(m) - 0.00014 * math.cos(2 * m)
