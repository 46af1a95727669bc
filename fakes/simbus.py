"""``sim://``: an emulated attitude board in the same process, behind an :class:`I2CBus`.

With a truth world (:mod:`fakes.simworld`) the bus steps the world to the clock before
every transaction, so the board's sensors see the orbit, the Sun, the field and the
attitude that the coils turn; without one the board sees a fixed sunlit scene.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING
from urllib.parse import SplitResult

from fakes.frontends import SensorFrontEnds
from hal.bus import BusNak, BusUrlError, I2CBus, check_address, query_float, query_int
from hal.pic.emulator import PicEmulator

if TYPE_CHECKING:  # the world needs pyerfa (the "world" extra): imported only when used
    from fakes.world import World


def emulated_board(seed: int = 0) -> PicEmulator:
    """The PIC emulator with sensor front ends in a constant sunlit environment."""
    return PicEmulator(SensorFrontEnds(seed=seed))


class SimBus(I2CBus):
    """In-memory I²C bus with one emulated PIC on it.

    ``clock()`` gives the emulator's time in seconds; before every transaction the
    emulator runs its firmware up to that time. Simulations pass their simulated clock.
    """

    def __init__(
        self,
        emulator: PicEmulator | None = None,
        clock: Callable[[], float] | None = None,
        world: World | None = None,
    ) -> None:
        self.emulator = emulator if emulator is not None else emulated_board()
        self.world = world
        if clock is None:
            start = time.monotonic()
            clock = lambda: time.monotonic() - start  # noqa: E731
        self.clock = clock

    def device(self, addr7: int) -> PicEmulator:
        """The board at ``addr7``, its firmware (and the world, when there is one) run up to
        the clock first."""
        check_address(addr7)
        if addr7 != self.emulator.address:
            raise BusNak(f"no device at 0x{addr7:02X}")
        now = self.clock()
        if self.world is not None:
            from fakes.simworld import step_world

            step_world(self.world, self.emulator.firmware, now)
        self.emulator.advance_to(now)
        return self.emulator

    def write(self, addr7: int, data: bytes) -> None:
        if not self.device(addr7).i2c_write(bytes(data)):
            raise BusNak(f"0x{addr7:02X} did not acknowledge the write")

    def write_read(self, addr7: int, data: bytes, n: int) -> bytes:
        answer = self.device(addr7).i2c_write_read(bytes(data), n)
        if answer is None:
            raise BusNak(f"0x{addr7:02X} did not acknowledge the read request")
        return answer


def world_bus(
    tle: tuple[str, str],
    start_unix: float,
    clock: Callable[[], float] | None = None,
    seed: int = 0,
    rate_deg_s: float = 3.0,
    engine: str = "own",
) -> SimBus:
    """``sim://`` with the truth world on the OBC's orbit, starting at ``start_unix``; the
    board flies the magnetorquer pointing law in PS and CAM."""
    import dataclasses

    from fakes.simworld import tumbling_config, world_board
    from hal.pic.control import CrossProductPD

    config = dataclasses.replace(tumbling_config(tle, start_unix, rate_deg_s, seed), engine=engine)
    world, _, emulator = world_board(config, seed, CrossProductPD())
    return SimBus(emulator, clock=clock, world=world)


def open_url(
    parts: SplitResult,
    query: dict[str, list[str]],
    clock: Callable[[], float] | None = None,
    orbit: tuple[tuple[str, str], float] | None = None,
) -> SimBus:
    """``sim://`` (registered with :func:`hal.bus.open_bus` in pyproject.toml): the board
    in the truth world on the OBC's orbit (``orbit``: TLE and UTC start), ``?seed=N``,
    ``?rate=DEG`` (the initial tumble per axis, default 3 °/s), ``?world=basilisk`` for
    Basilisk's physics (the ``basilisk`` extra; default ``own``); ``?scene=constant`` for a
    fixed sunlit scene. ``clock`` is the time base the emulated PIC runs on."""
    url = parts.geturl()
    seed = query_int(query, "seed", 0)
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
    engine = query.get("world", ["own"])[-1]
    if engine not in ("own", "basilisk"):
        raise BusUrlError(f"{url!r}: world must be own or basilisk, got {engine!r}")
    rate = query_float(query, "rate", 3.0)
    try:
        return world_bus(orbit[0], orbit[1], clock, seed, rate, engine)
    except (ValueError, ImportError) as exc:  # a start outside WMM's years; no bsk installed
        raise BusUrlError(f"{url!r}: {exc}") from None
