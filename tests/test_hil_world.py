"""Hardware in the loop that means something: the OBC (``adcs run``) on one side of a
serial bridge over a real pty pair, the emulated board inside the truth world on the other
(``adcs pic-emulator --world``), each its own process on its own clock. The OBC's attitude,
from its stored housekeeping, against the truth the board's side logged."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np

from flightsw.hkstore import HousekeepingReader
from tools.pty_pair import PtyPair

# 100 ms of wall time a tick for each side (at 20x, 50 ms: overruns and bus failures
# when the shared machine was slow)
SPEED = 10.0
SIMULATED_S = 200


def test_an_obc_across_the_serial_bridge_sees_an_orbit_and_its_attitude(tmp_path):
    pair = PtyPair()
    pair.start()
    obc_port, board_port = pair.paths
    truth_log = tmp_path / "truth.jsonl"
    board = subprocess.Popen(
        [sys.executable, "-m", "tools.cli", "pic-emulator", "--serial", board_port, "--world",
         "--speed", str(SPEED), "--truth-log", str(truth_log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        banner = board.stdout.readline()
        assert "the truth world (own) from 2003-06-21T12:45:00Z" in banner, banner
        assert "serving the emulated PIC" in board.stdout.readline()
        obc = subprocess.run(
            [sys.executable, "-m", "tools.cli", "run", "--bus", f"serial://{obc_port}",
             "--utc-start", "2003-06-21T12:45:00Z", "--speed", str(SPEED),
             "--duration", str(SIMULATED_S), "--quiet", "--db", str(tmp_path / "hk.db"),
             "--state-dir", str(tmp_path / "state")],
            capture_output=True, text=True, timeout=SIMULATED_S / SPEED * 6 + 60,
        )  # fmt: skip
    finally:
        board.terminate()
        board.wait(timeout=10)
        pair.close()
    assert obc.returncode == 0, obc.stderr
    assert "0 failures" in obc.stdout.splitlines()[-1]
    truth = [json.loads(line) for line in truth_log.read_text().splitlines()]
    t_truth = np.array([x["utc"] for x in truth])
    q_truth = np.array([x["q"] for x in truth])
    errors = []
    for r in HousekeepingReader(str(tmp_path / "hk.db")).query(limit=10_000):
        if r.q is None or r.t - 1056199500.0 < 60:
            continue
        i = int(np.argmin(np.abs(t_truth - r.t)))
        assert abs(t_truth[i] - r.t) < 1.0  # the two sides' clocks agree
        errors.append(math.degrees(2 * math.acos(min(1.0, abs(float(np.dot(r.q, q_truth[i])))))))
    assert len(errors) > 0.5 * (SIMULATED_S - 60)  # ticks may be missed on a busy machine
    assert np.percentile(errors, 95) < 5.0, f"p95 {np.percentile(errors, 95):.1f}°"
