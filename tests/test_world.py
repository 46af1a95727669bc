"""The truth world (fakes.world): dynamics, torques, IGRF-14, eclipse, albedo, orbits."""

from __future__ import annotations

import datetime as dt
import math

import numpy as np
import pytest

from fakes.world import World, WorldConfig
from fakes.world.albedo import AlbedoModel
from fakes.world.dynamics import MU_EARTH, RigidBody, gravity_gradient_torque
from fakes.world.ephemeris import (
    EARTH_RADIUS_M,
    SUN_RADIUS_M,
    eclipse_fraction,
    sun_position_teme,
)
from fakes.world.orbit import J2, NumericalOrbit, Sgp4Orbit, make_tle
from fakes.world.spacecraft import (
    DESIGN_BODY_TO_PRINCIPAL_PRINTED,
    DESIGN_PRINCIPAL_INERTIA_KG_M2,
    Spacecraft,
    design_inertia_body,
    orthonormalised,
)
from fakes.world.vec import body_from_inertial
from flightsw.ads.models import igrf
from flightsw.ads.models.timescales import decimal_year, unix_time
from flightsw.ads.quaternion import attitude_matrix

A_SCB_TO_SCP = orthonormalised(DESIGN_BODY_TO_PRINCIPAL_PRINTED)
PRINCIPAL_INERTIA = np.array(DESIGN_PRINCIPAL_INERTIA_KG_M2)
INERTIA_SCB = design_inertia_body()

RNG = np.random.default_rng(2003)


def random_quaternion(rng=RNG):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


# --- attitude dynamics -------------------------------------------------------------------


def test_inertia_is_the_principal_inertia_rotated_by_eq_6_3():
    assert np.allclose(A_SCB_TO_SCP @ A_SCB_TO_SCP.T, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.eigvalsh(INERTIA_SCB), np.sort(PRINCIPAL_INERTIA), rtol=1e-12)
    # the principal axes of eq. 6.1 are the rows of A (SCB -> SCP)
    assert np.allclose(A_SCB_TO_SCP[0], [0.979, 0.204, -0.018], atol=2e-3)


def test_the_worlds_attitude_matrix_is_the_rotation_of_the_quaternion():
    # A 90° rotation about z (scalar last): the ECI x axis appears as -y in the body frame.
    q = np.array([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)])
    assert np.allclose(body_from_inertial(q) @ [1, 0, 0], [0, -1, 0])
    for _ in range(20):
        q = random_quaternion()
        a = body_from_inertial(q)
        assert np.allclose(a @ a.T, np.eye(3)) and np.isclose(np.linalg.det(a), 1.0)
        # written apart from the flight software's, the two agree (DESIGN §4)
        assert np.allclose(a, attitude_matrix(q), atol=1e-15)


@pytest.mark.slow  # a long simulation (20-55 s): pytest -m slow
def test_torque_free_motion_conserves_momentum_and_energy_for_a_day():
    body = RigidBody(q=random_quaternion(), w=np.radians([2.0, -3.0, 1.5]), inertia=INERTIA_SCB)
    h0, e0 = body.angular_momentum_eci(), body.kinetic_energy()
    worst_norm = 0.0
    for i in range(864_000):  # one day at 0.1 s
        body.step(0.1, (0.0, 0.0, 0.0))
        if i % 1000 == 0:
            worst_norm = max(worst_norm, abs(float(np.linalg.norm(body.q)) - 1.0))
    dh = np.linalg.norm(body.angular_momentum_eci() - h0) / np.linalg.norm(h0)
    de = abs(body.kinetic_energy() - e0) / e0
    print(
        f"\none day torque-free at 0.1 s: |ΔH|/|H| = {dh:.2e}, ΔE/E = {de:.2e}, "
        f"max | |q| - 1 | = {worst_norm:.1e}"
    )
    assert dh < 1e-8 and de < 1e-8 and worst_norm < 1e-12


