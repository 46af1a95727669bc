"""The emulated PIC16C774 firmware and the analog front ends (ADS report §5.2–5.6, App. G)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fakes.frontends import (
    ANGULAR_RESPONSE_DEG,
    Environment,
    MagnetoresistiveBridge,
    SensorFrontEnds,
    SunSensor,
    constant_environment,
)
from fakes.simbus import SimBus
from flightsw import constants as k
from flightsw.pic_client import PicClient
from flightsw.scheduler import SimulatedClock
from hal.icd import board as hw
from hal.icd import protocol as p
from hal.pic.board import REPORT_PRINTED_SEQUENCE, Adc, Strap
from hal.pic.control import POINTED_AXIS, ConstantDipole
from hal.pic.emulator import PicEmulator

E = p.ErrorFlags


class Board:
    """An emulated board on a simulated clock, read through the real OBC client."""

    def __init__(self, environment=None, seed: int = 0, pointing_law=None) -> None:
        self.front_ends = SensorFrontEnds(
            environment=environment or (lambda t: constant_environment()), seed=seed
        )
        self.emulator = PicEmulator(self.front_ends, pointing_law=pointing_law)
        self.firmware = self.emulator.firmware
        self.clock = SimulatedClock()
        self.bus = SimBus(self.emulator, clock=self.clock.now)
        self.pic = PicClient(self.bus)

    def run(self, seconds: float) -> p.Housekeeping:
        """Let ``seconds`` pass (the firmware runs its seconds), then read housekeeping."""
        self.clock.advance(seconds)
        return self.pic.read_housekeeping()

    def boot(self, mode: p.Mode = p.Mode.FS) -> p.Housekeeping:
        self.run(1.0)
        if mode is not p.Mode.FS:
            self.pic.set_mode(mode)
        return self.run(1.0)


def sun_in_xz_plane(angle_deg: float) -> Environment:
    a = math.radians(angle_deg)
    env = constant_environment()
    env.sun_body = np.array([math.cos(a), 0.0, math.sin(a)])
    env.albedo_w_m2 = np.zeros(6)
    env.face_temperature_c = np.full(6, k.SUN_REFERENCE_TEMPERATURE_C)
    return env


# --- TH2.1: cosine characteristic and noise ----------------------------------------------


def test_th2_1_sun_sensor_counts_follow_the_cosine_within_the_modelled_error():
    angle = {"deg": 0.0}
    board = Board(environment=lambda t: sun_in_xz_plane(angle["deg"]))
    board.boot()
    full = board.run(1.0).sun[0]
    expected_full = (
        k.SUN_SHORT_CIRCUIT_A * 1367 / k.SOLAR_FLUX_MAX_W_M2 / hw.SUN_FULL_SCALE_A * hw.ADC_COUNTS
    )
    assert abs(full - expected_full) < 15
    errors = []
    for deg in np.arange(-85, 86, 5):
        angle["deg"] = float(deg)
        counts = board.run(1.0).sun[0]
        measured = math.degrees(math.acos(min(1.0, counts / expected_full)))
        errors.append(measured - abs(deg))
    errors = np.array(errors)
    sensor = board.front_ends.sun[0]  # its own angular response table, as measured
    theta = np.radians(np.arange(0.0, 86.0, 1.0))
    relative = np.interp(np.degrees(theta), ANGULAR_RESPONSE_DEG, sensor.response)
    amplitude = float(np.max(np.degrees(np.arccos(np.cos(theta) * relative) - theta)))
    rms = math.sqrt(np.mean(errors**2))
    assert np.max(np.abs(errors)) <= amplitude + 0.5  # model error plus averaged noise
    assert np.max(np.abs(errors)) <= 3.5  # the measured maximum of TH2.1
    assert 1.0 < rms < 2.3  # the measured RMS was 1.84°
    # behind the sensor (|angle| ≥ 90°) nothing but dark noise
    angle["deg"] = 120.0
    assert board.run(1.0).sun[0] < 15


def test_sixteen_sample_averaging_cuts_sun_noise_by_four():
    rng = np.random.default_rng(5)
    sensor = SunSensor(normal=np.array([1.0, 0, 0]))
    env = sun_in_xz_plane(30.0)
    adc = Adc()
    single = adc.convert(sensor.volts(env, 0, 64_000, rng))
    averaged = [adc.oversample(sensor.volts(env, 0, 16, rng)) for _ in range(4000)]
    ratio = np.std(single) / np.std(averaged)
    print(
        f"\nnoise std single {np.std(single):.2f} counts, averaged {np.std(averaged):.2f}, "
        f"ratio {ratio:.2f}"
    )
    assert 3.5 <= ratio <= 4.5
    assert 12 < np.std(single) < 22  # ±100 bit peak-to-peak


# --- magnetometer set/reset ----------------------------------------------------------------


@pytest.mark.parametrize("bridge_offset_mv", np.linspace(-60, 30, 10) + 0.37)
def test_set_reset_difference_cancels_the_bridge_offset(bridge_offset_mv):
    b_body = np.array([1.7e-5, -2.9e-5, 0.8e-5])

    def env(t):
        e = constant_environment()
        e.b_body_t = b_body
        return e

    readings = {}
    for label, offset in (("offset", bridge_offset_mv * 1e-3), ("clean", 0.0)):
        board = Board(environment=env)
        board.front_ends.magnetometer = [
            MagnetoresistiveBridge(bridge_offset_v=offset, linearity=0.0) for _ in range(3)
        ]
        board.boot()
        difference = board.run(1.0).mag
        board.pic.set_alg_onoff(p.ALG_ONOFF_DEFAULT | p.AlgOnOff.MAG_MEAN)
        mean = board.run(1.0).mag
        readings[label] = (np.array(difference), np.array(mean))
    diff_offset, mean_offset = readings["offset"]
    diff_clean, mean_clean = readings["clean"]
    assert np.all(np.abs(diff_offset - diff_clean) <= 1)
    residual = MagnetoresistiveBridge(bridge_offset_v=bridge_offset_mv * 1e-3).residual_offset_v
    shown = residual * hw.MAG_AMP_GAIN / (hw.ADC_FULL_SCALE_V / hw.ADC_COUNTS)
    assert np.all(np.abs((mean_offset - mean_clean) - shown) <= 2)
    assert abs(shown) > 20  # the offset really is there for mean mode to show
    # the field itself: counts = 2048 + B / (488 µG)
    b_mag = hw.MAG_TO_SCB.T @ b_body
    assert np.all(np.abs(diff_clean - (2048 + b_mag / hw.MAG_TESLA_PER_COUNT)) <= 1.5)


def test_set_reset_timeline_of_one_sample_event_by_event():
    board = Board()
    board.boot()
    board.firmware.set_reset.trace = trace = []
    board.firmware.trace = fw_trace = []
    board.run(1.0)
    start = next(t for t, e in fw_trace if e == "multiplexers sampled")
    rel = [(round(t - start, 3), e) for t, e in trace]
    assert rel == [
        (0.0, "RESET low"),
        (10.0, "SET high"),
        (10.0, "SET pulse"),
        (600.0, "SET low"),  # 30 µs settle + 3 samples of 20 µs + 500 µs recharge
        (610.0, "RESET high"),  # 10 µs dead time
        (610.0, "RESET pulse"),
    ]
    samples = [(round(t - start, 3), e) for t, e in fw_trace if e.startswith("magnetometer")]
    assert samples == [
        (40.0, "magnetometer sampled (set)"),
        (640.0, "magnetometer sampled (reset)"),
    ]


def test_the_report_printed_sequence_would_drive_set_and_reset_high_together_and_is_caught():
    board = Board()
    board.boot()
    assert E.MAG_SET_RESET not in board.run(1.0).error
    board.firmware.sequence = REPORT_PRINTED_SEQUENCE
    board.firmware.set_reset.trace = trace = []
    hk = board.run(1.0)
    assert E.MAG_SET_RESET in hk.error
    assert any("RESET high REFUSED" in e for _, e in trace)
    driver = board.firmware.set_reset
    assert not (driver.set_line and driver.reset_line)


def test_set_and_reset_lines_are_never_high_together_over_many_seconds():
    board = Board()
    board.boot()
    driver = board.firmware.set_reset
    driver.trace = trace = []
    board.run(30.0)
    set_high = reset_high = False
    for _, event in trace:
        if event.startswith("SET "):
            set_high = event == "SET high"
        elif event.startswith("RESET "):
            reset_high = event == "RESET high"
        assert not (set_high and reset_high)
    assert driver.pulses >= 60


# --- every error bit by its own fault ---------------------------------------------------------


def _fault(apply, remove, mode=p.Mode.FS, seconds=1.0, law=None):
    return apply, remove, mode, seconds, law


def _set(obj_path, attr, value):
    def do(board):
        obj = obj_path(board)
        setattr(obj, attr, value)

    return do


def _coil(axis, value):
    def do(board):
        board.firmware.coils.open_coil[axis] = value

    return do


COIL_LAW = ConstantDipole((0.05, -0.05, 0.05))

FAULTS = {
    E.COIL_X: _fault(_coil(0, True), _coil(0, False), p.Mode.PS, 1.0, COIL_LAW),
    E.COIL_Y: _fault(_coil(1, True), _coil(1, False), p.Mode.PS, 1.0, COIL_LAW),
    E.COIL_Z: _fault(_coil(2, True), _coil(2, False), p.Mode.PS, 1.0, COIL_LAW),
    E.MAG_X: _fault(
        _set(lambda b: b.front_ends.magnetometer[0], "stuck_v", 3.1),
        _set(lambda b: b.front_ends.magnetometer[0], "stuck_v", None),
        seconds=6.0,
    ),
    E.MAG_Y: _fault(
        _set(lambda b: b.front_ends.magnetometer[1], "stuck_v", 5.0),  # saturated
        _set(lambda b: b.front_ends.magnetometer[1], "stuck_v", None),
    ),
    E.MAG_Z: _fault(
        _set(lambda b: b.front_ends.magnetometer[2], "stuck_v", 1.7),
        _set(lambda b: b.front_ends.magnetometer[2], "stuck_v", None),
        seconds=6.0,
    ),
    E.MUX_1: _fault(
        _set(lambda b: b.firmware.sun_mux, "dead", True),
        _set(lambda b: b.firmware.sun_mux, "dead", False),
    ),
    E.MUX_2: _fault(
        _set(lambda b: b.firmware.temp_mux, "dead", True),
        _set(lambda b: b.firmware.temp_mux, "dead", False),
    ),
    E.MAG_SET_RESET: _fault(
        _set(lambda b: b.firmware.set_reset, "failed", True),
        _set(lambda b: b.firmware.set_reset, "failed", False),
    ),
    E.SUN_SENSOR: _fault(
        _set(lambda b: b.front_ends.sun[2], "shorted", True),
        _set(lambda b: b.front_ends.sun[2], "shorted", False),
    ),
    E.ADC: _fault(
        _set(lambda b: b.firmware.adc, "stuck_at", 1234),
        _set(lambda b: b.firmware.adc, "stuck_at", None),
    ),
    E.REF_1V22: _fault(
        _set(lambda b: b.front_ends.references["1v22"], "failed_v", 1.0),
        _set(lambda b: b.front_ends.references["1v22"], "failed_v", None),
    ),
    E.REF_2V5: _fault(
        _set(lambda b: b.front_ends.references["2v5"], "failed_v", 2.2),
        _set(lambda b: b.front_ends.references["2v5"], "failed_v", None),
    ),
}


@pytest.mark.parametrize("bit", list(FAULTS), ids=lambda b: b.name)
def test_each_error_bit_is_raised_by_its_own_fault_and_cleared_when_it_goes(bit):
    apply, remove, mode, seconds, law = FAULTS[bit]
    board = Board(pointing_law=law)
    hk = board.boot(mode)
    assert hk.error == E.NONE and hk.mode is mode
    apply(board)
    assert board.run(seconds).error == bit
    remove(board)
    assert board.run(seconds).error == E.NONE


def test_error_bit_13_is_raised_by_a_bad_frame_and_cleared_after_it_is_reported():
    board = Board()
    board.boot()
    board.bus.write(0x40, bytes([3, 4, 0]))  # mode PS with a wrong checksum
    hk = board.pic.read_housekeeping()
    assert hk.error == E.I2C and hk.mode is p.Mode.FS
    assert board.pic.read_housekeeping().error == E.NONE


def test_every_bit_0_to_13_is_covered():
    covered = set(FAULTS) | {E.I2C}
    assert covered == {E(1 << b) for b in range(14)}


# --- coils ---------------------------------------------------------------------------------


def test_coils_read_zero_in_the_magnetometer_window_and_the_command_otherwise():
    board = Board(pointing_law=COIL_LAW)
    board.boot(p.Mode.PS)
    hk = board.run(1.0)  # currents are sampled mid-drive, half a second into PS
    # Driven a little harder than the dipole asked for: the mean over the second is it.
    driven_dipole = np.array(COIL_LAW.m) / hw.COIL_DRIVEN_FRACTION
    expected_amps = driven_dipole / hw.COIL_MAX_DIPOLE_AM2 * hw.COIL_MAX_CURRENT_A
    expected_counts = 2048 + expected_amps * hw.CURRENT_SENSE_V_PER_A / (5 / 4096)
    assert np.all(np.abs(np.array(hk.current) - expected_counts) <= 3)
    assert np.all(np.abs(np.array(board.firmware.current_window_counts) - 2048) <= 3)
    t0 = math.floor(board.clock.now()) + 1.0
    fw = board.firmware
    fw.advance_to(t0 + 0.005)  # inside the window
    assert np.all(fw.coils.currents() == 0) and np.all(fw.coil_dipole(t0 + 0.005) == 0)
    fw.advance_to(t0 + 0.1)  # driven
    assert np.allclose(fw.coils.currents(), expected_amps)
    assert np.allclose(fw.coils.dipole(), driven_dipole)


def test_the_mean_dipole_over_a_second_is_the_laws_and_the_obc_books_it():
    """The coils are off in the magnetometer window: the firmware drives them harder so
    that the mean over the second (what turns the body) is the law's dipole, and the OBC's
    torque (eq. 11.18) from the housekeeping current is that mean, not the driven one."""
    from flightsw.ads.config import ProcessingConfig
    from flightsw.ads.pipeline import coil_torques_body
    from flightsw.ads.processing import calibrate_frame

    board = Board(pointing_law=COIL_LAW)
    board.boot(p.Mode.PS)
    hk = board.run(1.0)
    t0 = math.floor(board.clock.now()) + 1.0
    mean = board.firmware.mean_coil_dipole(t0, t0 + 1.0)
    assert np.allclose(mean, COIL_LAW.m, rtol=1e-9)
    b = np.array([20e-6, -30e-6, 10e-6])
    booked, coils = coil_torques_body(calibrate_frame(hk, ProcessingConfig()), b)
    # Within the current sense's resolution (0.15 % at this current); the window is 2 %.
    assert np.allclose(booked, np.cross(COIL_LAW.m, b), rtol=5e-3, atol=0)
    assert np.array_equal(coils, booked)  # no residual dipole: all of it is the coils'


def test_in_the_modes_without_control_the_current_senses_noise_is_not_booked_as_torque():
    """INIT and FS drive no coil: the senses read mid-scale ±1 count (never 0 A: a count is
    0.12 mA, 2e-9 N·m in the field, ten times the gravity gradient), which the OBC must not
    take for current; the satellite's own dipole still turns it. PS books what they read."""
    from flightsw.ads.config import ProcessingConfig
    from flightsw.ads.pipeline import coil_torques_body
    from flightsw.ads.processing import calibrate_frame

    def torque(frame, *args):
        return coil_torques_body(calibrate_frame(frame, ProcessingConfig()), *args)[0]

    board = Board()
    board.boot(p.Mode.FS)
    hk = board.run(1.0)
    assert hk.mode is p.Mode.FS and set(hk.current) <= {hw.ADC_MID + i for i in range(-3, 4)}
    b = np.array([20e-6, -30e-6, 10e-6])
    noisy = p.Housekeeping(hk.mode, hk.error, hk.mag, hk.sun, (2047, 2048, 2050), hk.temp)
    for mode in (p.Mode.INIT, p.Mode.FS):
        assert np.all(torque(dataclasses.replace(noisy, mode=mode), b) == 0.0)
    own = (1e-3, 0.0, -2e-3)
    assert np.allclose(torque(noisy, b, own), np.cross(own, b), rtol=1e-12, atol=0)
    driven = torque(dataclasses.replace(noisy, mode=p.Mode.PS), b)
    assert np.linalg.norm(driven) > 1e-9

    # The part whose gain error the narrow rates count: the coils' own torque; with the
    # dipole estimated, what they drive beyond cancelling the calibrated dipole (a gain
    # error on that is a dipole error, which the dipole states carry).
    def counted(frame, *args):
        return coil_torques_body(calibrate_frame(frame, ProcessingConfig()), *args)[1]

    ps = dataclasses.replace(noisy, mode=p.Mode.PS)
    alone = counted(ps, b, own)
    assert np.array_equal(alone, counted(ps, b)) and np.linalg.norm(alone) > 1e-9
    beyond = counted(ps, b, own, True)
    assert np.allclose(beyond, alone + np.cross(own, b), rtol=1e-12, atol=1e-24)
    assert np.all(counted(noisy, b, own, True) == 0.0)  # FS drives no coil: nothing counted


