"""Typed configuration of the ADS (ADS report §3.6, requirements S2.1–S2.8).

Values are validated when the object is made, with messages that name the field; code
takes these objects, never raw dicts. Loading them from TOML and uploading them from
ground is the ADCS thread's business.
"""

from __future__ import annotations

import enum
import math
import numbers
from collections.abc import Sequence
from dataclasses import dataclass, field


class ConfigError(ValueError):
    """A configuration value out of its type or range; the message names the field."""


class AlbedoCorrection(enum.StrEnum):
    OFF = "off"
    REPORT = "report"  # §8.2.2: 30 % of the nadir vector added to the modelled sun vector
    MODEL = "model"  # predict the albedo on each face and remove it from the currents


class Operation(enum.StrEnum):
    """§3.5: which attitude-determination path runs."""

    PRIMARY = "primary"  # deterministic initialises and re-initialises the EKF
    SECONDARY = "secondary"  # deterministic only
    TERTIARY = "tertiary"  # EKF only, from a default attitude


def is_integer_in(value: object, low: int, high: int) -> bool:
    """``value`` is an integer (not a bool, not a float like ``5.0``) in ``[low, high]``."""
    return type(value) is int and low <= value <= high


def is_number_in(value: object, low: float, high: float) -> bool:
    """``value`` is a finite int or float (not a bool) in ``[low, high]``."""
    return (
        not isinstance(value, bool)
        and isinstance(value, int | float)
        and math.isfinite(value)
        and low <= value <= high
    )


def _floats(
    name: str, values: Sequence[float], count: int, low: float, high: float
) -> tuple[float, ...]:
    try:
        if any(isinstance(v, bool) or not isinstance(v, numbers.Real) for v in values):
            raise TypeError
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError, OverflowError):
        raise ConfigError(f"{name}: expected {count} numbers, got {values!r}") from None
    if len(out) != count:
        raise ConfigError(f"{name}: expected {count} numbers, got {len(out)}")
    for i, v in enumerate(out):
        if not math.isfinite(v) or not low <= v <= high:
            raise ConfigError(f"{name}[{i}] = {v}: expected a value in [{low}, {high}]")
    return out


def _inertia(name: str, values: Sequence[float]) -> tuple[float, ...]:
    """Six elements of a rigid body's inertia (kg·m², a CubeSat's: moments up to 10)."""
    import numpy as np

    from flightsw.ads.dynamics import inertia_tensor, is_rigid

    out = _floats(name, values, 6, -10.0, 10.0)
    j = inertia_tensor(out)
    if not is_rigid(j):
        moments = np.linalg.eigvalsh(j)
        raise ConfigError(
            f"{name} = {values!r}: not a rigid body's inertia (principal moments "
            f"{', '.join(f'{m:.6g}' for m in moments)})"
        )
    return out


def _indices(name: str, values, upper: int) -> frozenset[int]:
    out = set()
    for v in values:
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v < upper:
            raise ConfigError(f"{name}: {v!r} is not a sensor index 0-{upper - 1}")
        out.add(v)
    return frozenset(out)


# How many sensors of each kind the satellite has (housekeeping numbers them from 1).
SENSOR_COUNTS = {"sun": 6, "panel": 5, "mag": 3, "coil": 3}


@dataclass(frozen=True)
class Blacklist:
    """S2.2: sensors left out of attitude determination (0-based indices)."""

    sun: frozenset[int] = frozenset()  # sun sensors 0-5
    panel: frozenset[int] = frozenset()  # solar panels 0-4
    mag: frozenset[int] = frozenset()  # magnetometer axes 0-2 (A, B, C)
    coil: frozenset[int] = frozenset()  # coil current measurements 0-2

    def __post_init__(self) -> None:
        for kind, count in SENSOR_COUNTS.items():
            object.__setattr__(
                self, kind, _indices(f"blacklist.{kind}", getattr(self, kind), count)
            )


