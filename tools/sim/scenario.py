"""Scenarios as data: what a closed-loop run flies, and what it is built from.

A :class:`Scenario` is a row of the table (how long, how fast the tumble, what ground
sends, whether a photo is planned); a :class:`Setup` is one run of it (the seed, the law,
what ground knows of the satellite); :func:`build` turns a setup into the parts a run needs
(:class:`Built`): the truth world's configuration, the OBC's configuration, the board's
pointing law (its gains from the OBC's ``[control]``, one source) and the ground requests
on the run's clock. :mod:`tools.sim.closed_loop` flies it.

The epoch and the orbit period every scenario shares are here, once.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from fakes.simworld import tumbling_config
from fakes.world import WorldConfig
from fakes.world.frames import calendar_unix
from fakes.world.orbit import EARTH_EQUATORIAL_RADIUS_M, MU_EARTH, make_tle
from flightsw.ads.config import ProcessingConfig
from flightsw.ads.dynamics import inertia_tensor, is_rigid
from flightsw.config import AdcsConfig, ControlConfig
from flightsw.reference import site_eci_m
from hal.pic.control import POINTING_LAWS, BDot, WheelPD
from hal.pic.firmware import FirmwareConfig
from tools.sim.harness import sun_plane_raan

START_UNIX = 1056199500.0  # 2003-06-21 12:45:00 UTC, the date of table 11.1
WORLDS = ("own", "basilisk")  # who flies the truth: fakes.world, or Basilisk (fakes.basilisk)
# Basilisk's field (WMM2025) is valid 2025–2030: its scenarios start in 2026 unless told.
DEFAULT_YEAR = {"own": 2003, "basilisk": 2026}


def start_unix(year: int | None = None, world: str = "own") -> float:
    """Table 11.1's instant, 21 June 12:45 UTC, in ``year`` (None: the world's default,
    :data:`DEFAULT_YEAR`): the same season and hour, so the same geometry of Sun and orbit."""
    if world not in WORLDS:
        raise ValueError(f"world must be one of {WORLDS}, got {world!r}")
    year = DEFAULT_YEAR[world] if year is None else year
    if not 1957 <= year <= 2100:
        raise ValueError(f"year must be 1957-2100, got {year}")
    return calendar_unix(year, 6, 21, 12, 45)


# The truth's 700 km orbit: its period, to size the scenarios.
ORBIT_S = 2 * math.pi / math.sqrt(MU_EARTH / (EARTH_EQUATORIAL_RADIUS_M + 700e3) ** 3)
AALBORG = (57.05, 9.92)
PHOTO_ELEVATION_DEG = 30.0  # the photo window: the target at least this high


@dataclass(frozen=True)
class Scenario:
    name: str
    duration_s: float  # 0: from the photo pass found
    initial_rate_deg_s: float  # each axis uniform in ±this
    ground: tuple[tuple[float, Mapping[str, Any]], ...] = ()  # (elapsed s, request)
    photo: bool = False  # plan a photo of Aalborg on the first daylit pass
    photo_after_s: float = 0.0  # ... that starts after this
    settle_s: float = 0.0  # pointing statistics from this long after PS is first entered
    lead_s: float | None = None  # start the world this long before the photo window


def _command(mode: str) -> Mapping[str, Any]:
    return MappingProxyType({"cmd": "mode", "mode": mode})


SCENARIOS = {
    s.name: s
    for s in (
        Scenario("detumble", 1.5 * ORBIT_S + 600, 10.0, ((3.0, _command("DT")),)),
        Scenario(
            "sun-pointing",
            5 * ORBIT_S,
            0.5,
            ((3.0, _command("PS")),),
            settle_s=2 * ORBIT_S,  # the magnetorquer loop takes about two orbits
        ),
        Scenario(
            "camera",
            0.0,
            0.2,
            ((3.0, _command("PS")),),
            photo=True,
            settle_s=ORBIT_S,
            lead_s=1.5 * ORBIT_S,
        ),
        Scenario(
            "mission",
            86400.0,
            5.0,
            ((60.0, _command("DT")),),
            photo=True,
            photo_after_s=6 * 3600.0,
            settle_s=ORBIT_S,
        ),
    )
}


@dataclass(frozen=True)
class Setup:
    """One run of a scenario. ``seed`` draws the truth (its spacecraft, tumble, noise) and
    ground's calibration error; ``calibration_error``: how far ground's measurement of the
    residual dipole is off, as a fraction of its size; ``faults``: a :mod:`fakes.faults`
    SPEC between the OBC and the board; ``ads_options``: ``[ads]`` settings to change;
    ``inertia_error``: ground's measurement of the inertia (:func:`ground_inertia_settings`);
    ``truth``: ``nominal`` flies the design's satellite, ``dispersed`` one as built, drawn
    for the seed (:mod:`fakes.world.dispersions`; the scenario keeps its own orbit, season
    and tumble, which its ground plan depends on); ``guidance``: ``estimate`` (the flight
    software as it flies) or ``truth`` (its references made from the truth's attitude and
    rate: what the control loop does with perfect knowledge)."""

    scenario: Scenario
    seed: int = 0
    law: str = "pd"  # "pd", "smc" or "wheels"
    duration_s: float | None = None  # the scenario's own when None
    calibration_error: float = 0.1
    faults: str | None = None
    ads_options: Mapping[str, Any] = field(default_factory=dict)
    truth: str = "nominal"
    dispersions: str | None = None  # a TOML file of them (None: the shipped defaults)
    world: str = "own"  # who flies the truth: "own" or "basilisk"
    year: int | None = None  # the scenario's start in this year (None: the world's default)
    # What PS and CAM steer by: the flight software's estimate, or the truth's attitude and
    # rate (an oracle: the loop's own error, measured apart from the knowledge's).
    guidance: str = "estimate"
    # Ground measured the inertia of the satellite as built to this fraction of its mean
    # moment per element and uploaded it (None: the flight software flies the design's).
    inertia_error: float | None = None
    # [control] settings to change (the board's laws are tuned from the same section).
    control_options: Mapping[str, Any] = field(default_factory=dict)

    @property
    def wheels(self) -> bool:
        return self.law == "wheels"


@dataclass(frozen=True)
class Calibration:
    """What ground measured of the satellite's residual dipole, beside the truth."""

    truth_am2: np.ndarray
    calibrated_am2: np.ndarray
    unmodelled_torque_nm: float  # what the calibration left, in a field up to 50 µT


