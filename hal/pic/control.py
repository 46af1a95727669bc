"""Control laws the PIC runs once a second, one per mode.

The interface every law implements: :class:`ControlLaw` takes :class:`ControlInputs` (the
field the firmware just measured, the previous one, the latest reference from the OBC with
its age, and the wheel momentum when the board has wheels) and returns an
:class:`Actuation`: the wanted magnetic dipole in SCB (A·m²) and, on a board with reaction
wheels, the wanted wheel motor torque. The firmware saturates the dipole and turns it into
PWM duty. INIT and FS keep the coils off; DT runs :class:`BDot`; PS and CAM run the
pointing law the emulator is configured with.

The reference of module 2 is the attitude error ``δq`` (body relative to the reference,
scalar last, ``δq₄ ≥ 0``) and the body rate relative to the reference ``δω`` (DESIGN §3).
For small errors the vector part is half the rotation angle: ``δq₁₋₃ ≈ θ/2``.

Magnetorquers can only make torque perpendicular to the field. The pointing laws ask for a
torque ``τ`` and use the cross-product law ``m = B × τ / |B|²``, whose torque
``m × B = τ − (τ·b̂) b̂`` is the wanted torque less its part along the field. Only the
pointed axis is judged in PS and CAM (the corner on the Sun, the camera on the target); the
rotation about it is held by the second constraint with a lower priority, so the laws first
choose, among the torques across the field, the one that keeps the pointing torque
(:func:`prioritised_torque`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from hal.icd import board as hw
from hal.icd import pointing
from hal.icd import protocol as p
from hal.icd.protocol import Reference

REFERENCE_MAX_AGE_S = 5.0  # an older reference is not flown: the OBC has stopped steering


@dataclass(frozen=True)
class ControlInputs:
    b_body_t: np.ndarray | None  # field measured this second, SCB, T (None if unusable)
    b_previous_t: np.ndarray | None  # the same one second earlier
    dt_s: float
    reference: Reference | None  # error quaternion and rate from the OBC (module 2)
    reference_age_s: float = 0.0  # seconds since the OBC last wrote module 2
    wheel_momentum_nms: np.ndarray | None = None  # tachometers, SCB (boards with wheels)
    mode: p.Mode | None = None  # the mode the law flies (PS and CAM point different axes)


# The body axis each pointing mode flies onto its target (ADS report §3.2).
POINTED_AXIS: dict[p.Mode, np.ndarray] = {
    p.Mode.PS: pointing.SUN_CORNER_BODY,
    p.Mode.CAM: pointing.CAMERA_AXIS_BODY,
}


@dataclass(frozen=True)
class Actuation:
    dipole_am2: np.ndarray
    wheel_torque_nm: np.ndarray | None = None  # motor torque on the wheels (ḣ = this)


class ControlLaw(Protocol):
    def actuate(self, inputs: ControlInputs) -> Actuation:
        """What the actuators should do this second."""
        ...


class MagnetorquerLaw:
    """A law that uses the coils only: subclasses give :meth:`dipole`."""

    def dipole(self, inputs: ControlInputs) -> np.ndarray:
        raise NotImplementedError

    def actuate(self, inputs: ControlInputs) -> Actuation:
        return Actuation(self.dipole(inputs))


def saturate_vector(v: np.ndarray, limit: float) -> np.ndarray:
    """Scale ``v`` so that no component exceeds ``limit``, keeping its direction."""
    peak = float(np.max(np.abs(v)))
    return v if peak <= limit else v * (limit / peak)


def cross_product_dipole(torque: np.ndarray, b_body_t: np.ndarray, limit: float) -> np.ndarray:
    """``m = B × τ / |B|²``, saturated along its direction."""
    b0, b1, b2 = (float(x) for x in b_body_t)
    t0, t1, t2 = (float(x) for x in torque)
    b_cross_t = np.array([b1 * t2 - b2 * t1, b2 * t0 - b0 * t2, b0 * t1 - b1 * t0])
    return saturate_vector(b_cross_t / (b0 * b0 + b1 * b1 + b2 * b2), limit)


def prioritised_torque(
    torque: np.ndarray, b_body_t: np.ndarray, axis: np.ndarray | None, weight: float
) -> np.ndarray:
    """The torque across the field nearest to ``torque`` when its part about the unit
    ``axis`` counts ``weight`` (0 < weight ≤ 1) and the rest counts 1.

    Minimises ``(τ − τ_w)ᵀ W (τ − τ_w)`` with ``W = I − (1 − w) â âᵀ`` subject to
    ``τ · b̂ = 0``: ``τ = τ_w − (b̂·τ_w)/(b̂·u) u`` with ``u = W⁻¹ b̂ =
    b̂ + (1/w − 1)(â·b̂) â``. With ``w = 1`` (or no axis) this is ``τ_w − (τ_w·b̂) b̂``,
    the cross-product law's torque. With ``w < 1`` the part along the field that the coils
    cannot make is given up mostly about ``axis``: the pointing gets its torque whenever
    the field is not across the axis, where plain cross-product loses it wherever the
    torque wanted has a part along the field. The rotation about the axis takes the
    difference, at most ``|τ_w·b̂| / (2√(w(1 − w)))``, and is brought back when the geometry
    allows.
    """
    b_hat = b_body_t / float(np.sqrt(b_body_t @ b_body_t))
    u = b_hat
    if axis is not None and weight < 1.0:
        u = b_hat + (1.0 / weight - 1.0) * float(axis @ b_hat) * axis
    return torque - float(b_hat @ torque) / float(b_hat @ u) * u


def passive_roll_torque(
    made: np.ndarray,
    wanted: np.ndarray,
    b_body_t: np.ndarray,
    axis: np.ndarray,
    roll_rate: float,
    band_sine: float | None = None,
) -> np.ndarray:
    """``made`` unless its torque about the unit ``axis`` would speed up the rotation
    about it (``(made·â) · roll_rate > 0``) with the field within the band, ``|b̂·â| <
    band_sine`` (None: wherever it is); then the torque across both the field and the
    axis nearest to ``wanted``.

    The priority gives the part along the field that the coils cannot make to the roll
    (:func:`prioritised_torque`), up to 3.6 times that part at PS's weight, whichever way
    the roll turns: in a slew, as the field passes near the plane across the axis, that
    torque can keep pumping a roll the PD asks to brake (docs/honest_truth.md, "A roll the
    priority pumps"). Where it would, this gives the roll no torque at all, and the
    pointing the part of its own across the field's trace in the plane across the axis,
    ``τ⊥ − (τ⊥·n̂) n̂`` with ``τ⊥ = τ_w − (τ_w·â) â`` and ``n̂`` the unit part of ``b̂``
    across ``â``; where the field is along the axis, all of ``τ⊥``. The pointing gets what
    it wanted, less at most the part along ``n̂``.

    PS applies it only while the field is within ``magnetorquer_passive_roll_field_deg``
    of the plane across the axis, where the priority's kicks to the roll are largest and
    the field passes in a minute or two: there the roll is only ever braked. Applied
    everywhere, a slew can stall, its pointing short of ``n̂`` tick after tick while the
    roll, given nothing, keeps the sense that the priority would speed up (the recipe's
    seed 1 lost the Sun, 100° sunlit p95). Measured over the recipe's 60 dispersed runs
    at 5°: sunlit p95 5.14° (55 of 60 under 5°, worst 5.83°) against 5.21° (53, worst
    18.25°) without; at 10°, 6.03° over 30.
    """
    if float(made @ axis) * roll_rate <= 0.0:
        return made
    b_size = float(np.sqrt(b_body_t @ b_body_t))
    along = float(b_body_t @ axis)
    if band_sine is not None and abs(along) >= band_sine * b_size:
        return made
    pointing_part = wanted - float(wanted @ axis) * axis
    b_across = b_body_t - along * axis
    size = float(np.sqrt(b_across @ b_across))
    if size <= 1e-9 * b_size:
        return pointing_part
    n = b_across / size
    return pointing_part - float(pointing_part @ n) * n


def _reference_arrays(inputs: ControlInputs) -> tuple[np.ndarray, np.ndarray] | None:
    """``(δq vector part, δω)`` if the reference is fresh enough to fly."""
    ref = inputs.reference
    if ref is None or inputs.reference_age_s > REFERENCE_MAX_AGE_S:
        return None
    dq = np.asarray(ref.q, dtype=float)
    if dq[3] < 0:  # the shortest way round
        dq = -dq
    return dq[:3], np.asarray(ref.w, dtype=float)


class CoilsOff(MagnetorquerLaw):
    """INIT and FS: no actuation."""

    def dipole(self, inputs: ControlInputs) -> np.ndarray:
        return np.zeros(3)


def bdot_gain(
    orbit_rate_rad_s: float = pointing.ORBIT_RATE_RAD_S,
    inclination_rad: float = math.radians(98.2),
    inertia_min_kg_m2: float = min(pointing.PRINCIPAL_INERTIA_KG_M2),
) -> float:
    """The B-dot gain rule used here: ``k = 2 ω₀ (1 + sin ξ) J_min`` (N·m·s).

    Avanzini & Giulietti, "Magnetic detumbling of a rigid spacecraft", JGCD 35(4), 2012,
    eq. 30: the gain that makes the slowest closed-loop decay of ``m = −(k/|B|²) Ḃ`` as fast
    as the field's rotation along the orbit allows; ξ is the inclination of the
    geomagnetic equator seen from the orbit (≈ the orbit inclination for a polar orbit).
    Larger gains only saturate the coils sooner; smaller ones detumble slower.
    """
    return 2.0 * orbit_rate_rad_s * (1.0 + math.sin(inclination_rad)) * inertia_min_kg_m2


@dataclass
class BDot(MagnetorquerLaw):
    """B-dot detumbling, ``m = −(k/|B|²)·Ḃ − m_r`` with Ḃ from the last two samples (SCB).

    ``gain`` is ``k`` of :func:`bdot_gain` (N·m·s); the dipole saturates at ``max_dipole``
    along its direction (a saturated B-dot keeps the sign of every axis, so it still
    takes energy out). ``residual_dipole_am2`` (``m_r``): the satellite's own dipole as
    measured on ground, cancelled as the pointing laws cancel it. Uncancelled, a few mA·m²
    make the satellite a compass needle that the field's turning keeps swinging at
    0.5-0.8 °/s, which the gain above (≈3 mA·m² at that rate) does not damp.
    """

    gain: float = field(default_factory=bdot_gain)
    max_dipole: float = hw.COIL_MAX_MEAN_DIPOLE_AM2
    residual_dipole_am2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def dipole(self, inputs: ControlInputs) -> np.ndarray:
        if inputs.b_body_t is None or inputs.b_previous_t is None or inputs.dt_s <= 0:
            return np.zeros(3)
        b = inputs.b_body_t
        b_dot = (b - inputs.b_previous_t) / inputs.dt_s
        m = -self.gain * b_dot / float(b @ b) - np.asarray(self.residual_dipole_am2)
        return saturate_vector(m, self.max_dipole)


@dataclass
class ConstantDipole(MagnetorquerLaw):
    """A fixed dipole: for bench tests of the coil chain."""

    m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def dipole(self, inputs: ControlInputs) -> np.ndarray:
        return np.asarray(self.m, dtype=float)


@dataclass
class CrossProductPD(MagnetorquerLaw):
    """PS/CAM with magnetorquers only: PD torque ``τ = −k_p δq₁₋₃ − k_d δω``, made across
    the field by :func:`prioritised_torque` and the cross-product law.

    Gains: a magnetorquer can only act across the field, so the loop is stable only when
    it is slow against the field's turning along the orbit (Lovera & Astolfi, "Spacecraft
    attitude control using magnetic actuators", Automatica 40, 2004: gains ``ε² k_p``,
    ``ε k_d`` with ε small). Faster loops let the body fall into turning about the field
    line, which no coil can stop. PS's default ``ω_n`` = 0.0035 rad/s is about three times
    the orbit rate; it is stable only with the priority below (plain cross-product loses
    the Sun at 0.003 rad/s, 77° RMS, and is stable up to about 0.002 rad/s). Far from
    the Sun the OBC flies a stiffer slew through this same law, by the error it writes
    (``flightsw.guidance.as_slew``); the law does not know.

    ``tuning.magnetorquer_camera_natural_frequency_rad_s``: CAM's loop. A photo pass lasts
    minutes, and the OBC's camera reference leaves the roll about the camera axis free
    (:func:`flightsw.reference.camera_reference`), so the coils only point. Measured with
    ``adcs sim camera`` on seeds 0–2, photo-window RMS: 2.0° at 0.05 rad/s, 0.3–0.44° at
    0.15 rad/s (the default), 0.2° at 0.4 rad/s (seed 0).

    ``tuning.roll_weight``: how much the rotation about the pointed axis counts against the
    pointing when the torque is chosen across the field (1: the plain cross-product law).
    Measured with ``adcs sim sun-pointing`` on seeds 0–2 of the design's satellite, sunlit
    pointing RMS: 7.3–7.5° with weight 1 at ``ω_n`` = 0.002 rad/s, and 2.5–2.9° with 0.05 at
    0.003 rad/s. With 0.05 the rotation about the Sun line is 16° RMS, at most 40°; the
    power does not depend on it. On satellites as built (``--truth dispersed``) the same
    loop is too soft: an eclipse leaves the estimate 5–10° off, the Sun's return corrects
    it, and the loop takes most of the sunlit arc to follow. PS's defaults, 0.02 at
    0.0035 rad/s, were chosen on ten such seeds, seven of them from the tail (sunlit
    pointing p95 per run: median 12.5° → 4.5°, worst 18.4° → 13.4°; 0.01 at 0.004 rad/s
    flew as well, 0.05 at 0.005 rad/s lost the roll and the Sun; docs/honest_truth.md).
    CAM keeps 0.05.

    ``residual_dipole_am2``: the satellite's own dipole as measured on ground, subtracted
    from every command (at this stiffness an uncompensated 1e-3 A·m² pulls the attitude
    tens of degrees off).
    """

    tuning: pointing.PointingGains = pointing.PointingGains()
    max_dipole: float = hw.COIL_MAX_MEAN_DIPOLE_AM2
    residual_dipole_am2: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def gains(self, mode: p.Mode | None = None) -> tuple[float, float]:
        """``(k_p, k_d)`` in ``mode``: CAM's stiffer loop, PS's otherwise."""
        return self.tuning.magnetorquer(camera=mode is p.Mode.CAM)

    def torque(self, dq: np.ndarray, dw: np.ndarray, mode: p.Mode | None = None) -> np.ndarray:
        return pointing.pd_torque(dq, dw, self.gains(mode))

    def across_field(
        self, dq: np.ndarray, dw: np.ndarray, b_body_t: np.ndarray, mode: p.Mode | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(wanted, made)``: the torque the law asks for of the error ``(dq, dw)``, and
        the one across the field it chooses (:func:`prioritised_torque`, the mode's roll
        weight), before the coils' saturation."""
        wanted = self.torque(dq, dw, mode)
        camera = mode is p.Mode.CAM
        axis = POINTED_AXIS.get(mode) if mode else None
        made = prioritised_torque(wanted, b_body_t, axis, self.tuning.roll_weight(camera))
        band = self.tuning.passive_roll_band_sine
        if axis is not None and not camera and band > 0.0:
            made = passive_roll_torque(made, wanted, b_body_t, axis, float(dw @ axis), band)
        return wanted, made

    def dipole(self, inputs: ControlInputs) -> np.ndarray:
        ref = _reference_arrays(inputs)
        if ref is None or inputs.b_body_t is None:
            return np.zeros(3)
        b = inputs.b_body_t
        _, torque = self.across_field(*ref, b, inputs.mode)
        m = cross_product_dipole(torque, b, self.max_dipole)
        return saturate_vector(m - np.asarray(self.residual_dipole_am2), self.max_dipole)


