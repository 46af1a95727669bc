"""Closed-loop pointing over seeds and laws:
``python -m tools.control_report [SEEDS] [--scenario NAME] [--law NAME]``.

For each law (magnetorquer PD, sliding mode, reaction wheels) runs ``sun-pointing`` and
``camera`` and prints the pointing error after settling (PS: Sun corner to Sun, sunlit and
eclipse; CAM: camera axis to Aalborg during the photo window), the rotation about the Sun
line away from PS's second constraint (``roll``), the ADS knowledge error and the speed.
About 35 s of wall time per run.
"""

from __future__ import annotations

import argparse
import sys

from tools.sim.closed_loop import run


def _rms(stats: dict | None) -> str:
    return "   -  " if stats is None else f"{stats['rms']:6.2f}"


SCENARIOS = ("sun-pointing", "camera")
LAWS = ("pd", "smc", "wheels")


def main(seeds: int = 3, scenarios=SCENARIOS, laws=LAWS) -> int:
    print("scenario      law     seed  PS sunlit  PS eclipse  photo   roll  knowledge   speed")
    for scenario in scenarios:
        for law in laws:
            for seed in range(seeds):
                r = run(scenario, seed, law=law)
                p = r["pointing_error_deg"]
                print(
                    f"{scenario:12s}  {law:6s}  {seed:4d}  {_rms(p['sunlit'])}     "
                    f"{_rms(p['eclipse'])}      {_rms(p['photo'])}  {_rms(r['ps_roll_deg'])} "
                    f"{_rms(r['knowledge_error_deg'])}     {r['speed_x']:5.0f}×",
                    flush=True,
                )
    print("(RMS in degrees; '-' where the scenario has no such phase)")
    return 0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description="closed-loop pointing over seeds and laws")
    parser.add_argument("seeds", type=int, nargs="?", default=3, help="seeds 0..N-1")
    parser.add_argument("--scenario", choices=SCENARIOS, action="append")
    parser.add_argument("--law", choices=LAWS, action="append")
    a = parser.parse_args()
    sys.exit(main(a.seeds, a.scenario or SCENARIOS, a.law or LAWS))