def test_disabling_a_coil_in_alg_onoff_stops_it():
    board = Board(pointing_law=COIL_LAW)
    board.boot(p.Mode.PS)
    board.pic.set_alg_onoff(p.ALG_ONOFF_DEFAULT & ~p.AlgOnOff.COIL_X)
    hk = board.run(1.0)
    assert abs(hk.current[0] - 2048) <= 3 and abs(hk.current[1] - 2048) > 100
    assert hk.error == E.NONE  # a disabled coil is not a failed coil
    fw = board.firmware
    fw.advance_to(board.clock.now() + 0.1)
    assert fw.coils.currents()[0] == 0 and fw.coils.currents()[1] != 0


def test_bdot_in_detumble_opposes_the_change_of_the_field():
    def rotating(t):
        e = constant_environment()
        a = 0.1 * t  # the body turns at 0.1 rad/s about Z: the field turns the other way
        e.b_body_t = 3e-5 * np.array([math.cos(a), -math.sin(a), 0.3])
        return e

    board = Board(environment=rotating)
    board.boot(p.Mode.DT)
    board.run(2.0)
    fw = board.firmware
    fw.advance_to(board.clock.now() + 0.1)
    m = fw.coils.dipole()
    t = board.clock.now()
    b_dot = (rotating(t).b_body_t - rotating(t - 1).b_body_t)[:2]
    assert np.dot(m[:2], b_dot) < 0 and np.linalg.norm(m) > 0


