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

# Sensors by kind and how many (numbered from 1, as the reports name them: sun1 … sun6).
from flightsw.ads.config import SENSOR_COUNTS  # noqa: E402  (no numpy: the command starts fast)


def _default_socket() -> str:
    import os

    from flightsw.dhcs import DEFAULT_SOCKET

    return os.environ.get("ADCS_SOCKET", DEFAULT_SOCKET)


def _drag_density(text: str) -> float:
    """A density the flight software's ``[ads]`` takes (its own bounds, one source)."""
    from flightsw.ads.config import ConfigError, ProcessingConfig

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    try:
        ProcessingConfig(drag_density_kg_m3=value)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return value


def _setting(section: str, text: str) -> tuple[str, object]:
    """``NAME=VALUE``: one setting of the flight software's ``[section]``
    (docs/configuration.md), the value in TOML, checked by the upload path
    (:func:`flightsw.config.with_value`)."""
    from flightsw.config import AdcsConfig, ConfigError, with_value

    name, sep, raw = text.partition("=")
    name = name.strip()
    if not sep or not name:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected NAME=VALUE, NAME a [{section}] setting"
        )
    try:
        uploaded = with_value(AdcsConfig(), f"{section}.{name}", raw.strip())
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(f"{text!r}: {exc}") from None
    setting = name.partition(".")[0]  # blacklist.sun sets the blacklist
    return setting, getattr(getattr(uploaded, section), setting)


def _ads_setting(text: str) -> tuple[str, object]:
    return _setting("ads", text)


def _control_setting(text: str) -> tuple[str, object]:
    setting = _setting("control", text)
    if setting[0] == "actuator":  # the board's law must be the same: one option sets both
        raise argparse.ArgumentTypeError(f"{text!r}: the actuator is --wheels, not --control")
    return setting


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a positive finite number, got {text}")
    return value


def utc_time(text: str) -> float:
    """A time argument: Unix seconds, or ISO 8601 (``2026-06-21T12:45:00Z``; without a zone,
    UTC), as Unix seconds."""
    from datetime import UTC, datetime

    try:
        return float(text)
    except ValueError:
        pass
    try:
        when = datetime.fromisoformat(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is neither Unix seconds nor an ISO 8601 time (e.g. 2026-06-21T12:45:00Z)"
        ) from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return when.timestamp()


def utc_iso(unix_time: float) -> str:
    from flightsw.telemetry import utc_iso as as_iso

    return as_iso(unix_time)


def _missing_extra(command: str, modules: dict[str, str], what: str = "") -> bool:
    """Say which extra to install, before any work, when one of ``modules`` (module ->
    extra) is missing (True: refused); ``what`` names the option that needs it."""
    import importlib.util

    for module, extra in modules.items():
        if importlib.util.find_spec(module) is None:
            need = (
                f"{what} needs {module} (the '{extra}' extra)"
                if what
                else f"needs the '{extra}' extra ({module} is missing)"
            )
            print(
                f"adcs {command}: {need}: pip install 'aau-adcs[{extra}]'",
                file=sys.stderr,
            )
            return True
    return False


def _needs_matplotlib(command: str, path: str | None) -> bool:
    """``--plot`` asked for without matplotlib: said before any work (True: refused)."""
    return bool(path) and _missing_extra(command, {"matplotlib": "sim"}, "--plot")


def _fraction(text: str) -> float:
    value = _positive_float(text)
    if value > 1:
        raise argparse.ArgumentTypeError(f"expected a fraction in (0, 1], got {text}")
    return value


def _fault_spec(text: str) -> str:
    from fakes.faults import FaultSpec, FaultSpecError

    try:
        FaultSpec.parse(text)
    except FaultSpecError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


def cmd_run(args: argparse.Namespace) -> int:
    if args.print_default_config:
        from flightsw.config import default_file_text

        sys.stdout.write(default_file_text())
        return 0
    from flightsw.app import RunOptions, run

    return run(
        RunOptions(
            bus=args.bus,
            config=args.config,
            db=args.db,
            socket=args.socket,
            state_dir=args.state_dir,
            duration=args.duration,
            speed=args.speed,
            simulated_clock=args.simulated_clock,
            quiet=args.quiet,
            utc_start=args.utc_start,
            operator_users=tuple(args.operator_user),
            operator_groups=tuple(args.operator_group),
            tm=args.tm,
            tc=args.tc,
        )
    )


