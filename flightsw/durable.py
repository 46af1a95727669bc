"""What the flight process keeps across a power cut, and the guard that one process owns it.

* :func:`atomic_write_text`: a temporary file beside the target, fsync, rename over the
  target, fsync the directory. A cut leaves the old or the new file, never a mix.
* :class:`InstanceLock`: an ``fcntl.flock`` on ``PATH.lock``. The kernel drops it when the
  holder dies (SIGKILL included), so a stale lock never blocks a restart, and a second
  instance is refused with the holder's pid instead of sharing a database or a socket.
* :class:`StateFile`: what ground commanded that is not configuration — the commanded
  mode and the flight plan — written before the command is acknowledged.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import math
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

FILE_MODE = 0o640  # owner read/write, group read, nobody else


class StateError(Exception):
    """A state file that cannot be read or written; the message says which and why."""


class AlreadyRunning(StateError):
    """Another flight process holds the lock of a file this one would use."""


def atomic_write_text(path: str | Path, text: str, mode: int = FILE_MODE) -> None:
    """Replace ``path`` by ``text`` atomically and durably (raises ``OSError``)."""
    path = Path(path)
    directory = path.parent
    directory.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=directory)
    try:
        with os.fdopen(fd, "w") as f:
            os.fchmod(f.fileno(), mode)
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    dir_fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


class InstanceLock:
    """An exclusive ``flock`` on ``PATH.lock``, held for the life of the process."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(f"{path}.lock")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT, FILE_MODE)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.pread(self._fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(self._fd)
            raise AlreadyRunning(
                f"{path} is in use by another adcs run (pid {holder}, lock {self.path})"
            ) from None
        try:  # the holder's pid, for the message of whoever is refused (best effort)
            os.ftruncate(self._fd, 0)
            os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)
        except OSError:
            pass

    def release(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)  # closing drops the flock
            self._fd = -1


@dataclass(frozen=True)
class StoredPlanEntry:
    """A flight-plan entry as ground acknowledged it (UTC unix seconds, degrees)."""

    id: int
    start: float
    end: float
    lat: float
    lon: float

    def __post_init__(self) -> None:
        for name in ("start", "end", "lat", "lon"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise StateError(f"plan entry {name} = {v!r}: expected a finite number")
        if isinstance(self.id, bool) or not isinstance(self.id, int) or self.id < 1:
            raise StateError(f"plan entry id = {self.id!r}: expected a positive integer")


@dataclass(frozen=True)
class GroundState:
    """The commanded mode (``None``: none since the state was made) and the flight plan."""

    mode: str | None = None
    plan: tuple[StoredPlanEntry, ...] = ()
    next_plan_id: int = 1

    def to_json(self) -> dict[str, Any]:
        return {
            "mode": self.mode,
            "plan": [asdict(e) for e in self.plan],
            "next_plan_id": self.next_plan_id,
        }

    @classmethod
    def from_json(cls, data: Any) -> GroundState:
        if not isinstance(data, dict) or set(data) - {"mode", "plan", "next_plan_id"}:
            raise StateError("expected an object with mode, plan and next_plan_id")
        mode = data.get("mode")
        if mode is not None and mode not in ("FS", "DT", "PS", "CAM"):
            raise StateError(f"mode = {mode!r}: expected FS, DT, PS, CAM or null")
        plan = data.get("plan", [])
        if not isinstance(plan, list) or not all(isinstance(e, dict) for e in plan):
            raise StateError("plan: expected a list of entries")
        try:
            entries = tuple(StoredPlanEntry(**e) for e in plan)
        except TypeError as exc:
            raise StateError(f"plan entry: {exc}") from None
        next_id = data.get("next_plan_id", 1)
        if isinstance(next_id, bool) or not isinstance(next_id, int) or next_id < 1:
            raise StateError(f"next_plan_id = {next_id!r}: expected a positive integer")
        return cls(mode, entries, max([next_id, *(e.id + 1 for e in entries)]))


class StateFile:
    """:class:`GroundState` as JSON, replaced atomically."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def load(self) -> GroundState:
        """The stored state; an empty one if there is none yet. Raises :class:`StateError`
        for a file that exists but is not a state this code wrote."""
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            return GroundState()
        except (OSError, UnicodeDecodeError) as exc:
            raise StateError(f"{self.path}: {exc}") from None
        try:
            return GroundState.from_json(json.loads(text))
        except (ValueError, RecursionError) as exc:
            raise StateError(f"{self.path}: {exc}") from None

    def save(self, state: GroundState) -> None:
        atomic_write_text(self.path, json.dumps(state.to_json(), indent=1) + "\n")