@dataclass(frozen=True)
class ProcessingConfig:
    """Everything measurement processing and the on-board models need (S2.2–S2.8)."""

    sun_calibration: tuple[float, ...] = (1.0,) * 6  # S2.4: each sun sensor's gain factor
    panel_calibration: tuple[float, ...] = (1.0,) * 5  # S2.5: each solar panel's factor
    mag_scale: tuple[float, ...] = (1.0, 1.0, 1.0)  # S2.6: magnetometer scale per axis
    mag_offset_t: tuple[float, ...] = (0.0, 0.0, 0.0)  # S2.6, hard-iron field, tesla
    # On top of ground's: the bias, scales and non-orthogonality estimated on board from
    # the field strength alone (flightsw.ads.magcal, TWOSTEP), once an orbit of samples is in.
    mag_calibration: bool = True
    # On top of sun_calibration: each sun sensor's gain learnt on board while the filter
    # has converged in sunlight (flightsw.ads.models.albedo.SunSensorGains).
    sun_gain_calibration: bool = True
    blacklist: Blacklist = field(default_factory=Blacklist)  # S2.2: sensors left out
    set_reset: bool = True  # S2.3: the magnetometer's set/reset offset removal
    albedo_correction: AlbedoCorrection = AlbedoCorrection.MODEL  # S2.7: how albedo is removed
    # The report correction only where the sensors show albedo (§8.2.2's advice); the
    # model correction predicts each face's albedo, zero where none is seen, and always runs.
    albedo_auto_off: bool = True
    # With the model correction, an axis's sun component is read from the face of its
    # opposite pair the Sun is on: the other one reads only the albedo the model left, and
    # S3.6's difference I₁ − I₂ would add that to the component (TS5.3c against CERES
    # with a day's clouds, seeds 27 and 3: sunlit RMS 2.50° and 2.45° with the
    # difference, 1.52° and 1.94° from the lit face); false: S3.6's difference.
    sun_lit_faces_only: bool = True
    albedo_fraction: float = 0.30  # the report correction's nadir weight (§8.2.2)
    albedo_reflectivity: float = 0.30  # the model correction's Earth reflectivity (no map)
    # The model over the on-board 5° reflectivity map (CERES annual mean) instead of a
    # uniform Earth of albedo_reflectivity (flightsw.ads.models.albedo.REFLECTIVITY_MAP).
    albedo_map: bool = True
    # The sun sensors' angular response as measured on ground: the angle of incidence
    # reads as θ + a·sin 2θ (the report's cosine error, RMS 1.84° = a/√2 over 0-90°),
    # inverted before the sun vector is formed when all six faces are read; 0: taken as an
    # ideal cosine. Measured (docs/sun_sensor_response.md): the sun direction from 1.14° to
    # 0.32° RMS without albedo, the camera pass with wheels from 1.23-1.35° to 0.49-0.61°;
    # with a face missing (its component rebuilt from the magnitude) it did harm, so a set
    # with a face missing is taken as it is.
    sun_cosine_error_deg: float = 2.6
    # The model's albedo scaled by what the faces turned from the Sun read against it,
    # low-passed over this time (flightsw.ads.models.albedo.AlbedoScale), learnt only while
    # the filter has converged; 0: the model's reflectivity as it is. In TS5.3 (truth 0.35,
    # model 0.30) it keeps the sunlit error below 5° where the Sun and the field come within
    # 20° of antiparallel, which takes the EKF's convergence from ~1000 s to ~200 s
    # (docs/sun_sensor_response.md).
    albedo_scale_time_s: float = 600.0
    # How well the model knows the albedo it removes, 1σ relative: a monthly or annual map
    # against a day's clouds (±0.12 reflectivity over a mean of 0.3). The sun vector's
    # weight in the EKF falls with the albedo's share of it (flightsw.ads.pipeline).
    albedo_uncertainty: float = 0.4
    sunlight_threshold_a: float = 0.15e-3  # S2.8: summed sun-sensor current below: eclipse
    lit_threshold_a: float = 0.05e-3  # a face "reads light" above this
    thermistor_offset_c: float = -1.0  # §5.3.4 calibration
    igrf_degree: int = 13  # degree of the on-board IGRF field model
    operation: Operation = Operation.PRIMARY  # the selector's operation (§10.4)
    # Direction errors of the two vector pairs (measurement and model together), which set
    # the deterministic weights and the EKF's R. None: the field's is the magnetometer's
    # 0.2° with the truncation error of the on-board IGRF degree (its own spectrum).
    field_sigma_deg: float | None = None
    # The sun's: the sensors' mounting tolerance (±1° about each axis) turns the vector by
    # 0.73° RMS, and with the response and noise of sensors mounted as designed (0.31° RMS
    # over TS5.3c after the albedo correction) 0.79° (python -m tools.sun_sigma). 0.5, the
    # design's figure alone, weighed the Sun above what a satellite as built reads.
    sun_sigma_deg: float = 0.8
    # The satellite's own magnetic dipole as calibrated on ground (A·m², SCB): the EKF
    # knows its torque in the measured field as it knows the coils' (eq. 11.18).
    residual_dipole_am2: tuple[float, ...] = (0.0, 0.0, 0.0)
    # Torque the EKF's model does not know, 1σ (N·m); it widens the filter's rate process
    # noise by (σ/J)² per second. 3e-8 counts an uncalibrated ~1e-3 A·m² dipole in a 30 µT
    # field, which the dipole states carry already once they learn; in sunlight it also
    # lets the filter follow a sun vector whose errors are correlated over minutes.
    unmodelled_torque_nm: float = 3e-8
    # The same once the filter has settled with the Sun out of view (eclipse) and its dipole
    # and inertia states have learnt, when the rates need carry only what the EKF's states
    # do not: the coils' gain within ±5 % and the measured field's error on a coil dipole
    # of a few 1e-3 A·m², 3e-9 (docs/honest_truth.md, "Narrow in eclipse only"). None (the
    # default): the same as unmodelled_torque_nm. Set to 3e-9, TS5.3c's eclipses drift
    # less (eclipse RMS from the first fix 5.02° → 4.66° at p95 over 30 dispersed runs,
    # none lost), but sun pointing got worse (knowledge p95 6.6° → 9.8°, sunlit pointing
    # p95 12.7° → 14.4°), and steered by the truth, on the same trajectories, the Sun's
    # direction in eclipse is worse on some seeds (its max 12.3° → 18.9° at p95 over 15),
    # so it is left for a team whose own campaigns show it safe.
    eclipse_torque_nm: float | None = None
    # The same once the filter has settled, with the Sun in view or not, without waiting
    # for the dipole and the inertia to learn; the rates' covariance is opened again when
    # an acquisition ends (flightsw.ads.ekf.Mekf.end_acquisition). None (the default): not
    # used; when set, eclipse_torque_nm is not. Steered by the truth, the loose noise is
    # what lets the Sun's direction drift 10-14° in sun-pointing's eclipses (seeds 10, 6:
    # 15.1° and 8.0° with the same noise and no dipole in the truth at all; 4.7° and 4.7°
    # with the dipole and 1e-9 throughout). docs/honest_truth.md, "The rates' noise".
    settled_torque_nm: float | None = None
    # With settled_torque_nm set, the rates narrow only once the filter has been settled
    # this long without a break (s), so that its parameter states learn on the loose rates
    # first. 600 took TS5.3a dispersed from 28 to 30 of 30 runs converged by 900 s, but
    # lost TS5.3c seeds 1 and 4 where 0 lost seed 6 (docs/honest_truth.md, "A wait and a
    # guard"): left at 0.
    settled_torque_after_s: int = 0
    # ... plus, there, the coils' torque's share: their gain as built against the design's,
    # 1σ relative (±5 %, uniform: 2.9 %), times the torque they make that tick; with the
    # dipole estimated, times the torque they make beyond cancelling the calibrated dipole
    # (a gain error on that is a dipole error, which the dipole states carry).
    coil_gain_sigma: float = 0.029
    # The EKF estimates what calibration left of the residual dipole (three more states).
    estimate_residual_dipole: bool = True
    # How far that may be at the start, 1σ per axis (A·m²): an uncalibrated CubeSat's is up
    # to 5e-3 per axis (uniform: σ 2.9e-3).
    residual_dipole_sigma_am2: float = 3e-3
    # How far that dipole may wander in an hour, 1σ per axis (A·m²): the EKF's dipole
    # states walk by it, so their covariance cannot collapse and they keep taking the
    # torques a constant dipole would not explain. None (the default): 6e-7, a dipole held
    # all but constant. 3e-4 with settled_torque_nm 3e-9 kept every TS5.3c dispersed run
    # off the ridge, but its eclipses were worse than the default's on 24 of 26: the walk
    # is a torque the narrow rates no longer carry (docs/honest_truth.md, "A wandering
    # dipole").
    residual_dipole_drift_am2: float | None = None
    # The inertia ground measured (kg·m², SCB axes: Ixx, Iyy, Izz, Ixy, Ixz, Iyz, the
    # tensor's own elements, products with the sign they have in J): the EKF propagates
    # with it and learns its error from it, and the gravity gradient the filter and the
    # feed-forward know is made with it. None (the default): the design's (eq. 6.2, 6.3).
    inertia_kg_m2: tuple[float, ...] | None = None
    # The inertia as built against the believed one, 1σ relative to the mean moment (CAD
    # mass properties: ±10 % per axis and products up to 5 % of the trace; a measurement on
    # ground, a few per cent): the prior of the inertia states.
    inertia_uncertainty: float = 0.10
    # The EKF estimates the inertia's error as six states (flightsw.ads.ekf.EkfConfig).
    estimate_inertia: bool = True
    # The inertia's overall size held at the design's, only its shape learnt: with the
    # coils idle the size cannot be told from the dipole's (the body turns by τ/J, the
    # gravity gradient grows with J too), and narrow rates let the two run off together
    # (TS5.3a dispersed seed 18 with settled_torque_nm: the moments to their +50 % clip,
    # the dipole to 2.1× the truth). Off by default (docs/honest_truth.md, "The rates'
    # noise").
    inertia_scale_held: bool = False
    # The EKF estimates the magnetometer's mounting rotation against the body (three states,
    # learnt in sunlight): what on-board calibration cannot see (flightsw.ads.ekf). Off by
    # default: in the sun-pointing loop they lost the attitude (dispersed seed 11: 126°
    # with them, 12.5° without; docs/honest_truth.md); in TS5.3c's open loop they help
    # the first eclipse.
    estimate_mag_alignment: bool = False
    # How far that rotation may be, 1σ per axis (°): the mounting tolerance.
    mag_alignment_uncertainty_deg: float = 1.0
    # Solar radiation pressure: the satellite is a box of this size (m, SCB axes) whose
    # faces reflect this fraction of the light specularly (the rest absorbed); its torque
    # about the centre of mass ground measured (m from the box's centre, SCB) is known to
    # the EKF's propagation, as the gravity gradient is. A few millimetres off centre are
    # as much torque as the gravity gradient.
    satellite_size_m: tuple[float, ...] = (0.1, 0.1, 0.1)
    surface_specular: float = 0.0  # the faces' specular fraction (the rest absorbed)
    centre_of_mass_m: tuple[float, ...] = (0.0, 0.0, 0.0)  # as ground measured it
    # The EKF estimates what the measurement left of the centre of mass (three more states).
    estimate_centre_of_mass: bool = True
    # Drag on the same box: the air's density at the orbit (kg/m³, set by ground from the
    # solar activity it expects; 0: no drag in the model). The force on the faces facing the
    # flow (C_D 2.2, the air turning with the Earth) enters the torque about the centre of
    # mass and the centre-of-mass states as the solar pressure does, in eclipse too. Off by
    # default until campaigned (docs/honest_truth.md, sun-pointing's loop).
    drag_density_kg_m3: float = 0.0
    # Plausibility checks (flightsw.ads.plausibility): a measurement that fails is kept out
    # of attitude determination for the tick and named in housekeeping.
    plausibility: bool = True
    field_strength_tolerance: float = 0.10  # |B| within this fraction of the model's
    max_body_rate_deg_s: float = 15.0  # the fastest the directions may turn in the body
    sun_magnitude_range: tuple[float, ...] = (0.5, 1.7)  # sun signal / full-sun current
    # The measured Sun-field angle against the models': sun-sensor errors and albedo; the
    # check adds three times the field pair's error (which grows as the IGRF degree falls).
    pair_angle_tolerance_deg: float = 6.0
    # Automatic exclusion: a sensor the checks point at in this many consecutive ticks is
    # blacklisted (persisted, reported). Off: the report's low autonomy leaves it to ground.
    auto_exclude: bool = False
    auto_exclude_after_ticks: int = 10  # ticks a sensor is pointed at before exclusion

    def field_sigma(self) -> float:
        """1σ direction error of the field pair, degrees."""
        if self.field_sigma_deg is not None:
            return self.field_sigma_deg
        from flightsw.ads.models.igrf import truncation_error_deg

        return math.hypot(0.2, truncation_error_deg(self.igrf_degree))

    def __post_init__(self) -> None:
        put = object.__setattr__
        put(self, "sun_calibration", _floats("sun_calibration", self.sun_calibration, 6, 0.2, 5))
        put(
            self,
            "panel_calibration",
            _floats("panel_calibration", self.panel_calibration, 5, 1e-6, 1e6),
        )
        put(self, "mag_scale", _floats("mag_scale", self.mag_scale, 3, 0.2, 5))
        put(self, "mag_offset_t", _floats("mag_offset_t", self.mag_offset_t, 3, -1e-4, 1e-4))
        put(
            self,
            "sun_magnitude_range",
            _floats("sun_magnitude_range", self.sun_magnitude_range, 2, 0.0, 10.0),
        )
        if self.sun_magnitude_range[0] >= self.sun_magnitude_range[1]:
            raise ConfigError(f"sun_magnitude_range = {self.sun_magnitude_range}: low >= high")
        put(
            self,
            "residual_dipole_am2",
            _floats("residual_dipole_am2", self.residual_dipole_am2, 3, -0.1, 0.1),
        )
        put(
            self,
            "satellite_size_m",
            _floats("satellite_size_m", self.satellite_size_m, 3, 0.01, 1.0),
        )
        put(
            self,
            "centre_of_mass_m",
            _floats("centre_of_mass_m", self.centre_of_mass_m, 3, -0.05, 0.05),
        )
        if self.inertia_kg_m2 is not None:
            put(self, "inertia_kg_m2", _inertia("inertia_kg_m2", self.inertia_kg_m2))
        if not isinstance(self.blacklist, Blacklist):
            raise ConfigError("blacklist: expected a Blacklist")
        put(
            self,
            "albedo_correction",
            _enum("albedo_correction", AlbedoCorrection, self.albedo_correction),
        )
        put(self, "operation", _enum("operation", Operation, self.operation))
        for name, low, high in (
            ("albedo_fraction", 0.0, 1.0),
            ("albedo_reflectivity", 0.0, 1.0),
            ("sun_cosine_error_deg", -10.0, 10.0),
            ("albedo_scale_time_s", 0.0, 86400.0),
            ("albedo_uncertainty", 0.0, 10.0),
            ("sunlight_threshold_a", 0.0, 10e-3),
            ("lit_threshold_a", 0.0, 1.7e-3),
            ("thermistor_offset_c", -10.0, 10.0),
            ("unmodelled_torque_nm", 0.0, 1e-5),
            ("coil_gain_sigma", 0.0, 0.5),
            ("residual_dipole_sigma_am2", 1e-6, 0.1),
            ("inertia_uncertainty", 0.0, 0.5),
            ("mag_alignment_uncertainty_deg", 0.01, 5.0),
            ("surface_specular", 0.0, 1.0),
            ("drag_density_kg_m3", 0.0, 1e-9),
            ("field_strength_tolerance", 0.01, 10.0),
            ("max_body_rate_deg_s", 0.1, 360.0),
            ("pair_angle_tolerance_deg", 0.1, 180.0),
        ):
            value = getattr(self, name)
            if not is_number_in(value, low, high):
                raise ConfigError(f"{name} = {value!r}: expected a number in [{low}, {high}]")
        for name, low, high in (
            ("eclipse_torque_nm", 0.0, 1e-5),
            ("settled_torque_nm", 0.0, 1e-5),
            ("residual_dipole_drift_am2", 0.0, 0.1),
        ):
            value = getattr(self, name)
            if value is not None and not is_number_in(value, low, high):
                raise ConfigError(
                    f"{name} = {value!r}: expected a number in [{low}, {high}] or none"
                )
        if self.eclipse_torque_nm is not None and self.settled_torque_nm is not None:
            raise ConfigError(
                "eclipse_torque_nm and settled_torque_nm: set one (settled_torque_nm narrows "
                "the rates in eclipse too)"
            )
        if self.field_sigma_deg is not None and not is_number_in(self.field_sigma_deg, 0.01, 30):
            raise ConfigError(f"field_sigma_deg = {self.field_sigma_deg!r}: expected 0.01-30")
        if not is_number_in(self.sun_sigma_deg, 0.01, 30):
            raise ConfigError(f"sun_sigma_deg = {self.sun_sigma_deg!r}: expected 0.01-30")
        if not is_integer_in(self.settled_torque_after_s, 0, 86400):
            raise ConfigError(
                f"settled_torque_after_s = {self.settled_torque_after_s!r}: expected an "
                "integer in [0, 86400]"
            )
        if not is_integer_in(self.auto_exclude_after_ticks, 1, 3600):
            raise ConfigError(
                f"auto_exclude_after_ticks = {self.auto_exclude_after_ticks!r}: expected 1-3600"
            )
        for name in (
            "set_reset",
            "albedo_auto_off",
            "sun_lit_faces_only",
            "albedo_map",
            "mag_calibration",
            "sun_gain_calibration",
            "estimate_residual_dipole",
            "estimate_centre_of_mass",
            "estimate_inertia",
            "inertia_scale_held",
            "estimate_mag_alignment",
            "plausibility",
            "auto_exclude",
        ):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name}: expected true or false")
        if not is_integer_in(self.igrf_degree, 1, 13):
            raise ConfigError(f"igrf_degree = {self.igrf_degree!r}: expected an integer 1-13")


def _enum(name: str, kind: type[enum.StrEnum], value) -> enum.StrEnum:
    try:
        return kind(value)
    except ValueError:
        choices = ", ".join(m.value for m in kind)
        raise ConfigError(f"{name} = {value!r}: expected one of {choices}") from None
