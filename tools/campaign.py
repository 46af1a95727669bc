"""``adcs campaign``: Monte Carlo campaigns of any ``adcs sim`` scenario on Dask.

One run is one seed (one drawn truth and geometry) of one scenario with one set of options;
its figures are the scenario's JSON, flattened to columns. The runs are Dask tasks
(:mod:`dask.distributed`): on a :class:`~distributed.LocalCluster` of worker processes by
default, or on any scheduler given by address (``dask scheduler``, dask-jobqueue,
dask-kubernetes), unchanged.

The results are a SQLite file, ``DIR/campaign.sqlite``: one row per run, committed as it
arrives, readable by pandas or polars with nothing of this project
(``pandas.read_sql("SELECT * FROM runs", sqlite3.connect(path))``). SQLite rather than
Parquet because rows arrive one at a time from many workers and each must be durable when
it is acknowledged: SQLite commits a row atomically and survives a kill of the process
mid-campaign, where a Parquet file is written whole at the end (or as many small files).
The table ``campaign`` holds the configuration and its hash: running the same command again
computes only the seeds not yet stored; a different configuration is refused.

A run that raises is a row with its error (``status = 'failed'``); a worker that dies takes
its run to another worker, and a run that has killed ``--tries`` workers is a failed row.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import hashlib
import importlib.metadata
import io
import json
import math
import os
import platform
import shlex
import socket
import sqlite3
import subprocess
import sys
import time
import traceback
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

STORE = "campaign.sqlite"
SCHEMA = 1
FIXED_COLUMNS = (
    "seed",
    "status",
    "wall_s",
    "host",
    "worker",
    "started_unix",
    "error",
    "params",
    "figures",
)
PERCENTILES = (50.0, 95.0, 99.7)
# The libraries whose arithmetic a run's figures depend on: the closed loop is chaotic to
# the last bit, so another numpy (or its BLAS) moves single runs by degrees.
LIBRARIES = ("numpy", "scipy", "sgp4", "pyerfa", "ppigrf", "bsk")


class CampaignError(Exception):
    """A campaign that cannot start or be reported: the message says why."""


# --- one run -----------------------------------------------------------------------------


def sim_argv(scenario: str, seed: int, settings: Sequence[tuple[str, str]]) -> list[str]:
    """The ``adcs sim`` command line of one run (``--set duration=1200`` is
    ``--duration 1200``; ``--set wheels=true`` the flag ``--wheels``)."""
    argv = ["sim", scenario, "--seed", str(seed)]
    for key, value in settings:
        flag = "--" + key.replace("_", "-")
        if value.lower() in ("true", "yes"):
            argv.append(flag)
        elif value.lower() not in ("false", "no"):
            argv += [flag, value]
    return argv


def sim_args(scenario: str, seed: int, settings: Sequence[tuple[str, str]]) -> argparse.Namespace:
    """The options ``adcs sim`` would run with; raises :class:`CampaignError` for a setting
    it does not take."""
    from tools.cli import build_parser, sim_option_error

    parser = build_parser()
    parser.exit_on_error = False
    argv = sim_argv(scenario, seed, settings)
    said = io.StringIO()  # argparse's own words, which its SystemExit does not carry
    try:
        with contextlib.redirect_stderr(said):
            args, extra = parser.parse_known_args(argv)
    except (argparse.ArgumentError, SystemExit) as exc:
        lines = said.getvalue().strip().splitlines()
        why = lines[-1].removeprefix("adcs sim: error: ") if lines else exc
        raise CampaignError(f"adcs sim {shlex.join(argv[1:])}: {why}") from None
    if extra:
        raise CampaignError(f"adcs sim takes no {' '.join(extra)}")
    refused = sim_option_error(args)
    if refused:
        raise CampaignError(f"adcs sim {shlex.join(argv[1:])}: {refused}")
    return args


def flatten(value: Any, prefix: str = "") -> dict[str, Any]:
    """A report's JSON as ``{"a.b.c": number or text}``; lists of numbers are left out
    (time series, vectors) except short ones, which become ``name.0``, ``name.1``…"""
    out: dict[str, Any] = {}
    if isinstance(value, dict):
        for k, v in value.items():
            out.update(flatten(v, f"{prefix}{k}."))
    elif isinstance(value, list | tuple):
        if len(value) <= 6 and all(isinstance(v, int | float | str | None) for v in value):
            for i, v in enumerate(value):
                out[f"{prefix}{i}"] = v
    elif isinstance(value, bool):
        out[prefix[:-1]] = int(value)
    elif isinstance(value, int | float | str) or value is None:
        out[prefix[:-1]] = value
    return out


@functools.cache
def environment() -> dict[str, Any]:
    """What a worker flew with: Python, the machine, its CPU and the SIMD extensions numpy
    found on it (they choose numpy's and OpenBLAS's kernels, whose last bits differ: the
    same code and libraries on two CPUs give other figures), the libraries of
    :data:`LIBRARIES` (None: not installed), numpy's BLAS, and the project's commit (with
    ``+dirty`` when the tree has changes; None outside a git checkout). Two campaigns'
    figures compare seed for seed only when these agree."""
    import numpy as np

    libraries: dict[str, str | None] = {}
    for name in LIBRARIES:
        try:
            libraries[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            libraries[name] = None
    blas = simd = None
    with contextlib.suppress(Exception):  # numpy < 1.26 has no dict form
        config = np.show_config(mode="dicts")
        info = config["Build Dependencies"]["blas"]
        blas = f"{info.get('name')} {info.get('version')}"
        simd = " ".join(config["SIMD Extensions"]["found"])
    return {
        "python": platform.python_version(),
        "machine": f"{platform.system()} {platform.machine()}",
        "cpu": _cpu_model(),
        "simd": simd,
        "libraries": libraries,
        "blas": blas,
        "commit": _commit(Path(__file__).resolve()),
    }


def _cpu_model() -> str | None:
    """The CPU's model name as the kernel gives it (Linux), else the platform's, None if
    neither knows."""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    return platform.processor() or None


def _commit(module: Path) -> str | None:
    """The commit of the checkout ``module`` (this file) is tracked in, None if none."""
    root = module.parents[1]

    def git(*args: str) -> str:
        done = subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10
        )
        if done.returncode != 0:
            raise OSError(done.stderr.strip())
        return done.stdout.strip()

    try:
        git("ls-files", "--error-unmatch", str(module.relative_to(root)))  # the repo's own
        head = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):  # no git, or not a checkout
        return None
    return head + ("+dirty" if dirty else "")


def run_one(scenario: str, seed: int, settings: tuple[tuple[str, str], ...]) -> dict[str, Any]:
    """One run on a worker: the scenario's figures, or the error it raised (a failed run
    is a result, not an exception: it is stored and not retried)."""
    from tools.sim import SCENARIOS

    start = time.perf_counter()
    row: dict[str, Any] = {
        "seed": seed,
        "host": socket.gethostname(),
        "worker": f"{socket.gethostname()}:{os.getpid()}",
        "started_unix": time.time(),
        "environment": environment(),
    }
    row["settings"] = [list(s) for s in settings]
    try:
        result = SCENARIOS[scenario](sim_args(scenario, seed, settings))
        result.pop("series", None)
        row.update(status="ok", figures=flatten(result), error=None)
    except Exception as exc:  # the run's own failure: a row saying so
        row.update(status="failed", figures={}, error=f"{type(exc).__name__}: {exc}")
        row["traceback"] = traceback.format_exc(limit=20)
    row["wall_s"] = time.perf_counter() - start
    return row


# --- the store ---------------------------------------------------------------------------


DISTRIBUTIONS = {"uniform": ("low", "high"), "normal": ("mean", "sigma"), "choice": ("values",)}

Dispersion = tuple[str, tuple[tuple[str, Any], ...]]  # (option, sorted (field, value) pairs)


def load_dispersions(path: str | Path) -> tuple[Dispersion, ...]:
    """A TOML table per ``adcs sim`` option drawn per seed, e.g.::

    [raan_deg]
    distribution = "uniform"   # low, high; or "normal": mean, sigma; "choice": values
    low = -60.0
    high = 60.0
    """
    import tomllib

    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise CampaignError(f"--dispersions {path}: {exc}") from None
    out = []
    for option, spec in sorted(data.items()):
        kind = spec.get("distribution") if isinstance(spec, dict) else None
        if kind not in DISTRIBUTIONS:
            raise CampaignError(
                f"--dispersions {path}: [{option}] needs distribution = one of "
                f"{', '.join(DISTRIBUTIONS)}"
            )
        fields = DISTRIBUTIONS[kind]
        if set(spec) != {"distribution", *fields}:
            raise CampaignError(
                f"--dispersions {path}: [{option}] {kind} takes {', '.join(fields)}"
            )
        numbers = spec["values"] if kind == "choice" else [spec[k] for k in fields]
        if not numbers or not all(isinstance(x, int | float | str) for x in numbers):
            raise CampaignError(f"--dispersions {path}: [{option}]: expected numbers")
        pairs = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in spec.items()))
        out.append((option, pairs))
    return tuple(out)


@dataclass(frozen=True)
class Plan:
    scenario: str
    settings: tuple[tuple[str, str], ...]
    dispersions: tuple[Dispersion, ...] = ()

    def as_dict(self) -> dict[str, Any]:
        return {
            "schema": SCHEMA,
            "scenario": self.scenario,
            "settings": list(self.settings),
            "dispersions": {o: dict(p) for o, p in self.dispersions},
        }

    def settings_for(self, seed: int) -> tuple[tuple[str, str], ...]:
        """The fixed settings and this seed's draw of each dispersed option (a stream of
        its own per seed and option: the same seed draws the same values anywhere)."""
        import numpy as np

        drawn = []
        for index, (option, pairs) in enumerate(self.dispersions):
            spec = dict(pairs)
            rng = np.random.default_rng([seed, 0xD15, index])
            kind = spec["distribution"]
            if kind == "uniform":
                value: Any = float(rng.uniform(spec["low"], spec["high"]))
            elif kind == "normal":
                value = float(rng.normal(spec["mean"], spec["sigma"]))
            else:
                value = spec["values"][int(rng.integers(len(spec["values"])))]
            drawn.append((option, repr(value) if isinstance(value, float) else str(value)))
        return self.settings + tuple(drawn)

    @property
    def digest(self) -> str:
        text = json.dumps(self.as_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _number(text: str) -> float | str:
    try:
        return float(text)
    except ValueError:
        return text


def _identifier(name: str) -> str:
    """``name`` as an SQL identifier, whatever it holds (a figure's name is data)."""
    return '"' + name.replace('"', '""') + '"'


class Store:
    """``DIR/campaign.sqlite``: the plan and one row per run."""

    def __init__(self, directory: str | Path, plan: Plan | None = None) -> None:
        self.path = Path(directory) / STORE
        if plan is None and not self.path.exists():
            raise CampaignError(f"{self.path}: no campaign stored here")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.path)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute(
            "CREATE TABLE IF NOT EXISTS campaign (key TEXT PRIMARY KEY, value TEXT NOT NULL)"
        )
        self.db.execute(
            "CREATE TABLE IF NOT EXISTS runs (seed INTEGER PRIMARY KEY, status TEXT NOT NULL,"
            " wall_s REAL, host TEXT, worker TEXT, started_unix REAL, error TEXT, params TEXT,"
            " figures TEXT)"
        )
        self.db.commit()
        stored = dict(self.db.execute("SELECT key, value FROM campaign"))
        if plan is not None:
            if not stored:
                with self.db:
                    self.db.executemany(
                        "INSERT INTO campaign VALUES (?, ?)",
                        [("digest", plan.digest), ("plan", json.dumps(plan.as_dict()))],
                    )
            elif stored["digest"] != plan.digest:
                raise CampaignError(
                    f"{self.path} holds another campaign ({stored['plan']}); "
                    f"this one is {json.dumps(plan.as_dict())}: use another --out"
                )
        stored = dict(self.db.execute("SELECT key, value FROM campaign"))
        self.plan = json.loads(stored["plan"])
        self.columns = [r[1] for r in self.db.execute("PRAGMA table_info(runs)")]

    def seeds(self) -> set[int]:
        return {s for (s,) in self.db.execute("SELECT seed FROM runs")}

    def add(self, row: dict[str, Any]) -> None:
        """Store one run (its figures also as columns, added as new ones appear)."""
        drawn = {
            f"param.{k}": _number(v)
            for k, v in (row.get("settings") or [])
            if k in self.plan.get("dispersions", {})
        }
        figures = {**drawn, **(row.get("figures") or {})}
        for name in figures:
            if name not in self.columns:
                self.db.execute(f"ALTER TABLE runs ADD COLUMN {_identifier(name)}")
                self.columns.append(name)
        names = [*FIXED_COLUMNS, *figures]
        values = [
            row["seed"],
            row["status"],
            row.get("wall_s"),
            row.get("host"),
            row.get("worker"),
            row.get("started_unix"),
            row.get("error"),
            json.dumps(
                {
                    "seed": row["seed"],
                    "settings": row.get("settings"),
                    "environment": row.get("environment"),
                }
            ),
            json.dumps(row.get("figures") or {}),
            *figures.values(),
        ]
        quoted = ", ".join(_identifier(n) for n in names)
        with self.db:
            self.db.execute(
                f"INSERT OR REPLACE INTO runs ({quoted}) VALUES ({', '.join('?' * len(names))})",
                values,
            )

    def rows(self) -> list[dict[str, Any]]:
        cursor = self.db.execute("SELECT * FROM runs ORDER BY seed")
        names = [d[0] for d in cursor.description]
        return [dict(zip(names, r, strict=True)) for r in cursor]

    def close(self) -> None:
        self.db.close()


