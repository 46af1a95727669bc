"""``adcs sim`` scenarios: the ADS report's test specifications (open loop) and the
closed-loop ones (:mod:`tools.sim.closed_loop`)."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def _ts4_4(args: argparse.Namespace) -> dict:
    from tools.sim import ts4_4

    return ts4_4.run(
        args.duration,
        args.seed,
        args.raan_deg,
        args.clouds,
        truth=args.truth,
        world=args.world,
        year=args.year,
    )


def _ts5(name: str) -> Callable[[argparse.Namespace], dict]:
    def run(args: argparse.Namespace) -> dict:
        from tools.sim import ts5

        function = getattr(ts5, name.replace(".", "_"))
        kwargs: dict = {"world": args.world, "year": args.year}
        if name != "ts5.1a":
            kwargs |= dict(
                onboard_degree=args.onboard_igrf_degree,
                truth_degree=args.truth_igrf_degree,
                raan_deg=args.raan_deg,
                clouds=args.clouds,
                keep_series=bool(args.plot),
                truth=args.truth,
                dispersions=args.truth_dispersions,
                ground_dipole_error=args.ground_dipole_error,
                ground_inertia_error=args.ground_inertia_error,
                start_rule=args.start,
                ads_options=dict(args.ads or []),
            )
        return function(seed=args.seed, duration=args.duration, **kwargs)

    return run


def _closed(name: str) -> Callable[[argparse.Namespace], dict]:
    def run(args: argparse.Namespace) -> dict:
        from tools.sim import closed_loop

        return closed_loop.run(
            name,
            seed=args.seed,
            duration=args.duration,
            law=args.law,
            wheels=args.wheels,
            keep_series=bool(args.plot),
            faults=args.faults,
            soak=args.soak,
            truth="dispersed" if args.truth == "dispersed" else "nominal",
            dispersions=args.truth_dispersions,
            world=args.world,
            year=args.year,
            guidance=args.guidance or "estimate",
            inertia_error=args.ground_inertia_error,
            control_options=dict(args.control or []),
            ads_options=dict(args.ads or [])
            | ({} if args.drag_density is None else {"drag_density_kg_m3": args.drag_density}),
        )

    return run


CLOSED_LOOP = ("detumble", "sun-pointing", "camera", "mission")

SCENARIOS: dict[str, Callable[[argparse.Namespace], dict]] = {
    **{name: _closed(name) for name in CLOSED_LOOP},
    "ts4.4": _ts4_4,
    **{name: _ts5(name) for name in ("ts5.1a", "ts5.1b", "ts5.1c", "ts5.3a", "ts5.3b", "ts5.3c")},
}
