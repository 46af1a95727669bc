"""TS3.1–TS3.5: known physical inputs through the emulated board's front ends come back
from the OBC's measurement processing as the physical values that produced them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fakes.frontends import Environment, thermistor_resistance
from fakes.simbus import SimBus
from flightsw import constants as k
from flightsw.ads import processing
from flightsw.ads.config import Blacklist, ConfigError, ProcessingConfig
from flightsw.ads.quaternion import vector_angle
from flightsw.pic_client import PicClient
from flightsw.scheduler import SimulatedClock
from hal.icd import board as hw
from hal.icd import protocol as p
from tests.test_pic_emulator import Board
from tools import sun_sigma

RNG = np.random.default_rng(31)


def env_with(**kw) -> Environment:
    base = dict(
        sun_body=np.array([0.6, 0.48, 0.64]),
        solar_irradiance_w_m2=1361.0,
        albedo_w_m2=np.zeros(6),
        face_temperature_c=np.full(6, 25.0),
        b_body_t=np.array([2e-5, -1e-5, 3e-5]),
    )
    base.update(kw)
    base["sun_body"] = base["sun_body"] / np.linalg.norm(base["sun_body"])
    return Environment(**base)


def measure(env: Environment, config: ProcessingConfig | None = None, seconds: int = 2, **kw):
    board = Board(environment=lambda t: env)
    hk = board.run(float(seconds))
    return hk, processing.process(hk, config or ProcessingConfig(), **kw), board


# --- TS3.1 temperatures ----------------------------------------------------------------------


def test_steinhart_hart_inverts_the_thermistor_curve():
    temps = np.linspace(-50, 85, 28)
    assert np.allclose(processing.steinhart_hart_c(thermistor_resistance(temps)), temps, atol=1e-9)
    assert math.isclose(float(thermistor_resistance(25.0)), 10_000.0, rel_tol=1e-3)


def test_ts3_1_temperatures_within_half_a_degree_from_minus_30_to_85():
    worst = 0.0
    for t in np.linspace(-30, 85, 24):
        temps = np.array([t, t - 3, t + 2, t, t - 1, t + 1]).clip(-30, 85)
        _, m, _ = measure(env_with(face_temperature_c=temps))
        worst = max(worst, float(np.max(np.abs(m.temperatures_c - temps))))
    print(f"\nTS3.1 worst temperature error over -30...85 °C: {worst:.3f} °C")
    assert worst < 0.5


def test_open_thermistor_reads_as_unknown_not_as_a_temperature():
    counts = np.array([0, 4095, 2000, 2000, 2000, 2000])
    t = processing.temperatures_c(counts, -1.0)
    assert np.isnan(t[0]) and np.isnan(t[1]) and np.all(np.isfinite(t[2:]))


# --- TS3.2 / TS3.4 sun sensors ------------------------------------------------------------------


def test_ts3_2_calibration_factors_equalise_differing_sensitivities():
    env = env_with()
    board = Board(environment=lambda t: env)
    board.front_ends.sun[0].short_circuit_a *= 0.8  # a less sensitive sensor on +X
    hk = board.run(2.0)
    plain = processing.process(hk, ProcessingConfig())
    calibrated = processing.process(hk, ProcessingConfig(sun_calibration=(1.25, 1, 1, 1, 1, 1)))
    err_plain = vector_angle(plain.sun.vector, env.sun_body)
    err_cal = vector_angle(calibrated.sun.vector, env.sun_body)
    assert math.degrees(err_plain) > 4 and math.degrees(err_cal) < 3.5


def test_ts3_4_temperature_compensation_removes_the_hot_face_bias():
    temps = np.array([85.0, 20, -20, 20, 60, 20])
    hk, hot, _ = measure(env_with(face_temperature_c=temps))
    _, room, _ = measure(env_with(face_temperature_c=np.full(6, 25.0)))
    lit = room.sun_currents_a > 0.3 * processing.full_sun_current_a()
    # compensated, the hot faces read what they read at 25 °C (to noise)
    assert np.all(np.abs(hot.sun_currents_a[lit] / room.sun_currents_a[lit] - 1) < 0.01)
    raw = processing.sun_sensor_currents_a(np.array(hk.sun))
    assert np.max(np.abs(raw[lit] / room.sun_currents_a[lit] - 1)) > 0.1  # ±14 % uncompensated


def test_ts3_6_sun_direction_within_the_cosine_error():
    worst = 0.0
    for _ in range(40):
        s = RNG.normal(size=3)
        temps = RNG.uniform(-20, 70, 6)
        _, m, _ = measure(env_with(sun_body=s, face_temperature_c=temps))
        worst = max(worst, math.degrees(vector_angle(m.sun.vector, s / np.linalg.norm(s))))
    print(f"\nTS3.6 worst sun-direction error, 40 random directions: {worst:.2f}°")
    assert worst < 3.5  # the cosine characteristic's maximum error (TH2.1)


def test_the_calibrated_angular_response_is_inverted_before_the_sun_vector():
    """The flight software models the response as θ + a·sin 2θ (a = 2.6°, the report's fit
    to TH2.1); the board's sensors follow their own measured-style tables
    (:data:`fakes.frontends.ANGULAR_RESPONSE_REL` with a per-unit ripple), not that form.
    Inverting the model still takes a third of the error out of the direction (RMS and
    worst case each by a quarter at least); it cannot take all of it (that was only so
    while the truth was the model)."""
    rng = np.random.default_rng(5)
    errors = {2.6: [], 0.0: []}
    for _ in range(40):
        s = rng.normal(size=3)
        s /= np.linalg.norm(s)
        for a in errors:
            _, m, _ = measure(env_with(sun_body=s), ProcessingConfig(sun_cosine_error_deg=a))
            errors[a].append(math.degrees(vector_angle(m.sun.vector, s)))
    rms = {a: math.sqrt(np.mean(np.square(e))) for a, e in errors.items()}
    print(
        f"\nsun direction RMS, 40 directions: inverted {rms[2.6]:.2f}°, "
        f"ideal cosine {rms[0.0]:.2f}°"
    )
    assert rms[2.6] < 0.75 * rms[0.0] and 1.0 < rms[0.0]
    assert max(errors[2.6]) < 0.75 * max(errors[0.0])


def test_the_response_is_inverted_on_a_full_set_of_faces_only():
    """With a face black-listed its component is rebuilt from the full-sun magnitude; the
    inversion is left out there (measured to do harm), and used again on a full set."""
    from flightsw.ads.config import Blacklist

    hk, _, _ = measure(env_with(sun_body=np.array([0.6, -0.48, 0.64])))
    full_set = [processing.process(hk, ProcessingConfig(sun_cosine_error_deg=a)) for a in (2.6, 0)]
    assert vector_angle(full_set[0].sun.vector, full_set[1].sun.vector) > math.radians(0.2)
    missing = Blacklist(sun=frozenset({3}))  # -Y, lit here: its component is rebuilt
    short = [
        processing.process(hk, ProcessingConfig(sun_cosine_error_deg=a, blacklist=missing))
        for a in (2.6, 0)
    ]
    assert np.array_equal(short[0].sun.vector, short[1].sun.vector)
    assert ProcessingConfig().sun_cosine_error_deg == 2.6  # the report's 1.84° RMS, a = √2·1.84


def test_angular_response_inversion_at_its_edges():
    full = 1.0e-3
    c = np.array([0.0, 0.05, 0.1, 0.6, 1.0, 1.2, np.nan]) * full
    out = processing.invert_angular_response(c, full, 2.6)
    assert out[0] == 0.0 and np.isnan(out[-1])
    assert out[1] == pytest.approx(0.5 * out[2])  # scaled below the inversion's floor
    assert out[4] == pytest.approx(full) and out[5] == pytest.approx(1.2 * full)
    # a reading of 0.6 is cos(θ + a sin 2θ) for the θ whose cosine is returned
    theta = math.acos(out[3] / full)
    assert math.cos(theta + math.radians(2.6) * math.sin(2 * theta)) == pytest.approx(0.6, abs=1e-4)
    assert np.array_equal(processing.invert_angular_response(c[:-1], full, 0.0), c[:-1])


def test_the_model_albedo_is_removed_even_where_the_sensors_do_not_show_albedo():
    """Near the terminator the Earth light on a face stays below the lit threshold, so no
    fourth face or opposite pair shows it, yet it moves the sun vector by degrees; the
    model correction predicts it per face and takes it out (the auto-off is the report
    correction's, whose fixed nadir weighting needs it)."""
    albedo = np.array([45.0, 0.0, 45.0, 0.0, 0.0, 45.0])  # W/m² on +X, +Y and -Z
    env = env_with(sun_body=np.array([0.3, 0.0, 0.95]), albedo_w_m2=albedo)
    predicted = k.SUN_SHORT_CIRCUIT_A * albedo / k.SOLAR_FLUX_MAX_W_M2
    truth = env.sun_body
    _, plain, board = measure(env)
    hk = board.pic.read_housekeeping()
    corrected = processing.process(hk, ProcessingConfig(), albedo_currents_a=predicted)
    assert not plain.albedo_visible and not corrected.albedo_visible
    before = math.degrees(vector_angle(plain.sun.vector, truth))
    after = math.degrees(vector_angle(corrected.sun.vector, truth))
    assert before > 2.0 and after < 0.5 * before


def test_a_face_turned_from_the_sun_leaves_its_albedo_residual_out_of_the_sun_vector():
    """The Sun on +X, +Y, +Z; the Earth lights −X and −Y twice as brightly as the model
    says (a day's clouds over the map). After the model correction those two faces read
    only the model's error: S3.6's difference I₁ − I₂ puts it into the x and y
    components (about 1.3° here), the lit faces alone leave it out and give the sun
    vector as well as on a day without albedo."""
    sun = np.array([0.6, 0.48, 0.64])
    albedo = np.array([0.0, 60.0, 0.0, 60.0, 0.0, 0.0])  # W/m² on −X and −Y
    predicted = 0.5 * k.SUN_SHORT_CIRCUIT_A * albedo / k.SOLAR_FLUX_MAX_W_M2
    _, clear, _ = measure(env_with(sun_body=sun))
    env = env_with(sun_body=sun, albedo_w_m2=albedo)
    truth = env.sun_body  # the board's own cosine error and noise are in both
    hk = Board(environment=lambda t: env).run(2.0)
    lit = processing.process(hk, ProcessingConfig(), albedo_currents_a=predicted)
    difference = processing.process(
        hk, ProcessingConfig(sun_lit_faces_only=False), albedo_currents_a=predicted
    )
    assert math.degrees(vector_angle(lit.sun.vector, clear.sun.vector)) < 0.05
    assert math.degrees(vector_angle(difference.sun.vector, clear.sun.vector)) > 0.8
    assert vector_angle(lit.sun.vector, truth) < vector_angle(difference.sun.vector, truth)


def test_the_sun_pair_s_sigma_is_what_the_sensors_mounting_tolerance_leaves():
    """The flight default of the sun pair's 1σ is not the design's figure (0.31° RMS with
    the sensors mounted exactly) but what ±1° of mounting per axis leaves of the vector read
    from the lit faces, with the design's in quadrature (tools.sun_sigma): a satellite as
    built, not the one drawn, not the one designed."""
    errors = sun_sigma.mounting_error_deg(1.0, samples=3000, seed=5)
    rms = math.sqrt(float(np.mean(errors**2)))
    assert 0.65 < rms < 0.8  # a degree of tolerance: well above the design's 0.31°
    assert round(math.hypot(rms, sun_sigma.DESIGN_RMS_DEG), 1) == ProcessingConfig().sun_sigma_deg
    assert float(np.sqrt(np.mean(sun_sigma.mounting_error_deg(0.0, 100, 5) ** 2))) < 1e-4


def test_eclipse_is_declared_below_the_sunlight_threshold():
    _, m, _ = measure(env_with(solar_irradiance_w_m2=0.0))
    assert m.eclipse and not m.sun.valid and "eclipse" in m.sun.reason
    _, m, _ = measure(
        env_with(solar_irradiance_w_m2=0.0), ProcessingConfig(sunlight_threshold_a=0.0)
    )
    assert not m.eclipse


# --- TS3.3 solar panels replace blacklisted sun sensors (TS1.4) ---------------------------------


def test_ts3_3_solar_panels_stand_in_for_blacklisted_sun_sensors():
    env = env_with(sun_body=np.array([-0.5, 0.6, -0.62]))
    # panels on -X, +Y, -Y, +Z, -Z read ~3 A at full sun; their calibration maps them onto
    # sun-sensor current
    gain = 3.0 / processing.full_sun_current_a()
    panel_faces = np.array(processing.PANEL_FACES)
    cosines = np.clip(hw.SUN_SENSOR_NORMALS_SCB[panel_faces] @ env.sun_body, 0, None)
    panels = gain * processing.full_sun_current_a() * cosines
    config = ProcessingConfig(blacklist=Blacklist(sun={1, 2, 5}), panel_calibration=(1 / gain,) * 5)
    _, m, board = measure(env, config, panel_readings=panels)
    assert m.sun.valid and len(m.notes) == 3
    assert math.degrees(vector_angle(m.sun.vector, env.sun_body)) < 3.5
    # without the panels the remaining sensors are all dark: that is no eclipse
    _, m2, _ = measure(env, ProcessingConfig(blacklist=Blacklist(sun={1, 2, 5})))
    assert not m2.sun.valid and not m2.eclipse and "missing" in m2.sun.reason
    _, m3, _ = measure(
        env, ProcessingConfig(blacklist=Blacklist(sun={1, 2, 5})), model_eclipse=False
    )
    assert not m3.sun.valid and "missing on axes" in m3.sun.reason


def test_blacklisted_camera_face_sensor_is_rebuilt_from_the_full_sun_magnitude():
    env = env_with(sun_body=np.array([0.7, 0.5, -0.5]))
    _, m, _ = measure(env, ProcessingConfig(blacklist=Blacklist(sun={0})))
    assert m.sun.valid and "rebuilt" in m.sun.degraded
    assert math.degrees(vector_angle(m.sun.vector, env.sun_body)) < 5.0


# --- TS3.5 magnetometer ---------------------------------------------------------------------


def test_ts3_5_field_within_1_percent_and_0_2_degrees():
    worst_rel = worst_deg = 0.0
    for _ in range(40):
        b = RNG.normal(size=3)
        b *= RNG.uniform(20e-6, 50e-6) / np.linalg.norm(b)
        _, m, _ = measure(env_with(b_body_t=b))
        worst_rel = max(worst_rel, abs(np.linalg.norm(m.field_body_t) / np.linalg.norm(b) - 1))
        worst_deg = max(worst_deg, math.degrees(vector_angle(m.field_body_t, b)))
    print(
        f"\nTS3.5 worst field error over 40 fields of 20-50 µT: {worst_rel * 100:.2f} %, "
        f"{worst_deg:.3f}°"
    )
    assert worst_rel < 0.01 and worst_deg < 0.2


def test_magnetometer_mounting_follows_the_section_6_3_3_text():
    # A field along SCB +Y must appear on magnetometer axis A (MAGX), one along SCB +X on -B.
    _, m, _ = measure(env_with(b_body_t=np.array([0.0, 3e-5, 0.0])))
    hk, _, _ = measure(env_with(b_body_t=np.array([0.0, 3e-5, 0.0])))
    assert hk.mag[0] > 2600 and abs(hk.mag[1] - 2048) < 5
    hk, _, _ = measure(env_with(b_body_t=np.array([3e-5, 0.0, 0.0])))
    assert hk.mag[1] < 1500 and abs(hk.mag[0] - 2048) < 5
    assert np.allclose(m.field.vector, [0, 1, 0], atol=0.01)


def test_hard_iron_offset_and_scale_are_calibrated_out():
    b = np.array([2.5e-5, -1.5e-5, 2.0e-5])
    board = Board(environment=lambda t: env_with(b_body_t=b))
    hard_iron_mag = np.array([3e-6, -2e-6, 1e-6])  # a structure field in the mag frame

    def biased(axis, strap, n, orig=board.front_ends.magnetometer_volts):
        volts = orig(axis, strap, n)
        sign = -1.0 if strap.name == "RESET" else 1.0
        return volts + sign * hard_iron_mag[axis] * hw.MAG_SENSITIVITY_V_PER_T * hw.MAG_AMP_GAIN

    board.front_ends.magnetometer_volts = biased
    hk = board.run(2.0)
    raw = processing.process(hk, ProcessingConfig())
    cal = processing.process(hk, ProcessingConfig(mag_offset_t=tuple(hard_iron_mag)))
    assert math.degrees(vector_angle(raw.field_body_t, b)) > 3
    assert math.degrees(vector_angle(cal.field_body_t, b)) < 0.2


def test_a_blacklisted_magnetometer_axis_is_rebuilt_from_the_model_strength():
    b = np.array([2.5e-5, -1.5e-5, 2.0e-5])
    hk, full, _ = measure(env_with(b_body_t=b))
    cfg = ProcessingConfig(blacklist=Blacklist(mag={2}))
    m = processing.process(
        hk, cfg, model_field_t=float(np.linalg.norm(b)), previous_field_body_t=full.field_body_t
    )
    assert m.field.valid and "rebuilt" in m.field.degraded
    assert math.degrees(vector_angle(m.field_body_t, b)) < 0.5
    m = processing.process(hk, cfg)
    assert not m.field.valid and "blacklisted" in m.field.reason


# --- configuration ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs,field",
    [
        (dict(sun_calibration=(1, 1, 1)), "sun_calibration"),
        (dict(sun_calibration=(1, 1, 1, 1, 1, float("nan"))), "sun_calibration[5]"),
        (dict(mag_scale=(1, 1, 9)), "mag_scale[2]"),
        (dict(albedo_correction="sometimes"), "albedo_correction"),
        (dict(igrf_degree=14), "igrf_degree"),
        (dict(sunlight_threshold_a=-1), "sunlight_threshold_a"),
        (dict(set_reset="yes"), "set_reset"),
        (dict(operation="quaternary"), "operation"),
        (dict(centre_of_mass_m=(0.0, 0.2, 0.0)), "centre_of_mass_m[1]"),
        (dict(satellite_size_m=(0.1, 0.1)), "satellite_size_m"),
        (dict(surface_specular=1.5), "surface_specular"),
        (dict(estimate_centre_of_mass=1), "estimate_centre_of_mass"),
    ],
)
def test_configuration_errors_name_the_field(kwargs, field):
    with pytest.raises(ConfigError, match=field.replace("[", r"\[").replace("]", r"\]")):
        ProcessingConfig(**kwargs)


@pytest.mark.parametrize("kind,index", [("sun", 6), ("panel", 5), ("mag", 3), ("coil", -1)])
def test_blacklist_indices_are_checked(kind, index):
    with pytest.raises(ConfigError, match=f"blacklist.{kind}"):
        Blacklist(**{kind: {index}})


def test_processing_runs_on_a_frame_from_the_default_sim_bus():
    clock = SimulatedClock()
    pic = PicClient(SimBus(clock=clock.now))
    clock.advance(3)
    hk = pic.read_housekeeping()
    m = processing.process(hk, ProcessingConfig())
    assert hk.mode is p.Mode.FS and m.sun.valid and m.field.valid and not m.eclipse
