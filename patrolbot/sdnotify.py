"""systemd's sd_notify protocol without a dependency: one datagram to `$NOTIFY_SOCKET`.

Does nothing when the variable is unset (not started by systemd with Type=notify).
"""

from __future__ import annotations

import os
import socket
import time


class Notifier:
    """READY=1, WATCHDOG=1 (rate-limited to half of `$WATCHDOG_USEC`), STATUS=..., STOPPING=1."""

    def __init__(self, env: dict[str, str] | None = None) -> None:
        env = dict(os.environ) if env is None else env
        addr = env.get("NOTIFY_SOCKET", "")
        # '@name' is an abstract unix socket: a leading NUL byte on Linux
        self.address = ("\0" + addr[1:]) if addr.startswith("@") else addr
        usec = env.get("WATCHDOG_USEC", "")
        self.watchdog_interval_s = int(usec) / 2e6 if usec.isdigit() and int(usec) > 0 else None
        self._last_watchdog = -1e18
        self.sent = 0
        self.errors = 0

    @property
    def enabled(self) -> bool:
        return bool(self.address)

    def notify(self, *fields: str) -> bool:
        """Send `KEY=VALUE` lines as one datagram; False when disabled or the send failed."""
        if not self.address:
            return False
        try:
            with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
                s.connect(self.address)
                s.sendall("\n".join(fields).encode())
        except OSError:
            self.errors += 1  # systemd gone or socket missing: never fatal for the service
            return False
        self.sent += 1
        return True

    def ready(self, status: str | None = None) -> bool:
        return self.notify("READY=1", *([f"STATUS={status}"] if status else []))

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def stopping(self) -> bool:
        return self.notify("STOPPING=1")

    def watchdog(self, now: float | None = None) -> bool:
        """WATCHDOG=1 at most every half watchdog period; nothing if systemd set no WATCHDOG_USEC."""
        now = time.monotonic() if now is None else now
        if self.watchdog_interval_s is None or now - self._last_watchdog < self.watchdog_interval_s:
            return False
        self._last_watchdog = now
        return self.notify("WATCHDOG=1")
