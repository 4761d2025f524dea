"""Progress lines for long commands (run, demo --realtime, replay, bench): one line redrawn in
place on a terminal, nothing at all elsewhere.

    progress = ProgressLine(enabled=not args.json)     # stderr; inactive when it is not a TTY
    progress.update(f"{bar(0.4)} 14.2/35.5 s ...")     # at most `rate_hz` redraws a second
    progress.clear()                                   # before printing anything else

Plain ANSI like the dashboard and teleop (README, "Dependencies"): a carriage return, the text
cut to the terminal's width, and erase-to-end-of-line. The line goes to stderr so that stdout
keeps only what a command prints for programs (its table or its --json object).
"""

from __future__ import annotations

import os
import shutil
import sys
import threading
import time
from collections.abc import Callable
from typing import Any, TextIO

ERASE = "\x1b[K"


def is_tty(stream: TextIO | None) -> bool:
    try:
        return stream is not None and stream.isatty()
    except (ValueError, OSError):  # closed or detached
        return False


def bar(fraction: float, width: int = 20) -> str:
    """`[#######-------------]` for a fraction in 0..1."""
    f = min(1.0, max(0.0, fraction if fraction == fraction else 0.0))
    n = int(round(width * f))
    return "[" + "#" * n + "-" * (width - n) + "]"


class ProgressLine:
    """One status line on a terminal. Inactive (every call does nothing) when the stream is not a
    TTY, when `enabled` is False (e.g. --json), or when $PATROLBOT_NO_PROGRESS is set."""

    def __init__(self, stream: TextIO | None = None, *, enabled: bool = True, rate_hz: float = 5.0) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.active = enabled and is_tty(self.stream) and not os.environ.get("PATROLBOT_NO_PROGRESS")
        self.min_interval_s = 1.0 / rate_hz if rate_hz > 0 else 0.0
        self._next = 0.0
        self._shown = False
        self._lock = threading.Lock()

    def update(self, text: str, force: bool = False) -> None:
        """Redraw the line with `text` (cut to the terminal's width), at most `rate_hz` a second."""
        if not self.active:
            return
        now = time.monotonic()
        with self._lock:
            if not force and now < self._next:
                return
            self._next = now + self.min_interval_s
            width = shutil.get_terminal_size((100, 24)).columns
            self._write("\r" + text[: max(10, width - 1)] + ERASE)
            self._shown = True

    def clear(self) -> None:
        """Erase the line (before other output, and at the end)."""
        if not self.active:
            return
        with self._lock:
            if self._shown:
                self._write("\r" + ERASE)
                self._shown = False
            self._next = 0.0

    def _write(self, s: str) -> None:
        try:
            self.stream.write(s)
            self.stream.flush()
        except (OSError, ValueError):
            self.active = False  # the terminal went away: stay quiet

    def __enter__(self) -> ProgressLine:
        return self

    def __exit__(self, *exc: object) -> None:
        self.clear()


class Ticker:
    """Redraws `text()` every `period_s` in a thread, for work that reports nothing while it runs
    (a benchmark): the elapsed time shows it is alive. `stop()` clears the line."""

    def __init__(self, line: ProgressLine, text: Callable[[], str], period_s: float = 0.5) -> None:
        self.line = line
        self.text = text
        self.period_s = period_s
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        if line.active:
            self._thread = threading.Thread(target=self._run, name="progress", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.line.update(self.text(), force=True)
            self._stop.wait(self.period_s)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        self.line.clear()

    def __enter__(self) -> Ticker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def tracking_progress(line: ProgressLine, total_s: float, label: str = "") -> Callable[..., None] | None:
    """An `on_cycle(k, state, out)` for `run_tracking` drawing trajectory time, the distance
    driven and the tracking errors on `line` (None when the line is inactive: no cost at all)."""
    if not line.active:
        return None
    import math

    first: list[float] = []
    dist = [0.0, 0.0, 0.0]  # metres driven, last x, last y
    head = f"{label} " if label else ""

    def on_cycle(k: int, state: Any, out: Any) -> None:  # noqa: ARG001
        if not first:
            first.append(state.robot_time)
            dist[1], dist[2] = state.x, state.y
        dist[0] += math.hypot(state.x - dist[1], state.y - dist[2])
        dist[1], dist[2] = state.x, state.y
        t = state.robot_time - first[0]
        line.update(f"{head}{bar(t / total_s if total_s > 0 else 1.0)} {t:5.1f}/{total_s:.1f} s  "
                    f"{dist[0]:6.2f} m driven  xe {out.xe:+.3f} m  ye {out.ye:+.3f} m  "
                    f"θe {math.degrees(out.theta_e):+5.1f}°")

    return on_cycle


def elapsed(t0: float) -> str:
    """`42 s`, `3 min 05 s`."""
    s = int(time.monotonic() - t0)
    return f"{s} s" if s < 60 else f"{s // 60} min {s % 60:02d} s"


__all__ = ["ProgressLine", "Ticker", "bar", "elapsed", "is_tty", "tracking_progress"]
