"""Benchmark: simulated seconds per wall second of a truth world, and where the time goes.

    python -m tools.bench_world [--hours 24] [--substep 0.1] [--world own|basilisk|both]
                                [--profile]

Steps the world in 1 s calls (each split into sub-steps of ``--substep``), tumbling at a
few degrees per second with a coil dipole applied, and prints the speed. ``--world both``
runs ours and Basilisk's side by side in one process (June 2026, WMM2025's span, for
both). ``--profile`` runs the steps again under cProfile and prints the share of the
time each part takes (Basilisk's modules by name, the ephemeris, our own code).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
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


_BASILISK_PARTS = {  # the base classes the C++ update runs in, by what they are
    "PlanetRadiationBase": "albedo",
    "Spacecraft": "spacecraft: RK4 with the effectors",
    "MagneticFieldBase": "WMM field",
    "AtmosphereBase": "NRLMSISE-00",
}


def _part(filename: str, name: str) -> str:
    """What a profiled function belongs to (Basilisk's C++ is a built-in method named after
    its SWIG module and class, e.g. ``Basilisk.simulation._albedo.Albedo_UpdateState``)."""
    if filename == "~" and "Basilisk" in name:
        method = name.removeprefix("<built-in method ").removesuffix(">").rsplit(".", 1)[-1]
        if "messaging" in name:
            return "Basilisk messages (write/read from Python)"
        if method.endswith("_UpdateState"):
            module = method.removesuffix("_UpdateState")
            return f"Basilisk {_BASILISK_PARTS.get(module, module)} (C++)"
        return "Basilisk other (C++ calls, attribute access)"
    if filename == "~" and ("erfa" in name or "ufunc" in name):
        return "ephemeris (ERFA: Sun, Earth rotation)"
    if "Basilisk" in filename:
        module = filename.rsplit("/", 1)[-1].removesuffix(".py")
        if module == "messaging" or "messaging" in filename:
            return "Basilisk messages (write/read from Python)"
        return f"Basilisk {module}.{name}"
    if "erfa" in filename or "ephemeris" in filename:
        return "ephemeris (ERFA: Sun, Earth rotation)"
    if "fakes/basilisk" in filename:
        return "fakes.basilisk (messages, snapshot)"
    if "fakes/world" in filename:
        return "fakes.world " + filename.rsplit("/", 1)[-1].removesuffix(".py")
    return "other"


def profile(world, seconds: int) -> list[tuple[str, float]]:
    profiler = cProfile.Profile()
    profiler.enable()
    _fly(world, seconds)
    profiler.disable()
    stats = pstats.Stats(profiler)
    parts: dict[str, float] = defaultdict(float)
    total = 0.0
    for (filename, _, name), (_, _, tottime, _, _) in stats.stats.items():  # type: ignore[attr-defined]
        parts[_part(filename, name)] += tottime
        total += tottime
    return sorted(((k, v / total) for k, v in parts.items()), key=lambda kv: -kv[1])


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
            for part, share in profile(world, seconds)[:12]:
                print(f"    {share:6.1%}  {part}")
    if len(speeds) == 2:
        print(f"Basilisk is {speeds['own'] / speeds['basilisk']:.1f}× slower than ours")


if __name__ == "__main__":
    main()
