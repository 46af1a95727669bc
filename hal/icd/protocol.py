"""Appendix G of the ADS report: the I²C protocol between the OBC and the attitude PIC.

A sans-I/O codec (bytes in, typed messages out, like h11 for HTTP). The OBC client, the
PIC emulator and the serial bridge all use it; nothing here touches a bus.

How this project reads Appendix G (``DESIGN.md`` §3):

* The PIC's address is 0x80 as an 8-bit address with R/W̄ as bit 0, i.e. 7-bit ``0x40``.
* Master write cycle: ``START, 0x80, module, data…, chksum, STOP``.
* Master read cycle:  ``START, 0x80, module, REPEATED START, 0x81, data…, chksum, STOP``;
  the slave sends the data and the checksum.
* ``chksum`` is the least significant byte of the sum of all data bytes transmitted
  *including the module number* (for a read: the module number plus the returned bytes).
* Table G.1 is the I²C data array of the PIC, positions 0–44: housekeeping 0–29
  (module 0), reference 30–43 (module 2), algONOFF 44 (modules 1 and 4), with MODE at 0.

Every frame that is malformed in any way is rejected whole with a specific exception whose
message says what was expected and what arrived.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum, IntFlag

__all__ = [
    "PIC_ADDRESS_8BIT",
    "PIC_ADDRESS_7BIT",
    "Module",
    "Mode",
    "ErrorFlags",
    "AlgOnOff",
    "ALG_ONOFF_DEFAULT",
    "ProtocolError",
    "ChecksumError",
    "FrameError",
    "UnknownModuleError",
    "ReservedBitsError",
    "InvalidModeError",
    "ValueRangeError",
    "checksum",
    "SAMPLE_NAMES",
    "HOUSEKEEPING_LOW_BYTE_POSITION",
    "HOUSEKEEPING_NIBBLE_PAIRS",
    "Housekeeping",
    "encode_housekeeping",
    "decode_housekeeping",
    "Reference",
    "encode_reference",
    "decode_reference",
    "SetMode",
    "SetAlgOnOff",
    "SetReference",
    "WriteCommand",
    "write_frame",
    "mode_frame",
    "alg_onoff_frame",
    "reference_frame",
    "read_request",
    "read_response_length",
    "parse_write",
    "parse_read_request",
    "encode_alg_onoff_response",
    "decode_alg_onoff_response",
    "DATA_ARRAY_SIZE",
    "HOUSEKEEPING_POSITIONS",
    "REFERENCE_POSITIONS",
    "ALG_ONOFF_POSITION",
]

PIC_ADDRESS_8BIT = 0x80
PIC_ADDRESS_7BIT = PIC_ADDRESS_8BIT >> 1  # what smbus2 and the kernel take

SAMPLE_MAX = 0x0FFF  # every sample is a 12-bit ADC value


class Module(IntEnum):
    """Table G.2: I²C module numbers."""

    HOUSEKEEPING = 0
    UPDATE_ALGONOFF = 1
    UPDATE_REFERENCE = 2
    UPDATE_MODE = 3
    READ_ALGONOFF = 4


class Mode(IntEnum):
    """Position 0 of table G.1: the PIC's operating mode (0 and 6–255 invalid)."""

    INIT = 1
    FS = 2
    DT = 3
    PS = 4
    CAM = 5


class ErrorFlags(IntFlag):
    """Table G.3: the 16-bit error vector. A bit reads 1 while its fault is present."""

    NONE = 0
    COIL_X = 1 << 0
    COIL_Y = 1 << 1
    COIL_Z = 1 << 2
    MAG_X = 1 << 3
    MAG_Y = 1 << 4
    MAG_Z = 1 << 5
    MUX_1 = 1 << 6
    MUX_2 = 1 << 7
    MAG_SET_RESET = 1 << 8
    SUN_SENSOR = 1 << 9
    ADC = 1 << 10
    REF_1V22 = 1 << 11
    REF_2V5 = 1 << 12
    I2C = 1 << 13


ERROR_RESERVED_MASK = 0xC000  # bits 14–15: "not used", always 0


class AlgOnOff(IntFlag):
    """Table G.4: the algONOFF vector. Bits 5–7 are reserved and must be 0."""

    NONE = 0
    COIL_X = 1 << 0
    COIL_Y = 1 << 1
    COIL_Z = 1 << 2
    MAG_MEAN = 1 << 3  # 1 = mean of the samples, 0 = set/reset difference
    SET_RESET = 1 << 4  # set/reset pulses on


ALG_ONOFF_DEFAULT = AlgOnOff(0x17)  # coils on, difference mode, set/reset pulses on
ALG_ONOFF_RESERVED_MASK = 0xE0


