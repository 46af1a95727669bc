"""OBC-side control: what the PIC is told to fly in PS and CAM, and what the OBC books of it.

No I/O. Each tick the ADCS thread asks :meth:`Guidance.reference` for module 2's reference
(the attitude error against the mode's target, eq. 10.23 of the control report's reading
in DESIGN §3, with the known disturbance fed forward), writes it, and tells
:meth:`Guidance.flown` what the PIC decoded; :meth:`Guidance.known_wheel_torque` gives the
ADS the wheels' torque over the interval that ends now.

PS with magnetorquers has two loops. Its hold is soft (``ω_n`` 0.0035 rad/s: a stiffer
magnetorquer loop lets the body fall into turning about the field line), so when the
Sun's return after an eclipse shows the estimate 5–20° adrift, the hold takes most of the
sunlit arc to follow. Beyond ``slew_above_deg`` (180 by default: never; 4 where ground
measured the satellite's inertia and dipole) the OBC slews: the smallest turn
of the Sun corner onto the Sun, the roll left free, flown twice as stiff, until within
``slew_below_deg`` (docs/honest_truth.md, "PS slews onto the Sun"). The PIC's law is
unchanged: the OBC writes the slew's error as the PIC's PS gains must see it
(:func:`as_slew`), as it writes the feed-forward into the error.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from flightsw.ads.dynamics import gravity_gradient_torque
from flightsw.ads.models.orbit import Orbit
from flightsw.ads.pipeline import AdsOutput
from flightsw.ads.quaternion import attitude_matrix, vector_angle
from flightsw.config import ControlConfig
from flightsw.modes import ObcMode, PlanEntry
from flightsw.reference import (
    Z_BODY,
    camera_reference,
    error_reference,
    power_save_reference,
    reference_rate,
    smallest_turn_onto,
)
from flightsw.vec import cross3, norm
from hal.icd import pointing
from hal.icd import protocol as p
from hal.icd.pointing import SUN_CORNER_BODY


class Guidance:
    """The pointing references of PS and CAM and the wheels' torque and momentum as the
    OBC books them. ``control``: the ``[control]`` section (replaced on an upload)."""

    def __init__(self, control: ControlConfig) -> None:
        self.control = control
        # Wheel torque asked for by the references of the last two ticks (None: no reference
        # written): the PIC flies a reference in its next second, so the torque of the
        # interval ending at this tick comes from the reference written two ticks ago.
        self._asked: deque[np.ndarray | None] = deque([None, None], maxlen=2)
        # The wheels' momentum as the OBC books it: ḣ = −N_c (eq. 5.13) for the torque it
        # asked for; its gyroscopic torque −ω × h (eq. 5.12) is a known input too.
        self.wheel_momentum_nms = np.zeros(3)
        # PS is slewing onto the Sun (not holding it): see :meth:`_slew_reference`.
        self.slewing = False

    def known_wheel_torque(self, last_rate: np.ndarray | None) -> np.ndarray | None:
        """Body torque of the wheels over the interval ending now: the torque asked for two
        ticks ago and the gyroscopic torque of the momentum booked so far (``last_rate``:
        the body rate estimated at the last tick). None without wheels."""
        if self.control.actuator != "wheels":
            return None
        asked = self._asked[0]
        torque = np.zeros(3) if asked is None else asked
        gyroscopic = (
            np.zeros(3) if last_rate is None else -cross3(last_rate, self.wheel_momentum_nms)
        )
        self.wheel_momentum_nms = self.wheel_momentum_nms - torque  # ḣ = −N_c over 1 s
        return torque + gyroscopic

    def reference(
        self,
        mode: ObcMode,
        target: PlanEntry | None,
        utc: float,
        ads: AdsOutput,
        orbit: Orbit,
    ) -> p.Reference | None:
        """Module 2's reference in PS (the Sun corner on the Sun) or CAM (the camera on
        ``target``), None without an attitude. Raises :class:`~hal.icd.protocol.
        ValueRangeError` when the error cannot be encoded."""
        est, refs = ads.estimate, ads.references
        if est.q is None:
            return None
        w_ref = None
        a_est = attitude_matrix(est.q)  # ECI -> body at the estimate (CAM, feed-forward)
        slew_ref = self._slew_reference(mode, a_est, refs.sun_eci)
        if slew_ref is not None:
            reference = as_slew(error_reference(est.q, est.w, slew_ref), self.control)
            return self._feed_forward(reference, ads, a_est, False)
        if mode is ObcMode.CAM and target is not None:
            # The roll about the camera axis stays where it is: +Z where the estimate has it.
            z_eci = a_est.T @ Z_BODY
            q_ref = camera_reference(
                target.latitude_deg, target.longitude_deg, utc, refs.r_eci_m, z_eci
            )
            # The target moves across the sky: feed its rate forward (one second ahead).
            r_km, _ = orbit.position_velocity(utc + 1.0)
            q_next = camera_reference(
                target.latitude_deg, target.longitude_deg, utc + 1.0, r_km * 1e3, z_eci
            )
            w_ref = reference_rate(q_ref, q_next, 1.0)
        else:
            q_ref = power_save_reference(refs.sun_eci, refs.r_eci_m, refs.v_eci_m_s)
        reference = error_reference(est.q, est.w, q_ref, w_ref)
        return self._feed_forward(reference, ads, a_est, mode is ObcMode.CAM)

    def _slew_reference(
        self, mode: ObcMode, a_est: np.ndarray, sun_eci: np.ndarray
    ) -> np.ndarray | None:
        """PS's slew reference (the smallest turn of the Sun corner onto the Sun), or None
        while PS holds: the slew starts with the Sun corner more than ``slew_above_deg``
        off the Sun at the estimate and ends within ``slew_below_deg``. Magnetorquers only
        (the wheels' loop is stiff already)."""
        c = self.control
        if mode is not ObcMode.PS or c.actuator != "magnetorquers" or c.slew_above_deg >= 180:
            self.slewing = False  # (no angle is above 180°: the default never slews)
            return None
        angle = vector_angle(a_est @ (sun_eci / norm(sun_eci)), SUN_CORNER_BODY)
        limit = c.slew_below_deg if self.slewing else c.slew_above_deg
        self.slewing = math.degrees(angle) > limit
        return smallest_turn_onto(a_est, SUN_CORNER_BODY, sun_eci)[0] if self.slewing else None

    def flown(self, received: p.Reference | None) -> None:
        """End of the tick: ``received``, the reference the PIC decoded (None: none written),
        is what its wheel law flies in the next second."""
        asked = None
        if received is not None and self.control.actuator == "wheels":
            asked = self._wheel_law_torque(received)
        self._asked.append(asked)

    def _feed_forward(
        self, reference: p.Reference, ads: AdsOutput, a_est: np.ndarray, camera: bool
    ) -> p.Reference:
        """Magnetorquers: add the known disturbance torque ``τ_d`` to the error as
        ``δq₁₋₃ += τ_d/k_p``, so that the PIC's PD asks for ``−k_p δq − k_d δω − τ_d`` and
        cancels it. ``τ_d``: the residual dipole the EKF estimates beyond the calibrated
        one, in the measured field, and the gravity gradient at the estimated attitude
        (``a_est``, its attitude matrix); with ``gyroscopic_feed_forward``, also Euler's
        ``−ω × Jω`` at the estimated rate. ``camera``: the PIC flies CAM's gains."""
        c = self.control
        dipole = ads.estimate.residual_dipole_am2
        b = ads.measurements.field_body_t
        if (
            c.actuator != "magnetorquers"
            or not c.disturbance_feed_forward
            or b is None
            or dipole is None
        ):
            return reference
        disturbance = cross3(dipole, b) + gravity_gradient_torque(
            a_est @ ads.references.r_eci_m, ads.inertia
        )
        w = ads.estimate.w
        if c.gyroscopic_feed_forward and w is not None:
            disturbance = disturbance - cross3(w, ads.inertia @ w)  # J ω̇ = τ − ω × Jω (eq. 11.2)
        kp, _ = c.magnetorquer_gains(camera)
        return capped_error(np.asarray(reference.q[:3]) + disturbance / kp, reference.w)

    def _wheel_law_torque(self, reference: p.Reference) -> np.ndarray:
        """The body torque the PIC's wheel law makes of ``reference``."""
        c = self.control
        body = pointing.pd_torque(reference.q[:3], reference.w, c.wheel_gains())
        return np.clip(body, -c.max_wheel_torque_nm, c.max_wheel_torque_nm)


def as_slew(reference: p.Reference, control: ControlConfig) -> p.Reference:
    """``reference`` as the PIC's PS gains must see it to fly the slew's loop: with
    ``s = ω_slew/ω_PS``, ``k_p`` grows as ``s²`` and ``k_d`` as ``s`` at the same damping
    (:func:`hal.icd.pointing.pd_gains`), so ``δq₁₋₃`` is written ``s²`` times larger and
    ``δω`` ``s`` times. At most 0.99 (a unit quaternion): far from the Sun, the slew's
    torque is bounded, in its direction."""
    s = control.slew_scale
    w = np.asarray(reference.w) * s
    return capped_error(
        np.asarray(reference.q[:3]) * (s * s), (float(w[0]), float(w[1]), float(w[2]))
    )


def capped_error(v: np.ndarray, w) -> p.Reference:
    """Module 2's reference of error vector part ``v`` and rate error ``w``, kept a unit
    quaternion: the direction of ``v``, at most 0.99."""
    n = float(norm(v))
    if n > 0.99:
        v = v * (0.99 / n)
    return p.Reference((float(v[0]), float(v[1]), float(v[2]), math.sqrt(1.0 - float(v @ v))), w)
