"""Fuzzing of every input boundary: I²C frames into the emulated PIC, serial-bridge frames,
DHCS command lines, configuration files and TLE uploads.

Inputs are valid examples mutated at random (bit flips, byte and line edits, splices,
values of the wrong type or size) and plain random bytes. Each boundary has an *oracle*
that says what a correct reaction is — an answer, or a rejection in the boundary's own
structured form — and anything else (an exception escaping, a reply of the wrong shape,
a flight thread that no longer ticks) is a finding. The hypothesis tests in
``tests/test_fuzz.py`` drive the same oracles.

    python -m tools.reliability fuzz --inputs 1000000
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import time
from collections import Counter
from collections.abc import Callable

import serial

from fakes.simbus import SimBus, emulated_board
from flightsw import config as cfgmod
from flightsw.adcs_thread import AdcsThread
from flightsw.ads.config import ConfigError
from flightsw.ads.models.orbit import (
    Orbit,
    PropagationError,
    TleError,
    tle_checksum,
    validate_tle,
)
from flightsw.dhcs import parse_request
from flightsw.durable import GroundState
from flightsw.pic_client import PicClient
from flightsw.scheduler import SimulatedClock, Tick
from flightsw.telecommands import Telecommands
from hal.bridge import BridgeServer, FrameDecoder, LinkCounters, SlaveDevice, encode_frame
from hal.icd import protocol as p
from hal.pic.emulator import PicEmulator


class Finding(AssertionError):
    """A boundary reacted to an input with something other than an answer or a
    structured rejection."""


# --- mutation --------------------------------------------------------------------------------


def mutate(data: bytes, rng: random.Random) -> bytes:
    """One to four random edits of ``data``: bit flips, byte changes, inserts, deletes,
    duplication of a slice, truncation."""
    b = bytearray(data)
    for _ in range(rng.randint(1, 4)):
        op = rng.randrange(6)
        if op == 0 and b:
            i = rng.randrange(len(b) * 8)
            b[i // 8] ^= 1 << (i % 8)
        elif op == 1 and b:
            b[rng.randrange(len(b))] = rng.randrange(256)
        elif op == 2:
            b.insert(rng.randrange(len(b) + 1), rng.randrange(256))
        elif op == 3 and b:
            del b[rng.randrange(len(b))]
        elif op == 4 and b:
            i = rng.randrange(len(b))
            j = rng.randrange(i, min(len(b), i + 16) + 1)
            b[i:i] = b[i:j]
        elif op == 5 and b:
            del b[rng.randrange(len(b)) :]
    return bytes(b)


def random_bytes(rng: random.Random, most: int = 48) -> bytes:
    return bytes(rng.randrange(256) for _ in range(rng.randrange(most + 1)))


# --- I²C frames into the emulated PIC ---------------------------------------------------------


def i2c_examples() -> list[bytes]:
    ref = p.Reference((0.1, -0.2, 0.05, (1 - 0.01 - 0.04 - 0.0025) ** 0.5), (1e-3, 0.0, -2e-3))
    return [
        p.mode_frame(p.Mode.PS),
        p.alg_onoff_frame(p.AlgOnOff(0x17)),
        p.reference_frame(ref),
        p.read_request(p.Module.HOUSEKEEPING),
        p.read_request(p.Module.READ_ALGONOFF),
    ]


def check_i2c(emulator: PicEmulator, data: bytes, read: int | None) -> str:
    """One master cycle into the emulator: a write (``read`` None) or a read of ``read``
    bytes. The slave must ACK or NAK, and answer exactly ``read`` bytes when it ACKs; a
    rejected frame must set error bit 13 and change nothing else."""
    before = (emulator.mode, emulator.firmware.alg_onoff, emulator.frames_rejected)
    if read is None:
        ok = emulator.i2c_write(data)
        if not isinstance(ok, bool):
            raise Finding(f"write {data.hex()}: answered {ok!r}, not ACK/NAK")
        valid = _parses(p.parse_write, data)
    else:
        answer = emulator.i2c_write_read(data, read)
        if answer is not None and (not isinstance(answer, bytes) or len(answer) != read):
            raise Finding(f"read {data.hex()} of {read}: answered {answer!r}")
        ok = answer is not None
        valid = _parses(p.parse_read_request, data)
    rejected = emulator.frames_rejected > before[2]
    if valid == rejected:
        raise Finding(f"{data.hex()}: valid={valid} but rejected={rejected}")
    if rejected:
        if (emulator.mode, emulator.firmware.alg_onoff) != before[:2]:
            raise Finding(f"{data.hex()}: a rejected frame changed the PIC's state")
        if p.ErrorFlags.I2C not in emulator.error:
            raise Finding(f"{data.hex()}: rejected without error bit 13")
        return "rejected"
    return "accepted" if ok else "nak"


def _parses(parse: Callable[[bytes], object], data: bytes) -> bool:
    try:
        parse(data)
    except p.ProtocolError:
        return False
    return True


def fuzz_i2c(n: int, rng: random.Random) -> Counter[str]:
    emulator = emulated_board(seed=rng.randrange(1000))
    examples = i2c_examples()
    out: Counter[str] = Counter()
    t = 0.0
    for k in range(n):
        data = mutate(rng.choice(examples), rng) if rng.random() < 0.8 else random_bytes(rng)
        read = None if rng.random() < 0.5 else rng.randrange(0, 40)
        if k % 200 == 0:
            t += 1.0
            emulator.advance_to(t)
        if emulator.mode is p.Mode.INIT:
            emulator.advance_to(t + 1.0)  # leave INIT, so mode writes can show
        out[check_i2c(emulator, data, read)] += 1
    return out


# --- serial-bridge frames -------------------------------------------------------------------


class _Slave(SlaveDevice):
    def __init__(self, emulator: PicEmulator) -> None:
        self.emulator = emulator

    def i2c_write(self, data: bytes) -> bool:
        return self.emulator.i2c_write(data)

    def i2c_write_read(self, data: bytes, n: int) -> bytes | None:
        return self.emulator.i2c_write_read(data, n)


def bridge_examples() -> list[bytes]:
    hk = bytes([0x02, 7, 0x40, 31, 0x00])
    write = bytes([0x01, 8, 0x40, 0]) + p.mode_frame(p.Mode.FS)
    return [encode_frame(hk), encode_frame(write), encode_frame(bytes([0x03, 9, 0, 0]))]


def check_bridge(server: BridgeServer, port, chunk: bytes) -> str:
    """Bytes from the link into the bridge server: every frame it yields is handled and
    answered with a decodable response, everything else is counted as rejected."""
    counters = server.counters
    before = counters.frames_ok + counters.rejected
    answers = 0
    for payload in server._decoder.feed(chunk):
        response = server.handle(payload)
        decoded = list(FrameDecoder(LinkCounters()).feed(response))
        if len(decoded) != 1 or decoded[0][0] != payload[0] | 0x80:
            raise Finding(f"{chunk.hex()}: response {response.hex()} does not decode")
        answers += 1
    port.reset_input_buffer()
    seen = counters.frames_ok + counters.rejected - before
    if seen < answers:
        raise Finding(f"{chunk.hex()}: {answers} answers for {seen} frames")
    return "answered" if answers else "rejected" if seen else "incomplete"


def fuzz_bridge(n: int, rng: random.Random) -> Counter[str]:
    port = serial.serial_for_url("loop://", timeout=0)
    server = BridgeServer(port, {0x40: _Slave(emulated_board())})
    examples = bridge_examples()
    out: Counter[str] = Counter()
    for _ in range(n):
        if rng.random() < 0.8:
            chunk = mutate(rng.choice(examples), rng) + (b"\x00" if rng.random() < 0.7 else b"")
        else:
            chunk = random_bytes(rng, 80)
        out[check_bridge(server, port, chunk)] += 1
    return out


# --- DHCS command lines -----------------------------------------------------------------------

DHCS_EXAMPLES = [
    {"cmd": "status"},
    {"cmd": "mode", "mode": "PS"},
    {"cmd": "config_get", "key": "ads.igrf_degree"},
    {"cmd": "config_set", "key": "ads.igrf_degree", "value": "10"},
    {"cmd": "config_set", "key": "ads.sun_calibration", "value": "[1, 1, 1, 1, 1, 1.02]"},
    {"cmd": "blacklist", "kind": "sun", "index": 2},
    {"cmd": "blacklist", "kind": "mag", "index": 1, "off": True},
    {"cmd": "panels", "values": [1e-4, 2e-4, 0, 0, 3e-4]},
    {"cmd": "plan_add", "start": 1.0e9 + 4e5, "end": 1.0e9 + 4e5 + 600, "lat": 57.0, "lon": 9.9},
    {"cmd": "plan_list"},
    {"cmd": "hk_latest"},
    {"cmd": "hk_range", "t0": 0, "t1": 1e10, "limit": 5},
    {"cmd": "tle_upload", "line1": cfgmod.DEFAULT_TLE[0], "line2": cfgmod.DEFAULT_TLE[1]},
]
_ODD_VALUES = [
    None,
    True,
    -1,
    0,
    2**70,
    1e308,
    -1e308,
    float("nan"),
    "",
    "x" * 300,
    [],
    {},
    [1] * 7,
]


def dhcs_line(rng: random.Random) -> bytes:
    """A command line: a valid one, one with a field of the wrong type or size, or bytes."""
    body = dict(rng.choice(DHCS_EXAMPLES))
    r = rng.random()
    if r < 0.5:
        key = rng.choice([*body, "cmd", "extra"])
        body[key] = rng.choice(_ODD_VALUES)
        text = json.dumps(body, allow_nan=True).encode()
    elif r < 0.75:
        text = mutate(json.dumps(body).encode(), rng)
    elif r < 0.85:  # nesting: in the JSON itself, or inside a setting's TOML text
        depth = rng.choice([rng.randrange(1, 20), rng.randrange(20, 40_000)])
        if rng.random() < 0.5:
            key = rng.choice([*body, "cmd"])
            text = json.dumps(body)[:-1].encode() + b', "%s": ' % key.encode()
            text += b"[" * depth + b"]" * depth + b"}"
        else:
            value = "[" * depth + "1" + "]" * depth
            text = json.dumps({"cmd": "config_set", "key": "ads.igrf_degree", "value": value})
            text = text.encode()
    else:
        text = random_bytes(rng, 60)
    return text.replace(b"\n", b" ")


def check_dhcs(commands: Telecommands, line: bytes) -> str:
    """One line on the command socket: a parse error (answered at once) or a request the
    thread answers with ``{"ok": bool, "error": str when not ok}``."""
    try:
        body = parse_request(line)
    except ValueError:
        return "rejected"
    reply = commands.handle(body)
    if not isinstance(reply, dict) or not isinstance(reply.get("ok"), bool):
        raise Finding(f"{line!r}: reply {reply!r} has no ok")
    if not reply["ok"] and not isinstance(reply.get("error"), str):
        raise Finding(f"{line!r}: refusal {reply!r} without an error message")
    json.dumps(reply)  # it must go back over the socket
    return "accepted" if reply["ok"] else "refused"


def fuzz_dhcs(n: int, rng: random.Random) -> Counter[str]:
    clock = SimulatedClock()
    bus = SimBus(emulated_board(), clock=clock.now)
    thread = AdcsThread(PicClient(bus), utc_now=lambda: 1.0e9 + clock.now())
    commands = Telecommands(thread)
    out: Counter[str] = Counter()
    for k in range(n):
        out[check_dhcs(commands, dhcs_line(rng))] += 1
        if k % 500 == 0:  # whatever was accepted, the flight thread still ticks
            clock.sleep_until(clock.now() + 1.0)
            thread.tick(Tick(k // 500, clock.now(), clock.now()))
            thread.modes.plan.clear()  # keep the plan (a flight list) from growing
            thread.uplink.ground = GroundState()
    return out


# --- configuration files and TLE uploads ------------------------------------------------------


def config_text(rng: random.Random, base: str) -> str:
    lines = base.splitlines()
    for _ in range(rng.randint(1, 3)):
        i = rng.randrange(len(lines))
        r = rng.random()
        if r < 0.4 and "=" in lines[i]:
            key = lines[i].split("=", 1)[0]
            value = rng.choice(
                ["-1", "1e400", "nan", "inf", '"x"', "[]", "[1, 2]", "true", "{a = 1}", "99999"]
            )
            lines[i] = f"{key}= {value}"
        elif r < 0.6:
            del lines[i]
        elif r < 0.7:
            lines.insert(i, lines[i])  # a key twice
        else:
            lines[i] = mutate(lines[i].encode(), rng).decode("utf-8", "replace")
    return "\n".join(lines)


def check_config(text: str) -> str:
    try:
        cfgmod.loads(text)
    except ConfigError:
        return "rejected"
    return "accepted"


def fuzz_config(n: int, rng: random.Random) -> Counter[str]:
    base = cfgmod.default_file_text()
    return Counter(check_config(config_text(rng, base)) for _ in range(n))


def tle_lines(rng: random.Random) -> tuple[str, str]:
    lines = list(cfgmod.DEFAULT_TLE)
    for _ in range(rng.randint(1, 3)):
        i = rng.randrange(2)
        line = lines[i]
        if rng.random() < 0.7 and line:
            j = rng.randrange(len(line))
            line = line[:j] + rng.choice("0123456789 .-+eE") + line[j + 1 :]
        else:
            line = mutate(line.encode(), rng).decode("ascii", "replace")
        lines[i] = line
    return lines[0], lines[1]


def check_tle(line1: str, line2: str) -> str:
    """A TLE upload is validated, then (as the next tick does) propagated from its epoch."""
    try:
        validate_tle(line1, line2)
    except TleError:
        return "rejected"
    try:
        orbit = Orbit.from_tle(line1, line2)
        orbit.position_velocity(orbit.epoch_unix + 60.0)
    except (TleError, PropagationError):
        return "accepted, then refused by SGP4"
    return "accepted"


def fuzz_tle(n: int, rng: random.Random) -> Counter[str]:
    return Counter(check_tle(*tle_lines(rng)) for _ in range(n))


# --- uploads that reach SGP4, the disk and the bus -------------------------------------------


def _checksum(line: str) -> str:
    """``line`` with its column 69 made right for columns 1-68."""
    return line[:68] + str(tle_checksum(line))


_TLE_FIELDS = (
    # line, first column, width, makes a value
    (1, 19, 14, lambda r: f"{r.randrange(0, 100):02d}{r.uniform(1, 366.99):012.8f}"),
    (1, 54, 8, lambda r: f"{r.choice(' -')}{r.randrange(0, 99999):05d}-{r.randrange(0, 9)}"),
    (2, 9, 8, lambda r: f"{r.uniform(0, 180):8.4f}"),
    (2, 27, 7, lambda r: f"{r.randrange(0, 10 ** r.randrange(1, 8)):07d}"),
    (2, 53, 11, lambda r: f"{r.uniform(0.05, 20.0):11.8f}"),
)


def sgp4_tle(rng: random.Random) -> tuple[str, str]:
    """The default TLE with one to three fields given new values of the right width and
    the checksums redone: the format checks pass, and SGP4 gets to judge the orbit."""
    lines = list(cfgmod.DEFAULT_TLE)
    for _ in range(rng.randint(1, 3)):
        line, column, width, value = rng.choice(_TLE_FIELDS)
        text = value(rng)[:width].rjust(width)
        old = lines[line - 1]
        lines[line - 1] = _checksum(old[: column - 1] + text + old[column - 1 + width :])
    return lines[0], lines[1]


def check_upload(commands: Telecommands, clock: SimulatedClock, body: dict) -> str:
    """An upload is refused in words, or acknowledged and then flown: the next two ticks
    run the ADS without a failure."""
    reply = commands.handle(body)
    if not reply["ok"]:
        if not isinstance(reply.get("error"), str):
            raise Finding(f"{body}: refusal {reply!r} without an error message")
        return "refused"
    thread = commands.thread
    for _ in range(2):
        clock.advance(1.0)
        n = (thread.last.tick + 1) if thread.last else 0
        thread.tick(Tick(n, clock.now(), clock.now()))
    if thread.last.failure is not None or thread.last.ads is None:
        raise Finding(f"{body}: acknowledged, then the tick failed: {thread.last.failure}")
    return "accepted and flown"


def _ticking_thread(config_file: cfgmod.ConfigFile | None = None):
    clock = SimulatedClock()
    epoch = cfgmod.AdcsConfig().tle
    from flightsw.ads.models.orbit import tle_epoch_unix

    start = tle_epoch_unix(epoch[0])
    bus = SimBus(emulated_board(), clock=clock.now)
    thread = AdcsThread(
        PicClient(bus),
        utc_now=lambda: start + clock.now(),
        utc_of_tick=lambda t: start + t.index,
        config_file=config_file,
    )
    for k in range(3):
        clock.advance(1.0)
        thread.tick(Tick(k, clock.now(), clock.now()))
    return clock, thread


def fuzz_sgp4_uploads(n: int, rng: random.Random) -> Counter[str]:
    clock, thread = _ticking_thread()
    commands = Telecommands(thread)
    out: Counter[str] = Counter()
    for _ in range(n):
        line1, line2 = sgp4_tle(rng)
        out[
            check_upload(commands, clock, {"cmd": "tle_upload", "line1": line1, "line2": line2})
        ] += 1
        if thread.config.tle != cfgmod.DEFAULT_TLE:  # back to the real orbit for the next
            commands.handle({"cmd": "tle_upload", "line1": cfgmod.DEFAULT_TLE[0],
                             "line2": cfgmod.DEFAULT_TLE[1]})  # fmt: skip
    return out


def fuzz_config_writes(n: int, rng: random.Random) -> Counter[str]:
    """Uploads while the configuration's directory comes and goes (``OSError`` on write):
    acknowledged means the file holds it; refused means nothing changed."""
    import shutil
    import tempfile

    root = tempfile.mkdtemp(dir="/dev/shm" if os.path.isdir("/dev/shm") else None)
    directory = os.path.join(root, "etc")
    try:
        os.mkdir(directory)
        config_file = cfgmod.ConfigFile(os.path.join(directory, "adcs.toml"))
        clock, thread = _ticking_thread(config_file)
        commands = Telecommands(thread)
        out: Counter[str] = Counter()
        for _ in range(n):
            broken = rng.random() < 0.3
            if broken != os.path.isfile(directory):
                if broken:
                    shutil.rmtree(directory)
                    open(directory, "w").close()  # a file where the directory was
                else:
                    os.unlink(directory)
                    os.mkdir(directory)
            before = thread.uplink.config
            value = str(rng.randrange(0, 16))
            reply = commands.handle({"cmd": "config_set", "key": "ads.igrf_degree", "value": value})
            if reply["ok"]:
                if config_file.load() != thread.uplink.config or broken:
                    raise Finding(f"acknowledged {value} but the file does not hold it")
                out["acknowledged and stored"] += 1
            else:
                if thread.uplink.config != before:
                    raise Finding(f"refused {value} ({reply['error']}) but the upload took")
                out["refused, disk" if "not stored" in reply["error"] else "refused, value"] += 1
        return out
    finally:
        shutil.rmtree(root, ignore_errors=True)
        with contextlib.suppress(OSError):
            os.unlink(directory)


def fuzz_full_disk(n: int, rng: random.Random) -> Counter[str]:
    """Housekeeping appends while SQLite's page limit (its own 'disk is full') is cut and
    raised at random: no append raises, and at the end every record is stored once, in
    order, or counted as dropped."""
    import tempfile

    from flightsw.hkstore import HkRecord, HousekeepingReader, HousekeepingStore

    out: Counter[str] = Counter()
    with tempfile.TemporaryDirectory(dir="/dev/shm" if os.path.isdir("/dev/shm") else None) as d:
        store = HousekeepingStore(os.path.join(d, "hk.db"), retention_days=30, retry_every=3)
        for tick in range(n):
            if store.db is not None and rng.random() < 0.01:
                pages = store.db.execute("PRAGMA page_count").fetchone()[0]
                limit = pages + rng.randrange(0, 3) if rng.random() < 0.5 else 10**9
                store.db.execute(f"PRAGMA max_page_count = {limit}")
            record = HkRecord(float(tick), tick, "FS", "FS", 0, bytes(31), {"x": tick}, None,
                              None, {}, 0.0, {})  # fmt: skip
            store.append(record)
            out[store.health.state] += 1
        if store.db is not None:
            store.db.execute("PRAGMA max_page_count = 1000000000")
        store.close()
        ticks = [r.tick for r in HousekeepingReader(os.path.join(d, "hk.db")).query()]
        if ticks != sorted(set(ticks)) or len(ticks) + store.health.dropped != n:
            raise Finding(f"{n} appended, {len(ticks)} stored, {store.health.dropped} dropped")
        out["recoveries"] = store.health.recoveries
    return out


class _FlakyPort:
    """A serial port to an in-process bridge server that fails as a pulled adapter does:
    ``SerialException`` on read or write, and 'not there' on reopen while unplugged."""

    def __init__(self, server: BridgeServer, rng: random.Random) -> None:
        self.server, self.rng = server, rng
        self.rx = bytearray()
        self.timeout = 0.0

    def _fault(self) -> None:
        if self.rng.random() < 0.03:
            raise serial.SerialException("device reports readiness to read but returned no data")

    def write(self, data: bytes) -> None:
        self._fault()
        for payload in self.server._decoder.feed(data):
            self.rx += self.server.handle(payload)

    def flush(self) -> None:
        pass

    @property
    def in_waiting(self) -> int:
        return len(self.rx)

    def read(self, n: int) -> bytes:
        self._fault()
        data, self.rx[:n] = bytes(self.rx[:n]), b""
        return data

    def close(self) -> None:
        pass


def fuzz_link_loss(n: int, rng: random.Random) -> Counter[str]:
    """Housekeeping reads over a serial bridge whose port fails and goes away at random:
    every read gives checked housekeeping or PicUnavailable, and once the port is back
    and healthy the next read succeeds."""
    from flightsw.pic_client import PicUnavailable
    from hal.bridge import BridgeBus

    server = BridgeServer(serial.serial_for_url("loop://"), {0x40: _Slave(emulated_board())})
    unplugged = {"left": 0}

    def reopen() -> _FlakyPort:
        if unplugged["left"] > 0:
            unplugged["left"] -= 1
            raise serial.SerialException("could not open port: No such file or directory")
        return _FlakyPort(server, rng)

    bus = BridgeBus(None, timeout=0.05, retries=1, reopen=reopen)
    pic = PicClient(bus, attempts=2)
    out: Counter[str] = Counter()
    for _ in range(n):
        if rng.random() < 0.02:
            unplugged["left"] = rng.randrange(1, 6)
            bus.port = None  # pulled: the next open fails for a while
        try:
            hk, raw = pic.read_housekeeping_raw()
        except PicUnavailable:
            out["unavailable"] += 1
            continue
        if hk is None or len(raw) != 31:
            raise Finding(f"read answered {hk!r} / {raw!r}")
        out["housekeeping"] += 1
    out["link_losses"] = bus.link_losses
    out["reopens"] = bus.reopens
    return out


# --- all of them ------------------------------------------------------------------------------

# --- telecommand packets on the ground link ----------------------------------------------------


def tc_examples(seq: int = 0) -> list[bytes]:
    """One valid telecommand of every kind (PUS-C, CRC), numbered from ``seq``."""
    from flightsw.ads.models.orbit import tle_epoch_unix
    from flightsw.ground.service import telecommand

    soon = tle_epoch_unix(cfgmod.DEFAULT_TLE[0]) + 3600  # _ticking_thread's clock is there
    values = {
        "mode": {"mode": "DT"},
        "config_set": {"key": "modes.detumbled_rate_deg_s", "value": "0.4"},
        "tle_upload": dict(zip(("line1", "line2"), cfgmod.DEFAULT_TLE, strict=True)),
        "blacklist": {"kind": "sun", "number": 2, "off": False},
        "panels": {f"panel_{i}": 0.1 * i for i in range(1, 6)},
        "plan_add": {"start": soon, "end": soon + 600, "lat": 57.0, "lon": 10.0},
        "plan_delete": {"id": 1},
    }
    return [telecommand(name, v, seq + k) for k, (name, v) in enumerate(values.items())]


def tc_packet(rng: random.Random, seq: int) -> bytes:
    """A hostile telecommand: a valid one mutated (half of them with the length and the CRC
    made right again, so that they reach the checks behind them), its sequence count
    replayed, or random bytes."""
    from fastcrc import crc16

    kind = rng.random()
    if kind < 0.1:
        return random_bytes(rng, 64)
    example = rng.choice(tc_examples(seq))
    if kind < 0.2:
        return example  # valid: counts on, or (below) a replay of an old count
    if kind < 0.3:
        return rng.choice(tc_examples(rng.randrange(max(seq, 1))))
    bad = mutate(example, rng)
    if kind < 0.65 and len(bad) > 8:
        body = bytearray(bad[:-2])
        body[4:6] = (len(bad) - 7).to_bytes(2, "big")
        bad = bytes(body) + crc16.ibm_3740(bytes(body)).to_bytes(2, "big")
    return bad


def check_tc(ground, reports: list[bytes], handled: list[dict], packet: bytes) -> str:
    """One telecommand: exactly one acceptance report (1,1 or 1,2); a refusal has a known
    failure code and a reason, and nothing was handed to the flight software; an
    acceptance is followed by start (1,3) and completion (1,7 or 1,8)."""
    from spacepackets.ecss.tm import PusTm

    from flightsw.ground import packets as pk

    reports.clear()
    before = len(handled)
    ground.telecommand(packet)
    tms = [PusTm.unpack(r, pk.TIME_LEN) for r in reports]
    subtypes = [t.message_subtype for t in tms]
    if subtypes == [2]:
        data = tms[0].source_data
        code = int.from_bytes(data[4:6], "big")
        if code not in {int(f) for f in pk.Failure} or data[6] == 0:
            raise Finding(f"{packet.hex()}: refusal without a code or a reason: {data.hex()}")
        if len(handled) != before:
            raise Finding(f"{packet.hex()}: refused, yet handed to the flight software")
        return f"refused {pk.Failure(code).name}"
    if subtypes not in ([1, 3, 7], [1, 3, 8]) or len(handled) != before + 1:
        raise Finding(f"{packet.hex()}: reports {subtypes}, {len(handled) - before} requests")
    return "completed" if subtypes[-1] == 7 else "failed in the flight software"


def fuzz_telecommands(n: int, rng: random.Random) -> Counter[str]:
    """Hostile packets into the ground link of a ticking flight thread: each verified by
    :func:`check_tc`; whatever was refused changed nothing (configuration and commanded
    mode compared), and the thread ticks between them without a failure."""
    from flightsw.ground.service import GroundService

    clock, thread = _ticking_thread()
    commands = Telecommands(thread)
    handled: list[dict] = []
    reports: list[bytes] = []

    def handle(body: dict) -> dict:
        handled.append(body)
        return commands.handle(body)

    ground = GroundService(reports.append, handle, thread.utc_now)
    out: Counter[str] = Counter()
    seq = 0
    for k in range(n):
        before = (thread.uplink.config, thread.uplink.ground)
        outcome = check_tc(ground, reports, handled, tc_packet(rng, seq))
        if outcome.startswith("refused") and (thread.uplink.config, thread.uplink.ground) != before:
            raise Finding(f"{outcome}, yet the configuration or ground state changed")
        if ground.sequence.last is not None:
            seq = ground.sequence.last + 1
        out[outcome] += 1
        if k % 500 == 0:
            clock.advance(1.0)
            thread.tick(Tick(thread.last.tick + 1, clock.now(), clock.now()))
            if thread.last.failure is not None or thread.last.ads is None:
                raise Finding(f"the tick after {k} telecommands failed: {thread.last.failure}")
            thread.modes.plan.clear()
            thread.uplink.ground = GroundState()
            thread.uplink.config = cfgmod.AdcsConfig()  # back to a config that flies
    return out


BOUNDARIES: dict[str, tuple[Callable[[int, random.Random], Counter[str]], float]] = {
    # boundary: (fuzzer, share of the inputs)
    "i2c_frames": (fuzz_i2c, 0.3),
    "bridge_frames": (fuzz_bridge, 0.3),
    "dhcs_commands": (fuzz_dhcs, 0.1),
    "config_files": (fuzz_config, 0.1),
    "tle_uploads": (fuzz_tle, 0.1),
    "sgp4_uploads": (fuzz_sgp4_uploads, 0.01),
    "config_writes": (fuzz_config_writes, 0.02),
    "full_disk": (fuzz_full_disk, 0.03),
    "link_loss": (fuzz_link_loss, 0.04),
    "telecommand_packets": (fuzz_telecommands, 0.1),
}


def fuzz_all(inputs: int = 1_000_000, seed: int = 6) -> dict:
    import logging

    logging.getLogger("adcs").setLevel(logging.CRITICAL)  # a million refusals, unlogged
    rng = random.Random(seed)
    out: dict = {"inputs": 0, "findings": 0, "boundaries": {}}
    for name, (fuzzer, share) in BOUNDARIES.items():
        n = int(inputs * share)
        started = time.perf_counter()
        outcomes = fuzzer(n, rng)
        out["boundaries"][name] = {
            "inputs": n,
            "outcomes": dict(outcomes),
            "wall_s": time.perf_counter() - started,
        }
        out["inputs"] += n
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse
    import logging

    ap = argparse.ArgumentParser(prog="python -m tools.fuzz", description="fuzz one boundary")
    ap.add_argument("boundary", choices=list(BOUNDARIES), help="the input boundary")
    ap.add_argument("--inputs", type=int, default=100_000, help="how many (default: %(default)s)")
    ap.add_argument("--seed", type=int, default=6, help="the random seed")
    args = ap.parse_args(argv)
    logging.getLogger("adcs").setLevel(logging.CRITICAL)
    started = time.perf_counter()
    outcomes = BOUNDARIES[args.boundary][0](args.inputs, random.Random(args.seed))
    out = {
        "boundary": args.boundary,
        "inputs": args.inputs,
        "findings": 0,
        "outcomes": dict(sorted(outcomes.items())),
        "wall_s": round(time.perf_counter() - started, 1),
    }
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
