"""``sim://``: an emulated attitude board in the same process, behind an :class:`I2CBus`."""

from __future__ import annotations

import time
from collections.abc import Callable

from fakes.frontends import SensorFrontEnds
from hal.bus import BusNak, I2CBus, _check_address
from hal.pic.emulator import PicEmulator


def emulated_board(seed: int = 0) -> PicEmulator:
    """The PIC emulator with sensor front ends in a constant sunlit environment."""
    return PicEmulator(SensorFrontEnds(seed=seed))


class SimBus(I2CBus):
    """In-memory I²C bus with one emulated PIC on it.

    ``clock()`` gives the emulator's time in seconds; before every transaction the
    emulator runs its firmware up to that time. Simulations pass their simulated clock.
    """

    def __init__(
        self, emulator: PicEmulator | None = None, clock: Callable[[], float] | None = None
    ) -> None:
        self.emulator = emulator if emulator is not None else emulated_board()
        if clock is None:
            start = time.monotonic()
            clock = lambda: time.monotonic() - start  # noqa: E731
        self.clock = clock

    def _device(self, addr7: int) -> PicEmulator:
        _check_address(addr7)
        if addr7 != self.emulator.address:
            raise BusNak(f"no device at 0x{addr7:02X}")
        self.emulator.advance_to(self.clock())
        return self.emulator

    def write(self, addr7: int, data: bytes) -> None:
        if not self._device(addr7).i2c_write(bytes(data)):
            raise BusNak(f"0x{addr7:02X} did not acknowledge the write")

    def write_read(self, addr7: int, data: bytes, n: int) -> bytes:
        answer = self._device(addr7).i2c_write_read(bytes(data), n)
        if answer is None:
            raise BusNak(f"0x{addr7:02X} did not acknowledge the read request")
        return answer
