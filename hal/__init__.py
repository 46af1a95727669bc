"""Hardware abstraction: the I²C bus interface, its back ends, and the PIC emulator."""

from hal.bus import BusError, BusNak, BusTimeout, I2CBus, open_bus

__all__ = ["BusError", "BusNak", "BusTimeout", "I2CBus", "open_bus"]
