"""Ground's commands (S1.3–S1.5, S2) as a table: each command's fields and their types,
whether it changes the flight state, and the handler that answers it.

:meth:`Telecommands.handle` runs in the command server's threads, never in the tick. A
request is checked against its row of :data:`COMMANDS` before anything is done (unknown
command, missing, unknown or mistyped fields are refused in words); what a command
changes is validated by building what the tick will build from it and persisted before
it is acknowledged (:mod:`flightsw.uplink`); housekeeping is read on a connection of the
server's own. Every reply is ``{"ok": true, …}`` or ``{"ok": false, "error": "…"}``, and no
exception leaves :meth:`handle`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from flightsw import config as cfgmod
from flightsw import telemetry
from flightsw.ads.config import ConfigError
from flightsw.ads.models.orbit import TleError
from flightsw.durable import StateError
from flightsw.hkstore import HousekeepingReader, StorageError
from flightsw.modes import FORCEABLE
from flightsw.uplink import NotPersisted

if TYPE_CHECKING:
    from flightsw.adcs_thread import AdcsThread
    from flightsw.dhcs import Peer

log = logging.getLogger("adcs.commands")

MAX_RANGE_RECORDS = 1000  # per hk_range reply; ``next_after_id`` pages on
DEFAULT_RANGE_RECORDS = 1000


class CommandError(ValueError):
    """A request that cannot be carried out; the message says why, for the operator."""


class Denied(CommandError):
    """The peer may read but not change the flight state."""


_NUMBER = "a number"
_INTEGER = "an integer"
_STRING = "a string"
_BOOL = "true or false"
_NUMBERS5 = "a list of five numbers"


@dataclass(frozen=True)
class Command:
    name: str
    required: tuple[tuple[str, str], ...] = ()
    optional: tuple[tuple[str, str], ...] = ()
    changes_state: bool = False
    summary: str = ""
    logged: bool = True  # accepted state changes are logged (not periodic data)


COMMANDS = {
    c.name: c
    for c in (
        Command("status", summary="mode, attitude, counters, storage, tick health"),
        Command("mode", (("mode", _STRING),), changes_state=True, summary="FS, DT, PS or CAM"),
        Command("config_get", optional=(("key", _STRING),), summary="all, or one setting"),
        Command(
            "config_set",
            (("key", _STRING), ("value", _STRING)),
            changes_state=True,
            summary="one setting as TOML text",
        ),
        Command("tle_upload", (("line1", _STRING), ("line2", _STRING)), changes_state=True),
        Command(
            "blacklist",
            (("kind", _STRING), ("index", _INTEGER)),
            (("off", _BOOL),),
            changes_state=True,
        ),
        Command(
            "panels", (("values", _NUMBERS5),), changes_state=True, summary="S1.4", logged=False
        ),
        Command("hk_latest"),
        Command(
            "hk_range",
            (("t0", _NUMBER), ("t1", _NUMBER)),
            (("limit", _INTEGER), ("after_id", _INTEGER)),
            summary=f"at most {MAX_RANGE_RECORDS} records a reply",
        ),
        Command(
            "plan_add",
            (("start", _NUMBER), ("end", _NUMBER), ("lat", _NUMBER), ("lon", _NUMBER)),
            changes_state=True,
        ),
        Command("plan_list"),
        Command("plan_delete", (("id", _INTEGER),), changes_state=True),
    )
}


def _is(kind: str, v: Any) -> bool:
    if kind == _STRING:
        return isinstance(v, str)
    if kind == _BOOL:
        return isinstance(v, bool)
    if kind == _INTEGER:
        return type(v) is int
    if kind == _NUMBER:
        return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
    if kind == _NUMBERS5:
        return isinstance(v, list) and len(v) == 5 and all(_is(_NUMBER, x) for x in v)
    raise AssertionError(kind)


def check_request(body: dict[str, Any]) -> Command:
    """The request's row of :data:`COMMANDS`, or :class:`CommandError` saying what is wrong."""
    command = COMMANDS.get(body.get("cmd"))  # type: ignore[arg-type]
    if command is None:
        raise CommandError(f"unknown command {body.get('cmd')!r} (known: {', '.join(COMMANDS)})")
    fields = dict(command.required) | dict(command.optional)
    unknown = set(body) - {"cmd", *fields}
    if unknown:
        raise CommandError(f"{command.name}: unknown field(s) {', '.join(sorted(unknown))}")
    for name, kind in command.required:
        if name not in body:
            raise CommandError(f"{command.name}: field {name!r} ({kind}) is missing")
    for name, kind in fields.items():
        if name in body and not _is(kind, body[name]):
            raise CommandError(
                f"{command.name}: field {name!r} must be {kind}, got {body[name]!r:.60}"
            )
    return command


