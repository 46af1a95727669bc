"""The board side of a closed-loop run: the truth world and the emulated PIC as the OBC's
scheduler (``now``, ``sleep_until``) and bus see them, and the truth the report samples.

(A two-process arrangement — the world stepping from second k to k+1 in a worker while
the OBC computes tick k, which is exact because what the OBC writes in tick k is flown
from second k+1 — was built and gave bit-identical results, but ran slower here: 568×
against 683× real time, the pipe's wake-ups per transaction costing more than the
overlap saves. It is not kept.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fakes.simworld import elapsed
from fakes.world import WorldConfig
from hal.bus import I2CBus
from hal.pic.control import ControlLaw
from hal.pic.firmware import FirmwareConfig
from tools.sim.harness import Loop


@dataclass(slots=True)
class Truth:
    """What the report samples of the world after each tick."""

    elapsed_s: float
    t_unix: float
    q: np.ndarray
    w_body: np.ndarray
    sun_eci: np.ndarray
    r_eci_m: np.ndarray
    v_eci_m_s: np.ndarray
    eclipse_fraction: float
    coil_duty: np.ndarray


def _truth(world, firmware) -> Truth:
    s = world.state()
    return Truth(
        elapsed(world),
        s.t,
        s.q,
        s.w_body,
        s.sun_eci,
        s.r_eci_m,
        s.v_eci_m_s,
        s.eclipse_fraction,
        firmware.coils.duty.copy(),
    )


def _faults(emulator) -> dict:
    return {
        "pic_watchdog_resets": emulator.firmware.watchdog_resets,
        "frames_rejected": emulator.frames_rejected,
    }


class InProcessSide:
    """World and board in this process: the scheduler's waiting steps the world."""

    def __init__(
        self,
        config: WorldConfig,
        seed: int,
        law: ControlLaw,
        firmware: FirmwareConfig | None = None,
    ) -> None:
        self.loop = Loop.build(config, seed=seed, pointing_law=law, firmware=firmware)
        self.bus: I2CBus = self.loop.bus

    def now(self) -> float:
        return self.loop.elapsed

    def sleep_until(self, t: float) -> None:
        self.loop.advance_to(t)

    def truth(self) -> Truth:
        return _truth(self.loop.world, self.loop.emulator.firmware)

    def faults(self) -> dict:
        return _faults(self.loop.emulator)

    def close(self) -> None:
        pass
