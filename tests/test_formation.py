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


# The report's two-satellite case, on steps coarser than the command's (for test time).
TWO_SATS = dict(sats=2, spacing_deg=60, step_s=120, period_s=1200, progress=False)


@pytest.mark.slow  # a long simulation (20-55 s): pytest -m slow
def test_two_satellites_settle_at_60_degrees_as_the_linear_design_predicts():
    result = run(days=420, **TWO_SATS)
    predicted = linear_settling_days(fc.U_MAX**-2)
    settling = result["settling_time_days"][0]
    print(
        f"\n2 satellites to 60°: settled in {settling:.0f} days (linear design "
        f"{predicted:.0f} days; the report quotes 230 days), saturated "
        f"{100 * result['saturated_fraction']:.1f} % of the controls"
    )
    assert settling is not None and abs(settling / predicted - 1) < 0.2
    assert result["final_error_deg"]["max"] < 0.5
    # the report's step asks for K₁·60° = u_max at once, more than the u_max − u_min the
    # pair has: its own design saturates at the start (the report says it does not)
    assert result["saturated_fraction"] > 0


REPORT_SETTLING_DAYS = 2e7 / 86400  # §4.7: "2×10^7 [s], equivalent to 230 days"


@pytest.mark.slow  # a long simulation (20-55 s): pytest -m slow
def test_two_satellites_on_a_planned_path_settle_as_the_report_says_without_saturation():
    result = run(days=300, plan_share=0.5, **TWO_SATS)
    settling = result["settling_time_days"][0]
    print(
        f"\n2 satellites to 60° on a path asking half the differential drag: settled in "
        f"{settling:.0f} days (report {REPORT_SETTLING_DAYS:.0f}), path "
        f"{result['plan_days'][0]:.0f} days, overshoot {result['overshoot_deg']:.2f}°"
    )
    assert settling is not None and abs(settling / REPORT_SETTLING_DAYS - 1) < 0.2
    assert result["saturated_fraction"] == 0.0
    assert result["overshoot_deg"] < 0.02 * 60
    assert result["final_error_deg"]["max"] < 0.5


def test_a_planned_path_starts_and_ends_at_rest_and_asks_for_no_more_than_planned():
    plan = fc.plan_angle(0.0, math.pi / 3, 100.0, max_accel=1e-14)
    assert plan.at(0.0) == (0.0, 0.0, 0.0)  # before it starts: at the start, at rest
    assert plan.at(100.0 + plan.duration_s) == (math.pi / 3, 0.0, 0.0)
    ts = np.linspace(100.0, 100.0 + plan.duration_s, 2001)
    angle, rate, accel = np.array([plan.at(t) for t in ts]).T
    assert np.max(np.abs(accel)) == pytest.approx(1e-14, rel=1e-5)
    assert np.all(np.diff(angle) >= 0)  # monotonic, no overshoot in the path itself
    # the three are consistent: the rate integrates to the angle, the acceleration to the rate
    h = ts[1] - ts[0]
    assert np.allclose(np.cumsum(rate[:-1] + rate[1:]) * h / 2, angle[1:], atol=1e-5)
    assert np.allclose(np.cumsum(accel[:-1] + accel[1:]) * h / 2, rate[1:], atol=1e-12)
    with pytest.raises(ValueError):
        fc.plan_angle(0.0, 1.0, 0.0, max_accel=0.0)


def test_the_planned_acceleration_is_shared_among_the_neighbour_pairs():
    cfg = fc.FormationConfig(plan_share=0.5)
    whole = cfg.c * (cfg.u_max - cfg.u_min)
    assert cfg.plan_acceleration(2) == pytest.approx(0.5 * whole)
    assert cfg.plan_acceleration(8) == pytest.approx(0.5 * whole / 7)
    with pytest.raises(ValueError):
        fc.FormationConfig().plan_acceleration(2)


@pytest.mark.slow
@pytest.mark.timeout(1800)
def test_eight_satellites_from_one_place_converge_global_at_u_min_distributed_slower():
    """Fig. 4.13-4.15: eight satellites at 45° from the same place. Global: every pair
    settles and every u ends at u_min. Distributed: the 1.25× derivative gain lowers the
    overshoot, convergence is slower than global, and u ends near u_medium."""
    common = dict(sats=8, spacing_deg=45, start="same", progress=False)
    glob = run(algorithm="global", days=700, **common)
    assert all(s is not None for s in glob["settling_time_days"])
    assert glob["final_error_deg"]["max"] < 0.5
    assert np.allclose(glob["u_final_kg_m"], fc.U_MIN, rtol=0.02)
    plain = run(algorithm="distributed", days=1200, **common)
    damped = run(algorithm="distributed", days=1200, derivative_factor=1.25, **common)
    assert damped["overshoot_deg"] < plain["overshoot_deg"]
    assert all(s is not None for s in damped["settling_time_days"])
    assert max(damped["settling_time_days"]) > max(glob["settling_time_days"])
    assert np.allclose(damped["u_final_kg_m"], CFG.u_medium, rtol=0.05)


def test_radiation_pressure_pushes_from_the_sun_and_stops_in_the_shadow():
    from fakes.world.orbit import solar_radiation_acceleration

    sun = np.array([1.0, 0.0, 0.0])
    a = solar_radiation_acceleration(sun, np.array([0.01, 0.02]), 1.0, lit=np.array([1, 0]))
    assert a[0, 0] < 0 and np.allclose(a[0, 1:], 0)
    assert np.allclose(a[1], 0.0)
    assert math.isclose(-a[0, 0], 4.56e-6 * 0.01)


@pytest.mark.slow  # a long simulation (20-55 s): pytest -m slow
def test_radiation_pressure_is_felt_by_the_formation_and_stays_a_perturbation():
    """The pressure on the areas the drag commands show (comparable to drag at 600 km,
    but along the Sun line, so it mostly cancels over an orbit)."""
    with_srp, without = run(days=60, srp=True, **TWO_SATS), run(days=60, **TWO_SATS)
    assert with_srp["srp"] is True and without["srp"] is False
    moved = abs(with_srp["final_error_deg"]["max"] - without["final_error_deg"]["max"])
    print(f"\n60 days with radiation pressure: the angle moved by {moved:.4f}°")
    assert 1e-4 < moved < 1.0


def test_the_formation_plot_is_drawn_where_it_is_asked_for(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    from tools.formation import plot

    monkeypatch.chdir(tmp_path)
    result = run(days=5, plan_share=0.5, keep_series=True, **TWO_SATS)
    png = tmp_path / "out" / "f.png"
    png.parent.mkdir()
    plot(result.pop("series"), result, str(png))
    assert png.stat().st_size > 10_000
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # nothing written anywhere else


def test_overshoot_is_how_far_past_the_reference_never_negative():
    from tools.formation import overshoot_deg

    from_below = np.array([[50.0], [58.0], [61.5], [60.2], [60.0]])
    assert overshoot_deg(from_below, 60.0) == pytest.approx(1.5)
    from_above = np.array([[70.0], [62.0], [59.0], [60.0]])
    assert overshoot_deg(from_above, 60.0) == pytest.approx(1.0)
    never_crossed = np.array([[50.0], [55.0], [59.9]])
    assert overshoot_deg(never_crossed, 60.0) == 0.0  # the old max(angle − ref) was −0.1
