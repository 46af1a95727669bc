"""S5: deterministic attitude determination, rates, the multiplicative EKF, the selector."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from flightsw.ads.config import ConfigError, Operation, ProcessingConfig
from flightsw.ads.deterministic import (
    DegenerateGeometry,
    DeterministicEstimator,
    RateEstimator,
    davenport_q,
    optimal_two_observation,
    quaternion_from_matrix,
    svd_wahba,
    triad,
)
from flightsw.ads.dynamics import (
    FACE_NORMALS,
    INERTIA_SCB,
    SOLAR_PRESSURE_N_M2,
    Box,
    as_lists,
    rk4_step,
)
from flightsw.ads.ekf import EkfConfig, Mekf
from flightsw.ads.observations import Observations
from flightsw.ads.quaternion import angle_between, attitude_matrix, from_axis_angle, multiply
from flightsw.ads.selector import Selector, SelectorConfig

RNG = np.random.default_rng(1010)


def random_q(rng=RNG):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def deg(q, p):
    return math.degrees(angle_between(q, p))


def random_pair(rng=RNG, min_angle=10.0):
    while True:
        r1, r2 = rng.normal(size=3), rng.normal(size=3)
        r1 /= np.linalg.norm(r1)
        r2 /= np.linalg.norm(r2)
        angle = math.degrees(math.acos(float(np.clip(r1 @ r2, -1, 1))))
        if min_angle < angle < 180 - min_angle:
            return r1, r2


# --- deterministic ------------------------------------------------------------------------


def test_noise_free_recovery_below_1e_6_degrees_in_both_branches_of_alpha():
    worst, large = 0.0, 0
    for _ in range(3000):
        q = random_q()
        a = attitude_matrix(q)
        r1, r2 = random_pair()
        try:
            got = optimal_two_observation(a @ r1, a @ r2, r1, r2, 0.7, 0.3)
        except DegenerateGeometry:
            continue  # frames within 1e-6 of 180° apart: the estimator handles those
        worst = max(worst, deg(got, q))
        large += 2 * math.degrees(math.acos(min(1.0, abs(q[3])))) > 150
    print(f"\nnoise-free recovery, 3000 random cases: worst {worst:.2e}°")
    assert worst < 1e-6
    assert large > 50  # rotations beyond 150° (α < 0) were exercised


def test_optimal_two_observation_agrees_with_svd_and_davenport_on_noisy_cases():
    worst = 0.0
    for _ in range(2000):
        q = random_q()
        a = attitude_matrix(q)
        r1, r2 = random_pair(min_angle=20.0)
        b1 = a @ r1 + RNG.normal(0, 0.01, 3)
        b2 = a @ r2 + RNG.normal(0, 0.03, 3)
        w = (0.9, 0.1)
        got = optimal_two_observation(b1, b2, r1, r2, *w)
        worst = max(
            worst,
            deg(got, svd_wahba([b1, b2], [r1, r2], list(w))),
            deg(got, davenport_q([b1, b2], [r1, r2], list(w))),
        )
    print(f"\noptimal two-observation vs SVD / q-method, 2000 noisy cases: worst {worst:.2e}°")
    assert worst < 1e-6


def test_triad_and_matrix_conversion_are_consistent():
    for _ in range(100):
        q = random_q()
        a = attitude_matrix(q)
        assert deg(quaternion_from_matrix(a), q) < 1e-9
        r1, r2 = random_pair()
        assert deg(triad(a @ r1, a @ r2, r1, r2), q) < 1e-7


def test_collinear_observations_raise_degenerate_geometry():
    r1 = np.array([1.0, 0.0, 0.0])
    r2 = np.array([1.0, 0.01, 0.0])
    with pytest.raises(DegenerateGeometry, match="collinear"):
        optimal_two_observation(r1, r2, r1, r2, min_angle_deg=2.0)


def test_frames_rotated_by_180_degrees_raise_and_the_estimator_still_solves_them():
    r1, r2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    q = from_axis_angle(np.array([1.0, 1.0, 0.0]), math.pi)  # 180° in the plane: b_n = −r_n
    a = attitude_matrix(q)
    with pytest.raises(DegenerateGeometry, match="180"):
        optimal_two_observation(a @ r1, a @ r2, r1, r2)
    got = DeterministicEstimator().solve(a @ r1, a @ r2, r1, r2)
    assert deg(got, q) < 1e-6


def test_the_last_attitude_is_held_through_collinearity_and_missing_data():
    est = DeterministicEstimator()
    q = random_q()
    a = attitude_matrix(q)
    r1, r2 = random_pair()
    fresh = est.update(a @ r1, a @ r2, r1, r2)
    assert not fresh.held and deg(fresh.q, q) < 1e-6
    for args, why in [((a @ r1, None, r1, r2), "no sun"), ((a @ r1, a @ r1, r1, r1), "collinear")]:
        held = est.update(*args)
        assert held.held and why in held.reason and np.array_equal(held.q, fresh.q)
    assert est.held_ticks == 2


def test_rates_from_successive_quaternions():
    w = np.array([0.02, -0.01, 0.03])
    j = np.diag([1e-3, 1e-3, 1e-3])  # a sphere: the rate stays constant
    q = random_q()
    estimator = RateEstimator(alpha=0.3)
    for _ in range(30):
        estimator.update(q, 1.0)
        q, _ = rk4_step(q, w, (0, 0, 0), 1.0, as_lists(j), as_lists(np.linalg.inv(j)))
        q = np.array(q)
    assert np.allclose(estimator.rate, w, atol=1e-6)


# --- EKF ----------------------------------------------------------------------------------


def simulate_truth(q0, w0, seconds):
    j, ji = as_lists(INERTIA_SCB), as_lists(np.linalg.inv(INERTIA_SCB))
    q, w = list(q0), list(w0)
    for _ in range(seconds):
        yield np.array(q), np.array(w)
        q, w = rk4_step(q, w, (0, 0, 0), 1.0, j, ji)


def field_and_sun(t):
    a = 2 * math.pi * t / 5900  # the field turns over the orbit
    b = np.array([math.cos(a), math.sin(a), 0.5 * math.sin(2 * a)])
    return b / np.linalg.norm(b), np.array([0.2, 0.9, 0.39]) / np.linalg.norm([0.2, 0.9, 0.39])


def run_filter(q_start, use_sun=True, seconds=900, noise=(0.005, 0.015)):
    q0, w0 = random_q(), np.array([1 / 7000, 1 / 6000, 1 / 5000])
    ekf = Mekf(EkfConfig(sigma_field=noise[0], sigma_sun=noise[1]))
    ekf.initialise(q_start(q0))
    errors, eig_min = [deg(ekf.q, q0)], []  # errors[0]: before any measurement
    w_true = w0
    for t, (q, w) in enumerate(simulate_truth(q0, w0, seconds)):
        w_true = w
        if t:
            ekf.predict(1.0)
        b, s = field_and_sun(t)
        a = attitude_matrix(q)
        bm = a @ b + RNG.normal(0, noise[0], 3)
        sm = a @ s + RNG.normal(0, noise[1], 3)
        ekf.update(bm, b, sm if use_sun else None, s if use_sun else None)
        errors.append(deg(ekf.q, q))
        eig_min.append(float(np.min(np.linalg.eigvalsh(ekf.p))))
        assert np.allclose(ekf.p, ekf.p.T)
    return ekf, np.array(errors), np.array(eig_min), w_true


def test_ekf_converges_from_90_degrees_and_keeps_p_positive_definite():
    ekf, errors, eig_min, _ = run_filter(
        lambda q: multiply(from_axis_angle(np.array([1.0, -2.0, 0.5]), math.radians(90)), q)
    )
    assert errors[0] > 80 and errors[-100:].max() < 1.0
    assert np.all(eig_min > 0)


def test_ekf_converges_from_180_degrees_using_the_large_angle_update():
    ekf, errors, _, _ = run_filter(
        lambda q: multiply(from_axis_angle(np.array([0.3, 1.0, -0.2]), math.pi), q)
    )
    assert errors[0] > 170 and errors[-100:].max() < 1.0
    assert ekf.large_angle_updates + ekf.reinflations > 0


def test_ekf_estimates_the_rate():
    ekf, _, _, w_true = run_filter(lambda q: q, seconds=1500)
    assert np.linalg.norm(ekf.w - w_true) < 2e-5


def test_sun_rows_are_dropped_and_the_rotation_about_the_field_stays_uncertain():
    ekf = Mekf()
    ekf.initialise(np.array([0, 0, 0, 1.0]), p0_attitude=0.01)
    b = np.array([0.0, 0.0, 1.0])
    ekf.update(b, b)  # field only: H has three rows
    p = ekf.p[:3, :3]
    assert p[2, 2] > 0.9 * 0.01  # about the field nothing is learnt
    assert p[0, 0] < 0.5 * 0.01 and p[1, 1] < 0.5 * 0.01


def test_known_magnetorquer_torque_is_used_in_the_propagation():
    ekf = Mekf()
    ekf.initialise(np.array([0, 0, 0, 1.0]), np.zeros(3))
    ekf.predict(1.0, np.array([0.0, 0.0, 2e-6]))
    expected = np.linalg.inv(INERTIA_SCB) @ np.array([0.0, 0.0, 2e-6])
    assert np.allclose(ekf.w, expected, rtol=1e-3)


def test_the_residual_dipole_is_only_learnt_once_the_filter_has_converged():
    """Before convergence the dipole is a consider state: residuals of a wrong attitude
    are not taken for torque (the estimate and its variance stay), after it they are."""
    field = 30e-6 * np.array([0.6, 0.0, 0.8])

    def filter_after(steps: int, start: np.ndarray) -> Mekf:
        ekf = Mekf(EkfConfig(estimate_residual_dipole=True))
        ekf.initialise(start, np.zeros(3))
        b, s = field / np.linalg.norm(field), np.array([0.0, 1.0, 0.0])
        for _ in range(steps):  # the truth: at rest at the identity, no torque
            ekf.predict(1.0, None, field)
            ekf.update(b, b, s, s)
        return ekf

    wrong = from_axis_angle(np.array([1.0, 1.0, 0.0]), math.radians(120))
    far = filter_after(5, wrong)
    assert not far.converged()
    assert np.all(far.m == 0.0)
    assert np.allclose(far.p[6:9, 6:9], np.eye(3) * EkfConfig().p0_residual_dipole, rtol=1e-6)
    near = filter_after(120, np.array([0.0, 0.0, 0.0, 1.0]))
    assert near.converged()
    before = near.m.copy()
    near.predict(1.0, None, field)
    tilted = attitude_matrix(from_axis_angle(np.array([0.0, 1.0, 0.0]), math.radians(0.5)))
    b = field / np.linalg.norm(field)
    near.update(tilted @ b, b, tilted @ np.array([0.0, 1.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    assert np.linalg.norm(near.m - before) > 0.0


def test_the_solar_pressure_on_a_box_has_no_moment_about_its_centre():
    """The flight software books the solar pressure's torque as ``F × d``: the faces'
    forces, summed face by face about the centre of mass at ``d``, give exactly that for any
    box, reflectivity and Sun. An absorbing cube's force is ``−P A ‖ŝ‖₁ ŝ``."""
    rng = np.random.default_rng(3)
    for size, specular in (((0.1,) * 3, 0.0), ((0.3, 0.1, 0.2), 0.4)):
        box = Box(size, specular)
        half = np.asarray(size) / 2
        for _ in range(20):
            s = rng.normal(size=3)
            s /= np.linalg.norm(s)
            c = np.maximum(FACE_NORMALS @ s, 0.0)
            faces = (
                -1.0
                * (box.areas * c)[:, None]
                * ((1 - specular) * s + 2 * specular * c[:, None] * FACE_NORMALS)
            )
            d = rng.normal(0, 0.005, 3)
            by_face = np.cross(FACE_NORMALS * half - d, faces).sum(axis=0)
            force = box.solar_radiation_force(s, 1.0)
            assert np.allclose(force, faces.sum(axis=0), rtol=1e-12, atol=0)
            assert np.allclose(np.cross(force, d), by_face, rtol=1e-9, atol=1e-18)
            if specular == 0.0:
                assert np.allclose(force, -0.01 * np.abs(s).sum() * s, rtol=1e-12, atol=0)


