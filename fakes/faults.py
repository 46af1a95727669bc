"""Fault injection for tests and ``adcs sim --faults SPEC``: on the bus, in the PIC and in
the sensors (ADS report §3.6, §5.5, appendix A.1.2).

A SPEC is a comma-separated list of ``kind[=value][@t]`` items; ``@t`` is the time in
seconds of the emulator's clock at which a board or sensor fault starts (0 if left out):

===================  ===========================================================
item                 fault
===================  ===========================================================
``bus=R``            a fraction ``R`` of transactions suffer one bus fault, the
                     kinds below in equal shares
``flip=R``           one bit flipped in the bytes on the wire (either direction)
``flip2=R``          two bits flipped (the checksum can miss them)
``drop=R``           one byte lost (a read is padded with the released bus, 0xFF)
``extra=R``          one spurious byte inserted
``nak=R``            the address is not acknowledged
``stretch=R``        the slave stretches the clock past the master's timeout
                     (a write is delivered first: the master cannot know)
``stuck=R``          the bus hangs (SDA held low) for 1-4 transactions
``seed=N``           seed of the bus-fault draws (default 0)
``pic-reset@t``      the PIC resets in the middle of the next transaction
``seu=mode|alg@t``   a single-event upset flips one bit of a PIC state byte
``adc-stuck=C@t``    the ADC returns code ``C`` for every conversion
``mux-dead=1|2@t``   a multiplexer dies (1: sun sensors, 2: thermistors)
``ref-failed=R@t``   the reference ``1v22`` or ``2v5`` reads 0 V
``coil-open=x@t``    coil x, y or z goes open
``sun-dead=N@t``     sun sensor N (1-6) gives no output
``sun-drift=N:G@t``  sun sensor N loses sensitivity, a fraction ``G`` per hour
``mag-stuck=A@t``    magnetometer axis A (a, b or c) freezes at its present output
``mag-drift=A:G@t``  magnetometer axis A's sensitivity changes by ``G`` per hour
===================  ===========================================================
"""

from __future__ import annotations

import random
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from hal.bus import BusNak, BusTimeout, I2CBus
from hal.icd import protocol as p
from hal.pic.emulator import PicEmulator

CORRUPTIONS = ("flip", "flip2", "drop", "extra")  # the bytes change on the wire
BUS_FAULTS = (*CORRUPTIONS, "nak", "stretch", "stuck")
BOARD_FAULTS = (
    "pic-reset",
    "seu",
    "adc-stuck",
    "mux-dead",
    "ref-failed",
    "coil-open",
    "sun-dead",
    "sun-drift",
    "mag-stuck",
    "mag-drift",
)
AXES = {"a": 0, "b": 1, "c": 2, "x": 0, "y": 1, "z": 2}


class FaultSpecError(ValueError):
    """A fault specification that names no fault or carries a bad value."""


@dataclass(frozen=True)
class TimedFault:
    kind: str
    value: str
    at_s: float


@dataclass(frozen=True)
class FaultSpec:
    """A parsed SPEC: bus-fault rates per kind, and board/sensor faults in time order."""

    rates: dict[str, float] = field(default_factory=dict)
    timed: tuple[TimedFault, ...] = ()
    seed: int = 0

    @property
    def bus_rate(self) -> float:
        return sum(self.rates.values())

    @classmethod
    def parse(cls, text: str) -> FaultSpec:
        rates: dict[str, float] = {}
        timed: list[TimedFault] = []
        seed = 0
        for item in filter(None, (s.strip() for s in text.split(","))):
            head, _, at = item.partition("@")
            kind, _, value = head.partition("=")
            kind = kind.strip().lower()
            try:
                at_s = float(at) if at else 0.0
            except ValueError:
                raise FaultSpecError(f"{item!r}: time {at!r} is not a number") from None
            if kind == "seed":
                seed = _int(item, value)
            elif kind == "bus":
                rate = _rate(item, value)
                for k in BUS_FAULTS:
                    rates[k] = rates.get(k, 0.0) + rate / len(BUS_FAULTS)
            elif kind in BUS_FAULTS:
                rates[kind] = rates.get(kind, 0.0) + _rate(item, value)
            elif kind in BOARD_FAULTS:
                _check_board_value(item, kind, value)
                timed.append(TimedFault(kind, value, at_s))
            else:
                known = ", ".join(("bus", "seed", *BUS_FAULTS, *BOARD_FAULTS))
                raise FaultSpecError(f"{item!r}: unknown fault {kind!r} (known: {known})")
        if sum(rates.values()) > 1.0:
            raise FaultSpecError(f"bus fault rates add up to {sum(rates.values())} > 1")
        return cls(rates, tuple(sorted(timed, key=lambda f: f.at_s)), seed)


