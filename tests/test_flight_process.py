"""The flight process under hostile input and ordinary faults: nothing acknowledged is lost,
no upload bricks it, no request, file, disk or link fault ends it (issue: never lose data,
never brick, never stop ticking). The whole-process attacks are ``python -m tools.attack``."""

from __future__ import annotations

import json
import os
import shutil
import socket
import sqlite3
import threading
import time
from pathlib import Path

import pytest
import serial

from fakes.simbus import SimBus, emulated_board
from flightsw import config as cfgmod
from flightsw.adcs_thread import AdcsThread
from flightsw.ads.models.orbit import tle_epoch_unix
from flightsw.app import FlightProcess, RunOptions
from flightsw.dhcs import MAX_LINE, ClientError, CommandServer, parse_request, send
from flightsw.durable import AlreadyRunning, StateFile
from flightsw.hkstore import HkRecord, HousekeepingReader, HousekeepingStore
from flightsw.pic_client import PicClient, PicUnavailable
from flightsw.scheduler import PeriodicScheduler, SimulatedClock, Tick
from flightsw.telecommands import MAX_RANGE_RECORDS, Telecommands
from hal.bridge import BridgeBus, BridgeServer
from hal.bus import I2CBus
from tools.attack import BAD_UPLOADS, as_user, tle_with
from tools.cable import Cable

EPOCH = tle_epoch_unix(cfgmod.DEFAULT_TLE[0])


def record(t: float, tick: int, mode: str = "FS") -> HkRecord:
    return HkRecord(t, tick, mode, "FS", 0, b"\x00" * 31, {"mag_x": tick}, None, None, {}, 0.0, {})


def flight(tmp_path, config_file=None, state=True):
    clock = SimulatedClock()
    thread = AdcsThread(
        PicClient(SimBus(emulated_board(), clock=clock.now)),
        utc_now=lambda: EPOCH + clock.now(),
        utc_of_tick=lambda t: EPOCH + t.index,
        config_file=config_file,
        state_file=StateFile(tmp_path / "ground.json") if state else None,
        ground=StateFile(tmp_path / "ground.json").load() if state else None,
    )
    return clock, thread, Telecommands(thread)


# --- data loss ---------------------------------------------------------------------------------


def test_a_restart_with_the_same_clock_origin_overwrites_no_row(tmp_path):
    for boot in range(3):  # sim:// starts every boot at the orbit's epoch
        store = HousekeepingStore(tmp_path / "hk.db")
        for tick in range(5):
            store.append(record(EPOCH + tick, tick, mode=f"B{boot}"))
        store.close()
    rows = HousekeepingReader(tmp_path / "hk.db").query()
    assert len(rows) == 15
    assert [r.mode for r in rows] == ["B0"] * 5 + ["B1"] * 5 + ["B2"] * 5
    assert sorted({r.boot for r in rows}) == [1, 2, 3]


def test_a_boot_with_the_clock_30_days_ahead_deletes_nothing_and_latest_follows_storage_order(
    tmp_path,
):
    store = HousekeepingStore(tmp_path / "hk.db", retention_days=14)
    for tick in range(100):
        store.append(record(EPOCH + tick, tick))
    store.close()
    store = HousekeepingStore(tmp_path / "hk.db", retention_days=14)
    store.append(record(EPOCH + 30 * 86400, 0))  # the bogus clock
    store.close()
    assert "clock +2591901 s" in store.health.clock_note
    store = HousekeepingStore(tmp_path / "hk.db", retention_days=14)
    store.append(record(EPOCH + 200, 0, mode="DT"))  # clock put right
    store.close()
    reader = HousekeepingReader(tmp_path / "hk.db")
    assert reader.count() == 102  # nothing deleted for the clock
    assert reader.latest().mode == "DT"  # the newest row, not the largest t


def test_retention_counts_rows_whatever_the_clock_says(tmp_path):
    store = HousekeepingStore(tmp_path / "hk.db", retention_days=1 / 24)  # 3600 ticks
    for tick in range(4000):
        store.append(record(EPOCH - tick * 1000.0, tick))  # a clock running backwards
    store.close()
    rows = HousekeepingReader(tmp_path / "hk.db").query()
    assert len(rows) == 3600 and rows[0].tick == 400 and rows[-1].tick == 3999


