"""On-board reference models (S4): orbit and TLE validation, frames, Sun, albedo."""

from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pytest

from flightsw.ads.models import albedo, frames, sun
from flightsw.ads.models.orbit import Orbit, TleError, tle_checksum, tle_epoch_unix
from flightsw.ads.models.timescales import decimal_year, julian_date, unix_time
from flightsw.ads.quaternion import vector_angle

# The example of the sgp4 package's documentation (ISS, 2019).
L1 = "1 25544U 98067A   19343.69339541  .00001764  00000-0  38792-4 0  9991"
L2 = "2 25544  51.6439 211.2001 0007417  17.6667  85.6398 15.50103472202482"
EPOCH = tle_epoch_unix(L1)


def with_checksum(line: str) -> str:
    return line[:68] + str(tle_checksum(line))


def replace(line: str, column: int, text: str) -> str:
    """Put ``text`` at 1-based ``column`` and fix the checksum (so only the field is bad)."""
    return with_checksum(line[: column - 1] + text + line[column - 1 + len(text) :])


# --- TLE validation ---------------------------------------------------------------------------


def test_valid_tle_loads_and_propagates():
    orbit = Orbit.from_tle(L1, L2, now_unix=EPOCH + 86400)
    r, v = orbit.position_velocity(EPOCH)
    assert 6700 < np.linalg.norm(r) < 6800 and 7.5 < np.linalg.norm(v) < 7.8
    assert math.isclose(decimal_year(EPOCH), 2019 + 342.69339541 / 365, abs_tol=1e-6)


CORPUS = [
    ("bad checksum line 1", L1[:68] + "0", L2, "line 1, column 69 (checksum): expected 1"),
    ("bad checksum line 2", L1, L2[:68] + "3", "line 2, column 69 (checksum): expected 2"),
    ("short line 1", L1[:-1], L2, "line 1: expected 69 characters, got 68"),
    ("long line 2", L1, L2 + " ", "line 2: expected 69 characters, got 70"),
    ("shifted columns", with_checksum(" " + L1[:68]), L2, "line 1"),
    ("line 2 shifted right", L1, with_checksum(L2[:8] + " " + L2[8:67]), "line 2"),
    ("non-numeric inclination", L1, replace(L2, 10, "x"), "(inclination)"),
    ("non-numeric mean motion", L1, replace(L2, 55, "a"), "(mean motion)"),
    ("non-numeric epoch", replace(L1, 24, "?"), L2, "(epoch day)"),
    ("decimal point in eccentricity", L1, replace(L2, 27, ".007417"), "(eccentricity)"),
    ("bad BSTAR exponent", replace(L1, 60, "x"), L2, "(BSTAR drag term)"),
    ("bad classification", replace(L1, 8, "X"), L2, "(classification)"),
    ("wrong line number", replace(L1, 1, "3"), L2, "(line number)"),
    ("swapped lines", L2, L1, "(line number)"),
    ("satellite numbers differ", L1, replace(L2, 3, "25545"), "satellite number differs"),
    ("inclination out of range", L1, replace(L2, 9, "181.0000"), "(inclination): 181.0"),
    ("RAAN out of range", L1, replace(L2, 18, "361.0000"), "ascending node"),
    ("mean motion of zero", L1, replace(L2, 53, " 0.00000000"), "(mean motion)"),
    ("epoch day 400", replace(L1, 21, "400.69339541"), L2, "(epoch day): 400"),
    ("tab instead of spaces", with_checksum(L1.replace(" ", "\t", 1)), L2, "line 1"),
    ("non-ASCII", with_checksum(L1[:20] + "é" + L1[21:]), L2, "non-ASCII"),
]


@pytest.mark.parametrize("name,line1,line2,message", CORPUS, ids=[c[0] for c in CORPUS])
def test_tle_parser_rejects_malformed_lines_naming_the_field(name, line1, line2, message):
    with pytest.raises(TleError) as info:
        Orbit.from_tle(line1, line2)
    assert message in str(info.value)


