"""``adcs campaign``: every run stored once, resumable, resilient to killed workers,
deterministic against the serial loop, and reported (a real Dask LocalCluster)."""

from __future__ import annotations

import functools
import json
import os
import platform
import re
import signal
import sqlite3
import time

import numpy as np
import pytest

distributed = pytest.importorskip("distributed")

from tools import campaign, honest_table  # noqa: E402
from tools.cli import main  # noqa: E402

SCENARIO = "ts5.3c"
SHORT = (("duration", "660"),)  # the figures' window starts at 600 s


def physics(figures: dict) -> dict:
    """The figures without the run's timing (wall time, speed), which depend on the host."""
    return {k: v for k, v in figures.items() if not k.endswith(("wall_s", "speed_x"))}


@functools.cache
def _serial(seed: int, settings) -> dict:
    row = campaign.run_one(SCENARIO, seed, settings)
    assert row["status"] == "ok", row.get("traceback")
    return physics(row["figures"])


def serial(seed: int, settings=SHORT) -> dict:
    """The run in this process, outside Dask (each seed and settings flown once a session:
    a run is deterministic, and the tests compare against it)."""
    return dict(_serial(seed, tuple(settings)))


def stored(out) -> dict[int, tuple[str, dict]]:
    with sqlite3.connect(out / campaign.STORE) as db:
        rows = db.execute("SELECT seed, status, figures FROM runs").fetchall()
    return {seed: (status, physics(json.loads(f))) for seed, status, f in rows}


def test_a_campaign_stores_each_seed_once_resumes_only_the_missing_and_matches_serial(tmp_path):
    out = tmp_path / "c"
    first = campaign.run_campaign(SCENARIO, 3, out, settings=SHORT, workers=2)
    assert first == {"stored_before": 0, "ok": 3, "failed": 0}
    again = campaign.run_campaign(SCENARIO, 5, out, settings=SHORT, workers=2)
    assert again == {"stored_before": 3, "ok": 2, "failed": 0}
    rows = stored(out)
    assert sorted(rows) == [0, 1, 2, 3, 4]
    for seed in (0, 4):  # on the cluster as in one process: the seed alone decides
        assert rows[seed] == ("ok", serial(seed))
    # The store is plain SQLite: every figure is also a column of its own.
    with sqlite3.connect(out / campaign.STORE) as db:
        columns = [r[1] for r in db.execute("PRAGMA table_info(runs)")]
    assert "attitude_error_deg.sunlit.rms" in columns


def test_another_configuration_is_refused_rather_than_mixed_in(tmp_path):
    out = tmp_path / "c"
    campaign.run_campaign(SCENARIO, 1, out, settings=SHORT, workers=1)
    with pytest.raises(campaign.CampaignError, match="another campaign"):
        campaign.run_campaign(SCENARIO, 2, out, settings=(("duration", "90"),), workers=1)
    with pytest.raises(campaign.CampaignError, match="adcs sim"):
        campaign.run_campaign(SCENARIO, 1, tmp_path / "d", settings=(("no_such", "1"),))
    with pytest.raises(campaign.CampaignError, match="--workers 0"):
        campaign.run_campaign(SCENARIO, 1, tmp_path / "e", workers=0)
    with pytest.raises(campaign.CampaignError, match="no scenario"):
        campaign.run_campaign("ts9", 1, tmp_path / "f")
    # an option of a drawn ts5 truth would be left unused by another scenario: refused
    for settings in (
        (("start", "sunlit"),),
        (("truth", "dispersed"), ("ground_dipole_error", "0.1")),
    ):
        with pytest.raises(campaign.CampaignError, match="a ts5 scenario"):
            campaign.run_campaign("sun-pointing", 1, tmp_path / "g", settings=settings)
    assert (
        campaign.sim_args("ts5.3a", 0, (("truth", "dispersed"), ("start", "drawn"))).start
        == "drawn"
    )


def test_a_figure_of_any_name_is_a_column_of_its_own(tmp_path):
    store = campaign.Store(tmp_path, campaign.Plan(SCENARIO, SHORT))
    odd = 'a "quoted" name; DROP TABLE runs'
    store.add({"seed": 0, "status": "ok", "figures": {odd: 1.5}})
    store.close()
    with sqlite3.connect(tmp_path / campaign.STORE) as db:
        assert db.execute(f'SELECT "{odd.replace(chr(34), chr(34) * 2)}" FROM runs').fetchone() == (
            1.5,
        )