# --- the engine --------------------------------------------------------------------------


class _RunCounter:
    """Runs done, failures and time left, for :class:`tools.sim.harness.Progress`."""

    def __init__(self, total: int, every_s: float, out) -> None:
        from tools.sim.harness import Progress

        self.bar = Progress("campaign", total, every_s, out)
        self.total, self.start = total, time.monotonic()
        self.done = self.failed = 0

    def update(self, failed: bool) -> None:
        self.done += 1
        self.failed += failed
        rate = self.done / max(time.monotonic() - self.start, 1e-9)
        left = (self.total - self.done) / rate
        self.bar.update(
            self.done,
            f"{self.done}/{self.total} runs, {self.failed} failed, "
            f"{left:.0f} s left at {rate * 60:.1f} runs/min",
        )
        if self.done == self.total:
            self.bar.close()


def _client(scheduler: str, workers: int, tries: int, dashboard: bool = False):
    """A Dask client on a new LocalCluster (``local``) or on the scheduler at an address.
    ``tries``: how many workers a run may kill before it is failed (the scheduler's
    ``allowed-failures``; a separately started scheduler takes its own setting).
    ``dashboard``: the LocalCluster serves Dask's dashboard (where bokeh is installed; it
    costs the start 0.8 s)."""
    import dask
    from distributed import Client, LocalCluster

    dask.config.set(
        {
            "distributed.scheduler.allowed-failures": max(0, tries - 1),
            # One run per worker thread at a time, none queued on the worker: a worker that
            # dies counts a try against every run it holds, and at Dask's default 1.1 a
            # one-thread worker holds two, so three kills could fail a run that never
            # crashed (seen once: 2 of 8 runs failed with three SIGKILLs, under load).
            "distributed.scheduler.worker-saturation": 1.0,
            # A run is seconds of pure Python on one thread beside the worker's own event
            # loop: its statistical profiler, its 20 ms ticks and its memory manager (for
            # results of a few kB) made each run 20-30 % slower than in a plain process
            # (one worker, 10 runs of ts5.3c --duration 1200: 2.88 s against 2.23 s; with
            # these settings 2.19 s against 2.14 s). The OS still ends a runaway worker,
            # whose run then counts as a try.
            "distributed.worker.profile.enabled": False,
            "distributed.admin.tick.interval": "1s",
            "distributed.admin.system-monitor.interval": "1s",
            "distributed.worker.memory.target": False,
            "distributed.worker.memory.spill": False,
            "distributed.worker.memory.pause": False,
            "distributed.worker.memory.terminate": False,
            # Dask's nanny starts its workers with MALLOC_TRIM_THRESHOLD_=65536, which
            # turns off glibc's adaptive mmap threshold: every array above 128 kB is then
            # mapped and unmapped afresh (three runs of ts5.3c --duration 1200: 434,523
            # page faults and 1.17 s of system CPU against 15,150 and 0.08 s). The
            # one-thread BLAS settings stay.
            "distributed.nanny.pre-spawn-environ": {
                "OMP_NUM_THREADS": 1,
                "MKL_NUM_THREADS": 1,
                "OPENBLAS_NUM_THREADS": 1,
            },
            # Workers forked from a forkserver that has imported numpy and Dask once (it
            # starts with the settings above in its environment) instead of each spawned
            # afresh: the cluster starts and stops 0.6 s sooner and a worker's first run
            # imports less. A forkserver is a fresh single-threaded process, not a fork
            # of this one and its threads.
            "distributed.worker.multiprocessing-method": "forkserver",
        }
    )
    if scheduler == "local":
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # its HTTP server on a free port, whatever else runs
            scheduler_kwargs={"dashboard": dashboard},  # bokeh's pages only when asked
        )
        return Client(cluster), cluster
    return Client(scheduler), None