# --- errors -------------------------------------------------------------------------------


class ProtocolError(ValueError):
    """A frame or value that Appendix G does not allow. The frame is rejected whole."""


class ChecksumError(ProtocolError):
    """The checksum byte does not match the LSB of the sum of module and data bytes."""

    def __init__(self, expected: int, got: int, module: int | None = None) -> None:
        where = f" in a module {module} frame" if module is not None else ""
        super().__init__(f"checksum mismatch{where}: expected 0x{expected:02X}, got 0x{got:02X}")
        self.expected = expected
        self.got = got
        self.module = module


class FrameError(ProtocolError):
    """A frame of the wrong length or shape."""


class UnknownModuleError(FrameError):
    """A module number outside table G.2, or one that cannot be used in this direction."""


class ReservedBitsError(ProtocolError):
    """Reserved bits (error bits 14–15, algONOFF bits 5–7) set."""


class InvalidModeError(ProtocolError):
    """A MODE byte that is not 1–5."""


class ValueRangeError(ProtocolError):
    """A value outside what the field can carry (12-bit samples, unit quaternions, …)."""


# --- checksum -----------------------------------------------------------------------------


def checksum(data: bytes | bytearray | Sequence[int]) -> int:
    """Appendix G.0.1: least significant byte of the sum of all bytes, module number included."""
    return sum(data) & 0xFF


def _verify_checksum(body: bytes, received: int, module: int | None) -> None:
    expected = checksum(body)
    if expected != received:
        raise ChecksumError(expected, received, module)


def _parse_mode(value: int) -> Mode:
    try:
        return Mode(value)
    except ValueError:
        raise InvalidModeError(
            f"invalid MODE byte {value}: expected 1 INIT, 2 FS, 3 DT, 4 PS or 5 CAM"
        ) from None


def _parse_alg_onoff(value: int) -> AlgOnOff:
    if not 0 <= value <= 0xFF:
        raise ValueRangeError(f"algONOFF {value} does not fit in one byte")
    if value & ALG_ONOFF_RESERVED_MASK:
        raise ReservedBitsError(
            f"algONOFF 0x{value:02X} has reserved bits 5-7 set "
            f"(0x{value & ALG_ONOFF_RESERVED_MASK:02X}); they must be 0"
        )
    return AlgOnOff(value)


def _parse_error_vector(value: int) -> ErrorFlags:
    if not 0 <= value <= 0xFFFF:
        raise ValueRangeError(f"error vector {value} does not fit in 16 bits")
    if value & ERROR_RESERVED_MASK:
        raise ReservedBitsError(
            f"error vector 0x{value:04X} has unused bits 14-15 set; they must be 0"
        )
    return ErrorFlags(value)


# --- housekeeping (module 0), table G.1 positions 0–29 -----------------------------------

SAMPLE_NAMES: tuple[str, ...] = (
    "mag_x", "mag_y", "mag_z",
    "sun_1", "sun_2", "sun_3", "sun_4", "sun_5", "sun_6",
    "current_x", "current_y", "current_z",
    "temp_1", "temp_2", "temp_3", "temp_4", "temp_5", "temp_6",
)  # fmt: skip
"""The 18 twelve-bit samples in the order of their low bytes, positions 3–20."""

HOUSEKEEPING_LOW_BYTE_POSITION: dict[str, int] = {
    name: 3 + i for i, name in enumerate(SAMPLE_NAMES)
}

HOUSEKEEPING_NIBBLE_PAIRS: tuple[tuple[int, str, str], ...] = (
    (21, "current_x", "mag_x"),
    (22, "current_y", "mag_y"),
    (23, "current_z", "mag_z"),
    (24, "temp_1", "sun_1"),
    (25, "temp_2", "sun_2"),
    (26, "temp_3", "sun_3"),
    (27, "temp_4", "sun_4"),
    (28, "temp_5", "sun_5"),
    (29, "temp_6", "sun_6"),
)
"""Positions 21–29: ``(position, high-nibble sample, low-nibble sample)``. The first name of
each pair in table G.1 sits in the high nibble; a sample is ``(nibble << 8) | low_byte``."""

HOUSEKEEPING_DATA_LENGTH = 30
DATA_ARRAY_SIZE = 45
HOUSEKEEPING_POSITIONS = range(0, 30)
REFERENCE_POSITIONS = range(30, 44)
ALG_ONOFF_POSITION = 44


