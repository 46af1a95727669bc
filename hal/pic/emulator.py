"""The emulated PIC as the OBC sees it: the I²C slave over the register map of table G.1.

The I²C data array of table G.1 (positions 0–44) is the register map: housekeeping at
0–29 (refreshed from the firmware before every read), the reference from the OBC at 30–43,
algONOFF at 44. Frames are checked with :mod:`flightsw.protocol`, the codec the OBC uses.

Bad input (DESIGN §3): a frame with a wrong checksum, an unknown module, a wrong length,
an invalid mode or reserved bits set is rejected whole, changes nothing, and sets error
bit 13. The bit stays set until the next good frame *has been answered*: a good
housekeeping read still reports it, so the OBC learns of the rejected frame, and the bit
clears after that read. An unknown module number is NAKed at once (the PIC knows it from
the first data byte); any other defect shows only at the checksum, so the bytes are ACKed
and the frame dropped.
"""

from __future__ import annotations

from flightsw import protocol as p
from hal.pic.board import AnalogInputs, WheelDrivers
from hal.pic.control import ControlLaw
from hal.pic.firmware import Firmware, FirmwareConfig


class PicEmulator:
    """Emulated attitude-board PIC behind the I²C bus at 7-bit address 0x40.

    ``analog`` is what the board's analog inputs see (``fakes.frontends.SensorFrontEnds``
    in simulations). ``advance_to(t)`` runs the firmware up to time ``t`` (seconds on the
    emulator's own clock); the bus does it before every transaction.
    """

    address = p.PIC_ADDRESS_7BIT

    def __init__(
        self,
        analog: AnalogInputs,
        config: FirmwareConfig | None = None,
        pointing_law: ControlLaw | None = None,
        wheels: WheelDrivers | None = None,
    ) -> None:
        self.firmware = Firmware(analog, config, pointing_law, wheels)
        self.data = bytearray(p.DATA_ARRAY_SIZE)
        self.data[p.ALG_ONOFF_POSITION] = int(self.firmware.alg_onoff)
        self.frames_rejected = 0
        self._resets_seen = 0
        self._published: tuple | None = None  # what positions 0-29 were last encoded from

    @property
    def mode(self) -> p.Mode:
        return self.firmware.mode

    @property
    def error(self) -> p.ErrorFlags:
        return self.firmware.error

    def advance_to(self, t: float) -> None:
        self.firmware.advance_to(t)
        self._clear_after_reset()

    def _clear_after_reset(self) -> None:
        if self.firmware.watchdog_resets != self._resets_seen:
            # A reset clears the PIC's RAM, the data array with it.
            self._resets_seen = self.firmware.watchdog_resets
            self.data[:] = bytes(p.DATA_ARRAY_SIZE)
            self.data[p.ALG_ONOFF_POSITION] = int(self.firmware.alg_onoff)
            self._published = None

    def _publish_housekeeping(self) -> None:
        fw = self.firmware
        key = (int(fw.mode), int(fw.error), *fw.samples.values())
        if key != self._published:  # the OBC reads each second's frame twice, or more
            self.data[0:30] = p.encode_housekeeping_data(fw.housekeeping())
            self._published = key

    def _reject(self) -> None:
        self.frames_rejected += 1
        self.firmware.i2c_error = True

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
            self.firmware.set_mode(command.mode)
            self._clear_after_reset()  # a soft reset clears the data array
        elif isinstance(command, p.SetAlgOnOff):
            self.firmware.alg_onoff = command.value
            self.data[p.ALG_ONOFF_POSITION] = int(command.value)
        else:
            self.firmware.reference = command.reference
            self.data[30:44] = command.raw
        self.firmware.i2c_error = False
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
            self._publish_housekeeping()
            body = bytes(self.data[0:30])
            answer = body + bytes([p.checksum(bytes([module]) + body)])
        else:
            answer = p.encode_alg_onoff_response(self.data[p.ALG_ONOFF_POSITION])
        self.firmware.i2c_error = False  # reported in this answer, cleared after it
        return (answer + b"\xff" * n)[:n]