def test_a_run_that_raises_is_a_failed_row_with_its_error(tmp_path, monkeypatch):
    from tools import sim

    def broken(args):
        raise ValueError("the world fell over")

    monkeypatch.setitem(sim.SCENARIOS, SCENARIO, broken)
    row = campaign.run_one(SCENARIO, 7, SHORT)
    assert row["status"] == "failed" and "the world fell over" in row["error"]
    store = campaign.Store(tmp_path, campaign.Plan(SCENARIO, SHORT))
    store.add(row)
    store.close()
    assert stored(tmp_path)[7][0] == "failed"


def test_workers_killed_mid_campaign_lose_no_run_and_change_no_figure():
    """Three SIGKILLs of busy workers: their runs go to another worker (the nanny brings the
    killed one back); every seed is stored once, with the figures of the serial run."""
    from tools.bench_campaign import kill

    seeds = range(8)
    result = kill(SCENARIO, len(seeds), SHORT, kills=3, into_run_s=0.5, between_s=1.5,
                  serial={seed: serial(seed) for seed in seeds})  # fmt: skip
    assert result["kills"] == 3
    assert result["counts"] == {"stored_before": 0, "ok": 8, "failed": 0}
    assert result["stored"] == result["identical"] == result["seeds"] == 8


def test_a_result_lost_after_its_run_is_computed_again_not_stored_failed(tmp_path, monkeypatch):
    """A worker killed after a run and before its result is fetched makes Dask's gather
    fail in the client (seen in CI: a RuntimeError from its event loop). That run is
    submitted again: every seed stored once, ok, with the serial run's figures. Here the
    client's first fetch of seed 1's result fails as it did; the race itself cannot be
    timed from a test."""
    from distributed import Future

    fetch = Future.result
    failed = []

    def lost_once(self, *args, **kwargs):
        if self.key.endswith("-1") and not failed:
            failed.append(self.key)
            raise RuntimeError("<asyncio.locks.Event …> is bound to a different event loop")
        return fetch(self, *args, **kwargs)

    monkeypatch.setattr(Future, "result", lost_once)
    counts = campaign.run_campaign(SCENARIO, 3, tmp_path, settings=SHORT, workers=2)
    assert failed and counts == {"stored_before": 0, "ok": 3, "failed": 0}
    rows = stored(tmp_path)
    assert sorted(rows) == [0, 1, 2] and {status for status, _ in rows.values()} == {"ok"}
    assert rows[1][1] == serial(1)


