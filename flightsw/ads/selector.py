"""The selector of ADS report §3.5: which estimate the ADS gives out, and when the EKF is
(re)initialised.

* **Primary** (default, §3.5.1): the first deterministic solution initialises the EKF, which
  then gives the attitude. If the EKF has not been converged for 30 minutes, the next
  deterministic solution re-initialises it (in eclipse: as soon as the satellite is back in
  sunlight and one is found). If no deterministic solution comes for 5 minutes (collinear
  vectors, eclipse), the EKF starts from a default attitude instead.
* **Secondary** (§3.5.2): the deterministic solution only, held through gaps (S5.2).
* **Tertiary** (§3.5.3): the EKF only, started from the default attitude.

Starting from a default attitude, the filter may be anywhere up to 180° off, which a
magnetometer-only EKF does not always recover from. So a default start is a bank of
filters at the 24 rotations of the cube about the default (one is within 63° of any
attitude); the one whose recent innovations are smallest is flown, and after
``acquisition_s`` it is kept.

Every switch is recorded with its time and cause.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from flightsw.ads.config import Operation
from flightsw.ads.deterministic import DeterministicEstimator, RateEstimator
from flightsw.ads.ekf import Mekf
from flightsw.ads.observations import KnownInputs, Observations
from flightsw.ads.quaternion import angle_between, from_axis_angle, multiply


def _cube_rotations() -> list[np.ndarray]:
    """The 24 proper rotations of a cube (identity first), as quaternions."""
    out: list[np.ndarray] = [np.array([0.0, 0.0, 0.0, 1.0])]
    axes = [np.array(a, dtype=float) for a in ((1, 0, 0), (0, 1, 0), (0, 0, 1))]
    for a in axes:  # 90°, 180°, 270° about the face axes: 9
        for k in (1, 2, 3):
            out.append(from_axis_angle(a, k * math.pi / 2))
    for sx in (1, -1):  # 120°, 240° about the body diagonals: 8
        for sy in (1, -1):
            for k in (1, 2):
                out.append(from_axis_angle(np.array([1.0, sx, sy]), k * 2 * math.pi / 3))
    for edge in ((1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1), (0, 1, 1), (0, 1, -1)):  # 180°: 6
        out.append(from_axis_angle(np.array(edge, dtype=float), math.pi))
    return out


CUBE_ROTATIONS = _cube_rotations()


@dataclass(frozen=True)
class SelectorConfig:
    operation: Operation = Operation.PRIMARY
    reinitialise_after_s: float = 1800.0  # 30 min not converged (§3.5.1)
    default_after_s: float = 300.0  # 5 min without a deterministic solution (§3.5.1)
    default_attitude: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    deterministic_p0_deg: float = 5.0  # 1σ given to a deterministic initialisation
    acquisition_hypotheses: bool = True  # a bank of 24 filters for a default start
    acquisition_s: float = 900.0
    # Each hypothesis is scored by its squared innovations, faded over this time; from
    # acquisition_lead_s on, the best scored one is the one flown (and its estimate given
    # out), and the one flown when acquisition_s is over is kept.
    acquisition_memory_s: float = 300.0
    acquisition_lead_s: float = 120.0
    # ... and it is kept before acquisition_s once it is resolved: the flown filter has
    # converged by its own verdict and every other hypothesis either agrees with it within
    # acquisition_agree_deg or scores acquisition_margin times worse (with the Sun in view
    # within minutes; on the magnetometer alone the wrong ones fit as well and it waits).
    acquisition_agree_deg: float = 10.0
    acquisition_margin: float = 4.0


@dataclass(frozen=True)
class Estimate:
    q: np.ndarray | None  # ECI -> SCB
    w: np.ndarray | None  # rad/s, SCB
    source: str  # "ekf", "deterministic", "held", "none"
    operation: Operation
    ekf_converged: bool
    deterministic_held: bool
    reason: str = ""
    residual_dipole_am2: np.ndarray | None = None  # the EKF's, when it estimates one


@dataclass
class Switch:
    t: float
    event: str
    cause: str


@dataclass
class Selector:
    config: SelectorConfig = field(default_factory=SelectorConfig)
    ekf: Mekf = field(default_factory=Mekf)
    deterministic: DeterministicEstimator = field(default_factory=DeterministicEstimator)
    rates: RateEstimator = field(default_factory=RateEstimator)
    switches: list[Switch] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._start: float | None = None
        self._last_converged: float | None = None
        self._reinit_pending = False
        self._bank: list[Mekf] = []
        # The flown filter's own verdict at the last step, also while the acquisition bank
        # still runs (the estimate's ekf_converged waits for the bank to be decided).
        self.filter_converged = False

    @property
    def believed_attitude(self) -> np.ndarray | None:
        """The one attitude the ADS has now: the filter's once it runs, else the last
        deterministic solution (None before any)."""
        if self.ekf.initialised:
            return self.ekf.q
        return self.deterministic.last

    def _switch(self, t: float, event: str, cause: str) -> None:
        self.switches.append(Switch(t, event, cause))

    def _init_ekf(self, t: float, q, w, p0_deg: float | None, event: str, cause: str) -> None:
        p0 = None if p0_deg is None else (math.radians(p0_deg) / 2) ** 2
        # A default start flies a bank of hypotheses on one torque model (Mekf.acquiring).
        acquiring = p0_deg is None and self.config.acquisition_hypotheses
        self.ekf.initialise(np.asarray(q, dtype=float), w, p0, acquiring=acquiring)
        self._last_converged = t
        self._reinit_pending = False
        self._bank = []
        if acquiring:
            self._bank = [
                self._copy_filter(multiply(r, np.asarray(q, dtype=float)))
                for r in CUBE_ROTATIONS[1:]
            ]
            self._bank_from, self._bank_until = t, t + self.config.acquisition_s
            self._bank_score = [0.0] * (len(self._bank) + 1)
            self._bank_ids = list(range(len(self._bank) + 1))  # which rotation is where
            self._bank_leads = 0
        self._switch(t, event, cause)

    def fall_back(self, t: float, lost: str) -> None:
        """A sensor family is lost (blacklisted or excluded): no deterministic solution can
        come any more, so the operation becomes tertiary (§3.5.3) at once. A running EKF
        goes on with the vector that is left; otherwise it starts from the default."""
        if self.config.operation is Operation.TERTIARY:
            return
        self.config = replace(self.config, operation=Operation.TERTIARY)
        self._start = t if self._start is None else self._start
        self._switch(t, "tertiary operation", f"{lost} lost: no deterministic solution")
        if not self.ekf.initialised:
            self._init_ekf(
                t, self.config.default_attitude, None, None, "ekf from default attitude", lost
            )

    def _copy_filter(self, q) -> Mekf:
        f = Mekf(self.ekf.config, self.ekf.inertia)
        f.initialise(q, acquiring=True)
        return f

    def _run_bank(
        self, t: float, dt: float, observations: Observations, known: KnownInputs
    ) -> None:
        """Advance every hypothesis and score it; fly the most consistent (multiple-model
        estimation: with the Sun in view the right one is clear long before the end, and
        its estimate is given out from then on); at the end of acquisition keep it."""
        c = self.config
        filters, score = [self.ekf, *self._bank], self._bank_score
        keep = 1.0 - min(1.0, dt / c.acquisition_memory_s)
        for i, f in enumerate(filters):
            if i:
                f.step(dt, observations, known)
            score[i] *= keep
            if f.last_innovation_deg is not None:
                score[i] += f.last_innovation_deg**2
        best = int(np.argmin(score))
        if best and t - self._bank_from >= c.acquisition_lead_s:
            filters[0], filters[best] = filters[best], filters[0]
            score[0], score[best] = score[best], score[0]
            ids = self._bank_ids
            ids[0], ids[best] = ids[best], ids[0]
            self.ekf, self._bank = filters[0], filters[1:]
            self._bank_leads += 1
        if t >= self._bank_until or self._resolved(t, filters, score):
            self.ekf.end_acquisition()
            self._bank = []
            self._switch(
                t,
                "acquisition decided",
                f"hypothesis {self._bank_ids[0]} of {len(filters)} had the smallest "
                f"innovations (the lead changed {self._bank_leads} times)",
            )

    def _resolved(self, t: float, filters: list[Mekf], score: list[float]) -> bool:
        """Is the flown hypothesis (first) the answer already? See SelectorConfig."""
        c = self.config
        lead = filters[0]
        if t - self._bank_from < c.acquisition_lead_s or not lead.settled:
            return False
        agree = math.radians(c.acquisition_agree_deg)
        return all(
            other >= c.acquisition_margin * score[0] or angle_between(f.q, lead.q) <= agree
            for f, other in zip(filters[1:], score[1:], strict=True)
        )

    def step(
        self,
        t: float,
        dt: float,
        observations: Observations,
        known: KnownInputs | None = None,
    ) -> Estimate:
        """One tick: the deterministic solution of the observed vectors, and the EKF (and
        its acquisition bank) propagated with the known inputs and corrected by them."""
        c = self.config
        o, known = observations, known or KnownInputs()
        self.filter_converged = False
        if self._start is None:
            self._start = t
            if c.operation is Operation.TERTIARY:
                self._init_ekf(
                    t,
                    c.default_attitude,
                    None,
                    None,
                    "ekf from default attitude",
                    "tertiary operation",
                )
        det = self.deterministic.update(o.field_body, o.sun_body, o.field_ref, o.sun_ref)
        w_det = self.rates.update(None if det.held else det.q, dt)

        if c.operation is Operation.SECONDARY:
            source = "none" if det.q is None else ("held" if det.held else "deterministic")
            return Estimate(det.q, w_det, source, c.operation, False, det.held, det.reason)

        if c.operation is Operation.PRIMARY:
            self._primary_switching(t, det, w_det, o.eclipse)

        if not self.ekf.initialised:
            source = "none" if det.q is None else ("held" if det.held else "deterministic")
            return Estimate(det.q, w_det, source, c.operation, False, det.held, det.reason)

        self.ekf.step(dt, o, known)
        if self.ekf.diverged():
            # Never fly a filter that has left physics: drop it and start again the way
            # the operation starts it (primary: at the next deterministic solution).
            self.ekf.drop()
            self._bank = []
            self._switch(t, "ekf dropped", "filter diverged (non-finite or impossible rate)")
            source = "none" if det.q is None else ("held" if det.held else "deterministic")
            return Estimate(det.q, w_det, source, c.operation, False, det.held, det.reason)
        if self._bank:  # the hypotheses see what the flown filter sees
            self._run_bank(t, dt, o, known)
        self.filter_converged = self.ekf.settled
        converged = self.filter_converged and not self._bank
        if converged:
            self._last_converged = t
        return Estimate(
            self.ekf.q.copy(),
            self.ekf.w.copy(),
            "ekf",
            c.operation,
            converged,
            det.held,
            det.reason,
            self.ekf.residual_dipole_am2,
        )

    def _primary_switching(self, t: float, det, w_det, eclipse: bool) -> None:
        c = self.config
        if not self.ekf.initialised:
            if not det.held:
                self._init_ekf(
                    t,
                    det.q,
                    w_det,
                    c.deterministic_p0_deg,
                    "ekf from deterministic",
                    "first deterministic solution",
                )
            elif self._start is not None and t - self._start >= c.default_after_s:
                self._init_ekf(
                    t,
                    c.default_attitude,
                    None,
                    None,
                    "ekf from default attitude",
                    f"no deterministic solution for {c.default_after_s:.0f} s",
                )
            return
        if self._last_converged is not None and t - self._last_converged >= c.reinitialise_after_s:
            if not self._reinit_pending:
                self._reinit_pending = True
                self._switch(
                    t,
                    "re-initialisation requested",
                    f"EKF not converged for {c.reinitialise_after_s:.0f} s",
                )
        if self._reinit_pending and not eclipse and not det.held:
            # The attitude afresh from the deterministic solution; the rate the filter has
            # tracked (its dynamics and the field's turning), not the solutions' difference,
            # which is noisy by the deterministic error over a second.
            w_kept = (
                self.ekf.w.copy() if self.ekf.initialised and not self.ekf.diverged() else w_det
            )
            self._init_ekf(
                t,
                det.q,
                w_kept,
                c.deterministic_p0_deg,
                "ekf from deterministic",
                "re-initialisation after non-convergence",
            )
