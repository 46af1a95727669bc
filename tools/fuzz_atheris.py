"""Coverage-guided fuzzing of the input boundaries with atheris (``pip install atheris``),
against the oracles of :mod:`tools.fuzz`:

    python -m tools.fuzz_atheris i2c|bridge|dhcs|config|tle -atheris_runs=200000

It starts from valid inputs (a corpus made in a temporary directory) and mutates them
guided by coverage. Any input the oracle refuses (or an exception escaping) stops the run
and is written to a ``crash-…`` file, as libFuzzer does.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import atheris

with atheris.instrument_imports():
    import serial

    from fakes.simbus import SimBus, emulated_board
    from flightsw import config as cfgmod
    from flightsw.adcs_thread import AdcsThread
    from flightsw.pic_client import PicClient
    from flightsw.scheduler import SimulatedClock
    from hal.bridge import BridgeServer
    from tools import fuzz


def _i2c():
    emulator = emulated_board()
    emulator.advance_to(3.0)

    def one(data: bytes) -> None:
        if not data:
            return
        read = None if data[0] & 1 else data[0] >> 2
        fuzz.check_i2c(emulator, data[1:], read)

    return one


def _bridge():
    port = serial.serial_for_url("loop://", timeout=0)
    server = BridgeServer(port, {0x40: fuzz._Slave(emulated_board())})
    return lambda data: fuzz.check_bridge(server, port, data)


def _dhcs():
    clock = SimulatedClock()
    thread = AdcsThread(
        PicClient(SimBus(emulated_board(), clock=clock.now)), utc_now=lambda: 1.0e9 + clock.now()
    )
    return lambda data: fuzz.check_dhcs(thread, data.replace(b"\n", b" "))


def _config():
    return lambda data: fuzz.check_config(data.decode("utf-8", "replace"))


def _tle():
    def one(data: bytes) -> None:
        line1, _, line2 = data.decode("utf-8", "replace").partition("\n")
        fuzz.check_tle(line1, line2)

    return one


TARGETS = {"i2c": _i2c, "bridge": _bridge, "dhcs": _dhcs, "config": _config, "tle": _tle}


def seeds(name: str) -> list[bytes]:
    """Valid inputs to start from (the fuzzer mutates them, guided by coverage)."""
    if name == "i2c":
        return [bytes([flag]) + frame for frame in fuzz.i2c_examples() for flag in (1, 31 << 2)]
    if name == "bridge":
        return fuzz.bridge_examples()
    if name == "dhcs":
        return [json.dumps(body).encode() for body in fuzz.DHCS_EXAMPLES]
    if name == "config":
        return [cfgmod.default_file_text().encode()]
    return ["\n".join(cfgmod.DEFAULT_TLE).encode()]


def main() -> None:
    if len(sys.argv) < 2 or sys.argv[1] not in TARGETS:
        sys.exit(f"usage: python -m tools.fuzz_atheris {'|'.join(TARGETS)} [libFuzzer flags]")
    name = sys.argv.pop(1)
    target = TARGETS[name]()
    corpus = tempfile.mkdtemp(prefix=f"fuzz-{name}-")
    for i, seed in enumerate(seeds(name)):
        Path(corpus, f"seed{i}").write_bytes(seed)
    atheris.Setup([*sys.argv, corpus], target)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
