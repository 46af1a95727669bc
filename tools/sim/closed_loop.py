"""Closed-loop scenarios: the whole flight software steering the truth world.

    AdcsThread (real, 1 Hz, on the world's clock) ── module 2/3 ──► emulated PIC ──► coils
         ▲  housekeeping (the real codec over the in-memory bus)          │ (and wheels)
         └────────────── front ends ◄──────── truth world ◄───────────────┘

A run is a :class:`tools.sim.scenario.Setup`, built (:func:`tools.sim.scenario.build`)
and flown by :func:`fly` with recorders that watch every tick; :func:`run` does the three
and writes the report. The scheduler is the flight one
(:class:`flightsw.scheduler.PeriodicScheduler`); its clock is the board side
(:class:`tools.sim.sides.InProcessSide`), whose ``sleep_until`` steps the world, so a tick
happens when the world has reached its deadline and the run goes as fast as the code
allows. Ground acts through the DHCS request path (:class:`flightsw.telecommands.
Telecommands`): a mode command, a flight-plan entry.

========== ==================================================================================
detumble   random rates up to 10°/s per axis; ground commands DT; B-dot until DT→PS fires
sun-pointing  from a slow tumble, ground commands PS: the Sun corner on the Sun (§3.2)
camera     PS, then a flight-plan window over Aalborg (57.05° N 9.92° E) on a daylit pass
mission    one day: deployment tumble → DT → PS → CAM photo → PS, eclipses included
========== ==================================================================================
"""

from __future__ import annotations

import dataclasses
import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from flightsw.adcs_thread import AdcsThread
from flightsw.ads.pipeline import AdsOutput
from flightsw.ads.quaternion import conjugate, multiply
from flightsw.config import ControlConfig, to_dict
from flightsw.guidance import Guidance
from flightsw.hkstore import HousekeepingStore, integrity_ok
from flightsw.pic_client import PicClient
from flightsw.reference import (
    CAMERA_AXIS_BODY,
    SUN_CORNER_BODY,
    power_save_reference,
    site_eci_m,
)
from flightsw.scheduler import PeriodicScheduler, SchedulerStats
from flightsw.telecommands import Telecommands
from flightsw.telemetry import TickRecord, utc_iso
from tools.sim.harness import Progress, error_stats
from tools.sim.scenario import (
    AALBORG,
    ORBIT_S,
    SCENARIOS,
    START_UNIX,
    Built,
    Scenario,
    Setup,
    build,
    world_config,
)
from tools.sim.sides import InProcessSide, Truth

__all__ = ["ORBIT_S", "START_UNIX", "SCENARIOS", "Setup", "build", "fly", "run", "world_config"]

DETUMBLED_DEG_S = 0.5
# Housekeeping rows per store transaction in a simulation: a power cut cannot happen to a
# simulated satellite, so its store commits once a simulated minute instead of every tick
# (the flight process keeps its configured commit_every, 1 by default).
SIM_COMMIT_EVERY = 60


GUIDANCE = ("estimate", "truth")


class TruthGuidance(Guidance):
    """PS's and CAM's references made from the truth's attitude and rate in place of the
    estimate (``--guidance truth``): an oracle that no satellite has. The loop it flies is
    the flight software's own (its guidance, feed-forward, the PIC's law and coils), so its
    pointing error is the control's alone, and the trajectory no longer depends on the
    filter: the estimate, still computed every tick, can be judged on it as on an
    open-loop run. ``truth()``: the world's attitude and rate now."""

    def __init__(self, control: ControlConfig, truth: Callable[[], Truth]) -> None:
        super().__init__(control)
        self._truth = truth

    def reference(self, mode, target, utc, ads: AdsOutput, orbit):
        now = self._truth()
        estimate = dataclasses.replace(ads.estimate, q=now.q.copy(), w=now.w_body.copy())
        return super().reference(
            mode, target, utc, dataclasses.replace(ads, estimate=estimate), orbit
        )


