"""The ground segment's packets: CCSDS space packets (CCSDS 133.0-B) with a PUS-C secondary
header (ECSS-E-ST-70-41C), defined once here as tables of fields.

Everything else is made from these tables: the encoders below, the telecommand decoder of
:mod:`flightsw.ground.service`, and the XTCE mission database (``adcs xtce``, generated from
them by :mod:`tools.xtce`), so that the database cannot drift from what is sent.

* **Telemetry**, one APID per kind: housekeeping (the stored record: raw counts with their
  calibrations to µT, mA and °C), the ADS output (quaternion, rate, selector state,
  validity), events (mode change, upload accepted or refused, fault detected, cleared) and
  the verification reports of telecommands (PUS service 1).
* **Time**: CUC (CCSDS 301.0-B-4) in the PUS-C time field, with its P-field in the packet:
  ``0x2E`` = agency-defined epoch, 4 coarse and 2 fine octets; the epoch is 1970-01-01 UTC
  (Unix seconds, no leap seconds), Yamcs' ``epoch: UNIX``.
* **Telecommands**: the DHCS requests of :mod:`flightsw.telecommands` as PUS-C TCs of one
  APID, service :data:`TC_SERVICE`, one subtype per request, CRC-16/CCITT (IBM-3740) at the
  end; argument ranges are part of the table and checked before anything is done.

The space-packet and PUS headers, the CRC and the verification reports are
``spacepackets``'; the source data (big-endian, byte-sized fields) is packed here with
:mod:`struct` from the tables.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any

import numpy as np

from flightsw.ads import processing
from flightsw.ads.config import SENSOR_COUNTS, ProcessingConfig
from flightsw.modes import ObcMode
from hal.icd import board
from hal.icd import protocol as p

APID_HK = 0x64  # 100: the housekeeping record
APID_ADS = 0x65  # 101: the attitude determination output
APID_EVENT = 0x66  # 102: events
APID_VERIFICATION = 0x67  # 103: telecommand verification reports (PUS service 1)
APID_TC = 0xC8  # 200: telecommands to the ADCS
TC_SERVICE = 200  # mission-specific PUS service: the DHCS requests
HK_SERVICE, HK_SUBTYPE = 3, 25  # PUS 3: housekeeping parameter report
EVENT_SERVICE = 5  # PUS 5: subtypes 1-4 by severity
VERIFICATION_SERVICE = 1

CUC_PFIELD = 0x2E  # agency epoch (1970-01-01 UTC), 4 coarse + 2 fine octets
TIME_LEN = 7  # P-field + T-field
MAX_TC_LEN = 1024  # longest telecommand accepted (a TLE upload is ~160 bytes)

# One struct code per wire type; every field is byte-sized and big-endian (a string is
# ``{size}s``: its bytes, NUL-padded).
WIRE = {
    "uint8": "B",
    "uint16": "H",
    "uint32": "I",
    "int16": "h",
    "int32": "i",
    "float32": "f",
    "float64": "d",
    "bool": "B",
    "enum": "B",
}


@dataclass(frozen=True)
class Field:
    """One parameter (telemetry) or argument (telecommand) of a packet.

    ``kind`` is a key of :data:`WIRE` or ``"string"``: UTF-8 in a fixed ``size`` of bytes,
    ended by a NUL and padded with NULs (so at most ``size - 1`` bytes of text).
    A raw integer with a calibration is turned into engineering units by ground:
    ``poly`` (``eng = c0 + c1 raw``) or ``spline`` (points ``(raw, eng)``, linear between
    them). ``choices`` are the labels of an enum, its values 0, 1, … unless ``values``
    gives them. ``valid`` is an argument's range (engineering units, inclusive)."""

    name: str
    kind: str
    unit: str | None = None
    doc: str = ""
    poly: tuple[float, float] | None = None
    spline: tuple[tuple[float, float], ...] | None = None
    choices: tuple[str, ...] = ()
    values: tuple[int, ...] = ()
    valid: tuple[float, float] | None = None
    size: int = 160  # strings: bytes on the wire

    def enum_values(self) -> tuple[int, ...]:
        return self.values or tuple(range(len(self.choices)))

    def quantise(self, eng: float) -> int:
        """The raw integer that stands for ``eng`` under ``poly`` (rounded, saturated)."""
        assert self.poly is not None
        lo, hi = int_range(self.kind)
        return int(min(max(round((eng - self.poly[0]) / self.poly[1]), lo), hi))


