"""Attitude control: the PIC's laws, the OBC's references, and the closed loop (issue 8)."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from flightsw.ads.dynamics import _deriv
from flightsw.ads.quaternion import from_axis_angle, multiply
from flightsw.config import AdcsConfig, ConfigError, ControlConfig, dumps, loads
from flightsw.reference import error_reference, reference_rate
from hal.icd import protocol as p
from hal.icd.pointing import PointingGains
from hal.pic.board import WheelDrivers
from hal.pic.control import (
    POINTED_AXIS,
    REFERENCE_MAX_AGE_S,
    BDot,
    ControlInputs,
    CrossProductPD,
    SlidingMode,
    WheelPD,
    bdot_gain,
    cross_product_dipole,
    passive_roll_torque,
    prioritised_torque,
    saturate_vector,
)

B = np.array([2.1e-5, -1.2e-5, 3.3e-5])
SUN_ROLL_DEFAULT = 0.02  # PS's roll weight (hal.pic.control.CrossProductPD)


def inputs(dq=(0.05, -0.02, 0.03), dw=(1e-3, 0.0, -2e-3), age=1.0, b=B, h=None):
    q = np.array([*dq, 0.0])
    q[3] = math.sqrt(1 - q[:3] @ q[:3])
    return ControlInputs(b, b, 1.0, p.Reference(tuple(q), tuple(dw)), age, h)


def test_bdot_gain_rule_matches_its_formula_and_opposes_the_field_change():
    k = bdot_gain(1.06e-3, math.radians(98.0), 1.88e-3)
    assert k == pytest.approx(2 * 1.06e-3 * (1 + math.sin(math.radians(98.0))) * 1.88e-3)
    law = BDot()
    b_prev = B
    b_now = B + np.array([1e-7, -2e-7, 0.5e-7])
    m = law.dipole(ControlInputs(b_now, b_prev, 1.0, None))
    assert m @ (b_now - b_prev) < 0  # m = −k Ḃ/|B|²
    flipped = law.dipole(ControlInputs(-B, B, 1.0, None))  # a fast tumble
    assert np.max(np.abs(flipped)) == pytest.approx(law.max_dipole)  # saturated ...
    assert np.allclose(flipped / np.linalg.norm(flipped), B / np.linalg.norm(B))  # ... along −Ḃ


def test_bdot_cancels_the_residual_dipole_ground_calibrated():
    """With a field that does not change, B-dot's own part is zero: what is left is the
    calibrated residual dipole, opposed."""
    residual = (4e-3, -2e-3, 1e-3)
    law = BDot(residual_dipole_am2=residual)
    assert np.allclose(law.dipole(ControlInputs(B, B, 1.0, None)), -np.array(residual))
    b_now = B + np.array([1e-7, -2e-7, 0.5e-7])
    plain = BDot().dipole(ControlInputs(b_now, B, 1.0, None))
    assert np.allclose(law.dipole(ControlInputs(b_now, B, 1.0, None)), plain - residual)
    assert not law.dipole(ControlInputs(None, B, 1.0, None)).any()  # no field, coils off


@pytest.mark.slow  # a 2,000 s closed loop; the law itself: the test above
def test_a_detumble_against_a_large_residual_dipole_ends_once_the_b_dot_cancels_it():
    """Seed 5's satellite as built (a residual dipole of ~5 mA·m² on an axis, the most
    the dispersions draw): uncancelled it swings about the field at 0.5-0.8 °/s for the
    whole run; with B-dot cancelling ground's calibration (10 % off) it detumbles."""
    from tools.sim import closed_loop

    r = closed_loop.run("detumble", seed=5, duration=2000.0, truth="dispersed")
    assert r["detumble_time_s"] is not None and r["detumble_time_s"] < 2000.0


def test_cross_product_law_gives_the_wanted_torque_less_its_part_along_the_field():
    tau = np.array([3e-7, -1e-7, 2e-7])
    m = cross_product_dipole(tau, B, limit=1.0)
    b_hat = B / np.linalg.norm(B)
    assert np.allclose(np.cross(m, B), tau - (tau @ b_hat) * b_hat, atol=1e-18)
    assert np.allclose(saturate_vector(np.array([2.0, -1.0, 0.5]), 1.0), [1.0, -0.5, 0.25])


def test_prioritised_torque_keeps_the_pointing_and_gives_up_the_rotation_about_the_axis():
    """Among the torques the coils can make (across the field), the one nearest the wanted
    torque with the rotation about the pointed axis weighted ``w``: ``w = 1`` is the
    cross-product law; smaller ``w`` leaves less of the pointing torque out."""
    rng = np.random.default_rng(3)
    axis = np.array([-1.0, 1.0, 1.0]) / math.sqrt(3.0)
    across = np.eye(3) - np.outer(axis, axis)
    for _ in range(200):
        tau, b = rng.normal(size=3) * 1e-7, rng.normal(size=3) * 3e-5
        b_hat = b / np.linalg.norm(b)
        plain = prioritised_torque(tau, b, axis, 1.0)
        assert np.allclose(plain, tau - (tau @ b_hat) * b_hat, rtol=0, atol=1e-20)
        assert np.allclose(prioritised_torque(tau, b, None, 0.05), plain, rtol=0, atol=1e-20)
        left_out = [np.linalg.norm(across @ (plain - tau))]
        for w in (0.3, 0.05, 1e-3):
            t = prioritised_torque(tau, b, axis, w)
            assert abs(t @ b_hat) < 1e-12 * np.linalg.norm(tau)  # the coils can make it
            left_out.append(np.linalg.norm(across @ (t - tau)))
            about = abs((t - tau) @ axis)  # what the rotation about the axis takes
            assert about <= abs(tau @ b_hat) / (2 * math.sqrt(w * (1 - w))) * (1 + 1e-9)
        assert all(a >= b * (1 - 1e-9) for a, b in zip(left_out, left_out[1:], strict=False))
        # The weighted optimum: no torque across the field is nearer in the weighted norm.
        weight = np.eye(3) - (1 - 0.05) * np.outer(axis, axis)
        best = prioritised_torque(tau, b, axis, 0.05)
        for _ in range(5):
            other = best + np.cross(b_hat, rng.normal(size=3)) * 1e-9
            assert (other - tau) @ weight @ (other - tau) >= (best - tau) @ weight @ (best - tau)
    with pytest.raises(ValueError, match="magnetorquer_roll_weight"):
        PointingGains(magnetorquer_roll_weight=0.0)


