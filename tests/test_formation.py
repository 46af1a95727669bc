"""Formation flying by differential drag: the controller, its stability, the attitude link,
and the nonlinear simulation against the linear design."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightsw.formation import attitude as fa
from flightsw.formation import controller as fc
from tools.formation import run

CFG = fc.FormationConfig()


def test_lqr_closed_form_agrees_with_the_riccati_solver():
    for r in (fc.U_MAX**-2, (fc.U_MAX - fc.U_MIN) ** -2):
        closed = fc.lqr_gain(CFG.c, CFG.q_angle, r)
        riccati = fc.lqr_gain_riccati(CFG.c, CFG.q_angle, r)
        assert np.allclose(closed, riccati, rtol=1e-6)


def test_the_closed_loop_of_one_pair_is_damped_at_1_over_root_2():
    k = CFG.gain()
    wn = math.sqrt(CFG.c * k[0])
    zeta = CFG.c * k[1] / (2 * wn)
    assert math.isclose(zeta, 1 / math.sqrt(2), rel_tol=1e-9)


@pytest.mark.parametrize("n", range(2, 13))
def test_stacked_system_is_stable_for_2_to_12_satellites(n):
    assert fc.stable(n, CFG.c, CFG.gain())


@pytest.mark.parametrize("n", [2, 6, 12])
def test_stability_check_fails_for_a_wrong_sign(n):
    assert not fc.stable(n, CFG.c, -CFG.gain())
    assert not fc.stable(n, CFG.c, np.array([-CFG.gain()[0], CFG.gain()[1]]))


def test_global_allocation_keeps_the_differences_and_puts_the_smallest_at_u_min():
    d = np.array([1e-16, -3e-16, 2e-16])
    u = fc.global_allocation(d, fc.U_MIN, fc.U_MAX)
    assert math.isclose(u.min(), fc.U_MIN)
    assert np.allclose(np.diff(u), d)
    big = fc.global_allocation(np.array([5e-15]), fc.U_MIN, fc.U_MAX)
    assert big[1] == fc.U_MAX  # saturated


def test_distributed_allocation_chains_from_u_medium():
    d = np.array([1e-16, 1e-16, -2e-16])
    u = fc.distributed_allocation(d, CFG.u_medium, fc.U_MIN, fc.U_MAX)
    assert u[0] == CFG.u_medium and np.allclose(np.diff(u), d)


def test_drag_area_and_attitude_of_a_1u_cube():
    assert math.isclose(fa.area_for_drag(fc.U_MIN), 0.01, rel_tol=1e-9)  # 100 cm²
    assert math.isclose(fa.area_for_drag(fc.U_MAX), 0.02598, rel_tol=1e-3)  # the report's hexagon
    low, high = fa.area_range((0.1, 0.1, 0.1))
    assert math.isclose(low, 0.01) and math.isclose(high, math.sqrt(3) * 0.01)
    for area in (0.01, 0.012, 0.015, 0.017):
        d = fa.velocity_direction_for_area(area)
        assert math.isclose(fa.projected_area(d, (0.1, 0.1, 0.1)), area, rel_tol=1e-9)
    # beyond what the cube can show, the command is clipped to the corner-on attitude
    assert math.isclose(
        fa.projected_area(fa.velocity_direction_for_area(0.026), (0.1,) * 3), high, rel_tol=1e-9
    )
    q = fa.drag_quaternion(fc.U_MIN)
    assert np.allclose(q, [0, 0, 0, 1])


def test_low_pass_passes_constants_and_attenuates_orbit_frequency_wobble():
    f = fc.LowPass2(cutoff_hz=2e-5, period_s=600)
    for k in range(2000):
        out = f.update(1.0 + 0.1 * math.sin(2 * math.pi * k * 600 / 5800))
    assert abs(out - 1.0) < 0.01


def linear_settling_days(r_weight: float, spacing_deg: float = 60.0) -> float:
    """2 % settling of the linear design θ̈ = C u with the same gain and saturation."""
    cfg = fc.FormationConfig(spacing_deg=spacing_deg, r_weight=r_weight)
    k = cfg.gain()
    theta, rate, t, last, dt = 0.0, 0.0, 0.0, 0.0, 600.0
    ref = math.radians(spacing_deg)
    while t < 600 * 86400:
        u = float(
            np.clip(
                -(k[0] * (theta - ref) + k[1] * rate),
                -(cfg.u_max - cfg.u_min),
                cfg.u_max - cfg.u_min,
            )
        )
        rate += cfg.c * u * dt
        theta += rate * dt
        t += dt
        if abs(theta - ref) > 0.02 * ref:
            last = t
    return last / 86400


def test_two_satellites_settle_at_60_degrees_as_the_linear_design_predicts():
    result = run(sats=2, spacing_deg=60, days=420, step_s=120, period_s=1200, progress=False)
    predicted = linear_settling_days(fc.U_MAX**-2)
    settling = result["settling_time_days"][0]
    print(
        f"\n2 satellites to 60°: settled in {settling:.0f} days (linear design "
        f"{predicted:.0f} days; the report quotes 230 days), saturated "
        f"{100 * result['saturated_fraction']:.1f} % of the controls"
    )
    assert settling is not None and abs(settling / predicted - 1) < 0.2
    assert result["final_error_deg"]["max"] < 0.5