def cmd_cmd(args: argparse.Namespace) -> int:
    import json

    from flightsw.dhcs import ClientError, send

    body: dict = {"cmd": args.action.replace("-", "_")}
    a = args.action
    if a == "mode":
        body["mode"] = args.mode
    elif a == "config":
        if args.op == "get":
            body = {"cmd": "config_get", "key": args.key}
        else:
            if args.value is None:
                print("adcs cmd config set: KEY VALUE needed", file=sys.stderr)
                return 2
            body = {"cmd": "config_set", "key": args.key, "value": args.value}
    elif a == "tle":
        try:
            lines = [x for x in open(args.file).read().splitlines() if x.strip()]
        except OSError as exc:
            print(f"adcs cmd tle upload: {exc}", file=sys.stderr)
            return 2
        lines = [x for x in lines if x[:2] in ("1 ", "2 ")]
        if len(lines) != 2:
            print("adcs cmd tle upload: the file must hold lines 1 and 2 of a TLE", file=sys.stderr)
            return 2
        body = {"cmd": "tle_upload", "line1": lines[0], "line2": lines[1]}
    elif a == "blacklist":
        count = SENSOR_COUNTS[args.kind]
        if not 1 <= args.number <= count:
            print(
                f"adcs cmd blacklist: {args.kind} sensors are numbered 1-{count} "
                f"(as housekeeping names them, {args.kind}1…{args.kind}{count}), got {args.number}",
                file=sys.stderr,
            )
            return 2
        body.update(kind=args.kind, index=args.number - 1, off=args.off)  # the request: 0-based
    elif a == "panels":
        body["values"] = args.values
    elif a == "hk":
        if args.op == "latest":
            body = {"cmd": "hk_latest"}
        elif args.t0 is None or args.t1 is None:
            print("adcs cmd hk range: T0 and T1 (UTC: Unix s or ISO 8601) needed", file=sys.stderr)
            return 2
        else:
            body = {"cmd": "hk_range", "t0": args.t0, "t1": args.t1}
            if args.limit is not None:
                body["limit"] = args.limit
            if args.after_id is not None:
                body["after_id"] = args.after_id
    elif a == "plan":
        if args.op == "list":
            body = {"cmd": "plan_list"}
        elif args.op == "delete":
            if args.start is None or args.start != int(args.start):
                print("adcs cmd plan delete: the entry's ID needed", file=sys.stderr)
                return 2
            body = {"cmd": "plan_delete", "id": int(args.start)}
        elif None in (args.start, args.end, args.lat, args.lon):
            print("adcs cmd plan add: START END LAT LON needed", file=sys.stderr)
            return 2
        else:
            body = {
                "cmd": "plan_add",
                "start": args.start,
                "end": args.end,
                "lat": args.lat,
                "lon": args.lon,
            }
    try:
        reply = send(args.socket, body)
    except ClientError as exc:
        print(json.dumps({"ok": False, "error": str(exc)}))
        return 1
    print(json.dumps(reply))
    return 0 if reply.get("ok") else 1


def cmd_hk(args: argparse.Namespace) -> int:
    import json
    import os

    if not os.path.exists(args.db):
        print(f"adcs hk: no database at {args.db}", file=sys.stderr)
        return 2
    if _needs_matplotlib("hk", args.plot):
        return 2
    from flightsw.hkstore import HousekeepingReader, StorageError

    try:
        rows = HousekeepingReader(args.db).query(args.since, args.until, limit=args.limit)
    except StorageError as exc:
        print(f"adcs hk: {exc}", file=sys.stderr)
        return 2
    if len(rows) >= args.limit:
        print(
            f"adcs hk: stopped at --limit {args.limit} records; there may be more "
            f"(from {utc_iso(rows[-1].t)}: --since {rows[-1].t + 1e-3:.3f})",
            file=sys.stderr,
        )
    if args.packets:
        written = write_packets(rows, args.packets)
        print(
            f"adcs hk: {written} packets of {len(rows)} records in {args.packets}", file=sys.stderr
        )
    if args.plot:
        from tools.hkplot import plot_housekeeping

        plot_housekeeping(rows, args.plot, args.db)
    if args.json:
        from flightsw.telemetry import engineering

        for r in rows:
            record = r.to_json() | {"utc": utc_iso(r.t), "engineering": engineering(r.samples)}
            print(json.dumps(record))
    elif not args.packets:
        for r in rows:
            q = "-" if r.q is None else "[" + ", ".join(f"{x:+.3f}" for x in r.q) + "]"
            print(
                f"{utc_iso(r.t)} tick={r.tick} mode={r.mode} pic={r.pic_mode} "
                f"error=0x{(r.error or 0):04X} q={q}"
            )
    return 0


def write_packets(rows, path: str) -> int:
    """Stored records as the packets the ground link sends of them, one after another."""
    from flightsw.ground.service import GroundService

    packets: list[bytes] = []
    ground = GroundService(packets.append, lambda body: {"ok": False}, lambda: 0.0)
    with open(path, "wb") as f:
        for r in rows:
            ground.tick(r)
            f.write(b"".join(packets))
            packets.clear()
    return ground.counts["tm"]