def test_coils_stay_off_in_init_and_fs():
    board = Board(pointing_law=COIL_LAW)
    assert board.pic.read_housekeeping().mode is p.Mode.INIT
    board.firmware.advance_to(0.3)
    assert np.all(board.firmware.coils.currents() == 0)
    hk = board.run(3.0)
    assert hk.mode is p.Mode.FS and np.all(np.abs(np.array(hk.current) - 2048) <= 3)


# --- modes, watchdog, determinism -------------------------------------------------------------


def test_init_self_test_finds_an_open_coil():
    board = Board()
    board.firmware.coils.open_coil[1] = True
    hk = board.run(0.0)
    assert hk.mode is p.Mode.INIT and hk.error == E.COIL_Y


def test_init_goes_to_fs_by_itself_and_mode_writes_are_honoured():
    board = Board()
    assert board.pic.read_housekeeping().mode is p.Mode.INIT
    assert board.run(1.0).mode is p.Mode.FS
    for mode in (p.Mode.DT, p.Mode.PS, p.Mode.CAM, p.Mode.FS):
        board.pic.set_mode(mode)
        assert board.run(1.0).mode is mode


def test_invalid_mode_byte_is_rejected_with_bit_13():
    board = Board()
    board.boot(p.Mode.PS)
    board.bus.write(0x40, bytes([3, 0, 3]))
    hk = board.pic.read_housekeeping()
    assert hk.mode is p.Mode.PS and E.I2C in hk.error


