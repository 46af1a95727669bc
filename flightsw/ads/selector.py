"""The selector of ADS report §3.5: which estimate the ADS gives out, and when the EKF is
(re)initialised.

* **Primary** (default, §3.5.1): the first deterministic solution initialises the EKF, which
  then gives the attitude. If the EKF has not been converged for 30 minutes, the next
  deterministic solution re-initialises it (in eclipse: as soon as the satellite is back in
  sunlight and one is found). If no deterministic solution comes for 5 minutes (collinear
  vectors, eclipse), the EKF starts from a default attitude instead.
* **Secondary** (§3.5.2): the deterministic solution only, held through gaps (S5.2).
* **Tertiary** (§3.5.3): the EKF only, started from the default attitude.

Every switch is recorded with its time and cause.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flightsw.ads.config import Operation
from flightsw.ads.deterministic import DeterministicEstimator, RateEstimator
from flightsw.ads.ekf import Mekf


@dataclass(frozen=True)
class SelectorConfig:
    operation: Operation = Operation.PRIMARY
    reinitialise_after_s: float = 1800.0  # 30 min not converged (§3.5.1)
    default_after_s: float = 300.0  # 5 min without a deterministic solution (§3.5.1)
    default_attitude: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    deterministic_p0_deg: float = 5.0  # 1σ given to a deterministic initialisation


@dataclass(frozen=True)
class Estimate:
    q: np.ndarray | None  # ECI -> SCB
    w: np.ndarray | None  # rad/s, SCB
    source: str  # "ekf", "deterministic", "held", "none"
    operation: Operation
    ekf_converged: bool
    deterministic_held: bool
    reason: str = ""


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

    def _switch(self, t: float, event: str, cause: str) -> None:
        self.switches.append(Switch(t, event, cause))

    def _init_ekf(self, t: float, q, w, p0_deg: float | None, event: str, cause: str) -> None:
        p0 = None if p0_deg is None else (math.radians(p0_deg) / 2) ** 2
        self.ekf.initialise(np.asarray(q, dtype=float), w, p0)
        self._last_converged = t
        self._reinit_pending = False
        self._switch(t, event, cause)

    def step(
        self,
        t: float,
        dt: float,
        field_body,
        sun_body,
        field_ref,
        sun_ref,
        eclipse: bool,
        torque_body: np.ndarray | None = None,
    ) -> Estimate:
        """One tick with unit vectors (None where unavailable)."""
        c = self.config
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
        det = self.deterministic.update(field_body, sun_body, field_ref, sun_ref)
        w_det = self.rates.update(None if det.held else det.q, dt)

        if c.operation is Operation.SECONDARY:
            source = "none" if det.q is None else ("held" if det.held else "deterministic")
            return Estimate(det.q, w_det, source, c.operation, False, det.held, det.reason)

        if c.operation is Operation.PRIMARY:
            self._primary_switching(t, det, w_det, eclipse)

        if not self.ekf.initialised:
            source = "none" if det.q is None else ("held" if det.held else "deterministic")
            return Estimate(det.q, w_det, source, c.operation, False, det.held, det.reason)

        self.ekf.predict(dt, torque_body)
        self.ekf.update(field_body, field_ref, sun_body, sun_ref)
        converged = self.ekf.converged()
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
            elif t - self._start >= c.default_after_s:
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
            self._init_ekf(
                t,
                det.q,
                w_det,
                c.deterministic_p0_deg,
                "ekf from deterministic",
                "re-initialisation after non-convergence",
            )
