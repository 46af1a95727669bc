"""The OBC's ADCS thread: the one place that wires the per-tick work together.

Walking skeleton: each tick reads housekeeping through the PIC client and reports it. The
ADS pipeline, the mode state machine and the housekeeping store are wired in here as they
land.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TextIO

from flightsw import protocol as p
from flightsw.pic_client import PicClient, PicUnavailable
from flightsw.scheduler import Tick


def error_names(error: p.ErrorFlags) -> str:
    """``COIL_X|I2C`` style names of the set error bits, ``-`` when none."""
    names = [f.name for f in p.ErrorFlags if f and f in error and f.name]
    return "|".join(names) if names else "-"


def status_line(tick: Tick, utc: float, hk: p.Housekeeping) -> str:
    """One human-readable line per tick: mode, error flags and the raw samples."""
    return (
        f"tick={tick.index:6d} utc={utc:.0f} mode={hk.mode.name:<4} "
        f"error=0x{int(hk.error):04X}[{error_names(hk.error)}] "
        f"mag={list(hk.mag)} sun={list(hk.sun)} current={list(hk.current)} "
        f"temp={list(hk.temp)}"
    )


@dataclass
class TickRecord:
    tick: int
    utc: float
    housekeeping: p.Housekeeping | None
    raw: bytes | None
    failure: str | None


class AdcsThread:
    """Per-tick work of the ADCS thread (S1.2: housekeeping every second)."""

    def __init__(
        self,
        pic: PicClient,
        utc_now: Callable[[], float],
        out: TextIO | None = None,
    ) -> None:
        self.pic = pic
        self.utc_now = utc_now
        self.out = out
        self.last: TickRecord | None = None

    def tick(self, tick: Tick) -> TickRecord:
        utc = self.utc_now()
        try:
            hk, raw = self.pic.read_housekeeping_raw()
        except PicUnavailable as exc:
            record = TickRecord(tick.index, utc, None, None, str(exc))
            if self.out is not None:
                print(f"tick={tick.index:6d} utc={utc:.0f} PIC unavailable: {exc}", file=self.out)
        else:
            record = TickRecord(tick.index, utc, hk, raw, None)
            if self.out is not None:
                print(status_line(tick, utc, hk), file=self.out)
        if self.out is not None:
            self.out.flush()
        self.last = record
        return record