def cmd_xtce(args: argparse.Namespace) -> int:
    from flightsw.ground import xtce_text

    sys.stdout.write(xtce_text())
    return 0


class _WorldBoard:
    """The emulated board in the truth world, served over the bridge: each request steps
    the world to the board's clock first (as ``sim://`` does in one process); the clock
    starts at the first request, so the OBC on the far side and the world start together.
    ``truth_log``: a JSON line per simulated second of the truth (UTC, attitude, rate)."""

    def __init__(self, args: argparse.Namespace) -> None:
        from fakes.simbus import world_bus
        from flightsw.ads.models.orbit import tle_epoch_unix
        from flightsw.config import DEFAULT_TLE

        tle = DEFAULT_TLE if args.tle is None else _read_tle(args.tle)
        self.start = tle_epoch_unix(tle[0]) if args.utc_start is None else args.utc_start
        self.speed = args.speed
        self.origin: float | None = None
        self.bus = world_bus(tle, self.start, self.clock, args.seed, args.rate, args.world)
        self.address = self.bus.emulator.address
        self.truth_log = open(args.truth_log, "a", buffering=1) if args.truth_log else None  # noqa: SIM115
        self._logged = -1

    def clock(self) -> float:
        if self.origin is None:
            return 0.0
        return (time.monotonic() - self.origin) * self.speed

    def _board(self):
        if self.origin is None:
            self.origin = time.monotonic()
        board = self.bus.device(self.address)
        world = self.bus.world
        if self.truth_log is not None and world is not None:
            second = int(world.t - self.start)
            if second > self._logged:
                import json

                s = world.state()
                self.truth_log.write(
                    json.dumps({"utc": s.t, "q": list(s.q), "w": list(s.w_body)}) + "\n"
                )
                self._logged = second
        return board

    def i2c_write(self, data: bytes) -> bool:
        return self._board().i2c_write(data)

    def i2c_write_read(self, data: bytes, n: int) -> bytes | None:
        return self._board().i2c_write_read(data, n)


def _read_tle(path: str) -> tuple[str, str]:
    lines = [x.rstrip() for x in open(path).read().splitlines() if x[:2] in ("1 ", "2 ")]
    if len(lines) != 2:
        raise ValueError(f"{path}: expected lines 1 and 2 of a TLE")
    return lines[0], lines[1]


def cmd_pic_emulator(args: argparse.Namespace) -> int:
    import serial

    from fakes.simbus import emulated_board
    from hal.bridge import BridgeServer

    world = None
    if args.world:
        try:
            world = _WorldBoard(args)
        except (OSError, ValueError, ModuleNotFoundError) as exc:
            print(f"adcs pic-emulator: cannot build the world: {exc}", file=sys.stderr)
            return 2
    try:
        port = serial.Serial(args.serial, baudrate=args.baud, timeout=0.01)
    except (serial.SerialException, OSError) as exc:
        print(f"adcs pic-emulator: cannot open {args.serial}: {exc}", file=sys.stderr)
        return 2
    from flightsw.app import setup_logging

    setup_logging()
    if world is not None:
        emulator = world.bus.emulator
        board = world
        idle = None  # the world runs the firmware up to each request
    else:
        emulator = emulated_board(args.seed)
        origin = time.monotonic()
        board = emulator
        idle = lambda: emulator.advance_to(time.monotonic() - origin)  # noqa: E731
    device = board if args.log_frames is None else _FrameLog(board, args.log_frames)
    server = BridgeServer(
        port,
        {emulator.address: device},
        on_idle=idle,
        # A pulled adapter is waited for; the emulated board runs on meanwhile.
        reopen=lambda: serial.Serial(args.serial, baudrate=args.baud, timeout=0.01),
    )
    signal.signal(signal.SIGTERM, lambda *_: server.stop())
    if world is not None:
        print(
            f"adcs pic-emulator: the truth world ({args.world}) from {utc_iso(world.start)} "
            f"at {args.speed:g}× real time, from the first request; fly the OBC with "
            f"--utc-start {utc_iso(world.start)} --speed {args.speed:g} and the same TLE",
            flush=True,
        )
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