def test_the_passive_roll_gives_the_roll_only_torque_that_brakes_it():
    """``passive_roll_torque``: where the priority's torque about the Sun corner has
    the sign of the roll's rate, PS makes none about it and the pointing gets what the
    field leaves across the corner; otherwise the priority's torque is flown unchanged."""
    rng = np.random.default_rng(7)
    axis = POINTED_AXIS[p.Mode.PS]
    pumping = 0
    for _ in range(300):
        wanted, b = rng.normal(size=3) * 1e-7, rng.normal(size=3) * 3e-5
        b_hat = b / np.linalg.norm(b)
        made = prioritised_torque(wanted, b, axis, SUN_ROLL_DEFAULT)
        for rate in (-2e-3, 2e-3):
            t = passive_roll_torque(made, wanted, b, axis, rate)
            if (made @ axis) * rate <= 0:  # it brakes the roll: flown as chosen
                assert np.array_equal(t, made)
                continue
            pumping += 1
            assert abs(t @ axis) < 1e-12 * np.linalg.norm(wanted)  # no torque about it
            assert abs(t @ b_hat) < 1e-12 * np.linalg.norm(wanted)  # the coils can make it
            # of the pointing it wanted, only the part along the field's trace is lost
            pointing = wanted - (wanted @ axis) * axis
            n = b - (b @ axis) * axis
            lost = pointing - t
            size = np.linalg.norm(lost) * np.linalg.norm(n)
            assert np.linalg.norm(np.cross(lost, n)) < 1e-9 * size
    assert 200 < pumping < 400  # about half the cases pump either way
    # the field along the corner: the roll cannot be made, the pointing is made whole
    wanted = np.array([1e-7, -2e-7, 3e-7])
    b = 3e-5 * axis
    made = prioritised_torque(wanted, b, axis, SUN_ROLL_DEFAULT)
    t = passive_roll_torque(made + 1e-9 * axis, wanted, b, axis, 1e-3)
    assert np.allclose(t, wanted - (wanted @ axis) * axis, rtol=0, atol=1e-22)


def test_the_passive_roll_is_flown_by_ps_only_when_asked_and_near_the_field_s_plane():
    """PS flies the passive roll only with the field within the band's angle of the plane
    across the Sun corner; CAM, and PS outside the band or by default, fly the priority."""
    axis = POINTED_AXIS[p.Mode.PS]
    across = np.cross(axis, [1.0, 0.0, 0.0])
    across /= np.linalg.norm(across)
    on = CrossProductPD(tuning=PointingGains(magnetorquer_passive_roll_field_deg=10.0))
    off = CrossProductPD()
    changed = would_pump_outside = 0
    for sign, elevation in itertools.product((-1.0, 1.0), (-11.0, -9.0, 9.0, 11.0)):
        e = math.radians(elevation)
        b = 3e-5 * (math.cos(e) * across + math.sin(e) * axis)
        inp = inputs(dq=(0.04, -0.03, 0.02), dw=tuple(sign * 1e-5 * axis), b=b)
        for mode in (p.Mode.PS, p.Mode.CAM):
            mine = dataclasses.replace(inp, mode=mode)
            dq, dw = np.array(mine.reference.q[:3]), np.array(mine.reference.w)
            wanted, made = off.across_field(dq, dw, b, mode)
            pumping = mode is p.Mode.PS and (made @ axis) * (dw @ axis) > 0
            _, flown = on.across_field(dq, dw, b, mode)
            if pumping and abs(elevation) < 10.0:
                changed += 1
                assert (flown @ axis) * np.sign(dw @ axis) <= 1e-12 * np.linalg.norm(wanted)
                assert not np.allclose(on.dipole(mine), off.dipole(mine))
            else:
                would_pump_outside += pumping
                assert np.array_equal(flown, made)
                assert np.array_equal(on.dipole(mine), off.dipole(mine))
    assert changed == 2 and would_pump_outside == 2  # both sides of the band are met
    assert ControlConfig().gains().magnetorquer_passive_roll_field_deg == 0.0  # off
    on_config = ControlConfig(magnetorquer_passive_roll_field_deg=10.0)
    assert on_config.gains().magnetorquer_passive_roll_field_deg == 10.0
    with pytest.raises(ConfigError, match="magnetorquer_passive_roll_field_deg"):
        ControlConfig(magnetorquer_passive_roll_field_deg=-0.1)


@pytest.mark.parametrize("law", [CrossProductPD(), SlidingMode()])
def test_pointing_laws_push_back_against_the_error_and_stop_on_a_stale_reference(law):
    inp = inputs()
    m = law.dipole(inp)
    torque = np.cross(m, B)
    dq = np.array(inp.reference.q[:3])
    dw = np.array(inp.reference.w)
    assert torque @ (law.torque(dq, dw)) > 0  # the torque made is the one asked for ...
    assert law.torque(dq, np.zeros(3)) @ dq < 0  # ... and it turns the body back
    assert np.all(law.dipole(inputs(age=REFERENCE_MAX_AGE_S + 1)) == 0)
    assert np.all(law.dipole(ControlInputs(B, B, 1.0, None)) == 0)


