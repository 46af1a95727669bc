"""``adcs sim`` scenarios, named after the ADS report's test specifications."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def _ts4_4(args: argparse.Namespace) -> dict:
    from tools.sim import ts4_4

    return ts4_4.run(args.duration, args.seed, args.raan_deg, args.clouds)


SCENARIOS: dict[str, Callable[[argparse.Namespace], dict]] = {
    "ts4.4": _ts4_4,
}
