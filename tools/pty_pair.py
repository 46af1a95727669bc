"""Two linked pseudo-terminals, like a null-modem cable: ``python -m tools.pty_pair``.

Prints the two device paths and copies bytes between them until killed, so that a
hardware-in-the-loop run needs no adapter (nor socat)::

    python -m tools.pty_pair                       # prints e.g. /dev/pts/3 /dev/pts/4
    adcs pic-emulator --serial /dev/pts/4 --world --speed 10
    adcs run --bus serial:///dev/pts/3 --utc-start 2003-06-21T12:45:00Z --speed 10
"""

from __future__ import annotations

import os
import select
import threading
import tty


def raw_pty() -> tuple[int, int, str]:
    master, slave = os.openpty()
    tty.setraw(slave)
    return master, slave, os.ttyname(slave)


class PtyPair(threading.Thread):
    """Copies bytes between the masters of two raw ptys; ``paths`` are the slaves."""

    def __init__(self) -> None:
        super().__init__(daemon=True)
        a, self._a_slave, path_a = raw_pty()
        b, self._b_slave, path_b = raw_pty()
        self.paths = (path_a, path_b)
        self._peer = {a: b, b: a}
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            ready, _, _ = select.select(list(self._peer), [], [], 0.05)
            for fd in ready:
                try:
                    os.write(self._peer[fd], os.read(fd, 4096))
                except OSError:
                    return

    def close(self) -> None:
        self._halt.set()
        self.join(timeout=2)
        for fd in (*self._peer, self._a_slave, self._b_slave):
            os.close(fd)


def main() -> None:
    pair = PtyPair()
    pair.start()
    print(*pair.paths, flush=True)
    try:
        pair.join()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
