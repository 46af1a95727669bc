"""The OBC's ADCS thread: the one place that wires the per-tick work together.

Each tick (1 Hz, :mod:`flightsw.scheduler`):

1. take what ground had acknowledged since the last tick (:mod:`flightsw.uplink`: a
   configuration, a commanded mode, plan changes, panel readings) — the command server
   answers in its own threads (:mod:`flightsw.telecommands`), so the tick never waits
   for ground;
2. read housekeeping from the PIC (S1.2);
3. run the ADS (:class:`flightsw.ads.pipeline.AttitudeDetermination`), whose plausibility
   checks keep implausible measurements out; with ``ads.auto_exclude``, black-list a
   sensor they keep naming;
4. step the mode state machine and command the PIC's mode when it differs (module 3);
5. in PS and CAM, write the attitude error against the mode's reference (module 2), when
   the PIC reports that mode (not while it restarts or has not yet been commanded back);
6. store the housekeeping record, with the tick's lateness and the deadlines missed so far.

No exception from the bus, the ADS or the store ends a tick: each is a failure recorded
in the tick's housekeeping (and logged when it starts and ends).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import TextIO

import numpy as np

from flightsw import config as cfgmod
from flightsw import telemetry
from flightsw.ads.config import ConfigError
from flightsw.ads.models.orbit import Orbit, TleError, tle_epoch_unix, validate_tle
from flightsw.ads.pipeline import AdsOutput, AttitudeDetermination, selector_inputs
from flightsw.durable import GroundState, StateFile, StoredPlanEntry
from flightsw.guidance import Guidance
from flightsw.hkstore import HkRecord, HousekeepingStore
from flightsw.modes import PIC_MODE, ModeMachine, ObcMode, PlanEntry, TickInput
from flightsw.pic_client import PicClient, PicUnavailable
from flightsw.scheduler import Tick
from flightsw.telemetry import TickCounters, TickRecord
from flightsw.uplink import Uplink
from flightsw.vec import norm
from hal.icd import protocol as p

log = logging.getLogger("adcs")

TLE_WARN_AGE_DAYS = 7.0  # an older element set is taken with a warning


def _flown(e: StoredPlanEntry) -> PlanEntry:
    """A plan entry as ground acknowledged it, as the mode machine flies it."""
    return PlanEntry(e.start, e.end, e.lat, e.lon, e.id)


class AdcsThread:
    """Per-tick work of the ADCS thread."""

    def __init__(
        self,
        pic: PicClient,
        utc_now: Callable[[], float],
        out: TextIO | None = None,
        config_file: cfgmod.ConfigFile | None = None,
        store: HousekeepingStore | None = None,
        config: cfgmod.AdcsConfig | None = None,
        utc_of_tick: Callable[[Tick], float] | None = None,
        state_file: StateFile | None = None,
        ground: GroundState | None = None,
        downlink: Callable[[HkRecord], None] | None = None,
        events: Callable[[str, str, str], None] | None = None,
    ) -> None:
        self.pic = pic
        self.downlink = downlink  # each tick's record, to ground (flightsw.ground)
        self.events = events  # (event, severity, text): what the journal logs, to ground
        self.utc_now = utc_now
        self.utc_of_tick = utc_of_tick
        self.out = out
        self.store = store
        self.config = config or (config_file.load() if config_file else cfgmod.AdcsConfig())
        self.uplink = Uplink(self.config, config_file, state_file, ground)
        self.modes = ModeMachine(self.config.modes)
        self.ads = AttitudeDetermination(self.config.ads, Orbit.from_tle(*self.config.tle))
        self.panels: np.ndarray | None = None
        self.last: TickRecord | None = None
        self._restore(self.uplink.ground)
        self.guidance = Guidance(self.config.control)
        self.counters = TickCounters()
        self._logged_failure: str | None = None
        self._logged_implausible: tuple[str, ...] = ()
        self._last_index: int | None = None
        self.reference_writes = 0
        # Consecutive ticks each sensor has been pointed at by the plausibility checks.
        self._suspect_ticks: dict[tuple[str, int], int] = {}
        self.auto_excluded: list[tuple[float, str, int]] = []

    # --- configuration ---------------------------------------------------------------------

    def _apply_config(self, new: cfgmod.AdcsConfig) -> None:
        old = self.config
        self.config = new
        self.modes.config = new.modes
        self.guidance.control = new.control
        if new.tle != old.tle:
            self.ads.orbit = Orbit.from_tle(*new.tle)
        # the selector reads its settings when it is built: a change to any of them (the
        # operation, the inertia, the filter's errors and noise) starts a new one
        if selector_inputs(new.ads) != selector_inputs(old.ads):
            # what was learnt of the sensors and the Earth is not the filter's: kept
            was = self.ads
            self.ads = AttitudeDetermination(new.ads, was.orbit)
            self.ads.albedo_scale = was.albedo_scale
            self.ads.mag_calibration, self.ads.sun_gains = was.mag_calibration, was.sun_gains
        self.ads.config = new.ads

    def _restore(self, ground: GroundState) -> None:
        """After a restart: the mode ground commanded (entered once the PIC is out of INIT)
        and the flight-plan entries still ahead."""
        if ground.mode is not None:
            self.modes.command(ObcMode(ground.mode), "restored after restart")
        now = self.utc_now()
        for e in ground.plan:
            if e.end > now:
                self.modes.add_plan_entry(_flown(e))

    def _take_uplink(self) -> None:
        changes = self.uplink.take()
        if changes is None:
            return
        if changes.config is not None:
            try:
                self._apply_config(changes.config)
            except Exception as exc:  # validated before it was acknowledged: a bug if here
                self.counters.faults += 1
                log.exception("acknowledged configuration not applied: %s", exc)
        if changes.mode is not None:
            self.modes.command(ObcMode(changes.mode), "DHCS command")
        for e in changes.plan_added:
            self.modes.add_plan_entry(_flown(e))
        for entry_id in changes.plan_deleted:
            self.modes.remove_plan_entry(entry_id)
        if changes.panels is not None:
            self.panels = changes.panels

    def try_config(self, new: cfgmod.AdcsConfig) -> list[str]:
        """Validate an upload by building what the tick will build from it: the orbit
        (SGP4 initialised and propagated to now), the ADS, run once on the last
        housekeeping frame, the mode machine and the control gains. Raises
        :class:`ConfigError` naming what failed; returns warnings to pass on."""
        warnings = []
        utc = self.utc_now()
        if new.tle != self.uplink.config.tle:
            try:
                validate_tle(*new.tle, now_unix=utc)
            except TleError as exc:
                raise ConfigError(f"orbit.tle: {exc}") from None
            age_days = (utc - tle_epoch_unix(new.tle[0])) / 86400.0
            if age_days > new.max_tle_age_days:
                raise ConfigError(
                    f"orbit.tle: epoch {age_days:.1f} days old "
                    f"(orbit.max_tle_age_days = {new.max_tle_age_days})"
                )
            if age_days > TLE_WARN_AGE_DAYS:
                warnings.append(f"TLE epoch is {age_days:.1f} days old")
        try:
            orbit = Orbit.from_tle(*new.tle)
            orbit.position_velocity(utc)
            orbit.position_velocity(utc + 86400.0)  # and still through the next day
            ads = AttitudeDetermination(new.ads, orbit)
            last = self.last
            if last is not None and last.housekeeping is not None:
                ads.tick(last.utc + 1.0, last.housekeeping, self.panels, None)
            ModeMachine(new.modes)
            new.control.magnetorquer_gains(camera=True)
            new.control.wheel_gains()
        except ConfigError:
            raise
        except Exception as exc:  # what the tick would have met: refuse it here instead
            raise ConfigError(f"the tick cannot run with it: {type(exc).__name__}: {exc}") from None
        return warnings

    # --- one tick ------------------------------------------------------------------------------

    def tick(self, tick: Tick) -> TickRecord:
        self._take_uplink()
        if self._last_index is not None and tick.index > self._last_index + 1:
            self.counters.overruns += 1  # the scheduler skipped deadlines after a late tick
            self.counters.missed_deadlines += tick.index - self._last_index - 1
        self._last_index = tick.index
        # The record's time is the tick's scheduled instant; its lateness is stored apart.
        utc = self.utc_of_tick(tick) if self.utc_of_tick else self.utc_now() - tick.lateness
        hk = raw = None
        failure = None
        ads_out = None
        try:
            hk, raw = self.pic.read_housekeeping_raw()
        except PicUnavailable as exc:
            failure = str(exc)
        except Exception as exc:  # a back end's own error (a lost port): a bus failure
            failure = self._fault("housekeeping read", exc)
        # The wheels fly whether or not this read worked.
        last_rate = self.last.ads.estimate.w if self.last and self.last.ads else None
        wheel_torque = self.guidance.known_wheel_torque(last_rate)
        if hk is not None:
            try:
                ads_out = self.ads.tick(utc, hk, self.panels, wheel_torque)
            except Exception as exc:
                self.counters.ads_failures += 1
                failure = f"ADS: {type(exc).__name__}: {exc}"
        rate = None
        if ads_out is not None and ads_out.estimate.w is not None:
            rate = math.degrees(float(norm(ads_out.estimate.w)))
        seen = len(self.modes.transitions)
        command = self.modes.step(TickInput(utc, hk.mode if hk else None, rate))
        for t in self.modes.transitions[seen:]:
            log.info("mode %s -> %s (%s): %s", t.source.value, t.target.value, t.label, t.cause)
            self.event(
                "MODE_CHANGE",
                "INFO",
                f"mode {t.source.value} -> {t.target.value} ({t.label}): {t.cause}",
            )
        if command is not None:
            try:
                self.pic.set_mode(command)
            except PicUnavailable as exc:
                failure = f"mode write: {exc}"
            except Exception as exc:
                failure = self._fault("mode write", exc)
        if ads_out is not None:
            self._auto_exclude(utc, ads_out.suspects)
        received = None
        try:
            received, problem = self._write_reference(utc, ads_out, hk)
            failure = problem or failure
        except Exception as exc:
            failure = self._fault("reference", exc)
        self.guidance.flown(received)
        record = TickRecord(tick.index, utc, hk, raw, failure, ads_out, received)
        if self.store is not None or self.downlink is not None:
            hk_record = telemetry.housekeeping_record(
                record,
                self.modes.mode.value,
                self.counters,
                self.auto_excluded_names(),
                tick.lateness,
                self.pic.counters.as_dict(),
            )
            if self.store is not None:
                self.store.append(hk_record)
            if self.downlink is not None:
                try:
                    self.downlink(hk_record)
                except Exception as exc:
                    log.error("%s", self._fault("downlink", exc))
        if self.out is not None:
            print(telemetry.status_line(record, self.modes.mode.value), file=self.out)
            self.out.flush()
        self._log_changes(record)
        self.last = record
        return record

    def auto_excluded_names(self) -> list[str]:
        return [f"{kind}{i + 1}" for _, kind, i in self.auto_excluded]

    def event(self, event: str, severity: str, text: str) -> None:
        """Tell ground (``events``) what the journal was just told; never raises."""
        if self.events is None:
            return
        try:
            self.events(event, severity, text)
        except Exception as exc:
            log.error("%s", self._fault("event", exc))

    def _fault(self, where: str, exc: Exception) -> str:
        self.counters.faults += 1
        return f"{where}: {type(exc).__name__}: {exc}"

    def _log_changes(self, r: TickRecord) -> None:
        """Log what changed, not every tick: the board lost and back, implausibility."""
        lost = r.failure if r.housekeeping is None else None
        if lost != self._logged_failure:
            if lost is None:
                log.warning("attitude board answering again")
                self.event("CLEARED", "LOW", "attitude board answering again")
            elif self._logged_failure is None:
                log.error("attitude board lost: %s", lost)
                self.event("FAULT", "HIGH", f"attitude board lost: {lost}")
            self._logged_failure = lost
        implausible = tuple(r.ads.implausible) if r.ads else ()
        if not implausible and not self._logged_implausible:
            return
        kinds = tuple(sorted({text.split(":", 1)[0] for text in implausible}))
        if kinds != self._logged_implausible:  # what is implausible, not by how much
            if implausible:
                log.warning("implausible measurements: %s", "; ".join(implausible))
                self.event("FAULT", "MEDIUM", "implausible: " + "; ".join(implausible))
            elif self._logged_implausible:
                log.info("measurements plausible again")
                self.event("CLEARED", "LOW", "measurements plausible again")
            self._logged_implausible = kinds

    def _auto_exclude(self, utc: float, suspects: tuple[tuple[str, int], ...]) -> None:
        """``ads.auto_exclude``: blacklist a sensor the checks have pointed at in
        ``auto_exclude_after_ticks`` consecutive ticks (persisted like a ground upload)."""
        c = self.config.ads
        self._suspect_ticks = {s: self._suspect_ticks.get(s, 0) + 1 for s in suspects}
        if not c.auto_exclude:
            return
        for (kind, index), ticks in self._suspect_ticks.items():
            listed = getattr(c.blacklist, kind)
            if ticks >= c.auto_exclude_after_ticks and index not in listed:
                value = str(sorted(listed | {index}))
                new = cfgmod.with_value(self.uplink.config, f"ads.blacklist.{kind}", value)
                self.uplink.upload_config(new, must_persist=False)
                log.warning("%s%d excluded automatically", kind, index + 1)
                self.event("FAULT", "MEDIUM", f"{kind}{index + 1} excluded automatically")
                self.auto_excluded.append((utc, kind, index))

    def _write_reference(
        self, utc: float, ads_out: AdsOutput | None, hk: p.Housekeeping | None
    ) -> tuple[p.Reference | None, str | None]:
        """Module 2 in PS and CAM, when the ADS has an attitude and the PIC is in the mode
        the reference is for (not restarting, not yet commanded back): the reference the
        PIC decoded (None if none was written) and what went wrong, if anything."""
        mode = self.modes.mode
        if mode not in (ObcMode.PS, ObcMode.CAM) or ads_out is None:
            return None, None
        if hk is None or hk.mode is not PIC_MODE[mode]:
            return None, None
        try:
            reference = self.guidance.reference(
                mode, self.modes.camera_target, utc, ads_out, self.ads.orbit
            )
        except p.ValueRangeError as exc:
            return None, f"reference not sent: {exc}"
        if reference is None:
            return None, None
        try:
            received = self.pic.set_reference(reference)
        except PicUnavailable as exc:
            return None, f"reference write: {exc}"
        self.reference_writes += 1
        return received, None
