"""Power cuts: ``adcs run`` killed (SIGKILL) at random moments while ground uploads
configuration and reads housekeeping; after every cut the database must pass its
integrity check, the configuration file must be the old or the new one whole, no
acknowledged upload may be lost, and every housekeeping row ever served must still be
there with the content it was served with (rows are never overwritten: each start is a
new boot).

    python -m tools.power_cut --cuts 1000 --workers 2 [--seed 11]

Each worker runs its own ``adcs run`` in its own directory (the figure is the sum).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from flightsw import config as cfgmod
from flightsw.hkstore import HousekeepingReader, integrity_ok
from tools.cli import emit_json

# The constant scene is on no orbit: its Sun and field do not match the on-board models,
# and the plausibility checks would (rightly) keep its vectors out; it has no Earth, so
# there is no albedo for the model correction to remove.
CONSTANT_SCENE_CONFIG = '[ads]\nplausibility = false\nalbedo_correction = "off"\n'


def start_run(tmp: Path, speed: float = 4.0) -> subprocess.Popen:
    """``adcs run`` on the constant scene, its files in ``tmp``; returns once it serves."""
    sock = tmp / "adcs.sock"
    config = tmp / "adcs.toml"
    if not config.exists():
        config.write_text(CONSTANT_SCENE_CONFIG)
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tools.cli",
            "run",
            "--bus",
            "sim://?scene=constant",  # the fixed scene the panel readings are taken from
            "--speed",
            str(speed),
            "--socket",
            str(sock),
            "--db",
            str(tmp / "hk.db"),
            "--config",
            str(tmp / "adcs.toml"),
            "--state-dir",
            str(tmp / "state"),
            "--quiet",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 30
    while not sock.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            raise RuntimeError(f"adcs run did not start: {proc.stderr.read()}")
        time.sleep(0.05)
    return proc


def cmd(tmp: Path, *args: str) -> tuple[int, dict]:
    result = subprocess.run(
        [sys.executable, "-m", "tools.cli", "cmd", "--socket", str(tmp / "adcs.sock"), *args],
        capture_output=True,
        text=True,
        timeout=60,
    )
    return result.returncode, json.loads(result.stdout.strip().splitlines()[-1])


def power_cuts(tmp_path: Path, cuts: int, seed: int = 11) -> dict:
    rng = random.Random(seed)
    acknowledged_rows: dict[int, dict] = {}  # id -> the record as it was served
    last_ack_degree = None
    failures: Counter[str] = Counter()
    examples: list[str] = []

    def check(ok: bool, kind: str, message: str) -> None:
        if not ok:
            failures[kind] += 1
            if len(examples) < 5:
                examples.append(message)

    for i in range(cuts):
        proc = start_run(tmp_path, speed=20.0)
        try:
            for _ in range(rng.randrange(1, 4)):
                degree = rng.randrange(2, 14)
                rc, _ = cmd(tmp_path, "config", "set", "ads.igrf_degree", str(degree))
                if rc == 0:
                    last_ack_degree = degree
                rc, reply = cmd(tmp_path, "hk", "latest")
                if rc == 0 and reply.get("record"):
                    acknowledged_rows[reply["record"]["id"]] = reply["record"]
            # and a write in flight when the power goes
            in_flight = rng.randrange(2, 14)
            pending = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "tools.cli",
                    "cmd",
                    "--socket",
                    str(tmp_path / "adcs.sock"),
                    "config",
                    "set",
                    "ads.igrf_degree",
                    str(in_flight),
                ],
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
            )
            time.sleep(rng.uniform(0.0, 0.3))
        finally:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
            out, _ = pending.communicate(timeout=30)
        acked = False
        if out.strip():
            acked = bool(json.loads(out.strip().splitlines()[-1]).get("ok"))
        check(integrity_ok(tmp_path / "hk.db"), "integrity", f"cut {i}: database damaged")
        stored = cfgmod.ConfigFile(tmp_path / "adcs.toml").load()  # parses: old or new, whole
        degree = stored.ads.igrf_degree
        if acked:
            check(degree == in_flight, "upload_lost", f"cut {i}: acknowledged upload lost")
        else:  # the old one, or the new one if it reached the disk before the cut
            allowed = {in_flight} | ({last_ack_degree} if last_ack_degree else {13})
            check(degree in allowed, "config_mixed", f"cut {i}: config {degree} not in {allowed}")
        last_ack_degree = degree
        # Every served row is still there, by its id, with the content it was served with.
        stored_rows = HousekeepingReader(tmp_path / "hk.db").records(list(acknowledged_rows))
        lost = [k for k in acknowledged_rows if k not in stored_rows]
        check(not lost, "rows_lost", f"cut {i}: acknowledged rows lost: {lost[:3]}")
        altered = [
            k
            for k, r in acknowledged_rows.items()
            if k in stored_rows and stored_rows[k].to_json() != r
        ]
        check(not altered, "rows_altered", f"cut {i}: acknowledged rows altered: {altered[:3]}")
    boots = len(HousekeepingReader(tmp_path / "hk.db").boots())
    return {
        "cuts": cuts,
        "acknowledged_rows": len(acknowledged_rows),
        "boots": boots,
        "failures": dict(failures),
        "examples": examples,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cuts", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=11)
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    shares = [
        args.cuts // args.workers + (i < args.cuts % args.workers) for i in range(args.workers)
    ]
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(args.workers) as pool:
        dirs = [Path(tmp) / f"w{i}" for i in range(args.workers)]
        for d in dirs:
            d.mkdir()
        results = list(
            pool.map(lambda i: power_cuts(dirs[i], shares[i], args.seed + i), range(args.workers))
        )
    out = {
        "cuts": sum(r["cuts"] for r in results),
        "acknowledged_rows_checked": sum(r["acknowledged_rows"] for r in results),
        "boots_stored": sum(r["boots"] for r in results),
        "checked": "every served row by id and content; configuration old or new, whole",
        "wall_s": time.perf_counter() - started,
    }
    total: Counter[str] = Counter()
    for r in results:
        total.update(r["failures"])
    for kind in ("integrity", "upload_lost", "config_mixed", "rows_lost", "rows_altered"):
        out[kind] = total[kind]  # cuts after which the check failed
    out["examples"] = [e for r in results for e in r["examples"]][:5]
    emit_json(out, args.json)
    return 1 if total else 0


if __name__ == "__main__":
    sys.exit(main())
