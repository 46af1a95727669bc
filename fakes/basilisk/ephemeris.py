"""The Sun and the Earth's orientation the Basilisk world is given, written each step.

Basilisk takes both from SPICE kernels, which are fetched at run time and cannot be here;
this module computes them from ERFA (``pyerfa``) on its own path, apart from the other
truth world's ephemeris:

* the Sun: the geometric geocentric Sun of ERFA's ``epv00`` (no aberration: what a SPICE
  ``LT``-free state gives), rotated from GCRS into TEME by the IAU 1976/1980
  precession-nutation (``pnm80``) and the 1994 equation of the equinoxes (``eqeq94``) —
  the classical definition of TEME's true equator and mean equinox;
* the Earth: Basilisk's inertial frame is TEME; the Earth-fixed frame turns from it by the
  Greenwich mean sidereal time of IAU 1982 (``gmst82``, UT1 taken as UTC), the angle that
  defines TEME.
"""

from __future__ import annotations

import math
import warnings
from datetime import UTC, datetime

import erfa
import numpy as np

AU_M = 149_597_870_700.0
UNIX_EPOCH_JD = 2440587.5
DAY_S = 86400.0
EARTH_ROTATION_RAD_S = 7.2921158553e-5  # the sidereal rate, for J20002Pfix_dot


def _utc(unix_time: float) -> tuple[float, float]:
    days, seconds = divmod(float(unix_time), DAY_S)
    return UNIX_EPOCH_JD + days, seconds / DAY_S


def _tt(unix_time: float) -> tuple[float, float]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", erfa.ErfaWarning)  # beyond the leap-second table
        return erfa.taitt(*erfa.utctai(*_utc(unix_time)))


def _rz(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])


def sun_teme_m(unix_time: float) -> np.ndarray:
    """The geometric position of the Sun from the geocentre, TEME, metres."""
    tt1, tt2 = _tt(unix_time)
    pvh, _ = erfa.epv00(tt1, tt2)
    sun_gcrs = -np.asarray(pvh["p"], dtype=float) * AU_M
    tod_from_gcrs = erfa.pnm80(tt1, tt2)
    teme_from_tod = _rz(float(erfa.eqeq94(tt1, tt2)))  # TEME's x: the mean equinox
    return teme_from_tod @ (tod_from_gcrs @ sun_gcrs)


def earth_fixed_from_teme(unix_time: float) -> np.ndarray:
    """``r_ecef = M @ r_teme``."""
    return _rz(float(erfa.gmst82(*_utc(unix_time))))


def earth_fixed_from_teme_rate(unix_time: float) -> np.ndarray:
    """d/dt of :func:`earth_fixed_from_teme`."""
    m = earth_fixed_from_teme(unix_time)
    omega = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    return EARTH_ROTATION_RAD_S * omega @ m


def fractional_year(unix_time: float) -> float:
    """The decimal year the World Magnetic Model is evaluated at."""
    when = datetime.fromtimestamp(float(unix_time), UTC)
    start = datetime(when.year, 1, 1, tzinfo=UTC).timestamp()
    end = datetime(when.year + 1, 1, 1, tzinfo=UTC).timestamp()
    return when.year + (float(unix_time) - start) / (end - start)
