"""The DHCS command interface (S1.3–S1.5, S2): a local Unix-domain socket, JSON lines.

Every request is one JSON object on one line with a ``cmd`` field; every reply is one JSON
object with ``ok`` and, when false, ``error``. Requests are queued and answered by the ADCS
thread at its next tick, so the flight state is only ever touched from that thread.
Malformed input is answered at once with an error and never reaches the flight state.

========================= ===================================================================
``status``                mode, PIC mode, last attitude, counters
``mode`` mode=FS|DT|PS|CAM force or command a mode
``config_get`` [key]      the configuration, or one setting
``config_set`` key value  upload one setting (validated in full, persisted, then applied)
``tle_upload`` line1 line2
``blacklist`` kind index [off]
``panels`` values[5]      solar-panel readings (S1.4)
``hk_latest``             the latest stored (acknowledged) housekeeping record
``hk_range`` t0 t1        stored records between two UTC times
``plan_add`` start end lat lon, ``plan_list``
========================= ===================================================================
"""

from __future__ import annotations

import json
import os
import queue
import socket
import threading
from dataclasses import dataclass, field
from typing import Any

MAX_LINE = 64 * 1024
REPLY_TIMEOUT_S = 30.0


@dataclass
class Request:
    body: dict[str, Any]
    done: threading.Event = field(default_factory=threading.Event)
    reply: dict[str, Any] | None = None

    def answer(self, reply: dict[str, Any]) -> None:
        self.reply = reply
        self.done.set()


def parse_request(line: bytes) -> dict[str, Any]:
    """Decode one request line, or raise ValueError with a message for the client."""
    if len(line) > MAX_LINE:
        raise ValueError(f"request longer than {MAX_LINE} bytes")
    try:
        body = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"not a JSON object: {exc}") from None
    if not isinstance(body, dict):
        raise ValueError("a request is a JSON object")
    if not isinstance(body.get("cmd"), str):
        raise ValueError("a request needs a string field 'cmd'")
    return body


class CommandServer:
    """Accepts connections on ``path`` and queues their requests for the ADCS thread."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.requests: queue.Queue[Request] = queue.Queue()
        if os.path.exists(path):
            os.unlink(path)
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self._sock.bind(path)
        os.chmod(path, 0o660)
        self._sock.listen(8)
        self._running = True
        self._thread = threading.Thread(target=self._accept, name="dhcs", daemon=True)
        self._thread.start()

    def _accept(self) -> None:
        while self._running:
            try:
                conn, _ = self._sock.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        with conn, conn.makefile("rb") as reader:
            for line in reader:
                try:
                    body = parse_request(line.strip())
                except ValueError as exc:
                    reply = {"ok": False, "error": str(exc)}
                else:
                    request = Request(body)
                    self.requests.put(request)
                    if request.done.wait(REPLY_TIMEOUT_S):
                        reply = request.reply or {"ok": False, "error": "no reply"}
                    else:
                        reply = {"ok": False, "error": "the ADCS thread did not answer in time"}
                try:
                    conn.sendall((json.dumps(reply) + "\n").encode())
                except OSError:
                    return

    def pending(self) -> list[Request]:
        out = []
        while True:
            try:
                out.append(self.requests.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        self._running = False
        try:
            self._sock.close()
        finally:
            if os.path.exists(self.path):
                os.unlink(self.path)


def send(path: str, body: dict[str, Any], timeout: float = REPLY_TIMEOUT_S + 5) -> dict[str, Any]:
    """Client: one request, one reply."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as s:
        s.settimeout(timeout)
        s.connect(path)
        s.sendall((json.dumps(body) + "\n").encode())
        data = b""
        while not data.endswith(b"\n"):
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
    return json.loads(data.decode())
