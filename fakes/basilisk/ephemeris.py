"""The Sun and the Earth's orientation the Basilisk world is given, written each step.

Basilisk takes both from SPICE kernels, which are fetched at run time and cannot be here:

* the Sun: the geometric geocentric Sun of ERFA's ``epv00`` (no aberration: what a SPICE
  ``LT``-free state gives), rotated from GCRS into TEME by the IAU 1976/1980
  precession-nutation (``pnm80``) and the 1994 equation of the equinoxes (``eqeq94``) —
  the classical definition of TEME's true equator and mean equinox. This is a path of its
  own, apart from the other truth world's Sun (IAU 2006/2000A with aberration), so that
  the two worlds' Suns check each other;
* the Earth: Basilisk's inertial frame is TEME; the Earth-fixed frame turns from it by the
  Greenwich mean sidereal time of IAU 1982, the angle that defines TEME — the time scales
  and that rotation are the truth's frames (:mod:`fakes.world.frames`), not a second copy.
"""

from __future__ import annotations

from datetime import UTC, datetime

import erfa
import numpy as np

from fakes.world.frames import (
    UNIX_EPOCH_JD,
    rotation_about_z,
    teme_to_earth_fixed,
    terrestrial_time,
)

__all__ = ["UNIX_EPOCH_JD", "sun_teme_m", "earth_fixed_from_teme", "fractional_year"]

AU_M = 149_597_870_700.0
EARTH_ROTATION_RAD_S = 7.2921158553e-5  # the sidereal rate, for J20002Pfix_dot
_OMEGA = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def sun_teme_m(unix_time: float) -> np.ndarray:
    """The geometric position of the Sun from the geocentre, TEME, metres."""
    tt1, tt2 = terrestrial_time(unix_time)
    pvh, _ = erfa.epv00(tt1, tt2)
    sun_gcrs = -np.asarray(pvh["p"], dtype=float) * AU_M
    tod_from_gcrs = erfa.pnm80(tt1, tt2)
    teme_from_tod = rotation_about_z(float(erfa.eqeq94(tt1, tt2)))  # x: the mean equinox
    return teme_from_tod @ (tod_from_gcrs @ sun_gcrs)


def earth_fixed_from_teme(unix_time: float) -> tuple[np.ndarray, np.ndarray]:
    """``(M, dM/dt)`` with ``r_ecef = M @ r_teme``: Basilisk's ``J20002Pfix`` and its rate."""
    m = teme_to_earth_fixed(unix_time)
    return m, EARTH_ROTATION_RAD_S * _OMEGA @ m


def fractional_year(unix_time: float) -> float:
    """The decimal year the World Magnetic Model is evaluated at."""
    when = datetime.fromtimestamp(float(unix_time), UTC)
    start = datetime(when.year, 1, 1, tzinfo=UTC).timestamp()
    end = datetime(when.year + 1, 1, 1, tzinfo=UTC).timestamp()
    return when.year + (float(unix_time) - start) / (end - start)
