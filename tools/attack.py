"""Attacks on the flight process: every way a hostile client, a bad upload or an ordinary
fault used to lose data, brick ``adcs run`` or stop its tick, replayed against a real
``adcs run`` subprocess (real socket, SQLite file, pty, tmpfs), with a table of what was
expected and what was observed.

    python -m tools.attack [--restarts 200] [--only NAME ...] [--json PATH]

Exit status 1 when any attack was not held. Attacks that need what the machine may not
allow (mounting a tmpfs, changing uid) say ``skipped`` and why.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import resource
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

from flightsw import config as cfgmod
from flightsw.ads.models.orbit import tle_checksum, tle_epoch_unix
from flightsw.dhcs import ClientError, send
from flightsw.hkstore import HkRecord, HousekeepingReader, HousekeepingStore
from tools.power_cut import CONSTANT_SCENE_CONFIG

EPOCH = tle_epoch_unix(cfgmod.DEFAULT_TLE[0])


# --- TLEs that pass the format checks and that SGP4 cannot fly --------------------------------


def _checksum(line: str) -> str:
    """``line`` with its column 69 made right for columns 1-68."""
    return line[:68] + str(tle_checksum(line))


def tle_edit(line: str, first_column: int, text: str) -> str:
    """``line`` with ``text`` from the 1-based ``first_column`` on, checksum redone."""
    i = first_column - 1
    return _checksum(line[:i] + text + line[i + len(text) :])


def tle_with(days_before: float = 0.0) -> tuple[str, str]:
    """The default orbit with its epoch ``days_before`` the default epoch."""
    from fakes.world.orbit import make_tle

    return make_tle(EPOCH - days_before * 86400.0)


_L1, _L2 = cfgmod.DEFAULT_TLE
BAD_UPLOADS: dict[str, tuple[dict, str]] = {
    # (request, what the refusal must say)
    "TLE eccentricity 0.9 (field 9000000)": (
        {"cmd": "tle_upload", "line1": _L1, "line2": tle_edit(_L2, 27, "9000000")},
        "cannot run with it",
    ),
    "TLE mean motion 19.9 rev/day": (
        {"cmd": "tle_upload", "line1": _L1, "line2": tle_edit(_L2, 53, "19.90000000")},
        "cannot run with it",
    ),
    "TLE epoch 1960": (
        {"cmd": "tle_upload", "line1": tle_edit(_L1, 19, "60172.53125000"), "line2": _L2},
        "days old",
    ),
    "TLE 23 years old": (
        {"cmd": "tle_upload", "line1": tle_edit(_L1, 19, "80172.53125000"), "line2": _L2},
        "days old",
    ),
    "ads.igrf_degree 5.0": (
        {"cmd": "config_set", "key": "ads.igrf_degree", "value": "5.0"},
        "expected an integer",
    ),
    "housekeeping.retention_days true": (
        {"cmd": "config_set", "key": "housekeeping.retention_days", "value": "true"},
        "housekeeping.retention_days",
    ),
    "ads.sun_calibration of booleans": (
        {"cmd": "config_set", "key": "ads.sun_calibration", "value": "[true, 1, 1, 1, 1, 1]"},
        "ads.sun_calibration",
    ),
    "a value nested 600 deep": (
        {"cmd": "config_set", "key": "ads.igrf_degree", "value": "[" * 600 + "]" * 600},
        "nested deeper",
    ),
}


# --- one adcs run ------------------------------------------------------------------------------


@dataclass
class Outcome:
    attack: str
    expected: str
    observed: str
    held: bool


class Flight:
    """``adcs run`` in ``root`` (socket, database, configuration, state directory)."""

    def __init__(
        self,
        root: Path,
        bus: str = "sim://?scene=constant",
        speed: float = 1.0,
        db: Path | None = None,
        nofile: int | None = None,
        extra: tuple[str, ...] = (),
        config_option: bool = True,
    ) -> None:
        self.root = root
        root.mkdir(parents=True, exist_ok=True)
        self.sock = root / "adcs.sock"
        self.db = db or root / "hk.db"
        # without --config the configuration lives in the state directory
        self.config = root / "adcs.toml" if config_option else root / "state" / "adcs.toml"
        if not self.config.exists():
            self.config.parent.mkdir(exist_ok=True)
            self.config.write_text(CONSTANT_SCENE_CONFIG)
        self.args = [
            sys.executable,
            "-m",
            "tools.cli",
            "run",
            "--bus",
            bus,
            "--speed",
            str(speed),
            "--socket",
            str(self.sock),
            "--db",
            str(self.db),
            *(["--config", str(self.config)] if config_option else []),
            "--state-dir",
            str(root / "state"),
            "--quiet",
            *extra,
        ]
        self.nofile = nofile
        self.proc: subprocess.Popen | None = None
        self.log = root / "stderr.log"

    def start(self, timeout: float = 30.0) -> Flight:
        limit = self.nofile

        def limits() -> None:
            if limit is not None:
                resource.setrlimit(resource.RLIMIT_NOFILE, (limit, limit))

        with open(self.log, "a") as stderr:  # the child keeps its own copy
            self.proc = subprocess.Popen(
                self.args, stdout=subprocess.DEVNULL, stderr=stderr, preexec_fn=limits
            )
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"adcs run exited {self.proc.returncode}: {self.stderr()}")
            with contextlib.suppress(ClientError):
                if send(str(self.sock), {"cmd": "status"}, timeout=2)["ok"]:
                    return self
            time.sleep(0.05)
        raise RuntimeError(f"adcs run did not answer in {timeout} s: {self.stderr()}")

    def cmd(self, body: dict, timeout: float = 30.0) -> dict:
        return send(str(self.sock), body, timeout=timeout)

    def status(self) -> dict:
        return self.cmd({"cmd": "status"})

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, sig: int = signal.SIGTERM) -> int:
        assert self.proc is not None
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.proc.wait(timeout=30)

    def memory_kb(self) -> tuple[int, int]:
        """(VmRSS, VmHWM) of the process, kB."""
        assert self.proc is not None
        rss = hwm = 0
        with open(f"/proc/{self.proc.pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    rss = int(line.split()[1])
                elif line.startswith("VmHWM:"):
                    hwm = int(line.split()[1])
        return rss, hwm

    def stderr(self) -> str:
        return self.log.read_text() if self.log.exists() else ""

    def wait_ticks(self, n: int, timeout: float = 60.0) -> dict:
        first = self.status()["tick"] or 0
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            s = self.status()
            if (s["tick"] or 0) >= first + n:
                return s
            time.sleep(0.1)
        raise RuntimeError(f"no {n} ticks in {timeout} s")


@contextlib.contextmanager
def flying(root: Path, **kwargs) -> Iterator[Flight]:
    flight = Flight(root, **kwargs).start()
    try:
        yield flight
    finally:
        if flight.alive():
            flight.stop()


def _cli(sock: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tools.cli", "cmd", "--socket", str(sock), *args],
        capture_output=True,
        text=True,
        timeout=60,
    )


# --- the attacks -------------------------------------------------------------------------------


def restarts(work: Path, count: int) -> list[Outcome]:
    """Acknowledged rows, plan entries, modes and configuration across ``count`` restarts
    (SIGKILL and SIGTERM alternating), each checked by content after the next start."""
    rng = random.Random(21)
    root = work / "restarts"
    rows: dict[int, dict] = {}
    lost = {"rows": 0, "plan": 0, "config": 0, "mode": 0, "deleted back": 0}
    expect: dict | None = None
    for i in range(count):
        flight = Flight(root, speed=20.0).start()
        try:
            s = flight.status()
            if expect is not None:
                # the commanded mode comes back once the PIC is out of INIT (a few ticks)
                s = wait_status(flight, lambda s: (s["tick"] or 0) >= 4, 30) or s
                got = flight.cmd({"cmd": "config_get", "key": "ads.igrf_degree"})["value"]
                lost["config"] += got != expect["degree"]
                plan = flight.cmd({"cmd": "plan_list"})["plan"]
                lost["plan"] += expect["entry"] not in plan
                lost["deleted back"] += any(e["id"] == expect["deleted"] for e in plan)
                lost["mode"] += s["mode"] != expect["mode"]
                for e in plan:  # keep the plan short: ground tidies up
                    if e["id"] != expect["entry"]["id"]:
                        flight.cmd({"cmd": "plan_delete", "id": e["id"]})
            degree = rng.randrange(2, 14)
            assert flight.cmd(
                {"cmd": "config_set", "key": "ads.igrf_degree", "value": str(degree)}
            )["ok"]
            mode = rng.choice(["FS", "DT", "PS"])
            assert flight.cmd({"cmd": "mode", "mode": mode})["ok"]
            start = EPOCH + 3600 + 1000 * i
            reply = flight.cmd(
                {"cmd": "plan_add", "start": start, "end": start + 300, "lat": 57.0, "lon": 9.9}
            )
            assert reply["ok"], reply
            entry = {"id": reply["id"], "start": start, "end": start + 300, "lat": 57.0, "lon": 9.9}
            deleted = None
            if expect is not None:
                deleted = expect["entry"]["id"]
                assert flight.cmd({"cmd": "plan_delete", "id": deleted})["ok"]
            for _ in range(rng.randrange(1, 4)):
                record = flight.cmd({"cmd": "hk_latest"})["record"]
                if record:
                    rows[record["id"]] = record
                time.sleep(rng.uniform(0.0, 0.1))
            expect = {"degree": degree, "mode": mode, "entry": entry, "deleted": deleted}
        finally:
            flight.stop(signal.SIGKILL if i % 2 else signal.SIGTERM)
    stored = HousekeepingReader(root / "hk.db").records(list(rows))
    lost["rows"] = sum(1 for i, r in rows.items() if i not in stored or stored[i].to_json() != r)
    boots = len(HousekeepingReader(root / "hk.db").boots())
    return [
        Outcome(
            f"{count} restarts (SIGKILL/SIGTERM), everything acknowledged checked by content",
            "0 rows, plan entries, deletions, modes or settings lost",
            f"{len(rows)} rows checked, {boots} boots stored; lost: "
            + ", ".join(f"{k} {v}" for k, v in lost.items()),
            not any(lost.values()) and boots == count,
        )
    ]


def concurrent_writers(work: Path) -> list[Outcome]:
    """300 concurrent config set, 1000 plan add, and 150,000-row queries, at 1 Hz."""
    db = work / "busy" / "hk.db"
    db.parent.mkdir(parents=True)
    prefill(db, 150_000)
    out = []
    with flying(work / "busy", db=db) as flight:
        flight.wait_ticks(2)
        before = flight.status()["ticks"]["missed_deadlines"]
        replies: list[dict] = []

        def writer(k: int) -> None:
            body = {"cmd": "config_set", "key": "ads.igrf_degree", "value": str(2 + k % 12)}
            try:
                replies.append(flight.cmd(body, timeout=120))
            except ClientError as exc:
                replies.append({"ok": False, "error": str(exc)})

        burst_t0 = flight.status()["utc"]
        started = time.monotonic()
        threads = [threading.Thread(target=writer, args=(k,)) for k in range(300)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        writers_s = time.monotonic() - started
        s, missed = missed_since(flight, before)
        acked = sum(r["ok"] for r in replies)
        during = flight.cmd({"cmd": "hk_range", "t0": burst_t0, "t1": s["utc"]})["records"]
        late_ms = 1000 * max(r["lateness"] for r in during)
        out.append(
            Outcome(
                "300 concurrent config set at 1 Hz",
                "all acknowledged, 0 ticks missed",
                f"{acked}/300 acknowledged in {writers_s:.1f} s, {missed} missed, "
                f"latest tick start {late_ms:.0f} ms after its deadline",
                acked == 300 and missed == 0,
            )
        )
        before = s["ticks"]["missed_deadlines"]
        t0 = EPOCH + 10**5
        ok = 0
        for k in range(1000):
            body = {"cmd": "plan_add", "start": t0 + 10 * k, "end": t0 + 10 * k + 5}
            ok += flight.cmd({**body, "lat": 0.0, "lon": 0.0})["ok"]
        s, missed = missed_since(flight, before)
        out.append(
            Outcome(
                "1000 plan add at 1 Hz",
                "100 taken (the plan's size), the rest refused, 0 missed",
                f"{ok} taken, {1000 - ok} refused, {missed} missed",
                ok == 100 and missed == 0,
            )
        )
        before = s["ticks"]["missed_deadlines"]
        started = time.monotonic()
        reply = flight.cmd({"cmd": "hk_range", "t0": 0, "t1": 1e12, "limit": 150_000})
        one_s = time.monotonic() - started
        counts: list[tuple[int, int]] = []  # (rows, pages) of each client

        def page_all() -> None:
            body = {"cmd": "hk_range", "t0": 0, "t1": 1e12, "limit": 150_000}
            rows = pages = 0
            while True:
                r = flight.cmd(body)
                rows, pages = rows + len(r["records"]), pages + 1
                if not r["truncated"]:
                    break
                body = {**body, "after_id": r["next_after_id"]}
            counts.append((rows, pages))

        readers = [threading.Thread(target=page_all) for _ in range(2)]  # two at once
        for t in readers:
            t.start()
        for t in readers:
            t.join()
        served, pages = min(counts)
        s, missed = missed_since(flight, before)
        out.append(
            Outcome(
                "hk range with limit 150000 on a 150,000-row database",
                "a capped reply that says so; every row by paging; 0 missed",
                f"{len(reply['records'])} records in {one_s:.2f} s, truncated="
                f"{reply['truncated']}; all rows paged by two clients at once: {served} rows in "
                f"{pages} pages each; {missed} missed",
                reply["truncated"] and served >= 150_000 and missed == 0,
            )
        )
    return out


def missed_since(flight: Flight, before: int) -> tuple[dict, int]:
    """The status two ticks on, and the deadlines missed since ``before`` was read."""
    s = flight.wait_ticks(2)
    return s, s["ticks"]["missed_deadlines"] - before


def prefill(db: Path, rows: int) -> None:
    store = HousekeepingStore(db, retention_days=30, commit_every=3600)
    samples = {f"s{k}": 2048 for k in range(18)}
    for tick in range(rows):
        store.append(
            HkRecord(
                EPOCH - rows + tick, tick, "PS", "PS", 0, bytes(31), samples,
                [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0], {"sun": True}, 0.0, {"transactions": tick},
            )
        )  # fmt: skip
    store.close()


def long_line(work: Path) -> list[Outcome]:
    with flying(work / "line") as flight:
        rss0, _ = flight.memory_kb()
        sent = 0
        with socket.socket(socket.AF_UNIX) as s:
            s.connect(str(flight.sock))
            chunk = b"x" * (1 << 20)
            try:
                while sent < 300 << 20:
                    s.sendall(chunk)
                    sent += len(chunk)
            except OSError:
                pass
            s.settimeout(5)
            with contextlib.suppress(OSError, ValueError):
                reply = json.loads(s.makefile("rb").readline() or b"{}")
        rss, hwm = flight.memory_kb()
        alive = flight.alive() and flight.status()["ok"]
    return [
        Outcome(
            "a 300 MB request line without a newline",
            "refused after 64 KiB, RSS < 100 MB, still serving",
            f"{sent >> 20} MB accepted by the socket before it closed, reply "
            f"{reply.get('error', reply)!r}; RSS {rss0 // 1024}->{rss // 1024} MB, "
            f"peak {hwm // 1024} MB; serving: {alive}",
            alive and hwm < 100 * 1024,
        )
    ]


def descriptors(work: Path) -> list[Outcome]:
    """The running process's descriptor limit is cut (prlimit) to what it uses plus six;
    clients connect until accept() fails with EMFILE; then they let go, the limit is put
    back, and the link must answer again within 5 s."""
    with flying(work / "fds") as flight:
        pid = flight.proc.pid
        in_use = len(os.listdir(f"/proc/{pid}/fd"))
        before = resource.prlimit(pid, resource.RLIMIT_NOFILE)
        resource.prlimit(pid, resource.RLIMIT_NOFILE, (in_use + 6, before[1]))
        held = []
        for _ in range(12):  # below the server's cap of clients: the descriptors run out first
            s = socket.socket(socket.AF_UNIX)
            s.settimeout(2)
            try:
                s.connect(str(flight.sock))
            except OSError:
                s.close()
                break
            held.append(s)
        time.sleep(3)  # the accept loop meets EMFILE and retries
        for s in held:
            s.close()
        released = time.monotonic()
        resource.prlimit(pid, resource.RLIMIT_NOFILE, before)
        back = None
        while time.monotonic() - released < 30:
            try:
                if flight.cmd({"cmd": "status"}, timeout=1)["ok"]:
                    back = time.monotonic() - released
                    break
            except ClientError:
                time.sleep(0.05)
        s = flight.status()
        alive = flight.alive()
    failures = s["link"]["accept_failures"]
    return [
        Outcome(
            f"descriptor exhaustion ({in_use} in use, limit cut to {in_use + 6}, "
            f"{len(held)} clients)",
            "accept() failures survived, link back within 5 s, no tick missed",
            f"accept failures {failures}, link back after "
            f"{'never' if back is None else f'{back:.2f} s'}, missed "
            f"{s['ticks']['missed_deadlines']}, alive {alive}",
            failures > 0
            and back is not None
            and back < 5
            and alive
            and s["ticks"]["missed_deadlines"] == 0,
        )  # fmt: skip
    ]


def full_disk(work: Path) -> list[Outcome]:
    mount = work / "tmpfs"
    mount.mkdir()
    try:
        subprocess.run(
            ["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mount)],
            check=True,
            capture_output=True,
        )
    except (subprocess.CalledProcessError, FileNotFoundError) as exc:
        why = getattr(exc, "stderr", b"") or str(exc)
        return [Outcome("full disk under the database", "", f"skipped: {why!r}", True)]
    try:
        with flying(work / "disk", db=mount / "hk.db", speed=5.0) as flight:
            flight.wait_ticks(5)
            filler = mount / "filler"
            with open(filler, "wb") as f, contextlib.suppress(OSError):
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            time.sleep(4)  # 20 ticks at speed 5: the store degrades
            degraded = flight.status()
            filler.unlink()
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                s = flight.status()
                if s["storage"]["state"] == "ok" and s["storage"]["recoveries"]:
                    break
                time.sleep(0.2)
            flight.wait_ticks(3)
            ticks = flight.status()["tick"]
            flight.stop()
            stored = [r.tick for r in HousekeepingReader(mount / "hk.db").query()]
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)
    st0, st1 = degraded["storage"], s["storage"]
    gaps = [b for a, b in zip(stored, stored[1:], strict=False) if b != a + 1]
    return [
        Outcome(
            "the disk under the database fills up, then is freed",
            "degraded (reported), ticking, recovered, no record lost",
            f"while full: {st0['state']}, backlog {st0['backlog']}, error {st0['last_error']!r};"
            f" after: {st1['state']}, recoveries {st1['recoveries']}, dropped {st1['dropped']};"
            f" {len(stored)} rows for ticks 0-{stored[-1] if stored else '-'} (tick {ticks} "
            f"at the end), gaps {len(gaps)}",
            st0["state"] == "degraded"
            and st1["state"] == "ok"
            and not gaps
            and st1["dropped"] == 0,
        )  # fmt: skip
    ]


def corrupt_database(work: Path) -> list[Outcome]:
    out = []
    for damage in ("garbage header", "bad pages"):
        root = work / f"corrupt-{damage.replace(' ', '-')}"
        root.mkdir()
        prefill(root / "hk.db", 20_000)
        data = bytearray((root / "hk.db").read_bytes())
        rng = random.Random(5)
        if damage == "garbage header":
            data[:100] = rng.randbytes(100)
        else:
            for page in range(2, len(data) // 4096, 2):
                data[page * 4096 : page * 4096 + 512] = rng.randbytes(512)
        (root / "hk.db").write_bytes(bytes(data))
        with flying(root) as flight:
            s = flight.wait_ticks(3)
            rows = flight.cmd({"cmd": "hk_range", "t0": 0, "t1": 1e12})
            alive = flight.alive()
        out.append(
            Outcome(
                f"adcs run on a database with a {damage}",
                "damaged file quarantined, a new one started, ticking, queries answered",
                f"quarantined {[Path(q).name for q in s['storage']['quarantined']]}, "
                f"tick {s['tick']}, hk range ok={rows['ok']} ({len(rows.get('records', []))} rows)"
                f", alive {alive}",
                bool(s["storage"]["quarantined"]) and rows["ok"] and alive,
            )
        )
    # damaged while running: a query meets the bad pages, the tick goes on
    root = work / "corrupt-live"
    root.mkdir()
    prefill(root / "hk.db", 20_000)
    with flying(root) as flight:
        flight.wait_ticks(2)
        with open(root / "hk.db", "r+b") as f:
            rng = random.Random(6)
            for page in range(3, 20_000 * 300 // 4096 // 2, 5):
                f.seek(page * 4096)
                f.write(rng.randbytes(300))
        replies = [flight.cmd({"cmd": "hk_range", "t0": 0, "t1": 1e12, "limit": 1000})]
        replies.append(flight.cmd({"cmd": "hk_range", "t0": EPOCH - 5000, "t1": 1e12}))
        s = flight.wait_ticks(3)
        alive = flight.alive()
    out.append(
        Outcome(
            "the database damaged under a running adcs run, then queried",
            "queries answered or refused in words, ticking, alive",
            f"replies ok={[r['ok'] for r in replies]} "
            f"{[r.get('error', '')[:50] for r in replies]}; tick {s['tick']}, storage "
            f"{s['storage']['state']}, quarantined {len(s['storage']['quarantined'])}",
            alive and all(isinstance(r.get("ok"), bool) for r in replies),
        )
    )
    return out


def hostile_requests(work: Path) -> list[Outcome]:
    out = []
    with flying(work / "hostile") as flight:
        flight.wait_ticks(2)
        for name, (body, why) in BAD_UPLOADS.items():
            reply = flight.cmd(body)
            out.append(
                Outcome(
                    f"upload: {name}",
                    f"refused ({why!r}), nothing persisted",
                    f"ok={reply['ok']}: {reply.get('error', '')[:90]}",
                    not reply["ok"] and why in reply.get("error", ""),
                )
            )
        deep = b'{"cmd": "status", "x": ' + b"[" * 30000 + b"]" * 30000 + b"}\n"
        with socket.socket(socket.AF_UNIX) as s:
            s.connect(str(flight.sock))
            s.sendall(deep)
            reply = json.loads(s.makefile("rb").readline())
        out.append(
            Outcome(
                "JSON nested 30,000 deep",
                "a reply in words",
                str(reply)[:90],
                not reply["ok"] and "nested" in reply["error"],
            )
        )
        r = _cli(flight.sock, "hk", "range", str(EPOCH))
        out.append(
            Outcome(
                "adcs cmd hk range T0 without T1",
                "a usage message, no traceback",
                f"exit {r.returncode}: {r.stderr.strip()[:80]}",
                r.returncode == 2 and "Traceback" not in r.stderr,
            )
        )
        flight.cmd({"cmd": "config_set", "key": "ads.igrf_degree", "value": "9"})
        got = flight.cmd({"cmd": "config_get", "key": "ads.igrf_degree"})["value"]
        out.append(Outcome("config get right after an acknowledged set", "9", str(got), got == 9))
        now = flight.status()["utc"]
        refusals = []
        for start, end in ((now - 50, now + 50), (now + 100, float("inf")), (now + 200, now + 99)):
            refusals.append(flight.cmd(
                {"cmd": "plan_add", "start": start, "end": end, "lat": 0.0, "lon": 0.0}
            ))  # fmt: skip
        a = flight.cmd({"cmd": "plan_add", "start": now + 500, "end": now + 600, "lat": 0.0,
                        "lon": 0.0})  # fmt: skip
        overlap = flight.cmd({"cmd": "plan_add", "start": now + 550, "end": now + 650,
                              "lat": 0.0, "lon": 0.0})  # fmt: skip
        deleted = flight.cmd({"cmd": "plan_delete", "id": a["id"]})
        out.append(
            Outcome(
                "plan add in the past, infinite, reversed, overlapping; plan delete",
                "all four refused in words, delete acknowledged",
                "; ".join(r.get("error", "ok")[:40] for r in [*refusals, overlap])
                + f"; delete ok={deleted['ok']}",
                not any(r["ok"] for r in [*refusals, overlap]) and a["ok"] and deleted["ok"],
            )
        )
        alive = flight.alive()
        s = flight.status()
        out.append(
            Outcome(
                "after all of the above",
                "alive, ticking, nothing missed",
                f"alive {alive}, tick {s['tick']}, missed {s['ticks']['missed_deadlines']}, "
                f"tick exceptions {s['process']['tick_exceptions']}",
                alive and s["process"]["tick_exceptions"] == 0,
            )
        )
        log = flight.stderr()
    out.append(
        Outcome(
            "the log under --quiet",
            "mode changes, uploads accepted and refused",
            f"{log.count('mode ')} mode lines, {log.count('accepted')} accepted, "
            f"{log.count('refused')} refused",
            "mode INIT -> FS" in log and "accepted config_set" in log and "refused" in log,
        )
    )
    # the server gone: the client says so in words
    r = _cli(work / "hostile" / "adcs.sock", "status")
    out.append(
        Outcome(
            "adcs cmd when the flight process is gone",
            "a JSON error, exit 1, no traceback",
            f"exit {r.returncode}: {r.stdout.strip()[:80]}",
            r.returncode == 1 and "Traceback" not in r.stderr and '"ok": false' in r.stdout,
        )
    )
    return out


def instances_and_files(work: Path) -> list[Outcome]:
    out = []
    root = work / "files"
    root.mkdir()
    victim = root / "adcs.sock"
    victim.write_text("precious")
    flight = Flight(root)
    try:
        flight.start(timeout=10)
        started = True
    except RuntimeError:
        started = False
    out.append(
        Outcome(
            "--socket at a regular file",
            "refuses to start, the file untouched",
            f"started {started}, file {'intact' if victim.read_text() == 'precious' else 'lost'}"
            f": {flight.stderr().strip().splitlines()[-1][:70]}",
            not started and victim.read_text() == "precious",
        )
    )
    victim.unlink()
    with flying(root) as first:
        second = subprocess.run(first.args, capture_output=True, text=True, timeout=60)
        took_over = second.returncode != 2
        modes = {
            p.name: oct(p.stat().st_mode & 0o777)
            for p in (root / "hk.db", root / "adcs.sock", root / "state")
        }
        serving = first.status()["ok"]
    out.append(
        Outcome(
            "a second adcs run on the same files",
            "refused with the first's pid, the first still serving",
            f"second exited {second.returncode}: {second.stderr.strip().splitlines()[-1][:90]}; "
            f"first serving {serving}",
            not took_over and serving,
        )
    )
    out.append(
        Outcome(
            "file modes",
            "database 0640, socket 0660, state directory 0750",
            ", ".join(f"{k} {v}" for k, v in modes.items()),
            modes["hk.db"] == "0o640"
            and modes["adcs.sock"] == "0o660"
            and modes["state"] == "0o750",
        )  # fmt: skip
    )
    return out


def serial_link(work: Path) -> list[Outcome]:
    """``adcs run --bus serial://`` and ``adcs pic-emulator`` joined by two ptys and a relay
    (the cable); the cable is pulled and put back."""
    from tools.cable import Cable

    root = work / "serial"
    root.mkdir()
    cable = Cable(root / "obc-tty", root / "pic-tty")
    cable.plug()
    emulator = subprocess.Popen(
        [sys.executable, "-m", "tools.cli", "pic-emulator", "--serial", str(root / "pic-tty")],
        stdout=subprocess.DEVNULL,
        stderr=open(root / "emulator.log", "w"),  # noqa: SIM115
    )
    try:
        bus = f"serial://{root / 'obc-tty'}?timeout=0.1&retries=2"
        with flying(root, bus=bus) as flight:
            wait_status(flight, lambda s: s["pic_mode"] is not None, 30)
            cable.unplug()
            lost = wait_status(flight, lambda s: s["pic_mode"] is None, 30)
            time.sleep(2)
            both_alive = flight.alive() and emulator.poll() is None
            cable.plug()
            back = wait_status(flight, lambda s: s["pic_mode"] is not None, 30)
            alive = flight.alive() and emulator.poll() is None
    finally:
        emulator.send_signal(signal.SIGTERM)
        emulator.wait(timeout=10)
        cable.unplug()
    return [
        Outcome(
            "the serial cable pulled and plugged back (OBC and emulator processes)",
            "a bus failure on the OBC, both processes alive, recovered",
            f"OBC while pulled: {lost['failure'] if lost else 'no failure seen'}; alive while "
            f"pulled {both_alive}; back: {'yes' if back else 'no'} (pic_mode "
            f"{back['pic_mode'] if back else None}); alive {alive}",
            bool(lost) and bool(back) and both_alive and alive,
        )
    ]


def wait_status(flight: Flight, ok: Callable[[dict], bool], timeout: float) -> dict | None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        s = flight.status()
        if ok(s):
            return s
        time.sleep(0.2)
    return None


def as_user(uid: int, work: Callable[[], object]) -> object:
    """``work()`` in a forked child running as ``uid`` (the modules already loaded, so no
    file of this installation need be readable to it); its JSON result, or the string
    ``"cannot change uid"``."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child
        try:
            try:
                os.setgid(uid)
                os.setuid(uid)
            except PermissionError:
                os.write(write, b'"cannot change uid"')
            else:
                os.write(write, json.dumps(work()).encode())
        except BaseException as exc:
            os.write(write, json.dumps(f"{type(exc).__name__}: {exc}").encode())
        finally:
            os._exit(0)
    os.close(write)
    with os.fdopen(read) as f:
        out = json.loads(f.read() or "null")
    os.waitpid(pid, 0)
    return out


