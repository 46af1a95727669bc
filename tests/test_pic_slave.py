"""The emulated PIC as an I²C slave: register map, mode writes, bad frames and error bit 13."""

from __future__ import annotations

import numpy as np
import pytest

from fakes.simbus import SimBus, emulated_board
from flightsw.pic_client import PicClient, PicUnavailable
from flightsw.scheduler import SimulatedClock
from hal.bus import BusNak, BusUrlError, I2CBus, open_bus
from hal.icd import protocol as p


@pytest.fixture
def board():
    clock = SimulatedClock()
    bus = SimBus(emulated_board(), clock=clock.now)
    return clock, bus, PicClient(bus)


def test_power_up_in_init_then_fs_by_itself(board):
    clock, _, pic = board
    assert pic.read_housekeeping().mode is p.Mode.INIT
    clock.advance(1.0)
    assert pic.read_housekeeping().mode is p.Mode.FS


@pytest.mark.parametrize("mode", [p.Mode.FS, p.Mode.DT, p.Mode.PS, p.Mode.CAM])
def test_mode_write_is_seen_in_next_housekeeping(board, mode):
    clock, _, pic = board
    clock.advance(1.0)
    pic.set_mode(mode)
    assert pic.read_housekeeping().mode is mode


def test_bad_checksum_is_rejected_whole_and_sets_i2c_bit_until_after_next_good_frame(board):
    clock, bus, pic = board
    clock.advance(1.0)
    bad = bytearray(p.mode_frame(p.Mode.DT))
    bad[-1] ^= 0xFF
    bus.write(0x40, bytes(bad))  # ACKed: the PIC only knows at the checksum
    hk = pic.read_housekeeping()
    assert hk.mode is p.Mode.FS  # nothing changed
    assert p.ErrorFlags.I2C in hk.error  # reported in the good frame that followed
    assert p.ErrorFlags.I2C not in pic.read_housekeeping().error  # and cleared after it


def test_reserved_alg_onoff_bits_rejected_with_bit_13(board):
    _, bus, pic = board
    bus.write(0x40, bytes([1, 0x37, 0x38]))
    assert p.ErrorFlags.I2C in bus.emulator.error and bus.emulator.frames_rejected == 1
    assert pic.read_alg_onoff() == p.ALG_ONOFF_DEFAULT


def test_invalid_mode_byte_rejected_with_bit_13(board):
    clock, bus, pic = board
    clock.advance(1.0)
    bus.write(0x40, bytes([3, 9, 12]))
    hk = pic.read_housekeeping()
    assert hk.mode is p.Mode.FS and p.ErrorFlags.I2C in hk.error


def test_unknown_module_is_nacked(board):
    _, bus, _ = board
    with pytest.raises(BusNak):
        bus.write(0x40, bytes([7, 1, 8]))
    with pytest.raises(BusNak):
        bus.write_read(0x40, b"\x02", 15)
    assert bus.emulator.frames_rejected == 2


def test_wrong_address_is_nacked_and_client_gives_up(board):
    _, bus, _ = board
    client = PicClient(bus, address=0x41, attempts=2)
    with pytest.raises(PicUnavailable, match="no device at 0x41"):
        client.read_housekeeping()


def test_reference_lands_at_positions_30_to_43(board):
    _, bus, pic = board
    ref = p.Reference((0.0, 0.6, 0.0, 0.8), (0.01, -0.02, 0.003))
    received = pic.set_reference(ref)
    assert bytes(bus.emulator.data[30:44]) == p.encode_reference(ref)
    assert bus.emulator.firmware.reference == p.decode_reference(p.encode_reference(ref))
    assert received == bus.emulator.firmware.reference  # what the client says the PIC flies


def test_alg_onoff_write_is_verified_by_read_back(board):
    _, bus, pic = board
    pic.set_alg_onoff(p.AlgOnOff.COIL_X | p.AlgOnOff.MAG_MEAN)
    assert bus.emulator.data[44] == 0x09
    assert pic.read_alg_onoff() == 0x09


def test_over_long_read_gets_released_bus_bytes(board):
    _, bus, _ = board
    answer = bus.write_read(0x40, b"\x04", 4)
    assert answer[2:] == b"\xff\xff"


def test_sim_url_opens_the_emulated_board():
    bus = open_bus("sim://?scene=constant")
    assert PicClient(bus).read_housekeeping().mode is p.Mode.INIT


