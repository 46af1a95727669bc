"""i2c:///dev/i2c-N through smbus2, with pytest-mock standing in for the kernel's SMBus."""

from __future__ import annotations

import errno

import pytest
from smbus2 import i2c_msg

from flightsw.pic_client import PicClient, PicUnavailable
from hal.bus import BusNak, BusTimeout, open_bus
from hal.icd import protocol as p

I2C_M_RD = 0x0001


@pytest.fixture
def smbus(mocker):
    """The SMBus class as hal.smbus_backend sees it; its instance records i2c_rdwr calls."""
    cls = mocker.patch("hal.smbus_backend.SMBus", autospec=True)
    return cls


def housekeeping_bytes() -> bytes:
    hk = p.Housekeeping(p.Mode.PS, 0, (1, 2, 3), (4, 5, 6, 7, 8, 9), (10, 11, 12), (13,) * 6)
    return p.encode_housekeeping(hk)


def answer_reads_with(smbus, payload: bytes):
    def i2c_rdwr(*msgs):
        for m in msgs:
            if m.flags & I2C_M_RD:
                for i in range(m.len):
                    m.buf[i] = payload[i : i + 1]

    smbus.return_value.i2c_rdwr.side_effect = i2c_rdwr


def describe(msg: i2c_msg) -> tuple[int, int, bytes]:
    return msg.addr, msg.flags, bytes(msg)


def test_open_bus_takes_the_device_path(smbus):
    bus = open_bus("i2c:///dev/i2c-1")
    smbus.assert_called_once_with("/dev/i2c-1")
    bus.close()
    smbus.return_value.close.assert_called_once()


def test_housekeeping_read_is_one_rdwr_with_write_then_read_message(smbus):
    frame = housekeeping_bytes()
    answer_reads_with(smbus, frame)
    hk = PicClient(open_bus("i2c:///dev/i2c-1")).read_housekeeping()
    assert hk.mode is p.Mode.PS and hk.sun == (4, 5, 6, 7, 8, 9)
    calls = smbus.return_value.i2c_rdwr.call_args_list
    assert len(calls) == 2  # two reads that must agree
    for call in calls:
        write, read = call.args  # both in one call: REPEATED START between them
        assert write.addr == 0x40 and not write.flags & I2C_M_RD and bytes(write) == b"\x00"
        assert read.addr == 0x40 and read.flags & I2C_M_RD and read.len == 31


def test_alg_onoff_read_is_module_4_then_two_bytes(smbus):
    answer_reads_with(smbus, p.encode_alg_onoff_response(0x17))
    assert PicClient(open_bus("i2c:///dev/i2c-1")).read_alg_onoff() == 0x17
    write, read = smbus.return_value.i2c_rdwr.call_args.args
    assert describe(write) == (0x40, 0, b"\x04")
    assert read.flags & I2C_M_RD and read.len == 2


@pytest.mark.parametrize(
    "operation,expected,copies",
    [
        (lambda c: c.set_mode(p.Mode.DT), bytes([3, 3, 6]), 1),
        (lambda c: c.set_alg_onoff(p.AlgOnOff(0x07), verify=False), bytes([1, 7, 8]), 1),
        (
            lambda c: c.set_reference(p.Reference((0, 0, 0, 1), (1e-5, 0, -1e-5))),
            p.write_frame(2, bytes([0, 0, 0, 0, 0, 0, 0xFF, 0x7F, 1, 0, 0, 0, 0xFF, 0xFF])),
            2,  # the reference goes twice, for the PIC to compare
        ),
    ],
)
def test_write_cycles_are_single_write_messages(smbus, operation, expected, copies):
    answer_reads_with(smbus, p.encode_alg_onoff_response(0x17))  # a mode write reads it back
    operation(PicClient(open_bus("i2c:///dev/i2c-1")))
    writes = [c.args for c in smbus.return_value.i2c_rdwr.call_args_list if len(c.args) == 1]
    assert len(writes) == copies
    for (msg,) in writes:
        assert describe(msg) == (0x40, 0, expected)


def test_nak_is_retried_then_reported(smbus):
    smbus.return_value.i2c_rdwr.side_effect = OSError(errno.EREMOTEIO, "Remote I/O error")
    client = PicClient(open_bus("i2c:///dev/i2c-1"), attempts=3)
    with pytest.raises(PicUnavailable, match="did not acknowledge"):
        client.read_housekeeping()
    assert smbus.return_value.i2c_rdwr.call_count == 3
    assert client.counters.bus_errors == 3 and client.counters.failures == 1


def test_errno_maps_to_specific_bus_errors(smbus):
    bus = open_bus("i2c:///dev/i2c-1")
    smbus.return_value.i2c_rdwr.side_effect = OSError(errno.ENXIO, "No such device or address")
    with pytest.raises(BusNak):
        bus.write(0x40, b"\x03\x02\x05")
    smbus.return_value.i2c_rdwr.side_effect = OSError(errno.ETIMEDOUT, "Connection timed out")
    with pytest.raises(BusTimeout):
        bus.write_read(0x40, b"\x00", 31)


def test_corrupted_read_is_retried_and_never_returned(smbus):
    good = housekeeping_bytes()
    bad = bytearray(good)
    bad[5] ^= 0x04
    answers = [bytes(bad), good, good]

    def i2c_rdwr(*msgs):
        payload = answers.pop(0)
        for i in range(msgs[1].len):
            msgs[1].buf[i] = payload[i : i + 1]

    smbus.return_value.i2c_rdwr.side_effect = i2c_rdwr
    client = PicClient(open_bus("i2c:///dev/i2c-1"))
    assert p.encode_housekeeping(client.read_housekeeping()) == good
    assert client.counters.checksum_errors == 1 and client.counters.retries == 1
