"""Parser for the ARIA client byte capture (`../shared/vectors/aria-client-capture.txt`).

Shared by several test files: `load_capture()` gives, per session letter ("A", "B", "D2", ...),
the list of TCP connections, each a list of `Line`s in capture order. Tests that need the file
should call `require_capture()` (a clean pytest skip when it is absent).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

CAPTURE_PATH = Path(__file__).resolve().parents[1].parent / "shared/vectors/aria-client-capture.txt"

_SESSION = re.compile(r"^SESSION (\S+) ")
_ACCEPT = re.compile(r"^# ---- TCP accept \(connection (\d+)\)")
_LINE = re.compile(r"^(C>S|S>C)\s+(\d+(?:\.\d+)?)\s+(.*)$")
_HEX = re.compile(r"^[0-9a-f]{2}$")
# "cmd   5 SETA        NINT(0x1B) -300", "cmd   0 PULSE       (no argument)", and session F's
# shorter "cmd   1 SYNC1/OPEN  1" / "cmd   0 SYNC0/PULSE".
_DECODE = re.compile(
    r"^cmd\s+(\d+)\s+(\S+)\s*(?:(?:N?INT)\(0x([0-9A-Fa-f]{2})\)\s*)?(-?\d+)?\s*(?:\(no argument\))?"
)


@dataclass(frozen=True)
class Line:
    """One captured packet: direction, ms since the TCP accept, the whole packet, the decode text."""

    direction: str  # "C>S" or "S>C"
    t_ms: float
    raw: bytes
    note: str


@dataclass(frozen=True)
class Decoded:
    """What the capture's decode column says a client command is."""

    cmd: int
    names: tuple[str, ...]  # "SYNC1/OPEN" -> ("SYNC1", "OPEN")
    argtype: int | None  # None if the column gives no type (no argument, or session F style)
    value: int | None  # None if no argument


Connection = list[Line]


def _parse_line(m: re.Match[str]) -> Line:
    tokens = m.group(3).split()
    n = 0
    while n < len(tokens) and _HEX.match(tokens[n]):
        n += 1
    raw = bytes.fromhex("".join(tokens[:n]))
    return Line(m.group(1), float(m.group(2)), raw, " ".join(tokens[n:]))


@cache
def _load(path: Path) -> dict[str, tuple[tuple[Line, ...], ...]]:
    sessions: dict[str, list[list[Line]]] = {}
    current: list[list[Line]] | None = None
    for text in path.read_text(encoding="utf-8").splitlines():
        if m := _SESSION.match(text):
            current = sessions.setdefault(m.group(1), [])
            continue
        if current is None:
            continue  # the explanatory header before the first session
        if _ACCEPT.match(text):
            current.append([])
            continue
        if m := _LINE.match(text):
            if not current:  # session F has no "TCP accept" banner: one implicit connection
                current.append([])
            current[-1].append(_parse_line(m))
    return {k: tuple(tuple(c) for c in v) for k, v in sessions.items()}


def load_capture(path: Path | str | None = None) -> dict[str, list[Connection]]:
    """Sessions of the capture file: {session name: [connection: [Line, ...], ...]}."""
    data = _load(Path(path) if path is not None else CAPTURE_PATH)
    return {k: [list(c) for c in v] for k, v in data.items()}


def parse_decode(note: str) -> Decoded | None:
    """The command/argument a C>S line's decode column names, or None if it names none."""
    m = _DECODE.match(note)
    if m is None:
        return None
    argtype = int(m.group(3), 16) if m.group(3) else None
    value = int(m.group(4)) if m.group(4) is not None else None
    return Decoded(int(m.group(1)), tuple(m.group(2).split("/")), argtype, value)


def in_ci() -> bool:
    """True when $CI says this is a CI run (.ci/run sets CI=true, as most CI systems do)."""
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def capture_path() -> Path:
    """$PATROLBOT_ARIA_CAPTURE if set, else ../shared/vectors/aria-client-capture.txt beside the checkout."""
    env = os.environ.get("PATROLBOT_ARIA_CAPTURE")
    return Path(env) if env else CAPTURE_PATH


def require_capture(path: Path | str | None = None) -> dict[str, list[Connection]]:
    """`load_capture`; if the file is not there, skip the calling test with the reason, except in
    CI, where the compatibility check must not silently vanish: there the test fails."""
    import pytest

    p = Path(path) if path is not None else capture_path()
    if not p.is_file():
        msg = f"ARIA capture not found at {p} (the shared/ folder belongs beside the checkout)"
        if in_ci():
            pytest.fail(f"{msg}; CI requires it", pytrace=False)
        pytest.skip(msg)
    return load_capture(p)
