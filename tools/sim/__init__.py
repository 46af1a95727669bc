"""``adcs sim`` scenarios, named after the ADS report's test specifications."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def _ts4_4(args: argparse.Namespace) -> dict:
    from tools.sim import ts4_4

    return ts4_4.run(args.duration, args.seed, args.raan_deg, args.clouds)


def _ts5(name: str) -> Callable[[argparse.Namespace], dict]:
    def run(args: argparse.Namespace) -> dict:
        from tools.sim import ts5

        function = getattr(ts5, name.replace(".", "_"))
        kwargs = {}
        if name != "ts5.1a":
            kwargs = dict(
                onboard_degree=args.onboard_igrf_degree,
                truth_degree=args.truth_igrf_degree,
                raan_deg=args.raan_deg,
                clouds=args.clouds,
                keep_series=bool(args.plot),
            )
        return function(seed=args.seed, duration=args.duration, **kwargs)

    return run


SCENARIOS: dict[str, Callable[[argparse.Namespace], dict]] = {
    "ts4.4": _ts4_4,
    **{name: _ts5(name) for name in ("ts5.1a", "ts5.1b", "ts5.1c", "ts5.3a", "ts5.3b", "ts5.3c")},
}