def sim_option_error(args: argparse.Namespace) -> str | None:
    """Why ``adcs sim``'s options do not go together (None: they do). The options of a
    satellite as built (``--start``, ``--ground-dipole-error``) mean something only to a
    ts5 scenario with ``--truth dispersed`` (``--ground-inertia-error``: or a closed-loop
    one); elsewhere they would be left unused."""
    drawn_ts5 = (
        args.truth == "dispersed" and args.scenario.startswith("ts5.") and args.scenario != "ts5.1a"
    )
    for given, option, what in (
        (args.start, "--start", "moves a drawn truth's start"),
        (args.ground_dipole_error, "--ground-dipole-error", "is ground's calibration of a "
         "satellite as built"),
    ):  # fmt: skip
        if given is not None and not drawn_ts5:
            return f"{option} {what}: a ts5 scenario (not ts5.1a) with --truth dispersed"
    from tools.sim import CLOSED_LOOP

    drawn = args.truth == "dispersed" and (drawn_ts5 or args.scenario in CLOSED_LOOP)
    if args.ground_inertia_error is not None and not drawn:
        return (
            "--ground-inertia-error is ground's measurement of a satellite as built: a ts5 "
            "(not ts5.1a) or closed-loop scenario with --truth dispersed"
        )

    if args.drag_density is not None and args.scenario not in CLOSED_LOOP:
        return "--drag-density sets the flight software of a closed-loop scenario"
    if args.ads and args.scenario not in CLOSED_LOOP and not drawn_ts5:
        return (
            "--ads sets the flight software of a closed-loop scenario, or of a ts5 "
            "scenario (not ts5.1a) with --truth dispersed"
        )
    if args.guidance is not None and args.scenario not in CLOSED_LOOP:
        return "--guidance is what a closed-loop scenario's PS and CAM steer by"
    if args.control and args.scenario not in CLOSED_LOOP:
        return "--control sets the pointing of a closed-loop scenario"
    return None


def cmd_sim(args: argparse.Namespace) -> int:

    from tools.sim import SCENARIOS

    if _needs_matplotlib("sim", args.plot):
        return 2
    extras = {"erfa": "sim", "ppigrf": "sim"}
    if args.world == "basilisk":
        extras["Basilisk"] = "basilisk"
    if _missing_extra("sim", extras):
        return 2
    from tools.sim.harness import Progress

    every = args.progress_every
    if every is None:  # a line a minute where nobody watches a bar (a log, a pipe)
        every = None if sys.stderr.isatty() else 60.0
    Progress.default_every_s = every or None
    refused = sim_option_error(args)
    if refused:
        print(f"adcs sim: {refused}", file=sys.stderr)
        return 2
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
            from tools.sim import CLOSED_LOOP
            from tools.sim.plot import plot_attitude, plot_mission

            draw = plot_mission if args.scenario in CLOSED_LOOP else plot_attitude
            try:
                draw(series, result, args.plot)
            except ModuleNotFoundError as exc:
                print(
                    f"adcs sim: --plot needs the 'sim' extra ({exc.name} is missing): "
                    "pip install 'aau-adcs[sim]'",
                    file=sys.stderr,
                )
                emit_json(result, args.json)
                return 2
    return emit_json(result, args.json)


def emit_json(result: dict, path: str | None) -> int:
    """Print a result as JSON, and write it to ``path`` too when given."""
    import json

    text = json.dumps(result, indent=2)
    if path:
        with open(path, "w") as f:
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


def cmd_formation(args: argparse.Namespace) -> int:
    if args.sats < 2:
        print("adcs formation: at least 2 satellites", file=sys.stderr)
        return 2
    from tools.formation import plot, run

    result = run(
        sats=args.sats,
        spacing_deg=args.spacing_deg,
        algorithm=args.algorithm,
        days=args.days,
        start=args.start,
        j2=args.j2,
        density_error=args.density_error,
        seed=args.seed,
        step_s=args.step,
        period_s=args.period,
        derivative_factor=args.derivative_factor,
        exponential_atmosphere=args.exponential_atmosphere,
        plan_share=args.plan_share,
        srp=args.srp,
        keep_series=bool(args.plot),
    )
    series = result.pop("series", None)
    if args.plot and series is not None:
        plot(series, result, args.plot)
    return emit_json(result, args.json)


