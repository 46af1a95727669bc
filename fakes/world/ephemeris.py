"""Precise Sun position for the truth world, and the eclipse (shadow) function.

The Sun comes from ERFA (``pyerfa``, the SOFA-derived library behind astropy): Earth's
heliocentric and barycentric position and velocity (``epv00``, VSOP2000-fitted, a few km),
the aberration of light for an observer moving with the Earth and the satellite (``ab``),
and the IAU 2006/2000A bias-precession-nutation (``pnm06a``) into the true equator and
equinox of date, then into TEME by the equation of the equinoxes (both rotations held for
an hour: they move less than 0.01″ in it). Error well below 0.01°.
"""

from __future__ import annotations

import math
from functools import lru_cache

import erfa
import numpy as np

from fakes.world.frames import rotation_about_z as rotation_z
from fakes.world.frames import terrestrial_time as _tt
from fakes.world.vec import norm

AU_M = 149_597_870_700.0
SPEED_OF_LIGHT_M_S = 299_792_458.0
SUN_RADIUS_M = 695_700e3
EARTH_RADIUS_M = 6_378_137.0
SOLAR_FLUX_1AU_W_M2 = 1361.0
DAY_S = 86400.0


_FRAME_CACHE_S = 3600.0  # precession-nutation moves < 0.01″ in an hour of the cache


@lru_cache(maxsize=64)
def _frames_of_hour(hour: int) -> tuple[np.ndarray, np.ndarray]:
    """``(NPB, R_z(ee))`` at the start of the hour: the GCRS -> true-of-date and TOD -> TEME
    rotations."""
    tt1, tt2 = _tt(hour * _FRAME_CACHE_S)
    return erfa.pnm06a(tt1, tt2), rotation_z(float(erfa.ee06a(tt1, tt2)))


def sun_position_teme(
    unix_time: float, observer_velocity_teme_m_s: np.ndarray | None = None
) -> tuple[np.ndarray, float]:
    """Apparent direction to the Sun (unit, TEME) and its distance (m) from the geocentre.

    ``observer_velocity_teme_m_s`` (the satellite's velocity) adds its aberration (~5″).
    """
    tt1, tt2 = _tt(unix_time)
    pvh, pvb = erfa.epv00(tt1, tt2)
    sun_gcrs_au = -np.asarray(pvh["p"], dtype=float)
    distance_au = float(norm(sun_gcrs_au))
    v_obs = np.asarray(pvb["v"], dtype=float) * AU_M / DAY_S  # m/s, GCRS axes
    npb, teme_from_tod = _frames_of_hour(
        int(unix_time // _FRAME_CACHE_S)
    )  # GCRS -> true of date -> TEME
    if observer_velocity_teme_m_s is not None:
        v_obs = v_obs + npb.T @ teme_from_tod.T @ np.asarray(observer_velocity_teme_m_s)
    beta = v_obs / SPEED_OF_LIGHT_M_S
    bm1 = math.sqrt(1.0 - float(beta @ beta))
    apparent = erfa.ab(sun_gcrs_au / distance_au, beta, distance_au, bm1)
    direction = teme_from_tod @ (npb @ apparent)
    return direction / norm(direction), distance_au * AU_M


def solar_flux(distance_m: float) -> float:
    """Solar irradiance at ``distance_m`` from the Sun, W/m² (1361 W/m² at 1 AU)."""
    return SOLAR_FLUX_1AU_W_M2 * (AU_M / distance_m) ** 2


def eclipse_fraction(
    r_sat_m: np.ndarray,
    sun_dir: np.ndarray,
    sun_distance_m: float,
    earth_radius_m: float = EARTH_RADIUS_M,
) -> float:
    """Fraction of the solar disk visible from the satellite (1 sunlit, 0 umbra).

    Conical shadow: the Sun and the Earth as disks of their apparent angular radii; the
    hidden part of the solar disk is the area of overlap of the two circles.
    """
    r = np.asarray(r_sat_m, dtype=float)
    to_sun = sun_dir * sun_distance_m - r
    d_sun = float(norm(to_sun))
    d_earth = float(norm(r))
    a = math.asin(min(1.0, SUN_RADIUS_M / d_sun))  # apparent radius of the Sun
    b = math.asin(min(1.0, earth_radius_m / d_earth))  # apparent radius of the Earth
    cos_c = float(np.dot(to_sun, -r)) / (d_sun * d_earth)
    c = math.acos(max(-1.0, min(1.0, cos_c)))  # separation of the centres
    if c >= a + b:
        return 1.0
    if c <= b - a:
        return 0.0
    if c <= a - b:  # the Earth inside the solar disk (never from LEO, kept for completeness)
        return 1.0 - (b * b) / (a * a)
    # Area of intersection of two circles of radii a, b with centres c apart.
    x = (c * c + a * a - b * b) / (2 * c)
    y = math.sqrt(max(0.0, a * a - x * x))
    overlap = a * a * math.acos(x / a) + b * b * math.acos((c - x) / b) - c * y
    return max(0.0, min(1.0, 1.0 - overlap / (math.pi * a * a)))
