"""Running the command line as a person does: `python -m patrolbot ...` in a subprocess."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}

# a trajectory of a few seconds, for runs that only need to start and finish
SHORT = """kind: spline
label: "short test path"
waypoints: [[0, 0], [0.4, 0.05], [0.7, 0.2]]
limits: {v_max: 0.3, a_max: 0.25, j_max: 0.5, a_lat_max: 0.3, w_max: 0.8}
"""


def cli(*argv: str, timeout: float = 90, cwd: Any = None, stdin: Any = subprocess.DEVNULL
        ) -> subprocess.CompletedProcess:
    """Run `patrolbot ARGV...` to the end; its output as text."""
    return subprocess.run([sys.executable, "-m", "patrolbot", *argv], capture_output=True, text=True,
                          timeout=timeout, env=ENV, cwd=cwd, stdin=stdin)


def spawn(*argv: str, **kw: Any) -> subprocess.Popen:
    """Start `patrolbot ARGV...` with its stdout and stderr piped (text)."""
    return subprocess.Popen([sys.executable, "-m", "patrolbot", *argv], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=ENV, **kw)


def one_line(p: subprocess.CompletedProcess, code: int, *needles: str) -> str:
    """Assert exit `code` and exactly one line on stderr (no traceback) holding every needle."""
    assert p.returncode == code, (p.returncode, p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr, p.stderr
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


def listening(pid: int) -> list[tuple[str, int]]:
    """(address, port) of every TCP socket in LISTEN state owned by the process."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            target = os.readlink(fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    out = []
    for table, fam in (("tcp", socket.AF_INET), ("tcp6", socket.AF_INET6)):
        try:
            lines = Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            if f[3] != "0A" or f[9] not in inodes:  # 0A = LISTEN
                continue
            hexaddr, hexport = f[1].split(":")
            raw = bytes.fromhex(hexaddr)
            if fam == socket.AF_INET:
                addr = socket.inet_ntop(fam, raw[::-1])
            else:  # four little-endian 32-bit words
                addr = socket.inet_ntop(fam, b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4)))
            out.append((addr, int(hexport, 16)))
    return out


def ready_lines(proc: subprocess.Popen, n: int, timeout: float = 15.0) -> list[dict]:
    """The first n stdout lines of a `patrolbot sim --json` as JSON, read by a helper thread so the
    wait stays bounded (the process is killed and its stderr shown when they do not come)."""
    import json
    import queue
    import threading
    import time

    q: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [q.put(line) for line in proc.stdout], daemon=True).start()  # type: ignore[union-attr]
    lines: list[dict] = []
    deadline = time.monotonic() + timeout
    while len(lines) < n:
        try:
            line = q.get(timeout=max(0.01, deadline - time.monotonic()))
        except queue.Empty:
            proc.kill()
            err = proc.stderr.read() if proc.stderr is not None else ""
            raise AssertionError(f"no ready line within {timeout} s; stderr: {err}") from None
        lines.append(json.loads(line))
    return lines
