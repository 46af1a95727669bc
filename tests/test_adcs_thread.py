"""The ADCS thread: TS1.1 timing, the mode state machine of fig. 2.3, configuration,
the housekeeping store, and a PIC reset in the middle of PS."""

from __future__ import annotations

import sqlite3

import numpy as np
import pytest

from fakes.simbus import SimBus, emulated_board
from flightsw import config as cfgmod
from flightsw.adcs_thread import AdcsThread
from flightsw.ads.config import ConfigError, ProcessingConfig
from flightsw.config import AdcsConfig, ConfigFile, ModeConfig
from flightsw.hkstore import RETENTION_EVERY, HkRecord, HousekeepingStore, integrity_ok
from flightsw.modes import ModeMachine, ObcMode, PlanEntry, TickInput
from flightsw.pic_client import PicClient
from flightsw.scheduler import PeriodicScheduler, SimulatedClock, Tick
from flightsw.telecommands import Telecommands
from hal.icd import protocol as p
from tools.sim.scenario import START_UNIX as START


def machine(**kw) -> ModeMachine:
    return ModeMachine(ModeConfig(**kw))


def run_to(m: ModeMachine, t: float, pic: p.Mode, rate: float | None = None):
    return m.step(TickInput(t, pic, rate))


# --- fig. 2.3, transition by transition ------------------------------------------------------


def test_a_power_on_goes_to_init_without_resetting_the_pic():
    m = machine()
    assert run_to(m, 0, p.Mode.INIT) is None
    assert m.mode is ObcMode.INIT and m.transitions[-1].label == "A"


def test_an_obc_restarted_beside_a_running_pic_brings_it_to_fs():
    m = machine()
    run_to(m, 0, p.Mode.PS)
    assert run_to(m, 1, p.Mode.PS) is p.Mode.FS
    assert m.mode is ObcMode.FS and "found in PS" in m.transitions[-1].cause


def test_b_init_to_fs_when_the_pic_finishes_its_self_test():
    m = machine()
    run_to(m, 0, p.Mode.INIT)
    assert run_to(m, 1, p.Mode.INIT) is None and m.mode is ObcMode.INIT
    run_to(m, 2, p.Mode.FS)
    assert m.mode is ObcMode.FS and m.transitions[-1].label == "B"


def booted(**kw) -> ModeMachine:
    m = machine(**kw)
    run_to(m, 0, p.Mode.INIT)
    run_to(m, 1, p.Mode.FS)
    return m


def test_e_fs_to_dt_on_command_and_the_pic_is_told():
    m = booted()
    m.command(ObcMode.DT)
    assert run_to(m, 2, p.Mode.FS) is p.Mode.DT
    assert m.mode is ObcMode.DT and m.transitions[-1].label == "E"


def test_f_dt_to_ps_when_the_rate_stays_low_for_the_hold_time():
    m = booted(detumbled_rate_deg_s=0.5, detumbled_hold_s=100)
    m.command(ObcMode.DT)
    run_to(m, 2, p.Mode.FS)
    for t in range(3, 50):
        run_to(m, t, p.Mode.DT, rate=2.0)
    for t in range(50, 140):  # a single fast tick restarts the hold
        run_to(m, t, p.Mode.DT, rate=0.3 if t != 90 else 0.8)
    assert m.mode is ObcMode.DT
    for t in range(140, 200):
        run_to(m, t, p.Mode.DT, rate=0.3)
    assert m.mode is ObcMode.PS and m.transitions[-1].label == "F"
    assert m.transitions[-1].t == 191  # 100 s after the last fast tick


def test_d_dt_to_fs_on_timeout():
    m = booted(detumble_timeout_s=600)
    m.command(ObcMode.DT)
    run_to(m, 2, p.Mode.FS)
    for t in range(3, 700):
        run_to(m, t, p.Mode.DT, rate=5.0)
    assert m.mode is ObcMode.FS
    assert [tr.label for tr in m.transitions][-1] == "D"
    assert m.transitions[-1].t == 602