class Recorder(Protocol):
    def sample(self, thread: AdcsThread, record: TickRecord, truth: Truth) -> None:
        """Called after every tick, with the truth at the tick's end."""
        ...


@dataclass
class Flight:
    """What a run leaves: the flight software as it ended, and the run's own counts."""

    thread: AdcsThread
    side: InProcessSide
    stats: SchedulerStats
    world_faults: dict[str, Any]
    stored_rows: int
    store_integrity: bool
    wall_s: float


def fly(built: Built, recorders: list[Recorder], db_dir: str | None = None) -> Flight:
    """Fly ``built``: the flight software on the board side, ground's requests at their
    ticks, every recorder called after every tick."""
    wall = time.perf_counter()
    cfg, config = built.world, built.obc
    side = InProcessSide(cfg, built.setup.seed, built.board_law, built.board_firmware)
    if built.setup.faults:
        from fakes.faults import FaultSpec, faulty_sim_bus

        side.bus = faulty_sim_bus(side.bus, FaultSpec.parse(built.setup.faults))
    if db_dir is None and os.path.isdir("/dev/shm"):
        db_dir = "/dev/shm"  # RAM: the store's fsync per tick costs the disk, not the sim
    with tempfile.TemporaryDirectory(dir=db_dir) as tmp:
        store = HousekeepingStore(
            str(Path(tmp) / "hk.sqlite"),
            config.housekeeping.retention_days,
            max(config.housekeeping.commit_every, SIM_COMMIT_EVERY),
        )
        thread = AdcsThread(
            PicClient(side.bus),
            utc_now=lambda: cfg.start_unix + side.now(),
            utc_of_tick=lambda t: cfg.start_unix + t.index * 1.0,
            store=store,
            config=config,
        )
        if built.setup.guidance == "truth":
            thread.guidance = TruthGuidance(config.control, side.truth)
        commands = Telecommands(thread)
        requests = list(built.requests)
        progress = Progress(built.setup.scenario.name, built.duration_s)

        def tick(t) -> None:
            while requests and requests[0][0] <= t.index:
                _, body = requests.pop(0)
                reply = commands.handle(dict(body))
                if not reply.get("ok"):
                    raise RuntimeError(f"ground request {dict(body)} refused: {reply}")
            record = thread.tick(t)
            truth = side.truth()
            for r in recorders:
                r.sample(thread, record, truth)
            progress.update(t.index)

        scheduler = PeriodicScheduler(side, period=1.0)
        try:
            stats = scheduler.run(tick, duration=built.duration_s)
            world_faults = side.faults()
        finally:
            side.close()
        progress.close()
        store.commit()
        stored = store.count()
        store.close()
        integrity = integrity_ok(Path(tmp) / "hk.sqlite")
    return Flight(thread, side, stats, world_faults, stored, integrity, time.perf_counter() - wall)


def settled_in_ps(
    t: np.ndarray, mode: np.ndarray, ps_entries: np.ndarray, settle_s: float
) -> np.ndarray:
    """The samples the report judges PS's pointing on: in PS, at least ``settle_s`` after
    the latest entry into PS before them (``ps_entries``, not empty: the first one, and the
    return from CAM)."""
    latest = ps_entries[np.maximum(np.searchsorted(ps_entries, t, side="right") - 1, 0)]
    return (mode == "PS") & (t >= latest + settle_s)


class _Observer:
    """An ``observer(thread, record, truth)`` function as a recorder."""

    def __init__(self, observer) -> None:
        self.observer = observer

    def sample(self, thread: AdcsThread, record: TickRecord, truth: Truth) -> None:
        self.observer(thread, record, truth)


class _FaultCheck:
    """Every housekeeping frame the ADS was given, against the frames the PIC really sent
    (the faulty bus between them keeps those)."""

    def __init__(self) -> None:
        self.wrong_accepted = 0

    def sample(self, thread: AdcsThread, record: TickRecord, truth: Truth) -> None:
        if record.raw is not None:
            self.wrong_accepted += record.raw not in thread.pic.bus.true_answers


