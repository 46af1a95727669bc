"""Plausibility of one tick's measurements, beyond the checksum (ADS report §3.6).

The checksum and the repeated read (:mod:`flightsw.pic_client`) guard the bytes; these
checks guard the physics: what the PIC itself reports broken (its error vector), field
strength against the on-board model, how far the field and Sun directions may turn in a
tick, the Sun-field angle against the models' (it does not depend on the attitude), the
size of the sun signal against the irradiance, and, with a converged filter, the one sun
sensor or magnetometer axis that alone disagrees with it. A measurement that fails is
kept out of attitude determination for the tick and named in housekeeping; the sensors
the checks point at are *suspects*, which the ADCS thread may exclude automatically
(``ads.auto_exclude``) or leave to ground (the report's low-autonomy design).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from flightsw.ads.config import ProcessingConfig
from flightsw.ads.processing import Measurements, VectorMeasurement, full_sun_current_a
from flightsw.vec import norm
from hal.icd import board as hw
from hal.icd.protocol import ErrorFlags, Housekeeping, Mode

E = ErrorFlags
MAG_AXIS_BITS = (E.MAG_X, E.MAG_Y, E.MAG_Z)  # magnetometer axes A, B, C (table G.3)
DIRECTION_NOISE_DEG = 3.0  # what noise and albedo may add to a direction's turn per tick


@dataclass(frozen=True)
class Verdict:
    measurements: Measurements  # with what failed taken out
    flags: tuple[str, ...] = ()  # one line per failed check, for housekeeping
    suspects: tuple[tuple[str, int], ...] = ()  # ("sun", 0-5) or ("mag", 0-2)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, float(a @ b)))))


def _without(m: Measurements, what: str, reason: str) -> Measurements:
    if what == "sun":
        return dataclasses.replace(m, sun=VectorMeasurement(None, reason), sun_partial=None)
    return dataclasses.replace(m, field=VectorMeasurement(None, reason), field_body_t=None)


def isolate_single_fault(
    m: Measurements,
    expected_sun_a: np.ndarray | None,
    expected_field_mag_t: np.ndarray | None,
    sun_tolerance: float = 0.3,
    field_tolerance: float = 0.2,
    full_sun_a: float = full_sun_current_a(),
) -> tuple[tuple[str, int], ...]:
    """Name the one sensor that disagrees with where a converged filter puts the Sun and
    the field: a sun sensor whose current is off its expected value by more than
    ``sun_tolerance`` of a full-sun reading, or a magnetometer axis off by more than
    ``field_tolerance`` of the field strength, *while every other one of its family agrees
    within half that*. More than one disagreeing means the prediction, not a sensor, is
    wrong: nobody is named. ``expected_field_mag_t`` is in the magnetometer frame."""
    out: list[tuple[str, int]] = []
    if expected_sun_a is not None:
        residual = np.abs(m.sun_currents_a - expected_sun_a) / full_sun_a
        residual[np.isnan(residual)] = 0.0  # a sensor left out has nothing to disagree with
        out += _the_one("sun", residual, sun_tolerance)
    if expected_field_mag_t is not None and m.field_body_t is not None:
        measured = hw.MAG_TO_SCB.T @ m.field_body_t
        strength = float(norm(expected_field_mag_t))
        if strength > 0:
            out += _the_one(
                "mag", np.abs(measured - expected_field_mag_t) / strength, field_tolerance
            )
    return tuple(out)


def _the_one(family: str, residual: np.ndarray, tolerance: float) -> list[tuple[str, int]]:
    worst = int(np.argmax(residual))
    if residual[worst] <= tolerance:  # everyone agrees: the usual case, decided at once
        return []
    others = np.delete(residual, worst)
    return [(family, worst)] if float(others.max()) < tolerance / 2 else []


def screen(
    hk: Housekeeping,
    m: Measurements,
    config: ProcessingConfig,
    model_field_t: float,
    previous: Measurements | None = None,
    dt: float = 1.0,
    isolated: tuple[tuple[str, int], ...] = (),
    model_angle_deg: float | None = None,
    full_sun_a: float = full_sun_current_a(),
) -> Verdict:
    """Check ``m`` (processed from ``hk``).

    ``previous``: the last tick's screened measurements, ``dt`` seconds ago; ``isolated``:
    sensors :func:`isolate_single_fault` named, already left out of ``m``;
    ``model_angle_deg``: the angle between the modelled Sun and field directions, which
    the measured pair must reproduce whatever the attitude; ``full_sun_a``: the current
    of a sensor facing the Sun at today's distance."""
    if not config.plausibility:
        return Verdict(m)
    flags: list[str] = [
        f"{'sun sensor' if kind == 'sun' else 'magnetometer axis'} "
        f"{i + 1 if kind == 'sun' else 'ABC'[i]} disagrees with the converged estimate: left out"
        for kind, i in isolated
    ]
    suspects: list[tuple[str, int]] = list(isolated)

    def drop(what: str, reason: str) -> None:
        nonlocal m
        if (m.sun if what == "sun" else m.field).valid:
            m = _without(m, what, reason)
        flags.append(f"{what}: {reason}")

    # The PIC's own diagnosis (table G.3), and a PIC that has just restarted.
    error = hk.error
    if hk.mode is Mode.INIT:
        drop("sun", "PIC in INIT: its samples are reset values or self-test")
        drop("field", "PIC in INIT: its samples are reset values or self-test")
    if E.ADC in error:
        drop("sun", "PIC reports its ADC failed")
        drop("field", "PIC reports its ADC failed")
    for bit, what in ((E.MUX_1, "multiplexer 1"), (E.REF_1V22, "1.22 V reference")):
        if bit in error:
            drop("sun", f"PIC reports {what} failed")
    if E.SUN_SENSOR in error:
        drop("sun", "PIC reports an impossible sun-sensor reading")
    for axis, bit in enumerate(MAG_AXIS_BITS):
        if bit in error:
            drop("field", f"PIC reports magnetometer axis {'ABC'[axis]} failed")
            suspects.append(("mag", axis))
    if E.MAG_SET_RESET in error:
        drop("field", "PIC reports the set/reset circuit failed")

    # Field strength against the model, and the field's turn since the last tick.
    if m.field.valid and m.field_body_t is not None and model_field_t > 0:
        ratio = float(norm(m.field_body_t)) / model_field_t
        if abs(ratio - 1.0) > config.field_strength_tolerance:
            drop("field", f"|B| is {ratio:.2f} of the model's {model_field_t * 1e9:.0f} nT")
    limit = config.max_body_rate_deg_s * dt + DIRECTION_NOISE_DEG
    if previous is not None and dt <= 5.0:
        for what in ("field", "sun"):
            now, before = getattr(m, what), getattr(previous, what)
            if now.valid and before.valid:
                turn = _angle_deg(now.vector, before.vector)
                if turn > limit:
                    drop(what, f"turned {turn:.1f}° in {dt:.0f} s (at most {limit:.1f}°)")

    # The angle between the Sun and the field does not depend on the attitude: the body
    # pair must show the angle the models give (a drifted sensor bends its vector).
    if model_angle_deg is not None and m.sun.vector is not None and m.field.vector is not None:
        measured = _angle_deg(m.sun.vector, m.field.vector)
        off = abs(measured - model_angle_deg)
        if off > config.pair_angle_tolerance_deg + 3 * config.field_sigma():
            what = "field" if "field" in " ".join(flags) else "sun"
            drop(
                what,
                f"Sun-field angle {measured:.1f}° against the models' {model_angle_deg:.1f}°",
            )

    # The sun signal's size against the irradiance (with the Earth's albedo on top).
    if m.sun.valid and not m.sun.degraded:
        c = np.nan_to_num(m.sun_currents_a)
        size = float(norm(c[0::2] - c[1::2])) / full_sun_a
        low, high = config.sun_magnitude_range
        if not low <= size <= high:
            drop("sun", f"signal {size:.2f} of full sun (expected {low}-{high})")
    return Verdict(m, tuple(flags), tuple(suspects))