def test_sim_url_puts_the_board_in_the_truth_world_on_the_obc_orbit():
    from flightsw.ads.models.orbit import tle_epoch_unix
    from flightsw.config import DEFAULT_TLE

    now = [0.0]
    start = tle_epoch_unix(DEFAULT_TLE[0])
    bus = open_bus("sim://?seed=3&rate=5", clock=lambda: now[0], orbit=(DEFAULT_TLE, start))
    pic = PicClient(bus)
    fields = []
    for t in range(0, 30, 5):
        now[0] = float(t)
        hk = pic.read_housekeeping()
        fields.append(hk.mag)
    assert bus.world is not None and bus.world.t == start + 25.0  # stepped with the clock
    assert len(set(fields)) > 3  # a tumbling body sees the field turn
    w = np.degrees(bus.world.state().w_body)
    assert np.all(np.abs(w) <= 5.0) and np.linalg.norm(w) > 0.5
    with pytest.raises(BusUrlError, match="orbit"):
        open_bus("sim://")
    with pytest.raises(BusUrlError, match="scene"):
        open_bus("sim://?scene=moon", orbit=(DEFAULT_TLE, start))


# --- the reference written twice (repetition, appendix A.1.2) --------------------------------

REF_A = p.Reference((0.1, -0.2, 0.05, 0.973396), (1e-3, 0.0, -2e-3))
REF_B = p.Reference((0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0))


def compensating_error(frame: bytes, nth: int = 0, span: range | None = None) -> bytes:
    """Flip one bit position up in one byte and down in another of ``span`` (the ``nth``
    such pair; default: all but the first and last byte): the sum is unchanged."""
    b = bytearray(frame)
    span = range(1, len(b) - 1) if span is None else span
    for bit in range(8):
        ups = [i for i in span if not b[i] >> bit & 1]
        downs = [i for i in span if b[i] >> bit & 1]
        if len(ups) > nth and len(downs) > nth:
            b[ups[nth]] ^= 1 << bit
            b[downs[nth]] ^= 1 << bit
            return bytes(b)
    raise AssertionError("no compensating pair in this frame")


def compensated(frame: bytes) -> bytes:
    """A write frame with a compensating 2-bit error in its payload: the Appendix G
    checksum still matches."""
    b = compensating_error(frame)
    assert p.checksum(b[:-1]) == b[-1]
    return b


def flown(bus) -> p.Reference | None:
    return bus.emulator.firmware.reference


def test_both_copies_of_the_reference_agree_and_it_is_flown(board):
    clock, bus, pic = board
    clock.advance(1.0)
    pic.set_reference(REF_A)
    assert bus.emulator.data[30:44] == p.reference_frame(REF_A)[1:-1]
    assert flown(bus) is not None and bus.emulator.frames_rejected == 0
    assert p.ErrorFlags.I2C not in pic.read_housekeeping().error


@pytest.fixture
def flying_b(board):
    """The PIC flying REF_B; the frame of REF_A, about to be sent."""
    clock, bus, pic = board
    clock.advance(1.0)
    pic.set_reference(REF_B)
    pic.read_housekeeping()
    return bus, pic, flown(bus), p.reference_frame(REF_A)


@pytest.mark.parametrize("corrupted_copy", [0, 1])
def test_a_copy_corrupted_past_the_checksum_is_caught_and_neither_is_flown(
    flying_b, corrupted_copy
):
    bus, pic, held, good = flying_b
    copies = [good, good]
    copies[corrupted_copy] = compensated(good)
    for frame in copies:
        bus.write(0x40, frame)  # the emulator ACKs both: the checksum matched
    assert flown(bus) == held  # the reference before the pair is flown still
    assert bus.emulator.data[30:44] == p.reference_frame(REF_B)[1:-1]
    assert bus.emulator.reference_pairs_rejected == 1
    assert p.ErrorFlags.I2C in pic.read_housekeeping().error
    assert pic.counters.pic_rejections == 1
    pic.set_reference(REF_A)  # the next second's pair, clean: flown
    assert bus.emulator.data[30:44] == good[1:-1]


