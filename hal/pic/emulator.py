"""The PIC's I²C slave and register map (table G.1), as the OBC sees it over the bus.

The I²C data array of table G.1 (positions 0–44) is the register map: housekeeping at
0–29, the reference from the OBC at 30–43, algONOFF at 44. Frames are checked with
:mod:`flightsw.protocol`, the same codec the OBC uses.

Bad input (DESIGN §3): a frame with a wrong checksum, an unknown module, a wrong length or
reserved bits set is rejected whole, changes nothing, and sets error bit 13. The bit stays
set until the next good frame *has been answered*: a good housekeeping read still reports
it, so the OBC learns of the rejected frame, and the bit clears after that read.
An unknown module number is NAKed at once (the PIC knows it from the first data byte);
any other defect only shows at the checksum, so the bytes are ACKed and the frame dropped.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

from flightsw import protocol as p

# A quiet, plausible board: mid-scale magnetometer, some sunlight, no coil current,
# thermistors near room temperature. Replaced by the analog front ends when present.
DEFAULT_SAMPLES: dict[str, int] = {
    "mag_x": 2148, "mag_y": 1990, "mag_z": 2260,
    "sun_1": 1800, "sun_2": 40, "sun_3": 900, "sun_4": 35, "sun_5": 1200, "sun_6": 30,
    "current_x": 2048, "current_y": 2048, "current_z": 2048,
    "temp_1": 2100, "temp_2": 2080, "temp_3": 2110, "temp_4": 2095, "temp_5": 2070, "temp_6": 2090,
}  # fmt: skip

INIT_SELF_TEST_S = 1.0  # INIT checks references and coils during its first second

SampleSource = Callable[[float], Mapping[str, int]]


class PicEmulator:
    """Emulated attitude-board PIC behind the I²C bus at 7-bit address 0x40.

    ``sample_source(t)`` returns the 18 raw samples of one firmware second; without one the
    board serves :data:`DEFAULT_SAMPLES`. ``advance_to(t)`` runs the firmware's seconds up
    to time ``t`` (seconds on the emulator's own clock).
    """

    address = p.PIC_ADDRESS_7BIT

    def __init__(self, sample_source: SampleSource | None = None) -> None:
        self.sample_source = sample_source
        self.data = bytearray(p.DATA_ARRAY_SIZE)
        self.frames_rejected = 0
        self._time = 0.0
        self._next_second = 0.0
        self.power_on_reset()

    # --- firmware state -------------------------------------------------------------------

    def power_on_reset(self) -> None:
        """Power-up or watchdog reset: INIT mode, default algONOFF, no reference."""
        self.mode = p.Mode.INIT
        self.error = p.ErrorFlags.NONE
        self.alg_onoff = p.ALG_ONOFF_DEFAULT
        self.reference: p.Reference | None = None
        self.data[:] = bytes(p.DATA_ARRAY_SIZE)
        self.data[p.ALG_ONOFF_POSITION] = int(self.alg_onoff)
        self._samples = dict(DEFAULT_SAMPLES)
        self._init_until = self._time + INIT_SELF_TEST_S
        self._publish_housekeeping()

    def advance_to(self, t: float) -> None:
        """Run every firmware second whose start lies at or before ``t``."""
        if t < self._time:
            return
        self._time = t
        while self._next_second <= t:
            self._firmware_second(self._next_second)
            self._next_second += 1.0

    def _firmware_second(self, t: float) -> None:
        if self.sample_source is not None:
            self._samples = dict(self.sample_source(t))
        if self.mode is p.Mode.INIT and t >= self._init_until:
            self.mode = p.Mode.FS  # transition B: INIT → FS by itself
        self._publish_housekeeping()

    def _publish_housekeeping(self) -> None:
        hk = p.Housekeeping.from_samples(self.mode, self.error, self._samples)
        self.data[0:30] = p.encode_housekeeping_data(hk)

    # --- I²C slave --------------------------------------------------------------------------

    def _reject(self) -> None:
        self.frames_rejected += 1
        self.error |= p.ErrorFlags.I2C
        self._publish_housekeeping()

    def _good_frame_answered(self) -> None:
        if self.error & p.ErrorFlags.I2C:
            self.error &= ~p.ErrorFlags.I2C
            self._publish_housekeeping()

    def i2c_write(self, data: bytes) -> bool:
        """Master write cycle. Returns False for a NAK."""
        try:
            command = p.parse_write(data)
        except p.UnknownModuleError:
            self._reject()
            return False
        except p.ProtocolError:
            self._reject()
            return True
        if isinstance(command, p.SetMode):
            self.mode = command.mode
        elif isinstance(command, p.SetAlgOnOff):
            self.alg_onoff = command.value
            self.data[p.ALG_ONOFF_POSITION] = int(command.value)
        else:
            self.reference = command.reference
            self.data[30:44] = command.raw
        self._good_frame_answered()
        self._publish_housekeeping()
        return True

    def i2c_write_read(self, data: bytes, n: int) -> bytes | None:
        """Master read cycle. Returns the ``n`` bytes clocked out, or None for a NAK.

        A master that reads more than the module holds gets 0xFF (the released bus)."""
        try:
            module = p.parse_read_request(data)
        except p.ProtocolError:
            self._reject()
            return None
        if module is p.Module.HOUSEKEEPING:
            body = bytes(self.data[0:30])
            answer = body + bytes([p.checksum(bytes([module]) + body)])
        else:
            answer = p.encode_alg_onoff_response(self.data[p.ALG_ONOFF_POSITION])
        self._good_frame_answered()
        return (answer + b"\xff" * n)[:n]
