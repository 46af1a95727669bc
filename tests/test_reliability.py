"""Reliability: faults injected on the bus, in the PIC and in the sensors, against the
flight software in closed loop (ADS report §3.6, §5.5, appendix A.1.2). The figures of
the full campaigns come from ``python -m tools.reliability``; these are the same checks
at a size for the default run."""

from __future__ import annotations

import numpy as np
import pytest

from fakes.faults import FaultSpec, FaultSpecError, FaultyBus, corrupt
from fakes.simbus import SimBus, emulated_board
from flightsw.ads.config import Blacklist, ProcessingConfig
from flightsw.ads.pipeline import sensor_family_lost
from flightsw.pic_client import PicClient, PicUnavailable
from hal.bus import BusTimeout, I2CBus
from hal.icd import protocol as p
from tests import test_pic_slave as pic_slave
from tools import reliability
from tools.sim import closed_loop

pytest.importorskip("erfa")


# --- the fault specification ---------------------------------------------------------------


def test_a_fault_spec_reads_rates_and_timed_faults():
    spec = FaultSpec.parse("bus=0.07,seed=3,sun-dead=2@600,mag-stuck=b@10.5,pic-reset@7")
    assert spec.bus_rate == pytest.approx(0.07) and spec.seed == 3
    assert [(f.kind, f.value, f.at_s) for f in spec.timed] == [
        ("pic-reset", "", 7.0),
        ("mag-stuck", "b", 10.5),
        ("sun-dead", "2", 600.0),
    ]


@pytest.mark.parametrize(
    "bad",
    [
        "warp=1",
        "bus=2",
        "flip=x",
        "sun-dead=7@1",
        "mag-stuck=q",
        "seu=pc",
        "sun-drift=1",
        "nak=0.6,stuck=0.6",
    ],
)
def test_a_bad_fault_spec_is_refused_with_a_message(bad):
    with pytest.raises(FaultSpecError, match=r"\S"):
        FaultSpec.parse(bad)


# --- the checksum's blind spot and the repeated read ------------------------------------------


HOUSEKEEPING_SAMPLES = range(3, 29)  # the sample bytes of an answer, not its mode or errors


def compensating_error(frame: bytes, nth: int = 0) -> bytes:
    return pic_slave.compensating_error(frame, nth, HOUSEKEEPING_SAMPLES)


def test_the_appendix_g_checksum_misses_a_compensating_two_bit_error():
    board = emulated_board()
    board.advance_to(3.0)
    good = board.i2c_write_read(p.read_request(p.Module.HOUSEKEEPING), 31)
    bad = compensating_error(good)
    assert bad != good
    assert p.decode_housekeeping(bad) != p.decode_housekeeping(good)  # accepted, and wrong


class ScriptedBus(I2CBus):
    """Answers reads from a list, in order."""

    def __init__(self, answers: list[bytes]) -> None:
        self.answers = list(answers)

    def write(self, addr7, data):
        pass

    def write_read(self, addr7, data, n):
        return self.answers.pop(0)


def test_a_frame_the_checksum_passes_is_outvoted_by_two_that_agree():
    board = emulated_board()
    board.advance_to(3.0)
    good = board.i2c_write_read(p.read_request(p.Module.HOUSEKEEPING), 31)
    bad = compensating_error(good)
    client = PicClient(ScriptedBus([bad, good, good]))
    hk, raw = client.read_housekeeping_raw()
    assert raw == good and client.counters.disagreements == 1


def test_frames_that_never_agree_are_not_used():
    board = emulated_board()
    board.advance_to(3.0)
    good = board.i2c_write_read(p.read_request(p.Module.HOUSEKEEPING), 31)
    others = [compensating_error(good, nth) for nth in range(3)]
    client = PicClient(ScriptedBus([others[0], good, others[1], others[2]]))
    with pytest.raises(PicUnavailable, match="no two reads agreed"):
        client.read_housekeeping_raw()
    assert client.counters.failures == 1 and client.counters.unconfirmed == 4


def test_the_i2c_bit_of_the_first_read_does_not_make_the_pair_disagree():
    bus = SimBus(emulated_board(), clock=lambda: 3.0)
    bus.emulator.advance_to(3.0)
    bus.emulator.i2c_write(b"\x03\x09\x00")  # a bad checksum: rejected, bit 13 set
    client = PicClient(bus)
    hk = client.read_housekeeping()
    assert p.ErrorFlags.I2C in hk.error
    assert client.counters.disagreements == 0 and client.counters.pic_rejections == 1


