"""A tracking run and the driver's protective layer: what limited the speed (the run's summary and
its log), when an obstacle in the way ends the run or makes it wait, and the `--on-obstacle` policy.

The layer itself is the driver's (patrolbot/driver/protect.py): it caps every command and reports
`Robot.protection`. A run reads that status after each command; a command towards an obstacle cut
to zero (or a bumper latch) means the path is blocked: the run ends with AbortKind.OBSTACLE and the
layer's cause ("obstacle 0.24 m ahead (sonar 3, 4)"), or, with `wait:S`, stops and waits up to S
seconds (robot time) for the way to clear by `CLEAR_MARGIN_M` beyond the clearance, then goes on.
"""

from __future__ import annotations

import math
from typing import Any

from ..errors import UsageError

CLEAR_MARGIN_M = 0.10  # the way is clear again this far beyond the clearance (no stop-and-go chatter)
BLOCKED_MIN_M_S = 0.02  # a cut command slower than this is the law settling, not the run blocked
LOG_REPEAT_S = 1.0  # one log record per kind of limit per second of the run
MAX_WAIT_S = 3600.0


def parse_on_obstacle(text: str | None) -> float | None:
    """'abort' (or None) -> None: an obstacle in the way ends the run; 'wait:S' -> S seconds to wait
    for it to clear (0 < S <= 3600). UsageError naming the forms otherwise."""
    if text is None or text == "abort":
        return None
    kind, _, value = str(text).partition(":")
    if kind == "wait":
        try:
            s = float(value)
        except ValueError:
            s = math.nan
        if math.isfinite(s) and 0 < s <= MAX_WAIT_S:
            return s
    raise UsageError(f"on-obstacle {text!r}: expected abort or wait:S (S seconds, 0 < S <= "
                     f"{MAX_WAIT_S:g}), e.g. wait:5")


def blocked(status: Any) -> bool:
    """The last command was stopped by an obstacle in its way, or a bumper holds the motors off."""
    if status is None or not status.enabled:
        return False
    return bool(status.latched or (status.limit == "stop" and abs(status.wanted_m_s) >= BLOCKED_MIN_M_S))


def cleared(status: Any, direction: int) -> bool:
    """The way in `direction` (+1 ahead, -1 behind) is clear by CLEAR_MARGIN_M beyond the clearance."""
    gap = status.ahead if direction > 0 else status.behind
    return gap is None or gap.distance_m > status.clearance_m + CLEAR_MARGIN_M


class ProtectTally:
    """What the layer did over a run: cycles limited and stopped, the closest echo in the path, the
    first and the last cause, the waits; and the log lines worth writing as it goes."""

    def __init__(self) -> None:
        self.enabled: bool | None = None  # None: no layer (a test double)
        self.clearance_m = 0.0
        self.limited = 0
        self.stopped = 0
        self.closest: float | None = None
        self.first = ""
        self.last = ""
        self.waits = 0
        self.waited_s = 0.0
        self._limit = "none"
        self._logged: dict[str, float] = {}

    def add(self, status: Any, t: float) -> str | None:
        """One cycle's status at run time `t` (s); a log line when the limit changed (at most one a
        second per kind), else None."""
        if status is None:
            return None
        self.enabled, self.clearance_m = status.enabled, status.clearance_m
        near = status.nearest()
        if near is not None and (self.closest is None or near[0].distance_m < self.closest):
            self.closest = near[0].distance_m
        limit = status.limit
        if limit in ("slow", "stop", "bumper"):
            self.limited += 1
            self.stopped += limit != "slow"
            self.last = f"{status.cause} at {t:.1f} s"
            self.first = self.first or self.last
        changed, self._limit = limit != self._limit, limit
        if not changed or limit in ("none", "off"):
            return None
        if t - self._logged.get(limit, -math.inf) < LOG_REPEAT_S:
            return None
        self._logged[limit] = t
        what = {"slow": "speed limited", "stop": "stopped", "bumper": "bumper"}[limit]
        return f"{what}: {status.cause} (t {t:.1f} s)"

    def summary(self) -> dict[str, Any]:
        """The run summary's `protection` object (empty without a layer)."""
        if self.enabled is None:
            return {}
        out: dict[str, Any] = {"enabled": self.enabled, "clearance_m": self.clearance_m,
                               "limited_cycles": self.limited, "stopped_cycles": self.stopped,
                               "waits": self.waits, "waited_s": self.waited_s}
        if self.closest is not None:
            out["closest_m"] = self.closest
        if self.first:
            out["first"], out["last"] = self.first, self.last
        return out


def footer(protection: dict[str, Any] | None) -> str | None:
    """The Table II footer line about the layer: only when it is off or limited the run."""
    p = protection or {}
    if not p:
        return None
    if not p.get("enabled"):
        return "protection: OFF (--protect off): the sonar and bumpers did not limit this run"
    if not p.get("limited_cycles"):
        return None
    line = f"protection: speed limited in {p['limited_cycles']} cycles"
    if p.get("stopped_cycles"):
        line += f", stopped in {p['stopped_cycles']}"
    line += f" (first: {p.get('first')})"
    if p.get("closest_m") is not None:
        line += f"; closest echo {p['closest_m']:.2f} m"
    if p.get("waits"):
        line += f"; waited {p['waits']} time(s), {p.get('waited_s', 0):.1f} s"
    return line


def _gap(p: dict[str, Any], key: str) -> str:
    d = p.get(f"{key}_m")
    if not isinstance(d, int | float):
        return f"{key} -"
    sonar = p.get(f"{key}_sonar") or []
    return f"{key} {d:.2f} m" + (f" (sonar {', '.join(str(i) for i in sonar)})" if sonar else "")


def protection_text(p: dict[str, Any] | None, width: int = 68) -> str:
    """The protective layer's status (`ProtectStatus.as_dict()`, as state/link carries it) in one
    line of at most `width` characters: why the speed is limited, else the nearest echoes."""
    if not p:
        text = "-"
    elif not p.get("enabled"):
        text = "OFF (--protect off): no speed limit near obstacles, no bumper stop"
    else:
        limit, cause = p.get("limit"), str(p.get("cause") or "")
        if limit == "bumper":
            text = f"BUMPER {cause}"
        elif limit in ("slow", "stop"):
            text = (f"{str(limit).upper()} {_num(p.get('allowed_m_s'))} of {_num(p.get('wanted_m_s'))} m/s: "
                    f"{cause}")
        else:
            text = f"on   {_gap(p, 'ahead')}   {_gap(p, 'behind')}"
    return text if len(text) <= width else text[:max(1, width - 1)] + "…"


def _num(v: Any) -> str:
    return f"{v:.2f}" if isinstance(v, int | float) and not isinstance(v, bool) else "-"
