"""Serial bridge: I²C transactions carried over a serial line to an emulated PIC.

Used for hardware-in-the-loop runs: the flight software on one computer opens
``serial:///dev/ttyUSB0``; ``adcs pic-emulator --serial PORT`` on another serves the
emulated attitude board. The link is assumed to lose, add and flip bytes.

Link frame (before COBS, then a 0x00 delimiter)::

    request   kind  seq  addr7  n_read  data…          crc16
    response  kind  seq  status data…                  crc16      (kind | 0x80)

* COBS keeps 0x00 out of the frame body, so a receiver resynchronises on the next 0x00
  after any garbage.
* CRC-16/CCITT-FALSE (``crcmod``), big-endian, over everything before it. It detects every
  error of up to three bits in frames this short and every burst of up to 16 bits.
* ``seq`` is echoed in the response: a late answer to an attempt that already timed out is
  recognised and dropped, never taken for the answer to a newer request.
* ``status`` carries what happened on the far bus: OK, NAK, TIMEOUT, BAD_REQUEST, or
  LINK_CRC (the server received a corrupted request, and asks for a resend).
* Recovery does not wait for timeouts where it need not: a server that rejects a frame
  answers LINK_CRC at once (with the request's kind and sequence number when they
  survived, else kind ``LINK_ERROR`` and sequence 0xFF), and a client that rejects a
  corrupted answer resends at once. Only a lost delimiter costs a full timeout. Writes
  may therefore execute twice; every write of Appendix G sets a value, so that is harmless.
* A lost port (a USB adapter unplugged: ``SerialException``, EIO) is a bus failure, not
  the end of either side: the client raises :class:`LinkLost` (a :class:`BusTimeout`) and
  reopens the port at the next transaction; the server waits for the port to come back.
"""

from __future__ import annotations

import enum
import logging
import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from urllib.parse import SplitResult

import crcmod.predefined
import serial
from cobs import cobs

from hal.bus import (
    BusError,
    BusNak,
    BusTimeout,
    BusUrlError,
    I2CBus,
    check_address,
    query_float,
)

crc16 = crcmod.predefined.mkCrcFun("crc-ccitt-false")
log = logging.getLogger("adcs.bridge")

DELIMITER = b"\x00"
MAX_FRAME = 300  # bytes of decoded frame; anything longer is garbage


class Kind(enum.IntEnum):
    WRITE = 0x01
    WRITE_READ = 0x02
    STATS = 0x03


RESPONSE_BIT = 0x80
LINK_ERROR = 0xFF  # response kind when the server cannot tell which request was corrupted
UNKNOWN_SEQ = 0xFF


class Status(enum.IntEnum):
    OK = 0
    NAK = 1
    TIMEOUT = 2
    BAD_REQUEST = 3
    LINK_CRC = 4


class LinkLost(BusTimeout):
    """The serial port itself failed or is gone; it is reopened at the next transaction."""


PortOpener = Callable[[], serial.SerialBase]


class BridgeError(BusError):
    """The bridge server refused a request as malformed (a bug on one side)."""


def encode_frame(payload: bytes) -> bytes:
    """COBS-encode ``payload`` + CRC-16 and append the delimiter."""
    return cobs.encode(payload + crc16(payload).to_bytes(2, "big")) + DELIMITER


@dataclass
class LinkCounters:
    """What a receiver has rejected on the link, and how it recovered."""

    frames_ok: int = 0
    crc_errors: int = 0
    cobs_errors: int = 0
    oversize: int = 0
    runts: int = 0
    stale: int = 0  # valid frames answering an older request
    timeouts: int = 0
    resends: int = 0
    nak: int = 0

    @property
    def rejected(self) -> int:
        return self.crc_errors + self.cobs_errors + self.oversize + self.runts


