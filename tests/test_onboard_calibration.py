"""The on-board calibrations (#28): the magnetometer from the field strength alone, the sun
sensors' gains against the believed attitude, the inertia as EKF states."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest

from fakes.world.dynamics import RigidBody
from fakes.world.vec import body_from_inertial
from flightsw.ads.ekf import EkfConfig, Mekf
from flightsw.ads.magcal import MagnetometerCalibration, solve
from flightsw.ads.models.albedo import SunSensorGains
from flightsw.ads.quaternion import angle_between, attitude_matrix, from_axis_angle, multiply
from hal.icd import board as hw

D_TRUE = np.array([[0.02, 0.005, -0.003], [0.005, -0.015, 0.004], [-0.003, 0.004, 0.01]])
BIAS_TRUE = np.array([8e-7, -5e-7, 3e-7])


def readings(n: int, rng, d=D_TRUE, bias=BIAS_TRUE, spread: bool = True):
    out, strength = [], []
    for k in range(n):
        h = rng.normal(size=3) if spread else np.array([1.0, 0.2, 0.1]) + 0.001 * rng.normal(size=3)
        h *= 30e-6 * (1 + 0.3 * math.sin(k / 900)) / np.linalg.norm(h)
        out.append((np.eye(3) + d) @ h + bias + rng.normal(0, 50e-9, 3))
        strength.append(float(np.linalg.norm(h)) + rng.normal(0, 100e-9))
    return np.array(out), np.array(strength)


def test_bias_scale_and_non_orthogonality_are_found_from_the_strength_alone():
    b, h = readings(6000, np.random.default_rng(1))
    cal = MagnetometerCalibration()
    for bk, hk in zip(b, h, strict=True):
        cal.add(bk, hk)
    s = cal.solution
    assert s is not None and cal.rejected == 0
    assert np.linalg.norm(s.bias_t - BIAS_TRUE) < 30e-9  # of 1 µT
    assert np.max(np.abs(s.d - D_TRUE)) < 1e-3  # of 2 %
    assert s.residual_rms_t < 0.2 * s.uncorrected_rms_t
    corrected = s.apply(b)
    truth = np.linalg.solve(np.eye(3) + D_TRUE, (b - BIAS_TRUE).T).T
    assert np.max(np.linalg.norm(corrected - truth, axis=1)) < 60e-9


def test_a_sensor_already_good_to_the_models_error_is_left_alone():
    b, h = readings(6000, np.random.default_rng(2), d=np.zeros((3, 3)), bias=np.zeros(3))
    cal = MagnetometerCalibration()
    for bk, hk in zip(b, h, strict=True):
        cal.add(bk, hk)
    assert cal.solution is None and cal.rejected > 0
    assert np.array_equal(cal.apply(b[0]), b[0])  # passes through


def test_a_field_seen_from_one_direction_only_is_refused():
    b, h = readings(6000, np.random.default_rng(3), spread=False)
    _, condition = solve(b, h)
    assert condition > 1e4
    cal = MagnetometerCalibration()
    for bk, hk in zip(b, h, strict=True):
        cal.add(bk, hk)
    assert cal.solution is None


def test_a_short_arc_is_calibrated_towards_the_prior_not_into_a_wild_bias():
    """Ten minutes of samples, the field turning 120° in the body: the samples alone trade
    bias for scale into tens of µT; with the prior (±1 µT, ±2 %) the early solution is
    taken and is nearer the truth than no calibration."""
    rng = np.random.default_rng(1)
    b, h = [], []
    for k in range(600):
        a = k / 600 * math.radians(120)
        field = np.array([math.cos(a), math.sin(a), 0.3 * math.sin(2 * a)])
        field *= 30e-6 * (1 + 0.3 * math.sin(k / 300)) / np.linalg.norm(field)
        b.append((np.eye(3) + D_TRUE) @ field + BIAS_TRUE + rng.normal(0, 50e-9, 3))
        h.append(float(np.linalg.norm(field)) + rng.normal(0, 150e-9))
    alone, _ = solve(np.array(b), np.array(h))
    assert np.linalg.norm(alone[:3] - BIAS_TRUE) > 10e-6
    cal = MagnetometerCalibration()
    for bk, hk in zip(b, h, strict=True):
        cal.add(bk, hk)
    assert cal.solution is not None
    assert np.linalg.norm(cal.solution.bias_t - BIAS_TRUE) < 0.6 * np.linalg.norm(BIAS_TRUE)


def test_non_finite_readings_are_not_learnt_from():
    cal = MagnetometerCalibration(min_samples=1, solve_every=1)
    cal.add(np.array([np.nan, 0.0, 1e-5]), 3e-5)
    cal.add(np.array([1e-5, 0.0, 1e-5]), float("inf"))
    assert len(cal._b) == 0


def test_sun_sensor_gains_are_learnt_near_each_normal():
    rng = np.random.default_rng(4)
    truth = np.array([0.96, 1.03, 1.0, 0.98, 1.04, 1.05])
    gains = SunSensorGains()
    full = 1.2e-3
    a = math.radians(2.6)
    for _ in range(20000):
        s = rng.normal(size=3)
        s /= np.linalg.norm(s)
        cos = hw.SUN_SENSOR_NORMALS_SCB @ s
        theta = np.arccos(np.clip(cos, -1, 1))
        measured = truth * full * np.maximum(np.cos(theta + a * np.sin(2 * theta)), 0.0)
        gains.update(measured * (1 + rng.normal(0, 0.003, 6)), s, None, full, 2.6, 1.0)
    assert np.max(np.abs(gains.gains - truth)) < 0.005
    assert np.allclose(gains.apply(truth * full), full, rtol=0.005)


def test_one_bad_first_sample_does_not_make_a_face_s_gain():
    """The gain is the fit of all the samples seen, not the first one low-passed: a face
    first seen at a wrong attitude (here 20 % low), then right for 300 s, reads its true
    gain to 0.2 %."""
    gains = SunSensorGains()
    full, s = 1.2e-3, np.array([-1.0, 0.0, 0.0])  # face 1 (-x) faces the Sun
    cos = hw.SUN_SENSOR_NORMALS_SCB @ s
    theta = np.arccos(np.clip(cos, -1, 1))
    true = full * np.maximum(np.cos(theta + math.radians(2.6) * np.sin(2 * theta)), 0.0)
    gains.update(0.8 * true, s, None, full, 2.6, 1.0)
    for _ in range(300):
        gains.update(true, s, None, full, 2.6, 1.0)
    assert abs(gains.gains[1] - 1.0) < 0.002


def test_fresh_gains_are_one_until_a_face_has_been_seen():
    gains = SunSensorGains()
    gains.update(np.full(6, 1e-3), np.array([1.0, 0.0, 0.0]), None, 1.2e-3, 2.6, 1.0)
    assert np.array_equal(gains.gains, np.ones(6))


def test_inertia_states_learn_an_inertia_ten_percent_off_and_keep_the_attitude():
    """A satellite 10 % off its design inertia, tumbling under a known dipole torque, seen
    only through two noisy directions: with the inertia states the filter learns the
    inertia and the attitude error stays well below the filter's without them."""
    design = np.diag([2.0e-3, 2.1e-3, 1.9e-3])
    true_j = design @ np.diag([1.10, 0.92, 1.05])
    true_j[0, 1] = true_j[1, 0] = 1e-4
    dipole = np.array([4e-3, -3e-3, 2e-3])
    errors = {}
    for estimate in (False, True):
        body = RigidBody([0.1, 0.2, 0.3, 0.9], [0.002, -0.003, 0.001], true_j)
        ekf = Mekf(
            EkfConfig(estimate_inertia=estimate, q_rate=1e-14, sigma_field=0.01, sigma_sun=0.01),
            inertia=design,
        )
        ekf.initialise(body.q, body.w, p0_attitude=1e-4)
        noise = np.random.default_rng(6)
        worst = 0.0
        for k in range(4000):
            t = k * 1.0
            b_eci = np.array([math.cos(t / 900), math.sin(t / 900), 0.5]) * 3e-5
            s_eci = np.array([0.3, -0.8, 0.52])
            s_eci /= np.linalg.norm(s_eci)
            a = body_from_inertial(body.q)
            b_body = a @ b_eci
            body.step(1.0, np.cross(dipole, b_body))
            ekf.predict(1.0, np.cross(dipole, b_body), b_body)
            a = body_from_inertial(body.q)
            meas_b = a @ b_eci / np.linalg.norm(b_eci) + noise.normal(0, 0.01, 3)
            use_sun = (k // 1500) % 2 == 0  # an "eclipse" every other 1500 s
            meas_s = a @ s_eci + noise.normal(0, 0.01, 3) if use_sun else None
            ekf.update(meas_b, b_eci, meas_s, s_eci if use_sun else None)
            if k > 2000:
                worst = max(worst, math.degrees(angle_between(ekf.q, body.q)))
        errors[estimate] = worst
        if estimate:
            learnt = np.linalg.norm(ekf.inertia - true_j) / np.linalg.norm(design - true_j)
    print(
        f"\nworst error after 2000 s: fixed inertia {errors[False]:.2f}°, "
        f"states {errors[True]:.2f}°"
    )
    assert learnt < 0.5  # at least half of the inertia's error learnt
    assert errors[True] < 0.5 * errors[False]


def test_the_inertia_is_not_learnt_until_the_filter_has_been_settled_for_a_while():
    """Just after it settles, a filter's rates are still off by tenths of a degree per
    second, and Euler's gyroscopic term would take that for an inertia error: TS5.3c
    seed 15 drove its inertia states to the ±50 % clip within a minute of acquisition.
    The inertia learns only after ``learn_after_settled_s`` settled updates in a row; the
    residual dipole learns from the first settled one."""
    design = np.diag([2.0e-3, 2.1e-3, 1.9e-3])
    true_j = design @ np.diag([1.10, 0.92, 1.05])
    dipole = np.array([4e-3, -3e-3, 2e-3])
    config = EkfConfig(
        estimate_inertia=True,
        estimate_residual_dipole=True,
        p0_residual_dipole=1e-5,
        sigma_field=0.01,
        sigma_sun=0.01,
        learn_after_settled_s=200,
    )
    body = RigidBody([0.1, 0.2, 0.3, 0.9], [0.002, -0.003, 0.001], true_j)
    ekf = Mekf(config, inertia=design)
    ekf.initialise(body.q, body.w, p0_attitude=1e-4)
    noise = np.random.default_rng(6)
    s_eci = np.array([0.3, -0.8, 0.52]) / np.linalg.norm([0.3, -0.8, 0.52])
    settled_in_a_row, delta_at, dipole_moved_at = 0, {}, None
    for k in range(600):
        b_eci = np.array([math.cos(k / 900), math.sin(k / 900), 0.5]) * 3e-5
        b_body = body_from_inertial(body.q) @ b_eci
        body.step(1.0, np.cross(dipole, b_body))
        ekf.predict(1.0, None, b_body)
        a = body_from_inertial(body.q)
        meas_b = a @ b_eci / np.linalg.norm(b_eci) + noise.normal(0, 0.01, 3)
        ekf.update(meas_b, b_eci, a @ s_eci + noise.normal(0, 0.01, 3), s_eci)
        settled_in_a_row = settled_in_a_row + 1 if ekf.settled else 0
        delta_at[settled_in_a_row] = ekf.delta.copy()
        if dipole_moved_at is None and np.any(ekf.m != 0):
            dipole_moved_at = settled_in_a_row
    assert settled_in_a_row > 300, "the filter should have settled and stayed so"
    assert np.all(delta_at[200] == 0.0)  # nothing learnt of the inertia before the gate
    assert np.any(delta_at[300] != 0.0)  # and learnt after it
    assert dipole_moved_at is not None and dipole_moved_at < 50


def _rotation(phi: np.ndarray) -> np.ndarray:
    """The magnetometer's axes turned by the small rotation ``phi`` (rad): ``exp(−[φ×])``,
    which is ``I − [φ×]`` to first order (the filter's model)."""
    angle = float(np.linalg.norm(phi))
    return attitude_matrix(from_axis_angle(phi / angle, angle))


def test_the_magnetometer_s_mounting_rotation_is_learnt_in_sunlight_and_flies_the_eclipse():
    """A magnetometer mounted 1.2° turned against the body (the part of a misalignment no
    attitude-independent calibration can see): 3,000 s with the Sun, then a 2,000 s
    eclipse on the magnetometer alone. With the alignment states the filter learns the
    rotation in sunlight to within a sixth, and the eclipse flies at a fraction of the
    error of the filter without them, which carries the mounting as attitude error. The
    rotation stays out of the filter until ``align_after_sunlit_s`` settled sunlit updates."""
    phi_true = np.radians([0.6, -0.8, 0.65])
    mounting = _rotation(phi_true)
    eclipse_rms, learnt = {}, None
    for estimate in (False, True):
        body = RigidBody(
            [0.1, 0.2, 0.3, 0.9], [0.002, -0.003, 0.001], np.diag([2e-3, 2.1e-3, 1.9e-3])
        )
        config = EkfConfig(
            estimate_mag_alignment=estimate,
            sigma_field=0.005,
            sigma_sun=0.005,
            q_rate=1e-14,
            align_after_sunlit_s=500,
        )
        ekf = Mekf(config, inertia=np.diag([2e-3, 2.1e-3, 1.9e-3]))
        ekf.initialise(body.q, body.w, p0_attitude=1e-4)
        noise = np.random.default_rng(8)
        s_eci = np.array([0.3, -0.8, 0.52]) / np.linalg.norm([0.3, -0.8, 0.52])
        errors = []
        for k in range(5000):
            t = float(k)
            b_eci = np.array([math.cos(t / 700), math.sin(t / 700), 0.6 * math.cos(t / 1900)])
            body.step(1.0, np.zeros(3))
            ekf.predict(1.0, np.zeros(3), None)
            a = body_from_inertial(body.q)
            meas_b = mounting @ (a @ b_eci / np.linalg.norm(b_eci)) + noise.normal(0, 0.005, 3)
            lit = k < 3000
            meas_s = a @ s_eci + noise.normal(0, 0.005, 3) if lit else None
            ekf.update(meas_b, b_eci, meas_s, s_eci if lit else None)
            if estimate and k == 400:  # not yet let in: held at zero
                assert not ekf.aligning and np.array_equal(ekf.phi, np.zeros(3))
            if estimate and k == 2999:  # the end of the sunlit arc
                learnt = math.degrees(float(np.linalg.norm(ekf.phi - phi_true)))
            if not lit:
                errors.append(math.degrees(angle_between(ekf.q, body.q)))
        eclipse_rms[estimate] = math.sqrt(np.mean(np.square(errors)))
        assert ekf.aligning == estimate
    print(
        f"\neclipse RMS: without {eclipse_rms[False]:.2f}°, with {eclipse_rms[True]:.2f}°; "
        f"rotation learnt to {learnt:.3f}°"
    )
    assert learnt < 0.2  # of 1.2°
    assert eclipse_rms[False] > 0.8  # the mounting, as attitude error
    assert eclipse_rms[True] < 0.3 * eclipse_rms[False]


def test_a_model_error_that_lasts_minutes_is_not_fitted_as_a_magnetometer_bias():
    """The on-board model's strength is off by a crustal-sized error that lasts minutes
    along the track (200 and 120 nT waves of 700 and 260 s) while a magnetometer with a
    1.1 µT bias turns through a modest arc. Counted as 1,500 independent samples, the fit
    takes the model's error for bias (≈ 0.9 µT wrong, worse than no calibration's
    direction error); weighed as the few hundred-sample stretches it is, the prior holds
    the bias to within a quarter of that."""

    def bias_error_nt(correlated_samples: int) -> float:
        noise = np.random.default_rng(1)
        cal = MagnetometerCalibration(correlated_samples=correlated_samples)
        bias = np.array([0.8e-6, -0.1e-6, -0.75e-6])
        for k in range(1500):
            azimuth, elevation = (
                math.radians(240.0) * k / 1500,
                math.radians(50) * math.sin(k / 250),
            )
            d = np.array(
                [
                    math.cos(azimuth) * math.cos(elevation),
                    math.sin(azimuth) * math.cos(elevation),
                    math.sin(elevation),
                ]
            )
            strength = 30e-6 + 5e-6 * math.sin(k / 900)
            model = (
                strength
                + 200e-9 * math.sin(2 * math.pi * k / 700)
                + 120e-9 * math.sin(2 * math.pi * k / 260 + 1)
            )
            cal.add(d * strength + bias + noise.normal(0, 20e-9, 3), model)
        assert cal.solution is not None
        return float(np.linalg.norm(cal.solution.bias_t - bias)) * 1e9

    white, correlated = bias_error_nt(1), bias_error_nt(300)
    print(f"\nbias error: samples as independent {white:.0f} nT, as correlated {correlated:.0f} nT")
    assert white > 600
    assert correlated < 0.3 * white


def _an_attitude_and_its_vectors():
    """An attitude, a field and a sun direction in ECI, and both as the body sees them."""
    q = np.array([0.1, 0.2, 0.3, 0.9]) / np.linalg.norm([0.1, 0.2, 0.3, 0.9])
    b_eci, s_eci = np.array([1.0, 0.2, 0.3]), np.array([0.2, -0.9, 0.4])
    a = attitude_matrix(q)
    b_body, s_body = a @ b_eci / np.linalg.norm(b_eci), a @ s_eci / np.linalg.norm(s_eci)
    return q, b_eci, s_eci, b_body, s_body


def _rate_growth(ekf: Mekf) -> np.ndarray:
    """How much one second's propagation at rest adds to the rates' variances: Q alone."""
    before = np.diag(ekf.p[3:6, 3:6]).copy()
    ekf.predict(1.0)
    return np.diag(ekf.p[3:6, 3:6]) - before


def test_the_rates_are_narrow_only_in_eclipse_once_the_filter_and_its_torques_have_settled():
    """Settled with the Sun out of view and its dipole and inertia learnt, the filter's
    rate noise is only what its states do not carry (``eclipse_torque_nm``); before it
    settles, as one hypothesis of the acquisition, and whenever a sun vector is there to
    follow, it is the loose ``unmodelled_torque_nm``. The pipeline makes both from the
    configured torques."""
    from flightsw.ads.config import ProcessingConfig
    from flightsw.ads.dynamics import PRINCIPAL_INERTIA
    from flightsw.ads.pipeline import build_selector

    config = EkfConfig(q_rate=1e-10, q_rate_eclipse=1e-16, sigma_field=0.01, sigma_sun=0.01)
    ekf = Mekf(config)
    q, b_eci, s_eci, b_body, s_body = _an_attitude_and_its_vectors()

    def rate_growth() -> np.ndarray:
        return _rate_growth(ekf)

    loose, narrow = [1e-10] * 3, [1e-16] * 3
    ekf.initialise(q, np.zeros(3), p0_attitude=1e-4)
    ekf.update(b_body, b_eci)  # the field alone, not settled yet
    assert not ekf.settled
    assert rate_growth() == pytest.approx(loose, rel=1e-6)
    for _ in range(40):
        ekf.update(b_body, b_eci, s_body, s_eci)
    assert ekf.settled
    assert rate_growth() == pytest.approx(loose, rel=1e-6)  # settled, the Sun in view
    ekf.update(b_body, b_eci)  # eclipse
    assert ekf.settled
    assert rate_growth() == pytest.approx(narrow, rel=1e-6)
    # The coils' torque adds its gain error to the narrow noise (the loose one holds it).
    coiled = Mekf(dataclasses.replace(config, coil_gain_sigma=0.03))
    coiled.initialise(q, np.zeros(3), p0_attitude=1e-4)
    for _ in range(40):
        coiled.update(b_body, b_eci, s_body, s_eci)
    coiled.update(b_body, b_eci)
    torque, j_inv = np.array([3e-7, -4e-7, 0.0]), coiled.inertia_inv
    before = np.diag(coiled.p[3:6, 3:6]).copy()
    coiled.predict(1.0, torque, None, None, torque)
    extra = (0.03 * 5e-7) ** 2 * np.diag(j_inv @ j_inv.T)
    assert np.diag(coiled.p[3:6, 3:6]) - before == pytest.approx(1e-16 + extra, rel=1e-3)
    assert extra.min() > 1e3 * 1e-16
    ekf.acquiring = True  # a hypothesis of the acquisition: its parameters do not learn
    assert rate_growth() == pytest.approx(loose, rel=1e-6)
    ekf.acquiring = False
    ekf.update(b_body, b_eci, s_body, s_eci)  # out of eclipse
    assert rate_growth() == pytest.approx(loose, rel=1e-6)

    # With the dipole and the inertia estimated, narrow only once they have learnt.
    ekf = Mekf(dataclasses.replace(config, estimate_residual_dipole=True, estimate_inertia=True))
    ekf.initialise(q, np.zeros(3), p0_attitude=1e-4)
    for _ in range(40):
        ekf.update(b_body, b_eci, s_body, s_eci)
    ekf.update(b_body, b_eci)  # eclipse, settled
    assert ekf.settled and not ekf.eclipse_torques_learnt()
    assert rate_growth() == pytest.approx(loose, rel=1e-6)
    dipole, inertia = ekf.dipole_states, ekf.inertia_states
    ekf.p[dipole, dipole] *= 0.2  # the dipole learnt, the inertia not
    assert not ekf.eclipse_torques_learnt()
    ekf.p[inertia, inertia] *= 0.2
    assert ekf.eclipse_torques_learnt()
    assert rate_growth() == pytest.approx(narrow, rel=1e-6)

    built = build_selector(ProcessingConfig(unmodelled_torque_nm=3e-8, eclipse_torque_nm=3e-9))
    j_min = float(np.min(PRINCIPAL_INERTIA))
    assert built.ekf.config.q_rate == pytest.approx(1e-16 + (3e-8 / j_min) ** 2)
    assert built.ekf.config.q_rate_eclipse == pytest.approx(1e-16 + (3e-9 / j_min) ** 2)
    assert built.ekf.config.coil_gain_sigma == 0.029
    unset = build_selector(ProcessingConfig(eclipse_torque_nm=None)).ekf  # one noise throughout
    assert unset.config.q_rate_eclipse is None
    assert np.array_equal(unset.q_noise_narrow, unset.q_noise)
    unset.initialise(q, np.zeros(3), p0_attitude=1e-4)
    for _ in range(40):
        unset.update(b_body, b_eci, s_body, s_eci)
    unset.update(b_body, b_eci)  # eclipse, settled: no narrow noise, no coils' share either
    for states in (unset.dipole_states, unset.inertia_states):
        unset.p[states, states] *= 0.2  # learnt
    assert unset.eclipse_torques_learnt()
    told = copy.deepcopy(unset)
    unset.predict(1.0, torque, None, None, None)
    told.predict(1.0, torque, None, None, torque)
    assert np.array_equal(told.p, unset.p)


def test_settled_rates_are_narrow_sunlit_or_not_and_an_acquisition_s_winner_reopens_them():
    """``settled_torque_nm``: once settled and not a hypothesis of the acquisition, the
    rates' noise is the narrow one with the Sun in view too, without waiting for the
    parameters (the eclipse rule's wait does not apply); the hypothesis that wins the
    acquisition flew with its torques held out of its covariance, so its rates' covariance
    is opened again to the prior, uncorrelated, when it ends. Without the setting, the
    winner keeps its covariance (every default figure unchanged)."""
    from flightsw.ads.config import ProcessingConfig
    from flightsw.ads.dynamics import PRINCIPAL_INERTIA
    from flightsw.ads.pipeline import build_selector

    config = EkfConfig(
        q_rate=1e-10, q_rate_settled=1e-16, sigma_field=0.01, sigma_sun=0.01,
        estimate_residual_dipole=True, estimate_inertia=True,
    )  # fmt: skip
    ekf = Mekf(config)
    q, b_eci, s_eci, b_body, s_body = _an_attitude_and_its_vectors()

    def rate_growth() -> np.ndarray:
        return _rate_growth(ekf)

    loose, narrow = [1e-10] * 3, [1e-16] * 3
    ekf.initialise(q, np.zeros(3), p0_attitude=1e-4, acquiring=True)
    for _ in range(40):
        ekf.predict(1.0)  # at rest: the updates learn the rate through the propagation
        ekf.update(b_body, b_eci, s_body, s_eci)
    assert ekf.settled and not ekf.eclipse_torques_learnt()
    assert rate_growth() == pytest.approx(loose, rel=1e-6)  # a hypothesis: loose
    settled_p = ekf.p.copy()
    assert np.abs(settled_p[3:6, :3]).max() > 0  # the rates correlated with the attitude
    assert settled_p[3, 3] < 0.1 * config.p0_rate
    ekf.end_acquisition()
    assert np.array_equal(ekf.p[3:6, 3:6], np.eye(3) * config.p0_rate)
    assert not ekf.p[3:6, :3].any() and not ekf.p[:3, 3:6].any()
    assert not ekf.p[3:6, 6:].any() and not ekf.p[6:, 3:6].any()
    assert np.array_equal(ekf.p[:3, :3], settled_p[:3, :3])  # the attitude's kept
    assert np.array_equal(ekf.p[6:, 6:], settled_p[6:, 6:])  # and the parameters'
    assert rate_growth() == pytest.approx(narrow, rel=1e-6)  # settled, the Sun in view
    ekf.update(b_body, b_eci)  # eclipse
    assert rate_growth() == pytest.approx(narrow, rel=1e-6)
    ekf.initialise(q, np.zeros(3), p0_attitude=0.3)  # not settled: loose
    assert rate_growth() == pytest.approx(loose, rel=1e-6)

    plain = Mekf(dataclasses.replace(config, q_rate_settled=None))
    plain.initialise(q, np.zeros(3), p0_attitude=1e-4, acquiring=True)
    for _ in range(40):
        plain.predict(1.0)
        plain.update(b_body, b_eci, s_body, s_eci)
    kept = plain.p.copy()
    plain.end_acquisition()
    assert np.array_equal(plain.p, kept)

    built = build_selector(ProcessingConfig(unmodelled_torque_nm=3e-8, settled_torque_nm=3e-9))
    j_min = float(np.min(PRINCIPAL_INERTIA))
    assert built.ekf.config.q_rate_settled == pytest.approx(1e-16 + (3e-9 / j_min) ** 2)
    assert built.ekf.config.q_rate_eclipse is None
    assert build_selector(ProcessingConfig()).ekf.config.q_rate_settled is None


def test_settled_rates_narrow_only_after_the_filter_has_been_settled_that_long():
    """``settled_torque_after_s``: the rates stay loose until the filter has been settled
    for that many updates in a row (the parameters learn on loose rates first), then
    narrow; a break in settling starts the wait again. The pipeline passes the setting."""
    from flightsw.ads.config import ConfigError, ProcessingConfig
    from flightsw.ads.pipeline import build_selector

    config = EkfConfig(
        q_rate=1e-10, q_rate_settled=1e-16, narrow_after_settled_s=30, sigma_field=0.01,
        sigma_sun=0.01, estimate_residual_dipole=True, estimate_inertia=True,
    )  # fmt: skip
    ekf = Mekf(config)
    q, b_eci, s_eci, b_body, s_body = _an_attitude_and_its_vectors()
    loose, narrow = [1e-10] * 3, [1e-16] * 3

    def settle(updates: int) -> None:
        for _ in range(updates):
            ekf.predict(1.0)
            ekf.update(b_body, b_eci, s_body, s_eci)

    ekf.initialise(q, np.zeros(3), p0_attitude=1e-4)
    settle(12)
    assert ekf.settled and ekf.settled_for < 30
    assert _rate_growth(ekf) == pytest.approx(loose, rel=1e-6)
    settle(30 - ekf.settled_for)
    assert ekf.settled_for == 30
    assert _rate_growth(ekf) == pytest.approx(narrow, rel=1e-6)
    ekf.initialise(q, np.zeros(3), p0_attitude=1e-4)  # a break: the wait starts again
    settle(12)
    assert ekf.settled and _rate_growth(ekf) == pytest.approx(loose, rel=1e-6)

    assert build_selector(ProcessingConfig()).ekf.config.narrow_after_settled_s == 0
    built = build_selector(ProcessingConfig(settled_torque_nm=3e-9, settled_torque_after_s=600))
    assert built.ekf.config.narrow_after_settled_s == 600
    with pytest.raises(ConfigError, match="settled_torque_after_s"):
        ProcessingConfig(settled_torque_after_s=-1)


def test_the_inertia_s_overall_size_is_held_where_asked_its_shape_still_learnt():
    """``inertia_scale_held``: the three moments' states learn only what leaves their sum
    alone (the inertia's shape); without it their sum moves too."""

    def learnt(held: bool) -> np.ndarray:
        config = EkfConfig(
            sigma_field=0.01, sigma_sun=0.01, estimate_inertia=True, learn_after_settled_s=0,
            inertia_scale_held=held,
        )  # fmt: skip
        ekf = Mekf(config)
        q, b_eci, s_eci, b_body, s_body = _an_attitude_and_its_vectors()
        ekf.initialise(q, np.array([0.02, -0.03, 0.04]), p0_attitude=1e-4)
        wrong = np.array([0.0, 0.0, 0.01, 1.0]) / np.linalg.norm([0.0, 0.0, 0.01, 1.0])
        for _ in range(60):  # turning, so that the gyroscopic term reaches the moments
            ekf.predict(1.0, np.array([1e-7, -2e-7, 5e-8]))
            a = attitude_matrix(multiply(wrong, ekf.q))  # the truth a little off the estimate
            ekf.update(
                a @ b_eci / np.linalg.norm(b_eci), b_eci, a @ s_eci / np.linalg.norm(s_eci), s_eci
            )
        assert ekf.settled
        return ekf.delta.copy()

    free, held = learnt(False), learnt(True)
    assert abs(free[:3].sum()) > 1e-4  # the size moves when free
    assert abs(held[:3].sum()) < 1e-12  # held
    assert np.abs(held[:3]).max() > 1e-4  # while the shape learns


def test_the_dipole_s_drift_is_the_random_walk_of_its_states():
    """``residual_dipole_drift_am2``: the dipole states' variance grows by the drift's
    square every hour of propagation (an hour's walk, 1σ); None keeps the filter's own,
    all but constant dipole. The pipeline passes the setting; a bad value is refused."""
    from flightsw.ads.config import ConfigError, ProcessingConfig
    from flightsw.ads.pipeline import build_selector

    def dipole_growth(config: ProcessingConfig) -> np.ndarray:
        ekf = build_selector(config).ekf
        ekf.initialise(*_an_attitude_and_its_vectors()[:1], np.zeros(3), p0_attitude=1e-4)
        states = ekf.dipole_states
        before = np.diag(ekf.p)[states].copy()
        for _ in range(3600):
            ekf.predict(1.0)
        return np.diag(ekf.p)[states] - before

    assert build_selector(ProcessingConfig()).ekf.config.q_residual_dipole == (
        EkfConfig().q_residual_dipole
    )
    assert dipole_growth(ProcessingConfig()) == pytest.approx([(6e-7) ** 2] * 3, rel=1e-3)
    drift = 3e-4
    grown = dipole_growth(ProcessingConfig(residual_dipole_drift_am2=drift))
    assert grown == pytest.approx([drift**2] * 3, rel=1e-3)
    with pytest.raises(ConfigError, match="residual_dipole_drift_am2"):
        ProcessingConfig(residual_dipole_drift_am2=-1e-4)


MEASURED_INERTIA = (0.0025, 0.0021, 0.0019, 1e-5, -2e-5, 3e-5)  # Ixx Iyy Izz Ixy Ixz Iyz


def test_ground_s_measured_inertia_is_what_the_filter_and_the_gravity_gradient_fly_with():
    """``inertia_kg_m2``: the inertia ground measured. The EKF propagates with it (a spin
    about no principal axis turns by Euler's equation with that tensor), its rate noise is
    sized by its smallest moment, and the pipeline's gravity gradient and the output the
    feed-forward reads carry it; None flies the design's. A tensor that is no rigid
    body's, or not six numbers, is refused with the field's name."""
    from flightsw.ads.config import ConfigError, ProcessingConfig
    from flightsw.ads.dynamics import INERTIA_SCB, PRINCIPAL_INERTIA
    from flightsw.ads.models.orbit import Orbit
    from flightsw.ads.pipeline import AttitudeDetermination, build_selector
    from flightsw.config import DEFAULT_TLE

    xx, yy, zz, xy, xz, yz = MEASURED_INERTIA
    j = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    config = ProcessingConfig(inertia_kg_m2=MEASURED_INERTIA)
    w0 = np.array([0.2, 0.1, -0.15])

    def spun(config: ProcessingConfig) -> np.ndarray:
        ekf = build_selector(config).ekf
        ekf.initialise(np.array([0.0, 0.0, 0.0, 1.0]), w0.copy())
        ekf.predict(1.0)
        return ekf.w

    def euler(j: np.ndarray) -> np.ndarray:  # torque-free, in fine steps
        w = w0.copy()
        for _ in range(2000):
            w = w + 5e-4 * np.linalg.solve(j, -np.cross(w, j @ w))
        return w

    expected, design = euler(j), euler(INERTIA_SCB)
    assert np.linalg.norm(expected - design) > 1e-3  # the two tensors turn it differently
    assert spun(config) == pytest.approx(expected, abs=2e-5)
    assert spun(ProcessingConfig()) == pytest.approx(design, abs=2e-5)

    measured_q = build_selector(config).ekf.config.q_rate
    design_q = build_selector(ProcessingConfig()).ekf.config.q_rate
    j_min = float(np.linalg.eigvalsh(j)[0])
    assert measured_q / design_q == pytest.approx((float(np.min(PRINCIPAL_INERTIA)) / j_min) ** 2)

    ads = AttitudeDetermination(config, Orbit.from_tle(*DEFAULT_TLE))
    assert np.array_equal(ads.inertia, j)
    with pytest.raises(ValueError):  # read-only: the filter and the torques share it
        ads.inertia[0, 0] = 1.0
    assert AttitudeDetermination(ProcessingConfig(), ads.orbit).inertia is INERTIA_SCB

    with pytest.raises(ConfigError, match="inertia_kg_m2.*not a rigid body"):
        ProcessingConfig(inertia_kg_m2=(0.001, 0.001, 0.003, 0.0, 0.0, 0.0))  # 3 > 1 + 1
    with pytest.raises(ConfigError, match="inertia_kg_m2.*not a rigid body"):
        ProcessingConfig(inertia_kg_m2=(0.002, 0.002, 0.002, 0.003, 0.0, 0.0))  # a negative one
    with pytest.raises(ConfigError, match="inertia_kg_m2: expected 6 numbers"):
        ProcessingConfig(inertia_kg_m2=(0.002, 0.002, 0.002))
