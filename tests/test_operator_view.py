"""What an operator reads: the status line in engineering units and UTC."""

from __future__ import annotations

import math
import re
import subprocess
import sys
import time

import numpy as np
import pytest

from flightsw.ads.quaternion import attitude_matrix, from_axis_angle, multiply
from flightsw.telemetry import roll_pitch_yaw_lvlh_deg, utc_iso


def _q_from_matrix(m: np.ndarray) -> np.ndarray:
    """A scalar-last quaternion with attitude_matrix(q) == m (Shepperd, q4 large here)."""
    q4 = 0.5 * math.sqrt(1 + np.trace(m))
    return np.array(
        [(m[1, 2] - m[2, 1]) / (4 * q4), (m[2, 0] - m[0, 2]) / (4 * q4),
         (m[0, 1] - m[1, 0]) / (4 * q4), q4]
    )  # fmt: skip


def test_utc_is_iso_8601():
    assert utc_iso(1782045900.4) == "2026-06-21T12:45:00Z"


@pytest.mark.parametrize("axis, index", [((1, 0, 0), 0), ((0, 1, 0), 1), ((0, 0, 1), 2)])
def test_roll_pitch_yaw_are_the_turns_from_the_orbit_frame(axis, index):
    r = np.array([7.0e6, 0.0, 0.0])
    v = np.array([0.0, 7.5e3, 0.0])
    # LVLH: z to nadir (-x), y against the orbit normal (-z), x along the velocity (+y)
    lvlh = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    aligned = _q_from_matrix(lvlh)
    assert np.allclose(attitude_matrix(aligned), lvlh)
    assert np.allclose(roll_pitch_yaw_lvlh_deg(aligned, r, v), 0.0, atol=1e-9)
    turn = from_axis_angle(np.array(axis, dtype=float), math.radians(10.0))
    rpy = roll_pitch_yaw_lvlh_deg(multiply(turn, aligned), r, v)
    expected = np.zeros(3)
    expected[index] = 10.0
    assert np.allclose(rpy, expected, atol=1e-6)


