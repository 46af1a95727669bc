"""TS5.1 and TS5.3: attitude determination, open loop, under the conditions of table 11.1.

21 June 2003 12:45 UTC, 9000 s; truth IGRF degree 10 against on-board degree 4; albedo
0.35 of the solar flux; gravity-gradient and radiation torques; the inertia of ch. 6; the
initial attitude and rates of eq. 11.34–11.35; no control torque. The truth world, the
sensor front ends, the emulated PIC and the real codec feed the OBC's ADS
(:class:`flightsw.ads.pipeline.AttitudeDetermination`) once a second.

========  ==================================================================================
ts5.1a    vector pairs with a known rotation, with and without an albedo-sized sun error
ts5.1b    deterministic (secondary operation), no albedo
ts5.1c    deterministic, albedo with the model correction
ts5.3a    EKF alone (tertiary) from a 180° initial error, sun and magnetometer
ts5.3b    the same without sun sensors
ts5.3c    primary operation (deterministic initialises the EKF)
========  ==================================================================================
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from fakes.world import WorldConfig
from fakes.world.orbit import make_tle
from fakes.world.spacecraft import Spacecraft
from flightsw.ads.config import AlbedoCorrection, Blacklist, Operation, ProcessingConfig
from flightsw.ads.deterministic import DegenerateGeometry, DeterministicEstimator
from flightsw.ads.models.orbit import Orbit
from flightsw.ads.pipeline import AttitudeDetermination, build_selector
from flightsw.ads.quaternion import angle_between, attitude_matrix, from_axis_angle, multiply
from flightsw.ads.selector import SelectorConfig
from flightsw.pic_client import PicClient
from flightsw.telemetry import utc_iso
from tools.sim.harness import Loop, Progress, error_stats, sun_plane_raan
from tools.sim.scenario import START_UNIX as START
from tools.sim.scenario import ground_calibration, ground_inertia_settings, start_unix

DURATION = 9000.0
CONVERGED_DEG = 5.0
# The accuracy figures are over a fixed, declared window: every sample from this long after
# the start to the end (the same for every seed, whatever the filter does). The old figures,
# over the samples after the convergence time, are kept beside them: that window started
# after the last sample at or above 5°, so its maximum could never reach 5°.
WINDOW_FROM_S = 600.0
# A second fixed window, from one orbit on: what the filter does once it has had an orbit
# to learn the satellite's own parameters (dipole, inertia, sensor calibrations).
SECOND_WINDOW_FROM_S = 5940.0
DISPERSED_WEATHER = 0.12  # ± reflectivity of a day's clouds over the CERES annual mean
# TS5.3a flies "both primary sun sensors and magnetometer through the entire simulation"
# (ADS report, TS5.3a): a drawn truth starts where its first SUNLIT_START_S are sunlit
# (the convergence judged by 900 s, and a margin), SUNLIT_MARGIN_S clear of the shadow.
START_RULES = ("drawn", "sunlit")
SUNLIT_START_S = 1200.0
SUNLIT_MARGIN_S = 60.0


def initial_attitude() -> np.ndarray:
    """Eq. 11.34 as a 3-2-1 sequence (yaw ψ about z, pitch φ about y, roll θ about x),
    the convention of eq. 10.25."""
    yaw, pitch, roll = (math.radians(x) for x in (-15.8966, -92.5323, 62.4781))
    q_yaw = from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
    q_pitch = from_axis_angle(np.array([0.0, 1.0, 0.0]), pitch)
    q_roll = from_axis_angle(np.array([1.0, 0.0, 0.0]), roll)
    return multiply(q_roll, multiply(q_pitch, q_yaw))


INITIAL_RATE = (1 / 7000, 1 / 6000, 1 / 5000)  # eq. 11.35, rad/s


def world_config(
    seed: int,
    albedo: bool,
    truth_degree: int,
    raan_deg: float | None,
    clouds: float | None = 0.0,
    start: float = START,
    world: str = "own",
) -> WorldConfig:
    """Table 11.1's truth (the report's conditions, in the world's own physics, or in
    Basilisk's with ``world="basilisk"``); ``start``: table 11.1's instant in another year."""
    clouds = 0.0 if clouds is None else clouds
    if raan_deg is None:
        raan = sun_plane_raan(start, 30.0)  # a 2 pm orbit: eclipses every orbit
    else:
        raan = math.radians(raan_deg)
    return WorldConfig(
        start_unix=start,
        tle=make_tle(start, raan_rad=raan),
        q0=tuple(initial_attitude()),
        w0_rad_s=INITIAL_RATE,
        substep_s=0.5,
        igrf_degree=truth_degree,
        albedo_map=None,  # table 11.1: a uniform Earth of 0.35
        albedo_reflectivity=0.35,
        albedo_enabled=albedo,
        albedo_weather=clouds,
        field_error_nt=0.0,  # table 11.1: the truth is IGRF of degree 10
        aerodynamic=False,
        spacecraft=Spacecraft(residual_dipole_am2=(0.0, 0.0, 0.0)),
        seed=seed,
        engine=world,
    )


def dispersed_world_config(
    seed: int,
    albedo: bool,
    raan_deg: float | None,
    clouds: float | None,
    dispersions: str | None,
    start: float = START,
    world: str = "own",
) -> tuple[WorldConfig, dict]:
    """A truth drawn for ``seed`` (:mod:`fakes.world.dispersions`): the satellite as built,
    the season, orbit plane, TLE age, initial attitude and rates; the CERES 1° albedo with
    a day's weather (``clouds``, ± reflectivity), IGRF-13 with a crustal and external part,
    drag and the numerically propagated orbit. Returns the configuration and what was
    drawn (for the JSON)."""
    from fakes.world import dispersions as dispersion_tables

    clouds = DISPERSED_WEATHER if clouds is None else clouds
    tables = dispersion_tables.load(dispersions) if dispersions else None
    d = dispersion_tables.draw(seed, tables)
    start = start + d.start_offset_s
    raan = sun_plane_raan(start, 30.0) if raan_deg is None else math.radians(raan_deg)
    epoch = start - d.tle_age_s
    # the node at the TLE's epoch, so that the plane is the drawn one at the start
    return (
        WorldConfig(
            start_unix=start,
            tle=make_tle(epoch, raan_rad=raan + d.orbit_plane_rad),
            q0=d.q0,
            w0_rad_s=d.w0_rad_s,
            substep_s=0.5,
            albedo_enabled=albedo,
            albedo_weather=clouds,
            spacecraft=d.spacecraft,
            seed=seed,
            engine=world,
        ),
        d.as_dict() | {"start_unix": start, "tle_epoch_unix": epoch},
    )


def sunlit_start(cfg: WorldConfig, sunlit_s: float, step_s: float = 10.0) -> float:
    """The first instant at or after ``cfg.start_unix`` from which the next ``sunlit_s``
    seconds are sunlit: the drawn start itself, or the next exit from the Earth's shadow
    plus :data:`SUNLIT_MARGIN_S`. Judged on SGP4 of the drawn truth's TLE (the truth's own
    numerical orbit from it is a few km apart over the TLE's days: well inside the
    margin, kept at both ends), with the truth's Sun and conical shadow."""
    from fakes.world.ephemeris import eclipse_fraction, sun_position_teme
    from fakes.world.orbit import Sgp4Orbit

    if cfg.tle is None:
        raise ValueError("a sunlit start is found on a drawn truth's TLE; this one has none")
    orbit = Sgp4Orbit(*cfg.tle)
    start = cfg.start_unix
    candidate: float | None = start
    t = start
    while t < start + 3 * 86400.0:
        r, v = orbit.position_velocity(t)
        sun, distance = sun_position_teme(t, v)
        if eclipse_fraction(r, sun, distance) < 1.0:
            candidate = None
        elif candidate is None:
            candidate = t + SUNLIT_MARGIN_S
        elif t >= candidate + sunlit_s + SUNLIT_MARGIN_S:
            return candidate
        t += step_s
    raise ValueError(f"no {sunlit_s:.0f} s in sunlight within three days of the start")