@pytest.mark.parametrize("variable", ["mode", "alg"])
def test_single_event_upset_makes_the_watchdog_reset_to_init(variable):
    board = Board()
    board.boot(p.Mode.PS)
    board.pic.set_alg_onoff(p.AlgOnOff(0x07))
    board.firmware.inject_upset(variable, bit=1)
    hk = board.run(1.0)
    assert hk.mode is p.Mode.INIT  # visible in the next frame
    assert board.firmware.watchdog_resets == 1
    assert board.pic.read_alg_onoff() == p.ALG_ONOFF_DEFAULT  # RAM lost with the reset
    assert board.run(1.0).mode is p.Mode.FS


def test_the_pointing_law_is_told_the_mode_it_flies():
    """PS flies the Sun corner, CAM the camera axis (§3.2), with different gains: the law
    is told which mode it is flying."""
    modes = []

    class Recording(ConstantDipole):
        def actuate(self, inputs):
            modes.append(inputs.mode)
            return super().actuate(inputs)

    board = Board(pointing_law=Recording())
    for mode in (p.Mode.PS, p.Mode.CAM):
        board.pic.set_mode(mode)
        board.run(2.0)
        assert modes[-2:] == [mode, mode]
    assert np.allclose(POINTED_AXIS[p.Mode.PS], np.array([-1.0, 1.0, 1.0]) / math.sqrt(3.0))
    assert np.allclose(POINTED_AXIS[p.Mode.CAM], [1.0, 0.0, 0.0])