def run_campaign(
    scenario: str,
    runs: int,
    out: str | Path,
    seed0: int = 0,
    settings: Iterable[tuple[str, str]] = (),
    scheduler: str = "local",
    workers: int = 2,
    tries: int = 3,
    progress_every_s: float = 10.0,
    log=None,
    run=run_one,
    dispersions: tuple[Dispersion, ...] = (),
    dashboard: bool = False,
) -> dict[str, int]:
    """Run the seeds ``seed0 … seed0 + runs − 1`` not yet in ``out``; returns counts.
    ``run(scenario, seed, settings) -> row``: the run function (:func:`run_one`)."""
    from distributed import as_completed
    from distributed.core import CommClosedError
    from distributed.scheduler import KilledWorker

    from tools.sim import SCENARIOS

    log = log or sys.stderr
    for name, value in (("--runs", runs), ("--workers", workers), ("--tries", tries)):
        if value < 1:
            raise CampaignError(f"{name} {value}: expected at least 1")
    if scenario not in SCENARIOS:
        raise CampaignError(f"no scenario {scenario!r}; one of {', '.join(sorted(SCENARIOS))}")
    plan = Plan(scenario, tuple(settings), dispersions)
    sim_args(scenario, seed0, plan.settings_for(seed0))  # a bad one fails here, not on workers
    store = Store(out, plan)
    try:
        todo = [s for s in range(seed0, seed0 + runs) if s not in store.seeds()]
        counts = {"stored_before": runs - len(todo), "ok": 0, "failed": 0}
        if not todo:
            return counts
        client, cluster = _client(scheduler, workers, tries, dashboard)
        try:
            # A LocalCluster's HTTP server is always up, its dashboard only when asked for;
            # a scheduler given by address shows whatever it serves.
            served = "dashboard" in client.scheduler_info().get("services", {})
            if served and (dashboard or cluster is None):
                print(f"dashboard: {client.dashboard_link}", file=log)
            futures = [
                client.submit(
                    run,
                    scenario,
                    seed,
                    plan.settings_for(seed),
                    key=f"{plan.digest}-{seed}",
                    pure=False,
                )
                for seed in todo
            ]
            seed_of = {f.key: seed for f, seed in zip(futures, todo, strict=True)}
            progress = _RunCounter(len(todo), progress_every_s, log)
            pending = as_completed(futures)
            del futures  # a stored result is released, not recomputed when its worker dies
            lost: dict[int, int] = {}

            def failed(seed: int, error: str) -> dict:  # a run's row without its figures
                settings = [list(s) for s in plan.settings_for(seed)]
                return {"seed": seed, "settings": settings, "status": "failed", "error": error}

            for future in pending:
                seed = seed_of[future.key]
                try:
                    row = future.result()
                except (KilledWorker, CommClosedError) as exc:  # it took workers down
                    row = failed(seed, f"{type(exc).__name__}: killed {tries} workers: {exc}")
                except Exception as exc:  # noqa: BLE001 - the run itself never raises (run_one)
                    # Its result was lost on the way here: a worker killed after the run and
                    # before the result was fetched leaves Dask's gather failing (seen as a
                    # RuntimeError from its event loop). The run is submitted again.
                    lost[seed] = lost.get(seed, 0) + 1
                    future.release()
                    if lost[seed] < tries:
                        again = client.submit(
                            run,
                            scenario,
                            seed,
                            plan.settings_for(seed),
                            key=f"{plan.digest}-{seed}-again-{lost[seed]}",
                            pure=False,
                        )
                        seed_of[again.key] = seed
                        pending.add(again)
                        continue
                    why = f"{type(exc).__name__}: its result lost {tries} times: {exc}"
                    row = failed(seed, why)
                store.add(row)
                future.release()
                counts[row["status"]] += 1
                progress.update(row["status"] != "ok")
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return counts
    finally:
        store.close()


