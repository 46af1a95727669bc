"""Benchmark: simulated seconds per wall second of the truth world.

    python -m tools.bench_world [--hours 24] [--substep 0.1]

Steps the world in 1 s calls (each split into sub-steps of ``--substep``), tumbling at a
few degrees per second with a coil dipole applied, and prints the speed.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fakes.world import World, WorldConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=24.0)
    parser.add_argument("--substep", type=float, default=0.1)
    args = parser.parse_args()
    world = World(WorldConfig(w0_rad_s=(0.03, -0.05, 0.04), substep_s=args.substep))
    seconds = int(args.hours * 3600)
    dipole = np.array([0.01, -0.02, 0.015])
    start = time.perf_counter()
    for _ in range(seconds):
        world.step(1.0, dipole)
    wall = time.perf_counter() - start
    print(
        f"truth world: {seconds} s simulated at {args.substep} s sub-steps in {wall:.1f} s wall "
        f"= {seconds / wall:.0f} simulated s per wall s"
    )


if __name__ == "__main__":
    main()