def _rate(item: str, value: str) -> float:
    try:
        rate = float(value)
    except ValueError:
        raise FaultSpecError(f"{item!r}: rate {value!r} is not a number") from None
    if not 0.0 <= rate <= 1.0:
        raise FaultSpecError(f"{item!r}: a rate is a fraction 0-1, got {rate}")
    return rate


def _int(item: str, value: str) -> int:
    try:
        return int(value)
    except ValueError:
        raise FaultSpecError(f"{item!r}: {value!r} is not an integer") from None


def _axis(item: str, value: str) -> int:
    if value.lower() not in AXES:
        raise FaultSpecError(f"{item!r}: axis {value!r} is not a, b or c (x, y or z)")
    return AXES[value.lower()]


def _sensor(item: str, value: str, count: int) -> int:
    n = _int(item, value)
    if not 1 <= n <= count:
        raise FaultSpecError(f"{item!r}: sensor {n} outside 1-{count}")
    return n - 1


def _drift(item: str, value: str) -> tuple[str, float]:
    which, sep, rate = value.partition(":")
    if not sep:
        raise FaultSpecError(f"{item!r}: expected SENSOR:FRACTION_PER_HOUR")
    try:
        return which, float(rate)
    except ValueError:
        raise FaultSpecError(f"{item!r}: drift {rate!r} is not a number") from None


def _check_board_value(item: str, kind: str, value: str) -> None:
    if kind == "seu" and value not in ("", "mode", "alg"):
        raise FaultSpecError(f"{item!r}: an SEU hits the mode or alg byte")
    if kind == "adc-stuck" and not 0 <= _int(item, value) <= 4095:
        raise FaultSpecError(f"{item!r}: an ADC code is 0-4095")
    if kind == "mux-dead" and value not in ("1", "2"):
        raise FaultSpecError(f"{item!r}: multiplexer 1 or 2")
    if kind == "ref-failed" and value not in ("1v22", "2v5"):
        raise FaultSpecError(f"{item!r}: reference 1v22 or 2v5")
    if kind == "coil-open":
        _axis(item, value)
    if kind == "sun-dead":
        _sensor(item, value, 6)
    if kind == "mag-stuck":
        _axis(item, value)
    if kind in ("sun-drift", "mag-drift"):
        which, _ = _drift(item, value)
        _sensor(item, which, 6) if kind == "sun-drift" else _axis(item, which)


# --- board and sensor faults ---------------------------------------------------------------


class BoardFaults:
    """Applies the timed faults of a spec to an emulated board when their time comes."""

    def __init__(self, emulator: PicEmulator, timed: tuple[TimedFault, ...]) -> None:
        self.emulator = emulator
        self.pending = list(timed)
        self.applied: list[tuple[float, TimedFault]] = []
        self.reset_armed = False
        self._drifts: list[tuple[object, float, float]] = []  # (sensor, per-hour, start)

    def apply_due(self, now: float) -> None:
        while self.pending and self.pending[0].at_s <= now:
            fault = self.pending.pop(0)
            self._apply(fault, now)
            self.applied.append((now, fault))
        for sensor, per_hour, start in self._drifts:
            sensor.gain = max(0.0, 1.0 + per_hour * (now - start) / 3600.0)

    def _apply(self, f: TimedFault, now: float) -> None:
        fw = self.emulator.firmware
        analog = fw.analog
        if f.kind == "pic-reset":
            self.reset_armed = True
        elif f.kind == "seu":
            fw.inject_upset(f.value or "mode", bit=1)
        elif f.kind == "adc-stuck":
            fw.adc.stuck_at = int(f.value)
        elif f.kind == "mux-dead":
            (fw.sun_mux if f.value == "1" else fw.temp_mux).dead = True
        elif f.kind == "ref-failed":
            analog.references[f.value].failed_v = 0.0
        elif f.kind == "coil-open":
            fw.coils.open_coil[AXES[f.value]] = True
        elif f.kind == "sun-dead":
            analog.sun[int(f.value) - 1].dead = True
        elif f.kind == "mag-stuck":
            axis = AXES[f.value]
            bridge = analog.magnetometer[axis]
            bridge.stuck_v = float(analog.magnetometer_volts(axis, fw.set_reset.strap, 1)[0])
        elif f.kind == "sun-drift":
            which, rate = _drift(f.kind, f.value)
            self._drifts.append((analog.sun[int(which) - 1], rate, now))
        elif f.kind == "mag-drift":
            which, rate = _drift(f.kind, f.value)
            self._drifts.append((analog.magnetometer[AXES[which]], rate, now))

    def reset_in_transaction(self) -> bool:
        """True once, for the transaction in which the armed PIC reset strikes."""
        if not self.reset_armed:
            return False
        self.reset_armed = False
        self.emulator.firmware.reset("power glitch in mid-transaction")
        return True


