"""Serial bridge over real pseudo-terminals to an emulated PIC in a separate process.

    PicClient ─ BridgeBus ─ pty A ═ relay (injects faults) ═ pty B ─ adcs pic-emulator

The relay thread in this test sits between two pty pairs and corrupts frames on the way
in both directions: random garbage before a frame, a dropped byte, a flipped bit.
"""

from __future__ import annotations

import os
import random
import select
import subprocess
import sys
import threading
import time
import tty
from dataclasses import dataclass, field

import pytest
import serial

from flightsw.pic_client import PicClient
from hal.bridge import BridgeBus, FrameDecoder, LinkCounters, encode_frame
from hal.icd import protocol as p

FAULT_PROBABILITY = 0.08
READS = 10_000
TIMEOUT = 0.03
BRIDGE_RETRIES = 3
CLIENT_ATTEMPTS = 3


@dataclass
class Direction:
    name: str
    frames: int = 0
    faulted: int = 0
    by_kind: dict[str, int] = field(default_factory=lambda: {"garbage": 0, "drop": 0, "flip": 0})
    buffer: bytearray = field(default_factory=bytearray)
    spare_next: bool = False  # the previous fault merged into this frame: leave it alone


class FaultyLink(threading.Thread):
    """Copies bytes between two pty masters, corrupting whole frames at random."""

    def __init__(self, client_master: int, server_master: int, seed: int) -> None:
        super().__init__(daemon=True)
        self.fds = {client_master: server_master, server_master: client_master}
        self.directions = {
            client_master: Direction("to server"),
            server_master: Direction("to client"),
        }
        self.rng = random.Random(seed)
        self.enabled = True
        self._halt = threading.Event()

    def stop(self) -> None:
        self._halt.set()

    def corrupt(self, frame: bytes, d: Direction) -> bytes:
        d.frames += 1
        if d.spare_next or not self.enabled or self.rng.random() >= FAULT_PROBABILITY:
            d.spare_next = False
            return frame
        d.faulted += 1
        kind = self.rng.choice(["garbage", "drop", "flip"])
        d.by_kind[kind] += 1
        if kind == "garbage":
            noise = bytes(self.rng.randrange(1, 256) for _ in range(self.rng.randrange(1, 12)))
            return noise + frame
        i = self.rng.randrange(len(frame))
        if i == len(frame) - 1:
            d.spare_next = True  # the delimiter is hit: this frame merges with the next one
        if kind == "drop":
            return frame[:i] + frame[i + 1 :]
        out = bytearray(frame)
        out[i] ^= 1 << self.rng.randrange(8)
        return bytes(out)

    def run(self) -> None:
        while not self._halt.is_set():
            ready, _, _ = select.select(list(self.fds), [], [], 0.05)
            for fd in ready:
                try:
                    chunk = os.read(fd, 4096)
                except OSError:
                    return
                d = self.directions[fd]
                d.buffer += chunk
                out = bytearray()
                while (end := d.buffer.find(0)) >= 0:
                    frame = bytes(d.buffer[: end + 1])
                    del d.buffer[: end + 1]
                    out += self.corrupt(frame, d)
                os.write(self.fds[fd], bytes(out))


def raw_pty() -> tuple[int, int, str]:
    master, slave = os.openpty()
    tty.setraw(slave)
    return master, slave, os.ttyname(slave)


@pytest.fixture
def bridged_emulator(tmp_path):
    client_master, client_slave, client_path = raw_pty()
    server_master, server_slave, server_path = raw_pty()
    link = FaultyLink(client_master, server_master, seed=20021)
    link.start()
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tools.cli",
            "pic-emulator",
            "--serial",
            server_path,
            "--log-frames",
            str(tmp_path / "sent.hex"),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert "serving the emulated PIC" in server.stdout.readline()
    port = serial.Serial(client_path, baudrate=115200, timeout=0)
    bus = BridgeBus(port, timeout=TIMEOUT, retries=BRIDGE_RETRIES)
    try:
        yield link, bus, tmp_path / "sent.hex"
    finally:
        port.close()
        server.terminate()
        server.wait(timeout=10)
        link.stop()
        link.join(timeout=2)
        for fd in (client_master, client_slave, server_master, server_slave):
            os.close(fd)


