"""TS1.2–TS1.5 and TS2.1 through ``adcs cmd`` against a running ``adcs run`` (subprocess),
and the power cut: SIGKILL at random moments during uploads and housekeeping writes."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import time

import pytest

from flightsw import config as cfgmod
from tools.power_cut import cmd, power_cuts, start_run


def stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)


@pytest.fixture
def running(tmp_path):
    proc = start_run(tmp_path)
    try:
        yield tmp_path
    finally:
        if proc.poll() is None:
            stop(proc)


def wait_for(check, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = check()
        if value:
            return value
        time.sleep(0.2)
    raise AssertionError("condition not reached")


def test_ts1_2_housekeeping_is_stored_and_served(running):
    rc, reply = wait_for(
        lambda: (lambda r: r if r[1].get("record") else None)(cmd(running, "hk", "latest"))
    )
    record = reply["record"]
    assert rc == 0 and reply["ok"]
    assert len(bytes.fromhex(record["raw"])) == 31 and record["mode"] in ("INIT", "FS")
    t1 = record["t"]
    rc, reply = cmd(running, "hk", "range", str(t1 - 10), str(t1))
    assert rc == 0 and reply["records"][-1]["t"] == t1


def test_ts1_5_mode_changes_are_honoured(running):
    wait_for(lambda: cmd(running, "status")[1]["mode"] == "FS")
    rc, reply = cmd(running, "mode", "DT")
    assert rc == 0 and reply["ok"]
    status = wait_for(
        lambda: (lambda s: s if s["pic_mode"] == "DT" else None)(cmd(running, "status")[1])
    )
    assert status["mode"] == "DT"
    assert status["transitions"][-1][3] == "E"


def test_ts1_4_with_all_sun_sensors_blacklisted_the_attitude_comes_from_the_panels(running):
    import math

    import numpy as np

    from fakes.frontends import constant_environment
    from flightsw.ads.models.orbit import tle_epoch_unix
    from flightsw.ads.models.sun import sun_distance_au
    from flightsw.ads.processing import PANEL_FACES, full_sun_current_a
    from hal.icd.board import SUN_SENSOR_NORMALS_SCB

    wait_for(lambda: cmd(running, "status")[1]["q"] is not None)
    # What clean solar panels read in the sim's scene (the +X camera face has none), at
    # the Sun's distance on the date the sim starts (the orbit's epoch).
    env = constant_environment()
    cos = np.clip(SUN_SENSOR_NORMALS_SCB @ env.sun_body, 0, None)
    full = full_sun_current_a(sun_distance_au(tle_epoch_unix(cfgmod.DEFAULT_TLE[0])))
    panels = [f"{full * cos[face]:.6e}" for face in PANEL_FACES]
    assert cmd(running, "panels", *panels)[0] == 0
    for number in range(1, 7):  # sun1 … sun6, as housekeeping names them
        assert cmd(running, "blacklist", "sun", str(number))[0] == 0
    status = wait_for(
        lambda: (lambda s: s if len(s["notes"]) == 5 else None)(cmd(running, "status")[1])
    )
    assert "solar panel 1 replaces sun sensor 2" in status["notes"]
    assert status["sun_valid"] and status["q"] is not None  # an attitude from the panels
    error = math.degrees(math.acos(min(1.0, float(np.dot(status["sun_body"], env.sun_body)))))
    assert error < 1.0  # the +X component rebuilt from the full-sun magnitude


def test_ts2_1_uploads_are_persisted_in_effect_after_restart_and_invalid_ones_rejected(tmp_path):
    proc = start_run(tmp_path)
    try:
        assert cmd(tmp_path, "config", "set", "ads.igrf_degree", "6")[0] == 0
        assert (
            cmd(tmp_path, "config", "set", "ads.sun_calibration", "[1.1, 1, 1, 1, 1, 0.9]")[0] == 0
        )
        assert cmd(tmp_path, "config", "set", "ads.albedo_correction", "report")[0] == 0
        assert cmd(tmp_path, "config", "set", "ads.sunlight_threshold_a", "2e-4")[0] == 0
        rc, reply = cmd(tmp_path, "config", "set", "ads.igrf_degree", "99")
        assert rc == 1 and not reply["ok"] and "ads.igrf_degree" in reply["error"]
        rc, reply = cmd(tmp_path, "config", "set", "ads.blacklist.mag", "[5]")
        assert rc == 1 and "blacklist" in reply["error"]
        tle = tmp_path / "new.tle"
        line1, line2 = cfgmod.DEFAULT_TLE
        tle.write_text(f"AAUSAT\n{line1}\n{line2}\n")
        assert cmd(tmp_path, "tle", "upload", str(tle))[0] == 0
        tle.write_text(f"{line1[:-1]}0\n{line2}\n")  # a bad checksum
        rc, reply = cmd(tmp_path, "tle", "upload", str(tle))
        assert rc == 1 and "checksum" in reply["error"]
    finally:
        stop(proc)
    proc = start_run(tmp_path)
    try:
        rc, reply = cmd(tmp_path, "config", "get", "ads")
        assert reply["value"]["igrf_degree"] == 6
        assert reply["value"]["sun_calibration"] == [1.1, 1, 1, 1, 1, 0.9]
        assert reply["value"]["albedo_correction"] == "report"
    finally:
        stop(proc)


def test_flight_plan_add_list_delete_and_what_is_refused(running):
    now = wait_for(lambda: cmd(running, "hk", "latest")[1].get("record"))["t"]
    start, end = now + 600, now + 900
    rc, reply = cmd(running, "plan", "add", str(start), str(end), "57.05", "9.92")
    assert rc == 0, reply
    entry = reply["id"]
    rc, reply = cmd(running, "plan", "list")
    assert reply["plan"] == [{"id": entry, "start": start, "end": end, "lat": 57.05, "lon": 9.92}]
    for args, why in (
        ((end, start), "before it starts"),
        ((now - 100, now + 100), "in the past"),
        ((start + 60, end + 60), f"overlaps entry {entry}"),
        ((start + 1e4, start + 1e4 + 7200), "lasts 7200 s"),
        ((start + 1e4, float("inf")), "must be a number"),
    ):
        rc, reply = cmd(running, "plan", "add", *map(str, args), "57.05", "9.92")
        assert rc == 1 and why in reply["error"], (args, reply)
    assert cmd(running, "plan", "delete", str(entry))[0] == 0
    assert cmd(running, "plan", "list")[1]["plan"] == []
    rc, reply = cmd(running, "plan", "delete", str(entry))
    assert rc == 1 and f"no plan entry {entry}" in reply["error"]


def test_malformed_requests_get_errors_and_the_server_keeps_serving(running):
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.connect(str(running / "adcs.sock"))
        f = s.makefile("rwb")
        for junk in (
            b"not json\n",
            b"[1, 2]\n",
            b'{"no": "cmd"}\n',
            b'{"cmd": "launch"}\n',
            b'{"cmd": "mode", "mode": "WARP"}\n',
            b'{"cmd": "panels", "values": [1]}\n',
            b"\xff\xfe\n",
        ):
            f.write(junk)
            f.flush()
            reply = json.loads(f.readline())
            assert reply["ok"] is False and reply["error"]
    assert cmd(running, "status")[1]["ok"]


# --- power cut --------------------------------------------------------------------------------


def test_power_cut_20_sigkills_lose_nothing_acknowledged(tmp_path):
    result = power_cuts(tmp_path, 20)
    print(f"\npower cuts: {result}")
    assert result["failures"] == {}, result["examples"]
    assert result["acknowledged_rows"] > 0


@pytest.mark.slow
def test_power_cut_200_sigkills_lose_nothing_acknowledged(tmp_path):
    result = power_cuts(tmp_path, 200)
    print(f"\npower cuts: {result}")
    assert result["failures"] == {}, result["examples"]