def test_a_crashing_control_law_is_caught_by_the_watchdog():
    class Broken:
        def actuate(self, inputs):
            raise ZeroDivisionError("bad law")

    board = Board(pointing_law=Broken())
    board.boot(p.Mode.PS)  # PS ran once already inside boot
    assert board.run(0.0).mode is p.Mode.INIT
    assert board.firmware.watchdog_resets >= 1


def test_soft_reset_by_writing_init():
    board = Board()
    board.boot(p.Mode.DT)
    board.pic.set_mode(p.Mode.INIT)
    assert board.pic.read_housekeeping().mode is p.Mode.INIT
    assert board.run(1.0).mode is p.Mode.FS


def test_the_same_seed_gives_byte_identical_housekeeping_streams():
    def stream(seed):
        board = Board(seed=seed)
        frames = []
        for second in range(60):
            if second == 5:
                board.pic.set_mode(p.Mode.DT)
            frames.append(board.pic.read_housekeeping_raw()[1])
            board.clock.advance(1.0)
        return frames

    a, b, c = stream(7), stream(7), stream(8)
    assert a == b
    assert a != c
    assert len(set(a)) > 30  # noise really moves the samples


def test_strap_polarity_follows_the_pulses():
    board = Board()
    board.run(0.0)
    assert board.firmware.set_reset.strap is Strap.RESET  # each sequence ends with a reset
