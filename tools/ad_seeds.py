"""The attitude-determination scenarios over several seeds, as a table.

    python -m tools.ad_seeds [--seeds 10] [--scenarios ts5.1b,ts5.3c] [--jobs 2]

Prints, per scenario, the worst (over the seeds) of each figure the goals speak of: over the
fixed window of :data:`tools.sim.ts5.WINDOW_FROM_S` onwards, and (``old window``) over the
samples after the convergence time, as the figures were reported before.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor

ALL = ("ts5.1a", "ts5.1b", "ts5.1c", "ts5.3a", "ts5.3b", "ts5.3c")


def run_one(job: tuple[str, int]) -> dict:
    from tools.sim import ts5

    name, seed = job
    return getattr(ts5, name.replace(".", "_"))(seed=seed)


def worst(values):
    values = [v for v in values if v is not None]
    return max(values) if values else None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--scenarios", default=",".join(ALL))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args()
    names = args.scenarios.split(",")
    jobs = [(n, s) for n in names for s in range(args.seeds)]
    with ProcessPoolExecutor(args.jobs) as pool:
        results = list(pool.map(run_one, jobs))
    table = {}
    for name in names:
        rs = [r for (n, _), r in zip(jobs, results, strict=True) if n == name]

        def field(r, *path):
            for p in path:
                r = None if r is None else r.get(p)
            return r

        if name == "ts5.1a":
            row = {
                k: worst(field(r, "attitude_error_deg", k, "rms") for r in rs)
                for k in ("clean", "albedo")
            }
        else:
            fixed = ("attitude_error_deg",)
            old = ("after_convergence", "attitude_error_deg")
            row = {
                "convergence_time_s (worst)": worst(
                    float("inf") if r["convergence_time_s"] is None else r["convergence_time_s"]
                    for r in rs
                ),
                "converged runs": sum(r["convergence_time_s"] is not None for r in rs),
                "sunlit rms (worst)": worst(field(r, *fixed, "sunlit", "rms") for r in rs),
                "sunlit max (worst)": worst(field(r, *fixed, "sunlit", "max") for r in rs),
                "sunlit >5° share (worst)": worst(
                    field(r, *fixed, "sunlit", "fraction_above_5_deg") for r in rs
                ),
                "eclipse rms (worst)": worst(field(r, *fixed, "eclipse", "rms") for r in rs),
                "eclipse max (worst)": worst(field(r, *fixed, "eclipse", "max") for r in rs),
                "all rms (worst)": worst(field(r, *fixed, "all", "rms") for r in rs),
                "rate rms °/s (worst)": worst(field(r, "rate_error_deg_s", "rms") for r in rs),
                "max after first fix (worst)": worst(
                    r.get("max_error_after_first_fix_deg") for r in rs
                ),
                "old window: sunlit rms (worst)": worst(
                    field(r, *old, "sunlit", "rms") for r in rs
                ),
                "old window: sunlit max (worst)": worst(
                    field(r, *old, "sunlit", "max") for r in rs
                ),
                "old window: eclipse rms (worst)": worst(
                    field(r, *old, "eclipse", "rms") for r in rs
                ),
            }
        table[name] = row
        print(
            name,
            json.dumps({k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items()}),
            flush=True,
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"seeds": args.seeds, "table": table, "runs": results}, f, indent=1)


if __name__ == "__main__":
    main()