def test_the_status_line_is_in_engineering_units_and_utc(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "run", "--bus", "sim://", "--duration", "4",
         "--simulated-clock", "--db", str(tmp_path / "hk.db"), "--state-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    lines = [x for x in out.stdout.splitlines() if " tick=" in x]
    assert lines, out.stdout + out.stderr
    last = lines[-1]
    assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ tick=", last)  # UTC, ISO 8601
    for unit in ("°/s", "µT", "°C", "rpy_lvlh=", "op=", "src=", "raw mag="):
        assert unit in last, last
    field = re.search(r"\|B\|=([0-9.]+)µT", last)
    assert field and 10.0 < float(field.group(1)) < 70.0  # an Earth's field, in µT
    assert "IMPLAUSIBLE: sun: PIC in INIT" in lines[0]  # the self-test second, in words


def test_a_start_far_from_the_worlds_tle_is_refused_in_words_not_flown_for_years(tmp_path):
    """sim:// with a clock 23 years after the TLE's epoch: the truth's orbit would be
    integrated from that epoch for hours of wall time; it is refused with the reason."""
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "run", "--bus", "sim://", "--duration", "2",
         "--simulated-clock", "--utc-start", "2026-06-21T12:45:00Z",
         "--db", str(tmp_path / "hk.db"), "--state-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode != 0
    assert "days before" in out.stderr and "TLE of its start" in out.stderr
    assert "Traceback" not in out.stderr


def test_the_obc_warns_at_start_up_when_its_tle_and_clock_are_far_apart(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "run", "--bus", "sim://?scene=constant",
         "--duration", "1", "--simulated-clock", "--quiet", "--utc-start", "2026-06-21T12:45Z",
         "--db", str(tmp_path / "hk.db"), "--state-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    warning = [x for x in out.stderr.splitlines() if "TLE's epoch is" in x]
    assert warning and "days before the clock (2026-06-21T12:45:00Z)" in warning[0]
    assert "mode OFF -> INIT" in out.stderr  # events are logged under --quiet too
    assert " tick=" not in out.stdout  # ... and the per-tick line is not


def test_a_null_figure_comes_with_its_reason_and_the_judging_window():
    """sun-pointing judges from two orbits after PS: a short run has no pointing figure,
    and the JSON says why instead of a bare null."""
    from tools.sim import closed_loop
    from tools.sim.scenario import ORBIT_S

    settle = f"{2 * ORBIT_S:.0f} s"
    result = closed_loop.run("sun-pointing", seed=0, duration=300.0)
    assert result["pointing_error_deg"]["sunlit"] is None
    why = result["null_reasons"]["pointing_error_deg.sunlit"]
    assert f"judging starts {settle} after entering PS" in why and "ended at 29" in why
    assert result["null_reasons"]["pointing_error_deg.photo"] == "no photo planned in this scenario"
    assert result["null_reasons"]["detumble_time_s"] == "never in DT"
    assert f"{settle} after each entry into PS" in result["judging"]["pointing_error_deg.sunlit"]
    for key in result["null_reasons"]:  # every reason is for a figure that is null
        top, _, light = key.partition(".")
        value = result[top][light] if light else result[top]
        assert value is None, key


def test_plot_titles_say_not_reached_instead_of_none():
    from tools.sim.plot import _seconds

    assert _seconds(None) == "not reached" and _seconds(1234.4) == "1234 s"


def test_ts5_says_why_a_figure_is_null():
    from tools.sim import ts5

    result = ts5.ts5_3c(seed=0, duration=700.0)  # no eclipse yet, shorter than an orbit
    assert result["attitude_error_deg"]["eclipse"] is None
    assert result["null_reasons"]["attitude_error_deg.eclipse"] == (
        "no sample in eclipse in the window (600–700 s)"
    )
    assert result["null_reasons"]["after_first_orbit"] == "the run ends before 5940 s"
    assert "attitude_error_deg.sunlit" not in result["null_reasons"]


def test_blacklist_takes_the_sensor_numbers_housekeeping_uses(tmp_path, capsys, monkeypatch):
    """sun1 … sun6 in housekeeping and events: `blacklist sun 6` is sun6 (index 5 in the
    request), `blacklist sun 0` and `sun 7` are refused before anything is sent."""
    import flightsw.dhcs
    from tools.cli import main

    sent = []
    monkeypatch.setattr(flightsw.dhcs, "send", lambda path, body: sent.append(body) or {"ok": 1})
    socket = str(tmp_path / "none.sock")
    assert main(["cmd", "--socket", socket, "blacklist", "sun", "6"]) == 0
    assert sent == [{"cmd": "blacklist", "kind": "sun", "index": 5, "off": False}]
    for bad in ("0", "7"):
        assert main(["cmd", "--socket", socket, "blacklist", "sun", bad]) == 2
        assert "numbered 1-6" in capsys.readouterr().err
    assert main(["cmd", "--socket", socket, "blacklist", "mag", "4"]) == 2
    assert len(sent) == 1


def test_a_missing_config_file_is_created_with_the_defaults(tmp_path):
    from flightsw.config import AdcsConfig, ConfigFile

    path = tmp_path / "etc" / "adcs.toml"
    path.parent.mkdir()
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "run", "--bus", "sim://?scene=constant",
         "--config", str(path), "--duration", "1", "--simulated-clock", "--quiet",
         "--state-dir", str(tmp_path / "state")],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    assert path.exists(), out.stderr
    assert ConfigFile(path).load() == AdcsConfig()
    assert f"{path} created with the defaults" in out.stderr


def test_adcs_hk_says_when_it_stopped_at_its_limit(tmp_path):
    db = tmp_path / "hk.db"
    subprocess.run(
        [sys.executable, "-m", "tools.cli", "run", "--bus", "sim://?scene=constant",
         "--db", str(db), "--duration", "5", "--simulated-clock", "--quiet",
         "--state-dir", str(tmp_path / "state")],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    some = subprocess.run(
        [sys.executable, "-m", "tools.cli", "hk", "--db", str(db), "--limit", "3"],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    assert len(some.stdout.splitlines()) == 3
    assert "stopped at --limit 3 records" in some.stderr
    every = subprocess.run(
        [sys.executable, "-m", "tools.cli", "hk", "--db", str(db)],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    assert len(every.stdout.splitlines()) == 5 and "stopped" not in every.stderr
    assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ tick=0 ", every.stdout)  # UTC, ISO 8601


def test_hk_json_and_plot_are_in_engineering_units(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    from flightsw.hkstore import HousekeepingReader
    from tools.hkplot import plot_housekeeping

    db = tmp_path / "hk.db"
    subprocess.run(
        [sys.executable, "-m", "tools.cli", "run", "--bus", "sim://", "--db", str(db),
         "--duration", "20", "--simulated-clock", "--quiet", "--state-dir", str(tmp_path)],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "hk", "--db", str(db), "--json"],
        capture_output=True, text=True, timeout=60, check=True,
    )  # fmt: skip
    import json

    last = json.loads(out.stdout.splitlines()[-1])
    eng = last["engineering"]
    assert set(eng) == {"field_body_ut", "sun_current_ma", "coil_current_ma", "temperature_c"}
    assert 10 < float(np.linalg.norm(eng["field_body_ut"])) < 70  # µT, an Earth's field
    assert all(0 <= x < 2.0 for x in eng["sun_current_ma"])  # 0-1.7 mA amplifier range
    assert all(-40 < x < 80 for x in eng["temperature_c"])
    assert last["utc"].endswith("Z") and last["samples"]  # raw beside engineering

    figures = []
    monkeypatch.setattr(plt, "close", lambda fig=None: figures.append(fig))
    rows = HousekeepingReader(str(db)).query()
    plot_housekeeping(rows, str(tmp_path / "hk.png"), str(db))
    (fig,) = figures
    assert str(db) in fig._suptitle.get_text() and "UTC" in fig._suptitle.get_text()
    for ax in fig.axes:
        label = ax.get_ylabel()
        assert "[" in label or label in ("mode", "flags"), label  # a unit on every axis
        for line in ax.get_lines():
            assert not line.get_label().startswith("_"), label  # every line in a legend


def test_adcs_sim_says_how_far_it_is_and_the_time_left_when_stderr_is_a_pipe():
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "sim", "ts5.3c", "--duration", "300",
         "--progress-every", "0.01"],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    lines = [x for x in out.stderr.splitlines() if x.startswith("ts5.3c ")]
    assert len(lines) >= 2, out.stderr
    assert any(re.search(r"ts5.3c +\d+\.\d% ~\d+ s left", x) for x in lines)
    assert lines[-1].startswith("ts5.3c 100.0%")
    quiet = subprocess.run(
        [sys.executable, "-m", "tools.cli", "sim", "ts5.3c", "--duration", "30",
         "--progress-every", "0"],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    assert not [x for x in quiet.stderr.splitlines() if x.startswith("ts5.3c ")]


def test_events_reach_the_log_with_their_cause_under_quiet(tmp_path):
    """Mode changes with their cause, uploads accepted and refused with the reason, the
    TLE's age: on stderr (journald under systemd), with --quiet too."""
    from tools.power_cut import cmd, start_run

    proc = start_run(tmp_path)
    try:
        assert cmd(tmp_path, "config", "set", "ads.igrf_degree", "8")[0] == 0
        assert cmd(tmp_path, "config", "set", "ads.igrf_degree", "99")[0] == 1
        assert cmd(tmp_path, "mode", "DT")[0] == 0
        time.sleep(1.0)
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    assert "mode OFF -> INIT (A): power on" in err
    assert re.search(r"INFO adcs\S*: accepted config_set key='ads.igrf_degree' value='8'", err)
    assert re.search(r"WARNING adcs\S*: refused config_set key='ads.igrf_degree'.*1-13", err), err
    assert re.search(r"mode \w+ -> DT \(\w+\): ", err), err


@pytest.mark.parametrize(
    "argv, module, extra",
    [
        (["sim", "ts5.3c", "--world", "basilisk"], "Basilisk", "basilisk"),
        (["sim", "detumble"], "erfa", "sim"),
        (["campaign", "ts5.3c", "--runs", "1", "--out", "x"], "distributed", "campaign"),
    ],
)
def test_a_missing_extra_is_named_before_any_work(argv, module, extra, monkeypatch, capsys):
    import importlib.util

    import tools.sim

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == module else real(name)
    )
    monkeypatch.setitem(tools.sim.SCENARIOS, argv[1], lambda args: 1 / 0)  # must not run
    from tools.cli import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"needs the '{extra}' extra ({module} is missing)" in err
    assert f"pip install 'aau-adcs[{extra}]'" in err


def test_status_gives_engineering_units_and_utc(tmp_path):
    from tools.power_cut import cmd, start_run

    proc = start_run(tmp_path)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            rc, status = cmd(tmp_path, "status")
            if status.get("rate_deg_s") is not None:
                break
            time.sleep(0.2)
    finally:
        proc.terminate()
        proc.communicate(timeout=30)
    assert re.match(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ$", status["utc_iso"])
    assert len(status["rate_deg_s"]) == 3
    assert 10 < float(np.linalg.norm(status["field_body_ut"])) < 70  # µT
    assert all(t is None or -40 < t < 80 for t in status["temperatures_c"])


@pytest.mark.parametrize("scenario", ["ts5.3c", "detumble"])
def test_sim_plots_name_every_line_and_threshold_and_every_axis_has_a_unit(
    scenario, tmp_path, monkeypatch
):
    import matplotlib.pyplot as plt

    from tools.cli import main

    figures = []
    monkeypatch.setattr(plt, "close", lambda fig=None: figures.append(fig))
    assert main(["sim", scenario, "--duration", "700", "--plot", str(tmp_path / "p.png"),
                 "--progress-every", "0"]) == 0  # fmt: skip
    (fig,) = figures
    for ax in fig.axes:
        label = ax.get_ylabel()
        assert "[" in label or label == "OBC mode", label
        for line in ax.get_lines():
            assert not line.get_label().startswith("_"), (label, line)
    assert "None" not in fig.axes[0].get_title()


def test_every_argument_of_every_command_has_help():
    import argparse

    from tools.cli import build_parser

    bare = []

    def walk(parser, prefix):
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                for name, sub in action.choices.items():
                    walk(sub, [*prefix, name])
            elif not action.help:
                bare.append(" ".join([*prefix, *(action.option_strings or [action.dest])]))

    walk(build_parser(), ["adcs"])
    assert not bare, bare


def test_the_status_line_gives_the_attitude_against_the_modes_reference():
    from flightsw.telemetry import error_roll_pitch_yaw_deg

    pitch = from_axis_angle(np.array([0.0, 1.0, 0.0]), math.radians(7.0))
    assert np.allclose(error_roll_pitch_yaw_deg(pitch), [0.0, 7.0, 0.0], atol=1e-9)
    assert np.allclose(error_roll_pitch_yaw_deg(np.array([0, 0, 0, 1.0])), 0.0)