def test_a_copy_next_to_a_rejected_write_is_flown_only_once_its_own_copy_agrees(flying_b):
    bus, pic, held, good = flying_b
    bad = bytearray(good)
    bad[-1] ^= 0x01  # a checksum error: rejected
    bus.write(0x40, bytes(bad))
    bus.write(0x40, compensated(good))  # perhaps the second copy of what was rejected
    assert flown(bus) == held
    assert p.ErrorFlags.I2C in pic.read_housekeeping().error  # a good write did not clear it
    bus.write(0x40, bytes(bad))
    pic.set_reference(REF_A)  # two agreeing copies after the rejected one
    assert bus.emulator.data[30:44] == good[1:-1]


def test_a_rejected_write_after_a_good_mode_write_is_still_reported(board):
    clock, bus, pic = board
    clock.advance(1.0)
    bad = bytearray(p.reference_frame(REF_A))
    bad[3] ^= 0x10
    bus.write(0x40, bytes(bad))
    pic.set_mode(p.Mode.PS)  # a good write: bit 13 stays until a read has reported it
    hk = pic.read_housekeeping()
    assert hk.mode is p.Mode.PS and p.ErrorFlags.I2C in hk.error


def test_an_obc_writing_each_reference_once_is_served_as_before(board):
    clock, bus, _ = board
    single = PicClient(bus, reference_copies=1)
    for second, ref in enumerate([REF_A, REF_B, REF_A], start=1):
        clock.advance(1.0)
        single.read_housekeeping()
        single.set_reference(ref)
        assert bus.emulator.data[30:44] == p.reference_frame(ref)[1:-1], second
    assert bus.emulator.frames_rejected == 0


def test_reference_copies_must_be_one_or_two(board):
    _, bus, _ = board
    with pytest.raises(ValueError, match="reference_copies"):
        PicClient(bus, reference_copies=3)


def test_bit_13_outlives_one_housekeeping_answer_lost_on_the_bus(board):
    clock, bus, pic = board
    clock.advance(1.0)
    bus.write(0x40, bytes([3, 9, 12]))  # rejected
    lost = bus.write_read(0x40, p.read_request(p.Module.HOUSEKEEPING), 31)
    assert lost[2] & int(p.ErrorFlags.I2C) >> 8  # carried it; say it never arrived
    assert p.ErrorFlags.I2C in pic.read_housekeeping().error
    assert pic.counters.pic_rejections == 1
    assert p.ErrorFlags.I2C not in pic.read_housekeeping().error  # two answers carried it


def test_an_alg_onoff_read_does_not_clear_bit_13(board):
    clock, bus, pic = board
    clock.advance(1.0)
    bus.write(0x40, bytes([3, 9, 12]))
    assert pic.read_alg_onoff() == p.ALG_ONOFF_DEFAULT  # module 4 carries no error vector
    assert p.ErrorFlags.I2C in pic.read_housekeeping().error


class _TurnsModeIntoAlgOnOff(I2CBus):
    """Two bit flips the checksum misses: module 3 → 1 and checksum bit 1 down, so the
    PS frame (3, 4, 7) arrives as the algONOFF frame (1, 4, 5)."""

    def __init__(self, inner: I2CBus) -> None:
        self.inner, self.armed = inner, True

    def write(self, addr7: int, data: bytes) -> None:
        if self.armed and data == p.mode_frame(p.Mode.PS):
            self.armed = False
            data = bytes([data[0] ^ 0x02, data[1], data[2] ^ 0x02])
        self.inner.write(addr7, data)

    def write_read(self, addr7: int, data: bytes, n: int) -> bytes:
        return self.inner.write_read(addr7, data, n)

    def close(self) -> None:
        self.inner.close()


def test_a_mode_frame_that_lands_as_an_alg_onoff_write_is_found_and_undone(board):
    clock, bus, _ = board
    clock.advance(1.0)
    pic = PicClient(_TurnsModeIntoAlgOnOff(bus))
    pic.set_mode(p.Mode.PS)
    assert bus.emulator.frames_rejected == 0  # it passed every check of the PIC
    assert pic.counters.alg_onoff_restored == 1
    assert bus.emulator.firmware.alg_onoff == p.ALG_ONOFF_DEFAULT
    assert pic.read_housekeeping().mode is p.Mode.FS  # not taken: the thread sends it again
    pic.set_mode(p.Mode.PS)
    assert pic.read_housekeeping().mode is p.Mode.PS and pic.counters.alg_onoff_restored == 1
