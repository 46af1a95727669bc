"""The flight software's configuration (ADS report §3.6, S2.1–S2.8): TOML on disk, typed in code.

* :class:`AdcsConfig` holds every setting; building one validates all of it, and errors
  name the field (``ads.sun_calibration[3]``).
* :func:`with_value` is an upload from ground: it parses one ``section.key = value``,
  builds the whole new configuration, and either returns it or raises — nothing is
  half-applied.
* :class:`ConfigFile` persists atomically: write a temporary file beside the target,
  fsync it, rename it over the target, fsync the directory. A power cut leaves the old or
  the new configuration, never a mix.

The defaults live in this module; ``config/default.toml`` is generated from them
(``adcs run --print-default-config``) and a test keeps the two equal.
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomli_w

from flightsw.ads.config import (
    AlbedoCorrection,
    Blacklist,
    ConfigError,
    Operation,
    ProcessingConfig,
    is_integer_in,
    is_number_in,
)
from flightsw.ads.models.orbit import TleError, validate_tle
from flightsw.dhcs import nesting_depth
from flightsw.durable import atomic_write_text
from hal.icd import pointing

# A 700 km sun-synchronous orbit at the start of the report's simulations (table 11.1).
DEFAULT_TLE = (
    "1 27846U          03172.53125000  .00000000  00000-0  20000-4 0    05",
    "2 27846  98.1880   0.0000 0001000   0.0000   0.0000 14.57888518    09",
)


@dataclass(frozen=True)
class ControlConfig:
    """What the OBC must know of the attitude board's actuators.

    With ``actuator = "wheels"`` the PIC runs the reaction-wheel PD law
    (``hal.pic.control.WheelPD``) with these gains; the wheels' torque reaches no
    housekeeping field, so the OBC computes the torque its own reference asks for and gives
    it to the EKF as a known input (as eq. 11.18 does for the coils). The board is given
    the same gains from here (:meth:`gains`).
    """

    actuator: str = "magnetorquers"  # what points the satellite: "magnetorquers" or "wheels"
    # The PIC's magnetorquer PD (hal.pic.control.CrossProductPD) and the known disturbance
    # torque fed forward through module 2: the residual dipole the EKF estimates beyond the
    # calibrated one, and gravity gradient, as the equivalent attitude error δq += τ/k_p.
    magnetorquer_natural_frequency_rad_s: float = pointing.MAGNETORQUER_NATURAL_FREQUENCY_RAD_S
    magnetorquer_camera_natural_frequency_rad_s: float = (  # the same law's, stiffer, in CAM
        pointing.MAGNETORQUER_CAMERA_NATURAL_FREQUENCY_RAD_S
    )
    magnetorquer_damping: float = pointing.MAGNETORQUER_DAMPING  # its damping ratio
    disturbance_feed_forward: bool = True  # the known disturbance fed forward (above)
    # Euler's gyroscopic torque −ω × Jω (eq. 11.2) at the estimated rate, added to that known
    # disturbance (so only with disturbance_feed_forward): a body turning about an axis that
    # is not principal cones, and the PD does not know it (off by default:
    # docs/honest_truth.md, "What the Sun's return finds")
    gyroscopic_feed_forward: bool = False
    wheel_natural_frequency_rad_s: float = pointing.WHEEL_NATURAL_FREQUENCY_RAD_S  # wheel PD
    wheel_damping: float = pointing.WHEEL_DAMPING  # its damping ratio
    max_wheel_torque_nm: float = pointing.WHEEL_MAX_TORQUE_NM  # the motors' limit
    # How much the rotation about the pointed axis counts against the pointing when the
    # magnetorquer laws choose a torque the coils can make (1: plain cross-product), PS's
    magnetorquer_roll_weight: float = pointing.MAGNETORQUER_ROLL_WEIGHT
    magnetorquer_camera_roll_weight: float = pointing.MAGNETORQUER_CAMERA_ROLL_WEIGHT  # CAM's
    # PS: while the measured field is within this angle of the plane across the Sun corner,
    # where the torque so chosen would speed up the roll about the corner, the roll gets none
    # and the pointing what the field leaves across the corner (0: never, the default; 5
    # with the slew and ground's measurements: docs/honest_truth.md, "A roll the priority
    # pumps")
    magnetorquer_passive_roll_field_deg: float = pointing.MAGNETORQUER_PASSIVE_ROLL_FIELD_DEG
    # PS's slew (flightsw.guidance): far from the Sun, the smallest turn onto it with the
    # roll left free, flown as the magnetorquer PD of this natural frequency (PS's is soft;
    # twice PS's: a stiffer slew spins up the roll about the Sun line, docs/honest_truth.md)
    magnetorquer_slew_natural_frequency_rad_s: float = 0.007
    # The slew starts with the Sun corner this far from the Sun at the estimate (180: never,
    # the default; 4 where ground measured the inertia and dipole: docs/honest_truth.md)
    slew_above_deg: float = 180.0
    slew_below_deg: float = 1.5  # and ends this near it, where PS holds again

    def __post_init__(self) -> None:
        if self.actuator not in ("magnetorquers", "wheels"):
            raise ConfigError(
                f"control.actuator = {self.actuator!r}: expected magnetorquers or wheels"
            )
        if not isinstance(self.disturbance_feed_forward, bool):
            raise ConfigError("control.disturbance_feed_forward: expected true or false")
        if not isinstance(self.gyroscopic_feed_forward, bool):
            raise ConfigError("control.gyroscopic_feed_forward: expected true or false")
        for name, low, high in (
            ("magnetorquer_natural_frequency_rad_s", 1e-4, 0.1),
            ("magnetorquer_camera_natural_frequency_rad_s", 1e-4, 0.5),
            ("magnetorquer_damping", 0.1, 5.0),
            ("wheel_natural_frequency_rad_s", 1e-4, 1.0),
            ("wheel_damping", 0.1, 5.0),
            ("max_wheel_torque_nm", 1e-7, 1e-1),
            ("magnetorquer_roll_weight", 1e-3, 1.0),
            ("magnetorquer_camera_roll_weight", 1e-3, 1.0),
            ("magnetorquer_passive_roll_field_deg", 0.0, 90.0),
            ("magnetorquer_slew_natural_frequency_rad_s", 1e-4, 0.1),
            ("slew_above_deg", 0.5, 180.0),
            ("slew_below_deg", 0.1, 180.0),
        ):
            v = getattr(self, name)
            if not is_number_in(v, low, high):
                raise ConfigError(f"control.{name} = {v!r}: expected a number in [{low}, {high}]")
        if self.slew_below_deg >= self.slew_above_deg:
            raise ConfigError(
                f"control.slew_below_deg = {self.slew_below_deg!r}: expected less than "
                f"slew_above_deg ({self.slew_above_deg!r}), where the slew starts"
            )

    def gains(self) -> pointing.PointingGains:
        """The tuning the PIC's pointing laws are given, and the OBC models them with."""
        return pointing.PointingGains(
            self.magnetorquer_natural_frequency_rad_s,
            self.magnetorquer_camera_natural_frequency_rad_s,
            self.magnetorquer_damping,
            self.wheel_natural_frequency_rad_s,
            self.wheel_damping,
            self.max_wheel_torque_nm,
            self.magnetorquer_roll_weight,
            self.magnetorquer_camera_roll_weight,
            self.magnetorquer_passive_roll_field_deg,
        )

    def wheel_gains(self) -> tuple[float, float]:
        """``(k_p, k_d)`` of the wheel law (:func:`hal.icd.pointing.pd_gains`)."""
        return self.gains().wheel()

    def magnetorquer_gains(self, camera: bool = False) -> tuple[float, float]:
        """``(k_p, k_d)`` of the magnetorquer PD law in PS (or CAM), the same rule."""
        return self.gains().magnetorquer(camera)

    @property
    def slew_scale(self) -> float:
        """PS's slew frequency over its own: the PD's ``k_p`` grows as its square and
        ``k_d`` as itself at the same damping (:func:`hal.icd.pointing.pd_gains`)."""
        return (
            self.magnetorquer_slew_natural_frequency_rad_s
            / self.magnetorquer_natural_frequency_rad_s
        )