def summarise(
    name: str,
    duration: float,
    wall: float,
    t,
    err,
    sunlit,
    rate_err,
    switches,
    collinear_s: float,
    first_fix: float | None,
    judged: np.ndarray | None = None,
    start: float = START,
    first_estimate: float | None = None,
) -> dict:
    """``judged``: the samples convergence is judged on (deterministic scenarios: the
    sunlit, freshly solved ones; the held attitude in eclipse is S5.2's fallback).

    ``first_fix``: when the ADS first says it knows its attitude (a deterministic solution,
    or the filter's own verdict that it has converged), not judged against the truth;
    ``first_estimate``: its first estimate of any kind (a filter started from a default
    attitude is a guess until it converges)."""
    t, err = np.array(t), np.array(err)
    sunlit = np.array(sunlit, dtype=bool)
    rate_err = np.array(rate_err)
    judged = np.ones(len(err), dtype=bool) if judged is None else np.asarray(judged, dtype=bool)
    bad = np.nonzero((err >= CONVERGED_DEG) & judged)[0]
    if len(err) == 0:
        conv_index = None
    elif len(bad) == 0:
        conv_index = 0
    elif bad[-1] + 1 < len(err):
        conv_index = int(bad[-1] + 1)
    else:
        conv_index = None
    after = np.zeros(len(err), dtype=bool)
    if conv_index is not None:
        after[conv_index:] = True
    window = (t - start >= WINDOW_FROM_S) if len(t) else after
    # Deterministic scenarios: statistics of the fresh solutions.
    fixed, converged = window & judged, after & judged
    r_window = rate_err[window & np.isfinite(rate_err)]
    r_after = rate_err[after & np.isfinite(rate_err)]

    def by_light(mask: np.ndarray) -> dict:
        return {
            "all": error_stats(list(err[mask])),
            "sunlit": error_stats(list(err[mask & sunlit])),
            "eclipse": error_stats(list(err[mask & ~sunlit])),
        }

    def rms(x: np.ndarray) -> float | None:
        return float(np.sqrt(np.mean(x**2))) if len(x) else None

    result = {
        "scenario": name,
        "duration_s": duration,
        "wall_s": wall,
        "window": {"from_s": WINDOW_FROM_S, "to_s": duration, "samples": int(fixed.sum())},
        "convergence_time_s": (float(t[conv_index] - start) if conv_index is not None else None),
        "attitude_error_deg": by_light(fixed),
        "rate_error_deg_s": {"rms": rms(r_window)},
        "after_convergence": {  # the old window, for comparison
            "attitude_error_deg": by_light(converged),
            "rate_error_deg_s": {"rms": rms(r_after)},
        },
        "collinear_s": collinear_s,
        "operation_switches": switches,
    }

    def from_time(from_s: float) -> dict:
        """The figures of a further window, from ``from_s`` (run time) to the end."""
        inside = t - start >= from_s
        return {
            "window": {"from_s": from_s, "to_s": duration},
            "attitude_error_deg": by_light(inside & judged),
            "rate_error_deg_s": {"rms": rms(rate_err[inside & np.isfinite(rate_err)])},
        }

    def max_from(unix: float) -> float | None:
        after = err[t >= unix]
        return float(after.max()) if len(after) else None

    second = (t - start >= SECOND_WINDOW_FROM_S) & judged if len(t) else np.zeros(0, bool)
    if second.any():
        result["after_first_orbit"] = from_time(SECOND_WINDOW_FROM_S)
    if first_fix is not None:  # a window the ADS declares, not one judged on the truth
        result["after_first_fix"] = from_time(float(first_fix - start))
        result["max_error_after_first_fix_deg"] = max_from(first_fix)
    if first_estimate is not None:  # the definition before: any estimate, a guess too
        result["max_error_after_first_estimate_deg"] = max_from(first_estimate)
    result["null_reasons"] = _null_reasons(result, duration)
    return result