def _check_samples(name: str, values: Sequence[int], count: int) -> tuple[int, ...]:
    values = tuple(values)
    if len(values) != count:
        raise ValueRangeError(f"housekeeping {name}: expected {count} samples, got {len(values)}")
    for i, v in enumerate(values):
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= SAMPLE_MAX:
            raise ValueRangeError(
                f"housekeeping {name}[{i}] = {v!r}: expected an integer 0-{SAMPLE_MAX}"
            )
    return values


@dataclass(frozen=True)
class Housekeeping:
    """One housekeeping frame (module 0): mode, error vector and 18 raw 12-bit samples."""

    mode: Mode
    error: ErrorFlags
    mag: tuple[int, int, int]
    sun: tuple[int, int, int, int, int, int]
    current: tuple[int, int, int]
    temp: tuple[int, int, int, int, int, int]

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", _parse_mode(int(self.mode)))
        object.__setattr__(self, "error", _parse_error_vector(int(self.error)))
        object.__setattr__(self, "mag", _check_samples("mag", self.mag, 3))
        object.__setattr__(self, "sun", _check_samples("sun", self.sun, 6))
        object.__setattr__(self, "current", _check_samples("current", self.current, 3))
        object.__setattr__(self, "temp", _check_samples("temp", self.temp, 6))

    def samples(self) -> dict[str, int]:
        """The 18 samples by name (``mag_x`` … ``temp_6``)."""
        values = self.mag + self.sun + self.current + self.temp
        return dict(zip(SAMPLE_NAMES, values, strict=True))

    @classmethod
    def from_samples(
        cls, mode: Mode, error: ErrorFlags, samples: Mapping[str, int]
    ) -> Housekeeping:
        missing = [n for n in SAMPLE_NAMES if n not in samples]
        if missing:
            raise ValueRangeError(f"housekeeping samples missing: {', '.join(missing)}")
        s = [samples[n] for n in SAMPLE_NAMES]
        mag, sun, current, temp = s[0:3], s[3:9], s[9:12], s[12:18]
        return cls(
            mode,
            error,
            (mag[0], mag[1], mag[2]),
            (sun[0], sun[1], sun[2], sun[3], sun[4], sun[5]),
            (current[0], current[1], current[2]),
            (temp[0], temp[1], temp[2], temp[3], temp[4], temp[5]),
        )


def encode_housekeeping_data(hk: Housekeeping) -> bytes:
    """The 30 data bytes of table G.1 positions 0–29 (no checksum)."""
    data = bytearray(HOUSEKEEPING_DATA_LENGTH)
    data[0] = int(hk.mode)
    error = int(hk.error)
    data[1] = error & 0xFF  # ERROR 1: bits 0–7
    data[2] = error >> 8  # ERROR 2: bits 8–15
    samples = hk.samples()
    for name, pos in HOUSEKEEPING_LOW_BYTE_POSITION.items():
        data[pos] = samples[name] & 0xFF
    for pos, high_name, low_name in HOUSEKEEPING_NIBBLE_PAIRS:
        data[pos] = ((samples[high_name] >> 8) << 4) | (samples[low_name] >> 8)
    return bytes(data)


def encode_housekeeping(hk: Housekeeping) -> bytes:
    """What the PIC sends after module 0: 30 data bytes and the checksum (31 bytes).

    The checksum covers the module number 0 as well, which adds nothing to the sum.
    """
    data = encode_housekeeping_data(hk)
    return data + bytes([checksum(bytes([Module.HOUSEKEEPING]) + data)])


def decode_housekeeping(frame: bytes) -> Housekeeping:
    """Parse the 31 bytes the PIC returns for module 0; raises on any defect."""
    frame = bytes(frame)
    expected_len = HOUSEKEEPING_DATA_LENGTH + 1
    if len(frame) != expected_len:
        raise FrameError(f"housekeeping frame: expected {expected_len} bytes, got {len(frame)}")
    data, received = frame[:-1], frame[-1]
    _verify_checksum(bytes([Module.HOUSEKEEPING]) + data, received, Module.HOUSEKEEPING)
    mode = _parse_mode(data[0])
    error = _parse_error_vector(data[1] | (data[2] << 8))
    high: dict[str, int] = {}
    for pos, high_name, low_name in HOUSEKEEPING_NIBBLE_PAIRS:
        high[high_name] = data[pos] >> 4
        high[low_name] = data[pos] & 0x0F
    samples = {
        name: (high[name] << 8) | data[pos] for name, pos in HOUSEKEEPING_LOW_BYTE_POSITION.items()
    }
    return Housekeeping.from_samples(mode, error, samples)


# --- reference (module 2), table G.1 positions 30–43 -------------------------------------

