"""The attitude board's hardware as the PIC firmware drives it (ADS report §5.2–5.6).

The analog world arrives through :class:`AnalogInputs` (volts at the board's inputs; the
sensor models in ``fakes`` implement it). Here are the parts between those volts and the
firmware: two multiplexers, the 12-bit ADC, the set/reset driver of the magnetometer, and
the three H-bridge coil drivers. Each part carries the faults it can suffer, so tests can
break it the way hardware breaks.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from hal.icd import board as hw


class Strap(enum.IntEnum):
    """Magnetisation of the MR film, set by the last strap pulse."""

    RESET = -1
    UNKNOWN = 0
    SET = 1


class AnalogInputs(Protocol):
    """Volts at the board's analog inputs. Each call is ``n`` fresh (noisy) samples."""

    def update(self, t: float) -> None:
        """The firmware starts a second at ``t``: bring the inputs to that instant."""
        ...

    def sun_sensor_volts(self, index: int, n: int) -> np.ndarray:
        """Zero-bias amplifier output of sun sensor ``index`` (0-5)."""
        ...

    def thermistor_volts(self, index: int, n: int) -> np.ndarray:
        """Thermistor divider amplifier output of sensor ``index`` (0-5)."""
        ...

    def reference_volts(self, which: str, n: int) -> np.ndarray:
        """The ``"1v22"`` or ``"2v5"`` reference."""
        ...

    def magnetometer_volts(self, axis: int, strap: Strap, n: int) -> np.ndarray:
        """Instrumentation-amplifier output of magnetometer axis ``axis`` (0 A, 1 B, 2 C)."""
        ...

    def current_sense_volts(self, axis: int, amps: float, n: int) -> np.ndarray:
        """Current-sense amplifier output for coil ``axis`` carrying ``amps``."""
        ...


class Adc:
    """12-bit successive-approximation ADC, 0-5 V. Fault: stuck at one code."""

    def __init__(self) -> None:
        self.stuck_at: int | None = None
        self.conversions = 0

    def convert(self, volts: np.ndarray) -> np.ndarray:
        self.conversions += volts.size
        if self.stuck_at is not None:
            return np.full(volts.shape, float(self.stuck_at))
        return hw.volts_to_counts(volts)

    def oversample_many(self, bursts: list[np.ndarray]) -> list[int]:
        """:meth:`oversample` of several equal-length bursts in one conversion pass."""
        block = np.stack(bursts)
        self.conversions += block.size
        if self.stuck_at is not None:
            return [int(self.stuck_at)] * len(bursts)
        means = hw.volts_to_counts(block).sum(axis=1) / block.shape[1]
        return [math.floor(m + 0.5) for m in means.tolist()]

    def oversample(self, volts: np.ndarray) -> int:
        """Mean of the conversions, rounded to a 12-bit count (16× oversampling, §5.6.1)."""
        self.conversions += volts.size
        if self.stuck_at is not None:
            return int(self.stuck_at)
        if volts.size == 1:  # one conversion (the set/reset samples)
            return int(hw.volts_to_counts(float(volts[0])))
        return math.floor(float(hw.volts_to_counts(volts).sum()) / volts.size + 0.5)


class AnalogMux:
    """One 8-channel analog multiplexer. Fault: dead (every channel reads 0 V)."""

    def __init__(self, name: str, reference: str) -> None:
        self.name = name
        self.reference = reference
        self.dead = False
        self.channel: int | None = None

    def select(self, channel: int) -> None:
        if not 0 <= channel < hw.MUX_CHANNELS:
            raise ValueError(f"{self.name}: channel {channel} outside 0-7")
        self.channel = channel

    def read(self, inputs: AnalogInputs, n: int) -> np.ndarray:
        ch = self.channel
        if ch is None:
            raise RuntimeError(f"{self.name}: read with no channel selected")
        if self.dead or ch == hw.MUX_GROUND_CHANNEL:
            return np.zeros(n)
        if ch == hw.MUX_REFERENCE_CHANNEL:
            return inputs.reference_volts(self.reference, n)
        if self.name == "sun":
            return inputs.sun_sensor_volts(ch, n)
        return inputs.thermistor_volts(ch, n)


class InterlockViolation(Exception):
    """SET and RESET would be high together (the HEXFET pair would conduct through)."""


@dataclass
class SetResetDriver:
    """SET and RESET lines of the magnetometer strap circuit (§5.4.3, §5.6.2).

    A rising SET edge fires a set pulse, a rising RESET edge a reset pulse, each only if the
    pulse capacitor has recharged (500 µs since the last pulse). The two lines must never
    be high together: a command that would do it is refused and raises
    :class:`InterlockViolation`. Fault: ``failed`` (pulses no longer flip the film).
    """

    set_line: bool = False
    reset_line: bool = True  # the idle state after a complete sequence
    strap: Strap = Strap.UNKNOWN
    failed: bool = False
    last_pulse_us: float = -1e12
    trace: list[tuple[float, str]] | None = None
    pulses: int = 0

    def _log(self, t_us: float, event: str) -> None:
        if self.trace is not None:
            self.trace.append((t_us, event))

    def drive(self, line: str, high: bool, t_us: float) -> None:
        other_high = self.reset_line if line == "SET" else self.set_line
        if high and other_high:
            self._log(t_us, f"{line} high REFUSED: other line high")
            raise InterlockViolation(f"{line} high at t={t_us:.0f} us while the other line is high")
        was_high = self.set_line if line == "SET" else self.reset_line
        if line == "SET":
            self.set_line = high
        else:
            self.reset_line = high
        self._log(t_us, f"{line} {'high' if high else 'low'}")
        if high and not was_high:
            self._pulse(Strap.SET if line == "SET" else Strap.RESET, t_us)

    def _pulse(self, polarity: Strap, t_us: float) -> None:
        recharged = t_us - self.last_pulse_us >= hw.SET_RESET_RECHARGE_US
        self.last_pulse_us = t_us
        if recharged and not self.failed:
            self.strap = polarity
            self.pulses += 1
            self._log(t_us, f"{polarity.name} pulse")
        else:
            self._log(t_us, f"{polarity.name} pulse too weak")


