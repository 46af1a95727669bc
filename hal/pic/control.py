"""Control laws the PIC runs once a second, one per mode.

The interface every law implements: :class:`ControlLaw` takes :class:`ControlInputs` (the
field the firmware just measured, the previous one, and the latest reference from the OBC)
and returns the wanted magnetic dipole in SCB, A·m². The firmware saturates it and turns it
into PWM duty. INIT and FS keep the coils off; DT runs :class:`BDot`; PS and CAM run
whatever pointing law the emulator is given (none until the attitude-control work
supplies one).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from flightsw import constants as k
from flightsw.protocol import Reference


@dataclass(frozen=True)
class ControlInputs:
    b_body_t: np.ndarray | None  # field measured this second, SCB, T (None if unusable)
    b_previous_t: np.ndarray | None  # the same one second earlier
    dt_s: float
    reference: Reference | None  # error quaternion and rate from the OBC (module 2)


class ControlLaw(Protocol):
    def dipole(self, inputs: ControlInputs) -> np.ndarray:
        """Wanted dipole in SCB, A·m²."""
        ...


class CoilsOff:
    """INIT and FS: no actuation."""

    def dipole(self, inputs: ControlInputs) -> np.ndarray:
        return np.zeros(3)


@dataclass
class BDot:
    """B-dot detumbling, ``m = −k·dB/dt`` with the derivative from successive samples.

    ``gain`` in A·m² per (T/s); the dipole saturates per axis at ``max_dipole``.
    """

    gain: float = 4.0e4
    max_dipole: float = k.COIL_MAX_DIPOLE_AM2

    def dipole(self, inputs: ControlInputs) -> np.ndarray:
        if inputs.b_body_t is None or inputs.b_previous_t is None or inputs.dt_s <= 0:
            return np.zeros(3)
        b_dot = (inputs.b_body_t - inputs.b_previous_t) / inputs.dt_s
        return np.clip(-self.gain * b_dot, -self.max_dipole, self.max_dipole)


@dataclass
class ConstantDipole:
    """A fixed dipole: for bench tests of the coil chain and as the simplest PS/CAM law."""

    m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def dipole(self, inputs: ControlInputs) -> np.ndarray:
        return np.asarray(self.m, dtype=float)


def dipole_to_duty(m: np.ndarray) -> np.ndarray:
    """PWM duty per coil for dipole ``m`` (A·m²): ``m = n·A·I``, ``I = duty·I_max``."""
    return np.clip(np.asarray(m) / k.COIL_MAX_DIPOLE_AM2, -1.0, 1.0)
