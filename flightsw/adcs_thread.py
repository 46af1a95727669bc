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
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TextIO

import numpy as np

from flightsw import config as cfgmod
from flightsw import constants as k
from flightsw import protocol as p
from flightsw.ads.config import ConfigError
from flightsw.ads.dynamics import INERTIA_SCB, gravity_gradient_torque
from flightsw.ads.models.orbit import Orbit, TleError, tle_epoch_unix, validate_tle
from flightsw.ads.pipeline import AdsOutput, AttitudeDetermination
from flightsw.ads.quaternion import attitude_matrix
from flightsw.durable import GroundState, StateFile, StoredPlanEntry
from flightsw.hkstore import HkRecord, HousekeepingStore
from flightsw.modes import PIC_MODE, ModeMachine, ObcMode, PlanEntry, TickInput
from flightsw.pic_client import PicClient, PicUnavailable
from flightsw.reference import (
    Z_BODY,
    camera_reference,
    error_reference,
    power_save_reference,
    reference_rate,
)
from flightsw.scheduler import Tick
from flightsw.uplink import Uplink
from flightsw.vec import cross3, norm

log = logging.getLogger("adcs")

TLE_WARN_AGE_DAYS = 7.0  # an older element set is taken with a warning


def _flown(e: StoredPlanEntry) -> PlanEntry:
    """A plan entry as ground acknowledged it, as the mode machine flies it."""
    return PlanEntry(e.start, e.end, e.lat, e.lon, e.id)


def error_names(error: p.ErrorFlags) -> str:
    """``COIL_X|I2C`` style names of the set error bits, ``-`` when none."""
    names = [f.name for f in p.ErrorFlags if f and f in error and f.name]
    return "|".join(names) if names else "-"


def status_line(
    tick: Tick, utc: float, hk: p.Housekeeping, obc_mode: str = "", q: np.ndarray | None = None
) -> str:
    """One human-readable line per tick: mode, error flags, raw samples, attitude."""
    attitude = "" if q is None else " q=[" + ", ".join(f"{x:+.3f}" for x in q) + "]"
    obc = f" obc={obc_mode:<4}" if obc_mode else ""
    return (
        f"tick={tick.index:6d} utc={utc:.0f}{obc} mode={hk.mode.name:<4} "
        f"error=0x{int(hk.error):04X}[{error_names(hk.error)}] "
        f"mag={list(hk.mag)} sun={list(hk.sun)} current={list(hk.current)} "
        f"temp={list(hk.temp)}{attitude}"
    )