def _null_reasons(result: dict, duration: float) -> dict[str, str]:
    """Why each null figure is null (a bare null tells a reader nothing)."""
    reasons = {}
    if result["convergence_time_s"] is None:
        reasons["convergence_time_s"] = (
            f"the error did not stay below {CONVERGED_DEG}° to the end of the run"
        )
    for light, stats in result["attitude_error_deg"].items():
        if stats is None:
            where = {"all": "", "sunlit": " in sunlight", "eclipse": " in eclipse"}[light]
            reasons[f"attitude_error_deg.{light}"] = (
                f"no sample{where} in the window ({WINDOW_FROM_S:.0f}–{duration:.0f} s)"
            )
    if result["rate_error_deg_s"]["rms"] is None:
        reasons["rate_error_deg_s.rms"] = "no rate estimate in the window"
    if "after_first_orbit" not in result:
        reasons["after_first_orbit"] = (
            f"the run ends before {SECOND_WINDOW_FROM_S:.0f} s"
            if duration <= SECOND_WINDOW_FROM_S
            else "no sample after the first orbit"
        )
    if result.get("max_error_after_first_fix_deg") is None:
        reasons["max_error_after_first_fix_deg"] = (
            "no deterministic solution and no converged filter in the run"
        )
        reasons["after_first_fix"] = reasons["max_error_after_first_fix_deg"]
    if result.get("max_error_after_first_estimate_deg") is None:
        reasons["max_error_after_first_estimate_deg"] = "no estimate in the run"
    return reasons