def test_sliding_mode_is_the_slow_pd_inside_its_boundary_layer_and_bounded_outside():
    """A magnetorquer loop must stay as slow as the PD: inside the layer the sliding-mode
    torque is the PD's; a large error gets at most K per axis."""
    smc, pd = SlidingMode(), CrossProductPD()
    slope, switching = smc.surface()
    dq, dw = np.array([0.02, -0.01, 0.005]), np.array([1e-5, 2e-5, -1e-5])
    assert np.abs(dw + slope * dq).max() < smc.boundary_rad_s
    assert np.allclose(smc.torque(dq, dw), pd.torque(dq, dw), rtol=1e-12, atol=0)
    big = smc.torque(np.array([0.7, 0.0, -0.7]), np.array([0.01, 0.0, -0.01]))
    assert np.allclose(big, [-switching, 0.0, switching], rtol=1e-12, atol=0)


def test_wheel_law_spins_the_wheels_against_the_torque_it_wants_and_dumps_momentum():
    law = WheelPD()
    h = np.array([4e-4, -1e-4, 2e-4])
    act = law.actuate(inputs(h=h))
    dq = np.array(inputs().reference.q[:3])
    body_torque = -act.wheel_torque_nm  # eq. 5.13: ḣ = −N_c
    assert body_torque @ dq < 0
    dump_torque = np.cross(act.dipole_am2, B)
    assert dump_torque @ h < 0  # the field's torque takes momentum out of the wheels
    held = law.actuate(inputs(age=REFERENCE_MAX_AGE_S + 1, h=h))
    assert np.all(held.wheel_torque_nm == 0)


def test_wheel_driver_cuts_torque_that_would_spin_a_full_wheel_faster():
    h = np.array([1.0e-3, -1.0e-3, 0.0])
    drivers = WheelDrivers(tachometer=lambda: h)
    drivers.command(np.array([5e-5, 5e-5, 1.0]))
    assert drivers.torque_nm[0] == 0.0  # would speed wheel X up further
    assert drivers.torque_nm[1] == 5e-5  # slows wheel Y down: allowed
    assert drivers.torque_nm[2] == drivers.max_torque_nm  # limited


def test_reference_rate_recovers_the_rate_of_a_turning_frame():
    q = from_axis_angle(np.array([1.0, 2.0, 3.0]), 0.7)
    w = np.array([0.01, -0.02, 0.005])
    ident = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
    q1 = np.array(q)
    for _ in range(1000):
        dq, _ = _deriv(q1, w, (0.0, 0.0, 0.0), ident, ident)
        q1 = q1 + 1e-3 * np.array(dq)
    q1 /= np.linalg.norm(q1)
    assert np.allclose(reference_rate(q, q1, 1.0), w, rtol=1e-4)
    # A body that flies the moving reference exactly has no error and no relative rate.
    ref = error_reference(q, w, q, w)
    assert np.allclose(ref.q, [0, 0, 0, 1]) and np.allclose(ref.w, 0, atol=1e-12)
    off = multiply(from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.1), q)
    assert error_reference(off, w, q, w).q[2] > 0  # body turned +z from the reference


def test_camera_reference_turns_the_camera_onto_the_target_and_leaves_the_roll():
    """CAM's second constraint is the body's own +Z: a body whose camera is on the target
    is on the reference whatever its roll; one off the target is turned about an axis
    across the camera axis (no roll asked for)."""
    from flightsw.ads.quaternion import attitude_matrix
    from flightsw.reference import CAMERA_AXIS_BODY, Z_BODY, camera_reference, site_eci_m

    rng = np.random.default_rng(5)
    from tools.sim.scenario import START_UNIX

    t = START_UNIX
    site = site_eci_m(57.05, 9.92, t)
    r = site * (1 + 700e3 / np.linalg.norm(site)) + np.array([2e5, -1e5, 3e4])
    los = (site - r) / np.linalg.norm(site - r)
    on_target = None
    for roll in rng.uniform(-math.pi, math.pi, size=5):
        # A body with +X on the line of sight, rolled about it.
        ref0 = camera_reference(57.05, 9.92, t, r, np.array([0.0, 0.0, 1.0]))
        on_target = multiply(ref0, from_axis_angle(los, roll))  # roll about the LOS (ECI)
        a = attitude_matrix(on_target)
        assert np.allclose(a @ los, CAMERA_AXIS_BODY, atol=1e-12)
        q_ref = camera_reference(57.05, 9.92, t, r, a.T @ Z_BODY)
        dq = error_reference(on_target, None, q_ref).q
        assert np.allclose(dq, [0, 0, 0, 1], atol=1e-9)
    # Off the target by 10°: the error is a turn across the camera axis.
    off = multiply(from_axis_angle(np.array([0.0, 1.0, 0.0]), math.radians(10)), on_target)
    q_ref = camera_reference(57.05, 9.92, t, r, attitude_matrix(off).T @ Z_BODY)
    dq = np.array(error_reference(off, None, q_ref).q)
    assert math.degrees(2 * math.asin(np.linalg.norm(dq[:3]))) == pytest.approx(10, abs=1e-6)
    assert abs(dq[0]) < 1e-3 * np.linalg.norm(dq[:3])  # no roll about +X


