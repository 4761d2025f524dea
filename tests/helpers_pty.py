"""A real command in a pseudo-terminal, the way a person runs it: keys in, screen out, resize.

The child gets the pty as its controlling terminal (its own session, TIOCSCTTY), so the kernel
delivers SIGINT for Ctrl-C and SIGWINCH on a resize exactly as in a terminal emulator.
"""

from __future__ import annotations

import fcntl
import os
import re
import signal
import struct
import subprocess
import sys
import termios
import threading
import time

ANSI = re.compile(rb"\x1b\[[0-9;?]*[A-Za-z]|\x1b[()][A-Z0-9]|\x1b[=>]")


def _set_size(fd: int, cols: int, rows: int) -> None:
    fcntl.ioctl(fd, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))


def _ctty() -> None:  # in the child, after setsid()
    fcntl.ioctl(0, termios.TIOCSCTTY, 0)


class PtyProcess:
    """`python -m patrolbot ARGS...` on a fresh pty of `cols` x `rows`."""

    def __init__(self, args: list[str], cols: int = 160, rows: int = 30, env: dict | None = None) -> None:
        self.master, self.slave = os.openpty()
        _set_size(self.slave, cols, rows)
        self.modes_before = termios.tcgetattr(self.slave)
        self.proc = subprocess.Popen([sys.executable, "-m", "patrolbot", *args], stdin=self.slave,
                                     stdout=self.slave, stderr=self.slave, start_new_session=True,
                                     preexec_fn=_ctty, env={**os.environ, "PYTHONUNBUFFERED": "1",
                                                            **(env or {})})
        self.out = bytearray()
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while True:
            try:
                data = os.read(self.master, 65536)
            except OSError:
                return
            if not data:
                return
            with self._lock:
                self.out += data

    def send(self, data: bytes | str) -> None:
        os.write(self.master, data.encode() if isinstance(data, str) else data)

    def output(self) -> bytes:
        with self._lock:
            return bytes(self.out)

    def text(self) -> str:
        """Everything written so far, without escape sequences."""
        return ANSI.sub(b"", self.output()).decode("utf-8", "replace")

    def last_line(self) -> str:
        """What a status line redrawn with \\r shows now: the text after the last \\r or \\n."""
        t = self.text().rstrip("\n")
        return re.split(r"[\r\n]", t)[-1]

    def wait_for(self, pattern: str, timeout: float = 15.0, since: int = 0) -> re.Match:
        end = time.monotonic() + timeout
        rx = re.compile(pattern)
        while time.monotonic() < end:
            m = rx.search(self.text()[since:])
            if m:
                return m
            if self.proc.poll() is not None:
                time.sleep(0.1)
                m = rx.search(self.text()[since:])
                if m:
                    return m
                break
            time.sleep(0.02)
        raise AssertionError(f"{pattern!r} not on the screen; it shows:\n{self.text()[-3000:]}")

    def resize(self, cols: int, rows: int) -> None:
        """What a terminal emulator does: set the size (the kernel sends SIGWINCH to the child)."""
        _set_size(self.master, cols, rows)

    def modes_now(self) -> list:
        return termios.tcgetattr(self.slave)

    def wait(self, timeout: float = 15.0) -> int:
        try:
            return self.proc.wait(timeout)
        finally:
            time.sleep(0.1)  # let the reader take the last bytes

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            self.proc.wait(5)
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