def run(
    scenario: str,
    seed: int = 0,
    duration: float | None = None,
    law: str = "pd",
    wheels: bool = False,
    keep_series: bool = False,
    db_dir: str | None = None,
    calibration_error: float = 0.1,
    faults: str | None = None,
    soak: bool = False,
    observer=None,
    ads_options: dict | None = None,
    truth: str = "nominal",
    dispersions: str | None = None,
    world: str = "own",
    year: int | None = None,
    guidance: str = "estimate",
    inertia_error: float | None = None,
    control_options: dict | None = None,
) -> dict:
    """Run one closed-loop scenario; returns the report (``--json``).

    ``faults``: a :mod:`fakes.faults` SPEC injected between the OBC and the board; the
    report then counts what was injected against what the OBC counted, and checks every
    housekeeping frame the ADS was given against the frames the PIC really sent.
    ``soak``: keep no time series (the report's statistics need them), only the memory
    the process holds, sampled once a simulated hour. ``observer(thread, record, truth)``
    is called after every tick (reliability campaigns watch the run through it).
    ``ads_options``: settings of the OBC's ``[ads]`` configuration to change. ``world``:
    who flies the truth (``own`` or ``basilisk``); ``year``: the scenario's start moved to
    that year (default: 2003, or 2026 on Basilisk, whose field model spans 2025–2030);
    ``guidance``: ``estimate``, or ``truth`` (:class:`TruthGuidance`); ``inertia_error``:
    ground measured the inertia to that fraction
    (:func:`tools.sim.scenario.ground_inertia_settings`); ``control_options``: settings of
    the OBC's ``[control]`` to change (the board's laws are tuned from it too)."""
    if guidance not in GUIDANCE:
        raise ValueError(f"guidance {guidance!r}: one of {', '.join(GUIDANCE)}")
    if wheels:
        law = "wheels"
    setup = Setup(
        SCENARIOS[scenario],
        seed,
        law,
        duration,
        calibration_error,
        faults,
        ads_options or {},
        truth,
        dispersions,
        world,
        year,
        guidance,
        inertia_error,
        control_options or {},
    )
    built = build(setup)
    series, memory = (None, _Memory()) if soak else (_Series(), None)
    check = _FaultCheck() if faults else None
    recorders = [r for r in (check, observer and _Observer(observer), memory or series) if r]
    flight = fly(built, recorders, db_dir)
    return report(built, flight, series, memory, check, keep_series)


