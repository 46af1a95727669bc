"""The DHCS command link (S1.3–S1.5, S2): a local Unix-domain socket, JSON lines.

Every request is one JSON object on one line with a ``cmd`` field; every reply is one JSON
object with ``ok`` and, when false, ``error``. The commands are the table of
:mod:`flightsw.telecommands`; they are answered in the server's threads, never in the tick.

The link is built to outlive its clients:

* a line is read at most :data:`MAX_LINE` bytes at a time; a longer one is refused and the
  connection closed, so no client can make the process hold more than that;
* JSON nested deeper than :data:`MAX_NESTING` is refused before it is decoded;
* at most :data:`MAX_CLIENTS` connections are served at once (the rest wait in the
  listen backlog), each closed after :data:`IDLE_TIMEOUT_S` without a request;
* ``accept()`` failing (no descriptors left, no threads) is logged and retried: the link
  comes back by itself when the resource does;
* each connection's peer is known (``SO_PEERCRED``): commands that change the flight
  state are for the peers :class:`Access` allows.

:class:`CommandServer` binds only where nothing is, or where a stale socket of its own
was left (the caller holds the instance lock of ``PATH``): any other file at the path is
left alone and the server refuses to start.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import socket
import stat
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

log = logging.getLogger("adcs.dhcs")

MAX_LINE = 64 * 1024
MAX_NESTING = 16
MAX_CLIENTS = 16
LISTEN_BACKLOG = 512  # clients beyond MAX_CLIENTS wait here (and then retry)
IDLE_TIMEOUT_S = 10.0  # a client that holds a slot without asking is let go
ACCEPT_RETRY_S = 0.5
REPLY_TIMEOUT_S = 30.0
DEFAULT_SOCKET = "/run/adcs/adcs.sock"


class LinkError(Exception):
    """The command socket cannot be served (something else is at its path)."""


SO_PEERGROUPS = getattr(socket, "SO_PEERGROUPS", 59)  # Linux ≥ 4.13; Python may not name it


@dataclass(frozen=True)
class Peer:
    """Who is at the other end of a connection, as the kernel says (not as it claims)."""

    pid: int
    uid: int
    gid: int
    supplementary: tuple[int, ...] = ()

    def groups(self) -> set[int]:
        return {self.gid, *self.supplementary}


def peer_of(conn: socket.socket) -> Peer:
    creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    pid, uid, gid = struct.unpack("3i", creds)
    try:
        raw = conn.getsockopt(socket.SOL_SOCKET, SO_PEERGROUPS, 4 * 256)
        groups = struct.unpack(f"{len(raw) // 4}I", raw)
    except OSError:
        groups = ()
    return Peer(pid, uid, gid, tuple(groups))


@dataclass(frozen=True)
class Access:
    """Who may change the flight state: root, the flight process's own user, and the
    listed users and groups. Anyone who can open the socket may read."""

    uids: frozenset[int] = frozenset()
    gids: frozenset[int] = frozenset()

    def allows(self, peer: Peer) -> bool:
        if peer.uid in (0, os.getuid()) or peer.uid in self.uids:
            return True
        return bool(self.gids and self.gids & peer.groups())


def nesting_depth(text: str) -> int:
    """How deep ``[`` and ``{`` nest in ``text`` (an upper bound: strings are not skipped),
    counted before a parser that recurses is given it."""
    depth = deepest = 0
    for c in text:
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth = max(depth - 1, 0)
    return deepest


def parse_request(line: bytes) -> dict[str, Any]:
    """Decode one request line, or raise ValueError with a message for the client."""
    if len(line) > MAX_LINE:
        raise ValueError(f"request longer than {MAX_LINE} bytes")
    if (b"[" in line or b"{" in line) and nesting_depth(line.decode("latin-1")) > MAX_NESTING:
        raise ValueError(f"request nested deeper than {MAX_NESTING} levels")
    try:
        body = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"not a JSON object: {exc}") from None
    if not isinstance(body, dict):
        raise ValueError("a request is a JSON object")
    if not isinstance(body.get("cmd"), str):
        raise ValueError("a request needs a string field 'cmd'")
    return body


def prepare_socket_path(path: str) -> None:
    """Make the socket's directory (0750) and remove a stale socket of ours. The caller
    holds the instance lock of ``path``, so a socket found there is stale; anything that
    is not a socket is refused."""
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, mode=0o750, exist_ok=True)
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    if not stat.S_ISSOCK(st.st_mode):
        raise LinkError(f"{path} exists and is not a socket: not touching it")
    if st.st_uid != os.getuid():
        raise LinkError(f"{path} is a socket of uid {st.st_uid}, not ours: not touching it")
    os.unlink(path)


class CommandServer:
    """Serves ``handle(body, peer) -> reply`` on the Unix socket ``path``."""

    def __init__(
        self,
        path: str,
        handle: Callable[[dict[str, Any], Peer], dict[str, Any]],
        max_clients: int = MAX_CLIENTS,
        idle_timeout_s: float = IDLE_TIMEOUT_S,
    ) -> None:
        self.path = path
        self.handle = handle
        self.idle_timeout_s = idle_timeout_s
        self.accept_failures = 0
        self.oversize = 0
        self.served = 0
        prepare_socket_path(path)
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        old = os.umask(0o117)  # the socket is born 0660, never briefly wider
        try:
            self._sock.bind(path)
        finally:
            os.umask(old)
        self._inode = os.stat(path).st_ino
        self._sock.listen(LISTEN_BACKLOG)
        self._sock.settimeout(1.0)  # so close() is seen
        self._slots = threading.BoundedSemaphore(max_clients)
        self._running = True
        self._thread = threading.Thread(target=self._accept, name="dhcs", daemon=True)
        self._thread.start()

    def status(self) -> dict[str, int]:
        return {
            "served": self.served,
            "accept_failures": self.accept_failures,
            "oversize_requests": self.oversize,
        }

    def _accept(self) -> None:
        while self._running:
            if not self._slots.acquire(timeout=1.0):
                continue
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                self._slots.release()
                continue
            except OSError as exc:
                self._slots.release()
                if not self._running:
                    return
                self._accept_failed(exc)
                continue
            try:
                threading.Thread(target=self._serve, args=(conn,), daemon=True).start()
            except RuntimeError as exc:  # no thread could be started
                conn.close()
                self._slots.release()
                self._accept_failed(exc)

    def _accept_failed(self, exc: Exception) -> None:
        """Out of descriptors or threads: wait and try again, the tick goes on meanwhile."""
        self.accept_failures += 1
        if self.accept_failures == 1 or getattr(exc, "errno", None) not in (
            errno.EMFILE,
            errno.ENFILE,
        ):
            log.error("command link: accept failed (%s), retrying", exc)
        time.sleep(ACCEPT_RETRY_S)

    def _serve(self, conn: socket.socket) -> None:
        try:
            conn.settimeout(self.idle_timeout_s)
            peer = peer_of(conn)
            with conn.makefile("rb") as reader:
                while self._running:
                    line = reader.readline(MAX_LINE + 1)
                    if not line:
                        return
                    if len(line) > MAX_LINE and not line.endswith(b"\n"):
                        self.oversize += 1
                        self._reply(
                            conn, {"ok": False, "error": f"request longer than {MAX_LINE} bytes"}
                        )
                        return  # the rest of that line is not read: the connection ends
                    try:
                        body = parse_request(line.strip())
                    except ValueError as exc:
                        reply = {"ok": False, "error": str(exc)}
                    else:
                        reply = self.handle(body, peer)
                    self.served += 1
                    if not self._reply(conn, reply):
                        return
        except (OSError, ValueError):
            return  # the client went, timed out, or its socket failed: nothing to answer
        finally:
            conn.close()
            self._slots.release()

    @staticmethod
    def _reply(conn: socket.socket, reply: dict[str, Any]) -> bool:
        try:
            conn.sendall((json.dumps(reply) + "\n").encode())
        except (OSError, TypeError, ValueError):
            return False
        return True

    def close(self) -> None:
        self._running = False
        try:
            self._sock.close()
        finally:
            try:  # ours only: the inode we bound
                if os.stat(self.path).st_ino == self._inode:
                    os.unlink(self.path)
            except OSError:
                pass


class ClientError(Exception):
    """The command socket could not be reached, or did not answer in one JSON line."""


def send(path: str, body: dict[str, Any], timeout: float = REPLY_TIMEOUT_S) -> dict[str, Any]:
    """Client: one request, one reply. Refuses a socket owned by another user than root
    or the caller (a socket in a shared directory can be planted)."""
    try:
        st = os.stat(path)
    except OSError as exc:
        raise ClientError(f"cannot reach {path}: {exc.strerror}") from None
    if not stat.S_ISSOCK(st.st_mode):
        raise ClientError(f"{path} is not a socket")
    if st.st_uid not in (0, os.getuid()):
        raise ClientError(f"{path} belongs to uid {st.st_uid}: not trusted")
    data = b""
    deadline = time.monotonic() + timeout
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
            s.settimeout(timeout)
            while True:
                try:
                    s.connect(path)
                    break
                except BlockingIOError:  # the backlog is full: the server is busy, wait
                    if time.monotonic() > deadline:
                        raise ClientError(f"{path}: busy for {timeout:.0f} s") from None
                    time.sleep(0.02)
            s.sendall((json.dumps(body) + "\n").encode())
            while not data.endswith(b"\n"):
                chunk = s.recv(65536)
                if not chunk:
                    break
                data += chunk
    except (ConnectionResetError, BrokenPipeError):
        data = b""  # the far end closed: said below, like a close without a reply
    except TimeoutError:
        raise ClientError(
            f"{path}: no answer in {timeout:.0f} s; a command that changes state may still "
            "have been carried out: read it back"
        ) from None
    except OSError as exc:
        raise ClientError(f"{path}: {exc}") from None
    try:
        reply = json.loads(data.decode())
    except (UnicodeDecodeError, ValueError):
        raise ClientError(
            f"{path}: the flight process closed the link without a reply"
            if not data
            else f"{path}: an answer that is not JSON: {data[:80]!r}"
        ) from None
    if not isinstance(reply, dict):
        raise ClientError(f"{path}: an answer that is not a JSON object")
    return reply
