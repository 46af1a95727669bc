"""Linux kernel I²C through smbus2 (``i2c:///dev/i2c-N``), for the flight SBC.

Every read cycle of Appendix G is one ``i2c_rdwr`` call with a write message (the module
number) and a read message, so the kernel puts a REPEATED START between them.
"""

from __future__ import annotations

import errno
from urllib.parse import SplitResult

from smbus2 import SMBus, i2c_msg

from hal.bus import BusError, BusNak, BusTimeout, BusUrlError, I2CBus, check_address

_NAK_ERRNOS = {errno.ENXIO, errno.EREMOTEIO, errno.ENODEV, errno.EAGAIN}
_TIMEOUT_ERRNOS = {errno.ETIMEDOUT}


def _bus_error(exc: OSError, what: str) -> BusError:
    if exc.errno in _NAK_ERRNOS:
        return BusNak(f"{what}: slave did not acknowledge ({exc})")
    if exc.errno in _TIMEOUT_ERRNOS:
        return BusTimeout(f"{what}: timed out ({exc})")
    return BusError(f"{what}: {exc}")


class SMBusI2C(I2CBus):
    """I²C master on ``/dev/i2c-N``."""

    def __init__(self, device: str | int) -> None:
        self.device = device
        self._bus = SMBus(device)

    def write(self, addr7: int, data: bytes) -> None:
        check_address(addr7)
        try:
            self._bus.i2c_rdwr(i2c_msg.write(addr7, bytes(data)))
        except OSError as exc:
            raise _bus_error(exc, f"write to 0x{addr7:02X} on {self.device}") from exc

    def write_read(self, addr7: int, data: bytes, n: int) -> bytes:
        check_address(addr7)
        request = i2c_msg.write(addr7, bytes(data))
        response = i2c_msg.read(addr7, n)
        try:
            self._bus.i2c_rdwr(request, response)
        except OSError as exc:
            raise _bus_error(exc, f"read from 0x{addr7:02X} on {self.device}") from exc
        return bytes(response)

    def close(self) -> None:
        self._bus.close()


def open_url(parts: SplitResult, query: dict[str, list[str]], **context: object) -> SMBusI2C:
    """``i2c:///dev/i2c-N`` (:func:`hal.bus.open_bus`)."""
    if not parts.path:
        raise BusUrlError(f"{parts.geturl()!r}: expected i2c:///dev/i2c-N")
    return SMBusI2C(parts.path)