def access(work: Path) -> list[Outcome]:
    root = Path(tempfile.mkdtemp(prefix="adcs-access-"))  # a directory others may enter
    os.chmod(root, 0o755)
    try:
        with flying(root) as flight:
            os.chmod(flight.sock, 0o666)  # let nobody reach the socket, to see the peer check
            sock = str(flight.sock)
            got = as_user(
                65534,
                lambda: [send(sock, b) for b in ({"cmd": "status"}, {"cmd": "mode", "mode": "DT"})],
            )
    finally:
        shutil.rmtree(root, ignore_errors=True)
    if not isinstance(got, list):
        return [Outcome("a non-operator uid", "", f"skipped: {got!r}", True)]
    status, mode = got
    return [
        Outcome(
            "uid 65534 (not an operator) sends status and mode DT",
            "status answered, mode refused",
            f"status ok={status['ok']}, mode: {mode.get('error')}",
            status["ok"] and not mode["ok"] and "may not change" in mode["error"],
        )
    ]


def kills_without_config(work: Path, cuts: int = 25) -> list[Outcome]:
    """SIGKILL while uploads are in flight, with no --config: every acknowledged value is
    there after the restart."""
    root = work / "noconfig"
    lost, acked = 0, 0
    rng = random.Random(25)
    last = None

    def upload(flight: Flight, degree: int, replies: list[tuple[int, dict]]) -> None:
        body = {"cmd": "config_set", "key": "ads.igrf_degree", "value": str(degree)}
        with contextlib.suppress(ClientError):
            replies.append((degree, flight.cmd(body)))

    for _ in range(cuts):
        flight = Flight(root, speed=20.0, config_option=False).start()
        replies: list[tuple[int, dict]] = []
        writer = threading.Thread(target=upload, args=(flight, rng.randrange(2, 14), replies))
        try:
            if last is not None:
                got = flight.cmd({"cmd": "config_get", "key": "ads.igrf_degree"})["value"]
                lost += got != last
            writer.start()
            time.sleep(rng.uniform(0.0, 0.05))
        finally:
            flight.stop(signal.SIGKILL)
            if writer.is_alive() or writer.ident is not None:
                writer.join()
        for degree, reply in replies:
            if reply.get("ok"):
                acked += 1
                last = degree
    flight = Flight(root, speed=20.0, config_option=False).start()
    try:
        lost += last is not None and (
            flight.cmd({"cmd": "config_get", "key": "ads.igrf_degree"})["value"] != last
        )
    finally:
        flight.stop()
    return [
        Outcome(
            f"{cuts} SIGKILLs during uploads, no --config",
            "every acknowledged value there after the restart (kept in the state directory)",
            f"{acked} acknowledged in flight, {lost} lost",
            lost == 0 and acked > 0,
        )
    ]