def test_the_drag_on_a_box_has_no_moment_about_its_centre_and_enters_the_known_torque():
    """Drag on the faces facing the flow, ``−½ ρ C_D v² A_i c_i v̂`` at each face's centre:
    summed face by face about a centre of mass at ``d`` it is ``F × d``, as the solar
    pressure's. With ``drag_density_kg_m3`` set, the ADS books that torque and the force,
    in eclipse too; at the default 0 it books neither."""
    from flightsw.ads.dynamics import DRAG_COEFFICIENT

    rng = np.random.default_rng(5)
    for size in ((0.1,) * 3, (0.3, 0.1, 0.2)):
        box = Box(size)
        half = np.asarray(size) / 2
        for _ in range(20):
            v = rng.normal(size=3) * 7500.0
            v_hat = v / np.linalg.norm(v)
            c = np.maximum(FACE_NORMALS @ v_hat, 0.0)
            q = 0.5 * 3e-14 * DRAG_COEFFICIENT * float(v @ v)
            faces = -q * (box.areas * c)[:, None] * v_hat[None, :]
            d = rng.normal(0, 0.005, 3)
            by_face = np.cross(FACE_NORMALS * half - d, faces).sum(axis=0)
            force = box.aerodynamic_force(v, 3e-14)
            assert np.allclose(force, faces.sum(axis=0), rtol=1e-12, atol=0)
            assert np.allclose(np.cross(force, d), by_face, rtol=1e-9, atol=1e-20)
    assert not box.aerodynamic_force(np.array([7500.0, 0, 0]), 0.0).any()
    with pytest.raises(ConfigError, match="drag_density_kg_m3"):
        ProcessingConfig(drag_density_kg_m3=-1e-14)

    # The ADS: the same housekeeping ticked with and without a density; what reaches the
    # selector differs by the drag force and its torque about ground's centre of mass.
    from fakes.simbus import emulated_board
    from flightsw.ads.models.orbit import Orbit
    from flightsw.ads.pipeline import AttitudeDetermination
    from flightsw.config import DEFAULT_TLE

    com = (0.002, -0.003, 0.004)
    board, orbit = emulated_board(), Orbit.from_tle(*DEFAULT_TLE)
    known: dict[float, list] = {0.0: [], 3e-14: []}
    ads = {}
    for rho in known:
        ads[rho] = AttitudeDetermination(
            ProcessingConfig(plausibility=False, centre_of_mass_m=com, drag_density_kg_m3=rho),
            Orbit.from_tle(*DEFAULT_TLE),
        )
        step = ads[rho].selector.step

        def spy(t, dt, obs, inputs, step=step, rho=rho):
            known[rho].append(inputs)
            return step(t, dt, obs, inputs)

        ads[rho].selector.step = spy
    for k in range(4):
        board.advance_to(3.0 + k)
        hk = board.firmware.housekeeping()
        for rho in known:
            ads[rho].tick(orbit.epoch_unix + k, hk)
    with_drag = [i for i in known[3e-14] if i.surface_force_n is not None]
    assert with_drag, "a believed attitude within four ticks"
    for without, drag in zip(known[0.0][-len(with_drag) :], with_drag, strict=True):
        srp = without.surface_force_n if without.surface_force_n is not None else np.zeros(3)
        force = drag.surface_force_n - srp
        assert 1e-9 < np.linalg.norm(force) < 1e-6  # N: a cube's drag at 700 km
        assert np.allclose(
            drag.torque_body_nm - without.torque_body_nm, np.cross(force, com), rtol=1e-6
        )


