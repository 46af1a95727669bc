"""The honest truth (#28): a satellite as built and drawn per seed, physics of the world's
own, and the flight software flying it at its defaults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fakes.frontends import SensorFrontEnds, constant_environment
from fakes.world import World, WorldConfig
from fakes.world import dispersions as disp
from fakes.world.albedo import CERES_1DEG, AlbedoModel
from fakes.world.orbit import PropagatedOrbit, Sgp4Orbit, make_tle
from fakes.world.spacecraft import SensorTruth, Spacecraft, design_inertia_body
from flightsw.ads.models import albedo as onboard_albedo
from flightsw.ads.models import igrf
from flightsw.ads.models.frames import teme_to_ecef
from flightsw.ads.models.timescales import decimal_year
from hal.icd import board as hw
from tools.sim.scenario import START_UNIX


def test_a_seed_draws_the_same_truth_and_another_seed_another():
    a, b, c = disp.draw(7), disp.draw(7), disp.draw(8)
    assert a == b
    assert a.spacecraft.inertia_kg_m2 != c.spacecraft.inertia_kg_m2
    assert a.q0 != c.q0 and a.start_offset_s != c.start_offset_s


def test_draws_stay_inside_the_declared_ranges_and_are_rigid_bodies():
    tables = disp.load()
    for seed in range(40):
        d = disp.draw(seed, tables)
        for name, values in d.values.items():
            spec = tables[name]
            assert all(spec["low"] <= v <= spec["high"] for v in values), name
        j = np.asarray(d.spacecraft.inertia_kg_m2)
        m = np.linalg.eigvalsh(j)
        assert m.min() > 0 and 2 * m.max() < m.sum()
        nominal = np.diag(design_inertia_body())
        assert np.all(np.abs(np.diag(j) / nominal - 1) < 0.16)  # ±10 % and the products
        assert 0 <= d.tle_age_s <= 3 * 86400
        assert max(abs(x) for x in d.spacecraft.residual_dipole_am2) <= 5e-3


def test_an_undispersed_parameter_stays_nominal_and_bad_tables_are_refused(tmp_path):
    only = tmp_path / "only.toml"
    only.write_text('[sun_gain]\ndistribution = "normal"\nmean = 0.0\nsigma = 0.05\n')
    d = disp.draw(3, disp.load(only))
    assert set(d.values) == {"sun_gain"}
    assert d.spacecraft.sensors.mag_scale == (1.0, 1.0, 1.0)
    assert np.allclose(d.spacecraft.inertia_kg_m2, Spacecraft().inertia_kg_m2, rtol=1e-12)
    for text, words in (
        ('[wing_span]\ndistribution = "uniform"\nlow = 0\nhigh = 1\n', "unknown parameter"),
        ('[sun_gain]\ndistribution = "beta"\n', "needs distribution"),
        ('[sun_gain]\ndistribution = "uniform"\nlow = 0\n', "takes"),
        ("[sun_gain\n", "bad.toml"),
    ):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(disp.DispersionError, match=words):
            disp.load(bad)
    with pytest.raises(disp.DispersionError):
        disp.load(tmp_path / "missing.toml")


def test_an_impossible_inertia_is_refused():
    with pytest.raises(ValueError, match="rigid body"):
        Spacecraft(inertia_kg_m2=((1.0, 0, 0), (0, 1.0, 0), (0, 0, 3.0)))


def test_the_sensors_as_built_reach_the_bridges():
    truth = SensorTruth(mag_scale=(1.02, 1.0, 1.0), mag_bias_t=(1e-6, 0.0, 0.0))
    plain = SensorFrontEnds(seed=1)
    built = SensorFrontEnds(seed=1, truth=truth)
    b_mag = hw.MAG_TO_SCB.T @ constant_environment().b_body_t
    assert np.allclose(plain._b_mag, b_mag)
    assert math.isclose(built._b_mag[0], 1.02 * b_mag[0] + 1e-6, rel_tol=1e-12)
    tilted = SensorFrontEnds(seed=1, truth=SensorTruth(sun_mounting_rad=((0, 0, 0.02),) * 6))
    assert math.isclose(
        math.degrees(math.acos(tilted.sun[0].normal @ plain.sun[0].normal)),
        math.degrees(0.02),
        rel_tol=1e-9,
    )


def test_the_truths_orbit_leaves_the_tles_with_the_tles_age():
    """The OBC propagates SGP4 from the TLE; the truth integrates J2 and drag from its epoch
    state: they agree at the epoch and part by kilometres a day later."""
    errors = []
    for age_days in (0.0, 1.0):
        tle = make_tle(START_UNIX - age_days * 86400)
        truth, onboard = PropagatedOrbit(*tle), Sgp4Orbit(*tle)
        r_t, _ = truth.position_velocity(START_UNIX)
        r_o, _ = onboard.position_velocity(START_UNIX)
        errors.append(float(np.linalg.norm(r_t - r_o)))
    print(f"\ntruth against SGP4: at the epoch {errors[0]:.1f} m, a day on {errors[1]:.0f} m")
    assert errors[0] < 1.0 and 1000 < errors[1] < 20_000


def test_the_truths_field_is_igrf_plus_what_igrf_leaves_out():
    """Written apart (ppigrf), the truth's IGRF agrees with the on-board degree-13 model to
    a few nT; the crustal and external part puts ~150 nT between them."""
    base = dict(albedo_enabled=False, start_unix=START_UNIX, substep_s=5.0)
    plain = World(WorldConfig(field_error_nt=0.0, **base))
    disturbed = World(WorldConfig(**base))
    gaps_plain, gaps_disturbed = [], []
    for _ in range(60):
        for world, gaps in ((plain, gaps_plain), (disturbed, gaps_disturbed)):
            s = world.step(60.0)
            m = teme_to_ecef(s.t)
            onboard = m.T @ igrf.field_ecef(m @ s.r_eci_m, decimal_year(s.t), 13) * 1e-9
            gaps.append(float(np.linalg.norm(s.b_eci_t - onboard)) * 1e9)
    rms = [math.sqrt(np.mean(np.square(g))) for g in (gaps_plain, gaps_disturbed)]
    print(f"\ntruth against the on-board IGRF-13: {rms[0]:.1f} nT RMS, disturbed {rms[1]:.0f} nT")
    assert rms[0] < 15 and 80 < rms[1] < 250


def test_the_onboard_map_model_predicts_the_truths_albedo_better_than_a_uniform_earth():
    """Over the 1° truth without weather, the 5° on-board map predicts a nadir face's albedo
    to a few per cent where a uniform 0.30 Earth is tens of per cent off (polar passes)."""
    truth = AlbedoModel(weather=0.0, map=CERES_1DEG)
    rng = np.random.default_rng(4)
    gaps = {"map": [], "uniform": []}
    for _ in range(30):
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        r = (6_378_137.0 + 700e3) * u
        nadir = -u[None, :]
        true = float(truth.irradiance(r, u, 1361.0, nadir)[0])
        eye = np.eye(3)  # Earth-fixed = inertial for this comparison
        for key, rho in (("map", onboard_albedo.map_reflectivity(eye)), ("uniform", 0.30)):
            predicted = onboard_albedo.face_irradiance(r, u, 1361.0, nadir, rho)[0]
            gaps[key].append(abs(predicted / true - 1))
    worst = {k: max(v) for k, v in gaps.items()}
    print(
        f"\nnadir albedo against the 1° truth: map worst {worst['map']:.1%}, "
        f"uniform {worst['uniform']:.1%}"
    )
    assert worst["map"] < 0.08 < 0.25 < worst["uniform"]


def test_a_dispersed_ts5_run_sets_nothing_in_the_flight_software_from_the_truth():
    from tools.sim import ts5

    r = ts5.ts5_3c(seed=2, duration=30.0, truth="dispersed")
    c = r["conditions"]
    assert c["truth"] == "dispersed" and c["drawn"]["drawn"]["inertia_scale"]
    assert set(c["flight_settings"]) == {"albedo_correction", "operation", "blacklist"}
    assert c["onboard_igrf_degree"] == 13  # the flight default, not table 11.1's 4
    table = ts5.ts5_3c(seed=2, duration=30.0)["conditions"]
    assert table["flight_settings"]["estimate_residual_dipole"] is False  # named where set


def test_ground_s_inertia_measurement_is_stated_with_its_error_not_the_truth():
    """``--ground-inertia-error 0.02``: ground measured the inertia tensor of the satellite
    as built to 2 % of its mean moment per element; the flight software gets that
    measurement (a rigid body's, off the truth by a seeded error of that size) and its
    uncertainty as the inertia states' prior, both named in the JSON. Without a satellite
    as built there is nothing to measure, and the command line says so."""
    from types import SimpleNamespace

    from fakes.world.dispersions import draw
    from flightsw.ads.dynamics import inertia_tensor
    from tools.cli import main
    from tools.sim import ts5
    from tools.sim.scenario import ground_inertia_settings

    def measured_and_truth(settings: dict, truth) -> tuple[np.ndarray, np.ndarray]:
        return inertia_tensor(settings["inertia_kg_m2"]), np.array(truth)

    errors = []
    for seed in range(30):  # ground's measurement of thirty satellites as built
        craft = draw(seed).spacecraft
        settings = ground_inertia_settings(SimpleNamespace(spacecraft=craft), seed, 0.02)
        measured, truth = measured_and_truth(settings, craft.inertia_kg_m2)
        off = (measured - truth) / (np.trace(truth) / 3.0)
        errors += [off[0, 0], off[1, 1], off[2, 2], off[0, 1], off[0, 2], off[1, 2]]
        assert np.all(np.linalg.eigvalsh(measured) > 0) and settings["inertia_uncertainty"] == 0.02
    assert float(np.std(errors)) == pytest.approx(0.02, rel=0.15)  # 180 elements
    assert abs(float(np.mean(errors))) < 0.005

    r = ts5.ts5_3c(seed=2, duration=3.0, truth="dispersed", ground_inertia_error=0.02)
    settings = r["conditions"]["flight_settings"]
    truth = r["conditions"]["drawn"]["spacecraft"]["inertia_kg_m2"]
    measured, truth = measured_and_truth(settings, truth)
    assert not np.allclose(measured, truth, rtol=1e-4, atol=0)  # a measurement, not the truth
    assert settings["inertia_uncertainty"] == 0.02
    with pytest.raises(ValueError, match="dispersed"):
        ts5.ts5_3c(seed=2, duration=3.0, ground_inertia_error=0.02)
    assert main(["sim", "ts5.3c", "--duration", "5", "--ground-inertia-error", "0.02"]) == 2

    # the closed loop's satellite as built, measured the same way
    from tools.sim.scenario import SCENARIOS, Setup, build

    built = build(Setup(SCENARIOS["sun-pointing"], seed=4, truth="dispersed", inertia_error=0.02))
    flown = built.obc.ads
    expected = ground_inertia_settings(built.world, 4, 0.02)
    assert flown.inertia_kg_m2 == expected["inertia_kg_m2"] and flown.inertia_uncertainty == 0.02
    measured, truth = measured_and_truth(expected, built.world.spacecraft.inertia_kg_m2)
    assert not np.allclose(measured, truth, rtol=1e-4, atol=0)
    with pytest.raises(ValueError, match="as built"):
        build(Setup(SCENARIOS["sun-pointing"], seed=4, inertia_error=0.02))
    assert main(["sim", "detumble", "--duration", "5", "--ground-inertia-error", "0.02"]) == 2


def test_ground_s_dipole_calibration_is_a_stated_measurement_with_its_error_not_the_truth():
    """``--ground-dipole-error 0.1``: ground measured the residual dipole to 10 % of its
    size; the flight software gets that measurement and its uncertainty, both named in
    the JSON, never the truth's value. Without a satellite as built there is nothing to
    measure, and the command line says so."""
    from tools.cli import main
    from tools.sim import ts5

    r = ts5.ts5_3c(seed=2, duration=30.0, truth="dispersed", ground_dipole_error=0.1)
    settings = r["conditions"]["flight_settings"]
    truth = np.array(r["conditions"]["drawn"]["spacecraft"]["residual_dipole_am2"])
    measured = np.array(settings["residual_dipole_am2"])
    off = float(np.linalg.norm(measured - truth))
    assert off == pytest.approx(0.1 * float(np.linalg.norm(truth)), rel=1e-9)
    assert settings["residual_dipole_sigma_am2"] == pytest.approx(
        0.1 * float(np.linalg.norm(measured)) / math.sqrt(3.0)
    )
    with pytest.raises(ValueError, match="dispersed"):
        ts5.ts5_3c(seed=2, duration=30.0, ground_dipole_error=0.1)
    assert main(["sim", "ts5.3c", "--duration", "5", "--ground-dipole-error", "0.1"]) == 2
    argv = ["sim", "ts5.3c", "--truth", "dispersed", "--ground-dipole-error", "1.5"]
    with pytest.raises(SystemExit) as refused:  # argparse: not a fraction
        main(argv + ["--duration", "5"])
    assert refused.value.code == 2


def test_ts5_3a_s_drawn_truth_starts_at_the_next_exit_from_the_shadow_with_its_drawn_tle():
    """TS5.3a has the sun sensors "through the entire simulation": seed 11's drawn instant
    is in the Earth's shadow, so its run starts a margin after the next exit, where the
    truth's own numerical orbit is sunlit for the next 1,200 s; the TLE the OBC
    propagates is still the drawn one (its age grows by the move), and both rules are
    named in the JSON. ``--start drawn`` keeps the drawn instant; a table truth has
    nothing drawn to move."""
    from fakes.world.ephemeris import eclipse_fraction, sun_position_teme
    from tools.cli import main
    from tools.sim import ts5

    cfg, _ = ts5.dispersed_world_config(11, True, None, None, None)
    moved = ts5.sunlit_start(cfg, ts5.SUNLIT_START_S)
    orbit = PropagatedOrbit(*cfg.tle)

    def lit(t: float) -> float:
        r, v = orbit.position_velocity(t)
        return eclipse_fraction(r, *sun_position_teme(t, v))

    assert lit(cfg.start_unix) < 1.0
    assert lit(moved - ts5.SUNLIT_MARGIN_S - 20.0) < 1.0  # the next exit, not a later one
    assert min(lit(t) for t in np.arange(moved, moved + ts5.SUNLIT_START_S + 1, 10.0)) == 1.0
    r = ts5.ts5_3a(seed=11, duration=5.0, truth="dispersed")
    drawn = r["conditions"]["drawn"]
    assert drawn["start_rule"] == "sunlit" and drawn["start_unix"] == moved
    assert drawn["start_moved_s"] == pytest.approx(moved - cfg.start_unix)
    as_drawn = ts5.ts5_3a(seed=11, duration=5.0, truth="dispersed", start_rule="drawn")
    assert as_drawn["conditions"]["drawn"]["start_unix"] == cfg.start_unix
    assert as_drawn["conditions"]["drawn"]["tle_epoch_unix"] == drawn["tle_epoch_unix"]
    with pytest.raises(ValueError, match="dispersed"):
        ts5.ts5_3c(seed=11, duration=5.0, start_rule="sunlit")
    assert main(["sim", "ts5.3a", "--duration", "5", "--start", "sunlit"]) == 2


@pytest.mark.slow  # an 1,800 s simulation; the window itself: test_attitude_determination
def test_a_filter_started_in_eclipse_from_a_guess_is_no_fix_until_it_knows():
    """Seed 12 starts in eclipse: no deterministic solution, and after 300 s the filter
    from the default attitude, 180° off on the magnetometer alone. The ADS must not call
    that guess converged: its first fix comes with the first sunlit solution (~1,660 s),
    and from there it is within 10°; the first estimate's window keeps the 180°."""
    from tools.sim import ts5

    r = ts5.ts5_3c(seed=12, duration=1800.0, truth="dispersed")
    assert r["after_first_fix"]["window"]["from_s"] > 1500.0
    assert r["max_error_after_first_estimate_deg"] > 90.0
    assert r["max_error_after_first_fix_deg"] < 10.0


@pytest.mark.slow  # a 1,500 s simulation; the gate itself: test_onboard_calibration
def test_a_swinging_satellite_s_inertia_is_not_learnt_from_its_acquisition():
    """Seed 15 swings at up to 1 deg/s on its 5.7 mA.m2 residual dipole. Learning the
    inertia from the acquisition's first settled second drove the inertia states to the
    clip and the dipole to ten times its size within a minute: 7.7 deg RMS over 600-1500 s,
    rates off by 0.6 deg/s. Learnt after 120 settled seconds, the dipole is found first."""
    from tools.sim import ts5

    r = ts5.ts5_3c(seed=15, duration=1500.0, truth="dispersed")
    assert r["attitude_error_deg"]["all"]["rms"] < 3.0
    assert r["attitude_error_deg"]["all"]["max"] < 6.0
    assert r["rate_error_deg_s"]["rms"] < 0.1


def test_the_honest_tables_are_read_from_the_kept_campaign_stores():
    """docs/honest_truth.md's tables come from the stores kept beside it."""
    from pathlib import Path

    from tools.honest_table import table

    root = Path(__file__).parent.parent / "docs" / "campaigns" / "honest"
    text = table(
        [("new", str(root / "ts5_3a_dispersed_30")), ("old", str(root / "ts5_3a_shared_model_30"))],
        ["convergence_time_s:<=900"],
    )
    row = text.splitlines()[2]
    assert "(15/22 <=900; 8 without it)" in row and "(26/30 <=900)" in row
    flown_again = root / "2026-12-19"
    text = table(
        [
            ("now", str(flown_again / "ts5_3a_dispersed_30")),
            ("detumble", str(flown_again / "detumble_dispersed_30")),
        ],
        ["convergence_time_s:<=900", "detumble_time_s:<8910"],
    )
    rows = text.splitlines()
    assert "(21/26 <=900; 4 without it)" in rows[2]
    assert "2575.40" in rows[3] and "(30/30 <8910)" in rows[3]
    gated = root / "2026-12-19-inertia-gate" / "ts5_3c_dispersed_30"
    text = table(
        [("gate", str(gated))],
        ["attitude_error_deg.sunlit.rms:<2.0", "max_error_after_first_fix_deg:<10"],
    )
    rows = text.splitlines()
    assert "1.52 / 2.44 / 2.67 (25/30 <2.0)" in rows[2]
    assert "6.21 / 36.86 / 180.00 (25/30 <10)" in rows[3]
    text = table(
        [("gate", str(gated.parent / "camera_dispersed_30"))],
        ["pointing_error_deg.photo.p95:<4"],
    )
    assert "1.54 / 3.57 / 4.10 (29/30 <4)" in text.splitlines()[2]


def test_a_per_seed_table_reads_each_run_and_marks_the_goals_it_misses():
    """``honest_table --per-seed``: each run's own value, in bold where it misses the goal
    (the Basilisk row of docs/honest_truth.md, flown again with the inertia gate)."""
    from pathlib import Path

    from tools.honest_table import per_seed

    kept = (
        Path(__file__).parent.parent / "docs" / "campaigns" / "basilisk" / "2026-12-20-inertia-gate"
    )
    text = per_seed(
        [("basilisk", str(kept / "ts5.3c_dispersed_basilisk"))],
        ["attitude_error_deg.sunlit.rms:<1.5", "attitude_error_deg.all.max:<5"],
    )
    rows = text.splitlines()
    assert rows[2] == "| `attitude_error_deg.sunlit.rms` <1.5 | 1.13 | 1.31 | 1.08 |"
    assert rows[3] == "| `attitude_error_deg.all.max` <5 | **16.56** | 4.10 | 2.19 |"


def test_the_gyroscopic_feed_forward_tables_are_read_from_their_stores():
    """docs/honest_truth.md, "What the Sun's return finds": sun pointing with ground's
    measurements and the 3/1 deg slew, with the gyroscopic term fed forward (the slew
    twice and four times PS's frequency) and without it, flown in one environment."""
    from pathlib import Path

    from tools.honest_table import table

    kept = Path(__file__).parent.parent / "docs" / "campaigns" / "honest" / "2026-12-24-gyro"
    text = table(
        [
            ("x4", str(kept / "sun_pointing_gyro_slew4_band3_ground_30")),
            ("x2", str(kept / "sun_pointing_gyro_band3_ground_30")),
            ("without", str(kept / "sun_pointing_band3_ground_30_here")),
        ],
        ["pointing_error_deg.sunlit.p95:<5"],
    )
    row = text.splitlines()[2]
    assert "3.56 / 5.03 / 7.13 (28/30 <5)" in row
    assert "3.78 / 5.50 / 5.87 (23/30 <5)" in row
    assert "3.98 / 5.93 / 7.97 (22/30 <5)" in row
    text = table(
        [("camera", str(kept / "camera_gyro_slew4_ground_30"))], ["pointing_error_deg.photo.p95:<4"]
    )
    assert "1.12 / 2.16 / 4.12 (29/30 <4)" in text.splitlines()[2]


def test_the_roll_rate_and_machine_tables_are_read_from_their_stores():
    """docs/honest_truth.md, "A roll the priority pumps": the recipe with PS's roll weight
    rising with the roll rate (18 runs, stopped), with the passive roll (10 runs, stopped;
    30 in a band of 10° of the field; 30 and 60 in a band of 5°, kept), with the slew
    paused near the field's plane (30 runs), and the recipe's 30 runs flown on this
    session's machine beside the same commit's store from another machine."""
    from pathlib import Path

    from tools.honest_table import per_seed, table

    honest = Path(__file__).parent.parent / "docs" / "campaigns" / "honest"
    here = str(honest / "2026-12-25-roll" / "sun_pointing_recipe_30")
    roll = str(honest / "2026-12-25-roll" / "sun_pointing_roll_rate4_18")
    other = str(honest / "2026-12-24-coil" / "sun_pointing_beyond_cancel_30")
    figures = ["pointing_error_deg.sunlit.p95:<5", "pointing_error_deg.eclipse.rms"]
    text = table([("here", here), ("other", other)], figures + ["knowledge_error_deg.p95"])
    pointing, eclipse, knowledge = text.splitlines()[2:5]
    assert "3.82 / 5.36 / 18.25 (26/30 <5)" in pointing
    assert "3.96 / 5.41 / 18.27 (26/30 <5)" in pointing
    assert "2.34 / 3.43 / 5.39" in eclipse and "2.15 / 3.01 / 5.46" in eclipse
    assert "3.19 / 5.28 / 6.73" in knowledge and "3.19 / 4.93 / 6.75" in knowledge
    assert "SIMD X86_V3 X86_V4 AVX512_ICL" in text and "SIMD not recorded" in text
    sixty = table([("60", here.replace("_30", "_60"))], figures).splitlines()[2]
    assert "3.74 / 5.21 / 18.25 (53/60 <5)" in sixty
    camera = table(
        [("camera", str(honest / "2026-12-25-roll" / "camera_recipe_30"))],
        ["pointing_error_deg.photo.p95:<4"],
    )
    assert "1.29 / 1.94 / 2.18 (30/30 <4)" in camera.splitlines()[2]
    rolled = table([("roll", roll)], figures).splitlines()[2]
    assert "4.27 / 24.52 / 101.48 (12/18 <5)" in rolled
    seeds = per_seed([("roll", roll)], figures[:1]).splitlines()[2]
    assert "| **101.48** |" in seeds and "| **10.94** |" in seeds
    passive = str(honest / "2026-12-25-roll" / "sun_pointing_passive_roll_10")
    assert "17.33 / 59.86 / 59.97 (3/10 <5)" in table([("p", passive)], figures).splitlines()[2]
    seeds = per_seed([("p", passive)], figures[:1]).splitlines()[2]
    assert "| 3.20 |" in seeds and "| **59.97** |" in seeds  # seed 1 cured, seed 3 lost
    paused = str(honest / "2026-12-25-roll" / "sun_pointing_slew_pause_30")
    text = table([("p", paused)], figures + ["knowledge_error_deg.p95"]).splitlines()
    assert "3.80 / 5.76 / 13.22 (25/30 <5)" in text[2] and "3.08 / 6.25 / 8.85" in text[4]
    band = str(honest / "2026-12-25-roll" / "sun_pointing_passive_band10_30")
    text = table([("b", band)], figures).splitlines()
    assert "3.63 / 6.03 / 6.71 (23/30 <5)" in text[2] and "2.12 / 3.29 / 6.39" in text[3]
    narrow = str(honest / "2026-12-25-roll" / "sun_pointing_passive_band5_30")
    text = table([("30", narrow), ("60", narrow.replace("_30", "_60"))], figures).splitlines()
    assert "3.49 / 5.18 / 5.83 (26/30 <5)" in text[2] and "3.28 / 5.14 / 5.83 (55/60 <5)" in text[2]
    assert "2.04 / 3.22 / 4.23" in text[3]
    camera = table(
        [("c", str(honest / "2026-12-25-roll" / "camera_passive_band5_30"))],
        ["pointing_error_deg.photo.p95:<4", "pointing_error_deg.sunlit.p95"],
    ).splitlines()
    assert "1.18 / 1.87 / 2.39 (30/30 <4)" in camera[2] and "3.19 / 5.51 / 6.28" in camera[3]


def test_the_coils_gain_tables_are_read_from_their_stores():
    """docs/honest_truth.md, "The coils' gains": the PS recipe with the coils' gains as EKF
    states (the rates' share of them dropped, and kept), and with the share counted beyond
    the dipole the coils cancel, beside the store it is compared with."""
    from pathlib import Path

    from tools.honest_table import table

    honest = Path(__file__).parent.parent / "docs" / "campaigns" / "honest"
    kept = honest / "2026-12-24-coil"
    stores = [
        ("A", str(kept / "sun_pointing_coil_gain_states_30")),
        ("B", str(kept / "sun_pointing_coil_gain_states_noise_kept_30")),
        ("beyond", str(kept / "sun_pointing_beyond_cancel_30")),
        ("before", str(honest / "2026-12-24-gyro" / "sun_pointing_gyro_slew4_band3_ground_30")),
    ]
    rows = table(stores, ["pointing_error_deg.sunlit.p95:<5", "knowledge_error_deg.p95"])
    pointing, knowledge = rows.splitlines()[2:4]
    assert "3.64 / 6.37 / 144.85 (25/30 <5)" in pointing
    assert "3.71 / 6.50 / 9.44 (26/30 <5)" in pointing
    assert "3.96 / 5.41 / 18.27 (26/30 <5)" in pointing
    assert "3.56 / 5.03 / 7.13 (28/30 <5)" in pointing
    assert "3.19 / 4.93 / 6.75" in knowledge and "3.37 / 5.81 / 7.48" in knowledge
    text = table(
        [("camera", str(kept / "camera_beyond_cancel_30"))], ["pointing_error_deg.photo.p95:<4"]
    )
    assert "1.29 / 1.94 / 2.18 (30/30 <4)" in text.splitlines()[2]