@pytest.mark.parametrize("kind", ["flip", "flip2", "drop", "extra"])
def test_corrupt_changes_the_bytes_the_way_its_kind_says(kind):
    import random

    data = bytes(range(31))
    wire = corrupt(data, kind, random.Random(1))
    if kind == "drop":
        assert len(wire) == 30
    elif kind == "extra":
        assert len(wire) == 32
    else:
        flipped = sum(bin(a ^ b).count("1") for a, b in zip(data, wire, strict=True))
        assert flipped == (1 if kind == "flip" else 2)


def test_a_stuck_bus_times_out_and_every_stuck_transaction_is_logged():
    bus = SimBus(emulated_board(), clock=lambda: 3.0)
    faulty = FaultyBus(bus, FaultSpec.parse("stuck=1.0,seed=1"))
    for _ in range(20):
        with pytest.raises(BusTimeout):
            faulty.write_read(0x40, b"\x00", 31)
    assert faulty.counts["stuck"] == 20


# --- bus faults in closed loop ---------------------------------------------------------------


def test_5_percent_bus_faults_no_wrong_frame_reaches_the_ads_and_every_seen_fault_is_counted():
    out = reliability.bus_campaign(transactions=6000, rate=0.05, seed=2)
    assert out["fault_fraction"] >= 0.05
    assert out["wrong_frames_accepted_into_ad"] == 0
    assert out["every_fault_the_master_can_see_counted"], out
    assert out["faults_the_master_can_see"] > 250
    assert out["crashes"] == 0 and out["ads_failures"] == 0 and out["missed_ticks"] == 0
    assert out["housekeeping_rows"] == out["ticks"] and out["housekeeping_integrity"]
    # The writes the OBC cannot see: none taken by the PIC (the reference goes twice and
    # the PIC compares the copies), each rejection reported by bit 13 to the OBC intact.
    assert out["silent_write_faults"]["taken_by_pic"] == 0
    assert out["silent_write_faults"]["rejected_by_pic_reported_by_bit_13"] > 0
    assert out["pic_rejections_reaching_the_obc"] > 0
    assert out["pic_rejections_lost_on_the_bus"] == 0


def test_two_bit_errors_on_a_third_of_all_answers_none_reaches_the_ads():
    run = closed_loop.run("sun-pointing", seed=1, duration=600, faults="flip2=0.3,seed=4")
    inj = run["injected"]
    assert inj["by_kind"]["flip2"] > 300
    assert inj["wrong_frames_accepted"] == 0
    assert inj["obc_counted"]["checksum_errors"] + inj["obc_counted"]["disagreements"] > 0


# --- PIC reset and SEU ----------------------------------------------------------------------


def test_pic_resets_and_upsets_are_seen_within_2_ticks_and_ps_is_back_within_3():
    out = reliability.reset_campaign(events=6, seed=5)
    assert out["detected"] == out["events"] == 6
    assert out["ticks_to_detect_max"] <= 2
    assert out["ticks_back_in_ps_max"] <= 3
    assert out["references_sent_to_a_pic_not_in_ps"] == 0


# --- sensor faults ----------------------------------------------------------------------------


@pytest.mark.slow  # a long simulation (20-55 s): pytest -m slow
def test_each_sensor_fault_is_visible_in_housekeeping_within_5_ticks():
    out = reliability.sensor_campaign(seed=4, at_s=300.0, watch_s=1200.0)
    for spec, figures in out.items():
        assert figures["visible_after_ticks"] is not None, spec
        if "drift" not in spec:  # a drift shows when it passes the checks' tolerance
            assert figures["visible_after_ticks"] <= 5, (spec, figures)


def test_losing_the_magnetometer_moves_the_selector_to_tertiary_operation():
    config = ProcessingConfig(blacklist=Blacklist(mag=frozenset({0, 1})))
    assert sensor_family_lost(config) == "magnetometer"
    assert sensor_family_lost(ProcessingConfig(blacklist=Blacklist(mag=frozenset({2})))) is None
    no_x = Blacklist(sun=frozenset({0, 1}), panel=frozenset({0}))
    assert sensor_family_lost(ProcessingConfig(blacklist=no_x)) == "sun sensors"
    with_panel = Blacklist(sun=frozenset({0, 1}))  # panel 1 stands in for sun sensor 2
    assert sensor_family_lost(ProcessingConfig(blacklist=with_panel)) is None


