"""Multiplicative extended Kalman filter (ADS report ch. 11, S5.3).

State ``x = [q̄, ω]`` (eq. 11.12): the attitude quaternion (ECI -> SCB, scalar last) and the
body rate (SCB). The filter works on the reduced error state ``x̃ = [δq, Δω]`` (eq. 11.13)
with ``q̄ = δq̄ ⊗ q̂`` (eq. 11.14).

* Propagation: the nonlinear model (eq. 11.2) by one RK4 step with the magnetorquer torque
  ``n = m × B`` as a known input (eq. 11.18); covariance by ``Φ = I + F·Ts`` (eq. 11.25).
  The report writes the body in its principal frame; this filter works in SCB with the
  full inertia tensor, so ``F₂ = J⁻¹([Jω×] − [ω×]J)``, which is eq. 11.24 when J is
  diagonal.
* Measurement: unit field and sun vectors in SCB (eq. 11.20), ``H = 2[[b̂×] 0; [ŝ×] 0]``
  (eq. 11.30); the sun rows are dropped in eclipse or when the sun vector is missing.
* Update: Joseph form, so ``P`` stays symmetric positive definite; quaternion by eq. 11.16,
  or by eq. 11.17 when ``|δq| ≥ 1`` (the small-angle assumption broken, e.g. while
  converging from a large initial error).
* Q (eq. 11.31) and R (eq. 11.32-11.33) are tunable: :class:`EkfConfig`.
* Optional (``estimate_residual_dipole``, beyond the report): three more states, the error
  of the satellite's residual magnetic dipole ``m`` (A·m², SCB, a slow random walk), whose
  torque ``m × B`` in the measured field enters the propagation; ``∂ω̇/∂m = −J⁻¹[B×]``.
  A few 1e-4 A·m² left after ground calibration turn a 2 g·m² body by degrees per eclipse;
  the sun and field vectors of the sunlit arcs make the dipole observable. The estimate is
  a property of the satellite and survives a re-initialisation of the attitude. Until the
  filter has converged the dipole is a consider state (Schmidt): kept in the covariance,
  not corrected, since the residuals of a wrong attitude would be taken for torque.
* Optional (``estimate_centre_of_mass``, beyond the report): three more states, the error
  ``d`` of the centre of mass (m, SCB) against where ground measured it. Solar radiation
  pressure on the faces (its force ``F`` known from the Sun and the box) turns the body by
  ``F × d`` (``∂ω̇/∂d = J⁻¹[F×]``): a few millimetres are as much torque as the gravity
  gradient, and the propagation of a filter that does not know them drifts by tens of
  degrees an orbit. The force acts only in sunlight, so the sunlit arcs make ``d``
  observable; like the dipole it is learnt once the filter has converged (a consider state
  before, and held during the selector's acquisition) and survives a re-initialisation.

* Optional (``estimate_mag_alignment``, beyond the report): three more states, the small
  rotation ``φ`` of the magnetometer's axes against the body's (rad): the measured field
  is ``(I − [φ×]) A b``. Calibration on board (:mod:`flightsw.ads.magcal`) removes the
  bias, the scale and the symmetric part of the misalignment but cannot see this
  rotation, and a degree of it is a degree of attitude error wherever the magnetometer is
  the only sensor (eclipse). The field rows alone cannot tell ``φ`` from the attitude
  (``∂/∂φ = [b̂×]``, ``∂/∂δq = 2[b̂×]``); the sun rows, which it does not enter, make it
  observable in sunlight. Let into the filter only after ``align_after_sunlit_s`` settled
  sunlit updates (held out of it before, as the report's filter has it), then learnt
  whenever the filter has converged, like the dipole, and kept through a
  re-initialisation.

Beyond the report: while the innovations show that the linearisation cannot be right
(one huge, or a window of them too large for a right attitude), the attitude covariance
is re-inflated to its initial value instead of collapsing on wrong updates; this is what
lets the filter converge from 180° off.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from flightsw.ads.dynamics import INERTIA_SCB, as_lists, inertia_tensor, is_rigid, rk4_step
from flightsw.ads.observations import KnownInputs, Observations
from flightsw.ads.quaternion import attitude_matrix, multiply
from flightsw.vec import SYMMETRIC_UNITS, cross3, floats, norm

STATE_SIZE = 6  # [δq, Δω]  (eq. 11.13); then Δm and Δd, each when estimated
_HALF_EYE3 = 0.5 * np.eye(3)  # ∂δq̇/∂Δω of eq. 11.22
_HALF_EYE3.flags.writeable = False


def _surely_rigid(j: np.ndarray) -> bool:
    """A rigid body's inertia (positive moments, each less than the other two together),
    shown by Gershgorin's discs alone: every moment lies within a diagonal element ± its
    row's other elements, and the moments add up to the trace. A margin far beyond the
    rounding of an eigen-decomposition leaves the doubtful cases to one."""
    rows = j.tolist()
    radii = [sum(abs(x) for k, x in enumerate(row) if k != n) for n, row in enumerate(rows)]
    diagonal = [rows[n][n] for n in range(3)]
    trace = diagonal[0] + diagonal[1] + diagonal[2]
    margin = 1e-9 * abs(trace)
    lowest = min(d - r for d, r in zip(diagonal, radii, strict=True))
    highest = max(d + r for d, r in zip(diagonal, radii, strict=True))
    return lowest > margin and 2 * highest < trace - margin


def skew(v: np.ndarray) -> np.ndarray:
    """``[v×]``: ``skew(a) @ b == cross(a, b)``."""
    v1, v2, v3 = floats(v)
    return np.array([[0.0, -v3, v2], [v3, 0.0, -v1], [-v2, v1, 0.0]])


@dataclass(frozen=True)
class EkfConfig:
    """Tuning. Standard deviations of unit vectors are in radians (small-angle)."""

    q_attitude: float = 1e-11  # process noise on δq per second (eq. 11.31)
    # Process noise on Δω per second, (rad/s)²: what the torque model does not know. The
    # known torques (gravity gradient, coils, solar pressure at the estimated centre of
    # mass) leave little; the pipeline adds the unmodelled torque it is configured with.
    q_rate: float = 1e-16
    # ... once the filter has settled (and is not one hypothesis of the acquisition) with
    # the Sun out of view: None, q_rate. In eclipse no sun vector is there to be followed
    # and no solar pressure acts: the rates need carry only what the parameter states do
    # not. In sunlight the sun vector's errors are correlated over minutes (albedo, the
    # sensors' gains), and rates held narrow there let the filter follow them (TS5.3a
    # dispersed with narrow rates in sunlight: 24 of 30 runs converged by 900 s, 30 with
    # the loose ones).
    q_rate_eclipse: float | None = None
    # ... and only once the states that carry the torques of an eclipse, the dipole's and
    # the inertia's, have learnt: their variance fallen to this fraction of their prior.
    # Narrowed on an unlearnt inertia (0.54 of its prior, TS5.3c dispersed seed 23's first
    # eclipse, 390 s after the start), the inertia states took the rates' residuals in
    # minutes, wrongly, and the filter lost the attitude (180°); held out of the eclipse
    # instead, they left seeds 0, 3, 13 and 23 worse than the loose rates.
    narrow_when_learnt_to: float = 0.3
    # ... or, when set, narrow whenever the filter has settled and is not one hypothesis
    # of the acquisition, sunlit or not, without waiting for the parameters (q_rate_eclipse
    # is then not used). Narrowed in eclipse only, the eclipses of sun pointing steered by
    # the truth were worse than narrowed throughout (seed 10: the Sun's direction 30° off
    # against 6°; the reading, not traced: parameters learnt on the loose rates of the
    # sunlit arcs, then trusted on narrow ones).
    q_rate_settled: float | None = None
    # ... once the filter has been settled for this many updates in a row.
    narrow_after_settled_s: int = 0
    # ... to which the coils' torque adds its own gain error, 1σ relative (the coils as
    # built against their design, ±5 %): (σ·|n_coils|)² through J⁻¹, each tick. A loop
    # that drives the coils in eclipse makes torques of up to 3e-6 N·m, whose gain error
    # is a hundred times the rest of what the states do not carry.
    coil_gain_sigma: float = 0.0
    sigma_field: float = 0.015  # field direction: model error of a low-degree IGRF
    sigma_sun: float = 0.035  # sun direction: cosine error, albedo residual
    # With a sun sensor missing, the direction of the Sun's projection on the plane the other
    # axes span: fewer faces, so the cosine errors and the albedo residual no longer partly
    # cancel between opposite faces (2: measured over TS5.3c seeds and faces, 1.5-2 best).
    sun_partial_sigma_factor: float = 2.0
    p0_attitude: float = 0.3  # initial δq variance (half-angle²): large, any attitude
    p0_rate: float = 1e-5  # initial rate variance, (rad/s)²
    converged_deg: float = 5.0  # 3σ attitude bound for "converged"
    innovation_window_s: int = 60
    max_innovation_deg: float = 10.0  # RMS innovation angle over the window for "converged"
    # While an innovation is larger than this, the linearisation is not to be trusted
    # (e.g. converging from 180° off): the attitude covariance is kept at p0 instead of
    # collapsing on updates that cannot be right, so the filter keeps its gain.
    reinflate_deg: float = 25.0
    # ... and while the innovations of the last window are consistently larger than a
    # right attitude can give (a false solution, e.g. magnetometer-only from far off).
    reinflate_window_deg: float = 6.0
    estimate_residual_dipole: bool = False
    p0_residual_dipole: float = 1e-6  # initial variance of the dipole error, (A·m²)²
    q_residual_dipole: float = 1e-16  # its random walk, (A·m²)² per second
    estimate_centre_of_mass: bool = False
    p0_centre_of_mass: float = 2.5e-5  # initial variance of its error, m² (5 mm)
    q_centre_of_mass: float = 1e-13  # its random walk, m² per second (0.1 mm a day)
    # The inertia's error as six states: ``J = J₀ + J̄ Σ x_k E_k`` over the six symmetric
    # unit matrices E_k (three moments, three products), x in units of the mean moment J̄;
    # learnt through the gyroscopic and torque terms of Euler's equation.
    estimate_inertia: bool = False
    p0_inertia: float = 0.01  # initial variance of each x (10 % of the mean moment)
    q_inertia: float = 1e-14  # its random walk per second
    # The inertia learns only after this many settled updates in a row: just after it
    # settles, a filter's rates are still off by tenths of a degree per second, which the
    # gyroscopic term would take for an inertia error (a dispersed TS5.3c drove its states
    # to the clip within a minute of acquisition). The dipole and the centre of mass learn
    # from the first settled update. 120 rather than 300: a longer wait leaves a first
    # eclipse that comes soon after the start to be flown on the design inertia.
    learn_after_settled_s: int = 120
    # The inertia's overall size (the sum of the three moments' states) held at the
    # design's, only its shape learnt. Where the coils are idle it cannot be told from the
    # dipole's size: the body turns by τ/J and the gravity gradient grows with J as well.
    inertia_scale_held: bool = False
    # The magnetometer's mounting rotation against the body as three states (rad).
    estimate_mag_alignment: bool = False
    p0_mag_alignment: float = math.radians(1.0) ** 2  # initial variance per axis (1° mounting)
    q_mag_alignment: float = 1e-14  # its random walk, rad² per second
    # The rotation enters the filter only after this many settled updates with the Sun in
    # view (then for good): before, it is left out as the report's filter leaves it out.
    # Let in at once, its uncertainty loosens the field's hold on the attitude, and a first
    # eclipse that comes a few minutes after the start, flown on unlearnt torques, went
    # from 5° RMS to 18° (TS5.3c dispersed, seed 0).
    align_after_sunlit_s: int = 1800


class Mekf:
    """The filter of ch. 11. ``predict`` once per tick, then ``update`` with the vectors."""

    def __init__(self, config: EkfConfig | None = None, inertia: np.ndarray = INERTIA_SCB) -> None:
        self.config = c = config or EkfConfig()
        self.inertia = np.asarray(inertia, dtype=float)
        self.inertia_inv = np.linalg.inv(self.inertia)
        self._j, self._ji = as_lists(self.inertia), as_lists(self.inertia_inv)
        # Where the parameter states sit in [δq, Δω, …] (None: not estimated), and their
        # initial variance and process noise.
        self.dipole_states = self.mass_states = None
        self._parameters_p0: list[float] = []
        parameters_q: list[float] = []
        n = STATE_SIZE
        if c.estimate_residual_dipole:
            self.dipole_states, n = slice(n, n + 3), n + 3
            self._parameters_p0 += [c.p0_residual_dipole] * 3
            parameters_q += [c.q_residual_dipole] * 3
        if c.estimate_centre_of_mass:
            self.mass_states, n = slice(n, n + 3), n + 3
            self._parameters_p0 += [c.p0_centre_of_mass] * 3
            parameters_q += [c.q_centre_of_mass] * 3
        self.inertia_states = None
        self._design_inertia = self.inertia.copy()
        # J̄, the mean design moment: an inertia state x_k is a change of x_k·J̄ (the
        # transition's ∂ω̇/∂x_k and _set_inertia)
        self._inertia_scale = float(np.trace(self._design_inertia)) / 3.0
        if c.estimate_inertia:
            self.inertia_states, n = slice(n, n + 6), n + 6
            self._parameters_p0 += [c.p0_inertia] * 6
            parameters_q += [c.q_inertia] * 6
        self.alignment_states = None
        if c.estimate_mag_alignment:
            self.alignment_states, n = slice(n, n + 3), n + 3
            self._parameters_p0 += [c.p0_mag_alignment] * 3
            parameters_q += [c.q_mag_alignment] * 3
        self.n = n
        self._eye = np.eye(n)
        self._eye.flags.writeable = False
        self.q = np.array([0.0, 0.0, 0.0, 1.0])
        self.w = np.zeros(3)
        self.m = np.zeros(3)  # residual dipole estimate (with estimate_residual_dipole)
        self.d = np.zeros(3)  # centre-of-mass error estimate (with estimate_centre_of_mass)
        self.delta = np.zeros(6)  # inertia error estimate (with estimate_inertia)
        self.phi = np.zeros(3)  # magnetometer rotation estimate (with estimate_mag_alignment)
        self.sunlit_settled = 0  # settled updates with the Sun in view, towards the rotation's
        self._inertia_from: list[float] | None = None  # the δ the inertia was built from
        self.p = self._p0(c.p0_attitude)
        self.q_noise = np.diag([c.q_attitude] * 3 + [c.q_rate] * 3 + parameters_q)
        # ... and the narrow one, where its rule says (``q_rate_settled``, else
        # ``q_rate_eclipse``; neither: the same noise)
        self.q_noise_narrow = self.q_noise.copy()
        q_rate_narrow = c.q_rate_eclipse if c.q_rate_settled is None else c.q_rate_settled
        if q_rate_narrow is not None:
            self.q_noise_narrow[3:6, 3:6] = np.eye(3) * q_rate_narrow
        # The states whose torques act in eclipse, with the trace of their prior.
        p0 = self._parameters_p0
        self._eclipse_priors = [
            (states, sum(p0[states.start - STATE_SIZE : states.stop - STATE_SIZE]))
            for states in (self.dipole_states, self.inertia_states)
            if states is not None
        ]
        self.initialised = False
        self._innovations: deque[float] = deque(maxlen=c.innovation_window_s)
        # converged() after each update in a row (evaluated once there); 0: not settled
        self.settled_for = 0
        self.sun_in_view = False  # the last update had a sun vector
        # One hypothesis of the selector's acquisition: the dipole and the centre of mass
        # are held where they are, neither learnt nor let into the covariance, so that all
        # hypotheses are judged on one torque model and none takes the freedom of an
        # uncertain torque to fit its own attitude (a wrong one would fit better).
        self.acquiring = False
        self.large_angle_updates = 0
        self.reinflations = 0

    def _p0(self, p0_attitude: float) -> np.ndarray:
        c = self.config
        return np.diag([p0_attitude] * 3 + [c.p0_rate] * 3 + self._parameters_p0)

    def initialise(
        self,
        q: np.ndarray,
        w: np.ndarray | None = None,
        p0_attitude: float | None = None,
        acquiring: bool = False,
    ) -> None:
        """Start (or restart) at ``q``; ``acquiring``: as one hypothesis of the selector's
        acquisition, until :meth:`end_acquisition`."""
        c = self.config
        self.acquiring = acquiring
        self.q = np.asarray(q, dtype=float) / norm(q)
        self.w = np.zeros(3) if w is None else np.asarray(w, dtype=float)
        learnt = self.p[STATE_SIZE:, STATE_SIZE:].copy() if self.initialised else None
        self.p = self._p0(c.p0_attitude if p0_attitude is None else p0_attitude)
        if learnt is not None:  # what was learnt of the satellite's parameters is kept
            self.p[STATE_SIZE:, STATE_SIZE:] = learnt
        self._innovations.clear()
        self.initialised = True
        self.settled_for = 0

    def end_acquisition(self) -> None:
        """This hypothesis won: learn the torque parameters from now on. With the rates
        narrow once settled (``q_rate_settled``), their covariance is opened again to its
        prior, uncorrelated: the hypothesis flew with the dipole and the inertia held out
        of it, so its rates gathered, unaccounted, what those torques did (0.12°/s after
        the 120 s of a dispersed TS5.3a's bank), and narrow rates would hand that error
        to the parameters as they begin to learn (the dipole at 19e-3 A·m², four times
        the largest drawn, and the inertia at its clip, within a minute: seed 8)."""
        self.acquiring = False
        if self.config.q_rate_settled is not None:
            self.p[3:6, :] = 0.0
            self.p[:, 3:6] = 0.0
            self.p[3:6, 3:6] = np.eye(3) * self.config.p0_rate

    def drop(self) -> None:
        """Stop flying this filter (it diverged); :meth:`initialise` starts it again."""
        self.initialised = False

    @property
    def residual_dipole_am2(self) -> np.ndarray | None:
        """The estimated residual dipole beyond the calibrated one, when estimated."""
        if not self.initialised or self.dipole_states is None:
            return None
        return self.m.copy()

    def step(self, dt: float, observations: Observations, known: KnownInputs) -> None:
        """:meth:`predict` with the known inputs, then :meth:`update` with the observations."""
        o = observations
        self.predict(
            dt, known.torque_body_nm, o.field_body_t, known.surface_force_n, known.coil_torque_nm
        )
        self.update(
            o.field_body, o.field_ref, o.sun_body, o.sun_ref, o.sun_partial,
            o.sun_albedo_sigma_rad,
        )  # fmt: skip

    # --- propagation -------------------------------------------------------------------

    def transition(
        self,
        dt: float,
        field_body_t: np.ndarray | None = None,
        surface_force_n: np.ndarray | None = None,
    ) -> np.ndarray:
        """``Φ = I + F·Ts`` (eq. 11.25) with F₁ of eq. 11.22 and F₂ of the full inertia."""
        w = self.w
        f = np.zeros((self.n, self.n))
        f[:3, :3] = -skew(w)
        f[:3, 3:6] = _HALF_EYE3
        f[3:6, 3:6] = self.inertia_inv @ (skew(self.inertia @ w) - skew(w) @ self.inertia)
        if not self.acquiring:  # the parameters' uncertainty enters the rates
            if self.dipole_states is not None and field_body_t is not None:
                f[3:6, self.dipole_states] = -self.inertia_inv @ skew(field_body_t)  # ∂(m×B)/∂m
            if self.mass_states is not None and surface_force_n is not None:
                f[3:6, self.mass_states] = self.inertia_inv @ skew(surface_force_n)  # ∂(F×d)/∂d
        if self.inertia_states is not None and not self.acquiring:
            # ∂ω̇/∂x_k = −J⁻¹ (E_k ω̇ + ω × E_k ω) J̄
            scale, minus_j_inv = self._inertia_scale, -self.inertia_inv
            first = self.inertia_states.start
            for k, e in enumerate(SYMMETRIC_UNITS):
                column = minus_j_inv @ (e @ self._acceleration + cross3(w, e @ w)) * scale
                f[3:6, first + k] = column
        return self._eye + f * dt

    def predict(
        self,
        dt: float,
        torque_body: np.ndarray | None = None,
        field_body_t: np.ndarray | None = None,
        surface_force_n: np.ndarray | None = None,
        coil_torque_nm: np.ndarray | None = None,
    ) -> None:
        """Propagate by ``dt`` with the known torque; ``field_body_t`` (the measured field,
        T) carries the estimated residual dipole's torque and ``surface_force_n`` (SCB, N:
        the solar pressure's) that of the estimated centre-of-mass error, when estimated;
        ``coil_torque_nm``, the coils' part of the torque, widens the narrow rate noise of
        an eclipse by its gain error."""
        c = self.config
        tau = np.zeros(3) if torque_body is None else torque_body
        if self.dipole_states is not None and field_body_t is not None:
            tau = tau + cross3(self.m, field_body_t)
        if self.mass_states is not None and surface_force_n is not None:
            tau = tau + cross3(surface_force_n, self.d)
        if self.inertia_states is not None:
            self._set_inertia()
            w_ = self.w
            self._acceleration = self.inertia_inv @ (tau - cross3(w_, self.inertia @ w_))
        phi = self.transition(dt, field_body_t, surface_force_n)
        q, w = rk4_step(self.q, self.w, tau, dt, self._j, self._ji)
        self.q, self.w = np.array(q), np.array(w)
        narrow = self.settled and not self.acquiring
        if c.q_rate_settled is not None:
            narrow = narrow and self.settled_for >= c.narrow_after_settled_s
        else:  # the eclipse rule, once the parameters have learnt
            narrow = narrow and not self.sun_in_view and c.q_rate_eclipse is not None
            narrow = narrow and self.eclipse_torques_learnt()
        q_noise = self.q_noise_narrow if narrow else self.q_noise
        if narrow and coil_torque_nm is not None and c.coil_gain_sigma > 0.0:
            size = c.coil_gain_sigma * float(norm(coil_torque_nm))
            q_noise = q_noise.copy()
            q_noise[3:6, 3:6] += size * size * (self.inertia_inv @ self.inertia_inv.T)
        self.p = phi @ self.p @ phi.T + q_noise * dt
        self.p = 0.5 * (self.p + self.p.T)

    # --- measurement update ------------------------------------------------------------

    def update(
        self,
        field_body: np.ndarray | None,
        field_ref: np.ndarray | None,
        sun_body: np.ndarray | None = None,
        sun_ref: np.ndarray | None = None,
        sun_partial: np.ndarray | None = None,
        sun_albedo_sigma_rad: float = 0.0,
    ) -> None:
        """Correct with unit vectors (body measurement, ECI reference); None drops a pair.
        ``sun_albedo_sigma_rad`` adds (in quadrature) what the albedo may have left in the
        sun vector.
        ``sun_partial``: in place of ``sun_body``, the body sun components the sensors
        measure (nan where unknown), with a sensor missing: their direction in the plane
        they span is used by a hypothesis of the selector's acquisition only."""
        c = self.config
        a = attitude_matrix(self.q)
        rows, residuals, variances = [], [], []
        if sun_partial is not None and sun_ref is not None and self.acquiring:
            # The direction of the Sun's projection on the plane of the measured axes: a
            # ratio of currents, free of the irradiance and gain errors their size carries.
            # Its errors no longer cancel between opposite faces: it tells one hypothesis
            # of the acquisition from another, but drags a filter that tracks, which the
            # field and the dynamics carry better (TS5.3c with the +Y sensor black-listed:
            # sunlit 1.3° without it, 2.6° with it; the same with the +X sensor, whose
            # acquisition from the default attitude needs it, picks a wrong hypothesis
            # without it).
            predicted = a @ (sun_ref / norm(sun_ref))
            known = ~np.isnan(sun_partial)
            p_plane, z_plane = predicted[known], sun_partial[known]
            size = float(norm(p_plane))
            if size > 0.2 and float(norm(z_plane)) > 0.2:
                u = p_plane / size
                h = np.zeros((3, self.n))
                h[:, :3] = 2.0 * skew(predicted)  # eq. 11.30
                h_plane = (np.eye(len(u)) - np.outer(u, u)) @ h[known] / size
                rows.append(h_plane)
                residuals.append(z_plane / float(norm(z_plane)) - u)
                variances += [(c.sun_partial_sigma_factor * c.sigma_sun / size) ** 2] * len(u)
        self.sun_in_view = sun_ref is not None and (sun_body is not None or sun_partial is not None)
        if sun_partial is not None:  # the vector rebuilt for the deterministic solution
            sun_body = None
        for meas, ref, sigma, aligned in (
            (field_body, field_ref, c.sigma_field, self.alignment_states),
            (sun_body, sun_ref, math.hypot(c.sigma_sun, sun_albedo_sigma_rad), None),
        ):
            if meas is None or ref is None:
                continue
            predicted = a @ (ref / norm(ref))
            h = np.zeros((3, self.n))
            if aligned is not None and self.aligning:  # the magnetometer's: (I − [φ×]) A b
                predicted = predicted + cross3(predicted, self.phi)
                h[:, aligned] = skew(predicted)
            h[:, :3] = 2.0 * skew(predicted)  # eq. 11.30
            rows.append(h)
            residuals.append(meas / norm(meas) - predicted)
            variances += [sigma * sigma] * 3
        # The parameters learn only from a filter that had converged (consider states below).
        learning = self.settled and not self.acquiring
        if not rows:
            self._settle()
            return
        h = np.vstack(rows)
        y = np.concatenate(residuals)
        worst = max(math.degrees(2 * math.asin(min(1.0, float(norm(e)) / 2))) for e in residuals)
        window_full = len(self._innovations) >= max(10, c.innovation_window_s // 2)
        if worst > c.reinflate_deg or (
            window_full and self.innovation_rms_deg > c.reinflate_window_deg
        ):
            self.p[:3, :3] = np.maximum(self.p[:3, :3], np.eye(3) * c.p0_attitude)
            self.p[3:6, 3:6] = np.maximum(self.p[3:6, 3:6], np.eye(3) * c.p0_rate)
            self._innovations.clear()
            self.reinflations += 1
        r = np.diag(variances)
        s = h @ self.p @ h.T + r
        k = np.linalg.solve(s, h @ self.p).T  # K = P Hᵀ S⁻¹ (S symmetric)
        if not learning:
            # Schmidt's consider states: the parameters are not corrected by updates of a
            # filter that has not converged (its residuals are attitude error, not torque),
            # but their covariance and correlations are kept; Joseph form is right for any
            # gain.
            k[STATE_SIZE:] = 0.0
        elif self.inertia_states is not None and self.settled_for < c.learn_after_settled_s:
            k[self.inertia_states] = 0.0
        elif self.inertia_states is not None and c.inertia_scale_held:
            moments = slice(self.inertia_states.start, self.inertia_states.start + 3)
            k[moments] -= k[moments].mean(axis=0)  # the three moments' sum is not learnt
        # Held out, the rotation has no columns in H and no correlations in P: no gain.
        if self.alignment_states is not None and not self.aligning:
            if learning and sun_body is not None:
                self.sunlit_settled += 1
        dx = k @ y
        i_kh = self._eye - k @ h
        self.p = i_kh @ self.p @ i_kh.T + k @ r @ k.T  # Joseph form
        self.p = 0.5 * (self.p + self.p.T)
        self._apply(dx)
        rms_chord = float(norm(y)) / (2 * len(rows) ** 0.5)
        self._innovations.append(math.degrees(2 * math.asin(min(1.0, rms_chord))))
        self._settle()

    def eclipse_torques_learnt(self) -> bool:
        """The dipole's and the inertia's states (those estimated) have learnt: their
        variance is down to ``narrow_when_learnt_to`` of their prior."""
        fraction = self.config.narrow_when_learnt_to
        return all(
            float(np.trace(self.p[states, states])) <= fraction * prior
            for states, prior in self._eclipse_priors
        )

    def _settle(self) -> None:
        self.settled_for = self.settled_for + 1 if self.converged() else 0

    @property
    def aligning(self) -> bool:
        """The magnetometer's rotation is in the filter (``align_after_sunlit_s``)."""
        return self.sunlit_settled >= self.config.align_after_sunlit_s

    @property
    def settled(self) -> bool:
        """converged() after the last update."""
        return self.settled_for > 0

    def _apply(self, dx: np.ndarray) -> None:
        dq = dx[:3]
        n2 = float(dq @ dq)
        if n2 < 1.0:
            dq_bar = np.concatenate([dq, [math.sqrt(1.0 - n2)]])  # eq. 11.16
        else:
            dq_bar = np.concatenate([dq, [1.0]]) / math.sqrt(1.0 + n2)  # eq. 11.17
            self.large_angle_updates += 1
        q = multiply(dq_bar, self.q)  # q̄ = δq̄ ⊗ q̂  (eq. 11.14)
        self.q = q / norm(q)
        if self.q[3] < 0:
            self.q = -self.q
        self.w = self.w + dx[3:6]  # eq. 11.15
        if self.dipole_states is not None:
            self.m = self.m + dx[self.dipole_states]
        if self.mass_states is not None:
            self.d = self.d + dx[self.mass_states]
        if self.inertia_states is not None:
            # (np.minimum/np.maximum rather than np.clip: its argument handling costs 3 µs)
            self.delta = np.minimum(np.maximum(self.delta + dx[self.inertia_states], -0.5), 0.5)
        if self.alignment_states is not None:  # a mounting, not a tumble: within 5°
            self.phi = np.minimum(np.maximum(self.phi + dx[self.alignment_states], -0.087), 0.087)

    def _set_inertia(self) -> None:
        """The inertia the states say (kept a rigid body's: a step that is not is undone);
        built again only when the states have moved (not while they are held)."""
        delta = self.delta.tolist()
        if delta == self._inertia_from:
            return
        self._inertia_from = delta
        j = self._design_inertia + self._inertia_scale * inertia_tensor(delta)
        if not _surely_rigid(j) and not is_rigid(j):
            return
        self.inertia = j
        self.inertia_inv = np.linalg.inv(j)
        self._j, self._ji = j.tolist(), self.inertia_inv.tolist()

    # --- health ------------------------------------------------------------------------

    MAX_RATE_RAD_S = 1.0  # 57°/s: far beyond any tumble the satellite can be in

    def diverged(self) -> bool:
        """The state or covariance is non-finite, or the rate is beyond physics."""
        # One sum: any NaN or infinity in the parts makes it non-finite.
        total = float(
            self.q.sum() + self.w.sum() + self.p.sum() + self.m.sum() + self.d.sum()
            + self.delta.sum() + self.phi.sum()
        )  # fmt: skip
        return not (math.isfinite(total) and norm(self.w) < self.MAX_RATE_RAD_S)

    @property
    def attitude_sigma_deg(self) -> float:
        """1σ attitude uncertainty (the largest axis), degrees (δq is a half angle)."""
        largest = float(np.max(np.linalg.eigvalsh(self.p[:3, :3])))
        return math.degrees(2.0 * math.sqrt(max(0.0, largest)))

    @property
    def last_innovation_deg(self) -> float | None:
        """The RMS angle of the newest update's residuals, degrees."""
        return self._innovations[-1] if self._innovations else None

    @property
    def innovation_rms_deg(self) -> float:
        if not self._innovations:
            return float("inf")
        return math.sqrt(sum(x * x for x in self._innovations) / len(self._innovations))

    def converged(self) -> bool:
        c = self.config
        return (
            self.initialised
            and len(self._innovations) >= min(10, c.innovation_window_s)
            and self.innovation_rms_deg < c.max_innovation_deg
            and self._attitude_sigma_below(c.converged_deg / 3)
        )

    def _attitude_sigma_below(self, sigma_deg: float) -> bool:
        """``attitude_sigma_deg < sigma_deg``; the Gershgorin bound on the largest
        eigenvalue (row sums of |P|) answers most ticks without an eigen-decomposition."""
        limit = (math.radians(sigma_deg) / 2.0) ** 2
        if float(np.abs(self.p[:3, :3]).sum(axis=1).max()) < limit:
            return True
        return self.attitude_sigma_deg < sigma_deg
