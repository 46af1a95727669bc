"""Benchmark: what one tick of ``adcs run`` costs the flight computer, without the world.

    python -m tools.bench_tick [--ticks 900] [--load K] [--json F]

Runs the flight process's tick as ``adcs run`` does it — housekeeping read and decoded,
the ADS (reference models, measurements, plausibility, deterministic attitude and EKF),
the mode machine, the reference written in PS, the housekeeping record stored in SQLite on
disk and committed every tick, the status line, the ground link's packets built — on
``sim://``, and subtracts the time spent inside the bus back end (the emulated board and
its world, which on the satellite are another computer and physics). Three modes in turn:
FS, DT and PS (a third of ``--ticks`` each). Prints the median, p99 and max per mode and
overall, the time of one SGP4 call (the machine's speed, for comparing machines), and
the I²C traffic of a tick on the wire at 100 kHz.

``--load K`` pins this process and K busy loops to one CPU (``taskset``-style affinity),
so that the tick gets about 1/(K+1) of a core: an estimate for a small ARM board that is
that many times slower than this machine.
"""

from __future__ import annotations

import argparse
import io
import json
import multiprocessing
import os
import statistics
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

from tools.bench_world import timed

I2C_HZ = 100_000
BITS_PER_BYTE = 9  # 8 data bits and the acknowledge


def _busy() -> None:
    while True:
        pass


class CountingBus:
    """The bus of the tick, counting the bytes it moves (its calls are timed by
    :func:`tools.bench_world.timed`)."""

    def __init__(self, bus) -> None:
        self.bus = bus
        self.bytes = 0

    def write(self, addr7: int, data: bytes) -> None:
        self.bytes += 2 + len(data)  # the address byte and the data
        return self.bus.write(addr7, data)

    def write_read(self, addr7: int, data: bytes, n: int) -> bytes:
        self.bytes += 2 + len(data) + n  # the address twice (repeated start), data, reply
        return self.bus.write_read(addr7, data, n)

    def __getattr__(self, name):
        return getattr(self.bus, name)


def sgp4_call_s(calls: int = 20_000) -> float:
    """Median time of one SGP4 propagation (the on-board orbit model's library)."""
    from sgp4.api import Satrec

    from flightsw.config import DEFAULT_TLE

    sat = Satrec.twoline2rv(*DEFAULT_TLE)
    jd, fr = sat.jdsatepoch, sat.jdsatepochF
    times = []
    for k in range(calls // 1000):
        t = time.perf_counter()
        for i in range(1000):
            sat.sgp4(jd, fr + (k * 1000 + i) / 86400.0)
        times.append((time.perf_counter() - t) / 1000)
    return statistics.median(times)


def measure(ticks: int) -> dict:
    import logging

    from flightsw.app import FlightProcess, RunOptions
    from flightsw.ground.service import GroundService
    from flightsw.scheduler import Tick

    logging.getLogger("adcs").setLevel(logging.CRITICAL)
    with tempfile.TemporaryDirectory(dir=os.getcwd()) as tmp:  # on disk, as on the SBC
        process = FlightProcess(
            RunOptions(bus="sim://", db=str(Path(tmp) / "hk.db"), state_dir=tmp,
                       simulated_clock=True),
            out=io.StringIO(),  # the status line, as without --quiet
        )  # fmt: skip
        try:
            clock: dict[str, float] = defaultdict(float)  # wall time per part, added up
            bus = CountingBus(process.pic.bus)
            bus.write = timed(bus.write, "bus", clock)
            bus.write_read = timed(bus.write_read, "bus", clock)
            process.pic.bus = bus
            ground = GroundService(lambda packet: None, process.commands.handle,
                                   process.thread.utc_now)  # fmt: skip
            process.thread.events = ground.event
            process.thread.ads.tick = timed(process.thread.ads.tick, "ads", clock)
            process.store.append = timed(process.store.append, "store", clock)
            process.thread.downlink = timed(ground.tick, "downlink", clock)
            parts = ("ads", "store", "downlink")
            shares: dict[str, list[float]] = {name: [] for name in parts}
            out = process.thread.out
            per_mode: dict[str, list[float]] = {"FS": [], "DT": [], "PS": []}
            wire: list[int] = []
            third = ticks // 3
            plan = [("FS", 0), ("DT", third), ("PS", 2 * third)]
            for k in range(ticks):
                for mode, at in plan:
                    if k == at and mode != "FS":
                        process.commands.handle({"cmd": "mode", "mode": mode})
                process.clock.sleep_until(float(k))
                moved, before = bus.bytes, dict(clock)
                t = time.perf_counter()
                process.tick(Tick(k, float(k), process.clock.now()))
                cost = time.perf_counter() - t - (clock["bus"] - before.get("bus", 0.0))
                wire.append(bus.bytes - moved)
                mode = process.thread.modes.mode.value
                if k > 5 and mode in per_mode:  # the first ticks: INIT, imports warm
                    per_mode[mode].append(cost)
                    for name in parts:
                        shares[name].append(clock[name] - before.get(name, 0.0))
                out.seek(0)
                out.truncate()
        finally:
            process.close()
    every = sorted(x for v in per_mode.values() for x in v)

    def stats(values: list[float]) -> dict:
        values = sorted(values)
        if not values:
            return {"ticks": 0}
        return {
            "ticks": len(values),
            "median_ms": round(1e3 * statistics.median(values), 3),
            "p99_ms": round(1e3 * values[min(len(values) - 1, int(0.99 * len(values)))], 3),
            "max_ms": round(1e3 * values[-1], 3),
        }

    busiest = max(wire[6:])
    return {
        "all": stats(every),
        "median_ms_of_the_parts": {
            # the ADS includes its models (SGP4, IGRF, Sun, albedo), the filter and the
            # plausibility screen; the store its SQLite insert and commit (fsync) each tick
            name: round(1e3 * statistics.median(v), 3)
            for name, v in shares.items()
        },
        "by_mode": {m: stats(v) for m, v in per_mode.items()},
        "i2c_bytes_per_tick_max": busiest,
        "i2c_wire_ms_at_100khz": round(1e3 * busiest * BITS_PER_BYTE / I2C_HZ, 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bench_tick", description=__doc__)
    ap.add_argument("--ticks", type=int, default=900, help="ticks to time (FS, DT, PS)")
    ap.add_argument("--load", type=int, default=0, help="busy loops sharing this CPU")
    ap.add_argument("--json", metavar="F", help="write the figures as JSON")
    args = ap.parse_args(argv)
    loads = []
    if args.load:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        for _ in range(args.load):
            p = multiprocessing.Process(target=_busy, daemon=True)
            p.start()
            os.sched_setaffinity(p.pid, {cpu})
            loads.append(p)
    try:
        out = {
            "sgp4_call_us": round(1e6 * sgp4_call_s(), 2),
            "load": f"{args.load} busy loops on this CPU" if args.load else "none",
            **measure(args.ticks),
        }
    finally:
        for p in loads:
            p.terminate()
    out["goal_median_ms"] = round(out["i2c_wire_ms_at_100khz"] / 3, 2)
    text = json.dumps(out, indent=2)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