QUATERNION_SCALE = 32767
RATE_LSB_RAD_S = 1e-5
INT16_LIMIT = 32767
REFERENCE_LENGTH = 14
QUATERNION_NORM_TOLERANCE = 1e-3  # what the encoder accepts as "unit"
WIRE_NORM_TOLERANCE = 1e-2  # what the decoder accepts after quantisation (~1e-4 worst case)


@dataclass(frozen=True)
class Reference:
    """Module 2: attitude error quaternion and rate error for the PIC's control law.

    ``q`` is the error quaternion of the body relative to the reference attitude, scalar
    last ``[q1, q2, q3, q4]``; ``w`` is the body rate relative to the reference rate in the
    SCB frame, rad/s.
    """

    q: tuple[float, float, float, float]
    w: tuple[float, float, float]

    def __post_init__(self) -> None:
        q = tuple(float(x) for x in self.q)
        w = tuple(float(x) for x in self.w)
        if len(q) != 4 or len(w) != 3:
            raise ValueRangeError(
                f"reference: expected 4 quaternion and 3 rate components, got {len(q)} and {len(w)}"
            )
        if not all(math.isfinite(x) for x in q + w):
            raise ValueRangeError(f"reference has non-finite components: q={q}, w={w}")
        object.__setattr__(self, "q", q)
        object.__setattr__(self, "w", w)


def _int16_le(value: int) -> bytes:
    return int(value).to_bytes(2, "little", signed=True)


def encode_reference(ref: Reference) -> bytes:
    """The 14 payload bytes of module 2: Q1…Q4, WX, WY, WZ as int16, LSB first.

    The quaternion must be unit (within 1e-3); it is renormalised and its sign chosen so
    Q4 ≥ 0 (q and −q are the same rotation). Rates saturate at ±32767 LSB = ±0.32767 rad/s.
    """
    norm = math.sqrt(sum(x * x for x in ref.q))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise ValueRangeError(f"reference quaternion norm {norm:.6f}: expected a unit quaternion")
    q = [x / norm for x in ref.q]
    if q[3] < 0:
        q = [-x for x in q]
    out = bytearray()
    for x in q:
        out += _int16_le(max(-INT16_LIMIT, min(INT16_LIMIT, round(x * QUATERNION_SCALE))))
    for x in ref.w:
        out += _int16_le(max(-INT16_LIMIT, min(INT16_LIMIT, round(x / RATE_LSB_RAD_S))))
    return bytes(out)


def decode_reference(payload: bytes) -> Reference:
    """Parse the 14 payload bytes of module 2; rejects what the encoder can never produce."""
    payload = bytes(payload)
    if len(payload) != REFERENCE_LENGTH:
        raise FrameError(
            f"reference payload: expected {REFERENCE_LENGTH} bytes, got {len(payload)}"
        )
    raw = [int.from_bytes(payload[i : i + 2], "little", signed=True) for i in range(0, 14, 2)]
    names = ("Q1", "Q2", "Q3", "Q4", "WX", "WY", "WZ")
    for name, v in zip(names, raw, strict=True):
        if v < -INT16_LIMIT:
            raise ValueRangeError(f"reference {name} = {v}: expected -32767..32767")
    if raw[3] < 0:
        raise ValueRangeError(f"reference Q4 = {raw[3]}: expected Q4 >= 0")
    q = tuple(v / QUATERNION_SCALE for v in raw[:4])
    norm = math.sqrt(sum(x * x for x in q))
    if abs(norm - 1.0) > WIRE_NORM_TOLERANCE:
        raise ValueRangeError(f"reference quaternion norm {norm:.4f}: expected 1 (within 0.01)")
    w = tuple(v * RATE_LSB_RAD_S for v in raw[4:])
    return Reference(q, w)  # type: ignore[arg-type]


# --- write cycles (modules 1, 2, 3) --------------------------------------------------------

WRITE_PAYLOAD_LENGTH: dict[Module, int] = {
    Module.UPDATE_ALGONOFF: 1,
    Module.UPDATE_REFERENCE: REFERENCE_LENGTH,
    Module.UPDATE_MODE: 1,
}
READ_DATA_LENGTH: dict[Module, int] = {
    Module.HOUSEKEEPING: HOUSEKEEPING_DATA_LENGTH,
    Module.READ_ALGONOFF: 1,
}


@dataclass(frozen=True)
class SetMode:
    """Module 3 write: change the PIC's mode."""

    mode: Mode


@dataclass(frozen=True)
class SetAlgOnOff:
    """Module 1 write: update the algONOFF vector."""

    value: AlgOnOff