def cmd_campaign(args: argparse.Namespace) -> int:
    if _missing_extra("campaign", {"distributed": "campaign", "erfa": "campaign"}):
        return 2
    try:
        from tools import campaign
    except ModuleNotFoundError as exc:  # pragma: no cover - the extra is missing
        print(f"adcs campaign: needs the 'campaign' extra ({exc.name})", file=sys.stderr)
        return 2
    try:
        if args.scenario == "report":
            if not args.directory:
                raise campaign.CampaignError("report: which campaign directory?")
            result = campaign.report(args.directory, args.goal)
            if args.plot:
                keys = args.figure or [campaign.parse_goal(g)[0] for g in args.goal]
                if not keys:
                    raise campaign.CampaignError("--plot: name a --figure or a --goal")
                campaign.plot(args.directory, keys, args.plot)
            code = emit_json(result, args.json)
            return code or (1 if any(not g["met_at_p95"] for g in result["goals"]) else 0)
        if args.runs is None or args.out is None:
            raise campaign.CampaignError("--runs N and --out DIR are needed")
        settings = []
        for item in args.set:
            key, sep, value = item.partition("=")
            if not sep or not key:
                raise campaign.CampaignError(f"--set {item!r}: expected KEY=VALUE")
            settings.append((key.strip(), value.strip()))
        counts = campaign.run_campaign(
            args.scenario,
            args.runs,
            args.out,
            args.seed0,
            settings,
            args.scheduler,
            args.workers,
            args.tries,
            dispersions=campaign.load_dispersions(args.dispersions) if args.dispersions else (),
            dashboard=args.dashboard,
        )
    except campaign.CampaignError as exc:
        print(f"adcs campaign: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            f"adcs campaign: interrupted; the runs stored in {args.out} are kept, "
            "the same command again computes the rest",
            file=sys.stderr,
        )
        return 130
    import json

    print(json.dumps(counts))
    return 1 if counts["failed"] else 0


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("aau-adcs")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "unknown (not installed)"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="adcs",
        description="ADCS flight software for the AAU CubeSat: flight software, PIC emulator "
        "and simulations.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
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
    run.add_argument(
        "--config",
        metavar="PATH",
        help="configuration file (created with the "
        "defaults if missing; uploads are persisted to it)",
    )
    run.add_argument("--db", metavar="PATH", help="housekeeping database (SQLite)")
    run.add_argument("--socket", metavar="PATH", help="DHCS command socket (Unix domain)")
    run.add_argument(
        "--tm",
        metavar="URL",
        help="ground link, telemetry out as CCSDS/PUS packets: udp://HOST:PORT (datagrams "
        "sent there) or tcp://HOST:PORT (served to whoever connects); see 'adcs xtce'",
    )
    run.add_argument(
        "--tc",
        metavar="URL",
        help="ground link, telecommands in as CCSDS/PUS packets: udp://HOST:PORT (received "
        "there) or tcp://HOST:PORT (a server there); verification reports go out on --tm",
    )
    run.add_argument(
        "--state-dir",
        metavar="DIR",
        help="where the ground state (commanded mode, flight plan) and, without --config, "
        "the configuration are kept (default: $STATE_DIRECTORY, else $XDG_STATE_HOME/adcs "
        "or ~/.local/state/adcs)",
    )
    run.add_argument(
        "--operator-group",
        action="append",
        default=[],
        metavar="GROUP",
        help="a group whose members may send commands that change the flight state "
        "(root and the process's own user always may; anyone who can open the socket may "
        "read); repeatable",
    )
    run.add_argument(
        "--operator-user",
        action="append",
        default=[],
        metavar="USER",
        help="a user who may send commands that change the flight state; repeatable",
    )
    run.add_argument(
        "--simulated-clock",
        action="store_true",
        help="time jumps to each deadline: as fast as the code runs, the same on any "
        "machine (tests and simulation with sim://; not for a real bus)",
    )
    run.add_argument("--quiet", action="store_true", help="no status line per tick")
    run.add_argument(
        "--utc-start",
        type=utc_time,
        metavar="TIME",
        help="UTC start of the clock, Unix seconds or ISO 8601 (default: the system clock; "
        "with sim:// the orbit's epoch)",
    )
    run.add_argument(
        "--print-default-config",
        action="store_true",
        help="print the default configuration (config/default.toml) and exit",
    )
    run.set_defaults(handler=cmd_run)

    emu = sub.add_parser(
        "pic-emulator", help="serve the emulated attitude-board PIC over a serial bridge (HIL)"
    )
    emu.add_argument("--serial", required=True, metavar="PORT", help="serial port to serve on")
    emu.add_argument("--baud", type=int, default=115200, help="baud rate (default: %(default)s)")
    emu.add_argument("--seed", type=int, default=0, help="sensor-noise seed (default: %(default)s)")
    emu.add_argument(
        "--world",
        nargs="?",
        const="own",
        choices=("own", "basilisk"),
        help="serve the board inside the truth world (an orbit, the Sun, the field, the "
        "attitude the coils turn), as sim:// does; 'basilisk' for Basilisk's physics",
    )
    emu.add_argument(
        "--tle", metavar="FILE", help="--world: the orbit (default: the OBC's default TLE)"
    )
    emu.add_argument(
        "--utc-start",
        type=utc_time,
        metavar="TIME",
        help="--world: its UTC at the first request, Unix s or ISO 8601 (default: the TLE's epoch)",
    )
    emu.add_argument(
        "--speed",
        type=_positive_float,
        default=1.0,
        help="--world: simulated seconds per wall second (default: %(default)s)",
    )
    emu.add_argument(
        "--rate",
        type=float,
        default=3.0,
        metavar="DEG_S",
        help="--world: initial tumble per axis, °/s (default: %(default)s)",
    )
    emu.add_argument(
        "--truth-log", metavar="PATH", help="--world: the truth each simulated second (JSON)"
    )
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
        help="± the day's weather on the truth albedo's reflectivity (default: 0 for table "
        "11.1's uniform Earth, 0.12 over the CERES map of --truth dispersed)",
    )
    sim.add_argument(
        "--raan-deg", type=float, help="right ascension of the node (default: the scenario's)"
    )
    sim.add_argument(
        "--truth",
        choices=("table", "dispersed"),
        default="table",
        help="ts4.4, ts5: table 11.1's satellite and conditions with the report's flight "
        "settings, or a truth drawn per seed (satellite as built, season, orbit plane, TLE age, "
        "attitude; CERES albedo with weather) with the flight software at its defaults; closed "
        "loop: the design's satellite or one drawn as built (default: %(default)s)",
    )
    sim.add_argument(
        "--truth-dispersions",
        metavar="FILE.toml",
        help="the dispersions a --truth dispersed draws from (default: the shipped "
        "fakes/world/dispersions.toml)",
    )
    sim.add_argument(
        "--ground-dipole-error",
        type=_fraction,
        metavar="F",
        help="ts5 with --truth dispersed: ground measured the residual dipole before launch "
        "to within F of its size (e.g. 0.1) and uploads it; shown in the JSON's "
        "conditions.flight_settings (default: no such calibration, the flight defaults)",
    )
    sim.add_argument(
        "--ground-inertia-error",
        type=_fraction,
        metavar="F",
        help="ts5 or closed loop, with --truth dispersed: ground measured the inertia before "
        "launch to within F of the mean moment per element (e.g. 0.02) and uploads it with "
        "that uncertainty; shown in conditions.flight_settings (default: the design's)",
    )
    sim.add_argument(
        "--drag-density",
        type=_drag_density,
        metavar="KG_M3",
        help="closed loop: the air's density at the orbit that ground sets in the flight "
        "software's [ads] drag_density_kg_m3 (e.g. 2.5e-14), shown in the JSON's "
        "conditions.flight_settings (default: 0, no drag in its model)",
    )
    sim.add_argument(
        "--ads",
        action="append",
        type=_ads_setting,
        metavar="NAME=VALUE",
        help="closed loop, or ts5 with --truth dispersed: set one [ads] setting of the "
        "flight software (repeatable; e.g. settled_torque_nm=3e-9), shown in the JSON's "
        "conditions.flight_settings (default: the flight defaults and the scenario's stated "
        "calibration)",
    )
    sim.add_argument(
        "--control",
        action="append",
        type=_control_setting,
        metavar="NAME=VALUE",
        help="closed loop: set one [control] setting of the flight software, which the "
        "emulated board's laws are tuned from too (repeatable; e.g. slew_above_deg=180, no "
        "slew), shown in the JSON's conditions.flight_settings as control.NAME (default: "
        "the flight defaults)",
    )
    sim.add_argument(
        "--guidance",
        choices=("estimate", "truth"),
        help="closed loop: PS and CAM steer by the flight software's estimate, or by the "
        "truth's attitude and rate, an oracle that measures the control loop apart from "
        "the knowledge (its estimate is still flown beside it and judged); shown in the "
        "JSON's conditions.guidance (default: estimate)",
    )
    sim.add_argument(
        "--start",
        choices=("drawn", "sunlit"),
        help="ts5 with --truth dispersed: start at the drawn instant, or where the first "
        "1,200 s are sunlit (the next exit from the shadow, a minute clear of it) "
        "(default: sunlit for ts5.3a, which has the sun sensors throughout, else drawn)",
    )
    sim.add_argument(
        "--world",
        choices=("own", "basilisk"),
        default="own",
        help="who flies the truth: this project's world or Basilisk's physics (the "
        "'basilisk' extra; field WMM2025, valid 2025-2030) (default: %(default)s)",
    )
    sim.add_argument(
        "--year",
        type=int,
        help="fly table 11.1's 21 June 12:45 UTC in this year (default: 2003, or 2026 with "
        "--world basilisk); closed loop: the scenario's own start moved to this year",
    )
    for model, default in (("onboard", 4), ("truth", 10)):  # table 11.1's degrees
        sim.add_argument(
            f"--{model}-igrf-degree",
            type=int,
            default=default,
            choices=range(1, 14),
            metavar="N",
            help=f"{model} IGRF degree of the ts5 scenarios (default: %(default)s, table 11.1)",
        )
    sim.add_argument("--plot", metavar="PATH.png", help="draw the errors against time")
    sim.add_argument(
        "--progress-every",
        type=float,
        metavar="S",
        help="a progress line with the time left every S wall seconds (default: a bar on a "
        "terminal, else every 60 s; 0: none)",
    )
    sim.add_argument(
        "--law",
        choices=("pd", "smc", "wheels"),
        default="pd",
        help="PS/CAM control law of the closed-loop scenarios: magnetorquer PD or sliding "
        "mode, or reaction wheels (default: %(default)s)",
    )
    sim.add_argument(
        "--wheels",
        action="store_true",
        help="closed loop with three reaction wheels and magnetorquer momentum dumping",
    )
    sim.add_argument(
        "--faults",
        metavar="SPEC",
        type=_fault_spec,
        help="closed loop: inject faults between the OBC and the board, e.g. "
        "'bus=0.05,seed=3' or 'sun-dead=1@600,pic-reset@900' (kinds: fakes/faults.py)",
    )
    sim.add_argument(
        "--soak",
        action="store_true",
        help="closed loop: keep no time series; report the process's memory each hour",
    )
    sim.set_defaults(handler=cmd_sim)

    hk = sub.add_parser("hk", help="read and plot stored housekeeping")
    hk.add_argument("--db", required=True, metavar="PATH", help="the housekeeping database")
    hk.add_argument("--json", action="store_true", help="one JSON object per record")
    hk.add_argument("--plot", metavar="PATH.png", help="draw a page in engineering units")
    hk.add_argument(
        "--packets",
        metavar="FILE",
        help="write the records as CCSDS packets (housekeeping and ADS, as the ground link "
        "sends them; decode with 'adcs xtce')",
    )
    hk.add_argument(
        "--since", type=utc_time, metavar="TIME", help="from this UTC (Unix s or ISO 8601)"
    )
    hk.add_argument(
        "--until", type=utc_time, metavar="TIME", help="to this UTC (Unix s or ISO 8601)"
    )
    hk.add_argument(
        "--limit", type=int, default=1_000_000, help="records at most (said when reached)"
    )
    hk.set_defaults(handler=cmd_hk)

    xt = sub.add_parser(
        "xtce",
        help="print the XTCE mission database of the ground link's packets (CCSDS 660.0)",
    )
    xt.set_defaults(handler=cmd_xtce)

    cmd = sub.add_parser("cmd", help="send DHCS commands to a running 'adcs run'")
    cmd.add_argument(
        "--socket",
        default=_default_socket(),
        help="command socket (default: $ADCS_SOCKET, else %(default)s)",
    )
    actions = cmd.add_subparsers(dest="action", metavar="ACTION", required=True)
    actions.add_parser("status", help="mode, attitude, counters")
    m = actions.add_parser("mode", help="command a mode")
    m.add_argument("mode", choices=["FS", "DT", "PS", "CAM"], help="the mode to command")
    c = actions.add_parser("config", help="read or upload configuration")
    c.add_argument("op", choices=["get", "set"], help="read, or upload one setting")
    c.add_argument("key", nargs="?", help="section.name (docs/configuration.md)")
    c.add_argument("value", nargs="?", help="a TOML value, in the unit the key names")
    t = actions.add_parser("tle", help="upload a TLE")
    t.add_argument("op", choices=["upload"], help="send a new element set")
    t.add_argument("file", help="a file holding lines 1 and 2 of the TLE")
    b = actions.add_parser("blacklist", help="exclude a sensor (or take it back with --off)")
    b.add_argument("kind", choices=list(SENSOR_COUNTS), help="the kind of sensor")
    b.add_argument(
        "number",
        type=int,
        help="the sensor as housekeeping and the events name it: sun 1-6, panel 1-5, "
        "mag 1-3 (axes A, B, C), coil 1-3",
    )
    b.add_argument("--off", action="store_true", help="take the sensor back")
    pn = actions.add_parser("panels", help="solar-panel readings (S1.4)")
    pn.add_argument("values", type=float, nargs=5, help="the five panels' currents, A (S1.4)")
    h = actions.add_parser("hk", help="stored housekeeping")
    h.add_argument("op", choices=["latest", "range"], help="the last record, or a span")
    h.add_argument("t0", type=utc_time, nargs="?", help="from (Unix s or ISO 8601 UTC)")
    h.add_argument("t1", type=utc_time, nargs="?", help="to (Unix s or ISO 8601 UTC)")
    h.add_argument("--limit", type=int, help="records at most (the server caps a reply)")
    h.add_argument("--after-id", type=int, help="page on: records after this id")
    pl = actions.add_parser("plan", help="flight plan: add START END LAT LON, list, delete ID")
    pl.add_argument("op", choices=["add", "list", "delete"], help="the flight plan")
    pl.add_argument("start", type=utc_time, nargs="?", help="Unix s or ISO 8601 UTC")
    pl.add_argument("end", type=utc_time, nargs="?", help="Unix s or ISO 8601 UTC")
    pl.add_argument("lat", type=float, nargs="?", help="target latitude, ° north")
    pl.add_argument("lon", type=float, nargs="?", help="target longitude, ° east")
    cmd.set_defaults(handler=cmd_cmd)

    fm = sub.add_parser("formation", help="formation-flying simulation (differential drag)")
    fm.add_argument("--sats", type=int, default=2, help="satellites (default: %(default)s)")
    fm.add_argument(
        "--spacing-deg",
        type=float,
        default=60.0,
        help="the angle to keep, ° (default: %(default)s)",
    )
    fm.add_argument(
        "--algorithm",
        choices=["global", "distributed"],
        default="global",
        help="the formation report's two controllers (default: %(default)s)",
    )
    fm.add_argument(
        "--days", type=_positive_float, default=230.0, help="simulated days (default: %(default)s)"
    )
    fm.add_argument(
        "--start",
        choices=["same", "random"],
        default="same",
        help="all satellites released together, or spread at random (default: %(default)s)",
    )
    fm.add_argument("--j2", action="store_true", help="add the J2 perturbation")
    fm.add_argument(
        "--srp",
        action="store_true",
        help="add solar radiation pressure (eq. 4.6) on each satellite's drag area, "
        "with the Earth's shadow",
    )
    fm.add_argument(
        "--density-error",
        type=float,
        default=0.0,
        help="true density / modelled density - 1 (e.g. 0.3)",
    )
    fm.add_argument(
        "--exponential-atmosphere", action="store_true", help="the density falls with height"
    )
    fm.add_argument(
        "--derivative-factor",
        type=float,
        default=1.0,
        help="scale of the derivative gain (the report's 1.25 for distributed)",
    )
    fm.add_argument(
        "--plan-share",
        type=_fraction,
        default=None,
        metavar="F",
        help="fly each angle along a planned path asking for this share (0..1] of the "
        "differential drag, by feedforward, instead of the report's step to the reference "
        "(e.g. 0.5: no saturation)",
    )
    fm.add_argument("--step", type=_positive_float, default=60.0, help="RK4 step, s")
    fm.add_argument("--period", type=_positive_float, default=600.0, help="control period, s")
    fm.add_argument("--seed", type=int, default=0, help="random seed (default: %(default)s)")
    fm.add_argument("--json", metavar="PATH", help="also write the result to PATH")
    fm.add_argument("--plot", metavar="PATH.png", help="draw the angles and commands")
    fm.set_defaults(handler=cmd_formation)

    cp = sub.add_parser(
        "campaign",
        help="Monte Carlo campaign of an `adcs sim` scenario on Dask; `campaign report DIR`",
        description="adcs campaign SCENARIO --runs N --out DIR: one run per seed, stored as "
        "it arrives in DIR/campaign.sqlite (run again to compute only the missing seeds). "
        "adcs campaign report DIR: percentiles, goals, worst seeds. Needs the 'campaign' "
        "extra.",
    )
    cp.add_argument("scenario", help="an `adcs sim` scenario, or `report`")
    cp.add_argument("directory", nargs="?", help="with `report`: the campaign's --out")
    cp.add_argument("--runs", type=int, help="seeds seed0 … seed0+N−1")
    cp.add_argument("--seed0", type=int, default=0, help="first seed (default: %(default)s)")
    cp.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an `adcs sim` option for every run, e.g. duration=1200, law=smc, wheels=true",
    )
    cp.add_argument(
        "--dispersions",
        metavar="FILE.toml",
        help="options drawn per seed: a table per `adcs sim` option with distribution = "
        "uniform (low, high), normal (mean, sigma) or choice (values)",
    )
    cp.add_argument(
        "--scheduler",
        default="local",
        help="`local` (a LocalCluster) or a Dask scheduler address tcp://HOST:PORT",
    )
    cp.add_argument("--workers", type=int, default=2, help="LocalCluster worker processes")
    cp.add_argument(
        "--dashboard",
        action="store_true",
        help="the LocalCluster serves Dask's dashboard (needs bokeh; its link is printed)",
    )
    cp.add_argument(
        "--tries",
        type=int,
        default=3,
        help="workers a run may kill before it is stored as failed (default: %(default)s)",
    )
    cp.add_argument("--out", help="campaign directory")
    cp.add_argument(
        "--goal",
        action="append",
        default=[],
        metavar="KEY<VALUE",
        help="report: a figure's goal, e.g. 'attitude_error_deg.sunlit.rms<2'",
    )
    cp.add_argument("--json", metavar="PATH", help="report: also write it to PATH")
    cp.add_argument("--plot", metavar="PATH.png", help="report: histogram and CDF page")
    cp.add_argument(
        "--figure",
        action="append",
        default=[],
        metavar="KEY",
        help="report: a figure to plot (default: those of the goals)",
    )
    cp.set_defaults(handler=cmd_campaign)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.handler(args)
    except BrokenPipeError:  # e.g. `adcs hk --json | head`: the reader went away
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