def int_range(kind: str) -> tuple[int, int]:
    """The raw values an integer wire type holds."""
    bits = int(kind.removeprefix("uint").removeprefix("int"))
    if kind.startswith("uint"):
        return 0, 2**bits - 1
    return -(2 ** (bits - 1)), 2 ** (bits - 1) - 1


@dataclass(frozen=True)
class PacketKind:
    """A telemetry packet kind (APID, PUS service and subtype) or a telecommand; its
    source data is one :class:`struct.Struct` of its fields, made once."""

    name: str
    apid: int
    service: int
    subtype: int
    fields: tuple[Field, ...]
    doc: str = ""
    layout: struct.Struct = field(init=False, repr=False, compare=False)
    by_name: dict[str, Field] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        codes = "".join(f"{f.size}s" if f.kind == "string" else WIRE[f.kind] for f in self.fields)
        object.__setattr__(self, "layout", struct.Struct(">" + codes))
        object.__setattr__(self, "by_name", {f.name: f for f in self.fields})


# --- calibrations, from the board's and the processing's own conversions ----------------------


def _line(f) -> tuple[float, float]:
    """``(c0, c1)`` of a conversion ``f`` that is linear in the count (checked)."""
    y0, y1, y2 = (float(f(c)) for c in (0.0, 1.0, 4095.0))
    c1 = (y2 - y0) / 4095.0
    if not math.isclose(y0 + c1, y1, rel_tol=1e-9, abs_tol=1e-12):
        raise AssertionError("calibration is not linear")
    return y0, c1


def _mag_fields() -> tuple[Field, ...]:
    """The three magnetometer counts (bridge axes A, B, C) as the field along SCB's axes
    (MAG_TO_SCB: each SCB axis is one bridge axis, signed), µT, ground's calibration (scale,
    hard-iron offset) not applied: as ``adcs hk --json`` gives ``field_body_ut``."""
    fields = []
    for col, sample in enumerate(p.SAMPLE_NAMES[:3]):
        row = int(np.flatnonzero(board.MAG_TO_SCB[:, col])[0])
        sign = float(board.MAG_TO_SCB[row, col])
        poly = _line(lambda c, sign=sign: sign * board.counts_to_tesla(c) * 1e6)
        axis = "xyz"[row]
        fields.append(
            Field(
                f"field_scb_{axis}",
                "uint16",
                "uT",
                f"field along SCB {axis}: magnetometer count {sample} (bridge axis "
                f"{'ABC'[col]}), sign {'+' if sign > 0 else '-'}",
                poly=poly,
            )
        )
    return tuple(fields)  # in the order of the housekeeping frame: bridge A, B, C


SPLINE_TOLERANCE_C = 0.005  # the temperature spline's largest error against the curve


def temperature_points(tolerance_c: float = SPLINE_TOLERANCE_C) -> tuple[tuple[float, float], ...]:
    """The thermistor's Steinhart-Hart curve (S3.1, the default calibration offset) as the
    fewest points of a linear spline that stay within ``tolerance_c`` of it at every count
    where a thermistor answers (greedy: each segment as long as the tolerance allows)."""
    offset = ProcessingConfig().thermistor_offset_c
    counts = np.arange(0, board.ADC_COUNTS, dtype=float)
    t = processing.temperatures_c(counts, offset)
    ok = np.flatnonzero(np.isfinite(t))
    lo, hi = int(ok[0]), int(ok[-1])
    points = [lo]
    while points[-1] < hi:
        a, b = points[-1], points[-1] + 1
        while b < hi:
            c = np.arange(a, b + 2)
            line = t[a] + (t[b + 1] - t[a]) * (c - a) / (b + 1 - a)
            if np.max(np.abs(line - t[c])) > tolerance_c:
                break
            b += 1
        points.append(b)
    curve = [(float(c), float(t[c])) for c in points]
    # one point more, past the ADC's last count on the last segment's line: no count falls
    # on the spline's end, where space-packet-parser 6.2 fails (raw == the last point)
    (x0, y0), (x1, y1) = curve[-2:]
    end = float(board.ADC_COUNTS)
    return (*curve, (end, y1 + (y1 - y0) / (x1 - x0) * (end - x1)))


