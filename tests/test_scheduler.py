"""TS1.1 groundwork: the periodic scheduler keeps absolute deadlines and counts overruns."""

from __future__ import annotations

import pytest

from flightsw.scheduler import PeriodicScheduler, ScaledClock, SimulatedClock


def test_ticks_are_exactly_one_period_apart_on_a_simulated_clock():
    clock = SimulatedClock(start=100.0)
    starts = []
    PeriodicScheduler(clock).run(lambda t: starts.append(t.started), duration=7200)
    assert len(starts) == 7200
    assert all(b - a == 1.0 for a, b in zip(starts, starts[1:], strict=False))


def test_late_tick_does_not_shift_later_deadlines():
    clock = SimulatedClock()
    starts = []

    def tick(t):
        starts.append(t.started)
        if t.index == 3:
            clock.advance(0.4)  # a slow tick, still within its period

    PeriodicScheduler(clock).run(tick, duration=8)
    assert starts == [0, 1, 2, 3, 4, 5, 6, 7]


def test_overrun_is_counted_and_missed_deadlines_are_skipped_not_run_twice():
    clock = SimulatedClock()
    indices = []

    def tick(t):
        indices.append(t.index)
        if t.index == 2:
            clock.advance(2.5)  # runs past the deadlines 3 and 4

    stats = PeriodicScheduler(clock).run(tick, duration=10)
    assert indices == [0, 1, 2, 5, 6, 7, 8, 9]
    assert stats.overruns == 1 and stats.missed == 2 and stats.ticks == 8


def test_stop_ends_the_loop():
    clock = SimulatedClock()
    scheduler = PeriodicScheduler(clock)
    seen = []

    def tick(t):
        seen.append(t.index)
        if t.index == 4:
            scheduler.stop()

    scheduler.run(tick)
    assert seen == [0, 1, 2, 3, 4]


def test_scaled_clock_runs_faster_than_real_time():
    import time

    clock = ScaledClock(50.0)
    t0 = time.monotonic()
    stats = PeriodicScheduler(clock).run(lambda t: None, duration=10)
    assert stats.ticks == 10
    assert time.monotonic() - t0 < 1.0  # 10 s at 50x is 0.2 s of wall time


@pytest.mark.parametrize("speed", [0, -1, float("inf")])
def test_scaled_clock_refuses_bad_speed(speed):
    with pytest.raises(ValueError):
        ScaledClock(speed)
