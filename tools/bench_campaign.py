"""The campaign engine measured: ``python -m tools.bench_campaign speed|external|kill``.

``speed``: the same runs serially in this process and on a LocalCluster of ``--workers``
processes, side by side: the speed-up, the engine's overhead per run, and whether every
seed's figures are the same. ``external``: a ``dask scheduler`` and two ``dask worker``
processes started as separate commands on localhost, the campaign sent to them, the
figures compared with the serial ones. ``kill``: ``--kills`` SIGKILLs of busy workers
during a campaign, then every seed checked present once with the serial figures.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sqlite3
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
    return {s: _physics(json.loads(f)) for s, f, _ in rows}, sum(w for *_, w in rows)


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


def _side_by_side(scenario: str, settings, runs_each: int) -> float:
    """Two serial loops in two processes at once against one alone: the speed-up this
    machine allows two processes, whatever runs them."""
    code = (
        "import sys, time; from tools import campaign; t = time.perf_counter(); "
        f"[campaign.run_one({scenario!r}, s, {tuple(settings)!r}) "
        f"for s in range(int(sys.argv[1]), int(sys.argv[1]) + {runs_each})]; "
        "print(time.perf_counter() - t)"
    )

    def start(seed0: int) -> subprocess.Popen:
        return subprocess.Popen(
            [sys.executable, "-c", code, str(seed0)],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )

    alone = float(start(0).communicate()[0])
    pair = [start(0), start(runs_each)]
    together = [float(p.communicate()[0]) for p in pair]
    return 2 * alone / max(together)


def speed(scenario: str, runs: int, settings, workers: int) -> dict:
    ceiling = _side_by_side(scenario, settings, max(2, runs // 4))
    serial, serial_s = _serial(scenario, range(runs), settings)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        campaign.run_campaign(scenario, runs, tmp, settings=settings, workers=workers)
        cluster_s = time.perf_counter() - start
        stored, run_s = _stored(Path(tmp))
        gaps = _gaps(Path(tmp))
    # What the engine adds: the cluster's worker-seconds beyond the runs' own seconds
    # (its start-up included), and between two runs of one worker (start-up excluded).
    overhead = (cluster_s * workers - run_s) / runs
    gap = sorted(gaps)[len(gaps) // 2] if gaps else None
    return {
        "runs": runs,
        "serial_s": serial_s,
        "cluster_s": cluster_s,
        "speed_up": serial_s / cluster_s,
        "two_processes_side_by_side_speed_up": ceiling,
        "mean_run_s_serial": serial_s / runs,
        "mean_run_s_on_workers": run_s / runs,
        "engine_s_per_run_with_start_up": overhead,
        "engine_fraction_of_a_run_with_start_up": overhead / (serial_s / runs),
        "engine_s_between_runs_median": gap,
        "engine_fraction_of_a_run_between_runs": None if gap is None else gap / (serial_s / runs),
        **_compare(serial, stored),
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
) -> dict:
    """``kills`` SIGKILLs of a busy worker, each ``into_run_s`` into a run and
    ``between_s`` apart; the stored figures against the serial ones."""
    from distributed import Client, LocalCluster

    serial, _ = _serial(scenario, range(runs), settings)
    done: list[int] = []
    with tempfile.TemporaryDirectory() as tmp:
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
                    tries=kills + 2,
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
    a = parser.parse_args()
    settings = (("duration", a.duration),)
    if a.mode == "speed":
        result = speed(a.scenario, a.runs, settings, a.workers)
    elif a.mode == "external":
        result = external(a.scenario, a.runs, settings)
    else:
        result = kill(a.scenario, a.runs, settings, a.kills)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
