"""What ground has had acknowledged, between the command server's threads and the tick.

The command server answers in its own threads (the tick never waits for ground); what a
command changes is validated there, persisted there, and only then acknowledged. The
tick takes it at its next start (:meth:`Uplink.take`): one configuration, the last
commanded mode, the plan changes, the latest panel readings. One lock orders the uploads,
so two operators writing at once each build on the other's acknowledged configuration.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field, replace

import numpy as np

from flightsw import config as cfgmod
from flightsw.durable import GroundState, StateFile, StoredPlanEntry
from flightsw.modes import PlanEntry

log = logging.getLogger("adcs.uplink")

MAX_PLAN_ENTRIES = 100
MAX_PLAN_ENTRY_S = 3600.0  # a photo pass over one site lasts minutes, not hours
MAX_PLAN_AHEAD_S = 30 * 86400.0


class NotPersisted(Exception):
    """The file system refused to keep an upload: it was not acknowledged."""


@dataclass
class UplinkChanges:
    """What :meth:`Uplink.take` hands the tick."""

    config: cfgmod.AdcsConfig | None = None
    mode: str | None = None
    plan_added: list[StoredPlanEntry] = field(default_factory=list)
    plan_deleted: list[int] = field(default_factory=list)
    panels: np.ndarray | None = None


class Uplink:
    """The acknowledged configuration and ground state, and what the tick has yet to take."""

    def __init__(
        self,
        config: cfgmod.AdcsConfig,
        config_file: cfgmod.ConfigFile | None = None,
        state_file: StateFile | None = None,
        ground: GroundState | None = None,
    ) -> None:
        self.lock = threading.RLock()
        self.config = config  # the latest acknowledged, in effect from the next tick
        self.config_file = config_file
        self.state_file = state_file
        self.ground = ground if ground is not None else GroundState()
        self._changes = UplinkChanges()
        self._pending = False  # something in _changes

    def take(self) -> UplinkChanges | None:
        """What ground has had acknowledged since the last call; None when nothing."""
        if not self._pending:  # read without the lock: a change now is taken next tick
            return None
        with self.lock:
            changes, self._changes = self._changes, UplinkChanges()
            self._pending = False
        return changes

    # --- under the lock: persist, then publish ------------------------------------------------

    def upload_config(self, new: cfgmod.AdcsConfig, must_persist: bool = True) -> None:
        """Persist ``new`` (already validated), then hand it to the next tick. When the
        disk refuses, :class:`NotPersisted` — unless ``must_persist`` is false (the
        thread's own auto-exclusion, which protects the estimate now): then it is logged
        and applied all the same."""
        with self.lock:
            if self.config_file is not None:
                try:
                    self.config_file.save(new)
                except OSError as exc:
                    if must_persist:
                        raise NotPersisted(f"configuration not stored: {exc}") from None
                    log.error("configuration applied but not stored: %s", exc)
            self.config = new
            self._changes.config = new
            self._pending = True

    def command_mode(self, mode: str) -> None:
        with self.lock:
            self._save(replace(self.ground, mode=mode))
            self._changes.mode = mode
            self._pending = True

    def add_plan_entry(self, start: float, end: float, lat: float, lon: float, now: float) -> int:
        """Refuse what the mode machine would (:class:`~flightsw.modes.PlanEntry`: ends
        before it starts, a target not on Earth), and entries in the past, too long, too
        far ahead or overlapping another."""
        PlanEntry(start, end, lat, lon)
        if start < now:
            raise ValueError(f"plan entry starts {now - start:.0f} s in the past")
        if end - start > MAX_PLAN_ENTRY_S:
            raise ValueError(
                f"plan entry lasts {end - start:.4g} s (at most {MAX_PLAN_ENTRY_S:.0f})"
            )
        if start - now > MAX_PLAN_AHEAD_S:
            raise ValueError(
                f"plan entry starts more than {MAX_PLAN_AHEAD_S / 86400:.0f} days ahead"
            )
        with self.lock:
            plan = [e for e in self.ground.plan if e.end > now]
            for e in plan:
                if start < e.end and e.start < end:
                    raise ValueError(f"plan entry overlaps entry {e.id} ({e.start}-{e.end})")
            if len(plan) >= MAX_PLAN_ENTRIES:
                raise ValueError(f"the flight plan is full ({MAX_PLAN_ENTRIES} entries)")
            entry = StoredPlanEntry(self.ground.next_plan_id, start, end, lat, lon)
            plan = sorted([*plan, entry], key=lambda e: e.start)
            self._save(replace(self.ground, plan=tuple(plan), next_plan_id=entry.id + 1))
            self._changes.plan_added.append(entry)
            self._pending = True
            return entry.id

    def delete_plan_entry(self, entry_id: int) -> None:
        with self.lock:
            if not any(e.id == entry_id for e in self.ground.plan):
                raise ValueError(f"no plan entry {entry_id}")
            plan = tuple(e for e in self.ground.plan if e.id != entry_id)
            self._save(replace(self.ground, plan=plan))
            self._changes.plan_deleted.append(entry_id)
            self._pending = True

    def plan(self, now: float) -> list[StoredPlanEntry]:
        return [e for e in self.ground.plan if e.end > now]

    def set_panels(self, values: np.ndarray) -> None:
        with self.lock:
            self._changes.panels = values
            self._pending = True

    def _save(self, state: GroundState) -> None:
        if self.state_file is not None:
            try:
                self.state_file.save(state)
            except OSError as exc:
                raise NotPersisted(f"ground state not stored: {exc}") from None
        self.ground = state