# --- the report --------------------------------------------------------------------------


def _percentile(values: list[float], q: float) -> float:
    """Linear interpolation between closest ranks (numpy's default)."""
    import numpy as np

    return float(np.percentile(values, q))


def _summary(values: list[Any]) -> dict[str, float] | None:
    """p50, p95, p99.7, worst (the largest), best and count of the finite numbers."""
    numbers = [v for v in values if isinstance(v, int | float) and math.isfinite(v)]
    if not numbers:
        return None
    stats = {f"p{q:g}": _percentile(numbers, q) for q in PERCENTILES}
    stats.update(worst=max(numbers), best=min(numbers), runs=len(numbers))
    return stats


def parse_goal(text: str) -> tuple[str, str, float]:
    for op in ("<=", ">=", "<", ">"):
        if op in text:
            key, value = text.split(op, 1)
            try:
                return key.strip(), op, float(value)
            except ValueError:
                break
    raise CampaignError(f"--goal {text!r}: expected KEY<VALUE (or <=, >, >=)")


def meets(value: float, op: str, bound: float) -> bool:
    return {"<": value < bound, "<=": value <= bound, ">": value > bound, ">=": value >= bound}[op]


def report(
    directory: str | Path, goals: Sequence[str] = (), worst_of: str | None = None
) -> dict[str, Any]:
    """Percentiles (p50, p95, p99.7, worst) of every numeric figure over the stored runs,
    the goals' verdicts, the worst seeds and the command that re-runs one alone."""
    store = Store(directory)
    try:
        rows, plan = store.rows(), store.plan
    finally:
        store.close()
    ok = [r for r in rows if r["status"] == "ok"]
    figures: dict[str, dict[str, float]] = {}
    for name in [c for c in (rows[0] if rows else {}) if c not in FIXED_COLUMNS]:
        stats = _summary([r[name] for r in ok])
        if stats is not None:
            figures[name] = stats
    verdicts = []
    for text in goals:
        key, op, bound = parse_goal(text)
        if key not in figures:
            raise CampaignError(f"--goal {text!r}: no figure {key!r} in the runs")
        judged = [(r["seed"], r[key]) for r in ok if isinstance(r[key], int | float)]
        # The failing seeds, the farthest from the goal first.
        failing = [
            s
            for s, v in sorted(judged, key=lambda sv: sv[1], reverse=op.startswith("<"))
            if not meets(v, op, bound)
        ]
        verdicts.append(
            {
                "goal": text,
                "runs": len(judged),
                "passed": len(judged) - len(failing),
                "fraction_passed": (len(judged) - len(failing)) / len(judged) if judged else None,
                "p95": figures[key]["p95"],
                "met_at_p95": meets(figures[key]["p95"], op, bound),
                "failing_seeds": failing[:10],
            }
        )
    worst_key = worst_of or (parse_goal(goals[0])[0] if goals else None)
    worst = []
    if worst_key in figures:
        ranked = sorted(
            (r for r in ok if isinstance(r[worst_key], int | float)),
            key=lambda r: -r[worst_key],
        )
        worst = [{"seed": r["seed"], worst_key: r[worst_key]} for r in ranked[:5]]
    settings = [tuple(s) for s in plan["settings"]]
    environments: dict[str, dict[str, Any]] = {}
    for r in ok:  # the figures' runs by the environment they were flown in (None: not recorded)
        flown = json.loads(r["params"] or "{}").get("environment")
        group = environments.setdefault(
            json.dumps(flown, sort_keys=True), {"environment": flown, "seeds": []}
        )
        group["seeds"].append(r["seed"])
    rerun_seed = worst[0]["seed"] if worst else (ok[0]["seed"] if ok else 0)
    rerun_settings = settings
    for r in rows:  # with the values this seed drew
        params = json.loads(r["params"] or "{}")
        if r["seed"] == rerun_seed and params.get("settings") is not None:
            rerun_settings = [tuple(s) for s in params["settings"]]
    return {
        "scenario": plan["scenario"],
        "settings": dict(settings),
        "dispersions": plan.get("dispersions", {}),
        "runs": len(rows),
        "ok": len(ok),
        "failed": [{"seed": r["seed"], "error": r["error"]} for r in rows if r["status"] != "ok"],
        "wall_s_per_run": _summary([r["wall_s"] for r in ok if r["wall_s"] is not None]),
        "environments": list(environments.values()),
        "figures": figures,
        "goals": verdicts,
        "worst_seeds": {"by": worst_key, "seeds": worst},
        "rerun": "adcs " + shlex.join(sim_argv(plan["scenario"], rerun_seed, rerun_settings)),
    }


def plot(directory: str | Path, keys: Sequence[str], path: str) -> None:
    """A histogram and the empirical CDF of each figure in ``keys``, one row each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    store = Store(directory)
    try:
        rows = [r for r in store.rows() if r["status"] == "ok"]
    finally:
        store.close()
    fig, axes = plt.subplots(len(keys), 2, figsize=(10, 3 * len(keys)), squeeze=False)
    for (hist, cdf), key in zip(axes, keys, strict=True):
        values = np.sort([r[key] for r in rows if isinstance(r.get(key), int | float)])
        if not len(values):
            raise CampaignError(f"--plot: no figure {key!r} in the runs")
        hist.hist(values, bins=min(30, max(5, len(values) // 3)))
        hist.set_xlabel(key)
        hist.set_ylabel("runs")
        cdf.step(values, np.arange(1, len(values) + 1) / len(values), where="post")
        cdf.axhline(0.95, linestyle=":", color="grey", label="95 % of the runs")
        cdf.set_xlabel(key)
        cdf.set_ylabel("fraction of runs ≤ x")
        cdf.legend(loc="lower right")
        cdf.grid(alpha=0.3)
    fig.suptitle(f"{Path(directory).name}: {len(rows)} runs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
