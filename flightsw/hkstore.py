"""Housekeeping store (S1.2): one SQLite row per tick, never overwritten.

* Rows are keyed by an autoincrement ``id`` and carry ``(boot, tick)``: every start of
  the flight process is a new boot (table ``boots``), and rows are only ever inserted, so
  a restart can never write over the rows of an earlier one. ``t`` (UTC of the tick) is
  data, not a key.
* Retention counts rows, not the clock: the oldest rows beyond ``retention_days`` of
  ticks are deleted (every :data:`RETENTION_EVERY` rows: for a moment up to that many
  more are kept). A clock that jumps ahead (a boot 30 days in the future) deletes
  nothing; the jump is noted in the boot's row and in housekeeping.
* WAL journal with ``synchronous=FULL``: a committed row survives a power cut. Rows are
  committed every ``commit_every`` ticks; readers (:class:`HousekeepingReader`, on their
  own connection in the command server's threads) see committed rows only, so what is
  served to ground is what a power cut keeps.
* Storage faults never reach the tick. A full disk or a read-only file system makes the
  store *degraded*: records wait in a bounded backlog in memory, storage is retried every
  ``retry_every`` appends, and the backlog is written when it works again. A damaged
  database (bad header, bad pages) is moved aside (``hk.db.corrupt-N``) and a new one
  started. :attr:`HousekeepingStore.health` reports all of it.
"""

from __future__ import annotations

import json
import logging
import os
import sqlite3
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

log = logging.getLogger("adcs.storage")

SCHEMA = """
CREATE TABLE IF NOT EXISTS boots (
    boot INTEGER PRIMARY KEY AUTOINCREMENT,
    started_utc REAL,            -- the first tick's UTC as this boot's clock had it
    note TEXT                    -- e.g. the clock's jump against the last stored row
);
CREATE TABLE IF NOT EXISTS hk (
    id INTEGER PRIMARY KEY AUTOINCREMENT,
    boot INTEGER NOT NULL,       -- boots.boot
    tick INTEGER NOT NULL,       -- deadline number within the boot
    t REAL NOT NULL,             -- UTC unix seconds of the tick (data, not a key)
    mode TEXT NOT NULL,          -- the OBC's mode
    pic_mode TEXT,               -- what the PIC reported
    error INTEGER,               -- the PIC's error vector
    raw BLOB,                    -- the 31 bytes of the housekeeping frame as received
    samples TEXT,                -- decoded samples, JSON
    q TEXT,                      -- attitude [q1, q2, q3, q4] or null
    w TEXT,                      -- body rate, rad/s, or null
    validity TEXT,               -- measurement validity and estimate source, JSON
    lateness REAL,               -- tick start minus its deadline, s
    bus TEXT                     -- PIC client counters, JSON
);
CREATE INDEX IF NOT EXISTS hk_t ON hk (t);
"""

COLUMNS = (
    "boot",
    "tick",
    "t",
    "mode",
    "pic_mode",
    "error",
    "raw",
    "samples",
    "q",
    "w",
    "validity",
    "lateness",
    "bus",
)
_INSERT = f"INSERT INTO hk ({', '.join(COLUMNS)}) VALUES ({', '.join('?' * len(COLUMNS))})"
_SELECT = f"SELECT id, {', '.join(COLUMNS)} FROM hk"

BACKLOG_RECORDS = 3600  # an hour of ticks held in memory while storage is degraded
RETRY_EVERY = 10  # appends between two attempts to recover storage
CLOCK_JUMP_S = 3600.0  # a boot this far from the last stored row is noted
RETENTION_EVERY = 64  # rows between two deletions of what is past retention


class StorageError(Exception):
    """A query the database could not answer (damaged, missing, locked)."""


@dataclass(frozen=True)
class HkRecord:
    t: float
    tick: int
    mode: str
    pic_mode: str | None
    error: int | None
    raw: bytes | None
    samples: dict[str, int] | None
    q: list[float] | None
    w: list[float] | None
    validity: dict[str, Any]
    lateness: float
    bus: dict[str, int]
    boot: int | None = None  # set by the store
    id: int | None = None  # set by the store

    def to_json(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "boot": self.boot,
            "t": self.t,
            "tick": self.tick,
            "mode": self.mode,
            "pic_mode": self.pic_mode,
            "error": self.error,
            "raw": self.raw.hex() if self.raw is not None else None,
            "samples": self.samples,
            "q": self.q,
            "w": self.w,
            "validity": self.validity,
            "lateness": self.lateness,
            "bus": self.bus,
        }