def ps_machine() -> ModeMachine:
    m = booted()
    m.command(ObcMode.PS)
    run_to(m, 2, p.Mode.FS)
    return m


def test_h_and_g_by_command():
    m = ps_machine()
    m.command(ObcMode.CAM)
    assert run_to(m, 3, p.Mode.PS) is p.Mode.CAM and m.transitions[-1].label == "H"
    m.command(ObcMode.PS)
    assert run_to(m, 4, p.Mode.CAM) is p.Mode.PS and m.transitions[-1].label == "G"


def test_h_and_g_by_the_flight_plan():
    m = ps_machine()
    m.add_plan_entry(PlanEntry(100, 160, 57.05, 9.92))
    for t in range(3, 100):
        run_to(m, t, p.Mode.PS)
    assert m.mode is ObcMode.PS
    assert run_to(m, 100, p.Mode.PS) is p.Mode.CAM and m.transitions[-1].label == "H"
    assert m.camera_target.latitude_deg == 57.05
    for t in range(101, 160):
        run_to(m, t, p.Mode.CAM)
    run_to(m, 160, p.Mode.CAM)
    assert m.mode is ObcMode.PS and m.transitions[-1].label == "G"
    assert m.plan == []


def test_fail_any_to_off_then_soft_reset():
    m = ps_machine()
    for t in range(3, 3 + m.config.pic_fail_ticks):
        run_to(m, t, None)
    assert m.mode is ObcMode.OFF and m.transitions[-1].label == "fail"
    assert run_to(m, 20, None) is p.Mode.INIT and m.mode is ObcMode.INIT  # A: soft reset
    assert m.transitions[-1].cause == "soft reset of the PIC"


@pytest.mark.parametrize("target", [ObcMode.FS, ObcMode.DT, ObcMode.PS, ObcMode.CAM])
@pytest.mark.parametrize("source", [ObcMode.FS, ObcMode.DT, ObcMode.PS, ObcMode.CAM])
def test_the_dhcs_can_force_every_mode_from_every_mode(source, target):
    m = booted()
    m.command(source)
    run_to(m, 2, p.Mode.FS)
    assert m.mode is source
    m.command(target)
    run_to(m, 3, p.Mode[source.value])
    assert m.mode is target


def test_init_and_off_cannot_be_commanded():
    with pytest.raises(ValueError, match="cannot be commanded"):
        machine().command(ObcMode.INIT)


def test_a_pic_reporting_init_in_ps_is_commanded_back():
    m = ps_machine()
    assert run_to(m, 3, p.Mode.INIT) is p.Mode.PS
    assert m.resyncs == 1 and m.transitions[-1].label == "resync"


# --- the thread on the emulated board ---------------------------------------------------------


CONSTANT_SCENE = AdcsConfig(ads=ProcessingConfig(plausibility=False))  # the scene is on no orbit


def make_thread(store=None, config_file=None, config=None):
    """A thread on the constant scene (whose vectors the plausibility checks would refuse:
    it is on no orbit), with the checks off unless ``config`` or the file says otherwise."""
    if config is None and config_file is None:
        config = CONSTANT_SCENE
    clock = SimulatedClock()
    bus = SimBus(emulated_board(), clock=clock.now)
    thread = AdcsThread(
        PicClient(bus),
        utc_now=lambda: START + clock.now(),
        store=store,
        config_file=config_file,
        config=config,
    )
    return clock, bus, thread


def test_ts1_1_two_simulated_hours_of_ticks_exactly_one_second_apart(tmp_path):
    store = HousekeepingStore(tmp_path / "hk.db", commit_every=60)
    clock, _, thread = make_thread(store)
    stats = PeriodicScheduler(clock).run(thread.tick, duration=7200)
    store.close()
    store = HousekeepingStore(tmp_path / "hk.db")
    times = [r.t for r in store.query()]
    assert stats.ticks == 7200 and stats.overruns == 0 and len(times) == 7200
    assert all(b - a == 1.0 for a, b in zip(times, times[1:], strict=False))
    assert integrity_ok(tmp_path / "hk.db")


