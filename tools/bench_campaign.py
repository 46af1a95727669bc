"""The campaign engine measured: ``python -m tools.bench_campaign speed|external|kill``.

``speed``: the same runs as one serial loop in a fresh process, as ``--workers`` plain
loops side by side (the machine's own limit) and on a LocalCluster of ``--workers``
processes, ``--repeat`` rounds in turn: the speed-ups, the engine's overhead per run, and
whether every seed's figures are the same. ``external``: a ``dask scheduler`` and two
``dask worker`` processes started as separate commands on localhost, the campaign sent to
them, the figures compared with the serial ones. ``kill``: ``--kills`` SIGKILLs of busy workers
during a campaign, then every seed checked present once with the serial figures.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sqlite3
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from tools import campaign


def _physics(figures: dict) -> dict:
    return {k: v for k, v in figures.items() if not k.endswith(("wall_s", "speed_x"))}


def _serial(scenario: str, seeds: range, settings) -> tuple[dict[int, dict], float]:
    start = time.perf_counter()
    figures = {}
    for seed in seeds:
        row = campaign.run_one(scenario, seed, settings)
        figures[seed] = _physics(row["figures"])
    return figures, time.perf_counter() - start


def _stored(out: Path) -> tuple[dict[int, dict], float]:
    with sqlite3.connect(out / campaign.STORE) as db:
        rows = db.execute("SELECT seed, figures, wall_s FROM runs").fetchall()
    # a run failed for killing its workers has no wall time: the comparison then says so
    return {s: _physics(json.loads(f)) for s, f, _ in rows}, sum(w or 0.0 for *_, w in rows)


def _compare(serial: dict[int, dict], stored: dict[int, dict]) -> dict:
    return {
        "seeds": len(serial),
        "stored": len(stored),
        "identical": sum(stored.get(s) == f for s, f in serial.items()),
    }


def _gaps(out: Path) -> list[float]:
    """Seconds between one run's end and the next run's start on the same worker: what the
    engine costs a run once the cluster is up (scheduling, transfer, the store)."""
    with sqlite3.connect(out / campaign.STORE) as db:
        rows = db.execute("SELECT worker, started_unix, wall_s FROM runs").fetchall()
    gaps = []
    for worker in {w for w, *_ in rows}:
        mine = sorted((s, w) for k, s, w in rows if k == worker)
        gaps += [b[0] - (a[0] + a[1]) for a, b in zip(mine, mine[1:], strict=False)]
    return gaps


_LOOP = (
    "import json, sys, time; from tools import campaign; t = time.perf_counter(); "
    "scenario, settings, seeds = json.loads(sys.argv[1]); "
    "rows = [campaign.run_one(scenario, s, tuple(map(tuple, settings))) for s in seeds]; "
    "print(json.dumps([time.perf_counter() - t, {r['seed']: r['figures'] for r in rows}]))"
)


def _loops(scenario: str, settings, parts: list[list[int]]) -> tuple[float, dict[int, dict]]:
    """Plain serial loops in fresh processes, one per part, all at once: the wall time of
    the slowest and every seed's figures. One part is the serial loop a user would run;
    two are the best split two processes can make of the runs, whatever runs them."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _LOOP, json.dumps([scenario, list(settings), part])],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        for part in parts
    ]
    walls, figures = [], {}
    for p in procs:
        wall, mine = json.loads(p.communicate()[0])
        walls.append(wall)
        figures.update({int(s): _physics(f) for s, f in mine.items()})
    return max(walls), figures


