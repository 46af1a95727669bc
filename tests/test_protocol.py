"""Appendix G codec (hal.icd.protocol, public also as flightsw.protocol): round trips,
layout, and rejection of bad frames."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hal.icd import protocol as p

sample = st.integers(0, 4095)
valid_error = st.integers(0, 0x3FFF)
housekeeping = st.builds(
    p.Housekeeping,
    mode=st.sampled_from(list(p.Mode)),
    error=valid_error,
    mag=st.tuples(sample, sample, sample),
    sun=st.tuples(*[sample] * 6),
    current=st.tuples(sample, sample, sample),
    temp=st.tuples(*[sample] * 6),
)


def unit_quaternions():
    comps = st.floats(-1, 1, allow_nan=False)
    return (
        st.tuples(comps, comps, comps, comps)
        .filter(lambda q: math.sqrt(sum(x * x for x in q)) > 0.1)
        .map(lambda q: tuple(x / math.sqrt(sum(y * y for y in q)) for x in q))
    )


def with_checksum(module: int, data: bytes) -> bytes:
    body = bytes([module]) + data
    return body + bytes([p.checksum(body)])


# --- checksum --------------------------------------------------------------------------------


def test_checksum_is_lsb_of_sum_including_module_number():
    assert p.checksum(b"") == 0
    assert p.checksum(bytes([3, 4])) == 7
    assert p.checksum(bytes([0xFF, 0x02])) == 0x01  # 257 → LSB 1
    assert p.checksum(bytes([2]) + bytes(range(14))) == (2 + sum(range(14))) & 0xFF


def test_mode_frame_is_module_data_checksum():
    assert p.mode_frame(p.Mode.DT) == bytes([3, 3, 6])
    assert p.alg_onoff_frame(p.ALG_ONOFF_DEFAULT) == bytes([1, 0x17, 0x18])


# --- housekeeping (module 0) ------------------------------------------------------------------


@given(housekeeping)
def test_housekeeping_round_trip(hk):
    frame = p.encode_housekeeping(hk)
    assert len(frame) == 31
    assert frame[-1] == p.checksum(bytes([0]) + frame[:-1])
    assert p.decode_housekeeping(frame) == hk


def test_housekeeping_layout_follows_table_g1():
    samples = {name: 0 for name in p.SAMPLE_NAMES}
    samples.update(mag_x=0xABC, current_x=0x123, sun_6=0x9F0, temp_6=0x7E1)
    hk = p.Housekeeping.from_samples(p.Mode.PS, p.ErrorFlags.I2C | p.ErrorFlags.COIL_X, samples)
    data = p.encode_housekeeping(hk)
    assert data[0] == 4  # MODE first
    assert data[1] == 0x01 and data[2] == 0x20  # ERROR 1 = bits 0-7, ERROR 2 = bits 8-15
    assert data[3] == 0xBC  # MAGX low byte
    assert data[12] == 0x23  # Current X low byte
    assert data[21] == 0x1A  # (Current X | Mag X) high nibbles
    assert data[11] == 0xF0 and data[20] == 0xE1
    assert data[29] == 0x79  # (Temp 6 | Sun 6)


def test_every_single_bit_flip_of_a_housekeeping_frame_is_detected():
    hks = [
        p.Housekeeping(p.Mode.FS, 0, (0, 4095, 2048), (1, 2, 3, 4, 5, 6), (7, 8, 9), (10,) * 6),
        p.Housekeeping(p.Mode.CAM, 0x3FFF, (4095,) * 3, (4095,) * 6, (4095,) * 3, (4095,) * 6),
    ]
    for hk in hks:
        frame = p.encode_housekeeping(hk)
        for bit in range(len(frame) * 8):
            flipped = bytearray(frame)
            flipped[bit // 8] ^= 1 << (bit % 8)
            with pytest.raises(p.ChecksumError):
                p.decode_housekeeping(bytes(flipped))


@pytest.mark.parametrize("length", [0, 1, 30, 32, 45])
def test_housekeeping_wrong_length_is_a_frame_error(length):
    with pytest.raises(p.FrameError, match=f"expected 31 bytes, got {length}"):
        p.decode_housekeeping(bytes(length))


@pytest.mark.parametrize("mode_byte", [0, 6, 7, 128, 255])
def test_housekeeping_invalid_mode_byte_is_rejected(mode_byte):
    frame = with_checksum(0, bytes([mode_byte]) + bytes(29))[1:]
    with pytest.raises(p.InvalidModeError, match=f"invalid MODE byte {mode_byte}"):
        p.decode_housekeeping(frame)


@pytest.mark.parametrize("error2", [0x40, 0x80, 0xC0])
def test_housekeeping_reserved_error_bits_are_rejected(error2):
    frame = with_checksum(0, bytes([2, 0, error2]) + bytes(27))[1:]
    with pytest.raises(p.ReservedBitsError):
        p.decode_housekeeping(frame)


def test_checksum_error_says_expected_and_got():
    frame = bytearray(
        p.encode_housekeeping(p.Housekeeping(2, 0, (0,) * 3, (0,) * 6, (0,) * 3, (0,) * 6))
    )
    frame[-1] ^= 0x10
    with pytest.raises(p.ChecksumError, match=r"expected 0x02, got 0x12") as info:
        p.decode_housekeeping(bytes(frame))
    assert info.value.expected == 0x02 and info.value.got == 0x12


@pytest.mark.parametrize(
    "field,value",
    [
        ("mag", (0, 0, 4096)),
        ("sun", (0,) * 5),
        ("temp", (0, 0, 0, 0, 0, -1)),
        ("current", (0.5, 0, 0)),
    ],
)
def test_housekeeping_out_of_range_samples_are_refused(field, value):
    kwargs = dict(
        mode=p.Mode.FS, error=0, mag=(0,) * 3, sun=(0,) * 6, current=(0,) * 3, temp=(0,) * 6
    )
    kwargs[field] = value
    with pytest.raises(p.ValueRangeError, match=field):
        p.Housekeeping(**kwargs)


# --- reference (module 2) ---------------------------------------------------------------------


@given(unit_quaternions(), st.tuples(*[st.floats(-0.3, 0.3)] * 3))
def test_reference_round_trip_within_quantisation(q, w):
    frame = p.reference_frame(p.Reference(q, w))
    assert len(frame) == 16 and frame[0] == 2
    command = p.parse_write(frame)
    assert isinstance(command, p.SetReference)
    got = command.reference
    sign = 1.0 if q[3] >= 0 else -1.0  # q and -q are one rotation; the wire has Q4 >= 0
    assert got.q[3] >= 0
    for a, b in zip(got.q, q, strict=True):
        assert abs(a - sign * b) <= 0.5 / 32767 + 1e-12
    for a, b in zip(got.w, w, strict=True):
        assert abs(a - b) <= 0.5e-5 + 1e-12


def test_reference_rate_saturates_at_int16():
    payload = p.encode_reference(p.Reference((0, 0, 0, 1), (1.0, -1.0, 0.32767)))
    raw = [int.from_bytes(payload[i : i + 2], "little", signed=True) for i in range(0, 14, 2)]
    assert raw == [0, 0, 0, 32767, 32767, -32767, 32767]


def test_reference_non_unit_quaternion_is_refused():
    with pytest.raises(p.ValueRangeError, match="unit quaternion"):
        p.encode_reference(p.Reference((0, 0, 0, 0.9), (0, 0, 0)))


def test_reference_nan_is_refused():
    with pytest.raises(p.ValueRangeError, match="non-finite"):
        p.Reference((0, 0, float("nan"), 1), (0, 0, 0))


def test_reference_with_negative_q4_on_the_wire_is_rejected():
    raw = [0, 0, 0, -32767, 0, 0, 0]
    payload = b"".join(v.to_bytes(2, "little", signed=True) for v in raw)
    with pytest.raises(p.ValueRangeError, match="Q4"):
        p.parse_write(with_checksum(2, payload))


def test_reference_with_non_unit_quaternion_on_the_wire_is_rejected():
    raw = [1000, 0, 0, 1000, 0, 0, 0]
    payload = b"".join(v.to_bytes(2, "little", signed=True) for v in raw)
    with pytest.raises(p.ValueRangeError, match="norm"):
        p.decode_reference(payload)


# --- modes 3, 1 and 4 -------------------------------------------------------------------------


@pytest.mark.parametrize("mode", list(p.Mode))
def test_mode_write_round_trip(mode):
    assert p.parse_write(p.mode_frame(mode)) == p.SetMode(mode)


@pytest.mark.parametrize("mode_byte", [0, 6, 255])
def test_mode_write_with_invalid_mode_byte_is_rejected(mode_byte):
    with pytest.raises(p.InvalidModeError):
        p.parse_write(with_checksum(3, bytes([mode_byte])))


@given(st.integers(0, 0x1F))
def test_alg_onoff_write_and_read_round_trip(value):
    assert p.parse_write(p.alg_onoff_frame(value)) == p.SetAlgOnOff(p.AlgOnOff(value))
    assert p.decode_alg_onoff_response(p.encode_alg_onoff_response(value)) == value


@pytest.mark.parametrize("value", [0x20, 0x40, 0x80, 0xF7])
def test_alg_onoff_reserved_bits_are_rejected(value):
    with pytest.raises(p.ReservedBitsError, match="reserved bits 5-7"):
        p.parse_write(with_checksum(1, bytes([value])))
    with pytest.raises(p.ReservedBitsError):
        p.decode_alg_onoff_response(bytes([value, p.checksum(bytes([4, value]))]))
    with pytest.raises(p.ReservedBitsError):
        p.alg_onoff_frame(value)


def test_alg_onoff_default_is_0x17():
    d = p.ALG_ONOFF_DEFAULT
    assert int(d) == 0x17
    assert p.AlgOnOff.COIL_X in d and p.AlgOnOff.SET_RESET in d and p.AlgOnOff.MAG_MEAN not in d


@pytest.mark.parametrize("module", [5, 6, 17, 255])
def test_unknown_modules_are_rejected(module):
    with pytest.raises(p.UnknownModuleError, match=f"unknown module number {module}"):
        p.parse_write(with_checksum(module, b"\x00"))
    with pytest.raises(p.UnknownModuleError):
        p.parse_read_request(bytes([module]))


def test_read_only_modules_cannot_be_written_and_write_modules_cannot_be_read():
    with pytest.raises(p.UnknownModuleError, match="cannot be written"):
        p.parse_write(with_checksum(0, b"\x00"))
    with pytest.raises(p.UnknownModuleError, match="cannot be written"):
        p.parse_write(with_checksum(4, b"\x00"))
    for module in (1, 2, 3):
        with pytest.raises(p.UnknownModuleError, match="cannot be read"):
            p.parse_read_request(bytes([module]))


@pytest.mark.parametrize(
    "frame", [b"", b"\x03", bytes([3, 2, 2, 7]), bytes([2]) + bytes(14), bytes([1, 0x17])]
)
def test_write_frames_of_wrong_length_are_frame_errors(frame):
    with pytest.raises(p.FrameError):
        p.parse_write(frame)


def test_write_frame_with_bad_checksum_is_rejected():
    frame = bytearray(p.mode_frame(p.Mode.PS))
    frame[-1] ^= 1
    with pytest.raises(p.ChecksumError):
        p.parse_write(bytes(frame))


def test_read_request_and_lengths():
    assert p.read_request(p.Module.HOUSEKEEPING) == b"\x00"
    assert p.read_response_length(p.Module.HOUSEKEEPING) == 31
    assert p.read_response_length(p.Module.READ_ALGONOFF) == 2
    assert p.parse_read_request(b"\x04") is p.Module.READ_ALGONOFF
    with pytest.raises(p.FrameError):
        p.parse_read_request(b"\x00\x00")


# --- anything at all is either parsed or rejected with a ProtocolError ------------------------


@settings(max_examples=2000)
@given(st.binary(max_size=40))
def test_random_write_frames_parse_or_raise_protocol_error(frame):
    try:
        command = p.parse_write(frame)
    except p.ProtocolError:
        return
    # Whatever parsed must re-encode to the very same bytes.
    if isinstance(command, p.SetMode):
        assert p.mode_frame(command.mode) == frame
    elif isinstance(command, p.SetAlgOnOff):
        assert p.alg_onoff_frame(command.value) == frame
    else:
        assert p.write_frame(p.Module.UPDATE_REFERENCE, command.raw) == frame


@settings(max_examples=2000)
@given(st.binary(min_size=31, max_size=31))
def test_random_housekeeping_frames_decode_or_raise_protocol_error(frame):
    try:
        hk = p.decode_housekeeping(frame)
    except p.ProtocolError:
        return
    assert p.encode_housekeeping(hk) == frame