def test_a_pic_reset_in_the_middle_of_ps_is_back_in_ps_within_3_ticks():
    clock, bus, thread = make_thread()
    sched = PeriodicScheduler(clock)
    thread.modes.command(ObcMode.PS)
    sched.run(thread.tick, duration=5)
    assert thread.last.housekeeping.mode is p.Mode.PS
    bus.emulator.firmware.inject_upset("mode", bit=2)  # SEU: the watchdog resets the PIC
    seen = []
    for k in range(5, 10):
        clock.sleep_until(float(k))
        seen.append(thread.tick(type("T", (), {"index": k, "lateness": 0.0})()).housekeeping.mode)
    first_init = seen.index(p.Mode.INIT)
    assert p.Mode.PS in seen[first_init + 1 : first_init + 4]
    assert thread.modes.mode is ObcMode.PS and thread.modes.resyncs == 1


def test_the_thread_boots_through_init_to_fs_and_estimates_an_attitude():
    clock, _, thread = make_thread()
    PeriodicScheduler(clock).run(thread.tick, duration=5)
    labels = [t.label for t in thread.modes.transitions]
    assert labels[:2] == ["A", "B"] and thread.modes.mode is ObcMode.FS
    assert thread.last.ads.estimate.q is not None
    assert thread.last.ads.albedo_scale == thread.ads.albedo_scale.scale  # reported


# --- configuration ------------------------------------------------------------------------


def test_default_config_file_matches_the_code_defaults():
    from pathlib import Path

    text = (Path(__file__).parent.parent / "config" / "default.toml").read_text()
    assert cfgmod.loads(text) == AdcsConfig()


@pytest.mark.parametrize(
    "key,value,field",
    [
        ("ads.igrf_degree", "14", "ads.igrf_degree"),
        ("ads.sun_calibration", "[1, 1]", "ads.sun_calibration"),
        ("ads.blacklist.sun", "[9]", "ads.blacklist.sun"),
        ("ads.albedo_correction", '"sometimes"', "ads.albedo_correction"),
        ("modes.detumble_timeout_s", "1", "modes.detumble_timeout_s"),
        ("ads.no_such_thing", "1", "ads: unknown key"),
        ("nope.x", "1", "unknown section"),
        ("orbit.tle", '["1 x", "2 y"]', "orbit.tle"),
    ],
)
def test_s2_rejected_uploads_name_the_field_and_change_nothing(key, value, field):
    base = AdcsConfig()
    with pytest.raises(ConfigError, match=field.replace(".", r"\.").replace("[", r"\[")):
        cfgmod.with_value(base, key, value)
    assert base == AdcsConfig()


def test_s2_each_item_can_be_uploaded():
    c = AdcsConfig()
    c = cfgmod.with_value(c, "ads.sun_calibration", "[1.1, 1, 1, 0.9, 1, 1]")  # S2.4
    c = cfgmod.with_value(c, "ads.panel_calibration", "[2, 2, 2, 2, 2]")  # S2.5
    c = cfgmod.with_value(c, "ads.mag_scale", "[1.01, 0.99, 1]")  # S2.6
    c = cfgmod.with_value(c, "ads.mag_offset_t", "[1e-6, 0, -1e-6]")
    c = cfgmod.with_value(c, "ads.blacklist.sun", "[2]")  # S2.2
    c = cfgmod.with_value(c, "ads.set_reset", "false")  # S2.3
    c = cfgmod.with_value(c, "ads.albedo_correction", "off")  # S2.7
    c = cfgmod.with_value(c, "ads.sunlight_threshold_a", "2e-4")  # S2.8
    c = cfgmod.with_value(c, "ads.operation", "secondary")
    assert c.ads.sun_calibration[0] == 1.1 and c.ads.blacklist.sun == {2}
    assert not c.ads.set_reset and c.ads.operation.value == "secondary"
    assert cfgmod.loads(cfgmod.dumps(c)) == c


