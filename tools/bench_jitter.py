"""TS1.1 in real time: tick start lateness of the ADCS thread under a CPU-burning neighbour.

    python -m tools.bench_jitter [--seconds 60]

Runs the real thread (emulated board, housekeeping store) on the monotonic clock while
another process spins on a core, and prints the lateness p50 / p99 / max and missed ticks.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time

import numpy as np

from fakes.simbus import SimBus, emulated_board
from flightsw.adcs_thread import AdcsThread
from flightsw.hkstore import HousekeepingStore
from flightsw.pic_client import PicClient
from flightsw.scheduler import MonotonicClock, PeriodicScheduler

BURNER = "import time\nend = time.time() + {s}\nwhile time.time() < end:\n    pass\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=60)
    args = parser.parse_args()
    burner = subprocess.Popen([sys.executable, "-c", BURNER.format(s=args.seconds + 5)])
    try:
        clock = MonotonicClock()
        origin = clock.now()
        with tempfile.TemporaryDirectory() as tmp:
            store = HousekeepingStore(f"{tmp}/hk.db")
            bus = SimBus(emulated_board(), clock=lambda: clock.now() - origin)
            thread = AdcsThread(PicClient(bus), utc_now=time.time, store=store)
            lateness = []

            def tick(t):
                lateness.append(t.lateness)
                thread.tick(t)

            stats = PeriodicScheduler(clock).run(tick, duration=args.seconds)
            store.close()
    finally:
        burner.kill()
    ms = np.array(lateness) * 1e3
    print(
        f"{stats.ticks} ticks in real time beside a CPU burner: "
        f"lateness p50 {np.median(ms):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, "
        f"max {ms.max():.2f} ms; "
        f"{stats.missed} missed, {stats.overruns} overruns"
    )


if __name__ == "__main__":
    main()