@dataclass
class SlidingMode(CrossProductPD):
    """PS/CAM sliding-mode law (formation report ch. 5: "given the nonlinear nature of the
    system a SMC is implemented"), magnetorquers only.

    Sliding surface ``s = δω + λ δq₁₋₃``; on it the error decays as ``e^{−λt/2}``. The
    torque ``τ = −K sat(s/φ)``, then the cross-product law: ``sat`` is the boundary layer
    of width ``φ`` that keeps the coils from chattering at the 1 Hz sample rate.

    Tuning: a magnetorquer loop must stay slow against the field's turning (see
    :class:`CrossProductPD`), so inside the layer this is that PD: ``K/φ = k_d`` and
    ``λ = k_p/k_d`` of the same ``ω_n``, ``ζ``. Outside it (a slew, a recovery, a
    disturbance the PD would answer in proportion) the torque stays at ``K``: the law
    is a PD with a bounded, direction-keeping torque; the residual dipole is handled as
    by the PD. (The first version was tuned on its own, with a boundary layer of
    0.004 rad/s and K = 1.5e-6 N·m, 50 times the PD's stiffness, and lost the Sun.)
    The layer, 3e-3 rad/s, keeps the slow turning of an acquisition inside it: with
    1e-3 rad/s at ``ω_n`` = 0.003 rad/s the camera scenario's seed 0 never settled in PS
    (22° RMS sunlit, the body turning at 0.1–0.17°/s), and 4.4° with 3e-3.
    """

    boundary_rad_s: float = 3e-3  # φ: steady errors and slow drifts (δω < 0.17°/s) inside

    def surface(self, mode: p.Mode | None = None) -> tuple[float, float]:
        """``(λ, K)`` from the PD's gains in ``mode``."""
        kp, kd = self.gains(mode)
        return kp / kd, kd * self.boundary_rad_s

    def torque(self, dq: np.ndarray, dw: np.ndarray, mode: p.Mode | None = None) -> np.ndarray:
        slope, switching = self.surface(mode)
        return -switching * np.clip((dw + slope * dq) / self.boundary_rad_s, -1, 1)