def test_gravity_gradient_matches_a_point_mass_model_for_random_attitudes():
    # Six point masses on the principal axes with the satellite's inertia tensor.
    i1, i2, i3 = PRINCIPAL_INERTIA
    s = np.array([i2 + i3 - i1, i1 + i3 - i2, i1 + i2 - i3]) / 2  # s_k = 2 m_k a_k²
    arm = 0.05
    masses, offsets = [], []
    for k in range(3):
        for sign in (1, -1):
            masses.append(s[k] / (2 * arm * arm))
            offsets.append(sign * arm * A_SCB_TO_SCP[k])  # principal axis k in SCB
    masses, offsets = np.array(masses), np.array(offsets)
    for _ in range(25):
        q = random_quaternion()
        r_eci = RNG.normal(size=3)
        r_eci *= (EARTH_RADIUS_M + RNG.uniform(300e3, 900e3)) / np.linalg.norm(r_eci)
        a = body_from_inertial(q)
        rho_eci = offsets @ a  # body offsets in ECI (rows): Aᵀ ρ
        pos = r_eci + rho_eci
        force = -MU_EARTH * masses[:, None] * pos / np.linalg.norm(pos, axis=1)[:, None] ** 3
        torque_eci = np.cross(rho_eci, force).sum(axis=0)
        expected = a @ torque_eci
        got = gravity_gradient_torque(a @ r_eci, INERTIA_SCB)
        assert np.allclose(got, expected, rtol=1e-5, atol=1e-6 * np.linalg.norm(expected))


# --- IGRF-14 ------------------------------------------------------------------------------


def test_igrf14_reproduces_ppigrf_within_1_nt_at_300_to_900_km():
    ppigrf = pytest.importorskip("ppigrf")
    worst = 0.0
    for _ in range(150):
        alt_km = RNG.uniform(300, 900)
        colat, lon = RNG.uniform(1, 179), RNG.uniform(-180, 180)
        when = dt.datetime(2000, 1, 1) + dt.timedelta(days=float(RNG.uniform(0, 365 * 29.9)))
        t = when.replace(tzinfo=dt.UTC).timestamp()
        r_km = igrf.REFERENCE_RADIUS_M / 1e3 + alt_km
        ref = [float(np.ravel(v)[0]) for v in ppigrf.igrf_gc(r_km, colat, lon, when)]
        g, h = igrf.gauss_coefficients(decimal_year(t))
        got = igrf.field_spherical(r_km * 1e3, math.radians(colat), math.radians(lon), g, h, 13)
        worst = max(worst, max(abs(a - b) for a, b in zip(got, ref, strict=True)))
    print(f"\nIGRF-14 vs ppigrf, 150 points at 300-900 km, 2000-2030: worst {worst:.3f} nT")
    assert worst < 1.0


def test_igrf_ecef_field_is_the_spherical_field_rotated():
    r = np.array([3.0e6, -4.0e6, 5.0e6])
    b = igrf.field_ecef(r, 2010.0)
    radial = float(b @ r / np.linalg.norm(r))
    colat = math.acos(r[2] / np.linalg.norm(r))
    lon = math.atan2(r[1], r[0])
    g, h = igrf.gauss_coefficients(2010.0)
    assert math.isclose(radial, igrf.field_spherical(np.linalg.norm(r), colat, lon, g, h, 13)[0])


def test_igrf_refuses_dates_and_degrees_it_does_not_cover():
    with pytest.raises(igrf.IgrfRangeError, match="1900-2030"):
        igrf.field_ecef(np.array([7e6, 0, 0]), 2031.0)
    with pytest.raises(igrf.IgrfRangeError, match="degree"):
        igrf.field_ecef(np.array([7e6, 0, 0]), 2020.0, degree=14)


def test_igrf_dipole_strength_at_the_equator_is_about_30000_nt():
    b = igrf.field_ecef(np.array([igrf.REFERENCE_RADIUS_M, 0, 0]), 2025.0, degree=1)
    assert 28_000 < np.linalg.norm(b) < 31_000


# --- eclipse -----------------------------------------------------------------------------


def _crossings(f, t0, t1, step=1.0, tol=1e-3):
    """Times in [t0, t1] where the boolean ``f(t)`` changes, found by bisection."""
    times, prev_t, prev = [], t0, f(t0)
    t = t0 + step
    while t <= t1:
        cur = f(t)
        if cur != prev:
            lo, hi = prev_t, t
            while hi - lo > tol:
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if f(mid) == prev else (lo, mid)
            times.append(0.5 * (lo + hi))
        prev_t, prev, t = t, cur, t + step
    return times