@dataclass(frozen=True)
class ModeConfig:
    """The mode state machine (fig. 2.3)."""

    detumbled_rate_deg_s: float = 0.5  # F: DT -> PS below this body rate ...
    detumbled_hold_s: float = 300.0  # ... held this long
    detumble_timeout_s: float = 3 * 5900.0  # D: DT -> FS after three orbits
    pic_fail_ticks: int = 5  # consecutive failed ticks before the PIC is reset (-> OFF)

    def __post_init__(self) -> None:
        for name, low, high in (
            ("detumbled_rate_deg_s", 0.01, 10.0),
            ("detumbled_hold_s", 1.0, 86400.0),
            ("detumble_timeout_s", 60.0, 10 * 86400.0),
        ):
            v = getattr(self, name)
            if not is_number_in(v, low, high):
                raise ConfigError(f"modes.{name} = {v!r}: expected a number in [{low}, {high}]")
        if not is_integer_in(self.pic_fail_ticks, 1, 1000):
            raise ConfigError(f"modes.pic_fail_ticks = {self.pic_fail_ticks!r}: expected 1-1000")


@dataclass(frozen=True)
class HousekeepingConfig:
    retention_days: float = 14.0  # stored housekeeping older than this is deleted
    commit_every: int = 1  # records per transaction (1: every tick is durable at once)

    def __post_init__(self) -> None:
        if not is_number_in(self.retention_days, 0.01, 3650):
            raise ConfigError(
                f"housekeeping.retention_days = {self.retention_days!r}: expected 0.01-3650"
            )
        if not is_integer_in(self.commit_every, 1, 3600):
            raise ConfigError(f"housekeeping.commit_every = {self.commit_every!r}: expected 1-3600")