def test_magnetorquer_laws_fly_camera_gains_in_cam():
    pd, smc = CrossProductPD(), SlidingMode()
    dq, dw = np.array([0.01, -0.02, 0.005]), np.zeros(3)
    t = pd.tuning
    ratio = (
        t.magnetorquer_camera_natural_frequency_rad_s / t.magnetorquer_natural_frequency_rad_s
    ) ** 2
    assert np.allclose(pd.torque(dq, dw, p.Mode.CAM), ratio * pd.torque(dq, dw, p.Mode.PS))
    assert np.allclose(
        smc.surface(p.Mode.CAM)[0], pd.gains(p.Mode.CAM)[0] / pd.gains(p.Mode.CAM)[1]
    )
    c = ControlConfig()
    assert c.magnetorquer_gains(camera=True) == pd.gains(p.Mode.CAM)
    assert c.magnetorquer_gains() == pd.gains(p.Mode.PS)


def test_magnetorquer_laws_weigh_the_roll_as_the_mode_s_tuning_says():
    """PS and CAM each give up the torque along the field with their own roll weight, from
    the [control] tuning (a weight of 1 is the plain cross-product law)."""
    law = CrossProductPD(
        tuning=PointingGains(magnetorquer_roll_weight=1.0, magnetorquer_camera_roll_weight=0.05)
    )
    b = np.array([3.0e-5, 1.0e-5, -1.5e-5])  # neither across the Sun corner nor the camera
    b_hat = b / np.linalg.norm(b)
    error = inputs(dq=tuple(0.04 * b_hat + (0.01, -0.02, 0.0)), dw=(0.0, 0.0, 0.0), b=b)
    ps = dataclasses.replace(error, mode=p.Mode.PS)  # an error mostly along the field
    cam = dataclasses.replace(error, mode=p.Mode.CAM)
    dq, dw = np.array(ps.reference.q[:3]), np.array(ps.reference.w)
    for inp, camera in ((ps, False), (cam, True)):
        wanted = law.torque(dq, dw, inp.mode)
        made = np.cross(law.dipole(inp), b)
        plain = wanted - (wanted @ b_hat) * b_hat
        weighted = prioritised_torque(wanted, b, POINTED_AXIS[inp.mode], 0.05)
        expected = weighted if camera else plain
        assert np.allclose(made, expected, rtol=1e-9, atol=1e-15), inp.mode
        assert not np.allclose(plain, weighted, rtol=1e-3, atol=0)  # the weights differ here
    c = ControlConfig(magnetorquer_roll_weight=0.3, magnetorquer_camera_roll_weight=0.7)
    assert (c.gains().roll_weight(), c.gains().roll_weight(camera=True)) == (0.3, 0.7)
    assert ControlConfig().gains().roll_weight() == SUN_ROLL_DEFAULT


def test_control_config_round_trips_and_rejects_bad_values():
    c = AdcsConfig(
        control=ControlConfig(
            "wheels",
            wheel_natural_frequency_rad_s=0.05,
            wheel_damping=0.8,
            max_wheel_torque_nm=2e-4,
        )
    )
    assert loads(dumps(c)) == c
    with pytest.raises(ConfigError, match="control.actuator"):
        ControlConfig("thrusters")
    with pytest.raises(ConfigError, match="wheel_damping"):
        ControlConfig(wheel_damping=-1.0)
    with pytest.raises(ConfigError, match="magnetorquer_roll_weight"):
        ControlConfig(magnetorquer_roll_weight=0.0)
    with pytest.raises(ConfigError, match="magnetorquer_camera_roll_weight"):
        ControlConfig(magnetorquer_camera_roll_weight=1.5)


def test_obc_gives_the_wheel_torque_it_asked_for_to_the_ekf_two_ticks_later():
    """The PIC flies a reference in its next second: the torque of the interval ending at
    tick k comes from the reference written at tick k−2. What the OBC books is what the
    PIC's law makes of the reference as it decodes it (module 2's int16 rounding)."""
    from flightsw.adcs_thread import AdcsThread
    from flightsw.modes import ObcMode
    from flightsw.pic_client import PicClient
    from flightsw.scheduler import Tick
    from tools.sim.closed_loop import world_config
    from tools.sim.harness import Loop

    cfg = world_config(0, True, 0.2)
    loop = Loop.build(cfg, pointing_law=WheelPD())
    config = AdcsConfig(tle=cfg.tle, control=ControlConfig("wheels"))
    thread = AdcsThread(
        PicClient(loop.bus), utc_now=lambda: cfg.start_unix + loop.elapsed, config=config
    )
    seen = []
    real_tick = thread.ads.tick

    def spy(utc, hk, panels=None, actuator_torque_body=None):
        seen.append(actuator_torque_body)
        return real_tick(utc, hk, panels, actuator_torque_body)

    thread.ads.tick = spy
    asked, gyroscopic, motor = [], [], []
    for k in range(10):
        loop.advance_to(float(k))
        if k == 2:
            thread.modes.command(ObcMode.PS)
        w_last = thread.last.ads.estimate.w if thread.last and thread.last.ads else None
        h_booked = thread.guidance.wheel_momentum_nms.copy()
        gyroscopic.append(np.zeros(3) if w_last is None else -np.cross(w_last, h_booked))
        thread.tick(Tick(k, float(k), float(k)))
        asked.append(thread.guidance._asked[-1])
        motor.append(loop.emulator.firmware.wheels.torque_nm.copy())  # second k's command
    assert thread.modes.mode is ObcMode.PS and thread.reference_writes >= 5
    flown = [k for k in range(2, 10) if asked[k - 2] is not None]
    assert len(flown) >= 4
    for k in flown:  # the asked torque, plus the gyroscopic torque −ω×h of the booked momentum
        assert np.allclose(seen[k], asked[k - 2] + gyroscopic[k], rtol=1e-12, atol=0)
    assert not seen[0].any() and not seen[1].any()  # nothing asked yet
    for k in flown:  # the PIC flew reference k−2 in second k−1: the same torque, to the bit
        assert np.array_equal(-motor[k - 1], asked[k - 2])
    # The wheel momentum booked is minus the body torque asked for (eq. 5.13), summed.
    booked = -sum(a for a in asked[:-2] if a is not None)
    assert np.allclose(thread.guidance.wheel_momentum_nms, booked)