class FrameDecoder:
    """Splits a byte stream on delimiters and yields the payloads whose CRC holds."""

    def __init__(
        self, counters: LinkCounters, on_reject: Callable[[bytes | None], None] | None = None
    ) -> None:
        self._buffer = bytearray()
        self._overflow = False
        self.counters = counters
        self.on_reject = on_reject

    def feed(self, chunk: bytes) -> Iterator[bytes]:
        for byte in chunk:
            if byte != 0:
                if len(self._buffer) < MAX_FRAME + 3:
                    self._buffer.append(byte)
                else:
                    self._overflow = True
                continue
            raw, overflow = bytes(self._buffer), self._overflow
            self._buffer.clear()
            self._overflow = False
            if overflow:
                self.counters.oversize += 1
                self._rejected(None)
                continue
            if not raw:
                continue  # back-to-back delimiters carry nothing
            payload = self._decode(raw)
            if payload is not None:
                self.counters.frames_ok += 1
                yield payload

    def _decode(self, raw: bytes) -> bytes | None:
        try:
            frame = cobs.decode(raw)
        except cobs.DecodeError:
            self.counters.cobs_errors += 1
            self._rejected(None)
            return None
        if len(frame) < 5:  # kind, seq, one more byte, crc16
            self.counters.runts += 1
            self._rejected(frame)
            return None
        payload, crc = frame[:-2], int.from_bytes(frame[-2:], "big")
        if crc16(payload) != crc:
            self.counters.crc_errors += 1
            self._rejected(payload)
            return None
        return payload

    def _rejected(self, frame: bytes | None) -> None:
        if self.on_reject is not None:
            self.on_reject(frame if frame is not None and len(frame) >= 2 else None)