def test_a_new_operation_restarts_attitude_determination_but_keeps_the_albedo_scale():
    _, _, thread = make_thread()
    learnt = thread.ads.albedo_scale
    shaded = np.array([0, 0.3, 0, 0, 0, 0])  # -X, away from the Sun, reads 1.2 x the model
    learnt.update(shaded, shaded / 1.2, np.array([1.0, 0, 0]), 1.0, 1.0)
    before = thread.ads
    thread._apply_config(cfgmod.with_value(thread.config, "ads.operation", "secondary"))
    assert thread.ads is not before and thread.ads.selector.config.operation.value == "secondary"
    assert thread.ads.albedo_scale is learnt and learnt.scale == pytest.approx(1.2)


def test_config_file_is_replaced_atomically(tmp_path):
    f = ConfigFile(tmp_path / "adcs.toml")
    f.save(AdcsConfig())
    new = cfgmod.with_value(AdcsConfig(), "ads.igrf_degree", "6")
    f.save(new)
    assert f.load() == new
    assert [x.name for x in tmp_path.iterdir()] == ["adcs.toml"]  # no temporary left behind


def test_an_upload_is_persisted_before_it_is_acknowledged_and_applied_at_the_next_tick(tmp_path):
    f = ConfigFile(tmp_path / "adcs.toml")
    clock, _, thread = make_thread(config_file=f)
    sched = PeriodicScheduler(clock)
    sched.run(thread.tick, duration=2)
    reply = Telecommands(thread).handle(
        {"cmd": "config_set", "key": "ads.igrf_degree", "value": "6"}
    )
    assert reply == {"ok": True, "persisted": True}
    assert f.load().ads.igrf_degree == 6  # on disk already
    assert thread.ads.config.igrf_degree == 13  # not yet in effect
    thread.tick(type("T", (), {"index": 2, "lateness": 0.0})())
    assert thread.ads.config.igrf_degree == 6


# --- housekeeping store ----------------------------------------------------------------------


def record(t: float) -> HkRecord:
    return HkRecord(
        t,
        int(t),
        "FS",
        "FS",
        0,
        b"\x00" * 31,
        {"mag_x": 1},
        [0, 0, 0, 1],
        [0, 0, 0],
        {},
        0.0,
        {"transactions": 1},
    )


def test_store_retention_and_range_query(tmp_path):
    store = HousekeepingStore(tmp_path / "hk.db", retention_days=1 / 24)  # one hour
    for t in range(0, 7200):
        store.append(record(float(t)))
    # the last hour of ticks, deleted in batches while flying, exactly at rest
    assert 3600 <= store.count() < 3600 + RETENTION_EVERY
    rows = store.range(7000, 7010)
    assert [r.t for r in rows] == [float(x) for x in range(7000, 7011)]
    assert store.latest().t == 7199.0
    store.close()
    assert store.count() == 3600 and store.query()[0].t == 3600.0


def test_uncommitted_rows_are_not_served(tmp_path):
    store = HousekeepingStore(tmp_path / "hk.db", commit_every=10)
    for t in range(15):
        store.append(record(float(t)))
    assert store.latest().t == 9.0  # rows 10-14 are not acknowledged yet
    other = sqlite3.connect(tmp_path / "hk.db")
    assert other.execute("SELECT count(*) FROM hk").fetchone()[0] == 10


def _rss_kb() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


@pytest.mark.slow
def test_24_simulated_hours_keep_memory_growth_under_10_mb(tmp_path):
    store = HousekeepingStore(tmp_path / "hk.db", commit_every=60)
    clock, _, thread = make_thread(store)
    sched = PeriodicScheduler(clock)
    sched.run(thread.tick, duration=600)  # warm up: caches, first allocations
    before = _rss_kb()
    sched = PeriodicScheduler(clock)
    sched.run(thread.tick, duration=86400)
    growth_mb = (_rss_kb() - before) / 1024
    print(f"\n24 simulated hours: RSS growth {growth_mb:.1f} MB, {store.count()} rows stored")
    store.close()
    assert growth_mb < 10


