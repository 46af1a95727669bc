"""The OBC's side of Appendix G: talks to the attitude PIC over any :class:`hal.I2CBus`.

Every read is checked (checksum, length, contents) by :mod:`hal.icd.protocol`; data from a
frame that fails is never returned. The 8-bit checksum misses errors that compensate (two
flips of one bit position in different bytes, opposite ways), so a read is also repeated
until two checked frames agree, bit for bit (repetition, ADS report appendix A.1.2): a
corrupted frame that passes the checksum would have to be corrupted identically twice.
A write carries no answer, so each reference is written twice in a row and the PIC keeps
flying it only when the copies agree (:mod:`hal.pic.emulator`); a copy rejected or different is
reported by error bit 13 in the next housekeeping frame. Mode and algONOFF writes are
verified by reading back (the next housekeeping frame, module 4).
Each operation is tried a bounded number of times, every failure is counted (the counters
go into housekeeping), and when the bus stays bad :class:`PicUnavailable` says what the
last failure was.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from hal.bus import BusError, I2CBus
from hal.icd import protocol as p

T = TypeVar("T")


class PicUnavailable(Exception):
    """The PIC did not answer correctly within the allowed attempts."""


@dataclass
class BusCounters:
    """Bus health as the OBC sees it; stored with every housekeeping record."""

    transactions: int = 0
    checksum_errors: int = 0
    frame_errors: int = 0
    bus_errors: int = 0
    retries: int = 0
    failures: int = 0  # operations that exhausted their attempts
    disagreements: int = 0  # checked frames outvoted by two that agreed
    unconfirmed: int = 0  # checked frames left unused: no second read agreed in time
    pic_rejections: int = 0  # answers in which the PIC reports a frame it rejected (bit 13)
    alg_onoff_restored: int = 0  # algONOFF found changed after a mode write, and rewritten

    def as_dict(self) -> dict[str, int]:
        """The counters by name (``dataclasses.asdict`` without its deep copy)."""
        return dict(vars(self))


def _without_i2c_bit(raw: bytes) -> bytes:
    """A housekeeping frame as two reads of one PIC second must agree on it: the PIC clears
    error bit 13 (ERROR 2, bit 5) once two answers have carried it, so a read after those
    may lack it; the checksum, already verified, is left out with it."""
    return raw[:2] + bytes([raw[2] & ~(int(p.ErrorFlags.I2C) >> 8) & 0xFF]) + raw[3:-1]


class PicClient:
    """Appendix G master: housekeeping, mode, reference and algONOFF."""

    def __init__(
        self,
        bus: I2CBus,
        address: int = p.PIC_ADDRESS_7BIT,
        attempts: int = 3,
        agreeing_reads: int = 2,
        reference_copies: int = 2,
    ) -> None:
        if attempts < 1:
            raise ValueError(f"attempts must be at least 1, got {attempts}")
        if agreeing_reads not in (1, 2):
            raise ValueError(f"agreeing_reads must be 1 or 2, got {agreeing_reads}")
        if reference_copies not in (1, 2):
            raise ValueError(f"reference_copies must be 1 or 2, got {reference_copies}")
        self.bus = bus
        self.address = address
        self.attempts = attempts
        self.agreeing_reads = agreeing_reads
        self.reference_copies = reference_copies
        self.counters = BusCounters()
        self.alg_onoff = p.ALG_ONOFF_DEFAULT  # what the PIC should hold (last set here)

    def _attempt(self, operation: Callable[[], T]) -> T:
        """One transaction; a failure is counted by its kind and raised."""
        self.counters.transactions += 1
        try:
            return operation()
        except p.ChecksumError:
            self.counters.checksum_errors += 1
            raise
        except p.ProtocolError:
            self.counters.frame_errors += 1
            raise
        except BusError:
            self.counters.bus_errors += 1
            raise

    def _with_retries(self, what: str, operation: Callable[[], T]) -> T:
        last: Exception | None = None
        for attempt in range(self.attempts):
            if attempt:
                self.counters.retries += 1
            try:
                return self._attempt(operation)
            except (p.ProtocolError, BusError) as exc:
                last = exc
        self.counters.failures += 1
        raise PicUnavailable(f"{what} failed {self.attempts} times; last error: {last}") from last

    def _agreed_read(
        self,
        what: str,
        decode: Callable[[bytes], T],
        module: p.Module,
        key: Callable[[bytes], bytes] = bytes,
        on_checked: Callable[[T], None] = lambda value: None,
    ) -> tuple[T, bytes]:
        """Read ``module`` until ``agreeing_reads`` checked frames agree (their ``key``
        is equal); a frame outvoted that way counts as a disagreement. Returns the first
        of the agreeing frames. ``attempts`` failed reads end it. ``on_checked`` sees every
        frame that passed the checks, used or not."""
        if self.agreeing_reads == 1:
            value, raw = self._with_retries(what, lambda: self._decoded(decode, module))
            on_checked(value)
            return value, raw
        seen: dict[bytes, tuple[T, bytes]] = {}
        checked: dict[bytes, T] = {}  # frames as received that passed every check
        failed = 0
        last: Exception | None = None
        reads = 0
        while failed < self.attempts and len(seen) <= self.attempts:
            if reads >= 2:  # beyond the pair every read makes
                self.counters.retries += 1
            reads += 1
            try:
                value, raw = self._attempt(lambda: self._decoded(decode, module, checked))
            except (p.ProtocolError, BusError) as exc:
                failed += 1
                last = exc
                continue
            on_checked(value)
            if key(raw) in seen:
                self.counters.disagreements += len(seen) - 1
                return seen[key(raw)]
            seen[key(raw)] = (value, raw)
            checked[raw] = value
        self.counters.unconfirmed += len(seen)
        self.counters.failures += 1
        reason = f"last error: {last}" if last else f"{len(seen)} checked frames disagreed"
        raise PicUnavailable(f"{what}: no two reads agreed; {reason}") from last

    def _decoded(
        self, decode: Callable[[bytes], T], module: p.Module, checked: dict[bytes, T] | None = None
    ) -> tuple[T, bytes]:
        raw = self._read(module)
        if checked and raw in checked:  # the very bytes of a frame that passed: same value
            return checked[raw], raw
        return decode(raw), raw

    def _read(self, module: p.Module) -> bytes:
        return self.bus.write_read(
            self.address, p.read_request(module), p.read_response_length(module)
        )

    def read_housekeeping(self) -> p.Housekeeping:
        """Module 0: mode, error vector and the 18 raw samples."""
        return self.read_housekeeping_raw()[0]

    def read_housekeeping_raw(self) -> tuple[p.Housekeeping, bytes]:
        """Module 0, also returning the 31 bytes as received (for the housekeeping store)."""
        # A report of a rejected frame counts from any frame that passed the checks, the one
        # used or not (the PIC may set the bit between two reads), once per read.
        reported: list[bool] = []

        def note(hk: p.Housekeeping) -> None:
            reported.append(p.ErrorFlags.I2C in hk.error)

        try:
            return self._agreed_read(
                "housekeeping read",
                p.decode_housekeeping,
                p.Module.HOUSEKEEPING,
                _without_i2c_bit,
                note,
            )
        finally:
            if any(reported):
                self.counters.pic_rejections += 1

    def read_alg_onoff(self) -> p.AlgOnOff:
        """Module 4: the algONOFF vector in force on the PIC."""
        value, _ = self._agreed_read(
            "algONOFF read", p.decode_alg_onoff_response, p.Module.READ_ALGONOFF
        )
        return value

    def set_mode(self, mode: p.Mode) -> None:
        """Module 3. The next housekeeping frame shows whether the PIC took it. Two bit
        flips that pass the checksum can turn a mode frame into a module-1 frame (3 → 1 in
        the module byte), so algONOFF is read back after every mode write and restored when
        it is not what this client last set (the default after a reset)."""
        frame = p.mode_frame(mode)
        self._with_retries(
            f"mode write {p.Mode(mode).name}", lambda: self.bus.write(self.address, frame)
        )
        if self.read_alg_onoff() != self.alg_onoff:
            self.counters.alg_onoff_restored += 1
            self.set_alg_onoff(self.alg_onoff)

    def set_reference(self, reference: p.Reference) -> p.Reference:
        """Module 2: error quaternion and rate for the PIC's control law, written
        ``reference_copies`` times in a row (the PIC compares the copies). Returns the
        reference as the PIC decodes it: module 2's int16 rounding (a rate LSB of 1e-5
        rad/s is 3.6e-9 N·m of the wheel law's damping, as much as the torque itself)."""
        frame = p.reference_frame(reference)
        for _ in range(self.reference_copies):
            self._with_retries("reference write", lambda: self.bus.write(self.address, frame))
        return p.decode_reference(frame[1:-1])  # module, payload, checksum

    def set_alg_onoff(self, value: p.AlgOnOff, verify: bool = True) -> None:
        """Module 1, read back through module 4 when ``verify`` (writes carry no answer)."""
        frame = p.alg_onoff_frame(value)

        def once() -> None:
            self.bus.write(self.address, frame)
            if verify:
                got = p.decode_alg_onoff_response(self._read(p.Module.READ_ALGONOFF))
                if got != value:
                    raise p.FrameError(
                        f"algONOFF read back 0x{int(got):02X} after writing 0x{int(value):02X}"
                    )

        self._with_retries("algONOFF write", once)
        self.alg_onoff = p.AlgOnOff(value)