@dataclass
class WheelPD:
    """PS/CAM with three reaction wheels along SCB X, Y, Z and magnetorquer momentum
    dumping (formation report §2.2, §5.1).

    The wheels make the PD torque ``N_c = −k_p δq₁₋₃ − k_d δω`` on the body; the wheel
    momentum then changes as ``ḣ = −N_c`` (eq. 5.13), so the motor torque commanded is
    ``−N_c``, limited to ``max_wheel_torque``. The coils dump momentum with
    ``m = k_dump (h × B)/|B|²``, whose torque ``m × B`` is ``−k_dump h`` less its part
    along the field: the wheels then absorb that torque and slow down.
    """

    tuning: pointing.PointingGains = pointing.PointingGains()
    dump_gain_per_s: float = 1.0e-3
    max_dipole: float = hw.COIL_MAX_MEAN_DIPOLE_AM2

    def actuate(self, inputs: ControlInputs) -> Actuation:
        h = inputs.wheel_momentum_nms
        m = np.zeros(3)
        if h is not None and inputs.b_body_t is not None:
            m = cross_product_dipole(-self.dump_gain_per_s * h, inputs.b_body_t, self.max_dipole)
        ref = _reference_arrays(inputs)
        if ref is None:
            return Actuation(m, np.zeros(3))
        body_torque = pointing.pd_torque(ref[0], ref[1], self.tuning.wheel())
        limit = self.tuning.max_wheel_torque_nm
        motor = np.clip(-body_torque, -limit, limit)
        return Actuation(m, motor)


POINTING_LAWS = {"pd": CrossProductPD, "smc": SlidingMode, "wheels": WheelPD}


def dipole_to_duty(m: np.ndarray, driven_fraction: float) -> np.ndarray:
    """PWM duty per coil for the mean dipole ``m`` (A·m²) over a firmware second whose
    coils are driven for ``driven_fraction`` of it (off in the magnetometer window):
    ``m = f·n·A·I``, ``I = duty·I_max``."""
    return np.minimum(
        np.maximum(np.asarray(m) / (hw.COIL_MAX_DIPOLE_AM2 * driven_fraction), -1.0), 1.0
    )
