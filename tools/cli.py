"""The ``adcs`` command.

``adcs run`` is the flight software; the other subcommands are the tools around it. This
module may import everything (flight software, HAL, fakes); the flight software imports
none of the tools.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text}")
    return value


def cmd_run(args: argparse.Namespace) -> int:
    from flightsw.adcs_thread import AdcsThread
    from flightsw.pic_client import PicClient
    from flightsw.scheduler import MonotonicClock, PeriodicScheduler, ScaledClock
    from hal.bus import BusUrlError, open_bus

    clock = ScaledClock(args.speed) if args.speed != 1 else MonotonicClock()
    origin = clock.now()
    utc_origin = time.time()
    try:
        bus = open_bus(args.bus, clock=lambda: clock.now() - origin)
    except (BusUrlError, OSError) as exc:
        print(f"adcs run: cannot open bus {args.bus}: {exc}", file=sys.stderr)
        return 2
    pic = PicClient(bus)
    thread = AdcsThread(pic, utc_now=lambda: utc_origin + (clock.now() - origin), out=sys.stdout)
    scheduler = PeriodicScheduler(clock, period=1.0)
    signal.signal(signal.SIGTERM, lambda *_: scheduler.stop())
    try:
        stats = scheduler.run(thread.tick, duration=args.duration)
    except KeyboardInterrupt:
        stats = scheduler.stats
    finally:
        bus.close()
    c = pic.counters
    print(
        f"adcs run: {stats.ticks} ticks, {stats.overruns} overruns, {stats.missed} missed; "
        f"bus: {c.transactions} transactions, {c.checksum_errors} checksum errors, "
        f"{c.frame_errors} frame errors, {c.bus_errors} bus errors, {c.failures} failures"
    )
    return 0


def cmd_pic_emulator(args: argparse.Namespace) -> int:
    import serial

    from fakes.simbus import emulated_board
    from hal.bridge import BridgeServer

    try:
        port = serial.Serial(args.serial, baudrate=args.baud, timeout=0.01)
    except (serial.SerialException, OSError) as exc:
        print(f"adcs pic-emulator: cannot open {args.serial}: {exc}", file=sys.stderr)
        return 2
    emulator = emulated_board(args.seed)
    origin = time.monotonic()
    device = emulator if args.log_frames is None else _FrameLog(emulator, args.log_frames)
    server = BridgeServer(
        port,
        {emulator.address: device},
        on_idle=lambda: emulator.advance_to(time.monotonic() - origin),
    )
    signal.signal(signal.SIGTERM, lambda *_: server.stop())
    print(f"adcs pic-emulator: serving the emulated PIC on {args.serial}", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        port.close()
    c = server.counters
    print(
        f"adcs pic-emulator: {c.frames_ok} frames, {c.rejected} rejected "
        f"({c.crc_errors} CRC, {c.cobs_errors} COBS, {c.oversize} oversize, {c.runts} runts)",
        flush=True,
    )
    return 0


def cmd_sim(args: argparse.Namespace) -> int:
    import json

    from tools.sim import SCENARIOS

    scenario = SCENARIOS[args.scenario]
    try:
        result = scenario(args)
    except ModuleNotFoundError as exc:
        print(
            f"adcs sim: the simulation needs the 'sim' extra ({exc.name} is missing): "
            "pip install 'aau-adcs[sim]'",
            file=sys.stderr,
        )
        return 2
    series = result.pop("series", None)
    if args.plot:
        if series is None:
            print(f"adcs sim: {args.scenario} has no time series to plot", file=sys.stderr)
        else:
            from tools.sim.plot import plot_attitude

            plot_attitude(series, result, args.plot)
    text = json.dumps(result, indent=2)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    print(text)
    return 0


class _FrameLog:
    """Wraps the emulated PIC and appends every answer it clocks out to a file, as hex."""

    def __init__(self, device, path: str) -> None:
        self.device = device
        self.file = open(path, "a", buffering=1)  # noqa: SIM115 - lives as long as the server

    def i2c_write(self, data: bytes) -> bool:
        return self.device.i2c_write(data)

    def i2c_write_read(self, data: bytes, n: int) -> bytes | None:
        answer = self.device.i2c_write_read(data, n)
        if answer is not None:
            self.file.write(answer.hex() + "\n")
        return answer


def _not_yet(name: str):
    def handler(args: argparse.Namespace) -> int:
        print(f"adcs {name}: not implemented yet in this version", file=sys.stderr)
        return 2

    return handler


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="adcs",
        description="ADCS flight software for the AAU CubeSat: flight software, PIC emulator "
        "and simulations.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)

    run = sub.add_parser("run", help="run the flight software (the OBC ADCS thread at 1 Hz)")
    run.add_argument(
        "--bus",
        default="sim://",
        help="I2C back end: sim:// (built-in emulated board), i2c:///dev/i2c-N, "
        "serial://PORT?baud=B (default: %(default)s)",
    )
    run.add_argument(
        "--duration", type=_positive_float, default=None, help="seconds to run (default: forever)"
    )
    run.add_argument(
        "--speed",
        type=_positive_float,
        default=1.0,
        help="run the clock this many times faster than real time (default: %(default)s)",
    )
    run.set_defaults(handler=cmd_run)

    emu = sub.add_parser(
        "pic-emulator", help="serve the emulated attitude-board PIC over a serial bridge (HIL)"
    )
    emu.add_argument("--serial", required=True, metavar="PORT", help="serial port to serve on")
    emu.add_argument("--baud", type=int, default=115200, help="baud rate (default: %(default)s)")
    emu.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default: %(default)s)")
    emu.add_argument(
        "--log-frames", metavar="PATH", help="append every answer sent to the OBC to PATH, as hex"
    )
    emu.set_defaults(handler=cmd_pic_emulator)

    from tools.sim import SCENARIOS

    sim = sub.add_parser(
        "sim",
        help="software-in-the-loop simulation: truth world, emulated PIC, flight software",
        description="Scenarios: " + ", ".join(SCENARIOS),
    )
    sim.add_argument("scenario", choices=sorted(SCENARIOS), help="test specification to run")
    sim.add_argument(
        "--duration", type=_positive_float, help="simulated seconds (default: the scenario's own)"
    )
    sim.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    sim.add_argument("--json", metavar="PATH", help="also write the result to PATH")
    sim.add_argument(
        "--clouds",
        type=float,
        default=0.0,
        help="± cloud variation of the truth albedo (default: %(default)s)",
    )
    sim.add_argument(
        "--raan-deg", type=float, help="right ascension of the node (default: the scenario's)"
    )
    sim.add_argument(
        "--onboard-igrf-degree",
        type=int,
        default=4,
        choices=range(1, 14),
        metavar="N",
        help="on-board IGRF degree (default: %(default)s, table 11.1)",
    )
    sim.add_argument(
        "--truth-igrf-degree",
        type=int,
        default=10,
        choices=range(1, 14),
        metavar="N",
        help="truth IGRF degree (default: %(default)s, table 11.1)",
    )
    sim.add_argument("--plot", metavar="PATH.png", help="draw the errors against time")
    sim.set_defaults(handler=cmd_sim)

    for name, text in (
        ("formation", "formation-flying simulation (differential drag)"),
        ("hk", "read and plot stored housekeeping"),
        ("cmd", "send DHCS commands to a running 'adcs run'"),
    ):
        p = sub.add_parser(name, help=f"{text} (not implemented yet)")
        p.set_defaults(handler=_not_yet(name))
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