def _as_json(value):
    """A flight setting as the JSON's ``conditions`` show it."""
    if isinstance(value, Blacklist):
        return {k: sorted(getattr(value, k)) for k in ("sun", "panel", "mag", "coil")}
    return getattr(value, "value", value)  # an enum's value


def ground_dipole_settings(cfg: WorldConfig, seed: int, error: float) -> dict:
    """The flight settings of ground's measurement of the residual dipole: its value, and
    its uncertainty per axis as ground states it (``error`` of the measured size, spread
    over three axes) for the EKF's dipole states to start from."""
    if not 0.0 <= error <= 1.0:
        raise ValueError(f"the dipole's calibration error must be in [0, 1], got {error}")
    measured = ground_calibration(cfg, seed, error).calibrated_am2
    sigma = max(1e-6, error * float(np.linalg.norm(measured)) / math.sqrt(3.0))
    return {
        "residual_dipole_am2": tuple(float(x) for x in measured),
        "residual_dipole_sigma_am2": sigma,
    }


def run_pipeline(
    name: str,
    seed: int,
    duration: float | None,
    operation: Operation,
    albedo: bool,
    correction: AlbedoCorrection,
    use_sun: bool,
    default_attitude=None,
    onboard_degree: int = 4,
    truth_degree: int = 10,
    raan_deg: float | None = None,
    clouds: float | None = None,
    keep_series: bool = False,
    faults: str | None = None,
    blacklist: Blacklist | None = None,
    truth: str = "table",
    dispersions: str | None = None,
    world: str = "own",
    year: int | None = None,
    ground_dipole_error: float | None = None,
    ground_inertia_error: float | None = None,
    start_rule: str | None = None,
    ads_options: dict | None = None,
) -> dict:
    """``faults``: a :mod:`fakes.faults` SPEC between the board and the OBC;
    ``blacklist``: sensors ground has blacklisted (S2.2).

    ``truth``: ``table`` flies table 11.1's conditions with the flight software set as the
    report set it (on-board IGRF of ``onboard_degree``, no residual dipole or unmodelled
    torque: the report's satellite has none); ``dispersed`` a truth drawn for the seed
    from ``dispersions`` (a TOML file, None: the shipped defaults) with the flight
    software at its own defaults: nothing is set from the truth.

    ``world``: who flies the truth, this project's world or Basilisk's; ``year``: table
    11.1's instant in another year (:func:`tools.sim.scenario.start_unix`).

    ``ground_dipole_error``: ground measured the satellite's residual dipole before launch
    to within this fraction of its size (:func:`tools.sim.scenario.ground_calibration`, the
    closed-loop scenarios' calibration) and uploads it with that uncertainty; None: no
    such measurement, the flight software starts from its default (no dipole, σ 3e-3 A·m²
    per axis) and learns it in flight. ``ground_inertia_error``: ground measured the
    inertia tensor to within this fraction of the mean moment per element
    (:func:`tools.sim.scenario.ground_inertia_settings`) and uploads it with that uncertainty;
    None: the flight software flies the design's inertia with its 10 % prior.

    ``start_rule`` (a drawn truth): ``drawn`` (or None) starts at the drawn instant, ``sunlit``
    where the first :data:`SUNLIT_START_S` (or the whole run, if shorter) are sunlit
    (:func:`sunlit_start`); the TLE stays the drawn one, so its age grows by the move.

    ``ads_options`` (a drawn truth): ``[ads]`` settings to fly instead of the defaults,
    named in the JSON's ``conditions.flight_settings`` with the others."""
    wall = time.perf_counter()
    duration = DURATION if duration is None else duration
    drawn = None
    epoch = start_unix(year, world)
    if truth == "dispersed":
        cfg, drawn = dispersed_world_config(
            seed, albedo, raan_deg, clouds, dispersions, epoch, world
        )
    elif truth == "table":
        cfg = world_config(seed, albedo, truth_degree, raan_deg, clouds, epoch, world)
    else:
        raise ValueError(f"truth must be 'table' or 'dispersed', got {truth!r}")
    start_rule = start_rule or "drawn"
    if start_rule not in START_RULES:
        raise ValueError(f"start_rule must be one of {START_RULES}, got {start_rule!r}")
    if start_rule == "sunlit":
        if drawn is None:
            raise ValueError("a sunlit start moves a drawn truth's start: needs --truth dispersed")
        moved = sunlit_start(cfg, min(duration, SUNLIT_START_S))
        drawn |= {
            "start_rule": "sunlit",
            "start_moved_s": moved - cfg.start_unix,
            "start_unix": moved,
        }
        cfg = dataclasses.replace(cfg, start_unix=moved)
    start = cfg.start_unix
    loop = Loop.build(cfg, seed=seed)
    if faults:
        from fakes.faults import FaultSpec, faulty_sim_bus

        loop.pic = PicClient(faulty_sim_bus(loop.bus, FaultSpec.parse(faults)))
    # Without sun sensors (TS5.3b) all six are blacklisted, as ground would do (S2.2).
    if blacklist is None:
        blacklist = Blacklist() if use_sun else Blacklist(sun=frozenset(range(6)))
    settings: dict = {  # what the scenario sets in the flight software beyond its defaults
        "albedo_correction": correction,
        "operation": operation,
        "blacklist": blacklist,
    }
    if truth == "table":
        settings |= {  # the report's settings for table 11.1's satellite
            "igrf_degree": onboard_degree,
            "unmodelled_torque_nm": 0.0,
            "eclipse_torque_nm": 0.0,
            "coil_gain_sigma": 0.0,
            "estimate_residual_dipole": False,
            # the report's flight software: a uniform Earth, a known inertia, no on-board
            # calibration of the sensors
            "albedo_map": False,
            "albedo_uncertainty": 0.0,
            "estimate_inertia": False,
            "estimate_mag_alignment": False,
            "mag_calibration": False,
            "sun_gain_calibration": False,
            "sun_lit_faces_only": False,  # S3.6's difference of opposite faces
            "sun_sigma_deg": 0.5,  # sensors mounted as designed (0.31° RMS over TS5.3c)
        }
    if ground_dipole_error is not None:
        if truth != "dispersed":
            raise ValueError("a ground calibration of the dipole needs --truth dispersed")
        settings |= ground_dipole_settings(cfg, seed, ground_dipole_error)
    if ground_inertia_error is not None:
        if truth != "dispersed":
            raise ValueError("a ground measurement of the inertia needs --truth dispersed")
        settings |= ground_inertia_settings(cfg, seed, ground_inertia_error)
    if ads_options:
        if truth != "dispersed":
            raise ValueError("[ads] settings of a ts5 scenario need --truth dispersed")
        settings |= ads_options
    processing = dataclasses.replace(ProcessingConfig(), **settings)
    by_hand = {k: _as_json(v) for k, v in settings.items()}
    selector_cfg = SelectorConfig(operation=operation)
    if default_attitude is not None:
        selector_cfg = SelectorConfig(operation=operation, default_attitude=tuple(default_attitude))
    ads = AttitudeDetermination(
        processing, Orbit.from_tle(*cfg.tle), build_selector(processing, selector_cfg)
    )
    times, errors, sunlit, rate_errors, fresh = [], [], [], [], []
    collinear = 0.0
    first_fix = first_estimate = None
    progress = Progress(name, duration)
    while loop.elapsed < duration:
        state = loop.advance(1.0)
        progress.update(loop.elapsed)
        hk = loop.pic.read_housekeeping()
        est = ads.tick(state.t, hk).estimate
        if est.deterministic_held and "collinear" in est.reason:
            collinear += 1.0
        if est.q is None:
            continue
        if first_estimate is None and est.source in ("deterministic", "ekf"):
            first_estimate = state.t
        if first_fix is None and (
            est.source == "deterministic" or (est.source == "ekf" and est.ekf_converged)
        ):
            first_fix = state.t
        times.append(state.t)
        errors.append(math.degrees(angle_between(est.q, state.q)))
        sunlit.append(state.eclipse_fraction >= 1.0)
        fresh.append(est.source != "held")
        rate_errors.append(
            math.degrees(float(np.linalg.norm(est.w - state.w_body)))
            if est.w is not None
            else np.nan
        )
    progress.close()
    switches = [[s.t - start, s.event, s.cause] for s in ads.selector.switches]
    judged = None if operation is not Operation.SECONDARY else np.array(fresh)
    result = summarise(
        name,
        duration,
        time.perf_counter() - wall,
        times,
        errors,
        sunlit,
        rate_errors,
        switches,
        collinear,
        first_fix,
        judged,
        start,
        first_estimate,
    )
    result["conditions"] = {
        "truth": truth,
        "world": world,
        "start_utc": utc_iso(start),
        "onboard_igrf_degree": processing.igrf_degree,
        "truth_igrf_degree": cfg.igrf_degree,
        "seed": seed,
        "flight_settings": by_hand,
    }
    if drawn is not None:
        result["conditions"]["drawn"] = drawn
    if keep_series:
        result["series"] = {
            "t": [x - start for x in times],
            "attitude_error_deg": errors,
            "rate_error_deg_s": rate_errors,
            "sunlit": sunlit,
        }
    return result


