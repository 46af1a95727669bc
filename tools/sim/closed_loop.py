"""Closed-loop scenarios: the whole flight software steering the truth world.

    AdcsThread (real, 1 Hz, on the world's clock) ── module 2/3 ──► emulated PIC ──► coils
         ▲  housekeeping (the real codec over the in-memory bus)          │ (and wheels)
         └────────────── front ends ◄──────── truth world ◄───────────────┘

The scheduler is the flight one (:class:`flightsw.scheduler.PeriodicScheduler`); its clock
is the board side (:class:`tools.sim.sides.InProcessSide`), whose ``sleep_until`` steps
the world, so a tick happens when the world has reached its deadline and the run goes as
fast as the code allows. Ground acts
through the DHCS request path (:meth:`AdcsThread.serve`): a mode command, a flight-plan
entry. The truth is sampled after every tick for the report.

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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fakes.simworld import tumbling_config
from fakes.world import WorldConfig
from fakes.world.orbit import make_tle
from flightsw.adcs_thread import AdcsThread
from flightsw.ads.config import ProcessingConfig
from flightsw.ads.quaternion import conjugate, multiply
from flightsw.config import AdcsConfig, ControlConfig
from flightsw.hkstore import HousekeepingStore, integrity_ok
from flightsw.pic_client import PicClient
from flightsw.reference import (
    CAMERA_AXIS_BODY,
    SUN_CORNER_BODY,
    power_save_reference,
    site_eci_m,
)
from flightsw.scheduler import PeriodicScheduler
from flightsw.telecommands import Telecommands
from hal.pic.control import POINTING_LAWS, WheelPD
from tools.sim.harness import Progress, error_stats, sun_plane_raan
from tools.sim.sides import InProcessSide, Truth

START = 1056199500.0  # 2003-06-21 12:45:00 UTC, the date of table 11.1
ORBIT_S = 2 * math.pi / math.sqrt(3.986004418e14 / (6_378_137.0 + 700e3) ** 3)
AALBORG = (57.05, 9.92)
DETUMBLED_DEG_S = 0.5
PHOTO_ELEVATION_DEG = 30.0  # the photo window: the target at least this high


@dataclass
class Scenario:
    name: str
    duration_s: float
    initial_rate_deg_s: float  # each axis uniform in ±this
    ground: list[tuple[float, dict]] = field(default_factory=list)  # (elapsed s, request)
    photo: bool = False  # plan a photo of Aalborg on the first daylit pass
    photo_after_s: float = 0.0  # ... that starts after this
    settle_s: float = 0.0  # pointing statistics from this long after PS is first entered
    lead_s: float | None = None  # start the world this long before the photo window


SCENARIOS = {
    "detumble": Scenario(
        "detumble", 1.5 * ORBIT_S + 600, 10.0, [(3.0, {"cmd": "mode", "mode": "DT"})]
    ),
    "sun-pointing": Scenario(
        "sun-pointing",
        5 * ORBIT_S,
        0.5,
        [(3.0, {"cmd": "mode", "mode": "PS"})],
        settle_s=2 * ORBIT_S,  # the magnetorquer loop takes about two orbits
    ),
    "camera": Scenario(
        "camera",
        0.0,  # set from the pass found
        0.2,
        [(3.0, {"cmd": "mode", "mode": "PS"})],
        photo=True,
        photo_after_s=0.0,
        settle_s=ORBIT_S,
        lead_s=1.5 * ORBIT_S,
    ),
    "mission": Scenario(
        "mission",
        86400.0,
        5.0,
        [(60.0, {"cmd": "mode", "mode": "DT"})],
        photo=True,
        photo_after_s=6 * 3600.0,
        settle_s=ORBIT_S,
    ),
}


def world_config(
    seed: int, wheels: bool, rate_deg_s: float, start: float = START, tle_epoch: float = START
) -> WorldConfig:
    """The ``sim://`` world (:func:`fakes.simworld.tumbling_config`) on a 10:30
    sun-synchronous orbit whose TLE has its epoch at ``tle_epoch``."""
    tle = make_tle(tle_epoch, raan_rad=sun_plane_raan(tle_epoch, -22.5))  # descending node
    config = tumbling_config(tle, start, rate_deg_s, seed)
    return dataclasses.replace(config, reaction_wheels=wheels)


def elevation_deg(site_eci: np.ndarray, r_eci: np.ndarray) -> float:
    up = site_eci / np.linalg.norm(site_eci)
    los = r_eci - site_eci
    return math.degrees(math.asin(float(up @ los) / float(np.linalg.norm(los))))


def find_photo_pass(
    config: WorldConfig, after_s: float, within_s: float = 2 * 86400.0
) -> tuple[float, float, float]:
    """The first daylit pass of Aalborg above :data:`PHOTO_ELEVATION_DEG` after
    ``after_s``: ``(window start, window end, culmination elevation)``, elapsed seconds.
    Planned on the ground from the same TLE the OBC flies."""
    from fakes.world.ephemeris import sun_position_teme
    from fakes.world.orbit import Sgp4Orbit

    orbit = Sgp4Orbit(*config.tle)
    start = config.start_unix
    t, inside, best = after_s, None, 0.0
    while t < after_s + within_s:
        u = start + t
        r, _ = orbit.position_velocity(u)
        site = site_eci_m(*AALBORG, u)
        el = elevation_deg(site, r)
        daylit = el >= PHOTO_ELEVATION_DEG and float(site @ sun_position_teme(u)[0]) > 0
        if daylit:
            inside = t if inside is None else inside
            best = max(best, el)
        elif inside is not None:
            return inside, t, best
        t += 5.0
    raise RuntimeError("no daylit pass of the target found in two days")


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b) / float(np.linalg.norm(a) * np.linalg.norm(b))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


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
) -> dict:
    """Run one closed-loop scenario; returns the report (``--json``).

    ``faults``: a :mod:`fakes.faults` SPEC injected between the OBC and the board; the
    report then counts what was injected against what the OBC counted, and checks every
    housekeeping frame the ADS was given against the frames the PIC really sent.
    ``soak``: keep no time series (the report's statistics need them), only the memory
    the process holds, sampled once a simulated hour. ``observer(thread, record, truth)``
    is called after every tick (reliability campaigns watch the run through it).
    ``ads_options``: settings of the OBC's ``[ads]`` configuration to change."""
    spec = SCENARIOS[scenario]
    if wheels:
        law = "wheels"
    elif law == "wheels":
        wheels = True
    wall = time.perf_counter()
    cfg = world_config(seed, wheels, spec.initial_rate_deg_s)
    photo_window = None
    total = spec.duration_s if duration is None else duration
    plan = None
    if spec.photo:
        w0, w1, culmination = find_photo_pass(cfg, spec.photo_after_s)
        if spec.lead_s is not None:  # start the run this long before the window
            shift = max(0.0, w0 - spec.lead_s)
            cfg = world_config(seed, wheels, spec.initial_rate_deg_s, START + shift)
            w0, w1 = w0 - shift, w1 - shift
        photo_window = (w0, w1, culmination)
        # CAM from 10 minutes before the window (the slew) to its end (transition G).
        plan = {
            "cmd": "plan_add",
            "start": cfg.start_unix + w0 - 600.0,
            "end": cfg.start_unix + w1,
            "lat": AALBORG[0],
            "lon": AALBORG[1],
        }
        if duration is None and spec.duration_s == 0.0:
            total = w1 + 1200.0
    # Ground calibrated the satellite's residual dipole to within ``calibration_error`` of
    # its magnitude (a seeded error in a random direction): the OBC's EKF and the
    # magnetorquer law both use the calibrated value.
    truth_residual = np.asarray(cfg.residual_dipole_am2)
    direction = np.random.default_rng([seed, 9]).normal(size=3)
    calibrated = truth_residual + calibration_error * np.linalg.norm(truth_residual) * (
        direction / np.linalg.norm(direction)
    )
    left_nm = max(1e-9, calibration_error * float(np.linalg.norm(truth_residual)) * 5e-5)
    settings = {
        "residual_dipole_am2": tuple(calibrated),
        "unmodelled_torque_nm": left_nm,  # what calibration left, in a field up to 50 µT
    }
    ads = dataclasses.replace(ProcessingConfig(), **(settings | (ads_options or {})))
    config = AdcsConfig(
        ads=ads, tle=cfg.tle, control=ControlConfig("wheels" if wheels else "magnetorquers")
    )
    c = config.control  # the board flies the gains the OBC is configured with (its models)
    if wheels:
        pointing_law = WheelPD(
            natural_frequency_rad_s=c.wheel_natural_frequency_rad_s,
            damping=c.wheel_damping,
            max_wheel_torque_nm=c.max_wheel_torque_nm,
        )
    else:  # the magnetorquer laws, with the calibrated residual dipole
        pointing_law = POINTING_LAWS[law](
            natural_frequency_rad_s=c.magnetorquer_natural_frequency_rad_s,
            camera_natural_frequency_rad_s=c.magnetorquer_camera_natural_frequency_rad_s,
            damping=c.magnetorquer_damping,
            residual_dipole_am2=tuple(calibrated),
        )
    side = InProcessSide(cfg, seed, pointing_law)
    faulty = None
    if faults:
        from fakes.faults import FaultSpec, faulty_sim_bus

        faulty = faulty_sim_bus(side.bus, FaultSpec.parse(faults))
        side.bus = faulty
    memory = _Memory() if soak else None
    wrong_accepted = 0
    if db_dir is None and os.path.isdir("/dev/shm"):
        db_dir = "/dev/shm"  # RAM: the store's fsync per tick costs the disk, not the sim
    with tempfile.TemporaryDirectory(dir=db_dir) as tmp:
        store = HousekeepingStore(
            str(Path(tmp) / "hk.sqlite"),
            config.housekeeping.retention_days,
            config.housekeeping.commit_every,
        )
        thread = AdcsThread(
            PicClient(side.bus),
            utc_now=lambda: cfg.start_unix + side.now(),
            utc_of_tick=lambda t: cfg.start_unix + t.index * 1.0,
            store=store,
            config=config,
        )
        commands = Telecommands(thread)
        requests = sorted(spec.ground + ([(1.0, plan)] if plan else []), key=lambda x: x[0])
        series = _Series()
        progress = Progress(scenario, total)

        def tick(t) -> None:
            nonlocal wrong_accepted
            while requests and requests[0][0] <= t.index:
                _, body = requests.pop(0)
                reply = commands.handle(dict(body))
                if not reply.get("ok"):
                    raise RuntimeError(f"ground request {body} refused: {reply}")
            record = thread.tick(t)
            if faulty is not None and record.raw is not None:
                wrong_accepted += record.raw not in faulty.true_answers
            if observer is not None:
                observer(thread, record, side.truth())
            if memory is not None:
                memory.sample(t.index)
            else:
                series.sample(side.truth(), thread, record)
            progress.update(t.index)

        scheduler = PeriodicScheduler(side, period=1.0)
        try:
            stats = scheduler.run(tick, duration=total)
            faults = side.faults()
        finally:
            side.close()
        progress.close()
        stored = store.count()
        store.close()
        integrity = integrity_ok(Path(tmp) / "hk.sqlite")
    wall_s = time.perf_counter() - wall
    if memory is None:
        result = series.report(scenario, total, wall_s, thread, photo_window, spec, cfg.start_unix)
    else:
        result = {
            "scenario": scenario,
            "duration_s": total,
            "wall_s": wall_s,
            "speed_x": total / wall_s,
            "memory": memory.report(),
        }
    result["conditions"] = {
        "seed": seed,
        "law": law,
        "reaction_wheels": wheels,
        "initial_rate_deg_s": [math.degrees(x) for x in cfg.w0_rad_s],
        "tle": list(cfg.tle),
        "residual_dipole_am2": {"truth": list(truth_residual), "calibrated": list(calibrated)},
        "unmodelled_torque_nm": left_nm,
    }
    result["scheduler"] = {"ticks": stats.ticks, "missed": stats.missed}
    result["housekeeping"] = {"stored": stored, "integrity": integrity}
    result["faults"] = {
        **faults,
        "bus_failures": thread.pic.counters.failures,
        "ads_failures": thread.ads_failures,
        "implausible_ticks": thread.ads.implausible_ticks,
    }
    if faulty is not None:
        result["injected"] = _injected(faulty, thread, side, wrong_accepted)
    if keep_series and memory is None:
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

    def sample(self, tick: int) -> None:
        if tick % 3600 == 0:
            self.samples.append((tick, _rss_mb()))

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


def _body_to_eci(q: np.ndarray, v_body: np.ndarray) -> np.ndarray:
    """``A(q)ᵀ v`` for rows of scalar-last quaternions ``q`` (N, 4):
    ``(q₄² − |e|²) v + 2 e (e·v) + 2 q₄ (e × v)``."""
    e, q4 = q[:, :3], q[:, 3:4]
    return (
        (q4**2 - np.sum(e * e, axis=1, keepdims=True)) * v_body
        + 2 * e * (e @ v_body)[:, None]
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
        self._done: dict | None = None

    def sample(self, s: Truth, thread: AdcsThread, record) -> None:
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
        roll = None
        if len(ps_entries):
            # Settled: at least settle_s after the latest entry into PS (the first one, and
            # the return from CAM).
            latest = ps_entries[np.maximum(np.searchsorted(ps_entries, t, side="right") - 1, 0)]
            judged = (mode == "PS") & (t >= latest + spec.settle_s)
            pointing["sunlit"] = error_stats(sun_err[judged & sunlit])
            pointing["eclipse"] = error_stats(sun_err[judged & ~sunlit])
            roll = error_stats([self.roll_deg(i) for i in np.nonzero(judged)[0]])
        if photo_window is not None:
            in_photo = (t >= photo_window[0]) & (t < photo_window[1]) & (mode == "CAM")
            pointing["photo"] = error_stats(cam_err[in_photo])
        knowledge = np.array(self.knowledge)
        judged_k = np.isfinite(knowledge) & np.isin(mode, ["PS", "CAM"])
        return {
            "scenario": name,
            "duration_s": duration,
            "wall_s": wall_s,
            "speed_x": duration / wall_s if wall_s > 0 else None,
            "detumble_time_s": detumble_time,
            "pointing_error_deg": pointing,
            "ps_roll_deg": roll,
            "knowledge_error_deg": error_stats(knowledge[judged_k]),
            "mode_timeline": timeline,
            "transitions": transitions,
            "modes_visited": sorted(set(self.mode)),
            "coil_duty_mean": float(np.mean(self.duty)) if self.duty else None,
            "photo_window_s": None if photo_window is None else list(photo_window),
            "final_rate_deg_s": float(rate[-1]) if len(rate) else None,
        }
