"""What the ADCS thread tells ground of a tick: the stored housekeeping record, the reply to
``status`` and the status line, all built from one reading of the tick (:func:`tick_fields`)
so that the three never disagree."""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import numpy as np

from flightsw.ads import processing
from flightsw.ads.config import ProcessingConfig
from flightsw.ads.pipeline import AdsOutput
from flightsw.ads.quaternion import attitude_matrix
from flightsw.hkstore import HkRecord
from flightsw.vec import cross3, norm
from hal.icd import board
from hal.icd import protocol as p


@dataclass
class TickRecord:
    """What one tick read and made."""

    tick: int
    utc: float
    housekeeping: p.Housekeeping | None
    raw: bytes | None
    failure: str | None
    ads: AdsOutput | None = None
    reference: p.Reference | None = None  # module 2's error, as the PIC decoded it (PS, CAM)


@dataclass
class TickCounters:
    """How the ticks have gone since the process started."""

    missed_deadlines: int = 0
    overruns: int = 0
    ads_failures: int = 0
    faults: int = 0  # exceptions a part of the tick raised and the tick survived


def error_names(error: p.ErrorFlags) -> str:
    """``COIL_X|I2C`` style names of the set error bits, ``-`` when none."""
    names = [f.name for f in p.ErrorFlags if f and f in error and f.name]
    return "|".join(names) if names else "-"


def _listed(v: Any) -> list[float] | None:
    return None if v is None else [float(x) for x in v]


def tick_fields(r: TickRecord | None) -> dict[str, Any]:
    """The fields of a tick every report gives, in their reported form."""
    hk = r.housekeeping if r else None
    ads = r.ads if r else None
    est = ads.estimate if ads else None
    return {
        "utc": r.utc if r else None,
        "tick": r.tick if r else None,
        "failure": r.failure if r else None,
        "pic_mode": hk.mode.name if hk else None,
        "error": int(hk.error) if hk else None,
        "q": _listed(est.q) if est else None,
        "w": _listed(est.w) if est else None,
        "source": est.source if est else None,
        "implausible": list(ads.implausible) if ads else [],
        "suspects": [f"{kind}{i + 1}" for kind, i in ads.suspects] if ads else [],
    }


def housekeeping_record(
    r: TickRecord,
    obc_mode: str,
    counters: TickCounters,
    auto_excluded: list[str],
    lateness: float,
    bus: dict[str, int],
) -> HkRecord:
    """The row the housekeeping store keeps of tick ``r``."""
    f = tick_fields(r)
    validity: dict[str, Any] = {
        "failure": f["failure"],
        "missed_deadlines": counters.missed_deadlines,
        "overruns": counters.overruns,
    }
    if r.ads:
        m, est = r.ads.measurements, r.ads.estimate
        validity.update(
            sun=m.sun.valid,
            sun_reason=m.sun.reason,
            field=m.field.valid,
            eclipse=m.eclipse,
            albedo=m.albedo_visible,
            source=est.source,
            operation=est.operation.value,
            ekf_converged=est.ekf_converged,
            albedo_scale=round(r.ads.albedo_scale, 4),
        )
        if f["implausible"]:
            validity["implausible"] = f["implausible"]
            validity["suspects"] = f["suspects"]
    if auto_excluded:
        validity["auto_excluded"] = auto_excluded
    return HkRecord(
        t=r.utc,
        tick=r.tick,
        mode=obc_mode,
        pic_mode=f["pic_mode"],
        error=f["error"],
        raw=r.raw,
        samples=r.housekeeping.samples() if r.housekeeping else None,
        q=f["q"],
        w=f["w"],
        validity=validity,
        lateness=lateness,
        bus=bus,
    )


def status(
    r: TickRecord | None,
    obc_mode: str,
    operation: str,
    panels: np.ndarray | None,
    counters: TickCounters,
    auto_excluded: list[str],
) -> dict[str, Any]:
    """The tick's part of the reply to ``status``."""
    f = tick_fields(r)
    m = r.ads.measurements if r and r.ads else None
    return {
        "mode": obc_mode,
        "pic_mode": f["pic_mode"],
        "error": f["error"],
        "utc": f["utc"],
        "tick": f["tick"],
        "failure": f["failure"],
        "q": f["q"],
        "source": f["source"],
        "operation": operation,
        "sun_valid": bool(m.sun.valid) if m else None,
        "sun_body": _listed(m.sun.vector) if m else None,
        "field_body": _listed(m.field.vector) if m else None,
        # the same in engineering units, for a person
        "utc_iso": utc_iso(f["utc"]) if f["utc"] is not None else None,
        "rate_deg_s": None if f["w"] is None else [math.degrees(x) for x in f["w"]],
        "field_body_ut": (
            None
            if m is None or m.field_body_t is None
            else [float(x) * 1e6 for x in m.field_body_t]
        ),
        "temperatures_c": (
            None if m is None else [float(x) if np.isfinite(x) else None for x in m.temperatures_c]
        ),
        "notes": list(m.notes) if m else [],
        "panels": _listed(panels),
        "implausible": f["implausible"],
        "auto_excluded": auto_excluded,
        "ticks": {
            "missed_deadlines": counters.missed_deadlines,
            "overruns": counters.overruns,
            "ads_failures": counters.ads_failures,
            "faults": counters.faults,
        },
    }


