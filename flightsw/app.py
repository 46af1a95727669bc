"""``adcs run``: the flight process, wired in one place (its composition root).

What it owns, and how it stays up:

* a **state directory** (``--state-dir``; systemd's ``$STATE_DIRECTORY``, else
  ``$XDG_STATE_HOME/adcs``): the configuration when no ``--config`` is given, and the
  ground state (commanded mode, flight plan), so that everything acknowledged survives
  a restart;
* one **instance lock** per file it writes (state directory, database, socket): a second
  ``adcs run`` on the same files is refused with the first one's pid;
* files born 0640 and directories 0750 (umask 027);
* a configuration or ground state that no longer loads is moved aside
  (``NAME.invalid-N``) and the process flies the defaults, in FS, and says so in
  ``status`` and the log: the flight software never refuses to start over a file;
* the 1 Hz tick (:class:`~flightsw.adcs_thread.AdcsThread`) on absolute deadlines,
  feeding systemd's watchdog; an exception a tick did not handle itself is logged and
  counted, and the next tick runs;
* the command link (:mod:`flightsw.dhcs`) answering ground in its own threads, and the
  ground link (:mod:`flightsw.ground`: CCSDS/PUS packets over UDP or TCP, ``--tm``/``--tc``)
  beside it, on the same telecommand table.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from flightsw import telemetry
from flightsw.adcs_thread import TLE_WARN_AGE_DAYS, AdcsThread
from flightsw.ads.config import ConfigError
from flightsw.ads.models.orbit import tle_epoch_unix
from flightsw.config import AdcsConfig, ConfigFile
from flightsw.dhcs import Access, CommandServer, LinkError
from flightsw.durable import AlreadyRunning, GroundState, InstanceLock, StateError, StateFile
from flightsw.ground.links import LinkUrlError, TcLink, TmLink
from flightsw.ground.service import GroundService
from flightsw.hkstore import HousekeepingStore
from flightsw.pic_client import PicClient
from flightsw.scheduler import (
    Clock,
    MonotonicClock,
    PeriodicScheduler,
    ScaledClock,
    SimulatedClock,
)
from flightsw.telecommands import Telecommands
from hal.bus import BusUrlError, I2CBus, open_bus

log = logging.getLogger("adcs")


@dataclass(frozen=True)
class RunOptions:
    bus: str = "sim://"
    config: str | None = None
    db: str | None = None
    socket: str | None = None
    state_dir: str | None = None
    duration: float | None = None
    speed: float = 1.0
    simulated_clock: bool = False  # time jumps to each deadline (tests, simulation)
    quiet: bool = False
    utc_start: float | None = None
    operator_users: tuple[str, ...] = ()  # names or numbers
    operator_groups: tuple[str, ...] = ()
    tm: str | None = None  # ground link, telemetry out: udp://HOST:PORT or tcp://HOST:PORT
    tc: str | None = None  # ground link, telecommands in


def operators(users: tuple[str, ...], groups: tuple[str, ...]) -> tuple[Access, list[str]]:
    """The :class:`Access` of the named operators; a name this system does not know is
    left out and noted (the flight process starts all the same)."""
    import grp
    import pwd

    uids: set[int] = set()
    gids: set[int] = set()
    notes: list[str] = []
    for names, lookup, ids, kind in (
        (users, lambda n: pwd.getpwnam(n).pw_uid, uids, "user"),
        (groups, lambda n: grp.getgrnam(n).gr_gid, gids, "group"),
    ):
        for name in names:
            try:
                ids.add(int(name) if name.isdigit() else lookup(name))
            except KeyError:
                notes.append(f"operator {kind} {name!r} does not exist: left out")
    return Access(frozenset(uids), frozenset(gids)), notes


def default_state_dir() -> Path:
    if os.environ.get("STATE_DIRECTORY"):  # systemd's StateDirectory=
        return Path(os.environ["STATE_DIRECTORY"].split(":")[0])
    base = os.environ.get("XDG_STATE_HOME") or os.path.join(
        os.path.expanduser("~"), ".local", "state"
    )
    return Path(base) / "adcs"


def setup_logging(level: int = logging.INFO) -> None:
    """To stderr, which systemd gives to the journal; one line per event."""
    root = logging.getLogger("adcs")
    if not root.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
        root.addHandler(handler)
    root.setLevel(level)


def sd_notify(message: str) -> None:
    """systemd's notification protocol (READY=1, WATCHDOG=1), no dependency needed."""
    path = os.environ.get("NOTIFY_SOCKET")
    if not path:
        return
    if path.startswith("@"):
        path = "\0" + path[1:]
    with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
        try:
            s.connect(path)
            s.sendall(message.encode())
        except OSError:
            pass