# The magnetometer sequence of §5.6.2 as a program: (action, argument). The report prints
# the second half as "RESET high, 10 µs, SET low", which keeps both lines high for 10 µs and
# breaks its own NOTE that they never are; this project mirrors the first half instead
# (SET low, dead time, RESET high), keeping the 10 µs dead time on both edges.
MAGNETOMETER_SEQUENCE: tuple[tuple[str, object], ...] = (
    ("RESET", False),
    ("DELAY", hw.SET_RESET_DEAD_TIME_US),  # save the HEXFET
    ("SET", True),  # set pulse
    ("DELAY", hw.SET_RESET_SETTLE_US),
    ("SAMPLE", Strap.SET),
    ("DELAY", hw.SET_RESET_RECHARGE_US),  # pulse capacitor recharges
    ("SET", False),
    ("DELAY", hw.SET_RESET_DEAD_TIME_US),
    ("RESET", True),  # reset pulse
    ("DELAY", hw.SET_RESET_SETTLE_US),
    ("SAMPLE", Strap.RESET),
)

# The second half exactly as printed in the report; the interlock must catch it.
REPORT_PRINTED_SEQUENCE: tuple[tuple[str, object], ...] = MAGNETOMETER_SEQUENCE[:6] + (
    ("RESET", True),
    ("DELAY", hw.SET_RESET_DEAD_TIME_US),
    ("SET", False),
    ("DELAY", hw.SET_RESET_SETTLE_US),
    ("SAMPLE", Strap.RESET),
)

ADC_CONVERSION_US = 20.0  # one acquisition + conversion of the PIC16C774


@dataclass
class CoilDrivers:
    """Three H-bridges driving the magnetorquers with a signed PWM duty per axis.

    Mean coil current is ``duty · V_supply / R``; a disabled coil (algONOFF) or an open
    coil carries none. ``window`` forces every coil off while the magnetometer samples.
    """

    supply_v: float = hw.COIL_SUPPLY_V
    resistance_ohm: float = hw.COIL_RESISTANCE_OHM
    duty: np.ndarray = field(default_factory=lambda: np.zeros(3))
    enabled: np.ndarray = field(default_factory=lambda: np.ones(3, dtype=bool))
    open_coil: np.ndarray = field(default_factory=lambda: np.zeros(3, dtype=bool))
    window: bool = False

    def command(self, duty: np.ndarray) -> None:
        self.duty = np.minimum(np.maximum(np.asarray(duty, dtype=float), -1.0), 1.0)

    def driven_currents(self) -> np.ndarray:
        """Mean current in each coil while driven (outside the magnetometer window), A."""
        live = self.enabled & ~self.open_coil
        return np.where(live, self.duty * self.supply_v / self.resistance_ohm, 0.0)

    def currents(self) -> np.ndarray:
        """Mean current in each coil now, A."""
        return np.zeros(3) if self.window else self.driven_currents()

    def expected_currents(self) -> np.ndarray:
        """What the firmware expects the coils to carry for its command."""
        return np.where(self.enabled, self.duty * self.supply_v / self.resistance_ohm, 0.0)

    def dipole(self, driven: bool = False) -> np.ndarray:
        """Magnetic dipole of the three coils in SCB, A·m² (coils along SCB X, Y, Z): now,
        or (``driven``) while driven outside the magnetometer window."""
        amps = self.driven_currents() if driven else self.currents()
        return hw.COIL_TURNS * hw.COIL_AREA_M2 * amps


@dataclass
class WheelDrivers:
    """Three reaction-wheel motor drivers along SCB X, Y, Z (the optional wheel board).

    The firmware commands a motor torque per wheel (N·m, limited to ``max_torque_nm``);
    ``tachometer()`` gives the wheels' angular momentum (N·m·s, SCB), measured by whoever
    spins them (the truth world in simulation). A wheel at ``max_momentum_nms`` cannot be
    sped up further: its torque in that direction is cut (wheel saturation).
    """

    tachometer: Callable[[], np.ndarray]
    max_torque_nm: float = 1.0e-4
    max_momentum_nms: float = 1.0e-3
    torque_nm: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def momentum(self) -> np.ndarray:
        return np.asarray(self.tachometer(), dtype=float)

    def command(self, torque_nm: np.ndarray) -> None:
        torque = np.clip(
            np.asarray(torque_nm, dtype=float), -self.max_torque_nm, self.max_torque_nm
        )
        h = self.momentum()
        saturated = (np.abs(h) >= self.max_momentum_nms) & (np.sign(torque) == np.sign(h))
        self.torque_nm = np.where(saturated, 0.0, torque)
