"""The ground link's transports: telemetry out and telecommands in, over UDP or TCP, on any
address (``udp://HOST:PORT``, ``tcp://HOST:PORT``).

* ``--tm udp://H:P``: each packet one datagram to H:P (Yamcs' ``UdpTmDataLink`` listens there).
* ``--tm tcp://H:P``: a server at H:P; every client connected gets the packet stream
  (Yamcs' ``TcpTmDataLink`` connects to it).
* ``--tc udp://H:P``: datagrams received at H:P, one telecommand each (Yamcs'
  ``UdpTcDataLink`` sends there).
* ``--tc tcp://H:P``: a server at H:P; telecommands are read from each connection as a
  stream, framed by their CCSDS length (Yamcs' ``TcpTcDataLink`` connects to it).

The tick never waits on a link: telemetry goes into a bounded queue (the oldest packets
are dropped when ground cannot keep up, and counted; stored housekeeping can be replayed
with ``adcs hk --packets``), and a sender thread empties it. A link that fails (refused,
reset, unreachable) is counted and retried; nothing a link or its peer does ends the
process.
"""

from __future__ import annotations

import collections
import logging
import socket
import threading
from collections.abc import Callable
from dataclasses import dataclass
from urllib.parse import urlsplit

from flightsw.ground import packets as pk

log = logging.getLogger("adcs.ground")

QUEUE_PACKETS = 4096  # telemetry held for a slow link before the oldest is dropped
TCP_CLIENTS = 8
ACCEPT_TIMEOUT_S = 0.2


class LinkUrlError(ValueError):
    """A ground link URL this flight software cannot open."""


@dataclass(frozen=True)
class Endpoint:
    scheme: str  # "udp" or "tcp"
    host: str
    port: int


def parse_url(url: str) -> Endpoint:
    parts = urlsplit(url)
    if parts.scheme not in ("udp", "tcp"):
        raise LinkUrlError(f"{url!r}: a ground link is udp://HOST:PORT or tcp://HOST:PORT")
    try:
        port = parts.port
    except ValueError:
        port = None
    if not parts.hostname or port is None:
        raise LinkUrlError(f"{url!r}: give a host and a port (udp://127.0.0.1:10015)")
    return Endpoint(parts.scheme, parts.hostname, port)


class TmLink:
    """Telemetry to ground: :meth:`send` queues, a thread sends."""

    def __init__(self, url: str) -> None:
        self.endpoint = parse_url(url)
        self.queue: collections.deque[bytes] = collections.deque(maxlen=QUEUE_PACKETS)
        self.dropped = 0
        self.sent = 0
        self.errors = 0
        self._ready = threading.Condition()
        self._stop = False
        self._clients: list[socket.socket] = []
        e = self.endpoint
        if e.scheme == "udp":
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        else:
            self._sock = _listen(e)
            threading.Thread(target=self._accept, name="tm-accept", daemon=True).start()
        self._thread = threading.Thread(target=self._run, name="tm-link", daemon=True)
        self._thread.start()

    def send(self, packet: bytes) -> None:
        with self._ready:
            if len(self.queue) == self.queue.maxlen:
                self.dropped += 1
            self.queue.append(packet)
            self._ready.notify()

    def _accept(self) -> None:
        for conn, peer in _connections(self._sock, lambda: self._stop, "telemetry"):
            conn.settimeout(5.0)
            with self._ready:
                if len(self._clients) >= TCP_CLIENTS:
                    conn.close()
                    continue
                self._clients.append(conn)
            log.info("telemetry link: %s:%d connected", *peer[:2])

    def _run(self) -> None:
        e = self.endpoint
        while True:
            with self._ready:
                while not self.queue and not self._stop:
                    self._ready.wait()
                if self._stop and not self.queue:
                    return
                packet = self.queue.popleft()
                clients = list(self._clients)
            if e.scheme == "udp":
                try:
                    self._sock.sendto(packet, (e.host, e.port))
                    self.sent += 1
                except OSError:
                    self.errors += 1  # nobody listening yet, or the network down
                continue
            for conn in clients:
                try:
                    conn.sendall(packet)
                    self.sent += 1
                except OSError:
                    self.errors += 1
                    with self._ready:
                        if conn in self._clients:
                            self._clients.remove(conn)
                    conn.close()

    def status(self) -> dict:
        return {
            "url": f"{self.endpoint.scheme}://{self.endpoint.host}:{self.endpoint.port}",
            "sent": self.sent,
            "queued": len(self.queue),
            "dropped": self.dropped,
            "errors": self.errors,
            "clients": len(self._clients) if self.endpoint.scheme == "tcp" else None,
        }

    def close(self, flush_s: float = 1.0) -> None:
        with self._ready:
            self._stop = True
            self._ready.notify_all()
        self._thread.join(flush_s)
        for conn in self._clients:
            conn.close()
        self._sock.close()