@dataclass(frozen=True)
class AdcsConfig:
    ads: ProcessingConfig = field(default_factory=ProcessingConfig)
    tle: tuple[str, str] = DEFAULT_TLE  # S2.1
    modes: ModeConfig = field(default_factory=ModeConfig)
    housekeeping: HousekeepingConfig = field(default_factory=HousekeepingConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    # An uploaded TLE older than this (against the on-board clock) is refused: SGP4's
    # error grows by kilometres a day, and an epoch years old is a wrong file.
    max_tle_age_days: float = 60.0

    def __post_init__(self) -> None:
        if not is_number_in(self.max_tle_age_days, 1.0, 3650.0):
            raise ConfigError(
                f"orbit.max_tle_age_days = {self.max_tle_age_days!r}: expected 1-3650"
            )
        if not (
            isinstance(self.tle, tuple | list)
            and len(self.tle) == 2
            and all(isinstance(line, str) for line in self.tle)
        ):
            raise ConfigError(f"orbit.tle: expected two lines of text, got {self.tle!r}")
        try:
            validate_tle(*self.tle)
        except TleError as exc:
            raise ConfigError(f"orbit.tle: {exc}") from None
        object.__setattr__(self, "tle", tuple(self.tle))


# --- TOML <-> typed ----------------------------------------------------------------------

_SECTIONS = {
    "ads": ProcessingConfig,
    "modes": ModeConfig,
    "housekeeping": HousekeepingConfig,
    "control": ControlConfig,
}


def to_dict(config: AdcsConfig) -> dict[str, Any]:
    ads = {}
    for f in dataclasses.fields(ProcessingConfig):
        v = getattr(config.ads, f.name)
        if f.name == "blacklist":
            v = {k: sorted(getattr(v, k)) for k in ("sun", "panel", "mag", "coil")}
        elif isinstance(v, tuple):
            v = list(v)
        elif isinstance(v, AlbedoCorrection | Operation):
            v = v.value
        if v is None:
            continue  # TOML has no null: absent means "derive it"
        ads[f.name] = v
    return {
        "ads": ads,
        "orbit": {"tle": list(config.tle), "max_tle_age_days": config.max_tle_age_days},
        "modes": dataclasses.asdict(config.modes),
        "housekeeping": dataclasses.asdict(config.housekeeping),
        "control": dataclasses.asdict(config.control),
    }


def from_dict(data: dict[str, Any]) -> AdcsConfig:
    """Build and validate; unknown sections or keys are errors (a typo must not pass)."""
    if not isinstance(data, dict):
        raise ConfigError("configuration: expected a table")
    unknown = set(data) - {*_SECTIONS, "orbit"}
    if unknown:
        raise ConfigError(f"unknown section(s): {', '.join(sorted(unknown))}")
    kwargs: dict[str, Any] = {}
    for section, kind in _SECTIONS.items():
        table = data.get(section, {})
        if not isinstance(table, dict):
            raise ConfigError(f"{section}: expected a table")
        names = {f.name for f in dataclasses.fields(kind)}
        bad = set(table) - names
        if bad:
            raise ConfigError(f"{section}: unknown key(s) {', '.join(sorted(bad))}")
        values = dict(table)
        try:
            if section == "ads" and "blacklist" in values:
                values["blacklist"] = _blacklist(values["blacklist"])
            kwargs[section] = kind(**values)
        except ConfigError as exc:
            message = str(exc)
            raise ConfigError(
                message if message.startswith(section) else f"{section}.{message}"
            ) from None
        except TypeError as exc:
            raise ConfigError(f"{section}: {exc}") from None
    orbit = data.get("orbit", {})
    if orbit:
        if not isinstance(orbit, dict) or set(orbit) - {"tle", "max_tle_age_days"}:
            raise ConfigError("orbit: expected only the keys tle and max_tle_age_days")
        tle = orbit.get("tle", DEFAULT_TLE)
        if not isinstance(tle, list | tuple):
            raise ConfigError(f"orbit.tle: expected a list of two lines, got {tle!r}")
        kwargs["tle"] = tuple(tle)
        if "max_tle_age_days" in orbit:
            kwargs["max_tle_age_days"] = orbit["max_tle_age_days"]
    return AdcsConfig(**kwargs)


def _blacklist(table: Any) -> Blacklist:
    if not isinstance(table, dict) or set(table) - {"sun", "panel", "mag", "coil"}:
        raise ConfigError("blacklist: expected a table of sun, panel, mag, coil lists")
    try:
        return Blacklist(**{k: frozenset(v) for k, v in table.items()})
    except TypeError:
        raise ConfigError("blacklist: expected lists of sensor indices") from None


def dumps(config: AdcsConfig) -> str:
    return tomli_w.dumps(to_dict(config))


DEFAULT_FILE_HEADER = (
    "# ADCS flight software: default configuration (generated from flightsw.config).\n"
    "# Copy to /etc/adcs/adcs.toml on the SBC; uploads from ground are persisted there.\n\n"
)


def default_file_text() -> str:
    """``config/default.toml``: the code's defaults with a header."""
    return DEFAULT_FILE_HEADER + dumps(AdcsConfig())


def loads(text: str) -> AdcsConfig:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"not valid TOML: {exc}") from None
    return from_dict(data)


