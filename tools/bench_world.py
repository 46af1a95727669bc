"""Benchmark: simulated seconds per wall second of a truth world, and where the time goes.

    python -m tools.bench_world [--hours 24] [--substep 0.1] [--world own|basilisk|both]
                                [--profile]

Steps the world in 1 s calls (each split into sub-steps of ``--substep``), tumbling at a
few degrees per second with a coil dipole applied, and prints the speed. ``--world both``
runs ours and Basilisk's side by side in one process (June 2026, WMM2025's span, for
both). ``--profile`` runs the steps again with each part of the world timed (Basilisk's modules,
the Sun and state written and read through its messages, our own parts) and prints the
share of the wall time each takes.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict

import numpy as np

from fakes.simworld import make_world
from fakes.world import WorldConfig
from fakes.world.frames import calendar_unix

JUNE_2026 = calendar_unix(2026, 6, 21, 12, 45)


def _config(engine: str, substep: float) -> WorldConfig:
    return WorldConfig(
        start_unix=JUNE_2026, w0_rad_s=(0.03, -0.05, 0.04), substep_s=substep, engine=engine
    )


def _fly(world, seconds: int) -> float:
    dipole = np.array([0.01, -0.02, 0.015])
    start = time.perf_counter()
    for _ in range(seconds):
        world.step(1.0, dipole)
    return time.perf_counter() - start


def timed(function, label: str, clock: dict[str, float]):
    """``function``, adding up the wall time of its calls in ``clock[label]``."""

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return function(*args, **kwargs)
        finally:
            clock[label] += time.perf_counter() - start

    return timed


class _Timed:
    """A stand-in for one part of a world whose method calls are timed."""

    def __init__(self, part, label: str, clock: dict[str, float]) -> None:
        self._part, self._label, self._clock = part, label, clock

    def __getattr__(self, name):
        value = getattr(self._part, name)
        return timed(value, self._label, self._clock) if callable(value) else value


# The parts each world is made of, by attribute: what they are.
PARTS = {
    "own": {
        "albedo_model": "albedo (Gauss-Legendre cap over the CERES map)",
        "body": "rigid body RK4",
        "orbit": "orbit (J2 + drag, Hermite between 10 s knots)",
        "field_model": "field (IGRF-14 knots + disturbance)",
        "thermal": "face thermal model",
    },
    "basilisk": {
        "albedo": "Basilisk albedo module (C++)",
        "sc": "Basilisk spacecraft: RK4 with gravity, J2 and the effectors (C++)",
        "field": "Basilisk WMM (C++)",
        "atmosphere": "Basilisk NRLMSISE-00 (C++)",
        "shadow": "Basilisk eclipse (C++)",
        "thermal": "face thermal model (ours)",
    },
}
PYTHON_PARTS = {  # methods of the Basilisk world itself
    "_write_bodies": "Sun and Earth written (ERFA, messages)",
    "_snapshot": "state read back (messages)",
}


def breakdown(world, engine: str, seconds: int) -> list[tuple[str, float]]:
    """Fly ``seconds`` more with each part timed: the share of the wall time of each."""
    clock: dict[str, float] = defaultdict(float)
    for attribute, label in PARTS[engine].items():
        setattr(world, attribute, _Timed(getattr(world, attribute), label, clock))
    if engine == "basilisk":
        for attribute, label in PYTHON_PARTS.items():
            setattr(world, attribute, timed(getattr(world, attribute), label, clock))
    wall = _fly(world, seconds)
    clock["the rest (the world's own Python between them)"] = wall - sum(clock.values())
    return sorted(((k, v / wall) for k, v in clock.items()), key=lambda kv: -kv[1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=24.0)
    parser.add_argument("--substep", type=float, default=0.1)
    parser.add_argument("--world", choices=("own", "basilisk", "both"), default="own")
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    seconds = int(args.hours * 3600)
    engines = ("own", "basilisk") if args.world == "both" else (args.world,)
    speeds = {}
    for engine in engines:
        world = make_world(_config(engine, args.substep))
        wall = _fly(world, seconds)
        speeds[engine] = seconds / wall
        print(
            f"{engine} world: {seconds} s simulated at {args.substep} s sub-steps in "
            f"{wall:.1f} s wall = {seconds / wall:.0f} simulated s per wall s"
        )
        if args.profile:
            for part, share in breakdown(world, engine, seconds):
                print(f"    {share:6.1%}  {part}")
    if len(speeds) == 2:
        print(f"Basilisk is {speeds['own'] / speeds['basilisk']:.1f}× slower than ours")


if __name__ == "__main__":
    main()
