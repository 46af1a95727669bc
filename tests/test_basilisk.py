"""The Basilisk world against ours: the same satellite at the same position and time.

One orbit of a 2 pm sun-synchronous orbit in June 2026 (WMM2025's span), torque-free so
that the attitudes can be compared, flown by both worlds side by side: the field (WMM's
main field against our IGRF-14 of the same degree), the Sun, the eclipse's entry and
exit, the attitude, and the albedo on each face (both on the CERES 1° map, no weather).
Skipped, with the reason, where ``bsk`` is not installed (the ``basilisk`` extra).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("Basilisk", reason="the Basilisk world needs bsk (the 'basilisk' extra)")

from fakes.basilisk import BasiliskWorld  # noqa: E402
from fakes.simworld import make_world  # noqa: E402
from fakes.world import World  # noqa: E402
from fakes.world.frames import calendar_unix  # noqa: E402
from fakes.world.orbit import make_tle  # noqa: E402
from fakes.world.spacecraft import Spacecraft  # noqa: E402
from tools import basilisk_check  # noqa: E402
from tools.basilisk_check import ORBIT_S, START  # noqa: E402
from tools.basilisk_check import config as _config  # noqa: E402


@pytest.fixture(scope="module")
def orbit() -> dict:
    """One orbit of both worlds at 1 s steps, compared (tools/basilisk_check.py)."""
    return basilisk_check.compare(ORBIT_S)


def test_the_field_is_within_20_nt_of_our_igrf(orbit):
    field = orbit["field_difference_nt"]
    assert field["samples"] == ORBIT_S // basilisk_check.SAMPLE_S
    assert field["max"] < 20.0, f"WMM against IGRF: worst {field['max']:.1f} nT"


def test_the_sun_is_within_a_hundredth_of_a_degree(orbit):
    assert orbit["sun_difference_deg_max"] < 0.01


def test_eclipse_entry_and_exit_within_a_second(orbit):
    ours, theirs = orbit["eclipse_crossings_s"]["ours"], orbit["eclipse_crossings_s"]["basilisk"]
    assert len(ours) == 2, "the orbit has one eclipse"
    assert np.allclose(theirs, ours, atol=1.0)


def test_torque_free_attitudes_agree_within_a_hundredth_of_a_degree(orbit):
    assert orbit["end_t"] == pytest.approx([ORBIT_S, ORBIT_S])
    assert orbit["attitude_difference_deg"] < 0.01
    assert orbit["attitude_turned_deg"] > 5  # the tumble really turned the body


def test_albedo_on_each_face_agrees_over_the_same_map(orbit):
    """Both worlds integrate the CERES 1° map under the satellite, ours over a
    Gauss-Legendre cap, Basilisk cell by cell: the sum over the faces within 3 %, each
    lit face (> 5 W/m²) within 5 % in 90 % of the samples."""
    albedo = orbit["albedo"]
    assert albedo["lit_samples"] > 100
    assert 0.97 < albedo["sum_ratio_min"] and albedo["sum_ratio_max"] < 1.03
    assert albedo["face_within_5_percent"] > 0.9


def test_wheels_store_the_momentum_the_motors_give():
    cfg = _config(reaction_wheels=True, albedo_enabled=False)
    world = make_world(cfg)
    torque = np.array([1e-5, -2e-5, 0.0])
    for _ in range(100):
        world.step(1.0, wheel_torque_nm=torque)
    assert np.allclose(world.wheel_momentum, 100 * torque, atol=2e-7)
    with pytest.raises(ValueError, match="without reaction wheels"):
        make_world(_config(albedo_enabled=False)).step(1.0, wheel_torque_nm=torque)


def test_coils_and_residual_dipole_turn_the_satellite_in_the_field():
    """m × B from Basilisk's MtbEffector: with a coil dipole the spin changes as ours."""
    craft = Spacecraft(residual_dipole_am2=(2e-3, 0.0, 0.0))
    cfg = _config(spacecraft=craft, w0_rad_s=(0.0, 0.0, 0.0), albedo_enabled=False)
    ours, theirs = World(cfg), BasiliskWorld(cfg)
    coil = np.array([0.0, 0.05, 0.0])
    for _ in range(60):
        a, b = ours.step(1.0, coil), theirs.step(1.0, coil)
    assert np.linalg.norm(b.w_body) > 1e-4  # it turned
    assert np.linalg.norm(b.w_body - a.w_body) < 0.02 * np.linalg.norm(a.w_body)


def test_a_start_outside_the_field_models_years_is_refused():
    with pytest.raises(ValueError, match="WMM2025"):
        BasiliskWorld(_config(start_unix=calendar_unix(2003, 6, 21, 12, 45), tle=None))


def test_a_tle_years_before_the_start_is_refused_not_flown_for_years():
    old = make_tle(calendar_unix(2003, 6, 21, 12, 45))
    with pytest.raises(ValueError, match="days before the start"):
        BasiliskWorld(_config(tle=old, albedo_enabled=False))


def test_sim_url_selects_the_basilisk_world():
    from urllib.parse import parse_qs, urlsplit

    from fakes.simbus import open_url
    from flightsw.pic_client import PicClient
    from hal.bus import BusUrlError

    tle = make_tle(START)
    url = urlsplit("sim://?world=basilisk&seed=1")
    bus = open_url(url, parse_qs(url.query), clock=lambda: 5.0, orbit=(tle, START))
    assert isinstance(bus.world, BasiliskWorld)
    hk = PicClient(bus).read_housekeeping()  # a real Appendix G transaction
    assert bus.world.t == pytest.approx(START + 5.0)  # the world stepped to the clock
    assert hk is not None
    bad = urlsplit("sim://?world=stk")
    with pytest.raises(BusUrlError, match="own or basilisk"):
        open_url(bad, parse_qs(bad.query), orbit=(tle, START))


def test_adcs_sim_flies_ts5_on_basilisk():
    """The whole chain — Basilisk, the front ends, the emulated PIC, the Appendix G bus,
    the OBC's ADS — from the command line."""
    out = subprocess.run(
        [sys.executable, "-m", "tools.cli", "sim", "ts5.3c", "--world", "basilisk",
         "--duration", "120"],
        capture_output=True, text=True, timeout=240, check=True,
    )  # fmt: skip
    import json

    result = json.loads(out.stdout)
    assert result["conditions"]["world"] == "basilisk"
    assert result["conditions"]["start_utc"].startswith("2026-06-21T12:45")
    assert result["convergence_time_s"] is not None