def not_sent(accepted: list[bytes], sent: list[bytes]) -> int:
    """How many accepted frames are not, in order, among the frames the PIC sent."""
    i, missing = 0, 0
    for frame in accepted:
        while i < len(sent) and sent[i] != frame:
            i += 1
        if i == len(sent):
            missing += 1
        else:
            i += 1
    return missing


def test_10000_housekeeping_reads_through_a_faulty_link(bridged_emulator):
    link, bus, sent_log = bridged_emulator
    pic = PicClient(bus, attempts=CLIENT_ATTEMPTS)
    accepted = []
    longest = 0.0
    for _ in range(READS):
        t0 = time.monotonic()
        _, raw = pic.read_housekeeping_raw()
        longest = max(longest, time.monotonic() - t0)
        accepted.append(raw)

    link.enabled = False
    time.sleep(0.1)
    server_side = bus.server_stats()
    to_server, to_client = link.directions.values()
    client_side: LinkCounters = bus.counters
    bound = CLIENT_ATTEMPTS * (BRIDGE_RETRIES + 1) * TIMEOUT + 0.5
    sent = [bytes.fromhex(line) for line in sent_log.read_text().split()]
    wrong = not_sent(accepted, sent)

    print(
        f"\nserial bridge, {READS} housekeeping reads through a faulty pty link:"
        f"\n  frames to server {to_server.frames}, faulted {to_server.faulted} "
        f"{to_server.by_kind}; rejected by server {server_side.rejected}"
        f"\n  frames to client {to_client.frames}, faulted {to_client.faulted} "
        f"{to_client.by_kind}; rejected by client {client_side.rejected}"
        f"\n  client: {client_side.timeouts} timeouts, {client_side.resends} resends, "
        f"{client_side.stale} stale answers dropped; PIC client retries {pic.counters.retries}, "
        f"failures {pic.counters.failures}"
        f"\n  wrong frames accepted: {wrong}; longest read {longest * 1000:.1f} ms "
        f"(bound {bound * 1000:.0f} ms)"
    )

    assert wrong == 0, "a frame the PIC never sent was accepted"
    assert len({f[3:21] for f in accepted}) > 1, "the samples should change from second to second"
    assert pic.counters.failures == 0, "a read was not recovered"
    total = to_server.frames + to_client.frames
    assert (to_server.faulted + to_client.faulted) / total >= 0.05
    # Every faulted frame is rejected by the receiver (a fault splitting a frame in two
    # can cost two rejections, never more); nothing else is rejected.
    assert to_server.faulted <= server_side.rejected <= 2 * to_server.faulted
    assert to_client.faulted <= client_side.rejected <= 2 * to_client.faulted
    assert longest < bound, "a read hung past its timeout"


def test_bridge_reports_nak_for_an_absent_address(bridged_emulator):
    link, bus, _ = bridged_emulator
    link.enabled = False
    from hal.bus import BusNak

    with pytest.raises(BusNak):
        bus.write_read(0x41, b"\x00", 31)
    bus.write(0x40, p.mode_frame(p.Mode.DT))
    assert p.decode_housekeeping(bus.write_read(0x40, b"\x00", 31)).mode is p.Mode.DT


def test_decoder_resynchronises_after_garbage():
    counters = LinkCounters()
    decoder = FrameDecoder(counters)
    frame = encode_frame(b"\x82\x07\x00hello")
    stream = b"\x13\x37\xfe" * 200 + b"\x00" + b"\x55\x00" + frame + frame[:5] + frame + frame
    payloads = list(decoder.feed(stream))
    assert payloads == [b"\x82\x07\x00hello"] * 2
    assert counters.oversize == 1 and counters.rejected == 3
