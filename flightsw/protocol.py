"""The Appendix G codec under its public name (DESIGN §7): it lives in :mod:`hal.icd.protocol`,
beneath the flight software, because the PIC's side speaks it too."""

from hal.icd.protocol import *  # noqa: F403
from hal.icd.protocol import __all__  # noqa: F401
