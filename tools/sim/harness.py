"""The software-in-the-loop chain shared by every ``adcs sim`` scenario.

    truth world ──► analog front ends ──► emulated PIC ──► in-memory I²C bus ──► OBC
         ▲                                     │  (the real Appendix G codec both ways)
         └──────────── coil dipole ◄───────────┘

One :class:`Loop` owns the chain on one simulated clock (the world's): ``advance(dt)``
steps the world with the coils' dipole, and the OBC side reads the board through an
ordinary :class:`flightsw.pic_client.PicClient`.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

import numpy as np

from fakes.frontends import SensorFrontEnds
from fakes.simbus import SimBus
from fakes.simworld import step_once, step_world, world_board
from fakes.world import World, WorldConfig, WorldState
from flightsw.pic_client import PicClient
from hal.pic.control import ControlLaw
from hal.pic.emulator import PicEmulator
from hal.pic.firmware import FirmwareConfig


@dataclass
class Loop:
    world: World
    front_ends: SensorFrontEnds
    emulator: PicEmulator
    bus: SimBus
    pic: PicClient

    @classmethod
    def build(
        cls,
        config: WorldConfig,
        seed: int = 0,
        pointing_law: ControlLaw | None = None,
        firmware: FirmwareConfig | None = None,
    ) -> Loop:
        world, front_ends, emulator = world_board(config, seed, pointing_law, firmware)
        start = config.start_unix
        bus = SimBus(emulator, clock=lambda: world.t - start)
        return cls(world, front_ends, emulator, bus, PicClient(bus))

    @property
    def elapsed(self) -> float:
        return self.world.t - self.world.config.start_unix

    def advance(self, dt: float) -> WorldState:
        """Step the world by ``dt`` (not past the next firmware second)."""
        return step_once(self.world, self.emulator.firmware, dt)

    def advance_to(self, elapsed: float) -> WorldState:
        """Step the world to ``elapsed`` seconds, cutting the steps at firmware seconds."""
        return step_world(self.world, self.emulator.firmware, elapsed)


class Progress:
    """A one-line progress bar on a terminal; elsewhere silent, or a line every
    ``every_s`` seconds when given (and at the end). Without a ``text`` of its own, each
    update shows the time left at the rate so far. ``default_every_s`` is what ``every_s``
    is when not given (``adcs sim --progress-every``)."""

    default_every_s: float | None = None

    def __init__(self, label: str, total: float, every_s: float | None = None, out=None) -> None:
        every_s = self.default_every_s if every_s is None else every_s
        self.label, self.total, self.every_s = label, total, every_s
        self.out = out or sys.stderr
        self.tty = self.out.isatty()
        self.enabled = self.tty or bool(every_s)
        self._began = time.monotonic()
        self._last = 0.0 if self.tty else time.monotonic()

    def update(self, done: float, text: str = "") -> None:
        """``done`` of ``total``; ``text``: what else to show (failures, time left)."""
        if not self.enabled:
            return
        interval = 0.2 if self.tty else self.every_s
        if time.monotonic() - self._last < interval and done < self.total:
            return
        self._last = time.monotonic()
        share = min(1.0, done / self.total) if self.total else 1.0
        if not text and 0 < share < 1:
            left = (self._last - self._began) * (1 - share) / share
            text = f"~{left:.0f} s left"
        if self.tty:
            filled = int(30 * share)
            bar = "#" * filled + "." * (30 - filled)
            line = f"\r{self.label} [{bar}] {100 * share:5.1f}% {text}"
            print(line, end="", file=self.out, flush=True)
        else:
            print(f"{self.label} {100 * share:5.1f}% {text}", file=self.out, flush=True)

    def close(self) -> None:
        if self.tty:
            print(file=self.out)


def sun_plane_raan(unix_time: float, offset_deg: float = 0.0) -> float:
    """RAAN (rad) of the orbit plane through the Sun (noon-midnight, β ≈ 0), turned by
    ``offset_deg`` (15° per hour of local time of the node)."""
    from fakes.world.ephemeris import sun_position_teme

    s, _ = sun_position_teme(unix_time)
    return math.atan2(s[1], s[0]) + math.radians(offset_deg)


def rms(values: list[float]) -> float | None:
    return float(np.sqrt(np.mean(np.square(values)))) if values else None


THRESHOLDS_DEG = (2.0, 5.0, 8.0)


def error_stats(values) -> dict | None:
    """``{rms, p95, max}`` of a series of errors and the fraction of its samples above each
    of :data:`THRESHOLDS_DEG` (``fraction_above_5_deg``), None when empty."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return None
    return {
        "rms": float(np.sqrt(np.mean(v**2))),
        "p95": float(np.percentile(v, 95)),
        "max": float(v.max()),
        **{f"fraction_above_{x:g}_deg": float(np.mean(v > x)) for x in THRESHOLDS_DEG},
    }
