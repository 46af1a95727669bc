"""The truth world driving the emulated board: the one place the two are stepped together.

``step_world(world, firmware, t)`` advances the world to ``t`` seconds after its start,
cutting the steps at the firmware's seconds (the coil command changes only there) and
giving each step the coils' mean dipole over it and the wheel torque commanded. Used by
``sim://`` (``adcs run``) and by the ``adcs sim`` harness. :func:`make_world` builds the
world a configuration names (ours or Basilisk's).
"""

from __future__ import annotations

import numpy as np

from fakes.frontends import SensorFrontEnds
from fakes.world import World, WorldConfig, WorldState
from hal.pic.board import WheelDrivers
from hal.pic.control import ControlLaw
from hal.pic.emulator import PicEmulator
from hal.pic.firmware import Firmware, FirmwareConfig


def elapsed(world: World) -> float:
    return world.t - world.config.start_unix


def step_once(world: World, firmware: Firmware, dt: float) -> WorldState:
    """One step of ``dt`` (not past the firmware's next second)."""
    t0 = elapsed(world)
    dipole = firmware.mean_coil_dipole(t0, t0 + dt)
    wheels = None if firmware.wheels is None else firmware.wheels.torque_nm
    return world.step(dt, dipole, wheels)


RESOLUTION_S = 1e-6  # unix seconds near 1e9 hold ~0.2 µs: finer steps would not move


def step_world(world: World, firmware: Firmware, t: float) -> WorldState:
    """Step ``world`` to ``t`` seconds after its start (to a microsecond)."""
    state = world.state()
    while elapsed(world) < t - RESOLUTION_S:
        firmware.advance_to(elapsed(world))
        end = min(t, firmware.next_second)
        if end - elapsed(world) < RESOLUTION_S:  # a firmware second due within a µs: run it
            firmware.advance_to(firmware.next_second)
            continue
        state = step_once(world, firmware, end - elapsed(world))
    return state


def make_world(config: WorldConfig) -> World:
    """The world ``config.engine`` names: this project's (:class:`fakes.world.World`) or
    Basilisk's (:class:`fakes.basilisk.BasiliskWorld`, the ``basilisk`` extra), behind the
    same interface."""
    if config.engine == "basilisk":
        from fakes.basilisk import BasiliskWorld

        return BasiliskWorld(config)  # type: ignore[return-value]
    return World(config)


def world_board(
    config: WorldConfig,
    seed: int = 0,
    pointing_law: ControlLaw | None = None,
    firmware: FirmwareConfig | None = None,
) -> tuple[World, SensorFrontEnds, PicEmulator]:
    """A truth world and the emulated board whose sensors it drives (with wheels when the
    world has them); ``firmware``: the board's settings (its B-dot's), None the defaults."""
    world = make_world(config)
    front_ends = SensorFrontEnds(
        environment=lambda t: world.state().environment(),
        seed=seed,
        truth=config.spacecraft.sensors,
    )
    wheels = None
    if config.reaction_wheels:
        wheels = WheelDrivers(tachometer=lambda: world.wheel_momentum)
    emulator = PicEmulator(front_ends, firmware, pointing_law=pointing_law, wheels=wheels)
    return world, front_ends, emulator


def tumbling_config(
    tle: tuple[str, str], start_unix: float, rate_deg_s: float, seed: int
) -> WorldConfig:
    """The ``sim://`` and ``adcs sim`` world: the OBC's own orbit, a seeded attitude and a
    tumble of up to ``rate_deg_s`` per axis, as after deployment; stepped for speed where
    the sensors cannot tell (the figures against the finest settings are measured)."""
    rng = np.random.default_rng([seed, 8])
    q0 = rng.normal(size=4)
    w0 = np.radians(rng.uniform(-rate_deg_s, rate_deg_s, 3))
    return WorldConfig(
        start_unix=start_unix,
        tle=tle,
        q0=tuple(q0 / np.linalg.norm(q0)),
        w0_rad_s=tuple(w0),
        substep_s=1.0,  # RK4 at 1 s: 0.07° apart from 0.01 s steps after 1000 s at 10°/s/axis
        field_interval_s=10.0,  # 3.4 nT worst against 1 s knots; one ADC count is 49 nT
        sun_interval_s=10.0,  # 0.004″ worst against the Sun at every second
        albedo_grid=(20, 36),  # within 1.1 W/m² (0.3 %) of the 40 × 72 grid, 2× faster
        seed=seed,
    )