def test_eclipse_entry_and_exit_match_an_independent_conical_shadow_within_2_s():
    start = unix_time(2003, 12, 1)
    orbit = Sgp4Orbit(*make_tle(start))
    sun_cache = {}

    def sun(t):
        key = round(t / 600)
        if key not in sun_cache:
            sun_cache[key] = sun_position_teme(key * 600.0)
        return sun_cache[key]

    def geometry(t):
        r, _ = orbit.position_velocity(t)
        s, d = sun(t)
        return r, s, d

    def fraction(t):
        return eclipse_fraction(*geometry(t))

    def vallado(t, which):  # cone half-angles, Vallado algorithm SHADOW
        r, s, d = geometry(t)
        x = -float(r @ s)  # distance behind the Earth along the shadow axis
        if x <= 0:
            return False
        h = float(np.linalg.norm(r + x * s))
        if which == "penumbra":
            alpha = math.asin((SUN_RADIUS_M + EARTH_RADIUS_M) / d)
            return h < (x + EARTH_RADIUS_M / math.sin(alpha)) * math.tan(alpha)
        alpha = math.asin((SUN_RADIUS_M - EARTH_RADIUS_M) / d)
        return h < (EARTH_RADIUS_M / math.sin(alpha) - x) * math.tan(alpha)

    day = (start, start + 86400)
    ours_pen = _crossings(lambda t: fraction(t) < 1.0, *day)
    ours_umb = _crossings(lambda t: fraction(t) <= 0.0, *day)
    ref_pen = _crossings(lambda t: vallado(t, "penumbra"), *day)
    ref_umb = _crossings(lambda t: vallado(t, "umbra"), *day)
    ref_cyl = _crossings(
        lambda t: (
            lambda r, s, d: -(r @ s) > 0 and np.linalg.norm(r - (r @ s) * s) < EARTH_RADIUS_M
        )(*geometry(t)),
        *day,
    )
    ours_half = _crossings(lambda t: fraction(t) < 0.5, *day)
    assert len(ours_pen) >= 28 and len(ours_pen) == len(ref_pen) == len(ours_umb) == len(ref_umb)
    worst = max(
        max(abs(a - b) for a, b in zip(ours_pen, ref_pen, strict=True)),
        max(abs(a - b) for a, b in zip(ours_umb, ref_umb, strict=True)),
        max(abs(a - b) for a, b in zip(ours_half, ref_cyl, strict=True)),
    )
    penumbra = np.array(ours_umb[0::2]) - np.array(ours_pen[0::2])
    print(
        f"\neclipse over a day: {len(ours_pen) // 2} eclipses, penumbra {penumbra.mean():.1f} s, "
        f"worst difference to the conical/cylindrical check {worst:.3f} s"
    )
    assert worst < 2.0


# --- albedo ------------------------------------------------------------------------------


def lambertian_sphere_nadir(reflectivity, flux, r, big_r=EARTH_RADIUS_M):
    """Exact irradiance on a nadir face from a Lambertian sphere lit from behind the
    satellite, by 1-D quadrature over the polar angle of the visible cap."""
    from scipy.integrate import quad

    def integrand(g):
        d2 = big_r**2 + r**2 - 2 * big_r * r * math.cos(g)
        d = math.sqrt(d2)
        cos_emit = (r * math.cos(g) - big_r) / d
        cos_face = (r - big_r * math.cos(g)) / d
        radiance = reflectivity * flux * math.cos(g) / math.pi
        return radiance * cos_emit * cos_face / d2 * 2 * math.pi * big_r**2 * math.sin(g)

    return quad(integrand, 0, math.acos(big_r / r), limit=200)[0]