def test_the_ekf_finds_the_centre_of_mass_the_solar_pressure_turns_the_body_about():
    """A body whose centre of mass is 5 mm off its centre, turned by the solar pressure (as
    much torque as the gravity gradient): the filter that estimates the offset, with the
    force of its own absorbing-box model (the truth's faces also reflect), finds it; its
    prediction over a minute without measurements then stays on the truth, where one that
    does not know the offset has drifted."""
    d_true = np.array([0.002, -0.003, 0.004])
    j, ji = as_lists(INERTIA_SCB), as_lists(np.linalg.inv(INERTIA_SCB))
    sun = np.array([0.2, 0.9, 0.39]) / np.linalg.norm([0.2, 0.9, 0.39])
    rng = np.random.default_rng(7)
    q, w = random_q(rng), np.array([1 / 700, 1 / 600, 1 / 500])
    filters = {}
    for estimate in (True, False):
        f = Mekf(EkfConfig(sigma_field=0.003, sigma_sun=0.003, estimate_centre_of_mass=estimate))
        f.initialise(q, w, p0_attitude=1e-4)
        filters[estimate] = f

    reflecting, absorbing = Box((0.1,) * 3, 0.1), Box((0.1,) * 3, 0.0)

    def advance(q, w, t, measure):
        truth = reflecting.solar_radiation_force(attitude_matrix(q) @ sun, SOLAR_PRESSURE_N_M2)
        q, w = rk4_step(q, w, np.cross(truth, d_true), 1.0, j, ji)
        q, w = np.array(q), np.array(w)
        for f in filters.values():
            force = absorbing.solar_radiation_force(attitude_matrix(f.q) @ sun, SOLAR_PRESSURE_N_M2)
            f.predict(1.0, None, None, force)
            if measure:
                a = attitude_matrix(q)
                b, _ = field_and_sun(t)
                f.update(a @ b + rng.normal(0, 0.001, 3), b, a @ sun + rng.normal(0, 0.001, 3), sun)
        return q, w

    for t in range(3000):
        q, w = advance(q, w, t, True)
    learnt = filters[True]
    assert learnt.settled and np.linalg.norm(learnt.d - d_true) < 0.5e-3
    assert np.all(filters[False].d == 0.0)
    for t in range(3000, 3060):
        q, w = advance(q, w, t, False)
    kept, drifted = deg(filters[True].q, q), deg(filters[False].q, q)
    print(f"\ncentre of mass {learnt.d * 1e3} mm; a minute unmeasured: {kept:.4f}°, {drifted:.4f}°")
    assert kept < 0.5 * drifted