def _sample_fields() -> tuple[Field, ...]:
    sun = _line(lambda c: processing.sun_sensor_currents_a(np.array([c]))[0] * 1e3)
    coil = _line(lambda c: board.counts_to_amps(float(c)) * 1e3)
    spline = temperature_points()
    mag = _mag_fields()
    suns = tuple(
        Field(
            f"sun_current_{i}",
            "uint16",
            "mA",
            f"sun sensor {i} photocurrent, before calibration and temperature compensation",
            poly=sun,
        )
        for i in range(1, 7)
    )
    coils = tuple(
        Field(f"coil_current_{a}", "uint16", "mA", f"coil {a} current", poly=coil) for a in "xyz"
    )
    temps = tuple(
        Field(
            f"temperature_{i}",
            "uint16",
            "degC",
            f"sun sensor {i} temperature (no value: no thermistor answers)",
            spline=spline,
        )
        for i in range(1, 7)
    )
    return mag + suns + coils + temps


OBC_MODES = tuple(m.value for m in ObcMode)
PIC_MODES = ("NONE", *(m.name for m in p.Mode))  # NONE: no housekeeping this tick
PIC_MODE_VALUES = (0, *(int(m) for m in p.Mode))
SOURCES = ("none", "ekf", "deterministic", "held")
OPERATIONS = ("primary", "secondary", "tertiary")

HK = PacketKind(
    "hk",
    APID_HK,
    HK_SERVICE,
    HK_SUBTYPE,
    (
        Field("tick", "uint32", doc="tick number since the flight process started"),
        Field("obc_mode", "enum", doc="the OBC's mode (fig. 2.3)", choices=OBC_MODES),
        Field("pic_mode", "enum", doc="the PIC's mode", choices=PIC_MODES, values=PIC_MODE_VALUES),
        Field("error", "uint8", doc="the PIC's error flags (table G.1 position 1)"),
        Field("samples_valid", "bool", doc="the housekeeping frame was read this tick"),
        *_sample_fields(),
        Field("missed_deadlines", "uint32", doc="ticks skipped since start"),
        Field("overruns", "uint32", doc="late ticks since start"),
        Field("lateness", "float32", "s", "how late this tick started"),
        Field("bus_transactions", "uint32", doc="I2C transactions since start"),
        Field("bus_failures", "uint32", doc="I2C operations that exhausted their attempts"),
    ),
    "one housekeeping record a tick (as stored, as `adcs hk --json` gives it)",
)

Q_SCALE = 1.0 / 32767.0
RATE_SCALE_DEG_S = 1e-5  # int32: ±21,474°/s

ADS = PacketKind(
    "ads",
    APID_ADS,
    HK_SERVICE,
    HK_SUBTYPE,
    (
        Field("ads_tick", "uint32", doc="tick number"),
        Field("attitude_valid", "bool", doc="an attitude estimate exists"),
        *(
            Field(
                f"q{i}",
                "int16",
                doc=f"quaternion component {i} (ECI to SCB, scalar last)",
                poly=(0.0, Q_SCALE),
            )
            for i in range(1, 5)
        ),
        Field("rate_valid", "bool", doc="a rate estimate exists"),
        *(
            Field(
                f"rate_{a}",
                "int32",
                "deg/s",
                f"body rate about SCB {a}",
                poly=(0.0, RATE_SCALE_DEG_S),
            )
            for a in "xyz"
        ),
        Field("source", "enum", doc="the selector's source", choices=SOURCES),
        Field("operation", "enum", doc="operation (§3.5)", choices=OPERATIONS),
        Field("sun_valid", "bool", doc="a sun vector was measured"),
        Field("field_valid", "bool", doc="a field vector was measured"),
        Field("eclipse", "bool", doc="the on-board model says eclipse"),
        Field("albedo_visible", "bool", doc="the albedo correction applied"),
        Field("ekf_converged", "bool", doc="the EKF has converged"),
        Field("albedo_scale", "float32", doc="the albedo scale estimated on board"),
        Field("implausible", "uint8", doc="how many measurements were kept out as implausible"),
    ),
    "the attitude determination output of a tick",
)