class BridgeBus(I2CBus):
    """Client end of the bridge: an :class:`I2CBus` whose transactions cross a serial line.

    Each attempt waits ``timeout`` seconds for its answer; a lost, corrupted or refused
    frame is resent up to ``retries`` times with a new sequence number. A NAK or a far-side
    timeout is the slave's answer and is raised at once.
    """

    def __init__(
        self,
        port: serial.SerialBase | None,
        timeout: float = 0.05,
        retries: int = 3,
        reopen: PortOpener | None = None,
    ) -> None:
        self.port = port  # None: lost (or not there at start), reopened when asked
        self.timeout = timeout
        self.retries = retries
        self.reopen = reopen
        self.counters = LinkCounters()
        self.link_losses = 0
        self.reopens = 0
        self._decoder = FrameDecoder(self.counters)
        self._seq = 0

    def _port(self) -> serial.SerialBase:
        if self.port is None:
            if self.reopen is None:
                raise LinkLost("serial port lost and no way to reopen it")
            try:
                self.port = self.reopen()
            except (serial.SerialException, OSError, ValueError) as exc:
                raise LinkLost(f"serial port not available: {exc}") from None
            self.reopens += 1
            log.warning("serial port %s open", getattr(self.port, "port", ""))
            self._decoder = FrameDecoder(self.counters)
        return self.port

    def _lost(self, exc: Exception) -> LinkLost:
        self.link_losses += 1
        log.error("serial link lost: %s", exc)
        port, self.port = self.port, None
        try:
            if port is not None:
                port.close()
        except (serial.SerialException, OSError):
            pass
        return LinkLost(f"serial link lost: {exc}")

    def write(self, addr7: int, data: bytes) -> None:
        check_address(addr7)
        self._transact(Kind.WRITE, bytes([addr7, 0]) + bytes(data))

    def write_read(self, addr7: int, data: bytes, n: int) -> bytes:
        check_address(addr7)
        if not 0 < n <= 255:
            raise ValueError(f"read length {n} outside 1-255")
        reply = self._transact(Kind.WRITE_READ, bytes([addr7, n]) + bytes(data))
        if len(reply) != n:
            raise BridgeError(f"bridge answered {len(reply)} bytes to a read of {n}")
        return reply

    def server_stats(self) -> LinkCounters:
        """The far side's link counters (what it rejected from us)."""
        reply = self._transact(Kind.STATS, b"\x00\x00")
        return LinkCounters(*struct.unpack(f"<{len(_STATS_FIELDS)}I", reply))

    def close(self) -> None:
        if self.port is not None:
            self.port.close()

    def _transact(self, kind: Kind, body: bytes) -> bytes:
        port = self._port()
        for attempt in range(self.retries + 1):
            if attempt:
                self.counters.resends += 1
            self._seq = (self._seq + 1) & 0xFF
            seq = self._seq
            try:
                port.write(encode_frame(bytes([kind, seq]) + body))
                port.flush()
                reply = self._await_reply(port, kind, seq)
            except (serial.SerialException, OSError) as exc:
                raise self._lost(exc) from None
            if reply is None:
                continue
            status, data = reply
            if status is Status.OK:
                return data
            if status is Status.NAK:
                self.counters.nak += 1
                raise BusNak("slave did not acknowledge (reported by the bridge)")
            if status is Status.TIMEOUT:
                raise BusTimeout("transaction timed out on the far bus (reported by the bridge)")
            if status is Status.BAD_REQUEST:
                raise BridgeError("bridge server rejected the request as malformed")
            # LINK_CRC: the server saw our frame corrupted; send it again.
        raise BusTimeout(
            f"serial bridge: no valid answer after {self.retries + 1} attempts "
            f"of {self.timeout * 1000:.0f} ms"
        )

    def _await_reply(
        self, port: serial.SerialBase, kind: Kind, seq: int
    ) -> tuple[Status, bytes] | None:
        deadline = time.monotonic() + self.timeout
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.counters.timeouts += 1
                return None
            port.timeout = remaining
            chunk = port.read(max(1, port.in_waiting))
            rejected = self.counters.rejected
            for payload in self._decoder.feed(chunk):
                if payload[0] == LINK_ERROR and len(payload) == 3:
                    return None  # the server saw a corrupted request: ours, most likely
                if (
                    len(payload) < 3
                    or payload[0] != (kind | RESPONSE_BIT)
                    or payload[1] != seq
                    or payload[2] not in Status._value2member_map_
                ):
                    self.counters.stale += 1
                    continue
                status = Status(payload[2])
                if status is Status.LINK_CRC:
                    return None  # the server saw this request corrupted: resend now
                return status, payload[3:]
            if self.counters.rejected != rejected:
                return None  # our answer arrived corrupted: ask again now


_STATS_FIELDS = tuple(f for f in asdict(LinkCounters()))


class SlaveDevice:
    """What the bridge server forwards to: an I²C slave seen from the bus side."""

    def i2c_write(self, data: bytes) -> bool:
        """Handle a master write; False means the slave NAKed."""
        raise NotImplementedError

    def i2c_write_read(self, data: bytes, n: int) -> bytes | None:
        """Handle a write + repeated start + read of ``n`` bytes; None means NAK."""
        raise NotImplementedError


