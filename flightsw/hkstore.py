"""Housekeeping store (S1.2): one SQLite row per tick, kept for a bounded time.

WAL journal with ``synchronous=FULL``: a committed row survives a power cut. Rows are
committed every ``commit_every`` ticks; a row counts as acknowledged (served to the DHCS)
only once it is committed. Rows older than the retention are deleted as new ones arrive.
"""

from __future__ import annotations

import json
import sqlite3
from dataclasses import dataclass
from pathlib import Path
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS hk (
    t REAL PRIMARY KEY,          -- UTC unix seconds of the tick
    tick INTEGER NOT NULL,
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
"""

COLUMNS = (
    "t",
    "tick",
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
_INSERT = (
    f"INSERT OR REPLACE INTO hk ({', '.join(COLUMNS)}) VALUES ({', '.join('?' * len(COLUMNS))})"
)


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

    def to_json(self) -> dict[str, Any]:
        return {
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


class HousekeepingStore:
    def __init__(
        self, path: str | Path, retention_days: float = 14.0, commit_every: int = 1
    ) -> None:
        self.path = str(path)
        self.retention_s = retention_days * 86400.0
        self.commit_every = commit_every
        self.db = sqlite3.connect(self.path, isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.executescript(SCHEMA)
        self._uncommitted = 0
        self.committed_t: float | None = self._last_t()
        self._pending_t: float | None = self.committed_t

    def _last_t(self) -> float | None:
        row = self.db.execute("SELECT max(t) FROM hk").fetchone()
        return row[0]

    def append(self, r: HkRecord) -> None:
        if self._uncommitted == 0:
            self.db.execute("BEGIN")
        self.db.execute(
            _INSERT,
            (
                r.t,
                r.tick,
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
            ),
        )
        self._uncommitted += 1
        self._pending_t = r.t if self._pending_t is None else max(self._pending_t, r.t)
        if self._uncommitted >= self.commit_every:
            self.commit(r.t)

    def commit(self, now: float | None = None) -> None:
        if self._uncommitted == 0:
            return
        if now is not None:
            self.db.execute("DELETE FROM hk WHERE t < ?", (now - self.retention_s,))
        self.db.execute("COMMIT")
        self._uncommitted = 0
        self.committed_t = self._pending_t  # what was just written, without asking again

    def latest(self) -> HkRecord | None:
        rows = self.query(order="DESC", limit=1)
        return rows[0] if rows else None

    def range(self, t0: float, t1: float, limit: int = 100_000) -> list[HkRecord]:
        return self.query(t0, t1, limit=limit)

    def query(
        self,
        t0: float | None = None,
        t1: float | None = None,
        order: str = "ASC",
        limit: int = 100_000,
    ) -> list[HkRecord]:
        sql = f"SELECT {', '.join(COLUMNS)} FROM hk WHERE t >= ? AND t <= ?"
        if self.committed_t is not None:
            sql += " AND t <= ?"
        args: list[Any] = [t0 if t0 is not None else -1e18, t1 if t1 is not None else 1e18]
        if self.committed_t is not None:
            args.append(self.committed_t)
        sql += f" ORDER BY t {'DESC' if order == 'DESC' else 'ASC'} LIMIT ?"
        args.append(limit)
        return [_record(row) for row in self.db.execute(sql, args)]

    def count(self) -> int:
        return self.db.execute("SELECT count(*) FROM hk").fetchone()[0]

    def close(self) -> None:
        self.commit()
        self.db.close()


def _j(value: Any) -> str | None:
    return None if value is None else json.dumps(value)


def _record(row: tuple) -> HkRecord:
    t, tick, mode, pic_mode, error, raw, samples, q, w, validity, lateness, bus = row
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
    )


def integrity_ok(path: str | Path) -> bool:
    db = sqlite3.connect(str(path))
    try:
        return db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    finally:
        db.close()