# The ADS packet's flags and the housekeeping record's validity keys they carry.
ADS_FLAGS = (
    ("sun_valid", "sun"),
    ("field_valid", "field"),
    ("eclipse", "eclipse"),
    ("albedo_visible", "albedo"),
    ("ekf_converged", "ekf_converged"),
)


class Event(IntEnum):
    MODE_CHANGE = 1
    UPLOAD_ACCEPTED = 2
    UPLOAD_REFUSED = 3
    FAULT = 4
    CLEARED = 5


class Severity(IntEnum):
    """PUS 5 subtypes."""

    INFO = 1
    LOW = 2
    MEDIUM = 3
    HIGH = 4


EVENT = PacketKind(
    "event",
    APID_EVENT,
    EVENT_SERVICE,
    0,  # 1-4: the severity
    (
        Field(
            "event_id",
            "enum",
            doc="what happened",
            choices=tuple(e.name for e in Event),
            values=tuple(int(e) for e in Event),
        ),
        Field("event_text", "string", doc="the event in words, as the journal has it"),
    ),
    "an event; the PUS subtype is its severity (1 info, 2 low, 3 medium, 4 high)",
)


class Failure(IntEnum):
    """The failure codes of a verification report (PUS 1, subtypes 2, 4, 8)."""

    ILLEGAL_APID = 1
    BAD_LENGTH = 2
    BAD_CRC = 3
    BAD_HEADER = 4
    ILLEGAL_COMMAND = 5
    BAD_ARGUMENT = 6
    REPLAYED_SEQUENCE = 7
    REFUSED = 8  # the flight software refused the request (the reason says why)
    INTERNAL = 9


# The telecommands: (subtype, the request's name, its arguments). The fields are those of
# the request (flightsw.telecommands.COMMANDS) under the same names.
BLACKLIST_KINDS = tuple(SENSOR_COUNTS)
COMMAND_MODES = ("FS", "DT", "PS", "CAM")
_TIME = (0.0, 2.0**32)


def _telecommand(subtype: int, name: str, fields: tuple[Field, ...], doc: str) -> PacketKind:
    return PacketKind(name, APID_TC, TC_SERVICE, subtype, fields, doc)


TELECOMMANDS = (
    _telecommand(
        1,
        "mode",
        (Field("mode", "enum", choices=COMMAND_MODES, doc="the mode to command"),),
        "command a mode",
    ),
    _telecommand(
        2,
        "config_set",
        (
            Field("key", "string", doc="the setting's dotted name", size=64),
            Field("value", "string", doc="its value as TOML text", size=192),
        ),
        "set one setting (validated and persisted before it is acknowledged)",
    ),
    _telecommand(
        3,
        "tle_upload",
        (
            Field("line1", "string", doc="TLE line 1", size=72),
            Field("line2", "string", doc="TLE line 2", size=72),
        ),
        "upload a two-line element set",
    ),
    _telecommand(
        4,
        "blacklist",
        (
            Field("kind", "enum", choices=BLACKLIST_KINDS, doc="the kind of sensor"),
            Field(
                "number",
                "uint8",
                doc="the sensor, numbered from 1 as housekeeping names it",
                valid=(1, 6),
            ),
            Field("off", "bool", doc="take it back"),
        ),
        "exclude a sensor, or take it back",
    ),
    _telecommand(
        5,
        "panels",
        tuple(
            Field(f"panel_{i}", "float32", "A", f"solar panel {i} current (S1.4)", valid=(0, 10))
            for i in range(1, 6)
        ),
        "the solar panels' currents (S1.4)",
    ),
    _telecommand(
        6,
        "plan_add",
        (
            Field("start", "float64", "s", "start, Unix seconds UTC", valid=_TIME),
            Field("end", "float64", "s", "end, Unix seconds UTC", valid=_TIME),
            Field("lat", "float64", "deg", "target latitude", valid=(-90, 90)),
            Field("lon", "float64", "deg", "target longitude", valid=(-180, 360)),
        ),
        "add a CAM entry to the flight plan",
    ),
    _telecommand(
        7,
        "plan_delete",
        (Field("id", "uint32", doc="the plan entry's id"),),
        "delete a flight-plan entry",
    ),
)
TC_BY_SUBTYPE = {k.subtype: k for k in TELECOMMANDS}
TELEMETRY = (HK, ADS, EVENT)


