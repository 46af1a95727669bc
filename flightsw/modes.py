"""The mode state machine of the ADCS (ADS report §2.5, fig. 2.3), owned by the OBC.

==== =================== =====================================================================
 A   OFF -> INIT         power on; after a failure the PIC is soft-reset (INIT written)
 B   INIT -> FS          the PIC is out of its self-test (an OBC restarted beside a running
                         PIC finds it in any mode: it is brought to FS, the safe mode)
 E   FS -> DT            command from ground
 F   DT -> PS            detumbled: body rate below a threshold for a hold time
 D   DT -> FS            detumbling timed out
 H   PS -> CAM           command, or a flight-plan entry starts
 G   CAM -> PS           the photo is taken (the flight-plan entry ends), or command
 --  any -> OFF          the PIC failed: it is soft-reset (mode INIT written)
 --  forced              the DHCS may force FS, DT, PS or CAM at any time
==== =================== =====================================================================

The OBC commands the PIC's mode (module 3) and checks it in every housekeeping frame: a PIC
that reports another mode (e.g. INIT after a reset) is commanded back, and the event logged.
Every transition is recorded with its time and cause.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

from flightsw.config import ModeConfig
from hal.icd.protocol import Mode


class ObcMode(enum.Enum):
    OFF = "OFF"
    INIT = "INIT"
    FS = "FS"
    DT = "DT"
    PS = "PS"
    CAM = "CAM"


PIC_MODE = {
    ObcMode.INIT: Mode.INIT,
    ObcMode.FS: Mode.FS,
    ObcMode.DT: Mode.DT,
    ObcMode.PS: Mode.PS,
    ObcMode.CAM: Mode.CAM,
}
FORCEABLE = (ObcMode.FS, ObcMode.DT, ObcMode.PS, ObcMode.CAM)


@dataclass(frozen=True)
class Transition:
    t: float
    source: ObcMode
    target: ObcMode
    label: str  # A, B, D, E, F, G, H, fail, forced
    cause: str


@dataclass(frozen=True)
class PlanEntry:
    """A flight-plan entry: CAM with a target site from ``start`` to ``end`` (UTC)."""

    start: float
    end: float
    latitude_deg: float
    longitude_deg: float
    id: int = 0  # the ground's number for it (plan_delete)

    def __post_init__(self) -> None:
        if not self.end > self.start:
            raise ValueError(f"plan entry ends ({self.end}) before it starts ({self.start})")
        if not -90 <= self.latitude_deg <= 90 or not -180 <= self.longitude_deg <= 360:
            raise ValueError(
                f"plan target {self.latitude_deg}, {self.longitude_deg} is not on Earth"
            )


@dataclass
class TickInput:
    t: float
    pic_mode: Mode | None  # None: no valid housekeeping this tick
    rate_deg_s: float | None  # body rate estimate magnitude


@dataclass
class ModeMachine:
    config: ModeConfig = field(default_factory=ModeConfig)
    mode: ObcMode = ObcMode.OFF
    transitions: list[Transition] = field(default_factory=list)
    plan: list[PlanEntry] = field(default_factory=list)
    resyncs: int = 0

    def __post_init__(self) -> None:
        self._entered: float = 0.0
        self._slow_since: float | None = None
        self._failed_ticks = 0
        self._pending: tuple[ObcMode, str] | None = None
        self._active_plan: PlanEntry | None = None
        self._cancelled = False  # the active entry was deleted by ground
        self._reset_pic = False

    def _go(self, t: float, target: ObcMode, label: str, cause: str) -> None:
        self.transitions.append(Transition(t, self.mode, target, label, cause))
        self.mode = target
        self._entered = t
        self._slow_since = None

    # --- requests from the DHCS ------------------------------------------------------------

    def command(self, target: ObcMode, cause: str = "DHCS command") -> None:
        """Ask for a mode; applied at the next tick."""
        if target not in FORCEABLE:
            raise ValueError(f"mode {target.value} cannot be commanded (FS, DT, PS or CAM)")
        self._pending = (target, cause)

    def add_plan_entry(self, entry: PlanEntry) -> None:
        self.plan.append(entry)
        self.plan.sort(key=lambda e: e.start)

    def remove_plan_entry(self, entry_id: int) -> None:
        """Ground deleted an entry; the photo in progress, if it is that one, ends."""
        self.plan = [e for e in self.plan if e.id != entry_id]
        if self._active_plan is not None and self._active_plan.id == entry_id:
            self._cancelled = True

    # --- one tick ----------------------------------------------------------------------------

    def step(self, tick: TickInput) -> Mode | None:
        """Advance the machine; return the mode to command the PIC to, or None."""
        t, c = tick.t, self.config
        if self.mode is ObcMode.OFF:
            reset, self._reset_pic = self._reset_pic, False
            self._go(t, ObcMode.INIT, "A", "soft reset of the PIC" if reset else "power on")
            self._failed_ticks = 0
            return Mode.INIT if reset else None
        if tick.pic_mode is None:
            self._failed_ticks += 1
            if self._failed_ticks >= c.pic_fail_ticks:
                self._go(
                    t, ObcMode.OFF, "fail", f"no valid housekeeping for {self._failed_ticks} ticks"
                )
                self._failed_ticks = 0
                self._reset_pic = True
            return None
        self._failed_ticks = 0

        if self.mode is ObcMode.INIT:
            if tick.pic_mode is Mode.INIT:
                return None  # the PIC leaves INIT by itself
            self._go(
                t,
                ObcMode.FS,
                "B",
                "PIC finished INIT"
                if tick.pic_mode is Mode.FS
                else f"PIC found in {tick.pic_mode.name}: brought to FS",
            )
            return None if tick.pic_mode is Mode.FS else Mode.FS

        if self._pending is not None:
            target, cause = self._pending
            self._pending = None
            label = {
                (ObcMode.FS, ObcMode.DT): "E",
                (ObcMode.PS, ObcMode.CAM): "H",
                (ObcMode.CAM, ObcMode.PS): "G",
            }.get((self.mode, target), "forced")
            if target is not self.mode:
                self._go(t, target, label, cause)
        self._follow_plan(t)
        if self.mode is ObcMode.DT:
            self._detumbling(tick)

        wanted = PIC_MODE[self.mode]
        if tick.pic_mode is not wanted:
            if tick.pic_mode is Mode.INIT:
                self.resyncs += 1
                self.transitions.append(
                    Transition(
                        t,
                        self.mode,
                        self.mode,
                        "resync",
                        "PIC reports INIT (reset): commanded back",
                    )
                )
            return wanted
        return None

    def _detumbling(self, tick: TickInput) -> None:
        c = self.config
        t = tick.t
        if tick.rate_deg_s is not None and tick.rate_deg_s < c.detumbled_rate_deg_s:
            if self._slow_since is None:
                self._slow_since = t
            elif t - self._slow_since >= c.detumbled_hold_s:
                self._go(
                    t,
                    ObcMode.PS,
                    "F",
                    f"rate below {c.detumbled_rate_deg_s}°/s for {c.detumbled_hold_s:.0f} s",
                )
                return
        else:
            self._slow_since = None
        if t - self._entered >= c.detumble_timeout_s:
            self._go(t, ObcMode.FS, "D", f"not detumbled in {c.detumble_timeout_s:.0f} s")

    def _follow_plan(self, t: float) -> None:
        if self._cancelled:
            self._cancelled = False
            self._active_plan = None
            if self.mode is ObcMode.CAM:
                self._go(t, ObcMode.PS, "G", "flight-plan entry deleted by ground")
        if self._active_plan is not None and t >= self._active_plan.end:
            done = self._active_plan
            self._active_plan = None
            self.plan = [e for e in self.plan if e is not done]
            if self.mode is ObcMode.CAM:
                self._go(t, ObcMode.PS, "G", "photo taken (flight-plan entry ended)")
        for entry in self.plan:
            if (
                entry.start <= t < entry.end
                and self._active_plan is None
                and self.mode is ObcMode.PS
            ):
                self._active_plan = entry
                self._go(
                    t,
                    ObcMode.CAM,
                    "H",
                    f"flight plan: target {entry.latitude_deg:.2f}, {entry.longitude_deg:.2f}",
                )
        self.plan = [e for e in self.plan if e.end > t or e is self._active_plan]

    @property
    def camera_target(self) -> PlanEntry | None:
        return self._active_plan
