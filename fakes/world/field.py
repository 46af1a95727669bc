"""The truth's geomagnetic field: IGRF-14 from ``ppigrf`` (its coefficients and its own
spherical-harmonic code), plus a crustal and external part the on-board model cannot know.

``ppigrf`` is vectorised and costs ~15 ms a call whatever the number of points, so the field
along the orbit is evaluated in blocks of knots ahead of the satellite (the orbit does not
depend on the attitude) and interpolated linearly between them.

The crustal and external part (:class:`FieldDisturbance`): a uniform external field of the
magnetospheric currents that turns slowly (ring current, hours), and a smooth,
position-dependent part standing in for the crustal anomalies and field-aligned currents,
each seeded; together of RMS ``rms_nt`` (about 100-200 nT in the issue's reading of real
residuals against IGRF at LEO).
"""

from __future__ import annotations

import math

import numpy as np
import ppigrf

from fakes.world.frames import as_datetime, teme_to_earth_fixed

MAX_DEGREE = 13


def igrf_ecef_nt(r_ecef_m: np.ndarray, unix_time: float, degree: int = MAX_DEGREE) -> np.ndarray:
    """IGRF field (nT, Earth-fixed) at the rows of ``r_ecef_m`` (N, 3), one epoch for all."""
    r = np.atleast_2d(np.asarray(r_ecef_m, dtype=float))
    radius = np.linalg.norm(r, axis=1)
    colat = np.arccos(np.clip(r[:, 2] / radius, -1.0, 1.0))
    lon = np.arctan2(r[:, 1], r[:, 0])
    b_r, b_theta, b_phi = ppigrf.igrf_gc(
        radius / 1e3, np.degrees(colat), np.degrees(lon), as_datetime(unix_time),
        max_degree=degree,
    )  # fmt: skip
    b_r, b_theta, b_phi = (np.ravel(b) for b in (b_r, b_theta, b_phi))
    st, ct, sp, cp = np.sin(colat), np.cos(colat), np.sin(lon), np.cos(lon)
    radial = np.stack([st * cp, st * sp, ct], axis=1)
    south = np.stack([ct * cp, ct * sp, -st], axis=1)
    east = np.stack([-sp, cp, np.zeros_like(sp)], axis=1)
    return b_r[:, None] * radial + b_theta[:, None] * south + b_phi[:, None] * east


class FieldDisturbance:
    """What IGRF leaves out, nT in Earth-fixed axes, seeded."""

    def __init__(self, rms_nt: float, seed: int) -> None:
        rng = np.random.default_rng([seed, 77])
        self.rms = rms_nt
        d = rng.normal(size=3)
        self.external = rms_nt / math.sqrt(2) * d / np.linalg.norm(d)
        self.turn_axis = rng.normal(size=3)
        self.turn_axis /= np.linalg.norm(self.turn_axis)
        self.turn_rate = 2 * math.pi / rng.uniform(6 * 3600, 24 * 3600)  # rad/s
        self.k = rng.normal(size=(8, 3)) * 6.0
        self.phase = rng.uniform(0, 2 * math.pi, 8)
        # 8 waves of 3 components, sin² averaging ½: the position part has RMS rms/√2,
        # the external one the same, together rms
        self.amp = rng.normal(size=(8, 3)) * rms_nt / math.sqrt(24.0)

    def at(self, r_ecef_m: np.ndarray, t_s: float) -> np.ndarray:
        """Rows of ``r_ecef_m`` (N, 3) at ``t_s`` seconds after the world's start."""
        r = np.atleast_2d(r_ecef_m)
        if self.rms == 0:
            return np.zeros_like(r)
        angle = self.turn_rate * t_s
        e = self.turn_axis
        ext = (
            self.external * math.cos(angle)
            + np.cross(e, self.external) * math.sin(angle)
            + e * (e @ self.external) * (1 - math.cos(angle))
        )
        u = r / np.linalg.norm(r, axis=1)[:, None]
        return ext[None, :] + np.sin(u @ self.k.T + self.phase) @ self.amp


class FieldAlongOrbit:
    """The truth field (T, TEME) at times ``start + n·step``, evaluated ``block`` knots at a
    time, linear in between."""

    def __init__(
        self, position, start: float, step: float, degree: int, disturbance: FieldDisturbance,
        block: int = 120,
    ) -> None:  # fmt: skip
        self.position, self.start, self.step = position, start, step
        self.degree, self.disturbance, self.block = degree, disturbance, block
        self._first = 0  # knot index of _knots[0]
        self._knots = np.zeros((0, 3))

    def field_teme_t(self, times: np.ndarray, r_teme_m: np.ndarray) -> np.ndarray:
        """The truth field at the rows of ``r_teme_m`` at ``times`` (all within a few
        minutes: one IGRF epoch), tesla, TEME."""
        rotations = [teme_to_earth_fixed(float(t)) for t in times]  # each once
        ecef = np.array([m @ r for m, r in zip(rotations, r_teme_m, strict=True)])
        b = igrf_ecef_nt(ecef, float(times[0]), self.degree)
        b = b + self.disturbance.at(ecef, float(times[0]) - self.start)
        return np.array([m.T @ (bk * 1e-9) for m, bk in zip(rotations, b, strict=True)])

    def _ensure(self, index: int) -> None:
        have = self._first + len(self._knots)
        if self._first <= index and index + 1 < have:
            return
        first = index
        times = self.start + self.step * np.arange(first, first + self.block)
        r = np.array([self.position(float(t)) for t in times])
        self._knots = self.field_teme_t(times, r)
        self._first = first

    def at(self, t: float) -> np.ndarray:
        x = (t - self.start) / self.step
        index = math.floor(x + 1e-9)
        self._ensure(index)
        i = index - self._first
        f = x - index
        return (1 - f) * self._knots[i] + f * self._knots[i + 1]
