"""Detumble acceptance over seeds: ``python -m tools.detumble_seeds [N]``.

Each seed draws rates up to 10°/s per axis; the ADCS thread is told DT by ground and must
bring the body rate below 0.5°/s and leave DT for PS by itself (transition F) within
1.5 orbits. Prints one line per seed and the worst case.
"""

from __future__ import annotations

import sys

from tools.sim.closed_loop import run
from tools.sim.scenario import ORBIT_S


def main(n: int = 10) -> int:
    worst = 0.0
    failures = 0
    print("seed  initial rate [°/s]          detumble [s]  F at [s]  wall [s]  speed")
    for seed in range(n):
        r = run("detumble", seed)
        f = next((tr[0] for tr in r["transitions"] if tr[2] == "F"), None)
        d = r["detumble_time_s"]
        ok = d is not None and d < 1.5 * ORBIT_S and f is not None
        failures += not ok
        worst = max(worst, d if d is not None else float("inf"))
        rates = ", ".join(f"{x:+5.1f}" for x in r["conditions"]["initial_rate_deg_s"])
        print(
            f"{seed:4d}  [{rates}]  {d!s:>12}  {f!s:>8}  {r['wall_s']:8.1f}  "
            f"{r['speed_x']:5.0f}×  {'ok' if ok else 'FAIL'}",
            flush=True,
        )
    print(f"worst detumble {worst:.0f} s of {1.5 * ORBIT_S:.0f} s allowed; {failures} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 10))