def test_a_v1_database_is_carried_over_as_a_boot(tmp_path):
    db = sqlite3.connect(tmp_path / "hk.db")
    db.execute(
        "CREATE TABLE hk (t REAL PRIMARY KEY, tick INTEGER NOT NULL, mode TEXT NOT NULL, "
        "pic_mode TEXT, error INTEGER, raw BLOB, samples TEXT, q TEXT, w TEXT, validity TEXT, "
        "lateness REAL, bus TEXT)"
    )
    db.execute("INSERT INTO hk (t, tick, mode) VALUES (5.0, 5, 'PS')")
    db.commit()
    db.close()
    store = HousekeepingStore(tmp_path / "hk.db")
    store.append(record(6.0, 0))
    store.close()
    rows = HousekeepingReader(tmp_path / "hk.db").query()
    assert [(r.boot, r.mode) for r in rows] == [(1, "PS"), (2, "FS")]


def test_an_acknowledged_mode_and_plan_entry_survive_a_restart(tmp_path):
    clock, thread, commands = flight(tmp_path)
    PeriodicScheduler(clock).run(thread.tick, duration=3)
    assert commands.handle({"cmd": "mode", "mode": "DT"})["ok"]
    reply = commands.handle(
        {"cmd": "plan_add", "start": EPOCH + 600, "end": EPOCH + 700, "lat": 57.0, "lon": 9.9}
    )
    assert reply["ok"]
    # power cut: a new thread from what is on disk
    clock, thread, commands = flight(tmp_path)
    assert [(e.id, e.start) for e in thread.modes.plan] == [(reply["id"], EPOCH + 600)]
    PeriodicScheduler(clock).run(thread.tick, duration=4)
    assert thread.modes.mode.value == "DT"
    assert thread.modes.transitions[-1].cause == "restored after restart"


def test_without_config_an_upload_is_kept_in_the_state_directory(tmp_path):
    opts = RunOptions(bus="sim://?scene=constant", state_dir=str(tmp_path / "state"))
    process = FlightProcess(opts)
    try:
        reply = process.commands.handle(
            {"cmd": "config_set", "key": "ads.igrf_degree", "value": "7"}
        )
        assert reply == {"ok": True, "persisted": True}
    finally:
        process.close()
    process = FlightProcess(opts)
    try:
        assert process.thread.config.ads.igrf_degree == 7
    finally:
        process.close()


def test_one_instance_per_state_db_and_socket_and_nothing_else_is_unlinked(tmp_path):
    victim = tmp_path / "adcs.sock"
    victim.write_text("precious")
    with pytest.raises(Exception, match="is not a socket: not touching it"):
        FlightProcess(
            RunOptions(
                bus="sim://?scene=constant", state_dir=str(tmp_path / "a"), socket=str(victim)
            )
        )
    assert victim.read_text() == "precious"
    victim.unlink()
    first = FlightProcess(
        RunOptions(
            bus="sim://?scene=constant",
            state_dir=str(tmp_path / "a"),
            socket=str(victim),
            db=str(tmp_path / "hk.db"),
        )
    )
    try:
        for other in (
            {"state_dir": str(tmp_path / "a")},
            {"state_dir": str(tmp_path / "b"), "db": str(tmp_path / "hk.db")},
            {"state_dir": str(tmp_path / "c"), "socket": str(victim)},
        ):
            with pytest.raises(AlreadyRunning, match=f"pid {os.getpid()}"):
                FlightProcess(RunOptions(bus="sim://?scene=constant", **other))
        assert send(str(victim), {"cmd": "status"})["ok"]  # the first still serves
    finally:
        first.close()


def test_a_configuration_or_ground_state_that_no_longer_loads_is_set_aside_and_flown_without(
    tmp_path,
):
    state = tmp_path / "state"
    state.mkdir()
    (state / "adcs.toml").write_text("[ads]\nigrf_degree = 5.0\n")  # from an older release
    (state / "ground.json").write_text('{"mode": "WARP"}')
    process = FlightProcess(RunOptions(bus="sim://?scene=constant", state_dir=str(state)))
    try:
        notes = process.health()["process"]["notes"]
        assert len(notes) == 2 and all("flying the defaults" in n for n in notes)
        assert process.thread.config == cfgmod.AdcsConfig()
        assert (state / "adcs.toml.invalid-1").read_text().startswith("[ads]")
        assert (state / "ground.json.invalid-1").exists()
    finally:
        process.close()


