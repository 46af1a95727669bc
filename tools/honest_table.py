"""Side-by-side campaign figures as a Markdown table (docs/honest_truth.md).

    python -m tools.honest_table LABEL=DIR [LABEL=DIR ...] --figure KEY[:GOAL] [...]

Each ``DIR`` is an ``adcs campaign`` store; each row of the table is a figure with its
p50 / p95 / worst in every campaign (over the runs that have it), and how many of all the
runs that have the figure meet ``GOAL`` (e.g. ``<2.0``) where one is given, and how many
runs are without it (no eclipse in the run; no convergence time: never converged).
Below the table, a note when the campaigns were not all flown in one environment (Python,
machine, CPU and the SIMD numpy found on it, libraries, BLAS; the commit aside): the closed
loop is chaotic to the last bit, so only campaigns flown in one environment compare run for
run.

``--per-seed`` prints each run's own value instead, one column per store and seed (for a
few seeds flown on two worlds side by side).
"""

from __future__ import annotations

import argparse
import json
import sqlite3
from pathlib import Path

from tools import campaign


def _cell(stats: dict | None, fmt: str) -> str:
    if not stats:
        return "—"
    return " / ".join(format(stats[k], fmt) for k in ("p50", "p95", "worst"))


def table(stores: list[tuple[str, str]], figures: list[str], fmt: str = ".2f") -> str:
    goals = [spec.replace(":", "", 1) for spec in figures if ":" in spec]
    reports = []
    for label, path in stores:
        have = campaign.report(path)["figures"]
        judged = [g for g in goals if campaign.parse_goal(g)[0] in have]
        reports.append((label, campaign.report(path, judged)))
    head = "| figure (p50 / p95 / worst) | " + " | ".join(
        f"{label} ({r['ok']} runs)" for label, r in reports
    )
    lines = [head + " |", "|---" * (len(reports) + 1) + "|"]
    for spec in figures:
        key, _, goal = spec.partition(":")
        cells = []
        for _, r in reports:
            stats = r["figures"].get(key)
            cell = _cell(stats, fmt)
            verdict = next((g for g in r["goals"] if g["goal"] == key + goal), None)
            if goal and verdict is not None:
                cell += f" ({verdict['passed']}/{verdict['runs']} {goal}"
                missing = r["ok"] - verdict["runs"]
                cell += f"; {missing} without it)" if missing else ")"
            cells.append(cell)
        lines.append(f"| `{key}` | " + " | ".join(cells) + " |")
    note = environment_note([(label, r["environments"]) for label, r in reports])
    return "\n".join(lines + ([f"\n{note}"] if note else []))


def _flown_in(environment: dict | None) -> str:
    if environment is None:
        return "not recorded"
    parts = [f"Python {environment['python']}", environment["machine"]]
    parts += [  # stores flown before these were recorded have neither
        f"{name} {environment.get(key) or 'not recorded'}"
        for name, key in (("CPU", "cpu"), ("SIMD", "simd"))
    ]
    parts += [f"{k} {v}" for k, v in environment["libraries"].items() if v is not None]
    return ", ".join(parts + ([f"BLAS {environment['blas']}"] if environment["blas"] else []))


def environment_note(environments: list[tuple[str, list[dict]]]) -> str | None:
    """None when every run of every campaign was flown in one environment (its commit
    aside); else which campaign's runs were flown in which."""
    flown = {
        label: sorted({_flown_in(g["environment"]) for g in groups})
        for label, groups in environments
    }
    if len({e for each in flown.values() for e in each}) <= 1:
        return None
    lines = ["Not flown in one environment (compare these run for run with care):"]
    lines += [f"- {label}: " + "; ".join(each) for label, each in flown.items()]
    return "\n".join(lines)


def per_seed(stores: list[tuple[str, str]], figures: list[str], fmt: str = ".2f") -> str:
    """One column per store and seed: each run's value of each figure ("—": the run has
    none; "failed": the run did not finish); with ``KEY:GOAL``, a value that misses the
    goal is in bold."""
    columns: list[tuple[str, int, dict | None]] = []
    for label, path in stores:
        with sqlite3.connect(Path(path) / "campaign.sqlite") as db:
            rows = db.execute("SELECT seed, status, figures FROM runs ORDER BY seed").fetchall()
        for seed, status, stored in rows:
            columns.append((label, seed, json.loads(stored) if status == "ok" else None))
    head = "| figure | " + " | ".join(f"{label} {seed}" for label, seed, _ in columns) + " |"
    lines = [head, "|---" * (len(columns) + 1) + "|"]
    for spec in figures:
        key, _, goal = spec.partition(":")
        judged = campaign.parse_goal(key + goal)[1:] if goal else None  # (op, bound)
        cells = []
        for _, _, values in columns:
            if values is None:
                cells.append("failed")
            elif isinstance(values.get(key), int | float):
                cell = format(values[key], fmt)
                missed = judged is not None and not campaign.meets(values[key], *judged)
                cells.append(f"**{cell}**" if missed else cell)
            else:
                cells.append("—")
        label = f"`{key}` {goal}" if goal else f"`{key}`"
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("stores", nargs="+", metavar="LABEL=DIR")
    parser.add_argument("--figure", action="append", required=True, metavar="KEY[:GOAL]")
    parser.add_argument("--format", default=".2f")
    parser.add_argument("--per-seed", action="store_true", help="each run's own value")
    args = parser.parse_args(argv)
    stores = [tuple(s.split("=", 1)) for s in args.stores]
    show = per_seed if args.per_seed else table
    try:
        print(show(stores, args.figure, args.format))  # type: ignore[arg-type]
    except campaign.CampaignError as exc:
        parser.error(str(exc))


if __name__ == "__main__":
    main()