def test_closed_loop_detumble_brings_the_rate_down_and_hands_over_to_ps():
    """A short closed loop through the real ADCS thread, codec, emulated PIC and world."""
    from tools.sim.closed_loop import run

    r = run("detumble", seed=1, duration=1600.0)
    assert r["conditions"]["initial_rate_deg_s"][2] > 5  # a real tumble
    assert r["detumble_time_s"] is not None and r["detumble_time_s"] < 1500
    assert [tr[2] for tr in r["transitions"]] == ["A", "B", "E", "F"]  # DT→PS by itself
    assert r["scheduler"]["missed"] == 0
    assert r["housekeeping"] == {"stored": 1600, "integrity": True}
    assert r["faults"]["pic_watchdog_resets"] == 0 and r["faults"]["bus_failures"] == 0


def test_a_diverged_filter_is_dropped_not_flown():
    from flightsw.ads.ekf import Mekf

    f = Mekf()
    f.initialise(np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3))
    assert not f.diverged()
    f.w = np.array([2.0, 0.0, 0.0])  # 115°/s: no satellite of this kind spins so
    assert f.diverged()
    f.w = np.array([np.nan, 0.0, 0.0])
    assert f.diverged()


def test_report_errors_worked_out_for_the_whole_run_match_the_per_sample_formulas():
    from flightsw.ads.quaternion import angle_between, attitude_matrix
    from tools.sim.closed_loop import _body_to_eci, _Series

    rng = np.random.default_rng(5)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = np.array([-1.0, 1.0, 1.0]) / math.sqrt(3)
    expected = np.array([attitude_matrix(x).T @ v for x in q])
    assert np.allclose(_body_to_eci(q, v), expected, atol=1e-14)
    series = _Series()
    series.q = list(q)
    series.q_est = list(np.roll(q, 1, axis=0))
    want = [math.degrees(angle_between(a, b)) for a, b in zip(series.q_est, q, strict=True)]
    assert np.allclose(series.knowledge, want, atol=1e-9)