class BridgeServer:
    """Far end of the bridge: decodes requests and forwards them to slave devices.

    ``devices`` maps 7-bit addresses to slaves; any other address is NAKed like on a real
    bus. ``on_idle`` is called between reads so the emulated firmware can run its clock.
    """

    def __init__(
        self,
        port: serial.SerialBase,
        devices: dict[int, SlaveDevice],
        on_idle: Callable[[], None] | None = None,
        reopen: PortOpener | None = None,
        reopen_every_s: float = 0.5,
    ) -> None:
        self.port = port
        self.devices = devices
        self.on_idle = on_idle
        self.reopen = reopen
        self.reopen_every_s = reopen_every_s
        self.counters = LinkCounters()
        self.link_losses = 0
        self.reopens = 0
        self._decoder = FrameDecoder(self.counters, on_reject=self._ask_resend)
        self._running = True

    def stop(self) -> None:
        self._running = False

    def serve_forever(self, poll: float = 0.01) -> None:
        """Serve until :meth:`stop`. A lost port is waited for (reopened every
        ``reopen_every_s``) while the emulated board keeps running; without ``reopen``
        the server returns."""
        self.port.timeout = poll
        while self._running:
            try:
                chunk = self.port.read(max(1, self.port.in_waiting))
                for payload in self._decoder.feed(chunk):
                    self.port.write(self.handle(payload))
            except (serial.SerialException, OSError) as exc:
                self.link_losses += 1
                log.error("serial link lost (%s); waiting for the port", exc)
                try:
                    self.port.close()
                except (serial.SerialException, OSError):
                    pass
                if self.reopen is None or not self._wait_for_port(poll):
                    return
            if self.on_idle is not None:
                self.on_idle()

    def _wait_for_port(self, poll: float) -> bool:
        while self._running:
            try:
                self.port = self.reopen()  # type: ignore[misc]
            except (serial.SerialException, OSError, ValueError):
                if self.on_idle is not None:
                    self.on_idle()
                time.sleep(self.reopen_every_s)
                continue
            self.port.timeout = poll
            self.reopens += 1
            log.warning("serial link back")
            self._decoder = FrameDecoder(self.counters, on_reject=self._ask_resend)
            return True
        return False

    def _ask_resend(self, corrupted: bytes | None) -> None:
        """A request was rejected on the link and is not executed. Ask for a resend at
        once: by its kind and sequence number when they look intact, else anonymously."""
        if corrupted is not None and corrupted[0] in Kind._value2member_map_:
            header = bytes([corrupted[0] | RESPONSE_BIT, corrupted[1]])
        else:
            header = bytes([LINK_ERROR, UNKNOWN_SEQ])
        self.port.write(encode_frame(header + bytes([Status.LINK_CRC])))

    def handle(self, payload: bytes) -> bytes:
        """Execute one request payload and return the encoded response frame."""
        kind, seq = payload[0], payload[1]

        def reply(status: Status, data: bytes = b"") -> bytes:
            return encode_frame(bytes([kind | RESPONSE_BIT, seq, status]) + data)

        if kind == Kind.STATS:
            values = [getattr(self.counters, f) for f in _STATS_FIELDS]
            return reply(Status.OK, struct.pack(f"<{len(values)}I", *values))
        if kind not in (Kind.WRITE, Kind.WRITE_READ) or len(payload) < 4:
            return reply(Status.BAD_REQUEST)
        addr7, n_read, data = payload[2], payload[3], payload[4:]
        device = self.devices.get(addr7)
        if device is None:
            return reply(Status.NAK)
        if kind == Kind.WRITE:
            return reply(Status.OK if device.i2c_write(data) else Status.NAK)
        if n_read == 0:
            return reply(Status.BAD_REQUEST)
        answer = device.i2c_write_read(data, n_read)
        if answer is None:
            return reply(Status.NAK)
        return reply(Status.OK, bytes(answer))


def open_url(parts: SplitResult, query: dict[str, list[str]], **context: object) -> BridgeBus:
    """``serial:///dev/ttyUSB0?baud=115200&timeout=0.05&retries=3``
    (:func:`hal.bus.open_bus`). A port missing at start is a lost link like any other:
    it is opened at the first transaction, and reopened whenever it is lost."""
    port = parts.path or parts.netloc
    if not port:
        raise BusUrlError(f"{parts.geturl()!r}: expected serial:///dev/ttyUSB0?baud=115200")
    baud = int(query_float(query, "baud", 115200))
    timeout = query_float(query, "timeout", 0.05)
    retries = int(query_float(query, "retries", 3))

    def opener() -> serial.Serial:
        return serial.Serial(port, baudrate=baud, timeout=0)

    return BridgeBus(None, timeout, retries, reopen=opener)
