"""On-board orbit model (S4.1): SGP4 from an uploaded TLE, validated before it is used.

The report's Kepler model drifted 0.43° in 7 days; SGP4 (the ``sgp4`` package, the
reference implementation of Vallado et al.) is what the TLE was fitted with. A TLE from
ground is checked field by field against the NORAD column layout; every defect raises
:class:`TleError` naming the line, the columns and the field.
"""

from __future__ import annotations

import datetime as dt
import re
from dataclasses import dataclass

import numpy as np
from sgp4.api import Satrec

from flightsw.ads.models.timescales import julian_date_split


class TleError(ValueError):
    """A TLE that fails validation; the message names the field."""


class PropagationError(RuntimeError):
    """SGP4 could not propagate the element set to the requested time."""


@dataclass(frozen=True)
class _Field:
    name: str
    start: int  # 1-based column, as the format is documented
    end: int
    pattern: str


_INT = r"[ 0-9]*[0-9]"
_EXP = r"[ +-][0-9]{5}[+-][0-9]"  # implied decimal point, e.g. " 12345-3"
_LINE1 = (
    _Field("line number", 1, 1, r"1"),
    _Field("satellite number", 3, 7, r"[ 0-9A-Z][0-9 ]{3}[0-9]"),
    _Field("classification", 8, 8, r"[UCS ]"),
    _Field("international designator", 10, 17, r"[ 0-9A-Z]{8}"),
    _Field("epoch year", 19, 20, r"[0-9]{2}"),
    _Field("epoch day", 21, 32, r" {0,2}[0-9]{1,3}\.[0-9]{8}"),
    _Field("first derivative of mean motion", 34, 43, r"[ +-]\.[0-9]{8}"),
    _Field("second derivative of mean motion", 45, 52, _EXP),
    _Field("BSTAR drag term", 54, 61, _EXP),
    _Field("ephemeris type", 63, 63, r"[0-9 ]"),
    _Field("element set number", 65, 68, r"[ 0-9]{3}[0-9]"),
)
_LINE2 = (
    _Field("line number", 1, 1, r"2"),
    _Field("satellite number", 3, 7, r"[ 0-9A-Z][0-9 ]{3}[0-9]"),
    _Field("inclination", 9, 16, r" {0,2}[0-9]{1,3}\.[0-9]{4}"),
    _Field("right ascension of the ascending node", 18, 25, r" {0,2}[0-9]{1,3}\.[0-9]{4}"),
    _Field("eccentricity", 27, 33, r"[0-9]{7}"),
    _Field("argument of perigee", 35, 42, r" {0,2}[0-9]{1,3}\.[0-9]{4}"),
    _Field("mean anomaly", 44, 51, r" {0,2}[0-9]{1,3}\.[0-9]{4}"),
    _Field("mean motion", 53, 63, r" ?[0-9]{1,2}\.[0-9]{8}"),
    _Field("revolution number", 64, 68, r"[ 0-9]{4}[0-9]"),
)
_BLANKS = {1: (2, 9, 18, 33, 44, 53, 62, 64), 2: (2, 8, 17, 26, 34, 43, 52)}


def tle_checksum(line: str) -> int:
    """Mod-10 checksum of columns 1-68: the digits, plus 1 for every minus sign."""
    return sum(int(c) if c.isdigit() else (1 if c == "-" else 0) for c in line[:68]) % 10


def _check_line(line: str, number: int, fields: tuple[_Field, ...]) -> None:
    where = f"TLE line {number}"
    if not isinstance(line, str):
        raise TleError(f"{where}: expected text, got {type(line).__name__}")
    if len(line) != 69:
        raise TleError(f"{where}: expected 69 characters, got {len(line)}")
    if not line.isascii() or not line.isprintable():
        raise TleError(f"{where}: contains non-printable or non-ASCII characters")
    if line[0] != str(number):
        raise TleError(f"{where}, column 1 (line number): expected {number}, got {line[0]!r}")
    for col in _BLANKS[number]:
        if line[col - 1] != " ":
            raise TleError(f"{where}: column {col} must be blank (fields shifted?)")
    for f in fields:
        text = line[f.start - 1 : f.end]
        if not re.fullmatch(f.pattern, text):
            raise TleError(f"{where}, columns {f.start}-{f.end} ({f.name}): {text!r} is malformed")
    if not line[68].isdigit():
        raise TleError(f"{where}, column 69 (checksum): {line[68]!r} is not a digit")
    expected = tle_checksum(line)
    if int(line[68]) != expected:
        raise TleError(f"{where}, column 69 (checksum): expected {expected}, got {line[68]}")