class TcLink:
    """Telecommands from ground, handed one packet at a time to ``receive``."""

    def __init__(self, url: str, receive: Callable[[bytes], object]) -> None:
        self.endpoint = parse_url(url)
        self.receive = receive
        self.received = 0
        self.framing_errors = 0
        self._stop = False
        e = self.endpoint
        if e.scheme == "udp":
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind((e.host, e.port))
            self._sock.settimeout(ACCEPT_TIMEOUT_S)
            target = self._udp
        else:
            self._sock = _listen(e)
            target = self._tcp
        self.port = self._sock.getsockname()[1]
        self._thread = threading.Thread(target=target, name="tc-link", daemon=True)
        self._thread.start()

    def _hand(self, packet: bytes) -> None:
        self.received += 1
        try:
            self.receive(packet)
        except Exception:  # GroundService reports its own faults; this is the last guard
            log.exception("telecommand handling raised")

    def _udp(self) -> None:
        while not self._stop:
            try:
                data = self._sock.recv(65536)
            except TimeoutError:
                continue
            except OSError as exc:
                if self._stop:
                    return
                log.warning("telecommand link: %s", exc)
                threading.Event().wait(ACCEPT_TIMEOUT_S)
                continue
            self._hand(data)

    def _tcp(self) -> None:
        for conn, peer in _connections(self._sock, lambda: self._stop, "telecommand"):
            log.info("telecommand link: %s:%d connected", *peer[:2])
            threading.Thread(target=self._stream, args=(conn,), daemon=True).start()

    def _stream(self, conn: socket.socket) -> None:
        """Packets off a stream: a 6-octet header, then the length it gives. A length above
        :data:`~packets.MAX_TC_LEN` cannot be resynchronised on: it is handed over (to be
        refused in words) and the connection closed."""
        buf = b""
        conn.settimeout(ACCEPT_TIMEOUT_S)
        with conn:
            while not self._stop:
                try:
                    chunk = conn.recv(4096)
                except TimeoutError:
                    continue
                except OSError:
                    return
                if not chunk:
                    return
                buf += chunk
                while len(buf) >= 6:
                    length = int.from_bytes(buf[4:6], "big") + 7
                    if length > pk.MAX_TC_LEN:
                        self.framing_errors += 1
                        self._hand(buf[: pk.MAX_TC_LEN + 1])
                        return
                    if len(buf) < length:
                        break
                    packet, buf = buf[:length], buf[length:]
                    self._hand(packet)

    def status(self) -> dict:
        return {
            "url": f"{self.endpoint.scheme}://{self.endpoint.host}:{self.port}",
            "received": self.received,
            "framing_errors": self.framing_errors,
        }

    def close(self) -> None:
        self._stop = True
        self._thread.join(1.0)
        self._sock.close()


def _connections(sock: socket.socket, stopped: Callable[[], bool], what: str):
    """The connections a listening socket accepts until ``stopped()``; a failing
    ``accept()`` (no descriptors left) is logged and retried."""
    while not stopped():
        try:
            yield sock.accept()
        except TimeoutError:
            continue
        except OSError as exc:
            if stopped():
                return
            log.warning("%s link: accept failed: %s", what, exc)
            threading.Event().wait(ACCEPT_TIMEOUT_S)


def _listen(e: Endpoint) -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    s.bind((e.host, e.port))
    s.listen(TCP_CLIENTS)
    s.settimeout(ACCEPT_TIMEOUT_S)
    return s