def test_in_ps_the_attitude_error_against_the_sun_corner_reaches_the_pic():
    import dataclasses

    from flightsw.ads.quaternion import attitude_matrix
    from flightsw.config import ControlConfig
    from flightsw.guidance import as_slew
    from flightsw.reference import error_reference, power_save_reference, smallest_turn_onto
    from hal.icd.pointing import SUN_CORNER_BODY

    # Held (the slew off), then slewing: the tick starts in PS far from the Sun.
    for control in (
        ControlConfig(disturbance_feed_forward=False),  # the default: no slew
        ControlConfig(disturbance_feed_forward=False, slew_above_deg=4.0),
    ):
        clock, bus, thread = make_thread()
        thread._apply_config(dataclasses.replace(thread.config, control=control))
        thread.modes.command(ObcMode.PS)
        PeriodicScheduler(clock).run(thread.tick, duration=6)
        assert thread.reference_writes >= 3
        written = bus.emulator.firmware.reference
        est = thread.last.ads
        q, w, refs = est.estimate.q, est.estimate.w, est.references
        if control.slew_above_deg < 180.0:
            assert thread.guidance.slewing
            turn, _ = smallest_turn_onto(attitude_matrix(q), SUN_CORNER_BODY, refs.sun_eci)
            expected = as_slew(error_reference(q, w, turn), control)
        else:
            assert not thread.guidance.slewing
            expected = error_reference(
                q, w, power_save_reference(refs.sun_eci, refs.r_eci_m, refs.v_eci_m_s)
            )
        assert max(abs(a - b) for a, b in zip(written.q, expected.q, strict=True)) < 1e-4


def test_the_known_disturbance_is_fed_forward_as_an_equivalent_attitude_error():
    """δq₁₋₃ += τ_d/k_p, τ_d = m̂ × B + gravity gradient: the PIC's PD then cancels τ_d."""
    import dataclasses

    import numpy as np

    from flightsw.ads.dynamics import INERTIA_SCB, gravity_gradient_torque
    from flightsw.ads.quaternion import attitude_matrix
    from flightsw.guidance import as_slew
    from flightsw.reference import error_reference, smallest_turn_onto
    from hal.icd.pointing import SUN_CORNER_BODY

    clock, bus, thread = make_thread()
    control = dataclasses.replace(thread.config.control, slew_above_deg=4.0)
    thread._apply_config(dataclasses.replace(thread.config, control=control))
    thread.modes.command(ObcMode.PS)
    PeriodicScheduler(clock).run(thread.tick, duration=6)
    thread.ads.selector.ekf.m = np.array([2e-4, -1e-4, 3e-4])  # as if estimated
    sent = []
    real = thread.pic.set_reference
    thread.pic.set_reference = lambda ref: (sent.append(ref), real(ref))[1]
    record = thread.tick(Tick(6, 6.0, 6.0))
    est, refs = record.ads.estimate, record.ads.references
    # Far from the Sun at the start: PS slews, and the disturbance is fed forward into the
    # slew's error as into the hold's (the PIC's k_p is PS's either way).
    assert thread.guidance.slewing
    turn, _ = smallest_turn_onto(attitude_matrix(est.q), SUN_CORNER_BODY, refs.sun_eci)
    plain = as_slew(error_reference(est.q, est.w, turn), thread.config.control)
    b = record.ads.measurements.field_body_t
    tau = np.cross(est.residual_dipole_am2, b) + gravity_gradient_torque(
        attitude_matrix(est.q) @ refs.r_eci_m, INERTIA_SCB
    )
    kp, _ = thread.config.control.magnetorquer_gains()
    expected = np.array(plain.q[:3]) + tau / kp
    if np.linalg.norm(expected) > 0.99:  # the direction, at most 0.99 (a unit quaternion)
        expected *= 0.99 / np.linalg.norm(expected)
    assert np.allclose(np.array(sent[-1].q[:3]), expected, atol=1e-12)
    assert sent[-1].w == plain.w
    assert abs(np.linalg.norm(sent[-1].q) - 1) < 1e-12