# --- selector (§3.5) --------------------------------------------------------------------------


def test_primary_operation_initialises_the_ekf_from_the_first_deterministic_solution():
    sel = Selector()
    q = random_q()
    a = attitude_matrix(q)
    b, s = field_and_sun(0)
    assert sel.step(0.0, 1.0, Observations(a @ b, b, None, None, eclipse=True)).source == "none"
    est = sel.step(1.0, 1.0, Observations(a @ b, b, a @ s, s, eclipse=False))
    assert est.source == "ekf" and deg(est.q, q) < 0.1
    assert sel.switches[0].event == "ekf from deterministic"


def test_primary_operation_falls_back_to_the_default_attitude_after_5_minutes():
    sel = Selector(SelectorConfig(default_after_s=300))
    b, _ = field_and_sun(0)
    for t in range(301):
        est = sel.step(float(t), 1.0, Observations(b, b, None, None, eclipse=True))
    assert est.source == "ekf"
    assert (
        sel.switches[-1].event == "ekf from default attitude" and "300 s" in sel.switches[-1].cause
    )


def test_primary_operation_reinitialises_after_30_minutes_not_converged_at_next_sunlight():
    sel = Selector(SelectorConfig(reinitialise_after_s=1800))
    q = random_q()
    a = attitude_matrix(q)
    b, s = field_and_sun(0)
    sel.step(0.0, 1.0, Observations(a @ b, b, a @ s, s, eclipse=False))
    rng = np.random.default_rng(5)
    t = 1.0
    while t < 1800 + 100:  # garbage field data keep the filter from converging, in eclipse
        junk = rng.normal(size=3)
        sel.step(t, 1.0, Observations(junk / np.linalg.norm(junk), b, None, None, eclipse=True))
        t += 1
    events = [s.event for s in sel.switches]
    assert events == ["ekf from deterministic", "re-initialisation requested"]
    est = sel.step(t, 1.0, Observations(a @ b, b, a @ s, s, eclipse=False))  # back in sunlight
    assert sel.switches[-1].cause == "re-initialisation after non-convergence"
    assert deg(est.q, q) < 1.0