def test_the_report_gives_percentiles_goals_worst_seeds_and_the_rerun_command(tmp_path, capsys):
    campaign.run_campaign(SCENARIO, 4, tmp_path, settings=SHORT, workers=2)
    report = campaign.report(tmp_path, ["attitude_error_deg.all.rms<1e9", "duration_s<10"])
    rms = report["figures"]["attitude_error_deg.all.rms"]
    values = [f["attitude_error_deg.all.rms"] for _, f in stored(tmp_path).values()]
    assert rms["worst"] == max(values) and rms["best"] == min(values) and rms["runs"] == 4
    assert rms["p50"] <= rms["p95"] <= rms["p99.7"] <= rms["worst"]
    always, never = report["goals"]
    assert always["passed"] == 4 and always["met_at_p95"]
    assert never["passed"] == 0 and not never["met_at_p95"] and len(never["failing_seeds"]) == 4
    worst = report["worst_seeds"]["seeds"][0]
    assert worst["attitude_error_deg.all.rms"] == max(values)
    assert report["rerun"] == f"adcs sim {SCENARIO} --seed {worst['seed']} --duration 660"
    page = tmp_path / "cdf.png"
    campaign.plot(tmp_path, ["attitude_error_deg.all.rms", "convergence_time_s"], str(page))
    assert page.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and page.stat().st_size > 10_000
    # Through the command line: a goal missed at p95 is exit status 1.
    assert main(["campaign", "report", str(tmp_path), "--goal", "duration_s<10"]) == 1
    assert json.loads(capsys.readouterr().out)["goals"][0]["passed"] == 0
    # Every run says what it was flown with: here, one environment for the four seeds.
    (flown,) = report["environments"]
    assert sorted(flown["seeds"]) == [0, 1, 2, 3]
    env = flown["environment"]
    assert env["python"] == platform.python_version()
    assert env["libraries"]["numpy"] == np.__version__ and env["libraries"]["sgp4"]
    assert env["commit"] is None or re.fullmatch(r"[0-9a-f]{40}(\+dirty)?", env["commit"])
    assert env["simd"] and env["cpu"]  # the kernels numpy and OpenBLAS pick follow them
    assert honest_table.environment_note([("a", report["environments"])]) is None
    # A run flown on another CPU is told apart below a table, though every version agrees.
    with sqlite3.connect(tmp_path / campaign.STORE) as db:
        (params,) = db.execute("SELECT params FROM runs WHERE seed = 3").fetchone()
        params = json.loads(params)
        params["environment"]["simd"] = "X86_V3"
        db.execute("UPDATE runs SET params = ? WHERE seed = 3", (json.dumps(params),))
    note = honest_table.table([("here", str(tmp_path))], ["duration_s"]).split("\n\n", 1)[1]
    assert "SIMD X86_V3," in note and f"SIMD {env['simd']}," in note
    with sqlite3.connect(tmp_path / campaign.STORE) as db:
        params["environment"]["simd"] = env["simd"]
        db.execute("UPDATE runs SET params = ? WHERE seed = 3", (json.dumps(params),))
    # A run flown with another numpy is told apart, in the report and below a table.
    with sqlite3.connect(tmp_path / campaign.STORE) as db:
        (params,) = db.execute("SELECT params FROM runs WHERE seed = 2").fetchone()
        params = json.loads(params)
        params["environment"]["libraries"]["numpy"] = "1.26.4"
        db.execute("UPDATE runs SET params = ? WHERE seed = 2", (json.dumps(params),))
    groups = campaign.report(tmp_path)["environments"]
    assert sorted(sorted(g["seeds"]) for g in groups) == [[0, 1, 3], [2]]
    note = honest_table.table([("here", str(tmp_path))], ["duration_s"]).split("\n\n", 1)[1]
    assert "numpy 1.26.4" in note and f"numpy {np.__version__}" in note


def crash_on_seed_one(scenario: str, seed: int, settings) -> dict:
    """A run function whose seed 1 kills the worker it runs on, every time."""
    if seed == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return campaign.run_one(scenario, seed, settings)


def page_faults_per_megabyte_array() -> float:
    import resource

    import numpy as np

    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(100):
        a = np.ones(1 << 17)
        del a
    return (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 100


def test_a_worker_reuses_freed_memory_as_a_plain_process_does():
    """Dask's nanny would start workers with ``MALLOC_TRIM_THRESHOLD_``, under which glibc
    maps every large array afresh: 256 page faults per 1 MB array instead of a handful,
    and 20-30 % more CPU per run. The campaign's cluster starts them without it."""
    import sys

    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    client, cluster = campaign._client("local", 1, 1)
    try:
        faults = client.submit(page_faults_per_megabyte_array, pure=False).result()
        threads = client.submit(os.environ.get, "OMP_NUM_THREADS", pure=False).result()
    finally:
        client.close()
        cluster.close()
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert faults < 20, f"{faults} page faults per freed and reallocated 1 MB array"
    assert threads == "1"  # one BLAS thread per worker process, as before


def test_the_dashboard_s_pages_are_served_only_when_asked_for():
    """Bokeh's dashboard costs a campaign's start 0.8 s; ``--dashboard`` asks for it."""
    import urllib.error
    import urllib.request

    status = {}
    for asked in (False, True):
        client, cluster = campaign._client("local", 1, 1, dashboard=asked)
        try:
            port = client.scheduler_info()["services"]["dashboard"]
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/status", timeout=30) as r:
                    status[asked] = r.status
            except urllib.error.HTTPError as exc:
                status[asked] = exc.code
        finally:
            client.close()
            cluster.close()
    assert status == {False: 404, True: 200}


def test_the_dashboard_link_is_printed_when_a_dashboard_is_up(tmp_path):
    """Asked for on the LocalCluster, or served by a scheduler given by address."""
    import io

    from distributed import LocalCluster

    printed = {}
    for name, kwargs in (("local", {}), ("asked", {"dashboard": True})):
        log = io.StringIO()
        campaign.run_campaign(SCENARIO, 1, tmp_path / name, settings=SHORT, workers=1,
                              log=log, **kwargs)  # fmt: skip
        printed[name] = "dashboard: http" in log.getvalue()
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=":0") as cluster:
        log = io.StringIO()
        campaign.run_campaign(SCENARIO, 1, tmp_path / "address", settings=SHORT,
                              scheduler=cluster.scheduler_address, log=log)  # fmt: skip
        printed["address"] = "dashboard: http" in log.getvalue()
    assert printed == {"local": False, "asked": True, "address": True}


