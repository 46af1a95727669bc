"""Side-by-side campaign figures as a Markdown table (docs/honest_truth.md).

    python -m tools.honest_table LABEL=DIR [LABEL=DIR ...] --figure KEY[:GOAL] [...]

Each ``DIR`` is an ``adcs campaign`` store; each row of the table is a figure with its
p50 / p95 / worst in every campaign (over the runs that have it), and how many of all the
runs that have the figure meet ``GOAL`` (e.g. ``<2.0``) where one is given, and how many
runs are without it (no eclipse in the run; no convergence time: never converged).
"""

from __future__ import annotations

import argparse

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
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("stores", nargs="+", metavar="LABEL=DIR")
    parser.add_argument("--figure", action="append", required=True, metavar="KEY[:GOAL]")
    parser.add_argument("--format", default=".2f")
    args = parser.parse_args(argv)
    stores = [tuple(s.split("=", 1)) for s in args.stores]
    print(table(stores, args.figure, args.format))  # type: ignore[arg-type]


if __name__ == "__main__":
    main()
