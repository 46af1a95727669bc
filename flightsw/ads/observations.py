"""What the estimators are given each tick: what was measured (:class:`Observations`) and
what else is known to act on the body (:class:`KnownInputs`). The ADS builds them once; the
selector and every filter of its bank read the same records."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Observations:
    """Unit vectors measured in SCB (None where unavailable) beside their references in ECI."""

    field_body: np.ndarray | None
    field_ref: np.ndarray
    sun_body: np.ndarray | None
    sun_ref: np.ndarray | None  # None when neither a sun vector nor partial components exist
    eclipse: bool
    field_body_t: np.ndarray | None = None  # the measured field, T (the dipole's torque)
    # With a sun sensor missing: the sun components the sensors do measure (units of full
    # sun, nan where unknown), for an acquisition hypothesis to use instead of a rebuilt vector.
    sun_partial: np.ndarray | None = None
    # What the albedo correction may have left in the sun vector, 1σ rad, beside the sun
    # pair's own error: the Earth's reflectivity is known to a fraction only (clouds), so
    # the error is as large as the predicted albedo's share of the vector, and correlated.
    sun_albedo_sigma_rad: float = 0.0


@dataclass(frozen=True)
class KnownInputs:
    """What acts on the body over the interval and is known: the torque of the coils,
    wheels, gravity gradient and solar pressure about the centre of mass ground measured
    (N·m, SCB), and the solar pressure's force (N, SCB) whose torque a centre-of-mass error
    changes; and the coils' torque alone (part of the first), whose gain error the model
    does not know."""

    torque_body_nm: np.ndarray | None = None
    surface_force_n: np.ndarray | None = None
    coil_torque_nm: np.ndarray | None = None