def test_a_dead_sun_sensor_is_excluded_automatically_only_when_configured():
    n = reliability._lit_sensor(4, 300.0)
    for auto in (True, False):
        seen: dict = {}

        def keep(thread, record, truth, seen=seen):
            seen["thread"] = thread

        closed_loop.run(
            "sun-pointing",
            seed=4,
            duration=400,
            faults=f"sun-dead={n}@300",
            observer=keep,
            ads_options={"auto_exclude": auto},
        )
        thread = seen["thread"]
        if auto:
            assert [(kind, i) for _, kind, i in thread.auto_excluded] == [("sun", n - 1)]
            assert n - 1 in thread.config.ads.blacklist.sun
        else:
            assert thread.auto_excluded == [] and n - 1 not in thread.config.ads.blacklist.sun


# --- soak ------------------------------------------------------------------------------------


def test_a_short_soak_keeps_every_tick_and_reports_memory():
    run = closed_loop.run("mission", seed=5, duration=7300, soak=True)
    assert run["scheduler"]["missed"] == 0
    assert run["housekeeping"]["stored"] == run["scheduler"]["ticks"]
    assert run["housekeeping"]["integrity"]
    memory = run["memory"]
    assert memory["samples"] == 3 and np.isfinite(memory["growth_mb_after_1h"])


@pytest.mark.slow  # a long simulation (20-55 s): pytest -m slow
def test_ts5_3c_with_a_dead_sun_sensor_black_listed_loses_less_than_1_deg_rms():
    """Sun sensor 3 (+Y), the worst of the six in ``tools.reliability blacklisted``."""
    import math

    from tools.sim import ts5

    def sunlit_rms(**kw) -> float:
        s = ts5.ts5_3c(seed=0, keep_series=True, **kw)["series"]
        t, e, lit = (np.asarray(s[k]) for k in ("t", "attitude_error_deg", "sunlit"))
        return math.sqrt(float(np.mean(e[(t >= 1000) & lit] ** 2)))

    healthy = sunlit_rms()
    degraded = sunlit_rms(faults="sun-dead=3@0", blacklist=Blacklist(sun=frozenset({2})))
    assert degraded - healthy < 1.0, (healthy, degraded)


def test_a_magnetometer_black_listed_in_flight_switches_the_running_selector_to_tertiary():
    """The upload reaches the ADS through its configuration; the next tick switches."""
    import dataclasses

    from flightsw.ads.config import Operation
    from flightsw.ads.models.orbit import Orbit
    from flightsw.ads.pipeline import AttitudeDetermination
    from flightsw.config import DEFAULT_TLE

    board = emulated_board()
    ads = AttitudeDetermination(ProcessingConfig(plausibility=False), Orbit.from_tle(*DEFAULT_TLE))
    t0 = Orbit.from_tle(*DEFAULT_TLE).epoch_unix
    for k in range(3):
        board.advance_to(3.0 + k)
        ads.tick(t0 + k, board.firmware.housekeeping())
    assert ads.selector.config.operation is Operation.PRIMARY
    ads.config = dataclasses.replace(ads.config, blacklist=Blacklist(mag=frozenset({0, 1})))
    board.advance_to(6.0)
    out = ads.tick(t0 + 3, board.firmware.housekeeping())
    assert ads.selector.config.operation is Operation.TERTIARY
    assert out.estimate.source == "ekf"
    assert [s.event for s in ads.selector.switches][-1] == "tertiary operation"


def test_the_sun_signal_is_judged_against_full_sun_at_the_day_s_distance():
    """Half of full sun is the floor; at aphelion full sun is 3.3 % weaker than at 1 AU,
    so a signal just under half of the 1-AU figure is still half of that day's."""
    from flightsw.ads import plausibility, processing
    from flightsw.ads.processing import Measurements, VectorMeasurement

    at_1au = processing.full_sun_current_a(1.0)
    at_aphelion = processing.full_sun_current_a(1.0167)
    currents = np.array([0.495 * at_1au, 0.0, 0.0, 0.0, 0.0, 0.0])
    m = Measurements(
        np.full(6, 20.0),
        currents,
        VectorMeasurement(np.array([1.0, 0.0, 0.0])),
        None,
        VectorMeasurement(None, "not judged here"),
        False,
        False,
    )
    hk = p.Housekeeping.from_samples(
        p.Mode.PS, p.ErrorFlags(0), {name: 2048 for name in p.SAMPLE_NAMES}
    )
    cfg = ProcessingConfig()
    low = plausibility.screen(hk, m, cfg, 3e-5, full_sun_a=at_1au)
    assert not low.measurements.sun.valid and "of full sun" in low.flags[0]
    fine = plausibility.screen(hk, m, cfg, 3e-5, full_sun_a=at_aphelion)
    assert fine.measurements.sun.valid and not fine.flags
