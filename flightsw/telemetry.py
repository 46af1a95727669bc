"""What the ADCS thread tells ground of a tick: the stored housekeeping record, the reply to
``status`` and the status line, all built from one reading of the tick (:func:`tick_fields`)
so that the three never disagree."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flightsw.ads.pipeline import AdsOutput
from flightsw.hkstore import HkRecord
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


def status_line(r: TickRecord, obc_mode: str = "") -> str:
    """One human-readable line per tick: mode, error flags, raw samples, attitude."""
    hk = r.housekeeping
    if hk is None:
        return f"tick={r.tick:6d} utc={r.utc:.0f} PIC unavailable: {r.failure}"
    q = r.ads.estimate.q if r.ads else None
    attitude = "" if q is None else " q=[" + ", ".join(f"{x:+.3f}" for x in q) + "]"
    obc = f" obc={obc_mode:<4}" if obc_mode else ""
    return (
        f"tick={r.tick:6d} utc={r.utc:.0f}{obc} mode={hk.mode.name:<4} "
        f"error=0x{int(hk.error):04X}[{error_names(hk.error)}] "
        f"mag={list(hk.mag)} sun={list(hk.sun)} current={list(hk.current)} "
        f"temp={list(hk.temp)}{attitude}"
    )
