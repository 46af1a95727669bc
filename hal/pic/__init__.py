"""The emulated PIC16C774 of the attitude board."""

from hal.pic.emulator import PicEmulator

__all__ = ["PicEmulator"]