@pytest.mark.parametrize("altitude_km", [400, 700, 900])
def test_albedo_on_a_nadir_face_under_a_fully_lit_earth_is_the_lambertian_value(altitude_km):
    model = AlbedoModel(reflectivity=0.30, map=None)
    r = EARTH_RADIUS_M + altitude_km * 1e3
    direction = random_quaternion()[:3]
    direction /= np.linalg.norm(direction)
    faces = np.array([-direction, direction])  # nadir and zenith
    e = model.irradiance(r * direction, direction, 1361.0, faces)
    expected = lambertian_sphere_nadir(0.30, 1361.0, r, big_r=6_371_000.0)
    assert abs(e[0] / expected - 1) < 0.02
    assert e[1] == 0.0  # a face pointing away from the Earth


def test_albedo_vanishes_in_eclipse():
    model = AlbedoModel()
    r = np.array([EARTH_RADIUS_M + 700e3, 0.0, 0.0])
    faces = np.eye(3)[[0, 1, 2]] * -1
    assert np.all(model.irradiance(r, np.array([-1.0, 0, 0]), 1361.0, faces) == 0)


def test_world_albedo_is_zero_in_umbra_and_present_in_sunlight():
    start = unix_time(2003, 12, 1)
    s, _ = sun_position_teme(start)
    noon_midnight = make_tle(start, raan_rad=math.atan2(s[1], s[0]))  # beta angle near 0
    world = World(WorldConfig(start_unix=start, tle=noon_midnight))
    seen_dark = seen_lit = False
    for _ in range(6000):
        s = world.step(1.0)
        if s.eclipse_fraction == 0.0 and not seen_dark:
            r_hat = s.r_eci_m / np.linalg.norm(s.r_eci_m)
            if float(r_hat @ s.sun_eci) < -0.9:  # well inside the shadow
                assert np.all(s.albedo_w_m2 == 0)
                seen_dark = True
        if s.eclipse_fraction == 1.0 and np.max(s.albedo_w_m2) > 50:
            seen_lit = True
        if seen_dark and seen_lit:
            break
    assert seen_dark and seen_lit


def test_weather_changes_the_reflectivity_around_its_mean_and_from_day_to_day():
    model = AlbedoModel(reflectivity=0.3, weather=0.15, seed=4, map=None)
    pts = RNG.normal(size=(5000, 3))
    pts /= np.linalg.norm(pts, axis=1)[:, None]
    rho = model.reflectivity_at(pts)
    assert 0.25 < rho.mean() < 0.35 and rho.std() > 0.03 and rho.min() >= 0.0
    tomorrow = model.reflectivity_at(pts, 86400.0)
    assert np.corrcoef(rho, tomorrow)[0, 1] < 0.5  # a different day's clouds
    assert np.corrcoef(rho, model.reflectivity_at(pts, 600.0))[0, 1] > 0.95  # not in minutes


def test_the_ceres_map_is_bright_at_the_poles_and_over_the_sahara_and_dark_over_the_ocean():
    model = AlbedoModel(weather=0.0)

    def at(lat, lon):
        la, lo = math.radians(lat), math.radians(lon)
        u = np.array([[math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)]])
        return float(model.reflectivity_at(u)[0])

    assert at(-88, 0) > 0.6 and at(88, 0) > 0.5  # the ice caps
    assert at(24, 22) > at(24, -160) + 0.1  # the Libyan desert against the Pacific
    lat = np.radians(np.arange(-89.5, 90.0, 1.0))
    w = np.cos(lat)[:, None] * np.ones(360)
    grid = np.array([[at(la, lo) for lo in np.arange(-179.5, 180, 1.0)] for la in np.degrees(lat)])
    assert 0.29 < float((grid * w).sum() / w.sum()) < 0.34  # the Earth's mean, ~0.30


# --- orbits and the world as a whole ----------------------------------------------------------


def test_numerical_propagator_j2_node_rate_matches_the_analytic_rate():
    a, inc = 7078e3, math.radians(98.19)
    v = math.sqrt(MU_EARTH / a)
    state = np.array([[a, 0, 0, 0, v * math.cos(inc), v * math.sin(inc)]])
    orbit = NumericalOrbit(state)
    period = 2 * math.pi * math.sqrt(a**3 / MU_EARTH)

    def node(s):
        h = np.cross(s[0, :3], s[0, 3:])
        return math.atan2(h[0], -h[1])

    n0 = node(orbit.states)
    for _ in range(int(10 * period / 10.0)):
        orbit.step(10.0)
    rate = (node(orbit.states) - n0) / orbit.t
    n = math.sqrt(MU_EARTH / a**3)
    analytic = -1.5 * n * J2 * (6378137.0 / a) ** 2 * math.cos(inc)
    assert abs(rate / analytic - 1) < 0.02  # sun-synchronous: ~ +0.986 °/day
    assert 0.95 < math.degrees(rate) * 86400 < 1.02