@dataclass(frozen=True)
class Built:
    setup: Setup
    world: WorldConfig
    obc: AdcsConfig
    board_law: Any  # a hal.pic.control law, configured from obc.control
    board_firmware: FirmwareConfig  # the board's other settings (its B-dot's dipole)
    requests: tuple[tuple[float, Mapping[str, Any]], ...]  # (tick, DHCS request), in order
    duration_s: float
    photo_window: tuple[float, float, float] | None  # (start, end, culmination °), elapsed
    calibration: Calibration


def world_config(
    seed: int,
    wheels: bool,
    rate_deg_s: float,
    start: float = START_UNIX,
    tle_epoch: float = START_UNIX,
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


def ground_calibration(world: WorldConfig, seed: int, error: float) -> Calibration:
    """Ground calibrated the satellite's residual dipole to within ``error`` of its
    magnitude (a seeded error in a random direction): the OBC's EKF and the magnetorquer
    law both use the calibrated value."""
    truth = np.asarray(world.residual_dipole_am2)
    direction = np.random.default_rng([seed, 9]).normal(size=3)
    calibrated = truth + error * np.linalg.norm(truth) * (direction / np.linalg.norm(direction))
    left_nm = max(1e-9, error * float(np.linalg.norm(truth)) * 5e-5)
    return Calibration(truth, calibrated, left_nm)


def ground_inertia_settings(world: WorldConfig, seed: int, error: float) -> dict:
    """Ground measured the satellite's inertia before launch (a pendulum test of the
    satellite as built): each of the six elements off by a seeded error of ``error`` × the
    mean moment, 1σ (its own random stream). The flight settings of that measurement: its
    elements, and ``error`` as the prior of the EKF's inertia states."""
    if not 0.0 < error <= 0.5:
        raise ValueError(f"the inertia's measurement error must be in (0, 0.5], got {error}")
    truth = np.asarray(world.spacecraft.inertia_kg_m2, dtype=float)
    elements = truth[[0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2]]  # Ixx Iyy Izz Ixy Ixz Iyz
    mean_moment = float(np.trace(truth)) / 3.0
    rng = np.random.default_rng([seed, 10])
    for _ in range(100):
        measured = elements + rng.normal(scale=error * mean_moment, size=6)
        if is_rigid(inertia_tensor(measured)):
            return {"inertia_kg_m2": tuple(map(float, measured)), "inertia_uncertainty": error}
    raise ValueError(f"an inertia measured to {error} is not a rigid body's")


def board_law(control: ControlConfig, law: str, calibration: Calibration):
    """The PIC's pointing law, tuned from the OBC's ``[control]`` (the one source)."""
    if law == "wheels":
        return WheelPD(tuning=control.gains())
    return POINTING_LAWS[law](
        tuning=control.gains(), residual_dipole_am2=tuple(calibration.calibrated_am2)
    )


def board_firmware(calibration: Calibration) -> FirmwareConfig:
    """The PIC's settings: its B-dot cancels the residual dipole ground calibrated, as
    its pointing laws do."""
    return FirmwareConfig(bdot=BDot(residual_dipole_am2=tuple(calibration.calibrated_am2)))


def build(setup: Setup) -> Built:
    """Everything a run of ``setup`` flies, before anything runs."""
    spec = setup.scenario
    if setup.truth not in ("nominal", "dispersed"):
        raise ValueError(f"truth must be 'nominal' or 'dispersed', got {setup.truth!r}")
    craft = None
    if setup.truth == "dispersed":
        from fakes.world import dispersions

        tables = dispersions.load(setup.dispersions) if setup.dispersions else None
        craft = dispersions.draw(setup.seed, tables).spacecraft

    if setup.world not in WORLDS:
        raise ValueError(f"world must be one of {WORLDS}, got {setup.world!r}")
    epoch = start_unix(setup.year, setup.world)

    def as_built(config: WorldConfig) -> WorldConfig:
        config = dataclasses.replace(config, engine=setup.world)
        return config if craft is None else dataclasses.replace(config, spacecraft=craft)

    world = as_built(world_config(setup.seed, setup.wheels, spec.initial_rate_deg_s, epoch, epoch))
    photo_window = None
    total = spec.duration_s if setup.duration_s is None else setup.duration_s
    requests = list(spec.ground)
    if spec.photo:
        w0, w1, culmination = find_photo_pass(world, spec.photo_after_s)
        if spec.lead_s is not None:  # start the run this long before the window
            shift = max(0.0, w0 - spec.lead_s)
            world = as_built(
                world_config(
                    setup.seed, setup.wheels, spec.initial_rate_deg_s, epoch + shift, epoch
                )
            )
            w0, w1 = w0 - shift, w1 - shift
        photo_window = (w0, w1, culmination)
        # CAM from 10 minutes before the window (the slew) to its end (transition G).
        plan = {
            "cmd": "plan_add",
            "start": world.start_unix + w0 - 600.0,
            "end": world.start_unix + w1,
            "lat": AALBORG[0],
            "lon": AALBORG[1],
        }
        requests.append((1.0, MappingProxyType(plan)))
        if setup.duration_s is None and spec.duration_s == 0.0:
            total = w1 + 1200.0
    calibration = ground_calibration(world, setup.seed, setup.calibration_error)
    settings = {
        "residual_dipole_am2": tuple(calibration.calibrated_am2),
        "unmodelled_torque_nm": calibration.unmodelled_torque_nm,
    }
    if setup.inertia_error is not None:
        if setup.truth != "dispersed":
            raise ValueError("a ground measurement of the inertia needs a satellite as built")
        settings |= ground_inertia_settings(world, setup.seed, setup.inertia_error)
    ads = dataclasses.replace(ProcessingConfig(), **(settings | dict(setup.ads_options)))
    obc = AdcsConfig(
        ads=ads,
        tle=world.tle,
        control=ControlConfig(
            "wheels" if setup.wheels else "magnetorquers", **dict(setup.control_options)
        ),
    )
    return Built(
        setup,
        world,
        obc,
        board_law(obc.control, setup.law, calibration),
        board_firmware(calibration),
        tuple(sorted(requests, key=lambda x: x[0])),
        total,
        photo_window,
        calibration,
    )