def clock_jumps(work: Path) -> list[Outcome]:
    """A boot with the clock 30 days ahead between two with the right one (14-day
    retention): nothing deleted, and ``hk latest`` is the newest row, not the largest t."""
    root = work / "clock"
    counts = []
    for utc in (EPOCH, EPOCH + 30 * 86400, EPOCH + 600):
        flight = Flight(root, speed=10.0, extra=("--utc-start", str(utc))).start()
        try:
            flight.wait_ticks(5)
            latest = flight.cmd({"cmd": "hk_latest"})["record"]
            note = flight.status()["storage"]["clock_note"]
        finally:
            flight.stop()
        counts.append(HousekeepingReader(root / "hk.db").count())
    return [
        Outcome(
            "boots at the right clock, 30 days ahead, the right clock again",
            "no row deleted; latest is the last boot's; the jump noted",
            f"rows after each boot {counts}; latest from boot {latest['boot']} at "
            f"t - epoch = {latest['t'] - EPOCH:.0f} s; note {note!r}",
            counts[0] < counts[1] < counts[2]
            and latest["boot"] == 3
            and latest["t"] < EPOCH + 3600
            and note is not None,
        )  # fmt: skip
    ]


ATTACKS: dict[str, Callable[..., list[Outcome]]] = {
    "noconfig": kills_without_config,
    "clock": clock_jumps,
    "hostile": hostile_requests,
    "files": instances_and_files,
    "access": access,
    "line": long_line,
    "fds": descriptors,
    "corrupt": corrupt_database,
    "disk": full_disk,
    "serial": serial_link,
    "busy": concurrent_writers,
    "restarts": restarts,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--restarts", type=int, default=200)
    parser.add_argument("--only", nargs="*", choices=sorted(ATTACKS))
    parser.add_argument("--json", metavar="PATH")
    args = parser.parse_args(argv)
    outcomes: list[Outcome] = []
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.only or ATTACKS:
            work = Path(tmp) / name
            work.mkdir()
            t = time.perf_counter()
            try:
                found = (
                    ATTACKS[name](work, args.restarts)
                    if name == "restarts"
                    else ATTACKS[name](work)
                )
            except Exception as exc:  # an attack that crashed is an attack not held
                found = [Outcome(name, "the attack runs", f"{type(exc).__name__}: {exc}", False)]
            for o in found:
                mark = "held" if o.held else "NOT HELD"
                print(
                    f"[{mark}] {o.attack}\n    expected: {o.expected}\n    observed: {o.observed}"
                )
            print(f"    ({name}: {time.perf_counter() - t:.0f} s)", flush=True)
            outcomes += found
    held = sum(o.held for o in outcomes)
    print(f"{held} held, {len(outcomes) - held} not held ({time.perf_counter() - started:.0f} s)")
    if args.json:
        Path(args.json).write_text(json.dumps([asdict(o) for o in outcomes], indent=1) + "\n")
    return 0 if held == len(outcomes) else 1


if __name__ == "__main__":
    sys.exit(main())