# --- uploads that bricked it -------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(BAD_UPLOADS))
def test_an_upload_the_tick_could_not_run_with_is_refused_and_changes_nothing(tmp_path, name):
    config_file = cfgmod.ConfigFile(tmp_path / "adcs.toml")
    clock, thread, commands = flight(tmp_path, config_file)
    PeriodicScheduler(clock).run(thread.tick, duration=2)
    body, why = BAD_UPLOADS[name]
    reply = commands.handle(dict(body))
    assert reply["ok"] is False and why in reply["error"], reply
    assert not config_file.path.exists()
    sched = PeriodicScheduler(clock)
    sched.run(thread.tick, duration=3)
    assert thread.last.failure is None and thread.last.ads is not None


def test_a_deep_value_is_refused_before_it_is_parsed():
    with pytest.raises(cfgmod.ConfigError, match="nested deeper"):
        cfgmod.with_value(cfgmod.AdcsConfig(), "ads.igrf_degree", "[" * 600 + "]" * 600)
    with pytest.raises(ValueError, match="nested deeper"):
        parse_request(b'{"cmd": "status", "x": ' + b"[" * 30000 + b"]" * 30000 + b"}")


def test_an_old_tle_is_taken_with_a_warning_and_a_very_old_one_refused(tmp_path):
    clock, thread, commands = flight(tmp_path)
    PeriodicScheduler(clock).run(thread.tick, duration=2)
    line1, line2 = tle_with(days_before=10)
    reply = commands.handle({"cmd": "tle_upload", "line1": line1, "line2": line2})
    assert reply["ok"] and "10.0 days old" in reply["warnings"][0]
    line1, line2 = tle_with(days_before=400)
    reply = commands.handle({"cmd": "tle_upload", "line1": line1, "line2": line2})
    assert not reply["ok"] and "max_tle_age_days" in reply["error"]


def test_a_config_write_the_disk_refuses_is_not_acknowledged_and_the_thread_goes_on(tmp_path):
    (tmp_path / "ro").write_text("a file where the directory should be")
    config_file = cfgmod.ConfigFile(tmp_path / "ro" / "adcs.toml")
    clock, thread, commands = flight(tmp_path, config_file)
    PeriodicScheduler(clock).run(thread.tick, duration=2)
    reply = commands.handle({"cmd": "config_set", "key": "ads.igrf_degree", "value": "7"})
    assert reply["ok"] is False and "not stored" in reply["error"]
    assert commands.handle({"cmd": "config_get", "key": "ads.igrf_degree"})["value"] == 13
    PeriodicScheduler(clock).run(thread.tick, duration=2)
    assert thread.config.ads.igrf_degree == 13 and thread.last.failure is None


def test_config_get_right_after_an_acknowledged_set_returns_the_new_value(tmp_path):
    clock, thread, commands = flight(tmp_path)
    assert commands.handle({"cmd": "config_set", "key": "ads.igrf_degree", "value": "8"})["ok"]
    assert commands.handle({"cmd": "config_get", "key": "ads.igrf_degree"})["value"] == 8


# --- storage faults ----------------------------------------------------------------------------


def test_a_full_database_degrades_the_store_keeps_the_records_and_recovers(tmp_path):
    store = HousekeepingStore(tmp_path / "hk.db", retry_every=5)
    store.append(record(EPOCH, 0))
    pages = store.db.execute("PRAGMA page_count").fetchone()[0]
    store.db.execute(f"PRAGMA max_page_count = {pages}")  # SQLite's own 'disk is full'
    for tick in range(1, 200):
        store.append(record(EPOCH + tick, tick))
    assert store.health.state == "degraded" and "full" in store.health.last_error
    store.db.execute("PRAGMA max_page_count = 1000000")  # space again
    for tick in range(200, 210):
        store.append(record(EPOCH + tick, tick))
    store.close()
    assert store.health.state == "ok" and store.health.recoveries == 1
    ticks = [r.tick for r in HousekeepingReader(tmp_path / "hk.db").query()]
    assert ticks == list(range(210))  # nothing lost, in order