# --- source data ------------------------------------------------------------------------------


class DecodeError(ValueError):
    """Application data that does not match its table; ``failure`` says how."""

    def __init__(self, failure: Failure, message: str) -> None:
        super().__init__(message)
        self.failure = failure


def pack_fields(kind: PacketKind, raw: dict[str, Any]) -> bytes:
    """The source data of ``kind`` from the fields' raw (wire) values."""
    return kind.layout.pack(
        *(fixed_text(str(raw[f.name]), f.size) if f.kind == "string" else raw[f.name]
          for f in kind.fields)
    )  # fmt: skip


def fixed_text(text: str, size: int) -> bytes:
    """``text`` as UTF-8 in ``size`` bytes: cut (at a character) to leave room for the NUL,
    then padded with NULs."""
    data = text.encode("utf-8")[: size - 1].decode("utf-8", "ignore").encode("utf-8")
    return data.ljust(size, b"\0")


def unpack_fields(kind: PacketKind, data: bytes) -> dict[str, Any]:
    """The raw values of ``kind``'s fields in ``data`` (all of it), or :class:`DecodeError`."""
    if len(data) != kind.layout.size:
        raise DecodeError(
            Failure.BAD_LENGTH,
            f"{kind.name}: {len(data)} bytes of arguments, expected {kind.layout.size}",
        )
    values: dict[str, Any] = {}
    for f, v in zip(kind.fields, kind.layout.unpack(data), strict=True):
        if f.kind == "string":
            text, nul, _ = v.partition(b"\0")
            if not nul:
                raise DecodeError(
                    Failure.BAD_ARGUMENT, f"{kind.name}: {f.name} is not ended by NUL"
                )
            try:
                v = text.decode("utf-8")
            except UnicodeDecodeError:
                raise DecodeError(
                    Failure.BAD_ARGUMENT, f"{kind.name}: {f.name} is not UTF-8"
                ) from None
        values[f.name] = v
    return values


def check_arguments(kind: PacketKind, raw: dict[str, Any]) -> dict[str, Any]:
    """The engineering values of a telecommand's arguments, or :class:`DecodeError` naming
    the first one out of its range."""
    values: dict[str, Any] = {}
    for f in kind.fields:
        v = raw[f.name]
        if f.kind == "enum":
            if v not in f.enum_values():
                raise DecodeError(
                    Failure.BAD_ARGUMENT,
                    f"{kind.name}: {f.name} {v} is none of {', '.join(f.choices)}",
                )
            v = f.choices[f.enum_values().index(v)]
        elif f.kind == "bool":
            if v not in (0, 1):
                raise DecodeError(Failure.BAD_ARGUMENT, f"{kind.name}: {f.name} {v} is not 0 or 1")
            v = bool(v)
        elif f.kind.startswith("float") and not math.isfinite(v):
            raise DecodeError(Failure.BAD_ARGUMENT, f"{kind.name}: {f.name} is not finite")
        if f.valid is not None and not f.valid[0] <= v <= f.valid[1]:
            raise DecodeError(
                Failure.BAD_ARGUMENT,
                f"{kind.name}: {f.name} {v} is outside {f.valid[0]:g}..{f.valid[1]:g}",
            )
        values[f.name] = v
    if kind.name == "blacklist" and values["number"] > SENSOR_COUNTS[values["kind"]]:
        raise DecodeError(
            Failure.BAD_ARGUMENT,
            f"blacklist: {values['kind']} sensors are numbered 1-{SENSOR_COUNTS[values['kind']]}, "
            f"got {values['number']}",
        )
    return values


def request_of(kind: PacketKind, values: dict[str, Any]) -> dict[str, Any]:
    """The DHCS request (:mod:`flightsw.telecommands`) a telecommand stands for."""
    if kind.name == "blacklist":
        return {
            "cmd": "blacklist",
            "kind": values["kind"],
            "index": values["number"] - 1,  # the request is 0-based
            "off": values["off"],
        }
    if kind.name == "panels":
        return {"cmd": "panels", "values": [float(values[f"panel_{i}"]) for i in range(1, 6)]}
    return {"cmd": kind.name, **values}