def ts5_1a(
    seed: int = 0,
    duration: float | None = None,
    world: str = "own",
    year: int | None = None,
    **_,
) -> dict:
    """Vector pairs with a known rotation: truth vectors along the orbit, a slowly turning
    attitude, measurement noise of the sensors' size; with and without an albedo-sized
    error (30 % of nadir added to the sun vector, as the report's correction assumes)."""
    wall = time.perf_counter()
    duration = DURATION if duration is None else duration
    from fakes.simworld import make_world

    start = start_unix(year, world)
    cfg = world_config(seed, True, 10, None, start=start, world=world)
    rng = np.random.default_rng(seed)
    estimator = DeterministicEstimator()
    results = {}
    for label, albedo_error in (("clean", 0.0), ("albedo", 0.30)):
        truth_world = make_world(cfg)
        err = []
        while truth_world.t - start < duration:
            s = truth_world.step(1.0)
            if s.eclipse_fraction < 1.0:
                continue
            a = attitude_matrix(s.q)
            nadir = -s.r_eci_m / np.linalg.norm(s.r_eci_m)
            sun_seen = s.sun_eci + albedo_error * nadir
            b_meas = a @ (s.b_eci_t / np.linalg.norm(s.b_eci_t)) + rng.normal(0, 0.005, 3)
            s_meas = a @ (sun_seen / np.linalg.norm(sun_seen)) + rng.normal(0, 0.02, 3)
            try:
                q = estimator.solve(b_meas, s_meas, s.b_eci_t, s.sun_eci)
            except DegenerateGeometry:
                continue
            err.append(math.degrees(angle_between(q, s.q)))
        results[label] = error_stats(err)
    return {
        "scenario": "ts5.1a",
        "duration_s": duration,
        "wall_s": time.perf_counter() - wall,
        "attitude_error_deg": results,
        "convergence_time_s": 0.0,
        "rate_error_deg_s": {"rms": None},
        "collinear_s": 0.0,
        "operation_switches": [],
        "conditions": {"world": world, "start_utc": utc_iso(start), "seed": seed},
    }