def test_a_run_that_keeps_killing_its_worker_is_failed_after_its_tries(tmp_path):
    import sys

    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import tests
    try:
        counts = campaign.run_campaign(
            SCENARIO, 3, tmp_path, settings=SHORT, workers=2, tries=2, run=crash_on_seed_one
        )
    finally:
        cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    assert counts == {"stored_before": 0, "ok": 2, "failed": 1}
    rows = stored(tmp_path)
    assert rows[1][0] == "failed" and rows[0][0] == rows[2][0] == "ok"
    with sqlite3.connect(tmp_path / campaign.STORE) as db:
        (error,) = db.execute("SELECT error FROM runs WHERE seed = 1").fetchone()
    assert "KilledWorker" in error
    # The killed worker's row has no figures and no environment: not a second environment.
    (flown,) = campaign.report(tmp_path)["environments"]
    assert sorted(flown["seeds"]) == [0, 2] and flown["environment"] is not None


def test_ctrl_c_keeps_the_stored_runs_and_the_same_command_computes_only_the_rest(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "c"
    duration = "300"  # the interrupt and the resume are tested, not figures: short runs
    argv = ["campaign", SCENARIO, "--runs", "8", "--set", f"duration={duration}", "--out", str(out)]
    # As from a terminal: SIGINT raises KeyboardInterrupt (a background shell ignores it).
    code = (
        "import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
        f"from tools.cli import main; sys.exit(main({argv!r}))"
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        try:
            if len(stored(out)) >= 2:
                break
        except sqlite3.Error:  # not created yet
            pass
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "interrupted" in err
    kept = stored(out)
    assert 2 <= len(kept) < 8
    counts = campaign.run_campaign(SCENARIO, 8, out, settings=(("duration", duration),))
    assert counts["stored_before"] == len(kept) and counts["ok"] == 8 - len(kept)
    assert sorted(stored(out)) == list(range(8))


def test_dispersed_options_are_drawn_per_seed_stored_and_in_the_rerun_command(tmp_path):
    """``--dispersions``: each seed draws its own orbit plane; the draw depends on the seed
    alone, is stored as a column, is part of the configuration, and the re-run command
    carries it."""
    spec = tmp_path / "d.toml"
    spec.write_text('[raan_deg]\ndistribution = "uniform"\nlow = -60.0\nhigh = 60.0\n')
    dispersions = campaign.load_dispersions(spec)
    out = tmp_path / "c"
    campaign.run_campaign(SCENARIO, 3, out, settings=SHORT, workers=2, dispersions=dispersions)
    with sqlite3.connect(out / campaign.STORE) as db:
        drawn = dict(db.execute('SELECT seed, "param.raan_deg" FROM runs').fetchall())
    plan = campaign.Plan(SCENARIO, SHORT, dispersions)
    assert len(set(drawn.values())) == 3 and all(-60 <= v <= 60 for v in drawn.values())
    for seed in (0, 2):
        settings = plan.settings_for(seed)
        assert dict(settings)["raan_deg"] == repr(drawn[seed])
        assert stored(out)[seed] == ("ok", serial(seed, settings))
    with pytest.raises(campaign.CampaignError, match="another campaign"):
        campaign.run_campaign(SCENARIO, 3, out, settings=SHORT, workers=1)  # without them
    report = campaign.report(out, ["attitude_error_deg.all.rms<1e9"])
    worst = report["worst_seeds"]["seeds"][0]["seed"]
    assert f"--raan-deg {drawn[worst]!r}" in report["rerun"]
    bad = tmp_path / "bad.toml"
    bad.write_text('[raan_deg]\ndistribution = "lognormal"\n')
    with pytest.raises(campaign.CampaignError, match="distribution"):
        campaign.load_dispersions(bad)
