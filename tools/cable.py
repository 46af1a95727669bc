"""A serial cable between two processes on one computer, that can be pulled out.

Two pseudo-terminals, their slave ends named by two symlinks (``/dev/ttyUSB0`` on each
computer, in effect), and a relay copying bytes between the master ends. :meth:`Cable.unplug`
closes the masters: whoever has a slave open reads EIO, as when a USB adapter is pulled.
:meth:`Cable.plug` makes new terminals behind the same names.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import tty
from pathlib import Path


class Cable:
    def __init__(self, end_a: Path, end_b: Path) -> None:
        self.ends = (Path(end_a), Path(end_b))
        self._fds: list[int] = []
        self._relay: threading.Thread | None = None
        self._stop = threading.Event()
        self.bytes_carried = 0

    def plug(self) -> None:
        masters = []
        for end in self.ends:
            master, slave = os.openpty()
            tty.setraw(slave)  # no echo, no line editing before the far end opens it
            with contextlib.suppress(FileNotFoundError):
                end.unlink()
            end.symlink_to(os.ttyname(slave))
            masters.append(master)
            self._fds += [master, slave]
        self._stop.clear()
        self._relay = threading.Thread(target=self._copy, args=tuple(masters), daemon=True)
        self._relay.start()

    def unplug(self) -> None:
        self._stop.set()
        if self._relay is not None:
            self._relay.join(timeout=5)
        for fd in self._fds:
            with contextlib.suppress(OSError):
                os.close(fd)
        self._fds = []

    def _copy(self, a: int, b: int) -> None:
        other = {a: b, b: a}
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([a, b], [], [], 0.05)
                for fd in ready:
                    data = os.read(fd, 4096)
                    os.write(other[fd], data)
                    self.bytes_carried += len(data)
            except OSError:
                if self._stop.wait(0.05):
                    return