def test_solar_radiation_pressure_of_eq_4_6_pushes_away_from_the_sun():
    from fakes.world.orbit import solar_radiation_acceleration

    sun = np.array([0.0, 1.0, 0.0])
    a = solar_radiation_acceleration(sun, 0.01, 1.0, lit=np.array([1.0, 0.0]))
    assert np.allclose(a[0], [0.0, -4.56e-8, 0.0]) and np.allclose(a[1], 0.0)
    state = np.array([[7e6, 0, 0, 0, 7546.0, 0]])
    pushed = NumericalOrbit(
        state.copy(), j2=False, srp=lambda t, s: solar_radiation_acceleration(sun, 0.01, 1.0)
    )
    free = NumericalOrbit(state.copy(), j2=False)
    for _ in range(100):
        pushed.step(10.0)
        free.step(10.0)
    shift = pushed.states[0, :3] - free.states[0, :3]
    assert shift[1] < 0 and math.isclose(
        np.linalg.norm(shift), 0.5 * 4.56e-8 * 1000**2, rel_tol=0.2
    )


def test_numerical_propagator_conserves_two_body_energy():
    a = 7078e3
    state = np.array([[a, 0, 0, 0, 7600.0, 1000.0]])
    orbit = NumericalOrbit(state, j2=False)

    def energy(s):
        return 0.5 * float(s[0, 3:] @ s[0, 3:]) - MU_EARTH / float(np.linalg.norm(s[0, :3]))

    e0 = energy(orbit.states)
    for _ in range(6000):
        orbit.step(5.0)
    assert abs(energy(orbit.states) / e0 - 1) < 1e-9


def test_the_default_orbit_is_a_700_km_sun_synchronous_one():
    world = World()
    r = np.linalg.norm(world.state().r_eci_m)
    assert 690e3 < r - EARTH_RADIUS_M < 720e3
    h = np.cross(world.state().r_eci_m, world.state().v_eci_m_s)
    assert math.isclose(math.degrees(math.acos(h[2] / np.linalg.norm(h))), 98.19, abs_tol=0.05)


def test_the_world_is_deterministic_for_a_seed():
    def run(seed):
        cfg = WorldConfig(
            w0_rad_s=(0.05, -0.02, 0.03), field_error_nt=50.0, seed=seed, albedo_weather=0.1
        )
        w = World(cfg)
        for _ in range(50):
            s = w.step(1.0, np.array([0.01, 0.0, -0.01]))
        return np.concatenate([s.q, s.w_body, s.b_body_t, s.albedo_w_m2, s.face_temperature_c])

    assert np.array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


def test_coil_dipole_torque_is_m_cross_b():
    cfg = WorldConfig(
        gravity_gradient=False,
        solar_radiation=False,
        aerodynamic=False,
        spacecraft=Spacecraft(residual_dipole_am2=(0.0, 0.0, 0.0)),
    )
    world = World(cfg)
    m = np.array([0.05, -0.02, 0.03])
    s = world.step(0.1, m)
    assert np.allclose(s.torques["magnetic"], np.cross(m, s.b_body_t), rtol=1e-3)
    assert set(s.torques) == {"magnetic"}


def test_sunlit_faces_warm_up_and_the_field_is_tens_of_microtesla():
    world = World()
    s0 = world.state()
    for _ in range(1200):
        s = world.step(1.0)
    assert 1.5e-5 < np.linalg.norm(s.b_body_t) < 6e-5
    sunlit = int(np.argmax(s.sun_body @ np.vstack([np.eye(3), -np.eye(3)])[[0, 3, 1, 4, 2, 5]].T))
    assert s.face_temperature_c[sunlit] > s0.face_temperature_c[sunlit]
    env = s.environment()
    assert env.b_body_t is s.b_body_t and env.albedo_w_m2.shape == (6,)
