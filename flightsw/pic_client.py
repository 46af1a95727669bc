"""The OBC's side of Appendix G: talks to the attitude PIC over any :class:`hal.I2CBus`.

Every read is checked (checksum, length, contents) by :mod:`flightsw.protocol`; data from a
frame that fails is never returned. Each operation is tried a bounded number of times,
every failure is counted (the counters go into housekeeping), and when the bus stays bad
:class:`PicUnavailable` says what the last failure was.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TypeVar

from flightsw import protocol as p
from hal.bus import BusError, I2CBus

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

    def as_dict(self) -> dict[str, int]:
        """The counters by name (``dataclasses.asdict`` without its deep copy)."""
        return dict(vars(self))


class PicClient:
    """Appendix G master: housekeeping, mode, reference and algONOFF."""

    def __init__(self, bus: I2CBus, address: int = p.PIC_ADDRESS_7BIT, attempts: int = 3) -> None:
        if attempts < 1:
            raise ValueError(f"attempts must be at least 1, got {attempts}")
        self.bus = bus
        self.address = address
        self.attempts = attempts
        self.counters = BusCounters()

    def _with_retries(self, what: str, operation: Callable[[], T]) -> T:
        last: Exception | None = None
        for attempt in range(self.attempts):
            if attempt:
                self.counters.retries += 1
            self.counters.transactions += 1
            try:
                return operation()
            except p.ChecksumError as exc:
                self.counters.checksum_errors += 1
                last = exc
            except p.ProtocolError as exc:
                self.counters.frame_errors += 1
                last = exc
            except BusError as exc:
                self.counters.bus_errors += 1
                last = exc
        self.counters.failures += 1
        raise PicUnavailable(f"{what} failed {self.attempts} times; last error: {last}") from last

    def _read(self, module: p.Module) -> bytes:
        return self.bus.write_read(
            self.address, p.read_request(module), p.read_response_length(module)
        )

    def read_housekeeping(self) -> p.Housekeeping:
        """Module 0: mode, error vector and the 18 raw samples."""
        return self.read_housekeeping_raw()[0]

    def read_housekeeping_raw(self) -> tuple[p.Housekeeping, bytes]:
        """Module 0, also returning the 31 bytes as received (for the housekeeping store)."""

        def once() -> tuple[p.Housekeeping, bytes]:
            raw = self._read(p.Module.HOUSEKEEPING)
            return p.decode_housekeeping(raw), raw

        return self._with_retries("housekeeping read", once)

    def read_alg_onoff(self) -> p.AlgOnOff:
        """Module 4: the algONOFF vector in force on the PIC."""
        return self._with_retries(
            "algONOFF read",
            lambda: p.decode_alg_onoff_response(self._read(p.Module.READ_ALGONOFF)),
        )

    def set_mode(self, mode: p.Mode) -> None:
        """Module 3. The next housekeeping frame shows whether the PIC took it."""
        frame = p.mode_frame(mode)
        self._with_retries(
            f"mode write {p.Mode(mode).name}", lambda: self.bus.write(self.address, frame)
        )

    def set_reference(self, reference: p.Reference) -> None:
        """Module 2: error quaternion and rate for the PIC's control law."""
        frame = p.reference_frame(reference)
        self._with_retries("reference write", lambda: self.bus.write(self.address, frame))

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