# --- bus faults ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Injection:
    """One injected bus fault. ``effective``: the bytes (or the outcome) changed."""

    index: int
    direction: str  # "write", "request" (the module byte of a read), "answer" or "bus"
    kind: str
    effective: bool
    # What became of a corrupted write the slave acknowledged (the master cannot see it):
    # "rejected" (the slave's error bit 13 reports it) or "taken" (it passed the slave's
    # checks); "" for every other fault.
    silent: str = ""


def corrupt(data: bytes, kind: str, rng: random.Random) -> bytes:
    """``data`` as the other end receives it after a ``kind`` fault."""
    b = bytearray(data)
    if kind == "flip":
        i = rng.randrange(len(b) * 8)
        b[i // 8] ^= 1 << (i % 8)
    elif kind == "flip2":
        i, j = rng.sample(range(len(b) * 8), 2)
        b[i // 8] ^= 1 << (i % 8)
        b[j // 8] ^= 1 << (j % 8)
    elif kind == "drop":
        del b[rng.randrange(len(b))]
    elif kind == "extra":
        b.insert(rng.randrange(len(b) + 1), rng.randrange(256))
    return bytes(b)


class FaultyBus(I2CBus):
    """An :class:`I2CBus` in front of another, injecting the faults of a :class:`FaultSpec`.

    Every injection is logged in :attr:`log` (and counted by kind in :attr:`counts`);
    :attr:`true_answers` keeps the last answers the slave really sent, so a test can check
    that whatever the master accepted was sent by the slave.
    """

    def __init__(
        self,
        inner: I2CBus,
        spec: FaultSpec,
        board: BoardFaults | None = None,
        clock: Callable[[], float] | None = None,
    ) -> None:
        self.inner = inner
        self.spec = spec
        self.board = board
        self.clock = clock
        self.rng = random.Random(spec.seed)
        self._kinds = list(spec.rates)
        self._cumulative = []
        total = 0.0
        for kind in self._kinds:
            total += spec.rates[kind]
            self._cumulative.append(total)
        self.transactions = 0
        self.log: list[Injection] = []
        self.counts: Counter[str] = Counter()
        self.true_answers: deque[bytes] = deque(maxlen=16)
        self._stuck_for = 0
        self._taken: int | None = None  # the log entry of a corrupted write just taken
        self._answer_sent: bytes | None = None
        self.rejection_reports: Counter[str] = Counter()
        self._report_pending = False
        self._rejections_seen = 0

    def _draw(self) -> str | None:
        x = self.rng.random()
        for kind, edge in zip(self._kinds, self._cumulative, strict=True):
            if x < edge:
                return kind
        return None

    def _record(self, direction: str, kind: str, effective: bool = True, silent: str = "") -> None:
        self.log.append(Injection(self.transactions, direction, kind, effective, silent))
        if effective:
            self.counts[kind] += 1

    def _slave_rejections(self) -> int:
        return self.board.emulator.frames_rejected if self.board is not None else 0

    def _begin(self) -> str | None:
        self.transactions += 1
        if self.board is not None and self.clock is not None:
            self.board.apply_due(self.clock())
        if self._stuck_for:
            self._stuck_for -= 1
            self._refuse("bus", "stuck")
        kind = self._draw()
        if kind == "stuck":
            self._stuck_for = self.rng.randrange(0, 4)
        return kind

    def _refuse(self, direction: str, kind: str) -> None:
        """The transaction ends in a NAK or a hung bus, before the slave sees it."""
        self._record(direction, kind)
        if kind == "nak":
            raise BusNak("address not acknowledged")
        raise BusTimeout("bus stuck: SDA held low")

    def write(self, addr7: int, data: bytes) -> None:
        kind = self._begin()
        if kind in ("nak", "stuck"):
            self._refuse("write", kind)
        if self.board is not None and self.board.reset_in_transaction():
            self._record("write", "pic-reset")
            raise BusNak("the slave stopped acknowledging in mid-frame (reset)")
        wire = corrupt(data, kind, self.rng) if kind in CORRUPTIONS else bytes(data)
        before = self._slave_rejections()
        try:
            self.inner.write(addr7, wire)
        except BusNak:
            if wire != bytes(data):
                self._record("write", kind)
            raise
        finally:
            self._reclassify_taken(before)
            self._follow_reports(False)
        if wire != bytes(data):
            taken = self._slave_rejections() == before
            self._record("write", kind, silent="taken" if taken else "rejected")
            if taken:
                self._taken = len(self.log) - 1
            return
        if kind == "stretch":
            self._record("write", kind)
            raise BusTimeout("clock stretched past the timeout")

    def _reclassify_taken(self, rejections_before: int) -> None:
        """A corrupted write the slave took is caught after all when the write that
        follows it is rejected (the PIC compares consecutive reference copies)."""
        if self._taken is not None and self._slave_rejections() != rejections_before:
            self.log[self._taken] = replace(self.log[self._taken], silent="rejected")
        self._taken = None

    def _follow_reports(self, carried: bool) -> None:
        """The oracle of error bit 13: each time the slave has a rejection to report, did
        a housekeeping answer carrying the bit reach the master intact ("reported") before
        the slave cleared it ("lost")? Rejections before one report are one report."""
        if self.board is None:
            return
        emulator = self.board.emulator
        if carried and self._report_pending:
            self.rejection_reports["reported"] += 1
            self._report_pending = False
        if emulator.frames_rejected != self._rejections_seen:
            self._rejections_seen = emulator.frames_rejected
            self._report_pending = True
        if self._report_pending and not emulator.firmware.i2c_error:
            self.rejection_reports["lost"] += 1
            self._report_pending = False

    def write_read(self, addr7: int, data: bytes, n: int) -> bytes:
        self._taken = None  # a read ends the run of writes the slave compares
        self._answer_sent = None
        delivered = None
        try:
            delivered = self._write_read(addr7, data, n)
            return delivered
        finally:
            sent = self._answer_sent
            carried = (
                sent is not None
                and delivered == sent
                and data == p.read_request(p.Module.HOUSEKEEPING)
                and bool(sent[2] & int(p.ErrorFlags.I2C) >> 8)
            )
            self._follow_reports(carried)

    def _write_read(self, addr7: int, data: bytes, n: int) -> bytes:
        kind = self._begin()
        if kind in ("nak", "stuck"):
            self._refuse("request", kind)
        direction = "answer"
        if kind in CORRUPTIONS and self.rng.random() < 1 / 3:
            direction = "request"
            wire = corrupt(data, kind, self.rng)
            self._record(direction, kind, wire != bytes(data))
            data = wire
        answer = self.inner.write_read(addr7, data, n)  # a rejected request NAKs here
        if direction == "request":
            return answer
        self.true_answers.append(answer)
        self._answer_sent = answer
        if self.board is not None and self.board.reset_in_transaction():
            self._record("answer", "pic-reset")
            cut = self.rng.randrange(1, n)
            return answer[:cut] + b"\xff" * (n - cut)
        if kind == "stretch":
            self._record("answer", kind)
            raise BusTimeout("clock stretched past the timeout")
        if kind in CORRUPTIONS:
            wire = corrupt(answer, kind, self.rng)
            wire = (wire + b"\xff" * n)[:n]  # the master clocks exactly n bytes
            self._record("answer", kind, wire != answer)
            return wire
        return answer

    def close(self) -> None:
        self.inner.close()


def faulty_sim_bus(bus, spec: FaultSpec) -> FaultyBus:
    """``sim://`` (a :class:`fakes.simbus.SimBus`) behind the faults of ``spec``."""
    board = BoardFaults(bus.emulator, spec.timed)
    return FaultyBus(bus, spec, board, bus.clock)