def report(
    built: Built,
    flight: Flight,
    series: _Series | None,
    memory: _Memory | None,
    check: _FaultCheck | None = None,
    keep_series: bool = False,
) -> dict:
    """The run's report: the series' statistics (or the memory of a soak), the conditions,
    the scheduler's and the store's counts, and what was injected."""
    setup, thread, total = built.setup, flight.thread, built.duration_s
    name = setup.scenario.name
    if series is not None:
        result = series.report(
            name,
            total,
            flight.wall_s,
            thread,
            built.photo_window,
            setup.scenario,
            built.world.start_unix,
        )
    else:
        assert memory is not None
        result = {
            "scenario": name,
            "duration_s": total,
            "wall_s": flight.wall_s,
            "speed_x": total / flight.wall_s,
            "memory": memory.report(),
        }
    cal = built.calibration
    flown_ads = to_dict(built.obc)["ads"]
    result["conditions"] = {
        "seed": setup.seed,
        "law": setup.law,
        "reaction_wheels": setup.wheels,
        "initial_rate_deg_s": [math.degrees(x) for x in built.world.w0_rad_s],
        "tle": list(built.world.tle),
        "residual_dipole_am2": {
            "truth": list(cal.truth_am2),
            "calibrated": list(cal.calibrated_am2),
        },
        "unmodelled_torque_nm": cal.unmodelled_torque_nm,
        "truth": setup.truth,
        "world": setup.world,
        # what PS and CAM steered by: the estimate, or the truth (an oracle, not a satellite)
        "guidance": setup.guidance,
        "start_utc": utc_iso(built.world.start_unix),
        # what the scenario sets in the flight software beyond its defaults: ground's
        # calibration of the dipole, stated with its error
        "flight_settings": {
            "residual_dipole_am2": list(cal.calibrated_am2),
            "unmodelled_torque_nm": cal.unmodelled_torque_nm,
            "calibration_error": setup.calibration_error,
            **(
                {}
                if setup.inertia_error is None
                else {
                    "inertia_kg_m2": flown_ads.get("inertia_kg_m2"),
                    "inertia_uncertainty": flown_ads.get("inertia_uncertainty"),
                }
            ),
            # the [ads] settings the run changed, as the flight software's file states them
            **{name: flown_ads.get(name) for name in setup.ads_options},
            **{
                f"control.{name}": getattr(built.obc.control, name)
                for name in setup.control_options
            },
        },
    }
    if setup.truth == "dispersed":
        from dataclasses import asdict

        craft = asdict(built.world.spacecraft)
        craft.pop("faces")
        result["conditions"]["spacecraft"] = craft
    result["scheduler"] = {"ticks": flight.stats.ticks, "missed": flight.stats.missed}
    result["housekeeping"] = {"stored": flight.stored_rows, "integrity": flight.store_integrity}
    result["faults"] = {
        **flight.world_faults,
        "bus_failures": thread.pic.counters.failures,
        "ads_failures": thread.counters.ads_failures,
        "implausible_ticks": thread.ads.implausible_ticks,
    }
    if check is not None:
        result["injected"] = _injected(flight.side.bus, thread, flight.side, check.wrong_accepted)
    if keep_series and series is not None:
        result["series"] = series.as_dict()
    return result


def _injected(faulty, thread: AdcsThread, side: InProcessSide, wrong_accepted: int) -> dict:
    """What was injected against what the OBC counted (its housekeeping counters)."""
    from collections import Counter

    by_direction: Counter[str] = Counter()
    for i in faulty.log:
        if i.effective:
            by_direction[i.direction] += 1
    silent = Counter(i.silent for i in faulty.log if i.silent)
    c = thread.pic.counters
    return {
        "spec": faulty.spec.rates
        | {"timed": [f"{f.kind}={f.value}@{f.at_s}" for f in faulty.spec.timed]},
        "transactions": faulty.transactions,
        "effective_faults": sum(faulty.counts.values()),
        "by_kind": dict(faulty.counts),
        "by_direction": dict(by_direction),
        # Faults the master sees (all but corrupted writes the slave acknowledged), and
        # what became of those it cannot see: the PIC rejected them (and reports it in
        # error bit 13) or took them (they passed its checks).
        "master_can_see": sum(1 for i in faulty.log if i.effective and not i.silent),
        "silent_writes": {"rejected": silent["rejected"], "taken": silent["taken"]},
        # Each time the PIC had a rejection to report: did bit 13 reach the OBC intact?
        "bit_13_reports": {k: faulty.rejection_reports[k] for k in ("reported", "lost")},
        "obc_counted": {
            "checksum_errors": c.checksum_errors,
            "frame_errors": c.frame_errors,
            "bus_errors": c.bus_errors,
            "disagreements": c.disagreements,
            "unconfirmed": c.unconfirmed,
            "pic_rejections": c.pic_rejections,
            "alg_onoff_restored": c.alg_onoff_restored,
            "failures": c.failures,
        },
        "pic_frames_rejected": side.loop.emulator.frames_rejected,
        "wrong_frames_accepted": wrong_accepted,
        "board_faults_applied": [
            {"t": t, "fault": f"{f.kind}={f.value}"}
            for t, f in (faulty.board.applied if faulty.board else [])
        ],
    }


