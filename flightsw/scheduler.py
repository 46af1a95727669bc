"""Periodic execution of the ADCS thread on absolute deadlines (TS1.1).

Deadline *k* is ``start + k·period`` on the clock, so sleeping late on one tick never delays
the next (no cumulative drift). A tick that runs past the next deadline is an overrun: it
is counted, the deadlines it covered are counted as missed and skipped, and a tick never
runs twice at once or twice for one deadline.

The clock is injectable: :class:`MonotonicClock` for flight, :class:`ScaledClock` to run
``speed`` times faster than real time, :class:`SimulatedClock` to run as fast as the code
goes (time jumps to each deadline).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on a monotonic time base."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return once ``now() >= t`` (at once if it already is)."""
        ...


class MonotonicClock:
    """The OS monotonic clock, for flight."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        while (remaining := t - time.monotonic()) > 0:
            time.sleep(remaining)


class ScaledClock:
    """Monotonic time scaled by ``speed`` (10 = ten simulated seconds per wall second)."""

    def __init__(self, speed: float) -> None:
        if not speed > 0 or math.isinf(speed):
            raise ValueError(f"speed must be a positive finite number, got {speed}")
        self.speed = speed
        self._origin = time.monotonic()

    def now(self) -> float:
        return (time.monotonic() - self._origin) * self.speed

    def sleep_until(self, t: float) -> None:
        while (remaining := t - self.now()) > 0:
            time.sleep(remaining / self.speed)


class SimulatedClock:
    """Time that only moves when someone waits for it: runs as fast as the code allows."""

    def __init__(self, start: float = 0.0) -> None:
        self.t = start

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        if t > self.t:
            self.t = t

    def advance(self, dt: float) -> None:
        self.t += dt


@dataclass(frozen=True)
class Tick:
    """What a tick is told about itself."""

    index: int  # deadline number, counting from 0 at start
    deadline: float  # clock time it was due
    started: float  # clock time it started

    @property
    def lateness(self) -> float:
        return self.started - self.deadline


@dataclass
class SchedulerStats:
    ticks: int = 0
    overruns: int = 0
    missed: int = 0
    max_lateness: float = 0.0


class PeriodicScheduler:
    """Runs ``tick`` once per ``period`` of ``clock`` on absolute deadlines."""

    def __init__(self, clock: Clock, period: float = 1.0) -> None:
        if not period > 0:
            raise ValueError(f"period must be positive, got {period}")
        self.clock = clock
        self.period = period
        self.stats = SchedulerStats()
        self._stop = threading.Event()

    def stop(self) -> None:
        """Ask the loop to end after the tick in progress."""
        self._stop.set()

    def run(self, tick: Callable[[Tick], None], duration: float | None = None) -> SchedulerStats:
        """Run ticks for ``duration`` seconds of clock time (forever when None)."""
        start = self.clock.now()
        k = 0
        while not self._stop.is_set():
            deadline = start + k * self.period
            if duration is not None and deadline >= start + duration:
                break
            self.clock.sleep_until(deadline)
            if self._stop.is_set():
                break
            started = self.clock.now()
            info = Tick(k, deadline, started)
            self.stats.max_lateness = max(self.stats.max_lateness, info.lateness)
            tick(info)
            self.stats.ticks += 1
            finished = self.clock.now()
            next_k = k + 1
            if finished > start + next_k * self.period:
                # Overrun: skip every deadline that has already passed.
                self.stats.overruns += 1
                due = math.floor((finished - start) / self.period) + 1
                self.stats.missed += due - next_k
                next_k = due
            k = next_k
        return self.stats