@pytest.mark.parametrize("damage", ["garbage header", "truncated", "bad pages"])
def test_a_damaged_database_is_quarantined_and_a_new_one_started(tmp_path, damage):
    path = tmp_path / "hk.db"
    store = HousekeepingStore(path)
    for tick in range(3000):
        store.append(record(EPOCH + tick, tick))
    store.close()
    data = bytearray(path.read_bytes())
    if damage == "garbage header":
        data[:100] = os.urandom(100)
    elif damage == "truncated":
        data = data[: len(data) // 3 + 17]
    else:
        for page in range(3, len(data) // 4096, 3):
            data[page * 4096 : page * 4096 + 200] = os.urandom(200)
    path.write_bytes(bytes(data))
    store = HousekeepingStore(path)
    store.append(record(EPOCH + 5000, 0))
    store.close()
    assert store.health.quarantined == [f"{path}.corrupt-1"]
    assert (tmp_path / "hk.db.corrupt-1").exists()
    assert [r.tick for r in HousekeepingReader(path).query()] == [0]


# --- the command link ----------------------------------------------------------------------------


def _server(tmp_path, handle=None, **kwargs):
    path = str(tmp_path / "s.sock")
    return path, CommandServer(path, handle or (lambda body, peer: {"ok": True}), **kwargs)


def test_an_unterminated_line_is_refused_after_max_line_bytes_and_the_link_goes_on(tmp_path):
    path, server = _server(tmp_path)
    try:
        with socket.socket(socket.AF_UNIX) as s:
            s.connect(path)
            s.settimeout(10)
            try:
                s.sendall(b"x" * (MAX_LINE * 20))  # the server stops reading after MAX_LINE
            except (BrokenPipeError, ConnectionResetError):
                pass
            reply = json.loads(s.makefile("rb").readline())
        assert not reply["ok"] and "longer than" in reply["error"]
        assert server.oversize == 1
        assert send(path, {"cmd": "status"}) == {"ok": True}
    finally:
        server.close()


def test_the_client_says_in_words_when_the_server_closes_without_a_reply(tmp_path):
    path = str(tmp_path / "mute.sock")
    listener = socket.socket(socket.AF_UNIX)
    listener.bind(path)
    listener.listen(1)
    try:

        def close_at_once():
            conn, _ = listener.accept()
            conn.close()

        threading.Thread(target=close_at_once, daemon=True).start()
        with pytest.raises(ClientError, match="closed the link without a reply"):
            send(path, {"cmd": "status"})
    finally:
        listener.close()


def test_a_peer_that_is_not_an_operator_may_read_but_not_command(tmp_path):
    from flightsw.dhcs import Access

    seen = []
    access = Access(uids=frozenset({4242}))

    def handle(body, peer):
        seen.append(peer.uid)
        allowed = body["cmd"] == "status" or access.allows(peer)
        return {"ok": allowed}

    import tempfile

    shared = Path(tempfile.mkdtemp(prefix="adcs-peer-"))  # a directory others may enter
    os.chmod(shared, 0o755)
    path, server = _server(shared, handle)
    os.chmod(path, 0o666)
    try:
        got = as_user(65534, lambda: [send(path, {"cmd": c})["ok"] for c in ("status", "mode")])
        if got == "cannot change uid":
            pytest.skip(got)
        assert got == [True, False]
        assert seen == [65534, 65534]
    finally:
        server.close()
        shutil.rmtree(shared)


def test_a_member_of_an_operator_group_may_command_by_its_supplementary_group(tmp_path):
    """The kernel's word on the peer's groups (SO_PEERGROUPS), not the peer's own."""
    import tempfile

    from flightsw.dhcs import Access

    access = Access(gids=frozenset({4343}))
    shared = Path(tempfile.mkdtemp(prefix="adcs-peer-"))
    os.chmod(shared, 0o755)
    path, server = _server(shared, lambda body, peer: {"ok": access.allows(peer)})
    os.chmod(path, 0o666)

    def as_member(groups):
        def work():
            os.setgroups(groups)  # still root here: then become nobody
            os.setgid(65534)
            os.setuid(65534)
            return send(path, {"cmd": "mode"})["ok"]

        return work

    try:
        assert as_user(0, as_member([4343])) is True
        assert as_user(0, as_member([4444])) is False
    finally:
        server.close()
        shutil.rmtree(shared)


def test_hk_range_is_capped_and_says_so(tmp_path):
    store = HousekeepingStore(tmp_path / "hk.db", commit_every=500)
    for tick in range(2500):
        store.append(record(EPOCH + tick, tick))
    store.close()
    clock, thread, _ = flight(tmp_path, state=False)
    commands = Telecommands(thread, reader=HousekeepingReader(tmp_path / "hk.db"))
    body = {"cmd": "hk_range", "t0": EPOCH, "t1": EPOCH + 1e5, "limit": 150_000}
    got = []
    while True:
        reply = commands.handle(body)
        got += [r["tick"] for r in reply["records"]]
        assert len(reply["records"]) <= MAX_RANGE_RECORDS
        if not reply["truncated"]:
            break
        assert reply["limit_capped_at"] == MAX_RANGE_RECORDS
        body = {**body, "after_id": reply["next_after_id"]}
    assert got == list(range(2500))
    reply = commands.handle({"cmd": "hk_range", "t0": EPOCH})
    assert not reply["ok"] and "field 't1' (a number) is missing" in reply["error"]


# --- the serial link -----------------------------------------------------------------------------


def test_losing_the_serial_port_is_a_bus_failure_and_the_link_recovers_when_it_is_back(tmp_path):
    """Both ends on real ptys through pyserial, joined by a cable that is pulled out."""
    cable = Cable(tmp_path / "obc-tty", tmp_path / "pic-tty")
    cable.plug()
    emulator = emulated_board()

    def far_side():
        port = serial.Serial(str(tmp_path / "pic-tty"), timeout=0.01)
        opener = lambda: serial.Serial(str(tmp_path / "pic-tty"), timeout=0.01)  # noqa: E731
        server = BridgeServer(port, {0x40: emulator}, reopen=opener, reopen_every_s=0.05)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        return server

    server = far_side()
    bus = BridgeBus(None, 0.2, 1, reopen=lambda: serial.Serial(str(tmp_path / "obc-tty")))
    pic = PicClient(bus)
    try:
        assert pic.read_housekeeping_raw()[0] is not None
        cable.unplug()
        with pytest.raises(PicUnavailable, match="serial"):
            pic.read_housekeeping_raw()
        assert bus.link_losses >= 1
        cable.plug()
        deadline = time.monotonic() + 10
        while server.reopens == 0 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert pic.read_housekeeping_raw()[0] is not None  # the OBC reopened its end
        assert bus.reopens == 2 and server.link_losses == 1 and server.reopens == 1
    finally:
        server.stop()
        bus.close()
        cable.unplug()


class _BrokenBus(I2CBus):
    """A back end that breaks the bus contract: raises what no bus error is."""

    def write(self, addr7, data):
        raise OSError(5, "Input/output error")

    def write_read(self, addr7, data, n):
        raise OSError(5, "Input/output error")


def test_ticks_go_on_when_the_bus_raises_what_no_back_end_should(tmp_path):
    thread = AdcsThread(PicClient(_BrokenBus()), utc_now=lambda: EPOCH)
    for k in range(3):
        thread.tick(Tick(k, float(k), float(k)))
    assert thread.last.failure.startswith("housekeeping read: OSError")
    assert thread.counters.faults == 3


# --- the attack suite against a real adcs run -----------------------------------------------------


@pytest.mark.parametrize("name", ["hostile", "files", "access", "line", "fds", "clock"])
def test_the_quick_attacks_on_a_real_adcs_run_all_hold(tmp_path, name):
    from tools.attack import ATTACKS

    outcomes = ATTACKS[name](tmp_path)
    failed = [o for o in outcomes if not o.held]
    assert outcomes and not failed, failed


@pytest.mark.slow
def test_the_whole_attack_suite_holds():
    from tools.attack import main

    assert main(["--restarts", "50"]) == 0