class Telecommands:
    """Answers ground for one :class:`~flightsw.adcs_thread.AdcsThread`."""

    def __init__(
        self,
        thread: AdcsThread,
        reader: HousekeepingReader | None = None,
        allowed: Callable[[Peer], bool] | None = None,
        health: Callable[[], dict[str, Any]] | None = None,
    ) -> None:
        self.thread = thread
        self.uplink = thread.uplink
        self.reader = reader
        self.allowed = allowed
        self.health = health  # the flight process's own (server, storage): for status
        self.refused = 0
        self.internal_errors = 0

    def handle(self, body: dict[str, Any], peer: Peer | None = None) -> dict[str, Any]:
        try:
            command = check_request(body)
            if command.changes_state and peer is not None and self.allowed is not None:
                if not self.allowed(peer):
                    raise Denied(f"{command.name}: uid {peer.uid} may not change the flight state")
            reply = getattr(self, "_" + command.name)(body)
            if command.changes_state and command.logged:
                log.info("accepted %s", _summary(body))
                self.thread.event("UPLOAD_ACCEPTED", "INFO", f"accepted {_summary(body)}")
            return reply
        except (CommandError, ConfigError, TleError, StateError, StorageError, NotPersisted) as e:
            self.refused += 1
            if body.get("cmd") in COMMANDS and COMMANDS[body["cmd"]].changes_state:
                log.warning("refused %s: %s", _summary(body), e)
                self.thread.event("UPLOAD_REFUSED", "LOW", f"refused {_summary(body)}: {e}")
            return {"ok": False, "error": str(e)}
        except Exception as exc:  # a bug must not end the server thread, nor hide
            self.internal_errors += 1
            log.exception("internal error answering %s", _summary(body))
            return {"ok": False, "error": f"internal error: {type(exc).__name__}: {exc}"}

    # --- state-changing commands: validated, persisted, then acknowledged ----------------------

    def _upload(self, build: Callable[[cfgmod.AdcsConfig], cfgmod.AdcsConfig]) -> dict[str, Any]:
        with self.uplink.lock:
            new = build(self.uplink.config)
            warnings = self.thread.try_config(new)
            self.uplink.upload_config(new)
        reply: dict[str, Any] = {"ok": True, "persisted": self.uplink.config_file is not None}
        if warnings:
            reply["warnings"] = warnings
            for w in warnings:
                log.warning("upload: %s", w)
        return reply

    def _config_set(self, body: dict[str, Any]) -> dict[str, Any]:
        return self._upload(lambda c: cfgmod.with_value(c, body["key"], body["value"]))

    def _tle_upload(self, body: dict[str, Any]) -> dict[str, Any]:
        tle = (body["line1"].rstrip(), body["line2"].rstrip())
        return self._upload(lambda c: dataclasses.replace(c, tle=tle))

    def _blacklist(self, body: dict[str, Any]) -> dict[str, Any]:
        kind, index = body["kind"], body["index"]
        if kind not in ("sun", "panel", "mag", "coil"):
            raise CommandError(f"blacklist: kind {kind!r} is not sun, panel, mag or coil")

        def build(c: cfgmod.AdcsConfig) -> cfgmod.AdcsConfig:
            current = set(cfgmod.get_value(c, f"ads.blacklist.{kind}"))
            current.discard(index) if body.get("off") else current.add(index)
            return cfgmod.with_value(c, f"ads.blacklist.{kind}", str(sorted(current)))

        return self._upload(build)

    def _mode(self, body: dict[str, Any]) -> dict[str, Any]:
        mode = body["mode"].upper()
        if mode not in {m.value for m in FORCEABLE}:
            raise CommandError(f"mode {body['mode']!r} cannot be commanded (FS, DT, PS or CAM)")
        self.uplink.command_mode(mode)
        return {"ok": True}

    def _panels(self, body: dict[str, Any]) -> dict[str, Any]:
        values = np.array(body["values"], dtype=float)
        if np.any(values < 0):
            raise CommandError("panels: expected five non-negative readings")
        self.uplink.set_panels(values)
        return {"ok": True}

    def _plan_add(self, body: dict[str, Any]) -> dict[str, Any]:
        try:
            entry_id = self.uplink.add_plan_entry(
                float(body["start"]),
                float(body["end"]),
                float(body["lat"]),
                float(body["lon"]),
                now=self.thread.utc_now(),
            )
        except ValueError as exc:
            raise CommandError(f"plan_add: {exc}") from None
        return {"ok": True, "id": entry_id}

    def _plan_delete(self, body: dict[str, Any]) -> dict[str, Any]:
        try:
            self.uplink.delete_plan_entry(body["id"])
        except ValueError as exc:
            raise CommandError(f"plan_delete: {exc}") from None
        return {"ok": True}

    # --- reading ------------------------------------------------------------------------------

    def _plan_list(self, body: dict[str, Any]) -> dict[str, Any]:
        plan = self.uplink.plan(self.thread.utc_now())
        return {"ok": True, "plan": [dataclasses.asdict(e) for e in plan]}

    def _config_get(self, body: dict[str, Any]) -> dict[str, Any]:
        # The acknowledged configuration: what the next tick flies.
        return {"ok": True, "value": cfgmod.get_value(self.uplink.config, body.get("key"))}

    def _reader(self) -> HousekeepingReader:
        if self.reader is None:
            raise CommandError("no housekeeping store (run with --db)")
        return self.reader

    def _hk_latest(self, body: dict[str, Any]) -> dict[str, Any]:
        r = self._reader().latest()
        return {"ok": True, "record": r.to_json() if r else None}

    def _hk_range(self, body: dict[str, Any]) -> dict[str, Any]:
        limit = body.get("limit", DEFAULT_RANGE_RECORDS)
        if limit < 1:
            raise CommandError(f"hk_range: limit must be at least 1, got {limit}")
        served = min(limit, MAX_RANGE_RECORDS)
        rows = self._reader().query(
            body["t0"], body["t1"], limit=served + 1, after_id=body.get("after_id", 0)
        )
        more = len(rows) > served
        rows = rows[:served]
        reply: dict[str, Any] = {"ok": True, "records": [r.to_json() for r in rows]}
        reply["truncated"] = more
        if more:
            reply["next_after_id"] = rows[-1].id
        if limit > MAX_RANGE_RECORDS:
            reply["limit_capped_at"] = MAX_RANGE_RECORDS
        return reply

    def _status(self, body: dict[str, Any]) -> dict[str, Any]:
        return {"ok": True, **status(self.thread), **(self.health() if self.health else {})}


def status(thread: AdcsThread) -> dict[str, Any]:
    """What ``status`` reports of the thread (read from the server's thread: only
    references the tick replaces whole, or lists it appends to)."""
    return {
        **telemetry.status(
            thread.last,
            thread.modes.mode.value,
            thread.config.ads.operation.value,
            thread.panels,
            thread.counters,
            thread.auto_excluded_names(),
        ),
        "transitions": [
            [t.t, t.source.value, t.target.value, t.label, t.cause]
            for t in thread.modes.transitions[-20:]
        ],
        "bus": thread.pic.counters.as_dict(),
        "resyncs": thread.modes.resyncs,
        "storage": thread.store.status() if thread.store else None,
    }


def _summary(body: dict[str, Any]) -> str:
    text = " ".join(f"{k}={v!r}" for k, v in body.items() if k != "cmd")
    return f"{body.get('cmd')} {text[:200]}"