def test_secondary_operation_gives_the_deterministic_solution_only():
    sel = Selector(SelectorConfig(operation=Operation.SECONDARY))
    q = random_q()
    a = attitude_matrix(q)
    b, s = field_and_sun(0)
    est = sel.step(0.0, 1.0, Observations(a @ b, b, a @ s, s, eclipse=False))
    assert est.source == "deterministic" and not sel.ekf.initialised
    est = sel.step(1.0, 1.0, Observations(a @ b, b, None, None, eclipse=True))
    assert est.source == "held" and est.deterministic_held


def test_tertiary_operation_runs_the_ekf_from_the_default_attitude():
    sel = Selector(SelectorConfig(operation=Operation.TERTIARY, default_attitude=(0, 0, 1, 0)))
    b, s = field_and_sun(0)
    est = sel.step(0.0, 1.0, Observations(b, b, s, s, eclipse=False))
    assert est.source == "ekf" and sel.switches[0].cause == "tertiary operation"


# --- the scenario command ---------------------------------------------------------------------


def test_adcs_sim_ts5_3c_writes_the_documented_json(tmp_path):
    out = tmp_path / "r.json"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.cli",
            "sim",
            "ts5.3c",
            "--duration",
            "300",
            "--json",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stderr
    data = json.loads(out.read_text())
    for key in (
        "scenario",
        "duration_s",
        "wall_s",
        "attitude_error_deg",
        "convergence_time_s",
        "rate_error_deg_s",
        "collinear_s",
        "operation_switches",
    ):
        assert key in data
    assert set(data["attitude_error_deg"]) == {"all", "sunlit", "eclipse"}
    assert data["window"]["from_s"] == 600.0
    assert set(data["after_convergence"]["attitude_error_deg"]) == {"all", "sunlit", "eclipse"}
    assert data["operation_switches"][0][1] == "ekf from deterministic"
    assert data["convergence_time_s"] is not None and data["convergence_time_s"] < 300


