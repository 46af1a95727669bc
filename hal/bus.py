"""The I²C bus as the flight software sees it, and ``open_bus(url)`` to pick a back end.

Modelled on pyserial's ``serial_for_url``: one constructor, a URL, and the rest of the
flight software never knows which back end it talks to. The back ends are found by the
URL's scheme (:data:`BACKENDS`, and the entry points of :data:`ENTRY_POINT_GROUP`); each
module has an ``open_url(parts, query, **context)``.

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
import importlib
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


def check_address(addr7: int) -> None:
    """Raise ``ValueError`` unless ``addr7`` is a 7-bit address a device may have."""
    if not 0x08 <= addr7 <= 0x77:
        raise ValueError(f"7-bit I2C address 0x{addr7:02X} outside 0x08-0x77")


def query_float(query: dict[str, list[str]], key: str, default: float) -> float:
    """A positive number from a URL's query (the last one given), or ``default``."""
    if key not in query:
        return default
    try:
        value = float(query[key][-1])
    except ValueError:
        raise BusUrlError(f"bus URL parameter {key}={query[key][-1]!r} is not a number") from None
    if not value > 0:
        raise BusUrlError(f"bus URL parameter {key} must be positive, got {value}")
    return value


def query_int(query: dict[str, list[str]], key: str, default: int) -> int:
    """An integer from a URL's query (the last one given), or ``default``."""
    if key not in query:
        return default
    try:
        return int(query[key][-1])
    except ValueError:
        raise BusUrlError(f"bus URL parameter {key}={query[key][-1]!r} is not an integer") from None


# Back ends by URL scheme, as ``"module:function"``: found when a URL asks for them, like
# pyserial's URL handlers, so this module imports none. Other packages add schemes through
# the entry-point group below (the emulated board registers ``sim`` in pyproject.toml).
BACKENDS: dict[str, str] = {
    "i2c": "hal.smbus_backend:open_url",
    "serial": "hal.bridge:open_url",
}
ENTRY_POINT_GROUP = "aau_adcs.buses"


def _backend(scheme: str) -> Callable[..., I2CBus] | None:
    target = BACKENDS.get(scheme)
    if target is None:
        from importlib.metadata import entry_points

        found = [e for e in entry_points(group=ENTRY_POINT_GROUP) if e.name == scheme]
        if not found:
            return None
        return found[0].load()
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def schemes() -> list[str]:
    from importlib.metadata import entry_points

    return sorted({*BACKENDS, *(e.name for e in entry_points(group=ENTRY_POINT_GROUP))})


def open_bus(url: str, **context: object) -> I2CBus:
    """Open the I²C back end that ``url`` names (see the module docstring). ``context``
    goes to the back end: ``sim://`` takes ``clock`` (the time base the emulated PIC runs
    on) and ``orbit`` (the TLE and UTC start of the truth world it sits in); the others
    take none."""
    parts = urlsplit(url)
    opener = _backend(parts.scheme) if parts.scheme else None
    if opener is None:
        known = ", ".join(f"{s}://" for s in schemes())
        raise BusUrlError(f"unknown bus URL {url!r}: expected one of {known}")
    return opener(parts, parse_qs(parts.query), **context)
