"""The PIC16C774 firmware, one "second" at a time, on its own microsecond clock.

One firmware second (starting at *t₀*):

* ``t₀``: coils off (the magnetometer window opens); sun sensors and thermistors sampled
  through the two multiplexers on shared select lines, 16 conversions per channel
  (§5.6.1), then both references and the ground channels; then the set/reset magnetometer
  sequence of §5.6.2.
* The error vector is computed from what was just observed; the control law of the mode
  gives the coil command.
* ``t₀ + window``: the window closes and the coils are driven with the new command.
* ``t₀ + 0.5 s``: the coil currents are sampled for housekeeping and the coil check.

Error bits (table G.3) and the observation that raises each:

== ===================== ===============================================================
0-2 coil X/Y/Z           commanded (≥ 5 % duty) but less than 25 % of the expected current
3-5 magnetometer A/B/C   a sample at a rail, or set and reset samples identical and
                         unchanged for 5 s (the film's flip must move a live channel)
6/7 multiplexer 1/2      every channel of the mux (sensors, reference, ground) alike
8   set/reset            the SET/RESET interlock tripped, no axis moved between set and
                         reset, or difference mode asked for with the pulses off
9   sun sensor           a reading above what sunlight plus albedo can give, or two
                         opposite faces both brightly lit
10  ADC                  the two references read the same code
11  1.22 V reference     sun mux alive but its reference more than 2 % off
12  2.5 V reference      thermistor mux alive but its reference more than 2 % off
13  I²C                  a rejected frame (kept by the slave until a good frame is answered)
== ===================== ===============================================================

The diagnosis is ordered ADC → multiplexer → reference, so one fault raises one bit.
A watchdog resets the firmware to INIT when its state fails the integrity check (each
state byte is kept with a complemented shadow copy, as SEU mitigation would) or when a
cycle raises.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hal.icd import board as hw
from hal.icd import protocol as p
from hal.pic.board import (
    ADC_CONVERSION_US,
    MAGNETOMETER_SEQUENCE,
    Adc,
    AnalogInputs,
    AnalogMux,
    CoilDrivers,
    InterlockViolation,
    SetResetDriver,
    Strap,
    WheelDrivers,
)
from hal.pic.control import BDot, CoilsOff, ControlInputs, ControlLaw, dipole_to_duty

E = p.ErrorFlags
COIL_BITS = (E.COIL_X, E.COIL_Y, E.COIL_Z)
MAG_BITS = (E.MAG_X, E.MAG_Y, E.MAG_Z)
COIL_MASK = E.COIL_X | E.COIL_Y | E.COIL_Z


@dataclass
class FirmwareConfig:
    init_self_test_s: float = 1.0
    magnetometer_window_s: float = hw.MAGNETOMETER_WINDOW_S  # coils off around the sampling
    current_sample_s: float = 0.5
    reference_tolerance: float = 0.02
    sun_max_counts: int = 3700  # 1.3 mA sun + albedo, with margin, of 4095 at 1.7 mA
    sun_bright_counts: int = 1900  # "brightly lit": ~60 % of a full-sun reading
    mux_alike_counts: int = 3
    mag_rail_margin: int = 2
    mag_stuck_seconds: int = 5
    mag_flip_min_counts: int = 2  # |set − reset| ≤ this on every axis: the strap failed
    coil_min_duty: float = 0.05
    coil_min_current_ratio: float = 0.25
    self_test_duty: float = 0.5
    bdot: BDot = field(default_factory=BDot)


class _Guarded:
    """A state byte with a complemented shadow copy: a single-event upset shows up."""

    def __init__(self, value: int) -> None:
        self.set(value)

    def set(self, value: int) -> None:
        self.value = value & 0xFF
        self.shadow = ~value & 0xFF

    def intact(self) -> bool:
        return self.value == (~self.shadow & 0xFF)


class WatchdogReset(Exception):
    """Raised inside a cycle to make the watchdog reset the firmware."""


class Firmware:
    """The PIC's behaviour behind the I²C slave."""

    def __init__(
        self,
        analog: AnalogInputs,
        config: FirmwareConfig | None = None,
        pointing_law: ControlLaw | None = None,
        wheels: WheelDrivers | None = None,
    ) -> None:
        self.analog = analog
        self.wheels = wheels
        self.config = config or FirmwareConfig()
        self.pointing_law: ControlLaw = pointing_law or CoilsOff()
        self.adc = Adc()
        self.sun_mux = AnalogMux("sun", "1v22")  # multiplexer 1
        self.temp_mux = AnalogMux("temp", "2v5")  # multiplexer 2
        self.set_reset = SetResetDriver()
        self.coils = CoilDrivers()
        self.sequence = MAGNETOMETER_SEQUENCE
        self.watchdog_resets = 0
        self.trace: list[tuple[float, str]] | None = None
        self._time = 0.0
        self._next_second = 0.0
        self._mid_drive_at: float | None = None
        self._window_closes: float | None = None
        self.power_on_reset(0.0)

    # --- state -----------------------------------------------------------------------------

    @property
    def mode(self) -> p.Mode:
        return p.Mode(self._mode.value)

    @mode.setter
    def mode(self, value: p.Mode) -> None:
        self._mode.set(int(value))

    @property
    def alg_onoff(self) -> p.AlgOnOff:
        return p.AlgOnOff(self._alg.value)

    @alg_onoff.setter
    def alg_onoff(self, value: p.AlgOnOff) -> None:
        self._alg.set(int(value))
        self.coils.enabled = np.array([bool(value & (1 << i)) for i in range(3)])

    def power_on_reset(self, t: float) -> None:
        """Power-up or watchdog reset: INIT, default algONOFF, coils off, no reference."""
        self._mode = _Guarded(p.Mode.INIT)
        self._alg = _Guarded(p.ALG_ONOFF_DEFAULT)
        self.alg_onoff = p.ALG_ONOFF_DEFAULT
        self.reference = None
        self.hw_error = E.NONE
        self.i2c_error = False
        self.coils.command(np.zeros(3))
        if self.wheels is not None:
            self.wheels.command(np.zeros(3))
        self._init_until = t + self.config.init_self_test_s
        self._b_previous: np.ndarray | None = None
        self._mag_history: list[list[tuple[int, int]]] = [[], [], []]
        self.samples: dict[str, int] = {name: 0 for name in p.SAMPLE_NAMES}
        for axis in "xyz":
            self.samples[f"current_{axis}"] = hw.ADC_MID
            self.samples[f"mag_{axis}"] = hw.ADC_MID
        self.current_window_counts = [hw.ADC_MID] * 3

    @property
    def reference(self) -> p.Reference | None:
        """The last module-2 reference from the OBC (None after a reset)."""
        return self._reference

    @reference.setter
    def reference(self, value: p.Reference | None) -> None:
        self._reference = value
        self._reference_time = self._time

    def held_reference(self) -> tuple[p.Reference | None, float]:
        """The reference flown and when it came, for :meth:`restore_reference`."""
        return self._reference, self._reference_time

    def restore_reference(self, reference: p.Reference | None, time: float) -> None:
        """Fly again a reference held before (its age counts from when it first came)."""
        self._reference, self._reference_time = reference, time

    @property
    def error(self) -> p.ErrorFlags:
        return self.hw_error | (E.I2C if self.i2c_error else E.NONE)

    def housekeeping(self) -> p.Housekeeping:
        return p.Housekeeping.from_samples(self.mode, self.error, self.samples)

    def set_mode(self, mode: p.Mode) -> None:
        """Module 3. Writing INIT asks for a soft reset (the OBC's reset of a failed PIC)."""
        if mode is p.Mode.INIT:
            self._watchdog_reset("soft reset commanded")
        else:
            self.mode = mode

    def inject_upset(self, variable: str = "mode", bit: int = 0) -> None:
        """Single-event upset: flip one bit of a state byte (not its shadow)."""
        guarded = self._mode if variable == "mode" else self._alg
        guarded.value ^= 1 << bit

    def reset(self, why: str) -> None:
        """A reset from outside the firmware (power glitch, brown-out): as the watchdog's."""
        self._watchdog_reset(why)

    def _watchdog_reset(self, why: str) -> None:
        self.watchdog_resets += 1
        self._log(self._time * 1e6, f"watchdog reset: {why}")
        self.power_on_reset(self._time)

    def _log(self, t_us: float, event: str) -> None:
        if self.trace is not None:
            self.trace.append((t_us, event))

    # --- clock -----------------------------------------------------------------------------

    def advance_to(self, t: float) -> None:
        """Run every firmware event due at or before ``t`` (seconds), in time order."""
        while True:
            events = [(self._next_second, 2, "second")]
            if self._window_closes is not None:
                events.append((self._window_closes, 0, "window"))
            if self._mid_drive_at is not None:
                events.append((self._mid_drive_at, 1, "currents"))
            when, _, what = min(events)
            if when > t:
                break
            self._time = when
            if what == "window":
                self._window_closes = None
                self.coils.window = False
            elif what == "currents":
                self._mid_drive_at = None
                self._sample_coil_currents(when)
            else:
                self._next_second += 1.0
                self._run_second(when)
        self._time = max(self._time, t)

    def coil_dipole(self, t: float) -> np.ndarray:
        """Dipole of the coils at time ``t`` (after running the firmware up to it)."""
        self.advance_to(t)
        return self.coils.dipole()

    def mean_coil_dipole(self, t0: float, t1: float) -> np.ndarray:
        """Mean dipole over ``[t0, t1]`` for a step that ends before the next second
        starts: the command of the second in progress, off while the magnetometer window
        is still open. (The dipole is what acts on the body: its torque is linear in it.)"""
        self.advance_to(t0)
        if t1 <= t0:
            return self.coils.dipole()
        on_from = t0 if self._window_closes is None else max(t0, self._window_closes)
        fraction = max(0.0, t1 - on_from) / (t1 - t0)
        return fraction * self.coils.dipole(driven=True)

    @property
    def next_second(self) -> float:
        """When the next firmware second starts (the coil command changes then)."""
        return self._next_second

    def _run_second(self, t0: float) -> None:
        try:
            if not (self._mode.intact() and self._alg.intact()):
                raise WatchdogReset("state byte failed its shadow check")
            self._second(t0)
        except WatchdogReset as exc:
            self._watchdog_reset(str(exc))
        except Exception as exc:  # noqa: BLE001 - the watchdog catches every firmware crash
            self._watchdog_reset(f"{type(exc).__name__}: {exc}")

    # --- one firmware second ----------------------------------------------------------------

    def _second(self, t0: float) -> None:
        c = self.config
        t_us = t0 * 1e6
        self.analog.update(t0)
        self.coils.window = True
        self._window_closes = t0 + c.magnetometer_window_s
        self.current_window_counts = self._read_current_senses()
        error = E.NONE

        t_us, sun, temp, refs, grounds = self._sample_multiplexers(t_us)
        # Two different references reading one code: the converter, not the inputs.
        adc_bad = refs["1v22"] == refs["2v5"]
        if adc_bad:
            error |= E.ADC
        else:
            error |= self._check_mux(
                sun, refs["1v22"], grounds[0], E.MUX_1, E.REF_1V22, hw.SUN_MUX_REFERENCE_V
            )
            error |= self._check_mux(
                temp, refs["2v5"], grounds[1], E.MUX_2, E.REF_2V5, hw.TEMP_MUX_REFERENCE_V
            )
        for i in range(6):
            self.samples[f"sun_{i + 1}"] = sun[i]
            self.samples[f"temp_{i + 1}"] = temp[i]
        if not error & (E.MUX_1 | E.ADC):
            error |= self._check_sun(sun)

        t_us, mag_counts, mag_error = self._sample_magnetometer(t_us)
        if not adc_bad:  # with the converter broken, the magnetometer cannot be judged
            error |= mag_error
        for axis, name in enumerate("xyz"):
            self.samples[f"mag_{name}"] = mag_counts[axis]

        b_body = None
        if not mag_error & (E.MAG_SET_RESET | E.MAG_X | E.MAG_Y | E.MAG_Z | E.ADC):
            b_mag = hw.counts_to_tesla(mag_counts)
            b_body = hw.MAG_TO_SCB @ b_mag

        mode = self.mode
        if mode is p.Mode.INIT:
            error |= self._self_test_coils()
            if t0 + 1e-9 >= self._init_until:
                self.mode = p.Mode.FS  # transition B
            self.coils.command(np.zeros(3))
        else:
            law: ControlLaw
            if mode is p.Mode.DT:
                law = c.bdot
            elif mode in (p.Mode.PS, p.Mode.CAM):
                law = self.pointing_law
            else:
                law = CoilsOff()
            inputs = ControlInputs(
                b_body,
                self._b_previous,
                1.0,
                self.reference,
                reference_age_s=t0 - self._reference_time,
                wheel_momentum_nms=None if self.wheels is None else self.wheels.momentum(),
                mode=mode,
            )
            act = law.actuate(inputs)
            self.coils.command(dipole_to_duty(act.dipole_am2, 1.0 - c.magnetometer_window_s))
            if self.wheels is not None:
                torque = act.wheel_torque_nm
                self.wheels.command(np.zeros(3) if torque is None else torque)
            self._mid_drive_at = t0 + c.current_sample_s
        if mode is p.Mode.INIT:
            self.hw_error = error  # the self-test gave fresh coil verdicts
        else:
            # A coil verdict holds until the coil is next observed while commanded.
            self.hw_error = error | (self.hw_error & COIL_MASK)
        self._b_previous = b_body

    def _sample_multiplexers(self, t_us: float):
        """§5.6.1: one select code for both muxes; 16 conversions per channel."""
        n = hw.OVERSAMPLING
        bursts = []  # sun 0-5, temp 0-5, then both references, then both grounds
        for x in range(hw.MUX_SENSOR_CHANNELS):
            self.sun_mux.select(x)
            self.temp_mux.select(x)
            bursts.append(self.sun_mux.read(self.analog, n))
            bursts.append(self.temp_mux.read(self.analog, n))
            t_us += 2 * n * ADC_CONVERSION_US
        for channel in (hw.MUX_REFERENCE_CHANNEL, hw.MUX_GROUND_CHANNEL):
            self.sun_mux.select(channel)
            self.temp_mux.select(channel)
            bursts.append(self.sun_mux.read(self.analog, n))
            bursts.append(self.temp_mux.read(self.analog, n))
        t_us += 4 * n * ADC_CONVERSION_US
        counts = self.adc.oversample_many(bursts)
        m = hw.MUX_SENSOR_CHANNELS
        sun, temp = counts[0 : 2 * m : 2], counts[1 : 2 * m : 2]
        refs = {"1v22": counts[2 * m], "2v5": counts[2 * m + 1]}
        grounds = [counts[2 * m + 2], counts[2 * m + 3]]
        self.references = refs
        self._log(t_us, "multiplexers sampled")
        return t_us, sun, temp, refs, grounds

    def _check_mux(self, sensors, ref, ground, mux_bit, ref_bit, nominal_v):
        c = self.config
        values = [*sensors, ref, ground]
        if max(values) - min(values) <= c.mux_alike_counts:
            return mux_bit
        nominal = hw.volts_to_counts(nominal_v)
        if abs(ref - nominal) > c.reference_tolerance * nominal:
            return ref_bit
        return E.NONE

    def _check_sun(self, sun: list[int]) -> p.ErrorFlags:
        c = self.config
        if max(sun) > c.sun_max_counts:
            return E.SUN_SENSOR
        for a, b in ((0, 1), (2, 3), (4, 5)):  # opposite faces
            if sun[a] > c.sun_bright_counts and sun[b] > c.sun_bright_counts:
                return E.SUN_SENSOR
        return E.NONE

    def _sample_magnetometer(self, t_us: float) -> tuple[float, list[int], p.ErrorFlags]:
        """§5.6.2 set/reset sequence; coils are off (inside the window)."""
        c = self.config
        alg = self.alg_onoff
        pulses = bool(alg & p.AlgOnOff.SET_RESET)
        mean_mode = bool(alg & p.AlgOnOff.MAG_MEAN)
        error = E.NONE
        taken: dict[Strap, list[int]] = {}
        phase = 0
        for action, arg in self.sequence:
            if action == "DELAY":
                t_us += float(arg)  # type: ignore[arg-type]
            elif action in ("SET", "RESET"):
                if not pulses:
                    continue
                try:
                    self.set_reset.drive(action, bool(arg), t_us)
                except InterlockViolation:
                    self.set_reset.set_line = self.set_reset.reset_line = False
                    self._log(t_us, "magnetometer sequence aborted: interlock")
                    return t_us, [self.samples[f"mag_{a}"] for a in "xyz"], E.MAG_SET_RESET
            else:
                strap = self.set_reset.strap
                # Mean mode averages 16 conversions in the set phase; difference mode
                # takes one sample per axis and phase, as §5.6.2 does.
                n = hw.OVERSAMPLING if mean_mode and phase == 0 else 1
                taken[Strap.SET if phase == 0 else Strap.RESET] = [
                    self.adc.oversample(self.analog.magnetometer_volts(axis, strap, n))
                    for axis in range(3)
                ]
                phase += 1
                self._log(t_us, f"magnetometer sampled ({'set' if phase == 1 else 'reset'})")
                t_us += 3 * n * ADC_CONVERSION_US
        set_c, reset_c = taken[Strap.SET], taken[Strap.RESET]
        if mean_mode or not pulses:
            # The plain mean at one polarity: field plus whatever offset the bridge has.
            counts = list(set_c)
            if not mean_mode:
                error |= E.MAG_SET_RESET  # difference mode needs the pulses
        else:
            # Eq. 5.4: V_applied = (V_SET − V_RESET)/2, centred on mid-scale.
            counts = [
                int(np.floor(hw.ADC_MID + (s - r) / 2 + 0.5))
                for s, r in zip(set_c, reset_c, strict=True)
            ]
            if all(
                abs(s - r) <= c.mag_flip_min_counts for s, r in zip(set_c, reset_c, strict=True)
            ):
                error |= E.MAG_SET_RESET
        for axis in range(3):
            s, r = set_c[axis], reset_c[axis]
            history = self._mag_history[axis]
            history.append((s, r))
            del history[: -c.mag_stuck_seconds]
            rails = (c.mag_rail_margin, hw.ADC_MAX - c.mag_rail_margin)
            at_rail = min(s, r) < rails[0] or max(s, r) > rails[1]
            stuck = (
                pulses
                and not error & E.MAG_SET_RESET
                and len(history) == c.mag_stuck_seconds
                and len(set(history)) == 1
                and s == r
            )
            if at_rail or stuck:
                error |= MAG_BITS[axis]
        counts = [int(min(max(v, 0), hw.ADC_MAX)) for v in counts]
        return t_us, counts, error

    def _read_current_sense(self, axis: int) -> int:
        amps = float(self.coils.currents()[axis])
        return self.adc.oversample(self.analog.current_sense_volts(axis, amps, hw.OVERSAMPLING))

    def _read_current_senses(self) -> list[int]:
        """All three current-sense channels, X then Y then Z."""
        amps = self.coils.currents()
        return self.adc.oversample_many(
            [self.analog.current_sense_volts(a, float(amps[a]), hw.OVERSAMPLING) for a in range(3)]
        )

    def _measured_amps(self, counts: int) -> float:
        return float(hw.counts_to_amps(counts))

    def _coil_verdict(self, axis: int, measured_counts: int) -> bool | None:
        """True if the coil failed, False if it worked, None if it was not commanded."""
        c = self.config
        expected = float(self.coils.expected_currents()[axis])
        if abs(expected) < c.coil_min_duty * hw.COIL_MAX_CURRENT_A:
            return None
        measured = self._measured_amps(measured_counts)
        return bool(measured * np.sign(expected) < c.coil_min_current_ratio * abs(expected))

    def _sample_coil_currents(self, t: float) -> None:
        error = self.hw_error
        for axis, (name, counts) in enumerate(zip("xyz", self._read_current_senses(), strict=True)):
            self.samples[f"current_{name}"] = counts
            verdict = self._coil_verdict(axis, counts)
            if verdict is True:
                error |= COIL_BITS[axis]
            elif verdict is False:
                error &= ~COIL_BITS[axis]
        self.hw_error = error
        self._log(t * 1e6, "coil currents sampled")

    def _self_test_coils(self) -> p.ErrorFlags:
        """INIT: drive each enabled coil alone at the test duty and check its current."""
        error = E.NONE
        saved_window = self.coils.window
        self.coils.window = False
        for axis in range(3):
            duty = np.zeros(3)
            duty[axis] = self.config.self_test_duty
            self.coils.command(duty)
            if self._coil_verdict(axis, self._read_current_sense(axis)) is True:
                error |= COIL_BITS[axis]
        self.coils.command(np.zeros(3))
        self.coils.window = saved_window
        return error
