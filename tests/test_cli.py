"""The ``adcs`` command: help for every subcommand, and the walking skeleton end to end."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from tools.cli import build_parser, main

SUBCOMMANDS = ["run", "sim", "pic-emulator", "formation", "hk", "cmd"]


def adcs(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tools.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_top_level_help_lists_every_subcommand():
    result = adcs("--help")
    assert result.returncode == 0
    for name in SUBCOMMANDS:
        assert name in result.stdout


@pytest.mark.parametrize("name", SUBCOMMANDS)
def test_each_subcommand_has_help(name, capsys):
    with pytest.raises(SystemExit) as info:
        main([name, "--help"])
    assert info.value.code == 0
    assert f"usage: adcs {name}" in capsys.readouterr().out


def test_run_against_the_built_in_emulated_board(tmp_path):
    """On the simulated clock: the same ticks on a busy machine as on an idle one."""
    result = adcs(
        "run", "--bus", "sim://", "--duration", "10", "--simulated-clock",
        "--state-dir", str(tmp_path),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    ticks = [line for line in lines if " tick=" in line]
    assert len(ticks) == 10
    assert "pic=INIT" in ticks[0]  # power-up self-test second
    assert all("pic=FS" in line for line in ticks[1:])  # INIT → FS by itself (B)
    assert all("error=-" in line and "raw mag=[" in line for line in ticks)
    assert "10 ticks, 0 overruns, 0 missed" in lines[-1]
    assert "0 failures" in lines[-1]


def test_the_readme_run_at_ten_times_real_time_accounts_for_every_deadline(tmp_path):
    """The README's command on the wall clock: a loaded machine may skip deadlines, but
    every one is either ticked or counted as missed, and nothing fails."""
    result = adcs(
        "run", "--bus", "sim://", "--duration", "10", "--speed", "10",
        "--state-dir", str(tmp_path),
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    summary = re.search(r"(\d+) ticks, (\d+) overruns, (\d+) missed", lines[-1])
    ticks, missed = int(summary[1]), int(summary[3])
    assert ticks + missed == 10
    assert len([line for line in lines if " tick=" in line]) == ticks
    assert "0 failures" in lines[-1] and "Traceback" not in result.stderr


def test_run_with_an_unknown_bus_url_fails_clearly(tmp_path):
    result = adcs("run", "--bus", "usb://x", "--duration", "1", "--state-dir", str(tmp_path))
    assert result.returncode == 2
    assert "unknown bus URL 'usb://x'" in result.stderr


@pytest.mark.parametrize("bad", ["0", "-3", "fast", "inf"])
def test_run_refuses_bad_speed(bad, capsys):
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["run", "--speed", bad])
    assert info.value.code == 2


def test_pic_emulator_reports_a_missing_port():
    result = adcs("pic-emulator", "--serial", "/dev/does-not-exist")
    assert result.returncode == 2
    assert "cannot open /dev/does-not-exist" in result.stderr


def test_sim_closed_loop_reports_what_the_issue_asks(tmp_path):
    """``adcs sim detumble``: the whole flight software against the truth world."""
    path = tmp_path / "detumble.json"
    result = adcs("sim", "detumble", "--duration", "120", "--seed", "1", "--json", str(path))
    assert result.returncode == 0, result.stderr
    report = json.loads(path.read_text())
    for key in ("detumble_time_s", "mode_timeline", "coil_duty_mean", "wall_s", "speed_x"):
        assert key in report
    assert set(report["pointing_error_deg"]) == {"sunlit", "eclipse", "photo"}
    assert [m for _, m in report["mode_timeline"]] == ["INIT", "FS", "DT"]
    assert report["coil_duty_mean"] > 0.05  # B-dot is working the coils
    assert report["scheduler"] == {"ticks": 120, "missed": 0}


def test_sim_mission_plot_is_drawn(tmp_path):
    pytest.importorskip("matplotlib")
    png = tmp_path / "m.png"
    result = adcs("sim", "detumble", "--duration", "60", "--plot", str(png))
    assert result.returncode == 0, result.stderr
    assert png.stat().st_size > 10_000


def test_sim_with_faults_counts_what_was_injected_against_what_the_obc_counted(tmp_path):
    path = tmp_path / "faults.json"
    result = adcs(
        "sim",
        "sun-pointing",
        "--duration",
        "300",
        "--faults",
        "bus=0.1,seed=2,pic-reset@100",
        "--json",
        str(path),
    )
    assert result.returncode == 0, result.stderr
    injected = json.loads(path.read_text())["injected"]
    assert injected["effective_faults"] > 50 and injected["wrong_frames_accepted"] == 0
    assert [f["fault"] for f in injected["board_faults_applied"]] == ["pic-reset="]
    counted = injected["obc_counted"]
    seen = sum(
        counted[k] for k in ("checksum_errors", "frame_errors", "bus_errors", "disagreements")
    )
    assert seen <= injected["master_can_see"] <= seen + counted["unconfirmed"]


def test_sim_refuses_a_bad_fault_spec_in_words():
    result = adcs("sim", "sun-pointing", "--faults", "gremlins=1")
    assert result.returncode == 2 and "unknown fault 'gremlins'" in result.stderr


# --- what an operator types and reads -------------------------------------------------------


def test_version_is_the_installed_package_version(capsys):
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"adcs {version('aau-adcs')}"


@pytest.mark.parametrize(
    "text, unix",
    [
        ("1782045900", 1782045900.0),
        ("1782045900.5", 1782045900.5),
        ("2026-06-21T12:45:00Z", 1782045900.0),
        ("2026-06-21T12:45:00", 1782045900.0),  # no zone: UTC
        ("2026-06-21T14:45:00+02:00", 1782045900.0),
        ("2026-06-21 12:45", 1782045900.0),
    ],
)
def test_time_arguments_take_unix_seconds_or_iso_8601(text, unix):
    from tools.cli import build_parser

    args = build_parser().parse_args(["hk", "--db", "x", "--since", text, "--until", text])
    assert args.since == unix and args.until == unix
    run = build_parser().parse_args(["run", "--utc-start", text])
    assert run.utc_start == unix
    plan = build_parser().parse_args(["cmd", "plan", "add", text, text, "57", "10"])
    assert plan.start == unix and plan.end == unix


def test_a_time_that_is_neither_is_refused_in_words(capsys):
    with pytest.raises(SystemExit):
        main(["hk", "--db", "x", "--since", "yesterday"])
    err = capsys.readouterr().err
    assert "neither Unix seconds nor an ISO 8601 time" in err and "Traceback" not in err


@pytest.mark.parametrize("argv", [["sim", "ts5.3c", "--plot", "x.png"], ["hk", "--plot", "x.png"]])
def test_plot_without_matplotlib_is_refused_before_any_work(argv, tmp_path, monkeypatch, capsys):
    import importlib.util

    import tools.sim

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "matplotlib" else real(name)
    )

    def no_run(args):  # the scenario must not start
        raise AssertionError("the scenario ran before --plot was checked")

    monkeypatch.setitem(tools.sim.SCENARIOS, "ts5.3c", no_run)
    db = tmp_path / "hk.db"
    db.write_bytes(b"")
    if argv[0] == "hk":
        argv = [*argv, "--db", str(db)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "needs matplotlib" in err and "pip install 'aau-adcs[sim]'" in err


def test_the_flight_software_s_drag_density_is_set_in_a_closed_loop_run_and_refused_elsewhere():
    """``--drag-density`` reaches the OBC's [ads] (stated in the JSON's flight settings) in
    a closed-loop run, so a campaign can set it; a scenario it would not reach refuses it."""
    from tools.campaign import CampaignError, sim_args
    from tools.sim import SCENARIOS

    with pytest.raises(CampaignError, match="--drag-density"):
        sim_args("ts5.3c", 0, (("drag_density", "2.5e-14"),))
    with pytest.raises(CampaignError, match="density"):
        sim_args("sun-pointing", 0, (("drag_density", "-1"),))
    args = sim_args("sun-pointing", 0, (("drag_density", "2.5e-14"), ("duration", "30")))
    report = SCENARIOS["sun-pointing"](args)
    assert report["conditions"]["flight_settings"]["drag_density_kg_m3"] == 2.5e-14
    plain = SCENARIOS["sun-pointing"](sim_args("sun-pointing", 0, (("duration", "30"),)))
    assert "drag_density_kg_m3" not in plain["conditions"]["flight_settings"]


def test_an_ads_setting_reaches_the_closed_loop_s_flight_software_checked_as_an_upload():
    """``--ads NAME=VALUE`` (a campaign's ``--set ads=NAME=VALUE``) sets one [ads] setting
    of a closed-loop run, stated in its flight settings and seen by the flight software;
    an unknown name, a value the flight software would refuse, and a scenario it would not
    reach are refused before anything runs."""
    from tools.campaign import CampaignError, sim_args
    from tools.sim import SCENARIOS

    for bad, why in (
        ("no_such_setting=1", "unknown key"),
        ("eclipse_torque_nm", "NAME=VALUE"),
        ("eclipse_torque_nm=1.0", "eclipse_torque_nm = 1.0: expected a number"),  # bounds
        ("eclipse_torque_nm=[1", "eclipse_torque_nm = '\\[1': expected a number"),
    ):
        with pytest.raises(CampaignError, match=why):
            sim_args("sun-pointing", 0, (("ads", bad),))
    with pytest.raises(CampaignError, match="--ads"):
        sim_args("ts5.3c", 0, (("ads", "eclipse_torque_nm=3e-9"),))  # table 11.1's
    with pytest.raises(CampaignError, match="--ads"):
        sim_args("ts5.1a", 0, (("ads", "eclipse_torque_nm=3e-9"), ("truth", "dispersed")))
    # A drawn truth's ts5 flies it too, stated beside the scenario's own settings.
    drawn = sim_args(
        "ts5.3a", 0, (("ads", "settled_torque_nm=3e-9"), ("truth", "dispersed"), ("duration", "3"))
    )
    ts5_flown = SCENARIOS["ts5.3a"](drawn)["conditions"]["flight_settings"]
    assert ts5_flown["settled_torque_nm"] == 3e-9 and ts5_flown["operation"] == "tertiary"
    settings = (
        ("ads", "eclipse_torque_nm=3e-9"),
        ("ads", "coil_gain_sigma=0.05"),
        ("ads", "blacklist.sun=[1]"),  # an upload's dotted name sets its table
    )
    args = sim_args("sun-pointing", 0, (*settings, ("duration", "5")))
    assert args.ads[:2] == [("eclipse_torque_nm", 3e-9), ("coil_gain_sigma", 0.05)]
    assert args.ads[2][0] == "blacklist" and args.ads[2][1].sun == frozenset({1})
    report = SCENARIOS["sun-pointing"](args)
    flown = report["conditions"]["flight_settings"]
    assert flown["eclipse_torque_nm"] == 3e-9 and flown["coil_gain_sigma"] == 0.05
    assert flown["blacklist"]["sun"] == [1]  # in the configuration file's form
    json.dumps(report)  # what --json writes


def test_a_control_setting_reaches_the_flight_software_and_the_board_s_law():
    """``--control NAME=VALUE`` (a campaign's ``--set control=NAME=VALUE``) sets one
    [control] setting of a closed-loop run: the OBC flies it, the emulated board's law is
    tuned from the same section, and the run's flight settings state it; a bad name or
    value, the actuator (``--wheels``) and an open-loop scenario are refused first."""
    from tools.campaign import CampaignError, sim_args
    from tools.sim import SCENARIOS
    from tools.sim.scenario import SCENARIOS as SPECS
    from tools.sim.scenario import Setup, build

    for bad, why in (
        ("no_such_setting=1", "unknown key"),
        ("slew_above_deg=200", "slew_above_deg = 200"),
        ("slew_below_deg=180", "slew_below_deg = 180: expected less than slew_above_deg"),
        ("actuator='wheels'", "--wheels"),
    ):
        with pytest.raises(CampaignError, match=why):
            sim_args("sun-pointing", 0, (("control", bad),))
    with pytest.raises(CampaignError, match="--control"):
        sim_args("ts5.3c", 0, (("control", "slew_above_deg=4"),))
    settings = (("control", "slew_above_deg=4"), ("control", "magnetorquer_roll_weight=0.3"))
    args = sim_args("sun-pointing", 0, settings + (("duration", "3"),))
    flown = SCENARIOS["sun-pointing"](args)["conditions"]["flight_settings"]
    assert flown["control.slew_above_deg"] == 4
    assert flown["control.magnetorquer_roll_weight"] == 0.3
    built = build(Setup(SPECS["sun-pointing"], control_options=dict(args.control)))
    assert built.obc.control.slew_above_deg == 4
    assert built.board_law.tuning.roll_weight() == 0.3  # the board's law, from [control]