def test_the_sun_s_knowledge_is_the_sun_s_direction_in_the_body_estimate_against_truth():
    """``sun_knowledge_error_deg``: the angle the estimate moves the Sun in the body, per
    the per-sample formula; blind to a rotation about the Sun line, which the knowledge
    error sees."""
    from flightsw.ads.quaternion import attitude_matrix
    from tools.sim.closed_loop import _Series

    rng = np.random.default_rng(7)
    q = rng.normal(size=(40, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q_est = np.roll(q, 1, axis=0)
    sun = rng.normal(size=(40, 3)) * 3.0  # not unit: the formula normalises
    series = _Series()
    series.q, series.q_est, series.sun = list(q), list(q_est), list(sun)
    want = []
    for a, b, s in zip(q_est, q, sun, strict=True):
        u, v = attitude_matrix(a) @ s, attitude_matrix(b) @ s
        want.append(
            math.degrees(math.acos(np.clip(u @ v / np.linalg.norm(u) / np.linalg.norm(v), -1, 1)))
        )
    assert np.allclose(series.sun_knowledge, want, atol=1e-7)
    # 20° about the Sun line: the knowledge is 20° off, the Sun in the body not at all
    s_eci = sun[0] / np.linalg.norm(sun[0])
    turned = multiply(q[0], from_axis_angle(s_eci, math.radians(20.0)))
    series.q, series.q_est, series.sun = [q[0]], [turned], [sun[0]]
    assert series.knowledge[0] == pytest.approx(20.0, abs=1e-6)
    assert series.sun_knowledge[0] == pytest.approx(0.0, abs=1e-5)


def test_the_report_sees_the_rotation_about_the_sun_line_that_the_pointing_does_not():
    from types import SimpleNamespace

    from flightsw.modes import ObcMode
    from flightsw.reference import SUN_CORNER_BODY, power_save_reference
    from tools.sim.closed_loop import _Series
    from tools.sim.scenario import START_UNIX
    from tools.sim.sides import Truth

    sun = np.array([0.3, -0.8, 0.5])
    sun /= np.linalg.norm(sun)
    r, v = np.array([7.0e6, 1.0e5, -2.0e5]), np.array([0.0, 1.0e3, 7.4e3])
    q_ref = power_save_reference(sun, r, v)
    q = multiply(from_axis_angle(SUN_CORNER_BODY, math.radians(-30.0)), q_ref)  # body-frame roll
    truth = Truth(0.0, START_UNIX, q, np.zeros(3), sun, r, v, 1.0, np.zeros(3))
    thread = SimpleNamespace(
        modes=SimpleNamespace(mode=ObcMode.PS), guidance=SimpleNamespace(slewing=False)
    )
    series = _Series()
    series.sample(thread, SimpleNamespace(ads=None), truth)
    assert series.sun_error[0] == pytest.approx(0.0, abs=1e-6)
    assert series.roll_deg(0) == pytest.approx(30.0, abs=1e-6)


def test_ads_options_override_what_the_closed_loop_sets_itself():
    from tools.sim import closed_loop

    seen = []
    closed_loop.run(
        "sun-pointing",
        seed=0,
        duration=3,
        ads_options={"unmodelled_torque_nm": 2e-8},
        observer=lambda thread, record, truth: seen.append(thread.config.ads.unmodelled_torque_nm),
    )
    assert seen and set(seen) == {2e-8}


def test_truth_guidance_steers_by_the_truth_while_the_estimate_is_still_flown_beside_it():
    """``--guidance truth``: module 2 carries the reference made from the truth's attitude
    and rate, not the estimate's, and the estimate is still computed and judged."""
    from flightsw.guidance import Guidance
    from tools.sim import closed_loop

    quantum = 1.0 / 65534  # module 2's quaternion resolution (hal.icd.protocol)
    seen = []
    was_slewing = [False]  # PS's slew state before each tick (it has hysteresis)

    def watch(thread, record, truth):
        before, was_slewing[0] = was_slewing[0], thread.guidance.slewing
        if record.reference is None or record.ads is None or record.ads.estimate.q is None:
            return
        mode, target, orbit = thread.modes.mode, thread.modes.camera_target, thread.ads.orbit
        oracle = dataclasses.replace(record.ads.estimate, q=truth.q, w=truth.w_body)
        own = Guidance(thread.config.control)
        own.slewing = before
        by_truth = own.reference(
            mode, target, record.utc, dataclasses.replace(record.ads, estimate=oracle), orbit
        )
        own.slewing = before
        by_estimate = own.reference(mode, target, record.utc, record.ads, orbit)
        flown = np.array(record.reference.q)
        seen.append(
            (
                float(np.max(np.abs(flown - np.array(by_truth.q)))),
                float(np.max(np.abs(flown - np.array(by_estimate.q)))),
            )
        )

    r = closed_loop.run("sun-pointing", seed=0, duration=300, guidance="truth", observer=watch)
    assert r["conditions"]["guidance"] == "truth"
    assert len(seen) > 200
    assert max(d for d, _ in seen) <= 2 * quantum  # what flew is the truth's reference
    assert np.median([d for _, d in seen]) > 20 * quantum  # and not the estimate's
    assert r["knowledge_error_deg"]["rms"] > 0.0  # the estimate, judged against the truth
    with pytest.raises(ValueError, match="guidance"):
        closed_loop.run("sun-pointing", duration=3, guidance="oracle")


def test_the_smallest_turn_puts_the_sun_corner_on_the_sun_and_leaves_the_roll():
    """PS's slew reference: the Sun corner on the Sun, reached from the estimate by a turn
    no larger than the angle between them (any attitude with the corner on the Sun is at
    least that far), so nothing of it is about the Sun line."""
    from flightsw.ads.quaternion import angle_between, attitude_matrix
    from flightsw.reference import smallest_turn_onto
    from hal.icd.pointing import SUN_CORNER_BODY

    rng = np.random.default_rng(11)
    for _ in range(50):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        sun = rng.normal(size=3) * 1.5e11
        q_ref, angle = smallest_turn_onto(attitude_matrix(q), SUN_CORNER_BODY, sun)
        assert np.allclose(attitude_matrix(q_ref) @ (sun / np.linalg.norm(sun)), SUN_CORNER_BODY)
        seen = attitude_matrix(q) @ (sun / np.linalg.norm(sun))
        assert angle == pytest.approx(math.acos(np.clip(seen @ SUN_CORNER_BODY, -1, 1)))
        assert angle_between(q, q_ref) == pytest.approx(angle, abs=1e-9)
    # On the Sun already: no turn; opposite it: half a turn, still onto it.
    q = np.array([0.0, 0.0, 0.0, 1.0])
    q_ref, angle = smallest_turn_onto(np.eye(3), SUN_CORNER_BODY, SUN_CORNER_BODY)
    assert angle == pytest.approx(0.0, abs=1e-7) and angle_between(q, q_ref) < 1e-7
    q_ref, angle = smallest_turn_onto(np.eye(3), SUN_CORNER_BODY, -SUN_CORNER_BODY)
    assert angle == pytest.approx(math.pi)
    assert np.allclose(attitude_matrix(q_ref) @ -SUN_CORNER_BODY, SUN_CORNER_BODY)


@pytest.fixture(scope="module")
def ps_output():
    """One real ADS output of a sun-pointing run and its orbit (its estimate is replaced
    by the tests)."""
    from tools.sim import closed_loop

    seen = []

    def watch(thread, record, truth):
        if record.ads is not None:
            seen.append((record.ads, thread.ads.orbit, record.utc))

    closed_loop.run("sun-pointing", seed=0, duration=3, observer=watch)
    return seen[-1]


def test_ps_slews_far_from_the_sun_with_the_roll_free_and_stiffer_then_holds(ps_output):
    """Far from the Sun (more than slew_above_deg at the estimate), PS writes the smallest
    turn onto it, no roll in it, as the PIC's PS gains must see it to fly the slew's loop:
    ``δq₁₋₃`` ``s²`` times and ``δω`` ``s`` times larger (``s`` the frequencies' ratio), at
    most 0.99; within slew_below_deg it holds again (PS's own reference, as before), and
    it does not slew again before slew_above_deg."""
    from flightsw.ads.quaternion import attitude_matrix
    from flightsw.guidance import Guidance
    from flightsw.modes import ObcMode
    from flightsw.reference import power_save_reference, smallest_turn_onto
    from hal.icd.pointing import SUN_CORNER_BODY

    ads, orbit, utc = ps_output
    refs = ads.references
    on_sun = power_save_reference(refs.sun_eci, refs.r_eci_m, refs.v_eci_m_s)
    sun = refs.sun_eci / np.linalg.norm(refs.sun_eci)
    across = np.cross(attitude_matrix(on_sun).T @ SUN_CORNER_BODY, [0.0, 0.0, 1.0])
    roll = from_axis_angle(sun, math.radians(30))  # 30° about the Sun line: PS's roll error
    w = np.array([2e-4, -1e-4, 3e-4])

    def estimate(off_deg):
        q = multiply(multiply(on_sun, roll), from_axis_angle(across, math.radians(off_deg)))
        return dataclasses.replace(ads, estimate=dataclasses.replace(ads.estimate, q=q, w=w))

    assert ControlConfig().slew_above_deg == 180.0  # off by default
    control = ControlConfig(disturbance_feed_forward=False, slew_above_deg=4.0)
    s = control.slew_scale
    assert s == pytest.approx(0.007 / 0.0035)
    guidance = Guidance(control)
    steps = []
    for off in (10.0, 60.0, 3.0, 1.0, 3.0, 10.0):
        out = estimate(off)
        written = guidance.reference(ObcMode.PS, None, utc, out, orbit)
        q_turn, angle = smallest_turn_onto(attitude_matrix(out.estimate.q), SUN_CORNER_BODY, sun)
        assert math.degrees(angle) == pytest.approx(off, abs=1e-6)
        turn = error_reference(out.estimate.q, w, q_turn)
        hold = error_reference(out.estimate.q, w, on_sun)
        steps.append((guidance.slewing, written, turn, hold))
    slewing = [x[0] for x in steps]
    assert slewing == [True, True, True, False, False, True]  # 4° in, 1.5° out
    for is_slew, written, turn, hold in steps:
        dq = np.array(written.q[:3])
        if not is_slew:
            assert written == hold  # PS's hold, its roll error in it
            assert abs(dq @ SUN_CORNER_BODY) > 0.1 * np.linalg.norm(dq)
            continue
        expected = s * s * np.array(turn.q[:3])
        if np.linalg.norm(expected) > 0.99:
            expected *= 0.99 / np.linalg.norm(expected)
        assert np.allclose(dq, expected, rtol=1e-12, atol=1e-15)
        assert abs(dq @ SUN_CORNER_BODY) < 1e-9 * np.linalg.norm(dq)  # the roll left free
        assert np.allclose(written.w, s * np.array(turn.w), rtol=1e-12)
        assert written.q[3] == pytest.approx(math.sqrt(1 - dq @ dq))
    assert np.linalg.norm(steps[1][1].q[:3]) == pytest.approx(0.99)  # 60°: bounded
    # Never by default (slew_above_deg = 180), nor in CAM, nor with the wheels' stiff loop.
    for other, mode in (
        (ControlConfig(disturbance_feed_forward=False), ObcMode.PS),
        (control, ObcMode.CAM),
        (ControlConfig("wheels", slew_above_deg=4.0), ObcMode.PS),
    ):
        g = Guidance(other)
        written = g.reference(mode, None, utc, estimate(10.0), orbit)
        assert not g.slewing and written == error_reference(estimate(10.0).estimate.q, w, on_sun)


def test_the_gyroscopic_torque_is_fed_forward_only_when_asked_and_vanishes_about_a_principal_axis(
    ps_output,
):
    """``gyroscopic_feed_forward``: Euler's ``−ω × Jω`` at the estimated rate joins the known
    disturbance, written into the error as ``δq₁₋₃ += τ/k_p`` (eq. 11.2); off by default,
    where the written reference is as before; nothing is added for a rate about a principal
    axis of the believed inertia, where ``ω × Jω`` is zero."""
    from flightsw.guidance import Guidance
    from flightsw.modes import ObcMode

    ads, orbit, utc = ps_output
    assert ControlConfig().gyroscopic_feed_forward is False
    j = ads.inertia
    w = np.radians([0.3, -0.2, 0.4])  # a turning body: 0.1-0.5 deg/s in PS's slews
    est = dataclasses.replace(
        ads.estimate,
        w=w,
        residual_dipole_am2=np.zeros(3),  # no dipole: only the rate's term
    )
    out = dataclasses.replace(ads, estimate=est)

    def written(on: bool, rate) -> np.ndarray:
        control = ControlConfig(gyroscopic_feed_forward=on)
        o = dataclasses.replace(out, estimate=dataclasses.replace(est, w=rate))
        return np.array(Guidance(control).reference(ObcMode.PS, None, utc, o, orbit).q[:3])

    kp, _ = ControlConfig().magnetorquer_gains(False)
    gyro = -np.cross(w, j @ w)
    assert np.linalg.norm(gyro) > 1e-10  # not principal: it cones
    assert np.allclose(written(True, w) - written(False, w), gyro / kp, rtol=1e-9, atol=1e-15)
    principal = np.linalg.eigh(j)[1][:, 0] * np.radians(0.4)
    assert np.allclose(written(True, principal), written(False, principal), atol=1e-15)
    with pytest.raises(ConfigError, match="gyroscopic_feed_forward"):
        ControlConfig(gyroscopic_feed_forward=1)


def test_the_slew_s_settings_are_checked():
    with pytest.raises(ConfigError, match="slew_below_deg"):
        ControlConfig(slew_above_deg=2.0, slew_below_deg=2.0)
    with pytest.raises(ConfigError, match="magnetorquer_slew_natural_frequency_rad_s"):
        ControlConfig(magnetorquer_slew_natural_frequency_rad_s=0.0)
    with pytest.raises(ConfigError, match="slew_above_deg"):
        ControlConfig(slew_above_deg=200.0)
    c = AdcsConfig(control=ControlConfig(slew_above_deg=6.0, slew_below_deg=2.0))
    assert loads(dumps(c)) == c


def test_the_sun_return_trace_splits_the_error_about_the_field_line_and_counts_each_arc():
    """``tools.sun_return``: the share of the pointing error that is a rotation about the
    measured field (1 where the Sun corner is turned off the Sun about the field line, 0
    where about an axis across it), and per eclipse exit in PS the sunlit samples above
    the threshold and the last of them."""
    from types import SimpleNamespace

    from hal.icd.pointing import SUN_CORNER_BODY
    from tools.sun_return import SunReturnObserver, above_made_of, exits, mark_judged

    corner = np.asarray(SUN_CORNER_BODY, dtype=float)
    across = np.cross(corner, [0.0, 0.0, 1.0])
    across /= np.linalg.norm(across)
    along_both = np.cross(corner, across)  # across both the corner and ``across``

    def tick(observer, t, lit, axis, angle_deg, field_body, roll=0.0, slewing=False, mode="PS"):
        # body = ECI (the identity), and the Sun the corner turned by angle about axis
        a = math.radians(angle_deg)
        sun = corner * math.cos(a) + np.cross(axis, corner) * math.sin(a)
        q = np.array([0.0, 0.0, 0.0, 1.0])
        truth = SimpleNamespace(
            elapsed_s=float(t),
            sun_eci=sun,
            q=q,
            eclipse_fraction=1.0 if lit else 0.0,
            w_body=math.radians(roll) * corner + 1e-3 * across,  # rolling, and a little across
        )
        ads = SimpleNamespace(
            estimate=SimpleNamespace(q=q),
            measurements=SimpleNamespace(field_body_t=np.asarray(field_body) * 3e-5),
        )
        thread = SimpleNamespace(
            modes=SimpleNamespace(mode=SimpleNamespace(value=mode)),
            guidance=SimpleNamespace(slewing=slewing, control=ControlConfig()),
        )
        observer(thread, SimpleNamespace(ads=ads, reference=reference), truth)
        return observer.samples[-1]

    reference = None

    o = SunReturnObserver()
    s = tick(o, 0, True, across, 6.0, across)
    assert s.true_error_deg == pytest.approx(6.0, abs=1e-9)
    assert s.believed_error_deg == pytest.approx(6.0, abs=1e-9)  # the estimate is the truth
    assert s.about_field == pytest.approx(1.0, abs=1e-9)  # turned about the field line
    assert tick(o, 1, True, across, 6.0, along_both).about_field == pytest.approx(0, abs=1e-9)
    assert math.isnan(s.roll_torque_asked_nm)  # no reference written
    # With a reference, PS's law about the corner as the PIC's law makes it.
    field = 0.3 * corner + 0.95 * across
    rolling = inputs(dq=(0.01, -0.02, 0.005), dw=tuple(1e-3 * corner + 2e-4 * across), b=field)
    reference = rolling.reference
    s = tick(o, 2, True, across, 6.0, field)
    law = CrossProductPD(tuning=ControlConfig().gains())
    b = field * 3e-5  # the field as the tick measured it
    m = law.dipole(dataclasses.replace(rolling, b_body_t=b, mode=p.Mode.PS))
    assert s.roll_torque_made_nm == pytest.approx(np.cross(m, b) @ corner, rel=1e-9)
    asked = law.torque(np.array(reference.q[:3]), np.array(reference.w), p.Mode.PS)
    assert s.roll_torque_asked_nm == pytest.approx(asked @ corner, rel=1e-12)
    assert s.roll_torque_made_nm * s.roll_torque_asked_nm < 0  # the priority pumps this roll
    reference = None

    o = SunReturnObserver()
    for t in range(10):  # eclipse
        tick(o, t, False, across, 8.0, across)
    for t in range(10, 40):  # the Sun back at 10 s: 8 deg for 20 s, then 2 deg
        tick(o, t, True, across, 8.0 if t < 30 else 2.0, across)
    (found,) = exits(o.samples, 5.0)
    assert found["t_s"] == 10.0 and found["arc_samples"] == 30
    assert found["above"] == 20 and found["last_above_s"] == 19.0
    assert found["after"][0]["true_deg"] == pytest.approx(8.0, abs=1e-9)
    assert found["after"][0]["about_field"] == pytest.approx(1.0, abs=1e-9)

    # What the judged samples above the threshold are made of: PS entered at 0 s and again
    # at 20 s (after 5 s in another mode), judged 10 s after each entry.
    o = SunReturnObserver()
    for t in range(40):
        mode = "DT" if 15 <= t < 20 else "PS"
        rolling = 12 <= t < 34  # a spun-up roll, slewing, from 12 s to 34 s
        tick(o, t, True, across, 8.0 if t % 2 else 2.0, corner, 0.5 if rolling else 0.05,
             rolling, mode)  # fmt: skip
    o.samples[33].believed_error_deg = 2.0  # one sample whose estimate is 6 deg off
    mark_judged(o.samples, [0.0, 20.0], 10.0)
    assert [int(x.t_s) for x in o.samples if x.judged] == [*range(10, 15), *range(30, 40)]
    assert o.samples[12].roll_deg_s == pytest.approx(0.5, rel=1e-9)
    assert o.samples[12].field_corner == pytest.approx(1.0, abs=1e-9)  # the field on the corner
    made = above_made_of(o.samples, 5.0, 0.2)
    # judged and above 5 deg: 11, 13, 31, 33, 35, 37, 39; rolling and slewing: 13, 31, 33
    assert (made["judged_sunlit"], made["above"]) == (15, 7)
    assert made["slewing"] == made["fast_roll"] == pytest.approx(3 / 7)
    assert made["estimate_agrees"] == pytest.approx(6 / 7)
    assert made["median_roll_deg_s"] == pytest.approx(0.05, rel=1e-6)
    assert above_made_of(o.samples, 9.0, 0.2)["slewing"] is None  # none above 9 deg