@dataclass
class TickRecord:
    tick: int
    utc: float
    housekeeping: p.Housekeeping | None
    raw: bytes | None
    failure: str | None
    ads: AdsOutput | None = None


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
    ) -> None:
        self.pic = pic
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
        self.ads_failures = 0
        self.tick_faults = 0  # exceptions a part of the tick raised and the tick survived
        self._logged_failure: str | None = None
        self._logged_implausible: tuple[str, ...] = ()
        self.missed_deadlines = 0
        self.overruns = 0
        self._last_index: int | None = None
        self.reference_writes = 0
        # Wheel torque asked for by the references of the last two ticks (None: no reference
        # written): the PIC flies a reference in its next second, so the torque of the
        # interval ending at this tick comes from the reference written two ticks ago.
        self._wheel_torque: deque[np.ndarray | None] = deque([None, None], maxlen=2)
        # The wheels' momentum as the OBC books it: ḣ = −N_c (eq. 5.13) for the torque it
        # asked for; its gyroscopic torque −ω × h (eq. 5.12) is a known input too.
        self.wheel_momentum_nms = np.zeros(3)
        self._wheel_torque_now: np.ndarray | None = None
        # Consecutive ticks each sensor has been pointed at by the plausibility checks.
        self._suspect_ticks: dict[tuple[str, int], int] = {}
        self.auto_excluded: list[tuple[float, str, int]] = []

    # --- configuration ---------------------------------------------------------------------

    def _apply_config(self, new: cfgmod.AdcsConfig) -> None:
        old = self.config
        self.config = new
        self.modes.config = new.modes
        if new.tle != old.tle:
            self.ads.orbit = Orbit.from_tle(*new.tle)
        if new.ads.operation != old.ads.operation:
            learnt = self.ads.albedo_scale  # the Earth against the model: not the operation's
            self.ads = AttitudeDetermination(new.ads, self.ads.orbit)
            self.ads.albedo_scale = learnt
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
                self.tick_faults += 1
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
            self.overruns += 1  # the scheduler skipped deadlines after a late tick
            self.missed_deadlines += tick.index - self._last_index - 1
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
        wheel_torque = self._wheel_torque_known()  # flown whether or not this read worked
        if hk is not None:
            try:
                ads_out = self.ads.tick(utc, hk, self.panels, wheel_torque)
            except Exception as exc:
                self.ads_failures += 1
                failure = f"ADS: {type(exc).__name__}: {exc}"
        rate = None
        if ads_out is not None and ads_out.estimate.w is not None:
            rate = math.degrees(float(norm(ads_out.estimate.w)))
        seen = len(self.modes.transitions)
        command = self.modes.step(TickInput(utc, hk.mode if hk else None, rate))
        for t in self.modes.transitions[seen:]:
            log.info("mode %s -> %s (%s): %s", t.source.value, t.target.value, t.label, t.cause)
        if command is not None:
            try:
                self.pic.set_mode(command)
            except PicUnavailable as exc:
                failure = f"mode write: {exc}"
            except Exception as exc:
                failure = self._fault("mode write", exc)
        if ads_out is not None:
            self._auto_exclude(utc, ads_out.suspects)
        try:
            failure = self._write_reference(utc, ads_out, hk) or failure
        except Exception as exc:
            failure = self._fault("reference", exc)
        self._wheel_torque.append(self._wheel_torque_now)
        record = TickRecord(tick.index, utc, hk, raw, failure, ads_out)
        if self.store is not None:
            self.store.append(self._hk_record(record, tick))
        self._print(tick, record)
        self._log_changes(record)
        self.last = record
        return record

    def _fault(self, where: str, exc: Exception) -> str:
        self.tick_faults += 1
        return f"{where}: {type(exc).__name__}: {exc}"

    def _log_changes(self, r: TickRecord) -> None:
        """Log what changed, not every tick: the board lost and back, implausibility."""
        lost = r.failure if r.housekeeping is None else None
        if lost != self._logged_failure:
            if lost is None:
                log.warning("attitude board answering again")
            elif self._logged_failure is None:
                log.error("attitude board lost: %s", lost)
            self._logged_failure = lost
        implausible = tuple(r.ads.implausible) if r.ads else ()
        if not implausible and not self._logged_implausible:
            return
        kinds = tuple(sorted({text.split(":", 1)[0] for text in implausible}))
        if kinds != self._logged_implausible:  # what is implausible, not by how much
            if implausible:
                log.warning("implausible measurements: %s", "; ".join(implausible))
            elif self._logged_implausible:
                log.info("measurements plausible again")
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
                self.auto_excluded.append((utc, kind, index))

    def _write_reference(
        self, utc: float, ads_out: AdsOutput | None, hk: p.Housekeeping | None
    ) -> str | None:
        """Module 2 in PS and CAM, when the ADS has an attitude and the PIC is in the mode
        the reference is for (not restarting, not yet commanded back)."""
        self._wheel_torque_now = None
        mode = self.modes.mode
        if mode not in (ObcMode.PS, ObcMode.CAM) or ads_out is None:
            return None
        if hk is None or hk.mode is not PIC_MODE[mode]:
            return None
        est, refs = ads_out.estimate, ads_out.references
        if est.q is None:
            return None
        target = self.modes.camera_target
        w_ref = None
        a_est = attitude_matrix(est.q)  # ECI -> body at the estimate (CAM, feed-forward)
        if mode is ObcMode.CAM and target is not None:
            # The roll about the camera axis stays where it is: +Z where the estimate has it.
            z_eci = a_est.T @ Z_BODY
            q_ref = camera_reference(
                target.latitude_deg, target.longitude_deg, utc, refs.r_eci_m, z_eci
            )
            # The target moves across the sky: feed its rate forward (one second ahead).
            r_km, _ = self.ads.orbit.position_velocity(utc + 1.0)
            q_next = camera_reference(
                target.latitude_deg, target.longitude_deg, utc + 1.0, r_km * 1e3, z_eci
            )
            w_ref = reference_rate(q_ref, q_next, 1.0)
        else:
            q_ref = power_save_reference(refs.sun_eci, refs.r_eci_m, refs.v_eci_m_s)
        try:
            reference = error_reference(est.q, est.w, q_ref, w_ref)
            reference = self._feed_forward(reference, ads_out, a_est, mode is ObcMode.CAM)
        except p.ValueRangeError as exc:
            return f"reference not sent: {exc}"
        try:
            received = self.pic.set_reference(reference)
        except PicUnavailable as exc:
            return f"reference write: {exc}"
        self.reference_writes += 1
        if self.config.control.actuator == "wheels":
            # What the PIC's law makes of the reference it decodes, not of the one sent.
            self._wheel_torque_now = self._expected_wheel_torque(received)
        return None

    def _feed_forward(
        self, reference: p.Reference, ads_out: AdsOutput, a_est: np.ndarray, camera: bool
    ) -> p.Reference:
        """Magnetorquers: add the known disturbance torque ``τ_d`` to the error as
        ``δq₁₋₃ += τ_d/k_p``, so that the PIC's PD asks for ``−k_p δq − k_d δω − τ_d`` and
        cancels it. ``τ_d``: the residual dipole the EKF estimates beyond the calibrated
        one, in the measured field, and the gravity gradient at the estimated attitude
        (``a_est``, its attitude matrix). ``camera``: the PIC flies CAM's gains."""
        c = self.config.control
        ekf = self.ads.selector.ekf
        b = ads_out.measurements.field_body_t
        if (
            c.actuator != "magnetorquers"
            or not c.disturbance_feed_forward
            or b is None
            or not ekf.initialised
            or ekf.dipole_states is None
        ):
            return reference
        disturbance = cross3(ekf.m, b) + gravity_gradient_torque(
            a_est @ ads_out.references.r_eci_m, INERTIA_SCB
        )
        kp, _ = c.magnetorquer_gains(camera)
        v = np.asarray(reference.q[:3]) + disturbance / kp
        n = float(norm(v))
        if n > 0.99:  # keep a unit quaternion: the direction, at most 0.99
            v = v * (0.99 / n)
        q = (*v, math.sqrt(1.0 - float(v @ v)))
        return p.Reference(tuple(float(x) for x in q), reference.w)

    def _wheel_torque_known(self) -> np.ndarray | None:
        """Body torque of the wheels over the interval ending now: the torque asked for
        two ticks ago and the gyroscopic torque of the momentum booked so far."""
        if self.config.control.actuator != "wheels":
            return None
        asked = self._wheel_torque[0]
        torque = np.zeros(3) if asked is None else asked
        last = self.last.ads.estimate.w if self.last and self.last.ads else None
        gyroscopic = np.zeros(3) if last is None else -cross3(last, self.wheel_momentum_nms)
        self.wheel_momentum_nms = self.wheel_momentum_nms - torque  # ḣ = −N_c over 1 s
        return torque + gyroscopic

    def _expected_wheel_torque(self, reference: p.Reference) -> np.ndarray:
        """The body torque the PIC's wheel law makes of ``reference`` (ControlConfig)."""
        c = self.config.control
        body = k.pd_torque(reference.q[:3], reference.w, c.wheel_gains())
        return np.clip(body, -c.max_wheel_torque_nm, c.max_wheel_torque_nm)

    def _hk_record(self, r: TickRecord, tick: Tick) -> HkRecord:
        est = r.ads.estimate if r.ads else None
        validity: dict[str, Any] = {
            "failure": r.failure,
            "missed_deadlines": self.missed_deadlines,
            "overruns": self.overruns,
        }
        if r.ads:
            m = r.ads.measurements
            validity.update(
                sun=m.sun.valid,
                sun_reason=m.sun.reason,
                field=m.field.valid,
                eclipse=m.eclipse,
                albedo=m.albedo_visible,
                source=est.source,
                operation=est.operation.value,
                ekf_converged=est.ekf_converged,
                albedo_scale=round(r.ads.albedo_scale, 4),
            )
            if r.ads.implausible:
                validity["implausible"] = list(r.ads.implausible)
                validity["suspects"] = [f"{kind}{i + 1}" for kind, i in r.ads.suspects]
        if self.auto_excluded:
            validity["auto_excluded"] = [f"{kind}{i + 1}" for _, kind, i in self.auto_excluded]
        return HkRecord(
            t=r.utc,
            tick=r.tick,
            mode=self.modes.mode.value,
            pic_mode=r.housekeeping.mode.name if r.housekeeping else None,
            error=int(r.housekeeping.error) if r.housekeeping else None,
            raw=r.raw,
            samples=r.housekeeping.samples() if r.housekeeping else None,
            q=[float(x) for x in est.q] if est is not None and est.q is not None else None,
            w=[float(x) for x in est.w] if est is not None and est.w is not None else None,
            validity=validity,
            lateness=tick.lateness,
            bus=self.pic.counters.as_dict(),
        )

    def _print(self, tick: Tick, r: TickRecord) -> None:
        if self.out is None:
            return
        if r.housekeeping is None:
            print(
                f"tick={tick.index:6d} utc={r.utc:.0f} PIC unavailable: {r.failure}", file=self.out
            )
        else:
            q = r.ads.estimate.q if r.ads else None
            print(status_line(tick, r.utc, r.housekeeping, self.modes.mode.value, q), file=self.out)
        self.out.flush()