def with_value(config: AdcsConfig, key: str, value_text: str) -> AdcsConfig:
    """An upload of one setting: ``key`` is ``section.name`` (``orbit.tle`` takes two lines
    separated by a newline), ``value_text`` a TOML value (``[1, 1.02, 1, 1, 1, 1]``, ``true``,
    ``"model"``). Returns the validated new configuration or raises :class:`ConfigError`."""
    section, _, name = key.partition(".")
    if not name:
        raise ConfigError(f"{key!r}: expected section.key, e.g. ads.igrf_degree")
    if nesting_depth(value_text) > MAX_VALUE_NESTING:
        raise ConfigError(f"{key}: value nested deeper than {MAX_VALUE_NESTING} levels")
    try:
        value = tomllib.loads(f"v = {value_text}")["v"]
    except tomllib.TOMLDecodeError:
        value = value_text  # a bare word: take it as a string
    data = to_dict(config)
    if section not in data:
        raise ConfigError(f"{key!r}: unknown section {section!r}")
    if name.startswith("blacklist."):
        kind = name.split(".", 1)[1]
        data[section].setdefault("blacklist", {})
        if kind not in ("sun", "panel", "mag", "coil"):
            raise ConfigError(f"{key!r}: blacklist kinds are sun, panel, mag, coil")
        data[section]["blacklist"][kind] = value
    elif value == "none" and _defaults_to_none(section, name):
        data[section].pop(name, None)  # back to its default: derived, or not used
    else:
        data[section][name] = value
    return from_dict(data)


def _defaults_to_none(section: str, name: str) -> bool:
    kind = _SECTIONS.get(section)
    fields = {f.name: f for f in dataclasses.fields(kind)} if kind else {}
    return name in fields and fields[name].default is None


MAX_VALUE_NESTING = 4  # no setting is deeper than a list (a TLE, a calibration)


def get_value(config: AdcsConfig, key: str | None = None) -> Any:
    data = to_dict(config)
    if not key:
        return data
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            raise ConfigError(f"{key!r}: no such setting")
        node = node[part]
    return node


class ConfigFile:
    """A configuration file written atomically (temporary file, fsync, rename, fsync)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def load(self) -> AdcsConfig:
        """The stored configuration; the defaults if there is none yet."""
        if not self.path.exists():
            return AdcsConfig()
        return loads(self.path.read_text())

    def save(self, config: AdcsConfig) -> None:
        """Persist ``config`` (raises ``OSError`` when the file system refuses)."""
        atomic_write_text(self.path, dumps(config))