def utc_iso(unix_time: float) -> str:
    """Unix seconds as ISO 8601 UTC to the second, as an operator reads time."""
    return datetime.fromtimestamp(unix_time, UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def roll_pitch_yaw_lvlh_deg(q: np.ndarray, r_eci: np.ndarray, v_eci: np.ndarray) -> np.ndarray:
    """The body's roll, pitch and yaw (3-2-1, degrees) from the local orbit frame (LVLH:
    z to nadir, y against the orbit normal, x completing it, along the velocity on a
    circular orbit): zero when SCB lies along it."""
    z = -r_eci / norm(r_eci)
    y = -cross3(r_eci, v_eci)
    y = y / norm(y)
    x = cross3(y, z)
    return _euler_321_deg(attitude_matrix(q) @ np.array([x, y, z]).T)


def _euler_321_deg(a: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (3-2-1, degrees) of the rotation matrix ``a`` (frame -> body)."""
    yaw = math.atan2(a[0][1], a[0][0])
    pitch = -math.asin(max(-1.0, min(1.0, a[0][2])))
    roll = math.atan2(a[1][2], a[2][2])
    return np.degrees([roll, pitch, yaw])


def error_roll_pitch_yaw_deg(q_error) -> np.ndarray:
    """Roll, pitch and yaw (3-2-1, degrees) of the body from the mode's reference attitude,
    from module 2's error quaternion."""
    return _euler_321_deg(attitude_matrix(np.asarray(q_error, dtype=float)))


def _vector(v, fmt: str) -> str:
    return "[" + ", ".join(format(float(x), fmt) for x in v) + "]"


def status_line(r: TickRecord, obc_mode: str = "") -> str:
    """One line per tick for a person: UTC, the modes, the attitude (quaternion, and roll,
    pitch, yaw from the orbit frame), the rate in °/s, the field in µT, the sun vector or
    why there is none, the sun sensors' temperatures in °C, the error flags, what the
    plausibility checks kept out; the raw counts last."""
    hk = r.housekeeping
    head = f"{utc_iso(r.utc)} tick={r.tick}"
    if hk is None:
        return f"{head} PIC unavailable: {r.failure}"
    obc = f" obc={obc_mode}" if obc_mode else ""
    parts = [f"{head}{obc} pic={hk.mode.name}"]
    if r.ads is not None:
        est, m, refs = r.ads.estimate, r.ads.measurements, r.ads.references
        parts.append(f"op={est.operation.value} src={est.source}")
        if est.q is not None:
            rpy = roll_pitch_yaw_lvlh_deg(est.q, refs.r_eci_m, refs.v_eci_m_s)
            parts.append(f"q={_vector(est.q, '+.3f')} rpy_lvlh={_vector(rpy, '+.1f')}°")
        if r.reference is not None:  # PS, CAM: the body against the mode's reference
            parts.append(f"rpy_ref={_vector(error_roll_pitch_yaw_deg(r.reference.q), '+.1f')}°")
        if est.w is not None:
            w = np.degrees(est.w)
            parts.append(f"w={_vector(w, '+.3f')}°/s |w|={float(norm(w)):.3f}°/s")
        if m.field_body_t is not None and m.field.valid:
            b = np.asarray(m.field_body_t) * 1e6
            parts.append(f"B={_vector(b, '+.2f')}µT |B|={float(norm(b)):.2f}µT")
        else:
            parts.append(f"B=invalid ({m.field.reason or 'no field'})")
        if m.sun.valid and m.sun.vector is not None:
            parts.append(f"sun={_vector(m.sun.vector, '+.3f')}")
        else:
            parts.append("sun=eclipse" if m.eclipse else f"sun=invalid ({m.sun.reason})")
        parts.append(f"T={_vector(m.temperatures_c, '.1f')}°C")
    parts.append(f"error={error_names(hk.error)}")
    if r.ads is not None and r.ads.implausible:
        parts.append("IMPLAUSIBLE: " + "; ".join(r.ads.implausible))
    parts.append(
        f"raw mag={list(hk.mag)} sun={list(hk.sun)} current={list(hk.current)} temp={list(hk.temp)}"
    )
    return " ".join(parts)


def engineering(samples: dict[str, int] | None, thermistor_offset_c: float | None = None) -> dict:
    """A housekeeping record's raw samples in engineering units, the unit in each key: the
    field in SCB (µT, ground's calibration not applied), the sun sensors' photocurrents
    (mA, before calibration and temperature compensation), the coil currents (mA) and the
    sun sensors' temperatures (°C; None where no thermistor answers)."""
    if samples is None:
        return {}
    if thermistor_offset_c is None:
        thermistor_offset_c = ProcessingConfig().thermistor_offset_c
    names = p.SAMPLE_NAMES
    counts = np.array([samples[n] for n in names], dtype=float)
    mag, sun_c, coil, temp = counts[0:3], counts[3:9], counts[9:12], counts[12:18]
    field_mag = processing.magnetometer_field_mag_t(mag, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0))
    field = processing.field_body_t(field_mag) * 1e6
    temps = processing.temperatures_c(temp, thermistor_offset_c)

    def rounded(values, digits: int) -> list:
        return [None if not np.isfinite(x) else round(float(x), digits) for x in values]

    return {
        "field_body_ut": rounded(field, 3),
        "sun_current_ma": rounded(processing.sun_sensor_currents_a(sun_c) * 1e3, 4),
        "coil_current_ma": rounded(board.counts_to_amps(coil) * 1e3, 2),
        "temperature_c": rounded(temps, 2),
    }