def test_a_default_start_runs_a_bank_of_24_hypotheses_and_keeps_the_right_one():
    sel = Selector(
        SelectorConfig(
            operation=Operation.TERTIARY, acquisition_s=600, default_attitude=(0.0, 0.0, 0.0, 1.0)
        )
    )
    q0 = from_axis_angle(np.array([0.2, 0.1, 1.0]), math.radians(170))  # far from the default
    w0 = np.array([1 / 7000, 1 / 6000, 1 / 5000])
    for t, (q, _w) in enumerate(simulate_truth(q0, w0, 900)):
        b, _ = field_and_sun(t)
        measured = attitude_matrix(q) @ b + RNG.normal(0, 0.005, 3)
        est = sel.step(float(t), 1.0, Observations(measured, b, None, None, eclipse=True))
    assert [s.event for s in sel.switches] == ["ekf from default attitude", "acquisition decided"]
    assert deg(est.q, q) < 5.0


def test_the_albedo_scale_learns_only_at_a_converged_attitude_and_finds_the_brighter_earth(
    monkeypatch,
):
    """TS5.3a's start, 180° off: while the filter is wrong the shaded faces are not
    compared with the model (the scale stays 1); once it has converged the scale finds the
    truth's reflectivity 0.35 against the model's 0.30."""
    from tools.sim import ts5

    result_scale = []

    class Recording(ts5.AttitudeDetermination):
        def tick(self, *args, **kwargs):
            out = super().tick(*args, **kwargs)
            result_scale.append((self.albedo_scale.scale, self.selector.filter_converged))
            return out

    monkeypatch.setattr(ts5, "AttitudeDetermination", Recording)
    ts5.ts5_3a(seed=0, duration=400)
    scales = np.array([s for s, _ in result_scale])
    settled = np.array([ok for _, ok in result_scale])
    first = int(np.argmax(settled))
    assert settled.any() and first > 100  # converging from 180° takes a while
    assert np.all(scales[: first + 1] == 1.0)
    assert 1.05 < scales[-1] < 1.25  # 0.35 / 0.30 = 1.17, seen through the cosine error