@dataclass
class StoreHealth:
    """What :attr:`HousekeepingStore.health` reports (in ``status`` and in the log)."""

    state: str = "ok"  # ok | degraded
    failures: int = 0  # storage operations that failed
    recoveries: int = 0
    dropped: int = 0  # records lost because the backlog was full
    last_error: str | None = None
    quarantined: list[str] = field(default_factory=list)
    clock_note: str | None = None

    def as_dict(self, backlog: int) -> dict[str, Any]:
        return {
            "state": self.state,
            "failures": self.failures,
            "recoveries": self.recoveries,
            "backlog": backlog,
            "dropped": self.dropped,
            "last_error": self.last_error,
            "quarantined": list(self.quarantined),
            "clock_note": self.clock_note,
        }


def _connect(path: str) -> sqlite3.Connection:
    db = sqlite3.connect(path, isolation_level=None, timeout=5.0, check_same_thread=False)
    db.execute("PRAGMA journal_mode=WAL")
    db.execute("PRAGMA synchronous=FULL")
    return db


def _create(db: sqlite3.Connection) -> None:
    """The tables and index, and a database of the first layout (``t`` the primary key)
    carried over as boot 1, in one transaction."""
    columns = [row[1] for row in db.execute("PRAGMA table_info(hk)")]
    old_layout = bool(columns) and "id" not in columns
    db.execute("BEGIN IMMEDIATE")
    if old_layout:
        db.execute("ALTER TABLE hk RENAME TO hk_v1")
    for statement in SCHEMA.split(";"):
        if statement.strip():
            db.execute(statement)
    if old_layout:
        db.execute("INSERT INTO boots (started_utc, note) VALUES (NULL, 'migrated from v1')")
        old = [c for c in COLUMNS if c != "boot"]
        boot = db.execute("SELECT max(boot) FROM boots").fetchone()[0]
        db.execute(
            f"INSERT INTO hk ({', '.join(COLUMNS)}) "
            f"SELECT {boot}, {', '.join(old)} FROM hk_v1 ORDER BY t"
        )
        db.execute("DROP TABLE hk_v1")
    db.execute("COMMIT")