def tle_epoch_unix(line1: str) -> float:
    """Epoch of a (validated) TLE as Unix time."""
    year = int(line1[18:20])
    year += 2000 if year < 57 else 1900
    day = float(line1[20:32])
    start = dt.datetime(year, 1, 1, tzinfo=dt.UTC).timestamp()
    return start + (day - 1.0) * 86400.0


def validate_tle(
    line1: str, line2: str, now_unix: float | None = None, max_future_days: float = 3.0
) -> None:
    """Raise :class:`TleError` unless the two lines are a well-formed, plausible TLE.

    With ``now_unix`` (the OBC's clock), an epoch more than ``max_future_days`` ahead of
    it is refused: such an element set was not made for this satellite's present.
    """
    for number, line in ((1, line1), (2, line2)):
        if not isinstance(line, str):
            raise TleError(f"TLE line {number}: expected text, got {type(line).__name__}")
    line1, line2 = line1.rstrip("\r\n"), line2.rstrip("\r\n")
    _check_line(line1, 1, _LINE1)
    _check_line(line2, 2, _LINE2)
    if line1[2:7] != line2[2:7]:
        raise TleError(f"satellite number differs between lines: {line1[2:7]!r} and {line2[2:7]!r}")
    day = float(line1[20:32])
    if not 1.0 <= day < 367.0:
        raise TleError(f"TLE line 1, columns 21-32 (epoch day): {day} outside 1-366")
    ranges = (
        ("inclination", 9, 16, 0.0, 180.0),
        ("right ascension of the ascending node", 18, 25, 0.0, 360.0),
        ("argument of perigee", 35, 42, 0.0, 360.0),
        ("mean anomaly", 44, 51, 0.0, 360.0),
        ("mean motion", 53, 63, 0.05, 20.0),
    )
    for name, start, end, low, high in ranges:
        value = float(line2[start - 1 : end])
        if not low <= value <= high:
            raise TleError(
                f"TLE line 2, columns {start}-{end} ({name}): {value} outside [{low}, {high}]"
            )
    if now_unix is not None:
        ahead = (tle_epoch_unix(line1) - now_unix) / 86400.0
        if ahead > max_future_days:
            raise TleError(
                f"TLE line 1, columns 19-32 (epoch): {ahead:.1f} days ahead of the on-board "
                f"clock (at most {max_future_days} allowed)"
            )


class Orbit:
    """SGP4 propagation of a validated TLE; positions in TEME."""

    def __init__(self, line1: str, line2: str, satrec: Satrec) -> None:
        self.line1, self.line2 = line1, line2
        self._satrec = satrec
        self.epoch_unix = tle_epoch_unix(line1)

    @classmethod
    def from_tle(
        cls, line1: str, line2: str, now_unix: float | None = None, max_future_days: float = 3.0
    ) -> Orbit:
        """Validate (see :func:`validate_tle`) and load a TLE."""
        line1, line2 = line1.rstrip("\r\n"), line2.rstrip("\r\n")
        validate_tle(line1, line2, now_unix, max_future_days)
        satrec = Satrec.twoline2rv(line1, line2)
        if satrec.error:
            raise TleError(f"SGP4 rejected the element set (error {satrec.error})")
        return cls(line1, line2, satrec)

    def position_velocity(self, unix_time: float) -> tuple[np.ndarray, np.ndarray]:
        """TEME position (km) and velocity (km/s) at ``unix_time``."""
        jd, fr = julian_date_split(unix_time)
        error, r, v = self._satrec.sgp4(jd, fr)
        if error:
            raise PropagationError(f"SGP4 error {error} at unix time {unix_time:.0f}")
        return np.array(r), np.array(v)