def ts5_1b(seed: int = 0, duration: float | None = None, **kw) -> dict:
    return run_pipeline(
        "ts5.1b", seed, duration, Operation.SECONDARY, False, AlbedoCorrection.OFF, True, **kw
    )


def ts5_1c(seed: int = 0, duration: float | None = None, **kw) -> dict:
    return run_pipeline(
        "ts5.1c", seed, duration, Operation.SECONDARY, True, AlbedoCorrection.MODEL, True, **kw
    )


def _far_attitude(seed: int) -> np.ndarray:
    axis = np.random.default_rng([seed, 180]).normal(size=3)
    return multiply(from_axis_angle(axis, math.pi), initial_attitude())  # 180° off the truth


def _ekf_alone(name: str, seed: int, duration: float | None, use_sun: bool, **kw) -> dict:
    """Tertiary operation from a default attitude 180° off the truth (table 11.1), or from
    the flight software's own default against a drawn, uniformly random attitude. With
    the sun sensors (TS5.3a) a drawn truth starts in sunlight unless told otherwise: the
    report's run has them "through the entire simulation"."""
    dispersed = kw.get("truth", "table") == "dispersed"
    far = None if dispersed else _far_attitude(seed)
    if kw.get("start_rule") is None:
        kw["start_rule"] = "sunlit" if dispersed and use_sun else "drawn"
    return run_pipeline(
        name,
        seed,
        duration,
        Operation.TERTIARY,
        True,
        AlbedoCorrection.MODEL,
        use_sun,
        default_attitude=far,
        **kw,
    )


def ts5_3a(seed: int = 0, duration: float | None = None, **kw) -> dict:
    return _ekf_alone("ts5.3a", seed, duration, True, **kw)


def ts5_3b(seed: int = 0, duration: float | None = None, **kw) -> dict:
    return _ekf_alone("ts5.3b", seed, duration, False, **kw)


def ts5_3c(seed: int = 0, duration: float | None = None, **kw) -> dict:
    return run_pipeline(
        "ts5.3c", seed, duration, Operation.PRIMARY, True, AlbedoCorrection.MODEL, True, **kw
    )
