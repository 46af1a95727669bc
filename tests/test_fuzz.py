"""Fuzzing every input boundary with hypothesis, against the oracles of :mod:`tools.fuzz`
(the million-input run is ``python -m tools.reliability fuzz``): an answer or a structured
rejection, never an exception, a reply of the wrong shape or a changed state."""

from __future__ import annotations

import json
import random

import serial
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fakes.simbus import SimBus, emulated_board
from flightsw import config as cfgmod
from flightsw.adcs_thread import AdcsThread
from flightsw.pic_client import PicClient
from flightsw.scheduler import SimulatedClock
from flightsw.telecommands import Telecommands
from hal.bridge import BridgeServer
from tools import fuzz

FAST = settings(
    max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

frames = st.one_of(
    st.binary(max_size=48),
    st.builds(
        fuzz.mutate, st.sampled_from(fuzz.i2c_examples()), st.builds(random.Random, st.integers())
    ),
)


@FAST
@given(data=frames, read=st.one_of(st.none(), st.integers(0, 40)), t=st.floats(2.0, 30.0))
def test_i2c_frames_into_the_pic_are_answered_or_rejected_with_bit_13(data, read, t):
    emulator = emulated_board()
    emulator.advance_to(t)
    assert fuzz.check_i2c(emulator, data, read) in ("accepted", "rejected", "nak")


@FAST
@given(
    chunk=st.one_of(
        st.binary(max_size=80),
        st.builds(
            lambda frame, rng, end: fuzz.mutate(frame, rng) + end,
            st.sampled_from(fuzz.bridge_examples()),
            st.builds(random.Random, st.integers()),
            st.sampled_from([b"", b"\x00"]),
        ),
    )
)
def test_serial_bridge_frames_are_answered_or_counted_as_rejected(chunk):
    port = serial.serial_for_url("loop://", timeout=0)
    server = BridgeServer(port, {0x40: fuzz._Slave(emulated_board())})
    assert fuzz.check_bridge(server, port, chunk) in ("answered", "rejected", "incomplete")


def _thread() -> AdcsThread:
    clock = SimulatedClock()
    return AdcsThread(
        PicClient(SimBus(emulated_board(), clock=clock.now)), utc_now=lambda: 1.0e9 + clock.now()
    )


COMMANDS = Telecommands(_thread())


@FAST
@given(seed=st.integers())
def test_dhcs_command_lines_get_a_reply_with_ok_and_an_error_when_refused(seed):
    line = fuzz.dhcs_line(random.Random(seed))
    assert fuzz.check_dhcs(COMMANDS, line) in ("accepted", "refused", "rejected")


@FAST
@given(line=st.binary(max_size=200))
def test_arbitrary_bytes_on_the_command_socket_are_refused_in_words(line):
    assert fuzz.check_dhcs(COMMANDS, line.replace(b"\n", b" ")) in (
        "accepted",
        "refused",
        "rejected",
    )


BASE_CONFIG = cfgmod.default_file_text()


@FAST
@given(seed=st.integers())
def test_configuration_files_load_or_raise_config_error(seed):
    assert fuzz.check_config(fuzz.config_text(random.Random(seed), BASE_CONFIG)) in (
        "accepted",
        "rejected",
    )


@FAST
@given(text=st.text(max_size=300))
def test_any_text_as_a_configuration_file_loads_or_raises_config_error(text):
    assert fuzz.check_config(text) in ("accepted", "rejected")


@FAST
@given(seed=st.integers())
def test_tle_uploads_are_validated_or_refused_with_tle_error(seed):
    assert fuzz.check_tle(*fuzz.tle_lines(random.Random(seed))) in (
        "accepted",
        "rejected",
        "accepted, then refused by SGP4",
    )


@FAST
@given(line1=st.text(min_size=69, max_size=69), line2=st.text(min_size=69, max_size=69))
def test_any_69_characters_as_a_tle_are_validated_or_refused(line1, line2):
    assert fuzz.check_tle("1" + line1[1:], "2" + line2[1:]) in (
        "accepted",
        "rejected",
        "accepted, then refused by SGP4",
    )


def test_found_by_fuzzing_a_tle_of_numbers_in_the_configuration_is_a_config_error():
    from flightsw.ads.config import ConfigError

    for text in ("[orbit]\ntle = [1, 2]\n", "[orbit]\ntle = 5\n"):
        try:
            cfgmod.loads(text)
        except ConfigError as exc:
            assert "orbit.tle" in str(exc)
        else:
            raise AssertionError(f"{text!r} was accepted")


def test_found_by_fuzzing_blanks_inside_a_tle_angle_are_refused():
    from flightsw.ads.models.orbit import TleError, tle_checksum, validate_tle

    line1, line2 = cfgmod.DEFAULT_TLE
    broken = line2[:8] + "0 0.0000" + line2[16:68]
    broken += str(tle_checksum(broken))
    try:
        validate_tle(line1, broken)
    except TleError as exc:
        assert "inclination" in str(exc)
    else:
        raise AssertionError("blanks between the digits were accepted")


def test_found_by_fuzzing_a_config_get_key_of_another_type_is_refused():
    reply = COMMANDS.handle({"cmd": "config_get", "key": 1.5})
    assert reply["ok"] is False and "field 'key' must be a string" in reply["error"]


# --- the paths the first fuzzer never reached ----------------------------------------------------


def test_tle_uploads_that_reach_sgp4_are_refused_in_words_or_flown():
    out = fuzz.fuzz_sgp4_uploads(150, random.Random(3))
    assert out["refused"] > 0 and out["accepted and flown"] > 0


def test_uploads_while_the_disk_refuses_are_acknowledged_only_when_stored():
    out = fuzz.fuzz_config_writes(150, random.Random(4))
    assert out["refused, disk"] > 0 and out["acknowledged and stored"] > 0


def test_housekeeping_appends_on_a_full_database_lose_nothing_they_do_not_count():
    out = fuzz.fuzz_full_disk(3000, random.Random(5))
    assert out["degraded"] > 0 and out["recoveries"] > 0


def test_housekeeping_reads_over_a_serial_link_that_comes_and_goes():
    out = fuzz.fuzz_link_loss(2000, random.Random(6))
    assert out["link_losses"] > 0 and out["housekeeping"] > out["unavailable"]


def test_deep_nesting_in_command_lines_is_refused_in_words():
    for depth in (17, 600, 30_000):
        line = b'{"cmd": "status", "x": ' + b"[" * depth + b"]" * depth + b"}"
        assert fuzz.check_dhcs(COMMANDS, line) == "rejected"
    value = "[" * 10 + "1" + "]" * 10  # past the line's check, into the setting's
    line = json.dumps({"cmd": "config_set", "key": "ads.igrf_degree", "value": value}).encode()
    assert fuzz.check_dhcs(COMMANDS, line) == "refused"
