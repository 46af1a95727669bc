"""The I²C bus as the flight software sees it, and ``open_bus(url)`` to pick a back end.

Modelled on pyserial's ``serial_for_url``: one constructor, a URL, and the rest of the
flight software never knows which back end it talks to.

========================================  ================================================
URL                                        back end
========================================  ================================================
``sim://``                                 in-process emulated PIC (:mod:`fakes.simbus`)
``i2c:///dev/i2c-1``                       Linux kernel I²C through smbus2
``serial:///dev/ttyUSB0?baud=115200``      serial bridge to an emulated PIC elsewhere
========================================  ================================================

Serial-bridge URLs also take ``timeout`` (seconds per attempt) and ``retries``;
``sim://`` puts the emulated board in the truth world (the ``world`` extra) on the OBC's
orbit, tumbling after deployment; ``?seed=N`` seeds it, ``?rate=DEG`` bounds the initial
tumble per axis (°/s, default 3), ``?scene=constant`` gives a fixed sunlit scene instead
(on no orbit: its Sun and field do not match the on-board models, so the plausibility
checks keep them out unless ``ads.plausibility = false``).
"""

from __future__ import annotations

import abc
from collections.abc import Callable
from types import TracebackType
from urllib.parse import parse_qs, urlsplit


class BusError(Exception):
    """A transaction did not complete on the bus."""


class BusNak(BusError):
    """The slave did not acknowledge (wrong address, slave busy or rejecting)."""


class BusTimeout(BusError):
    """The transaction did not finish in time (stuck bus, clock stretching, lost link)."""


class BusUrlError(ValueError):
    """A bus URL that names no back end or carries bad parameters."""


class I2CBus(abc.ABC):
    """An I²C master. Addresses are 7-bit (the PIC is 0x40, i.e. 0x80 in 8-bit form)."""

    @abc.abstractmethod
    def write(self, addr7: int, data: bytes) -> None:
        """Master write cycle: START, address+W, ``data``, STOP."""

    @abc.abstractmethod
    def write_read(self, addr7: int, data: bytes, n: int) -> bytes:
        """Write ``data``, REPEATED START, read ``n`` bytes, STOP. Returns exactly ``n`` bytes."""

    def close(self) -> None:  # noqa: B027 - optional for back ends without resources
        """Release the bus."""

    def __enter__(self) -> I2CBus:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()


def _check_address(addr7: int) -> None:
    if not 0x08 <= addr7 <= 0x77:
        raise ValueError(f"7-bit I2C address 0x{addr7:02X} outside 0x08-0x77")


def _query_float(query: dict[str, list[str]], key: str, default: float) -> float:
    if key not in query:
        return default
    try:
        value = float(query[key][-1])
    except ValueError:
        raise BusUrlError(f"bus URL parameter {key}={query[key][-1]!r} is not a number") from None
    if value <= 0:
        raise BusUrlError(f"bus URL parameter {key} must be positive, got {value}")
    return value


def _query_int(query: dict[str, list[str]], key: str, default: int) -> int:
    if key not in query:
        return default
    try:
        return int(query[key][-1])
    except ValueError:
        raise BusUrlError(f"bus URL parameter {key}={query[key][-1]!r} is not an integer") from None


def open_bus(
    url: str,
    *,
    clock: Callable[[], float] | None = None,
    orbit: tuple[tuple[str, str], float] | None = None,
) -> I2CBus:
    """Open the I²C back end that ``url`` names (see the module docstring).

    ``clock`` and ``orbit`` only concern ``sim://``: the time base the emulated PIC runs
    on, and the TLE and UTC start (unix s) of the truth world it sits in.
    """
    parts = urlsplit(url)
    query = parse_qs(parts.query)
    if parts.scheme == "sim":
        # The emulated board with its sensor models is a fake by definition; it is
        # imported only when asked for, so flight code never loads it.
        from fakes.simbus import SimBus, emulated_board, world_bus

        seed = _query_int(query, "seed", 0)
        scene = query.get("scene", ["world"])[-1]
        if scene == "constant":
            return SimBus(emulated_board(seed), clock=clock)
        if scene != "world":
            raise BusUrlError(f"{url!r}: scene must be world or constant, got {scene!r}")
        if orbit is None:
            raise BusUrlError(f"{url!r}: the world needs the orbit (TLE and start time)")
        try:
            import erfa  # noqa: F401 - the world's Sun comes from ERFA
        except ModuleNotFoundError:
            raise BusUrlError(
                "sim:// simulates the world with pyerfa: pip install 'aau-adcs[world]' "
                "(or use sim://?scene=constant for a fixed sunlit scene)"
            ) from None
        rate = _query_float(query, "rate", 3.0)
        return world_bus(orbit[0], orbit[1], clock, seed, rate)
    if parts.scheme == "i2c":
        from hal.smbus_backend import SMBusI2C

        if not parts.path:
            raise BusUrlError(f"{url!r}: expected i2c:///dev/i2c-N")
        return SMBusI2C(parts.path)
    if parts.scheme == "serial":
        import serial

        from hal.bridge import BridgeBus

        port = parts.path or parts.netloc
        if not port:
            raise BusUrlError(f"{url!r}: expected serial:///dev/ttyUSB0?baud=115200")
        baud = int(_query_float(query, "baud", 115200))
        timeout = _query_float(query, "timeout", 0.05)
        retries = int(_query_float(query, "retries", 3))

        def opener() -> serial.Serial:
            return serial.Serial(port, baudrate=baud, timeout=0)

        # A port missing at start is a lost link like any other: reopened when asked.
        return BridgeBus(None, timeout, retries, reopen=opener)
    raise BusUrlError(
        f"unknown bus URL {url!r}: expected sim://, i2c:///dev/i2c-N or serial://PORT?baud=B"
    )