class HousekeepingStore:
    """The tick's writer. :meth:`append` never raises: faults degrade the store."""

    def __init__(
        self,
        path: str | Path,
        retention_days: float = 14.0,
        commit_every: int = 1,
        period_s: float = 1.0,
        retry_every: int = RETRY_EVERY,
    ) -> None:
        self.path = str(path)
        self.max_rows = max(1, round(retention_days * 86400.0 / period_s))
        self.commit_every = commit_every
        self.retry_every = retry_every
        self.health = StoreHealth()
        self.boot: int | None = None
        self.db: sqlite3.Connection | None = None
        self._backlog: deque[HkRecord] = deque()
        self._txn: list[HkRecord] = []  # appended, not yet committed
        self._since_failure = 0
        self._open()

    # --- opening, quarantine, recovery -----------------------------------------------------

    def _open(self, attempts: int = 3) -> bool:
        """Open (or make) the database; False when storage failed (then degraded)."""
        if attempts == 0:
            self._failed(sqlite3.DatabaseError("a new database was damaged again at once"))
            return False
        try:
            db = _connect(self.path)
            try:
                ok = db.execute("PRAGMA quick_check").fetchone()[0] == "ok"
                if ok:
                    _create(db)
            except sqlite3.DatabaseError:
                db.close()
                raise
        except sqlite3.OperationalError as exc:  # full, read-only, no such directory
            self._failed(exc)
            return False
        except sqlite3.DatabaseError as exc:  # not a database, malformed
            return self._quarantine(str(exc)) and self._open(attempts - 1)
        if not ok:
            db.close()
            return self._quarantine("integrity check failed") and self._open(attempts - 1)
        self.db = db
        with_permissions(self.path)
        return True

    def _quarantine(self, why: str) -> bool:
        """Move a damaged database aside (kept for ground to look at); False if it cannot."""
        n = 1
        while os.path.exists(f"{self.path}.corrupt-{n}"):
            n += 1
        target = f"{self.path}.corrupt-{n}"
        try:
            for suffix in ("", "-wal", "-shm"):
                if os.path.exists(self.path + suffix):
                    os.replace(self.path + suffix, target + suffix)
        except OSError as exc:
            self._failed(exc)
            return False
        self.health.quarantined.append(target)
        log.error("housekeeping database %s damaged (%s): moved to %s", self.path, why, target)
        return True

    def _failed(self, exc: Exception) -> None:
        self.health.failures += 1
        self.health.last_error = f"{type(exc).__name__}: {exc}"
        self._since_failure = 0
        if self.health.state != "degraded":
            log.error("housekeeping storage degraded: %s (kept in memory, retrying)", exc)
        self.health.state = "degraded"

    def _start_boot(self, first: HkRecord) -> None:
        assert self.db is not None
        row = self.db.execute("SELECT t FROM hk ORDER BY id DESC LIMIT 1").fetchone()
        note = None
        if row is not None and abs(first.t - row[0]) > CLOCK_JUMP_S:
            ahead = first.t - row[0]
            note = f"clock {ahead:+.0f} s against the last stored row"
            self.health.clock_note = note
            log.warning("new boot: %s (retention counts rows: nothing is deleted for it)", note)
        cur = self.db.execute(
            "INSERT INTO boots (started_utc, note) VALUES (?, ?)", (first.t, note)
        )
        self.boot = cur.lastrowid

    def _recover(self) -> None:
        if self.db is None and not self._open():
            return
        try:
            self._write(list(self._backlog))
        except sqlite3.Error as exc:
            self._write_failed(exc)
            return
        self._backlog.clear()
        self.health.state = "ok"
        self.health.recoveries += 1
        log.warning("housekeeping storage recovered")

    # --- writing ---------------------------------------------------------------------------

    def append(self, r: HkRecord) -> None:
        if self.health.state == "degraded":
            self._hold([r])
            self._since_failure += 1
            if self._since_failure >= self.retry_every:
                self._since_failure = 0
                self._recover()
            return
        self._txn.append(r)
        if len(self._txn) >= self.commit_every:
            self.commit()

    def commit(self) -> None:
        if not self._txn or self.health.state == "degraded":
            return
        records, self._txn = self._txn, []
        try:
            self._write(records)
        except sqlite3.Error as exc:
            self._hold(records)
            self._write_failed(exc)

    def _write(self, records: list[HkRecord]) -> None:
        if not records:
            return
        db = self.db
        assert db is not None
        try:
            db.execute("BEGIN IMMEDIATE")
            if self.boot is None:
                self._start_boot(records[0])
            last_id = 0
            for r in records:
                last_id = db.execute(_INSERT, _row(self.boot, r)).lastrowid or 0
            if last_id % RETENTION_EVERY < len(records):  # beyond retention, in batches
                db.execute("DELETE FROM hk WHERE id <= ?", (last_id - self.max_rows,))
            db.execute("COMMIT")
        except sqlite3.Error:
            if db.in_transaction:
                try:
                    db.execute("ROLLBACK")
                except sqlite3.Error:
                    pass
            raise

    def _write_failed(self, exc: sqlite3.Error) -> None:
        self._failed(exc)
        if not isinstance(exc, sqlite3.OperationalError):  # damage, not a full disk
            self._close_db()
            self._quarantine(str(exc))
            self.boot = None

    def _hold(self, records: list[HkRecord]) -> None:
        self._backlog.extend(records)
        while len(self._backlog) > BACKLOG_RECORDS:
            self._backlog.popleft()
            self.health.dropped += 1

    # --- reading (the tick's own connection; ground reads through HousekeepingReader) ---

    def reader(self) -> HousekeepingReader:
        return HousekeepingReader(self.path)

    def latest(self) -> HkRecord | None:
        return self.reader().latest()

    def range(self, t0: float, t1: float, limit: int = 100_000) -> list[HkRecord]:
        return self.reader().query(t0, t1, limit=limit)

    def query(self, *args: Any, **kwargs: Any) -> list[HkRecord]:
        return self.reader().query(*args, **kwargs)

    def count(self) -> int:
        return self.reader().count()

    def status(self) -> dict[str, Any]:
        return self.health.as_dict(len(self._backlog) + len(self._txn))

    def _close_db(self) -> None:
        if self.db is not None:
            try:
                self.db.close()
            except sqlite3.Error:
                pass
            self.db = None

    def close(self) -> None:
        self.commit()
        if self._backlog and self.db is not None:
            self._recover()
        if self.db is not None and self.health.state == "ok":
            try:  # retention exactly, at rest
                self.db.execute(
                    "DELETE FROM hk WHERE id <= (SELECT max(id) FROM hk) - ?", (self.max_rows,)
                )
            except sqlite3.Error as exc:
                self._failed(exc)
        self._close_db()