def _cluster(scenario: str, runs: int, settings, workers: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        campaign.run_campaign(
            scenario, runs, tmp, settings=settings, workers=workers, progress_every_s=1e9
        )
        wall = time.perf_counter() - start
        stored, run_s = _stored(Path(tmp))
        gaps = _gaps(Path(tmp))
    return {"wall": wall, "figures": stored, "run_s": run_s, "gaps": gaps}


def speed(scenario: str, runs: int, settings, workers: int, repeats: int = 3) -> dict:
    """The same runs as one serial loop, as ``workers`` plain loops side by side, and on a
    LocalCluster of ``workers``, ``repeats`` times in turn (this shared machine's speed
    drifts over minutes, so each repeat's three measurements are taken together and the
    order rotates)."""
    seeds = list(range(runs))
    split = [seeds[k::workers] for k in range(workers)]
    rounds = []
    for r in range(repeats):
        measured: dict = {}
        order = ["serial", "plain", "cluster"]
        for kind in order[r % 3 :] + order[: r % 3]:
            if kind == "cluster":
                measured[kind] = _cluster(scenario, runs, settings, workers)
            else:
                wall, figures = _loops(scenario, settings, [seeds] if kind == "serial" else split)
                measured[kind] = {"wall": wall, "figures": figures}
        serial_s, plain_s = measured["serial"]["wall"], measured["plain"]["wall"]
        cluster = measured["cluster"]
        gap = statistics.median(cluster["gaps"]) if cluster["gaps"] else None
        overhead = (cluster["wall"] * workers - cluster["run_s"]) / runs
        rounds.append(
            {
                "serial_s": serial_s,
                f"{workers}_plain_processes_s": plain_s,
                "cluster_s": cluster["wall"],
                "speed_up": serial_s / cluster["wall"],
                "plain_processes_speed_up": serial_s / plain_s,
                "cluster_against_plain_processes": plain_s / cluster["wall"],
                "mean_run_s_serial": serial_s / runs,
                "mean_run_s_on_workers": cluster["run_s"] / runs,
                "engine_s_per_run_with_start_up": overhead,
                "engine_fraction_of_a_run_with_start_up": overhead / (serial_s / runs),
                "engine_s_between_runs_median": gap,
                "engine_fraction_of_a_run_between_runs": None
                if gap is None
                else gap / (serial_s / runs),
                **_compare(measured["serial"]["figures"], cluster["figures"]),
                "plain_identical": _compare(
                    measured["serial"]["figures"], measured["plain"]["figures"]
                )["identical"],
            }
        )
    keys = ("speed_up", "plain_processes_speed_up", "cluster_against_plain_processes")
    return {
        "scenario": scenario,
        "settings": [list(s) for s in settings],
        "runs": runs,
        "workers": workers,
        "repeats": rounds,
        **{f"median_{k}": statistics.median([r[k] for r in rounds]) for k in keys},
    }


def external(scenario: str, runs: int, settings) -> dict:
    serial, _ = _serial(scenario, range(runs), settings)
    bin_dir = Path(sys.executable).parent
    with tempfile.TemporaryDirectory() as tmp:
        port = 18786
        procs = [
            subprocess.Popen(
                [str(bin_dir / "dask"), "scheduler", "--port", str(port), "--no-dashboard"],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        ]
        time.sleep(3)
        for _ in range(2):
            procs.append(
                subprocess.Popen(
                    [str(bin_dir / "dask"), "worker", f"tcp://127.0.0.1:{port}", "--nthreads", "1"],
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
        time.sleep(5)
        try:
            campaign.run_campaign(
                scenario, runs, tmp, settings=settings, scheduler=f"tcp://127.0.0.1:{port}"
            )
            stored, _ = _stored(Path(tmp))
        finally:
            for p in procs:
                p.terminate()
                p.wait(timeout=30)
    return {"scheduler": f"tcp://127.0.0.1:{port}", "workers": 2, **_compare(serial, stored)}


def kill(
    scenario: str,
    runs: int,
    settings,
    kills: int,
    into_run_s: float = 1.0,
    between_s: float = 3.0,
    serial: dict[int, dict] | None = None,
) -> dict:
    """``kills`` SIGKILLs of a busy worker, each ``into_run_s`` into a run and
    ``between_s`` apart; the stored figures against the serial ones (``serial``: each
    seed's figures without its timing, as :func:`tools.campaign.run_one` gives them in this
    process; computed here when not given)."""
    import dask
    from distributed import Client, LocalCluster

    if serial is None:
        serial, _ = _serial(scenario, range(runs), settings)
    done: list[int] = []
    tries = kills + 2  # every kill may land on the same run: it must still not fail
    with tempfile.TemporaryDirectory() as tmp:
        # The scheduler takes its allowed failures when it starts: a cluster started here
        # and handed to the campaign by address keeps Dask's default of 3 otherwise, and
        # three kills of the one run that the restarted worker picks up again fail it
        # (seen once in the test below, on a busy machine).
        with dask.config.set({"distributed.scheduler.allowed-failures": tries - 1}):
            cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True)
        try:
            with Client(cluster) as client:

                def killer() -> None:
                    while len(done) < kills:
                        busy = [a for a, keys in client.processing().items() if keys]
                        if busy:
                            pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                            time.sleep(into_run_s)
                            os.kill(pid, signal.SIGKILL)
                            done.append(pid)
                            time.sleep(between_s)
                        time.sleep(0.2)

                thread = threading.Thread(target=killer, daemon=True)
                thread.start()
                counts = campaign.run_campaign(
                    scenario,
                    runs,
                    tmp,
                    settings=settings,
                    scheduler=cluster.scheduler_address,
                    tries=tries,
                )
                thread.join(timeout=60)
        finally:
            cluster.close()
        stored, _ = _stored(Path(tmp))
    return {"kills": len(done), "counts": counts, **_compare(serial, stored)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("speed", "external", "kill"))
    parser.add_argument("--scenario", default="ts5.3c")
    parser.add_argument("--runs", type=int, default=40)
    parser.add_argument("--duration", default="1200")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--kills", type=int, default=3)
    parser.add_argument("--repeat", type=int, default=3, help="speed: rounds of the three")
    parser.add_argument("--json", help="speed: also write the result here")
    a = parser.parse_args()
    settings = (("duration", a.duration),)
    if a.mode == "speed":
        result = speed(a.scenario, a.runs, settings, a.workers, a.repeat)
    elif a.mode == "external":
        result = external(a.scenario, a.runs, settings)
    else:
        result = kill(a.scenario, a.runs, settings, a.kills)
    text = json.dumps(result, indent=2)
    print(text)
    if a.json:
        Path(a.json).write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
