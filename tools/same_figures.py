"""Are the figures of two versions of the code the same, to the bit?

    python -m tools.same_figures dump ad|cl|mission OUT.json [--jobs N]
    python -m tools.same_figures compare BEFORE.json AFTER.json

``dump`` writes every figure of a table's runs, whole: ``ad`` the 60 runs of
``tools.ad_seeds`` (ts5.1a-ts5.3c, seeds 0-9), ``cl`` the 18 of ``tools.control_report 3``
(sun-pointing and camera, three laws, seeds 0-2), ``mission`` the one-day mission; times
and speeds are left out. Run it from each checkout (``cd`` into it: the code imported is
the one there), then ``compare`` the two files: every value that differs is named.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor

TS5 = ("ts5.1a", "ts5.1b", "ts5.1c", "ts5.3a", "ts5.3b", "ts5.3c")


def _timeless(d):
    if isinstance(d, dict):
        return {k: _timeless(v) for k, v in d.items() if not k.startswith(("wall", "speed"))}
    if isinstance(d, list):
        return [_timeless(v) for v in d]
    return d


def _ts5(job: tuple[str, int]) -> tuple[str, dict]:
    from tools.sim import ts5

    name, seed = job
    return f"{name}/{seed}", _timeless(getattr(ts5, name.replace(".", "_"))(seed=seed))


def _closed(job: tuple[str, str, int]) -> tuple[str, dict]:
    from tools.sim.closed_loop import run

    scenario, law, seed = job
    return f"{scenario}/{law}/{seed}", _timeless(run(scenario, seed, law=law))


def dump(table: str, jobs: int) -> dict:
    if table == "ad":
        work, function = [(n, s) for n in TS5 for s in range(10)], _ts5
    elif table == "cl":
        work = [
            (sc, law, s)
            for sc in ("sun-pointing", "camera")
            for law in ("pd", "smc", "wheels")
            for s in range(3)
        ]
        function = _closed
    else:
        work, function = [("mission", "pd", 0)], _closed
    with ProcessPoolExecutor(jobs) as pool:
        return dict(pool.map(function, work))


def differences(a, b, path: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        return [
            d
            for k in sorted(set(a) | set(b))
            for d in differences(a.get(k), b.get(k), f"{path}/{k}")
        ]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [
            d
            for i, (x, y) in enumerate(zip(a, b, strict=True))
            for d in differences(x, y, f"{path}[{i}]")
        ]
    return [] if a == b else [f"{path}: {a!r} -> {b!r}"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="action", required=True)
    d = sub.add_parser("dump")
    d.add_argument("table", choices=("ad", "cl", "mission"))
    d.add_argument("out")
    d.add_argument("--jobs", type=int, default=2)
    c = sub.add_parser("compare")
    c.add_argument("before")
    c.add_argument("after")
    a = parser.parse_args()
    if a.action == "dump":
        sys.path.insert(0, os.getcwd())  # the checkout this runs in, not an installed copy
        with open(a.out, "w") as f:
            json.dump(dump(a.table, a.jobs), f, indent=1, sort_keys=True)
        return 0
    with open(a.before) as f1, open(a.after) as f2:
        before, after = json.load(f1), json.load(f2)
    found = differences(_timeless(before), _timeless(after))
    for line in found[:50]:
        print(line)
    print(f"{len(before)} runs against {len(after)}: {len(found)} values differ")
    return 1 if found or set(before) != set(after) else 0


if __name__ == "__main__":
    sys.exit(main())