def _set_aside(path: Path, why: str) -> str:
    n = 1
    while path.with_name(f"{path.name}.invalid-{n}").exists():
        n += 1
    target = path.with_name(f"{path.name}.invalid-{n}")
    try:
        os.replace(path, target)
    except OSError as exc:
        return f"{path} is invalid ({why}) and could not be moved aside: {exc}"
    return f"{path} was invalid ({why}): moved to {target.name}, flying the defaults"


def load_config(file: ConfigFile) -> tuple[AdcsConfig, str | None]:
    try:
        return file.load(), None
    except (ConfigError, OSError, UnicodeDecodeError, RecursionError) as exc:
        note = _set_aside(file.path, str(exc))
        log.error("configuration: %s", note)
        return AdcsConfig(), note


def load_ground(file: StateFile) -> tuple[GroundState, str | None]:
    try:
        return file.load(), None
    except StateError as exc:
        note = _set_aside(file.path, str(exc))
        log.error("ground state: %s", note)
        return GroundState(), note


class FlightProcess:
    """Everything ``adcs run`` holds, built from :class:`RunOptions`."""

    def __init__(self, opts: RunOptions, out=None) -> None:
        self.opts = opts
        self.locks: list[InstanceLock] = []
        self.notes: list[str] = []
        self.tick_exceptions = 0
        self.bus: I2CBus | None = None
        self.store: HousekeepingStore | None = None
        self.server: CommandServer | None = None
        self.tm: TmLink | None = None
        self.tc: TcLink | None = None
        self.ground: GroundService | None = None
        try:
            self._build(opts, out)
        except BaseException:
            self.close()  # the locks and files taken so far, for whoever tries next
            raise

    def _build(self, opts: RunOptions, out) -> None:
        state_dir = Path(opts.state_dir) if opts.state_dir else default_state_dir()
        state_dir.mkdir(parents=True, exist_ok=True, mode=0o750)
        self._lock(state_dir / "adcs")
        config_path = Path(opts.config) if opts.config else state_dir / "adcs.toml"
        if opts.config:
            self._lock(config_path)
        self.config_file = ConfigFile(config_path)
        config, note = load_config(self.config_file)
        self._note(note)
        if not config_path.exists():  # as --config says: created with the defaults
            try:
                self.config_file.save(config)
                log.info("configuration: %s created with the defaults", config_path)
            except OSError as exc:
                self._note(f"configuration: {config_path} could not be created ({exc})")
                log.error("configuration: %s could not be created: %s", config_path, exc)
        self.state_file = StateFile(state_dir / "ground.json")
        ground, note = load_ground(self.state_file)
        self._note(note)

        if opts.simulated_clock:
            self.clock: Clock = SimulatedClock()
        elif opts.speed != 1:
            self.clock = ScaledClock(opts.speed)
        else:
            self.clock = MonotonicClock()
        self.origin = self.clock.now()
        if opts.utc_start is not None:
            self.utc_origin = opts.utc_start
        elif opts.bus.startswith("sim:"):
            # The emulated world has no date of its own: start at the orbit's epoch.
            self.utc_origin = tle_epoch_unix(config.tle[0])
        else:
            self.utc_origin = time.time()
        age_days = (self.utc_origin - tle_epoch_unix(config.tle[0])) / 86400.0
        if age_days > TLE_WARN_AGE_DAYS or age_days < -1.0:
            log.warning(
                "the TLE's epoch is %.1f days %s the clock (%s): the on-board orbit, Sun and "
                "field will be off until ground uploads a current TLE",
                abs(age_days),
                "before" if age_days > 0 else "after",
                telemetry.utc_iso(self.utc_origin),
            )
        bus = open_bus(
            opts.bus, clock=self.elapsed, orbit=(config.tle, self.utc_origin)
        )  # BusUrlError, OSError: the caller says so and exits
        self.bus = bus
        if opts.db:
            self._lock(opts.db)
            hk = config.housekeeping
            self.store = HousekeepingStore(opts.db, hk.retention_days, hk.commit_every)
        self.pic = PicClient(bus)
        self.thread = AdcsThread(
            self.pic,
            utc_now=lambda: self.utc_origin + self.elapsed(),
            utc_of_tick=lambda t: self.utc_origin + t.index * 1.0,  # the scheduled instant
            out=out,
            config_file=self.config_file,
            store=self.store,
            config=config,
            state_file=self.state_file,
            ground=ground,
        )
        access, notes = operators(opts.operator_users, opts.operator_groups)
        for note in notes:
            log.error("%s", note)
            self._note(note)
        self.commands = Telecommands(
            self.thread,
            reader=self.store.reader() if self.store else None,
            allowed=access.allows,
            health=self.health,
        )
        if opts.socket:
            self._lock(opts.socket)
            self.server = CommandServer(opts.socket, self.commands.handle)
        if opts.tm or opts.tc:
            self._ground_link(opts, state_dir)
        self.scheduler = PeriodicScheduler(self.clock, period=1.0)

    def _ground_link(self, opts: RunOptions, state_dir: Path) -> None:
        """CCSDS packets to and from ground (LinkUrlError, OSError: the caller says so)."""
        if opts.tm:
            self.tm = TmLink(opts.tm)
        else:
            log.warning("ground link: --tc without --tm: telecommands run, their reports are lost")
        self.ground = GroundService(
            send=self.tm.send if self.tm else (lambda packet: None),
            handle=self.commands.handle,
            utc_now=self.thread.utc_now,
            state_dir=state_dir,
        )
        self.thread.downlink = self.ground.tick
        self.thread.events = self.ground.event
        if opts.tc:
            self.tc = TcLink(opts.tc, self.ground.telecommand)
        log.info("ground link: telemetry %s, telecommands %s", opts.tm or "-", opts.tc or "-")

    def elapsed(self) -> float:
        return self.clock.now() - self.origin

    def _lock(self, path: str | Path) -> None:
        """One instance per file. A lock that cannot even be made (a full or read-only
        file system) is noted and flown without: the ADCS must run."""
        try:
            self.locks.append(InstanceLock(path))
        except AlreadyRunning:
            raise
        except OSError as exc:
            note = f"no instance lock for {path}: {exc}"
            log.error("%s", note)
            self._note(note)

    def _note(self, note: str | None) -> None:
        if note:
            self.notes.append(note)

    def health(self) -> dict[str, Any]:
        return {
            "process": {
                "tick_exceptions": self.tick_exceptions,
                "notes": list(self.notes),
                "commands_refused": self.commands.refused,
                "internal_errors": self.commands.internal_errors,
            },
            "link": self.server.status() if self.server else None,
            "ground": None
            if self.ground is None
            else {
                **self.ground.counts,
                "tm": self.tm.status() if self.tm else None,
                "tc": self.tc.status() if self.tc else None,
            },
        }

    def tick(self, t) -> None:
        try:
            self.thread.tick(t)
        except Exception:  # the tick handles its parts' faults; this is the last guard
            self.tick_exceptions += 1
            log.exception("tick %d raised; the next tick runs", t.index)
            self.thread.event("FAULT", "HIGH", f"tick {t.index} raised; the next tick runs")
        sd_notify("WATCHDOG=1")

    def run(self):
        signal.signal(signal.SIGTERM, lambda *_: self.scheduler.stop())
        sd_notify("READY=1")
        log.info(
            "flying: bus %s, config %s, state %s",
            self.opts.bus,
            self.config_file.path,
            self.state_file.path,
        )
        try:
            return self.scheduler.run(self.tick, duration=self.opts.duration)
        except KeyboardInterrupt:
            return self.scheduler.stats
        finally:
            self.close()

    def close(self) -> None:
        for part in (self.tc, self.server, self.bus, self.store, self.tm):
            if part is not None:
                try:
                    part.close()
                except Exception:
                    log.exception("closing %s", type(part).__name__)
        for lock in self.locks:
            lock.release()
        self.locks = []


def run(opts: RunOptions) -> int:
    """``adcs run``; returns the exit status."""
    setup_logging()
    os.umask(0o027)
    try:
        process = FlightProcess(opts, out=None if opts.quiet else sys.stdout)
    except AlreadyRunning as exc:
        print(f"adcs run: {exc}", file=sys.stderr)
        return 2
    except (BusUrlError, LinkError, LinkUrlError, OSError) as exc:
        print(f"adcs run: cannot start: {exc}", file=sys.stderr)
        return 2
    stats = process.run()
    c = process.pic.counters
    thread = process.thread
    print(
        f"adcs run: {stats.ticks} ticks, {stats.overruns} overruns, {stats.missed} missed; "
        f"bus: {c.transactions} transactions, {c.checksum_errors} checksum errors, "
        f"{c.frame_errors} frame errors, {c.bus_errors} bus errors, "
        f"{c.disagreements} disagreeing reads, {c.pic_rejections} PIC rejections, "
        f"{c.failures} failures; ticks with implausible measurements: "
        f"{thread.ads.implausible_ticks}; mode {thread.modes.mode.value}"
    )
    return 0