def test_the_sun_corner_reference_points_the_corner_at_the_sun():
    import numpy as np

    from flightsw.ads.quaternion import attitude_matrix
    from flightsw.reference import SUN_CORNER_BODY, power_save_reference

    sun = np.array([0.3, 0.9, 0.31])
    sun /= np.linalg.norm(sun)
    q = power_save_reference(sun, np.array([7e6, 0, 0]), np.array([0, 7.5e3, 0]))
    assert np.allclose(attitude_matrix(q) @ sun, SUN_CORNER_BODY, atol=1e-9)


def test_missed_deadlines_are_counted_and_stored(tmp_path):
    store = HousekeepingStore(tmp_path / "hk.db")
    clock, _, thread = make_thread(store)
    original = thread.tick

    def slow(t):
        record = original(t)
        if t.index == 3:
            clock.advance(2.5)  # an overrun: deadlines 4 and 5 pass
        return record

    PeriodicScheduler(clock).run(slow, duration=10)
    store.close()
    rows = HousekeepingStore(tmp_path / "hk.db").query()
    assert [r.tick for r in rows] == [0, 1, 2, 3, 6, 7, 8, 9]
    assert rows[-1].validity["missed_deadlines"] == 2 and rows[-1].validity["overruns"] == 1


def test_an_uploaded_inertia_restarts_attitude_determination_and_none_restores_the_design():
    """Ground's measured inertia, uploaded, is flown from the next ADS it builds (the
    selector's filter is made for one inertia); ``none`` sets a setting whose default is
    none back to it, and is refused where a value is required."""
    from flightsw.ads.dynamics import INERTIA_SCB

    _, _, thread = make_thread()
    before = thread.ads
    value = "[0.0025, 0.0021, 0.0019, 1e-5, -2e-5, 3e-5]"
    measured = cfgmod.with_value(thread.config, "ads.inertia_kg_m2", value)
    thread._apply_config(measured)
    assert thread.ads is not before
    assert thread.ads.selector.ekf.inertia[0, 0] == 0.0025 and thread.ads.inertia[1, 2] == 3e-5
    assert cfgmod.loads(cfgmod.dumps(measured)) == measured
    again = thread.ads
    thread._apply_config(cfgmod.with_value(measured, "ads.albedo_scale_time_s", "900"))
    assert thread.ads is again  # a setting the filter is not built from: it flies on
    restored = cfgmod.with_value(measured, "ads.inertia_kg_m2", "none")
    assert restored.ads.inertia_kg_m2 is None
    thread._apply_config(restored)
    assert thread.ads.inertia is INERTIA_SCB
    with pytest.raises(ConfigError, match="ads.igrf_degree"):
        cfgmod.with_value(restored, "ads.igrf_degree", "none")


@pytest.mark.parametrize(
    "key,value,reads",
    [
        ("ads.sun_sigma_deg", "2.0", lambda ekf: ekf.config.sigma_sun),
        ("ads.unmodelled_torque_nm", "1e-9", lambda ekf: ekf.config.q_rate),
        ("ads.settled_torque_nm", "3e-9", lambda ekf: ekf.config.q_rate_settled),
        ("ads.inertia_uncertainty", "0.02", lambda ekf: ekf.config.p0_inertia),
        ("ads.igrf_degree", "6", lambda ekf: ekf.config.sigma_field),
    ],
)
def test_an_upload_of_a_filter_setting_is_in_effect_at_once_not_after_a_restart(key, value, reads):
    """The selector reads the filter's errors and noise when it is built: an acknowledged
    upload of one of them builds a new one (until 2026-12-21 the running filter kept the
    old values until the process restarted), and flies what a fresh process would."""
    from flightsw.ads.pipeline import build_selector

    _, _, thread = make_thread()
    before = reads(thread.ads.selector.ekf)
    calibrations = thread.ads.mag_calibration, thread.ads.sun_gains, thread.ads.albedo_scale
    new = cfgmod.with_value(thread.config, key, value)
    thread._apply_config(new)
    assert reads(thread.ads.selector.ekf) != before
    assert reads(thread.ads.selector.ekf) == reads(build_selector(new.ads).ekf)
    # what was learnt of the sensors and the Earth is kept
    assert (thread.ads.mag_calibration, thread.ads.sun_gains, thread.ads.albedo_scale) == (
        calibrations
    )
