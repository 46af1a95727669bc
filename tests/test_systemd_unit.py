"""The shipped systemd unit: sandboxed, never ending in "failed", and consistent with what
``adcs run`` writes (the machine here runs no systemd, so its directives are checked; with
``systemd-analyze`` present its exposure score is measured too)."""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
from collections import defaultdict
from pathlib import Path

import pytest

from flightsw.dhcs import MAX_CLIENTS
from tools.cli import build_parser

UNIT = Path(__file__).parent.parent / "config" / "adcs.service"


def directives() -> dict[str, list[str]]:
    out: dict[str, list[str]] = defaultdict(list)
    for line in UNIT.read_text().splitlines():
        line = line.strip()
        if line and not line.startswith(("#", "[")):
            key, _, value = line.partition("=")
            out[key].append(value)
    return out


def one(key: str) -> str:
    values = directives()[key]
    assert len(values) == 1, f"{key}: {values}"
    return values[0]


def run_args():
    return build_parser().parse_args(shlex.split(one("ExecStart"))[1:])


def test_the_unit_runs_as_its_own_user_without_privileges():
    assert one("User") == "adcs" and one("Group") == "adcs"
    assert one("SupplementaryGroups") == "i2c"
    assert one("NoNewPrivileges") == "yes"
    assert one("CapabilityBoundingSet") == "" and one("AmbientCapabilities") == ""
    assert one("ProtectSystem") == "strict" and one("PrivateTmp") == "yes"
    assert one("DevicePolicy") == "closed" and one("DeviceAllow") == "/dev/i2c-1 rw"
    assert one("RestrictAddressFamilies") == "AF_UNIX" and one("PrivateNetwork") == "yes"
    assert "@system-service" in directives()["SystemCallFilter"]


def test_every_file_adcs_run_writes_is_in_a_writable_directory_of_the_unit():
    args = run_args()
    writable = ["/run/" + one("RuntimeDirectory"), "/var/lib/" + one("StateDirectory")]
    writable += one("ReadWritePaths").split()
    for path in (args.db, args.socket, args.config, args.state_dir):
        assert any(path.startswith(d + "/") or path == d for d in writable), path
    assert args.bus == "i2c:///dev/i2c-1"
    assert one("UMask") == "0027" and one("RuntimeDirectoryMode") == "0750"


def test_a_bad_upload_or_a_crash_cannot_leave_the_unit_failed():
    assert one("Restart") == "always"
    assert one("StartLimitIntervalSec") == "0"  # no start limit to run into
    assert one("Type") == "notify" and int(one("WatchdogSec")) >= 5


def test_the_limits_leave_room_for_what_the_process_uses():
    assert int(one("TasksMax")) >= MAX_CLIENTS + 8  # clients, tick, accept, SQLite
    assert int(one("LimitNOFILE")) >= 3 * MAX_CLIENTS + 32
    assert int(re.fullmatch(r"(\d+)M", one("MemoryMax"))[1]) >= 200


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="no systemd-analyze")
def test_systemd_analyze_rates_the_unit_safe():
    out = subprocess.run(
        ["systemd-analyze", "security", "--offline=true", str(UNIT)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    match = re.search(r"Overall exposure level for \S+: ([\d.]+)", out.stdout)
    assert match, out.stdout + out.stderr
    assert float(match[1]) <= 2.5


def test_adcs_cmd_finds_the_units_socket_by_default(monkeypatch):
    """One socket path: what the unit gives `adcs run --socket` is where `adcs cmd` looks
    without being told."""
    from tools.cli import _default_socket

    monkeypatch.delenv("ADCS_SOCKET", raising=False)
    exec_start = shlex.split(directives()["ExecStart"][0])
    unit_socket = exec_start[exec_start.index("--socket") + 1]
    assert _default_socket() == unit_socket
    args = build_parser().parse_args(["cmd", "status"])
    assert args.socket == unit_socket