class HousekeepingReader:
    """Read-only queries on a connection of their own (any thread). Raises
    :class:`StorageError` for a database that cannot answer."""

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)

    def _run(self, sql: str, args: tuple | list = ()) -> list[tuple]:
        if not os.path.exists(self.path):
            return []
        try:
            db = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=5.0)
            try:
                return db.execute(sql, args).fetchall()
            finally:
                db.close()
        except sqlite3.Error as exc:
            raise StorageError(f"housekeeping database: {exc}") from None

    def latest(self) -> HkRecord | None:
        rows = self._run(f"{_SELECT} ORDER BY id DESC LIMIT 1")
        return _record(rows[0]) if rows else None

    def query(
        self,
        t0: float | None = None,
        t1: float | None = None,
        order: str = "ASC",
        limit: int = 100_000,
        after_id: int = 0,
    ) -> list[HkRecord]:
        """Rows with ``t0 <= t <= t1`` in storage order (``id``), after ``after_id``."""
        sql = f"{_SELECT} WHERE t >= ? AND t <= ? AND id > ?"
        sql += f" ORDER BY id {'DESC' if order == 'DESC' else 'ASC'} LIMIT ?"
        lo = -1e18 if t0 is None else t0
        hi = 1e18 if t1 is None else t1
        return [_record(row) for row in self._run(sql, (lo, hi, after_id, limit))]

    def records(self, ids: list[int]) -> dict[int, HkRecord]:
        """The rows with these ids (those that exist), by id."""
        out: dict[int, HkRecord] = {}
        for i in range(0, len(ids), 500):
            chunk = ids[i : i + 500]
            sql = f"{_SELECT} WHERE id IN ({', '.join('?' * len(chunk))})"
            out.update((r.id, r) for r in map(_record, self._run(sql, chunk)))  # type: ignore[misc]
        return out

    def count(self) -> int:
        rows = self._run("SELECT count(*) FROM hk")
        return rows[0][0] if rows else 0

    def boots(self) -> list[tuple[int, float | None, str | None]]:
        return [tuple(r) for r in self._run("SELECT boot, started_utc, note FROM boots")]


def with_permissions(path: str) -> None:
    """The database and its journals are for the flight process and its group (0640)."""
    for suffix in ("", "-wal", "-shm"):
        try:
            os.chmod(path + suffix, 0o640)
        except OSError:
            pass


def _j(value: Any) -> str | None:
    return None if value is None else json.dumps(value)


def _row(boot: int | None, r: HkRecord) -> tuple:
    return (
        boot,
        r.tick,
        r.t,
        r.mode,
        r.pic_mode,
        r.error,
        r.raw,
        _j(r.samples),
        _j(r.q),
        _j(r.w),
        _j(r.validity),
        r.lateness,
        _j(r.bus),
    )


def _record(row: tuple) -> HkRecord:
    row_id, boot, tick, t, mode, pic_mode, error, raw, samples, q, w, validity, lateness, bus = row
    load = lambda s: None if s is None else json.loads(s)  # noqa: E731
    return HkRecord(
        t,
        tick,
        mode,
        pic_mode,
        error,
        raw,
        load(samples),
        load(q),
        load(w),
        load(validity) or {},
        lateness,
        load(bus) or {},
        boot,
        row_id,
    )


def integrity_ok(path: str | Path) -> bool:
    db = sqlite3.connect(str(path))
    try:
        return db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    finally:
        db.close()
