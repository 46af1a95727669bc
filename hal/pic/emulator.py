"""The emulated PIC as the OBC sees it: the I²C slave over the register map of table G.1.

The I²C data array of table G.1 (positions 0–44) is the register map: housekeeping at
0–29 (refreshed from the firmware before every read), the reference from the OBC at 30–43,
algONOFF at 44. Frames are checked with :mod:`hal.icd.protocol`, the codec the OBC uses.

Bad input (DESIGN §3): a frame with a wrong checksum, an unknown module, a wrong length,
an invalid mode or reserved bits set is rejected whole, changes nothing, and sets error
bit 13. An unknown module number is NAKed at once (the PIC knows it from the first data
byte); any other defect shows only at the checksum, so the bytes are ACKed and the frame
dropped. The bit stays set until it has gone out in two housekeeping answers, the only
frames that carry it: a good write or an algONOFF read leaves it set, and the OBC, which
reads every housekeeping frame twice to confirm it, still learns of the rejection when
one of the two answers is lost on the bus.

Repetition of the reference (appendix A.1.2). The checksum misses compensating 2-bit
errors, and a write carries no answer, so the OBC sends each reference twice in a row
(:meth:`flightsw.pic_client.PicClient.set_reference`) and the PIC compares: a module-2
frame is flown when it opens a run of writes (after a read, or after a mode or algONOFF
write), or when it equals the module-2 frame just before it. A module-2 frame next to a
different one, or next to a rejected write, is not flown, nor is the one before it: the
reference held before the run is restored and bit 13 set, so the OBC learns of it in the
next housekeeping frame and sends the next reference a second later. An OBC that writes
each reference once never makes a run of two, so it is served as before.
"""

from __future__ import annotations

from hal.icd import protocol as p
from hal.pic.board import AnalogInputs, WheelDrivers
from hal.pic.control import ControlLaw
from hal.pic.firmware import Firmware, FirmwareConfig

I2C_ERROR_REPORTS = 2  # housekeeping answers that carry error bit 13 before it clears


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
        self.reference_pairs_rejected = 0
        self._i2c_reports_left = 0
        # The run of writes under way: the last module-2 frame accepted in it, "rejected"
        # after a rejected write, None at its start; and what was flown before the run.
        # None, the raw reference flown, "rejected", or ("candidate", raw) after a rejection.
        self._run_last: bytes | str | tuple[str, bytes] | None = None
        self._held_before_run: tuple[p.Reference | None, float, bytes] | None = None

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
            self._run_last = None

    def _publish_housekeeping(self) -> None:
        fw = self.firmware
        key = (int(fw.mode), int(fw.error), *fw.samples.values())
        if key != self._published:  # the OBC reads each second's frame twice, or more
            self.data[0:30] = p.encode_housekeeping_data(fw.housekeeping())
            self._published = key

    def _reject(self) -> None:
        self.frames_rejected += 1
        self.firmware.i2c_error = True
        self._i2c_reports_left = I2C_ERROR_REPORTS

    def _rejected_write(self) -> None:
        self._reject()
        if self._run_last is None:
            self._hold()
        elif isinstance(self._run_last, bytes):  # the reference just flown may be the bad one
            self._restore_held_reference()
        self._run_last = "rejected"

    def _hold(self) -> None:
        self._held_before_run = (*self.firmware.held_reference(), bytes(self.data[30:44]))

    def _restore_held_reference(self) -> None:
        self.reference_pairs_rejected += 1
        assert self._held_before_run is not None  # held when the run opened
        reference, since, data = self._held_before_run
        self.firmware.restore_reference(reference, since)
        self.data[30:44] = data

    def _reference_write(self, command: p.SetReference) -> None:
        last = self._run_last
        if last == "rejected":  # perhaps the copy of a rejected one: wait for its own copy
            self._run_last = ("candidate", command.raw)
            return
        if isinstance(last, bytes) and last == command.raw:
            return  # the repetition agrees with what is flown
        if isinstance(last, bytes) or (isinstance(last, tuple) and last[1] != command.raw):
            if isinstance(last, bytes):  # two different references: neither is flown
                self._restore_held_reference()
            self._reject()
            self._run_last = "rejected"
            return
        if last is None:  # the run opens: fly it, remember what it replaces
            self._hold()
        self.firmware.reference = command.reference
        self.data[30:44] = command.raw
        self._run_last = command.raw

    def i2c_write(self, data: bytes) -> bool:
        """Master write cycle. Returns False for a NAK."""
        try:
            command = p.parse_write(data)
        except p.UnknownModuleError:
            self._rejected_write()
            return False
        except p.ProtocolError:
            self._rejected_write()
            return True
        if isinstance(command, p.SetReference):
            self._reference_write(command)
            return True
        if isinstance(command, p.SetMode):
            self.firmware.set_mode(command.mode)
            self._clear_after_reset()  # a soft reset clears the data array
        else:
            self.firmware.alg_onoff = command.value
            self.data[p.ALG_ONOFF_POSITION] = int(command.value)
        self._run_last = None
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
            if self.firmware.i2c_error:  # reported in this answer
                self._i2c_reports_left -= 1
                if self._i2c_reports_left <= 0:
                    self.firmware.i2c_error = False
        else:
            answer = p.encode_alg_onoff_response(self.data[p.ALG_ONOFF_POSITION])
        self._run_last = None
        return (answer + b"\xff" * n)[:n]