def test_tle_epoch_far_in_the_future_is_refused():
    with pytest.raises(TleError, match=r"\(epoch\): 10.0 days ahead"):
        Orbit.from_tle(L1, L2, now_unix=EPOCH - 10 * 86400)
    Orbit.from_tle(L1, L2, now_unix=EPOCH - 2 * 86400)  # within the bound


def test_sgp4_reproduces_the_vallado_verification_cases():
    """The verification set shipped with the sgp4 package: every TLE that passes our
    validation must propagate to the published TEME states. (The three it refuses,
    33333-33335, are Vallado's hand-edited error cases, whose checksums do not hold.)"""
    tles = resources.files("sgp4").joinpath("SGP4-VER.TLE").read_text().splitlines()
    expected = resources.files("sgp4").joinpath("tcppver.out").read_text().splitlines()
    reference: dict[int, list[tuple[float, np.ndarray]]] = {}
    current = None
    for line in expected:
        fields = line.split()
        if len(fields) == 2 and fields[1] == "xx":
            current = int(fields[0])
            reference[current] = []
        elif current is not None and len(fields) >= 4:
            reference[current].append((float(fields[0]), np.array([float(x) for x in fields[1:4]])))
    checked = worst = 0.0
    loaded = rejected = 0
    for i, line in enumerate(tles):
        if not line.startswith("1 "):
            continue
        l1, l2 = line[:69], tles[i + 1][:69]
        try:
            orbit = Orbit.from_tle(l1, l2)
        except TleError:
            rejected += 1
            continue
        loaded += 1
        satnum = int(l1[2:7])
        for tsince_min, r_ref in reference.get(satnum, []):
            try:
                r, _ = orbit.position_velocity(orbit.epoch_unix + tsince_min * 60.0)
            except RuntimeError:
                continue  # the verification set includes deliberately decaying orbits
            worst = max(worst, float(np.linalg.norm(r - r_ref)))
            checked += 1
    print(
        f"\nSGP4 vs Vallado verification: {loaded} TLEs loaded, {rejected} refused, "
        f"{int(checked)} states, worst position difference {worst * 1e3:.3f} m"
    )
    assert loaded == 30 and rejected == 3 and checked >= 600
    assert worst < 1e-3  # km: 1 m (float epoch in Unix seconds costs ~µs of time)


# --- frames and time ----------------------------------------------------------------------


def test_gmst_matches_vallado_example_3_5():
    # Vallado, Fundamentals, example 3-5: 1992 Aug 20 12:14 UT1 -> GMST 152.578788°
    t = unix_time(1992, 8, 20, 12, 14)
    assert math.isclose(math.degrees(frames.gmst_iau82(t)), 152.578788, abs_tol=2e-3)


def test_teme_ecef_round_trip_and_rotation_sense():
    t = unix_time(2003, 6, 21, 12, 45)
    m = frames.teme_to_ecef(t)
    assert np.allclose(m @ frames.ecef_to_teme(t), np.eye(3))
    # a point fixed on the Earth moves eastwards in TEME
    p = np.array([7000.0, 0.0, 0.0])
    later = frames.ecef_to_teme(t + 60) @ p
    now = frames.ecef_to_teme(t) @ p
    assert np.cross(now, later)[2] > 0


def test_julian_date_of_j2000():
    assert math.isclose(float(julian_date(unix_time(2000, 1, 1, 12))), 2451545.0, abs_tol=1e-9)


# --- Sun -----------------------------------------------------------------------------------


def test_sun_model_against_a_precise_ephemeris_2000_to_2050():
    pytest.importorskip("erfa")
    from fakes.world.ephemeris import sun_position_teme

    errors = []
    for days in np.linspace(0, 50 * 365.25, 600):
        t = unix_time(2000, 1, 1) + days * 86400
        errors.append(math.degrees(vector_angle(sun.sun_direction(t), sun_position_teme(t)[0])))
    errors = np.array(errors)
    print(
        f"\nSun model (eq. 8.1-8.4) vs ERFA, 2000-2050: max {errors.max():.4f}°, "
        f"RMS {np.sqrt(np.mean(errors**2)):.4f}°"
    )
    assert errors.max() < 0.02  # S4.3 asks for < 1°