def tc_source_data(kind: PacketKind, values: dict[str, Any]) -> bytes:
    """A telecommand's application data from its engineering values (ground's side)."""
    raw = {}
    for f in kind.fields:
        v = values[f.name]
        if f.kind == "enum" and isinstance(v, str):
            v = f.enum_values()[f.choices.index(v)]
        raw[f.name] = int(v) if f.kind == "bool" else v
    return pack_fields(kind, raw)


# --- telemetry from a tick --------------------------------------------------------------------


def cuc_time(unix_time: float) -> bytes:
    """CUC with its P-field: 4 octets of seconds since 1970-01-01 UTC and 2 of fraction."""
    seconds = math.floor(unix_time)
    fine = min(int(round((unix_time - seconds) * 65536.0)), 65535)
    return struct.pack(">BIH", CUC_PFIELD, seconds & 0xFFFFFFFF, fine)


def cuc_unix(time_field: bytes) -> float:
    """:func:`cuc_time` read back."""
    pfield, seconds, fine = struct.unpack(">BIH", bytes(time_field[:TIME_LEN]))
    if pfield != CUC_PFIELD:
        raise ValueError(f"CUC P-field {pfield:#04x}, expected {CUC_PFIELD:#04x}")
    return seconds + fine / 65536.0


def _enum_raw(f: Field, label: str | None, default: int = 0) -> int:
    if label is None or label not in f.choices:
        return default
    return f.enum_values()[f.choices.index(label)]


# The housekeeping packet's calibrated counts, in the order of the frame's samples.
_SAMPLE_FIELDS = tuple(f.name for f in HK.fields if f.poly or f.spline)


def hk_raw(record) -> dict[str, Any]:
    """The raw fields of the housekeeping packet of an :class:`~flightsw.hkstore.HkRecord`."""
    fields = HK.by_name
    samples = record.samples
    raw: dict[str, Any] = {
        "tick": record.tick & 0xFFFFFFFF,
        "obc_mode": _enum_raw(fields["obc_mode"], record.mode),
        "pic_mode": _enum_raw(fields["pic_mode"], record.pic_mode),
        "error": (record.error or 0) & 0xFF,
        "samples_valid": int(samples is not None),
    }
    counts = [samples[n] for n in p.SAMPLE_NAMES] if samples else [0] * len(p.SAMPLE_NAMES)
    for name, c in zip(_SAMPLE_FIELDS, counts, strict=True):
        raw[name] = int(c)
    v, bus = record.validity or {}, record.bus or {}
    raw.update(
        missed_deadlines=int(v.get("missed_deadlines", 0)) & 0xFFFFFFFF,
        overruns=int(v.get("overruns", 0)) & 0xFFFFFFFF,
        lateness=float(record.lateness),
        bus_transactions=int(bus.get("transactions", 0)) & 0xFFFFFFFF,
        bus_failures=int(bus.get("failures", 0)) & 0xFFFFFFFF,
    )
    return raw


def ads_raw(record) -> dict[str, Any]:
    """The raw fields of the ADS packet of an :class:`~flightsw.hkstore.HkRecord`."""
    fields = ADS.by_name
    v = record.validity or {}
    raw: dict[str, Any] = {"ads_tick": record.tick & 0xFFFFFFFF}
    q = record.q or [0.0, 0.0, 0.0, 0.0]
    raw["attitude_valid"] = int(record.q is not None)
    for i in range(4):
        raw[f"q{i + 1}"] = fields[f"q{i + 1}"].quantise(q[i])
    w = record.w or [0.0, 0.0, 0.0]
    raw["rate_valid"] = int(record.w is not None)
    for i, a in enumerate("xyz"):
        raw[f"rate_{a}"] = fields[f"rate_{a}"].quantise(math.degrees(w[i]))
    raw["source"] = _enum_raw(fields["source"], v.get("source"))
    raw["operation"] = _enum_raw(fields["operation"], v.get("operation"))
    for name, key in ADS_FLAGS:
        raw[name] = int(bool(v.get(key)))
    raw["albedo_scale"] = float(v.get("albedo_scale", 1.0))
    raw["implausible"] = min(len(v.get("implausible", ())), 255)
    return raw