def test_the_figures_are_over_a_fixed_window_that_a_late_excursion_cannot_move():
    """A 7° excursion at 3000 s of a run that converged at once: the fixed window (from
    600 s) reports it in its maximum and its share of samples above 5°; the old window,
    after the last sample at or above 5°, starts after it and could not."""
    from tools.sim import ts5

    t = ts5.START + np.arange(0.0, 4000.0)
    err = np.full(len(t), 1.0)
    err[3000:3010] = 7.0
    out = ts5.summarise(
        "x", 4000.0, 0.0, t, err, np.ones(len(t), bool), np.zeros(len(t)), [], 0.0, None
    )
    fixed = out["attitude_error_deg"]["all"]
    assert fixed["max"] == 7.0 and fixed["fraction_above_5_deg"] == pytest.approx(10 / 3400)
    assert out["window"]["samples"] == 3400
    assert out["convergence_time_s"] == 3010.0  # reported apart, not the window's start
    assert out["after_convergence"]["attitude_error_deg"]["all"]["max"] == 1.0


def test_the_first_fix_window_starts_where_the_ads_says_it_knows_its_attitude():
    """A guess 180° off from 300 s (a filter from the default attitude in eclipse), the
    first fix at 1500 s, 1° after it: the window from the first fix starts at 1500 s and
    shows 1°; the maximum after the first estimate keeps the guess's 180°, and the fixed
    600 s window keeps it too."""
    from tools.sim import ts5

    t = ts5.START + np.arange(300.0, 4000.0)
    err = np.where(t - ts5.START < 1500.0, 180.0, 1.0)
    out = ts5.summarise(
        "x",
        4000.0,
        0.0,
        t,
        err,
        np.ones(len(t), bool),
        np.zeros(len(t)),
        [],
        0.0,
        ts5.START + 1500.0,
        first_estimate=ts5.START + 300.0,
    )
    assert out["after_first_fix"]["window"]["from_s"] == 1500.0
    assert out["after_first_fix"]["attitude_error_deg"]["all"]["max"] == 1.0
    assert out["max_error_after_first_fix_deg"] == 1.0
    assert out["max_error_after_first_estimate_deg"] == 180.0
    assert out["attitude_error_deg"]["all"]["max"] == 180.0


def test_the_inertia_s_rigidity_shortcut_never_passes_what_the_eigenvalues_refuse():
    """``_surely_rigid`` (Gershgorin's discs) may leave a doubtful inertia to the
    eigen-decomposition, but never accepts one whose moments are not a rigid body's
    (positive, each below the sum of the other two); the design's it accepts outright."""
    from flightsw.ads.ekf import _surely_rigid
    from flightsw.vec import SYMMETRIC_UNITS

    def rigid(j: np.ndarray) -> bool:
        moments = np.linalg.eigvalsh(j)
        return bool(moments.min() > 0 and 2 * moments.max() < moments.sum())

    rng = np.random.default_rng(7)
    scale = float(np.trace(INERTIA_SCB)) / 3
    accepted = refused = 0
    for _ in range(4000):
        delta = rng.uniform(-0.6, 0.6, 6) * rng.choice([0.05, 0.3, 1.0])
        j = INERTIA_SCB + scale * np.einsum("k,kij->ij", delta, SYMMETRIC_UNITS)
        if _surely_rigid(j):
            accepted += 1
            assert rigid(j)
        refused += not rigid(j)
    assert accepted > 1000 and refused > 100  # both kinds were drawn
    assert _surely_rigid(INERTIA_SCB)
    for moments in ([1.0, 1.0, 2.0], [1.0, 1.0, 2.0 - 1e-12], [1.0, 2.0, -1.0]):
        assert not _surely_rigid(np.diag(moments))