def test_sun_at_the_june_solstice_is_at_declination_23_44():
    s = sun.sun_direction(unix_time(2003, 6, 21, 19, 10))
    assert math.isclose(math.degrees(math.asin(s[2])), 23.44, abs_tol=0.02)
    assert math.isclose(math.degrees(math.atan2(s[1], s[0])), 90.0, abs_tol=0.05)


# --- albedo corrections --------------------------------------------------------------------


def test_report_correction_adds_thirty_percent_of_nadir():
    s = np.array([1.0, 0.0, 0.0])
    r = np.array([0.0, 7e6, 0.0])
    v = albedo.report_correction(s, r)
    assert np.allclose(v, np.array([1.0, -0.3, 0.0]) / math.hypot(1.0, 0.3))


def test_predicted_albedo_on_the_nadir_sensor_follows_the_attitude():
    r = np.array([7.078e6, 0.0, 0.0])
    s = np.array([1.0, 0.0, 0.0])
    identity = np.eye(3)  # body = ECI: sensor 2 (-X) looks at nadir
    currents = albedo.predicted_albedo_currents_a(r, s, identity, 0.3)
    assert np.argmax(currents) == 1 and currents[0] == 0
    flipped = np.diag([-1.0, -1.0, 1.0])  # body rotated 180° about z: +X looks down
    assert np.argmax(albedo.predicted_albedo_currents_a(r, s, flipped, 0.3)) == 0


def test_albedo_is_visible_when_more_faces_are_lit_than_the_sun_can_light():
    on = np.ones(6, dtype=bool)
    thr = 0.05e-3
    assert not albedo.albedo_visible(np.array([1e-3, 0, 0.5e-3, 0, 0.3e-3, 0]), on, thr)
    assert albedo.albedo_visible(np.array([1e-3, 0.2e-3, 0.5e-3, 0, 0.3e-3, 0]), on, thr)
    assert albedo.albedo_visible(np.array([1e-3, 0.1e-3, 0.5e-3, 0.1e-3, 0.3e-3, 0]), on, thr)


def test_albedo_scale_is_what_the_faces_turned_from_the_sun_read_against_the_model():
    from flightsw.ads.models.albedo import AlbedoScale

    scale = AlbedoScale(time_constant_s=100.0)
    assert scale.scale == 1.0
    full = 1.2e-3
    sun_body = np.array([1.0, 0.0, 0.0])  # -X (face 2) is in the Sun's shade
    predicted = np.array([0.0, 0.2, 0.0, 0.0, 0.0, 0.0]) * full
    measured = np.array([0.9, 0.24, 0.0, 0.0, 0.0, 0.0]) * full  # the Earth 20 % brighter
    scale.update(measured, predicted, sun_body, full, 1.0)
    assert scale.scale == pytest.approx(1.2)
    for _ in range(300):  # then 40 % brighter: followed with the time constant
        scale.update(measured * 7 / 6, predicted, sun_body, full, 1.0)
    assert 1.39 < scale.scale <= 1.4
    scale.update(measured * 7 / 6, predicted, np.array([-1.0, 0.0, 0.0]), full, 1.0)
    assert 1.39 < scale.scale <= 1.4  # -X lit by the Sun: says nothing of the albedo
    dark = AlbedoScale(time_constant_s=100.0)
    dark.update(np.zeros(6), predicted, sun_body, full, 1.0)
    assert dark.scale == 0.25  # within its bounds
    off = AlbedoScale(time_constant_s=0.0)
    off.update(measured, predicted, sun_body, full, 1.0)
    assert off.scale == 1.0  # 0: the model as it is