class _Memory:
    """Resident memory of this process, once a simulated hour (Linux ``/proc``)."""

    def __init__(self) -> None:
        self.samples: list[tuple[int, float]] = []

    def sample(self, thread: AdcsThread, record: TickRecord, truth: Truth) -> None:
        if record.tick % 3600 == 0:
            self.samples.append((record.tick, _rss_mb()))

    def report(self) -> dict:
        if not self.samples:
            return {}
        after_first_hour = [mb for t, mb in self.samples if t >= 3600] or [self.samples[0][1]]
        return {
            "rss_mb_first": self.samples[0][1],
            "rss_mb_after_1h": after_first_hour[0],
            "rss_mb_last": self.samples[-1][1],
            "rss_mb_max": max(mb for _, mb in self.samples),
            "growth_mb_after_1h": self.samples[-1][1] - after_first_hour[0],
            "samples": len(self.samples),
        }


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        pages = int(f.read().split()[1])
    return pages * os.sysconf("SC_PAGE_SIZE") / 2**20


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b) / float(np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _body_to_eci(q: np.ndarray, v_body: np.ndarray) -> np.ndarray:
    """``A(q)ᵀ v`` for rows of scalar-last quaternions ``q`` (N, 4) and one vector ``v``
    or one per row (N, 3): ``(q₄² − |e|²) v + 2 e (e·v) + 2 q₄ (e × v)``. With ``q``'s
    conjugate it is ``A(q) v``, ECI to body."""
    e, q4 = q[:, :3], q[:, 3:4]
    e_dot_v = e @ v_body if v_body.ndim == 1 else np.sum(e * v_body, axis=1)
    return (
        (q4**2 - np.sum(e * e, axis=1, keepdims=True)) * v_body
        + 2 * e * e_dot_v[:, None]
        + 2 * q4 * np.cross(e, v_body)
    )


def _unit_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles between rows of unit vectors."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, axis=1), -1.0, 1.0)))


_NO_ESTIMATE = np.full(4, np.nan)


class _Series:
    """The truth after each tick; the errors are worked out for the whole run at once."""

    def __init__(self) -> None:
        self.t: list[float] = []
        self.mode: list[str] = []
        self.q: list[np.ndarray] = []
        self.w: list[np.ndarray] = []
        self.sun: list[np.ndarray] = []
        self.q_est: list[np.ndarray] = []
        self.camera_error: list[float] = []
        self.r: list[np.ndarray] = []
        self.v: list[np.ndarray] = []
        self.sunlit: list[bool] = []
        self.duty: list[float] = []
        self.slewing: list[bool] = []
        self._done: dict | None = None

    def sample(self, thread: AdcsThread, record: TickRecord, s: Truth) -> None:
        self.t.append(s.elapsed_s)
        self.mode.append(thread.modes.mode.value)
        self.q.append(s.q)
        self.w.append(s.w_body)
        self.sun.append(s.sun_eci)
        if self.mode[-1] == "CAM":  # the camera axis is judged only where it is flown
            a_t = _body_to_eci(s.q[None, :], CAMERA_AXIS_BODY)[0]
            line_of_sight = site_eci_m(*AALBORG, s.t_unix) - s.r_eci_m
            self.camera_error.append(_angle_deg(a_t, line_of_sight))
        else:
            self.camera_error.append(math.nan)
        self.r.append(s.r_eci_m)
        self.v.append(s.v_eci_m_s)
        est = record.ads.estimate if record.ads else None
        self.q_est.append(est.q if est is not None and est.q is not None else _NO_ESTIMATE)
        self.sunlit.append(s.eclipse_fraction >= 1.0)
        self.duty.append(float(np.abs(s.coil_duty).mean()))
        self.slewing.append(thread.guidance.slewing)

    @property
    def rate(self) -> np.ndarray:
        return np.degrees(np.linalg.norm(np.array(self.w), axis=1))

    @property
    def sun_error(self) -> np.ndarray:
        corner = _body_to_eci(np.array(self.q), SUN_CORNER_BODY)
        return _unit_angle_deg(corner, np.array(self.sun))

    def roll_deg(self, i: int) -> float:
        """Tick ``i``'s rotation about the Sun line away from PS's second constraint: the
        angle about the Sun corner of ``q ⊗ q_ref⁻¹``, ``q_ref`` the PS reference of the
        truth (flightsw.reference), at most 180°."""
        q_ref = power_save_reference(self.sun[i], self.r[i], self.v[i])
        d = multiply(self.q[i], conjugate(q_ref))
        return math.degrees(2 * math.atan2(abs(float(d[:3] @ SUN_CORNER_BODY)), abs(d[3])))

    @property
    def knowledge(self) -> np.ndarray:
        """``2 atan2(|vec(q̂ ⊗ q⁻¹)|, |q̂·q|)`` per tick (NaN without an estimate)."""
        dot = np.abs(np.sum(np.array(self.q_est) * np.array(self.q), axis=1))
        return np.degrees(2 * np.arctan2(np.sqrt(np.maximum(0.0, 1 - dot * dot)), dot))

    @property
    def sun_knowledge(self) -> np.ndarray:
        """The angle between the Sun's direction in the body at the estimate and at the
        truth, per tick (NaN without an estimate): the part of the knowledge error that
        moves the Sun in the body, which sun pointing follows; a rotation about the Sun
        line leaves it 0."""
        conjugate_rows = np.array([-1.0, -1.0, -1.0, 1.0])
        q, q_est = np.array(self.q) * conjugate_rows, np.array(self.q_est) * conjugate_rows
        sun = np.array(self.sun)
        sun = sun / np.linalg.norm(sun, axis=1, keepdims=True)
        return _unit_angle_deg(_body_to_eci(q_est, sun), _body_to_eci(q, sun))

    def as_dict(self) -> dict:
        return {
            "t": self.t,
            "rate_deg_s": self.rate.tolist(),
            "mode": self.mode,
            "sun_pointing_error_deg": self.sun_error.tolist(),
            "camera_error_deg": self.camera_error,
            "knowledge_error_deg": self.knowledge.tolist(),
            "sunlit": self.sunlit,
        }

    def report(self, name, duration, wall_s, thread, photo_window, spec: Scenario, start) -> dict:
        t = np.array(self.t)
        rate = np.array(self.rate)
        mode = np.array(self.mode)
        sunlit = np.array(self.sunlit, dtype=bool)
        sun_err = np.array(self.sun_error)
        cam_err = np.array(self.camera_error)
        transitions = [
            [tr.t - start, tr.target.value, tr.label, tr.cause] for tr in thread.modes.transitions
        ]
        timeline = [[tr[0], tr[1]] for tr in transitions]
        detumble_time = None
        in_dt = np.nonzero(mode == "DT")[0]
        if len(in_dt):
            # From entering DT to the rate falling below 0.5°/s for the rest of DT.
            first, last = in_dt[0], in_dt[-1]
            fast = np.nonzero(rate[first : last + 1] >= DETUMBLED_DEG_S)[0]
            settled = first + (fast[-1] + 1 if len(fast) else 0)
            if settled <= last:
                detumble_time = float(t[settled] - t[first])
        ps_entries = np.array([tr[0] for tr in transitions if tr[1] == "PS"])
        pointing = {"sunlit": None, "eclipse": None, "photo": None}
        roll = slewing = None
        if len(ps_entries):
            # Settled: at least settle_s after the latest entry into PS (the first one, and
            # the return from CAM).
            judged = settled_in_ps(t, mode, ps_entries, spec.settle_s)
            pointing["sunlit"] = error_stats(sun_err[judged & sunlit])
            pointing["eclipse"] = error_stats(sun_err[judged & ~sunlit])
            roll = error_stats([self.roll_deg(i) for i in np.nonzero(judged)[0]])
            if judged.any():
                slewing = float(np.mean(np.array(self.slewing)[judged]))
        if photo_window is not None:
            in_photo = (t >= photo_window[0]) & (t < photo_window[1]) & (mode == "CAM")
            pointing["photo"] = error_stats(cam_err[in_photo])
        knowledge = np.array(self.knowledge)
        judged_k = np.isfinite(knowledge) & np.isin(mode, ["PS", "CAM"])
        sun_knowledge = self.sun_knowledge
        end = float(t[-1]) if len(t) else 0.0
        judging = {
            "detumble_time_s": f"from entering DT to the body rate staying below "
            f"{DETUMBLED_DEG_S} °/s for the rest of DT",
            "pointing_error_deg.sunlit": f"PS samples in sunlight from {spec.settle_s:.0f} s "
            "after each entry into PS (the first, and the return from CAM)",
            "pointing_error_deg.eclipse": f"PS samples in eclipse from {spec.settle_s:.0f} s "
            "after each entry into PS",
            "pointing_error_deg.photo": "CAM samples inside the photo window",
            "ps_roll_deg": "the PS samples judged for pointing",
            "ps_slewing_fraction": "the PS samples judged for pointing where PS slewed onto "
            "the Sun instead of holding it",
            "knowledge_error_deg": "every PS and CAM sample with an estimate",
            "sun_knowledge_error_deg": "the Sun's direction in the body, at the estimate "
            "against the truth: every PS and CAM sample with an estimate, in sunlight and "
            "in eclipse",
        }
        reasons: dict[str, str] = {}
        if detumble_time is None:
            reasons["detumble_time_s"] = (
                "never in DT"
                if not len(in_dt)
                else f"the rate was still at or above {DETUMBLED_DEG_S} °/s when DT ended"
            )
        for light in ("sunlit", "eclipse"):
            if pointing[light] is None:
                if not len(ps_entries):
                    why = "never in PS"
                elif not np.any((mode == "PS") & (t >= ps_entries[0] + spec.settle_s)):
                    why = (
                        f"judging starts {spec.settle_s:.0f} s after entering PS "
                        f"(at {ps_entries[0] + spec.settle_s:.0f} s); the run ended at "
                        f"{end:.0f} s"
                    )
                else:
                    why = f"no settled PS sample in {'sunlight' if light == 'sunlit' else light}"
                reasons[f"pointing_error_deg.{light}"] = why
        if pointing["photo"] is None:
            reasons["pointing_error_deg.photo"] = (
                "no photo planned in this scenario"
                if photo_window is None
                else "no CAM sample inside the photo window"
            )
        if roll is None:
            reasons["ps_roll_deg"] = reasons.get("pointing_error_deg.sunlit", "no PS samples")
        if slewing is None:
            reasons["ps_slewing_fraction"] = reasons["ps_roll_deg"]
        if not judged_k.any():
            reasons["knowledge_error_deg"] = "never in PS or CAM with an estimate"
        sun_k = {
            light: error_stats(sun_knowledge[judged_k & lit])
            for light, lit in (("sunlit", sunlit), ("eclipse", ~sunlit))
        }
        for light, stats in sun_k.items():
            if stats is None:
                reasons[f"sun_knowledge_error_deg.{light}"] = (
                    f"no PS or CAM sample with an estimate in "
                    f"{'sunlight' if light == 'sunlit' else light}"
                )
        return {
            "scenario": name,
            "duration_s": duration,
            "wall_s": wall_s,
            "speed_x": duration / wall_s if wall_s > 0 else None,
            "detumble_time_s": detumble_time,
            "pointing_error_deg": pointing,
            "ps_roll_deg": roll,
            "ps_slewing_fraction": slewing,
            "knowledge_error_deg": error_stats(knowledge[judged_k]),
            "sun_knowledge_error_deg": sun_k,
            "mode_timeline": timeline,
            "transitions": transitions,
            "modes_visited": sorted(set(self.mode)),
            "coil_duty_mean": float(np.mean(self.duty)) if self.duty else None,
            "photo_window_s": None if photo_window is None else list(photo_window),
            "final_rate_deg_s": float(rate[-1]) if len(rate) else None,
            "judging": judging,
            "null_reasons": reasons,
        }