@dataclass(frozen=True)
class SetReference:
    """Module 2 write: update the reference (error quaternion and rate)."""

    reference: Reference
    raw: bytes  # the 14 payload bytes as received, the PIC's positions 30–43


WriteCommand = SetMode | SetAlgOnOff | SetReference


def write_frame(module: Module, payload: bytes) -> bytes:
    """Master write cycle body: ``module, data…, chksum`` (what follows the address)."""
    module = Module(module)
    if module not in WRITE_PAYLOAD_LENGTH:
        raise UnknownModuleError(f"module {int(module)} ({module.name}) is not a write module")
    if len(payload) != WRITE_PAYLOAD_LENGTH[module]:
        raise FrameError(
            f"module {int(module)} payload: expected {WRITE_PAYLOAD_LENGTH[module]} bytes, "
            f"got {len(payload)}"
        )
    body = bytes([module]) + bytes(payload)
    return body + bytes([checksum(body)])


def mode_frame(mode: Mode) -> bytes:
    """Module 3 write frame for ``mode``."""
    return write_frame(Module.UPDATE_MODE, bytes([_parse_mode(int(mode))]))


def alg_onoff_frame(value: AlgOnOff | int) -> bytes:
    """Module 1 write frame for the algONOFF vector ``value``."""
    return write_frame(Module.UPDATE_ALGONOFF, bytes([_parse_alg_onoff(int(value))]))


def reference_frame(ref: Reference) -> bytes:
    """Module 2 write frame for ``ref``."""
    return write_frame(Module.UPDATE_REFERENCE, encode_reference(ref))


def _parse_module(value: int) -> Module:
    try:
        return Module(value)
    except ValueError:
        raise UnknownModuleError(f"unknown module number {value}: expected 0-4") from None


def parse_write(frame: bytes) -> WriteCommand:
    """Slave side: parse a master write cycle body ``module, data…, chksum``.

    Checked in this order: module known and writable, length, checksum, contents.
    """
    frame = bytes(frame)
    if len(frame) < 2:
        raise FrameError(f"write frame: expected at least 2 bytes, got {len(frame)}")
    module = _parse_module(frame[0])
    if module not in WRITE_PAYLOAD_LENGTH:
        raise UnknownModuleError(f"module {int(module)} ({module.name}) cannot be written")
    expected_len = 2 + WRITE_PAYLOAD_LENGTH[module]
    if len(frame) != expected_len:
        raise FrameError(
            f"module {int(module)} write frame: expected {expected_len} bytes, got {len(frame)}"
        )
    body, received = frame[:-1], frame[-1]
    _verify_checksum(body, received, module)
    payload = body[1:]
    if module is Module.UPDATE_MODE:
        return SetMode(_parse_mode(payload[0]))
    if module is Module.UPDATE_ALGONOFF:
        return SetAlgOnOff(_parse_alg_onoff(payload[0]))
    return SetReference(decode_reference(payload), payload)


# --- read cycles (modules 0, 4) ------------------------------------------------------------


def read_request(module: Module) -> bytes:
    """The byte the master writes before the repeated start of a read cycle."""
    module = _parse_module(int(module))
    if module not in READ_DATA_LENGTH:
        raise UnknownModuleError(f"module {int(module)} ({module.name}) cannot be read")
    return bytes([module])


def read_response_length(module: Module) -> int:
    """How many bytes the master reads after the repeated start: data plus checksum."""
    return READ_DATA_LENGTH[Module(module)] + 1


def parse_read_request(data: bytes) -> Module:
    """Slave side: the bytes written before the repeated start must be one readable module."""
    data = bytes(data)
    if len(data) != 1:
        raise FrameError(f"read request: expected 1 module byte, got {len(data)} bytes")
    module = _parse_module(data[0])
    if module not in READ_DATA_LENGTH:
        raise UnknownModuleError(f"module {int(module)} ({module.name}) cannot be read")
    return module


def encode_alg_onoff_response(value: AlgOnOff | int) -> bytes:
    """What the PIC sends after module 4: the algONOFF byte and the checksum."""
    v = int(_parse_alg_onoff(int(value)))
    return bytes([v, checksum(bytes([Module.READ_ALGONOFF, v]))])


def decode_alg_onoff_response(frame: bytes) -> AlgOnOff:
    """Master side: parse the 2 bytes returned for module 4."""
    frame = bytes(frame)
    if len(frame) != 2:
        raise FrameError(f"algONOFF response: expected 2 bytes, got {len(frame)}")
    _verify_checksum(bytes([Module.READ_ALGONOFF, frame[0]]), frame[1], Module.READ_ALGONOFF)
    return _parse_alg_onoff(frame[0])
