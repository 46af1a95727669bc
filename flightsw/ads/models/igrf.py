"""IGRF-14: the International Geomagnetic Reference Field, 14th generation (S4.2).

Coefficients: IAGA's published table ``igrf14coeffs.txt`` (Schmidt semi-normalised Gauss
coefficients in nT, epochs 1900–2025, secular variation 2025–2030), shipped in ``data/``.
Between epochs the coefficients are interpolated linearly; after 2025 the secular
variation is applied, as IAGA prescribes. Valid 1900.0–2030.0.

The field is the negative gradient of the potential (geocentric spherical coordinates)::

    V = a Σ_n (a/r)^(n+1) Σ_m (g_n^m cos mφ + h_n^m sin mφ) P_n^m(cos θ)

with a = 6371.2 km, evaluated to a configurable degree (the report flew 6; truth uses 13).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

import numpy as np

REFERENCE_RADIUS_M = 6371.2e3
MAX_DEGREE = 13
VALID_FROM, VALID_TO = 1900.0, 2030.0


class IgrfRangeError(ValueError):
    """A date or degree outside what the IGRF-14 coefficients cover."""


@dataclass(frozen=True)
class Coefficients:
    epochs: np.ndarray  # (E,) years
    g: np.ndarray  # (E, 14, 14) nT, g[e, n, m]
    h: np.ndarray
    sv_g: np.ndarray  # (14, 14) nT/yr, after the last epoch
    sv_h: np.ndarray


@lru_cache(maxsize=1)
def coefficients() -> Coefficients:
    """Parse the shipped IAGA table once."""
    text = resources.files("flightsw.ads.models").joinpath("data/igrf14coeffs.txt").read_text()
    epochs: list[float] | None = None
    rows = []
    for line in text.splitlines():
        fields = line.split()
        if not fields or line.startswith("#"):
            continue
        if fields[0] == "g/h":
            epochs = [float(x) for x in fields[3:-1]]  # the last column is the SV
            continue
        if fields[0] in ("g", "h"):
            rows.append(fields)
    if epochs is None or not rows:
        raise RuntimeError("IGRF coefficient table is malformed: no header or no rows")
    n_e = len(epochs)
    g = np.zeros((n_e, MAX_DEGREE + 1, MAX_DEGREE + 1))
    h = np.zeros_like(g)
    sv_g = np.zeros((MAX_DEGREE + 1, MAX_DEGREE + 1))
    sv_h = np.zeros_like(sv_g)
    for fields in rows:
        kind, n, m = fields[0], int(fields[1]), int(fields[2])
        values = np.array([float(x) for x in fields[3:]])
        target, sv = (g, sv_g) if kind == "g" else (h, sv_h)
        target[:, n, m] = values[:n_e]
        sv[n, m] = values[n_e]
    return Coefficients(np.array(epochs), g, h, sv_g, sv_h)


def gauss_coefficients(decimal_year: float) -> tuple[np.ndarray, np.ndarray]:
    """g and h (14×14, nT) at ``decimal_year``."""
    if not VALID_FROM <= decimal_year <= VALID_TO:
        raise IgrfRangeError(
            f"IGRF-14 covers {VALID_FROM:.0f}-{VALID_TO:.0f}; got decimal year {decimal_year:.3f}"
        )
    c = coefficients()
    last = c.epochs[-1]
    if decimal_year >= last:
        dt = decimal_year - last
        return c.g[-1] + dt * c.sv_g, c.h[-1] + dt * c.sv_h
    i = int(np.searchsorted(c.epochs, decimal_year, side="right") - 1)
    f = (decimal_year - c.epochs[i]) / (c.epochs[i + 1] - c.epochs[i])
    return (1 - f) * c.g[i] + f * c.g[i + 1], (1 - f) * c.h[i] + f * c.h[i + 1]


def _flat(n: int, m: int) -> int:
    """Index of (n, m) in the flat, degree-major list of the Legendre terms."""
    return n * (n + 1) // 2 + m


_FLAT_SIZE = _flat(MAX_DEGREE, MAX_DEGREE) + 1
_ZERO = _FLAT_SIZE  # a slot that stays 0: P_{n−2}^m where m > n − 2


def _recursion_constants(degree: int) -> list[tuple]:
    """Per (n, m), degree-major: its flat index, the flat indices the Schmidt recursions
    (see :func:`field_spherical`) take it from, their factors, and (n + 1) and m."""
    out = []
    for n in range(1, degree + 1):
        for m in range(n + 1):
            if m == n:
                f = 1.0 if n == 1 else math.sqrt((2 * n - 1) / (2 * n))
                out.append((n, _flat(n, m), True, f, 0.0, _flat(n - 1, n - 1), _ZERO, n + 1, m))
            else:
                d = math.sqrt(n * n - m * m)
                k = math.sqrt((n - 1) ** 2 - m * m) if n > 1 else 0.0
                below = _flat(n - 2, m) if n - 2 >= m else _ZERO
                out.append(
                    (
                        n,
                        _flat(n, m),
                        False,
                        (2 * n - 1) / d,
                        k / d,
                        _flat(n - 1, m),
                        below,
                        n + 1,
                        m,
                    )
                )
    return out


_CONSTANTS = _recursion_constants(MAX_DEGREE)


def _flat_coefficients(g, h) -> tuple[list[float], list[float]]:
    """g and h indexed ``[n][m]`` as flat lists in the order of :data:`_CONSTANTS`."""
    gf, hf = [0.0] * _FLAT_SIZE, [0.0] * _FLAT_SIZE
    for n in range(MAX_DEGREE + 1):
        for m in range(n + 1):
            gf[_flat(n, m)], hf[_flat(n, m)] = float(g[n][m]), float(h[n][m])
    return gf, hf


@lru_cache(maxsize=4)
def _coefficients_flat(year_key: float) -> tuple[list[float], list[float]]:
    return _flat_coefficients(*gauss_coefficients(year_key))


def field_spherical(
    r_m: float, colatitude: float, longitude: float, g, h, degree: int
) -> tuple[float, float, float]:
    """(B_r, B_θ, B_φ) in nT at geocentric radius ``r_m``, colatitude and longitude (rad).

    Schmidt semi-normalised associated Legendre functions by the standard recursions:
    ``P_n^n = √((2n−1)/2n) sinθ P_{n−1}^{n−1}`` (``P_1^1 = sinθ``) and
    ``P_n^m = [(2n−1) cosθ P_{n−1}^m − √((n−1)²−m²) P_{n−2}^m] / √(n²−m²)``.
    ``g`` and ``h`` are indexed ``[n][m]`` (arrays or nested lists).
    """
    gf, hf = _flat_coefficients(g, h)
    return _field_flat(r_m, colatitude, longitude, gf, hf, degree)


def _field_flat(
    r_m: float, colatitude: float, longitude: float, gf, hf, degree: int
) -> tuple[float, float, float]:
    """:func:`field_spherical` on flat coefficient lists (:func:`_flat_coefficients`)."""
    ct, st = math.cos(colatitude), math.sin(colatitude)
    size = degree + 1
    p = [0.0] * (_FLAT_SIZE + 1)
    dp = [0.0] * (_FLAT_SIZE + 1)
    p[0] = 1.0
    cos_m = [math.cos(m * longitude) for m in range(size)]
    sin_m = [math.sin(m * longitude) for m in range(size)]
    ratio = REFERENCE_RADIUS_M / r_m
    powers = [ratio ** (n + 2) for n in range(size)]
    b_r = b_t = b_p = 0.0
    for n, i, diagonal, k1, k2, up, below, n1, m in _CONSTANTS:
        if n > degree:
            break
        if diagonal:
            if n > 1:
                pn = k1 * st * p[up]
                dpn = k1 * (ct * p[up] + st * dp[up])
            else:
                pn, dpn = st, ct
        else:
            pm1 = p[up]
            pn = k1 * ct * pm1 - k2 * p[below]
            dpn = k1 * (ct * dp[up] - st * pm1) - k2 * dp[below]
        p[i] = pn
        dp[i] = dpn
        gnm, hnm = gf[i], hf[i]
        cm, sm = cos_m[m], sin_m[m]
        power = powers[n]
        term = gnm * cm + hnm * sm
        b_r += n1 * power * term * pn
        b_t -= power * term * dpn
        if m:
            b_p += power * m * (gnm * sm - hnm * cm) * pn
    # B_φ = −(1/r sinθ) ∂V/∂φ; the P_n^m/sinθ ratio stays finite at the poles.
    b_p = b_p / st if st > 1e-12 else 0.0
    return b_r, b_t, b_p


def field_ecef(r_ecef_m: np.ndarray, decimal_year: float, degree: int = MAX_DEGREE) -> np.ndarray:
    """IGRF-14 field in nT, ECEF Cartesian, at the geocentric ECEF position ``r_ecef_m`` (m)."""
    if not 1 <= degree <= MAX_DEGREE:
        raise IgrfRangeError(f"IGRF degree must be 1-{MAX_DEGREE}, got {degree}")
    x, y, z = (float(v) for v in r_ecef_m)
    r = math.sqrt(x * x + y * y + z * z)
    if r < 0.5 * REFERENCE_RADIUS_M:
        raise IgrfRangeError(f"position {r / 1e3:.0f} km from the geocentre is inside the Earth")
    colat = math.acos(z / r)
    lon = math.atan2(y, x)
    if not VALID_FROM <= decimal_year <= VALID_TO:
        gauss_coefficients(decimal_year)  # raises with the message
    # Coefficients change by < 0.001 nT in 1e-5 yr (5 min): interpolate once per key.
    gf, hf = _coefficients_flat(round(decimal_year, 5))
    b_r, b_t, b_p = _field_flat(r, colat, lon, gf, hf, degree)
    st, ct = math.sin(colat), math.cos(colat)
    sp, cp = math.sin(lon), math.cos(lon)
    horizontal = b_r * st + b_t * ct
    return np.array([horizontal * cp - b_p * sp, horizontal * sp + b_p * cp, b_r * ct - b_t * st])


@lru_cache(maxsize=64)
def truncation_error_deg(
    degree: int, altitude_m: float = 700e3, decimal_year: float = 2005.0, up_to: int = MAX_DEGREE
) -> float:
    """Expected direction error (RMS over the sphere, degrees) of a model cut at ``degree``
    against the field to degree ``up_to``, from the Lowes-Mauersberger spectrum
    ``R_n = (n+1)(a/r)^(2n+4) Σ_m (g² + h²)``: omitted power over total, of which 2/3 is
    perpendicular to the field."""
    g, h = gauss_coefficients(decimal_year)
    ratio = REFERENCE_RADIUS_M / (REFERENCE_RADIUS_M + altitude_m)
    power = [
        (n + 1) * ratio ** (2 * n + 4) * float(np.sum(g[n, : n + 1] ** 2 + h[n, : n + 1] ** 2))
        for n in range(MAX_DEGREE + 1)
    ]
    omitted = math.sqrt(sum(power[degree + 1 : up_to + 1]))
    total = math.sqrt(sum(power[1 : up_to + 1]))
    return math.degrees(omitted * math.sqrt(2.0 / 3.0) / total)
