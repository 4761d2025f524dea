"""Link faults on the emulator's byte path (`Scenario.faults`), and the `--fault` CLI syntax.

`FaultLink` is a `listeners.Link`: server->client packets lost or corrupted, sent bytes delayed
(latency + jitter, order kept) and cut into random chunks, the link silent for a while, the
emulator crashed and restarted on the same port. Triggers (`drop_at_s`, `crash_at_s`) are robot
(virtual) time, so they fall on the same SIP in lockstep and real time; durations are wall time,
because in lockstep the robot's clock cannot move while the link is down.
"""

from __future__ import annotations

import logging
import random
import threading
from collections import deque
from dataclasses import dataclass, fields

from patrolbot.errors import UsageError

from .listeners import Link
from .scenario import Faults, Scenario

log = logging.getLogger(__name__)

FRAGMENT_GAP_S = 0.0005  # between chunks, so each one leaves in its own write/segment


@dataclass
class FaultStats:
    """What the link did, for tests and the fault matrix."""

    packets_out: int = 0
    lost_packets: int = 0
    corrupted_packets: int = 0
    bytes_out: int = 0
    dropped_bytes_out: int = 0  # lost packets + everything swallowed while dropped or down
    dropped_bytes_in: int = 0
    delayed_chunks: int = 0
    drops: int = 0
    crashes: int = 0
    restarts: int = 0


def split_packets(data: bytes) -> list[bytes]:
    """Cut concatenated framed packets (what the emulator writes) into packets; junk stays whole."""
    out, i, n = [], 0, len(data)
    while i < n:
        if data[i:i + 2] == b"\xfa\xfb" and i + 2 < n:
            end = i + 3 + data[i + 2]
            if end <= n:
                out.append(data[i:end])
                i = end
                continue
        out.append(data[i:])  # not a packet boundary: keep the rest as one unit
        break
    return out


def faults_active(f: Faults) -> bool:
    """True when any link or plant fault is configured."""
    return f != Faults()


class FaultLink(Link):
    """Applies `Faults` to one robot's link. Thread-safe enough for one RobotThread + readers."""

    def __init__(self, faults: Faults, emu=None, seed: int = 0) -> None:
        self.f = faults
        self.emu = emu  # for robot time and the power-on reset after a crash (None: wall time)
        self.rng = random.Random(f"{seed}-faults")
        self.stats = FaultStats()
        self._lock = threading.Lock()
        self._queue: deque[tuple[float, bytes]] = deque()  # (due real time, bytes), in order
        self._last_due = 0.0
        self._t0: float | None = None  # first real time seen (robot time without an emulator)
        self._drop_until: float | None = None  # real time the current drop ends
        self._dropped_once = False
        self._down_until: float | None = None  # real time the crashed emulator comes back
        self._crashed_once = False
        self.events: list[tuple[float, str]] = []  # (real time, what)

    # ---- time ------------------------------------------------------------------------------

    def _robot_time(self, now: float) -> float:
        if self.emu is not None:
            return self.emu.virtual_time(now)
        if self._t0 is None:
            self._t0 = now
        return now - self._t0

    def _update(self, now: float) -> None:
        f = self.f
        if (f.drop_at_s is not None and not self._dropped_once and f.drop_for_s > 0
                and self._robot_time(now) >= f.drop_at_s):
            self._dropped_once = True
            self._drop_until = now + f.drop_for_s
            self.stats.drops += 1
            self.events.append((now, f"link drop for {f.drop_for_s:g} s"))
            log.warning("fault: link silent for %.1f s", f.drop_for_s)
        if self._drop_until is not None and now >= self._drop_until:
            self._drop_until = None
            self.events.append((now, "link back"))
        if f.crash_at_s is not None and not self._crashed_once and self._robot_time(now) >= f.crash_at_s:
            self._crashed_once = True
            back = f.restart_after_s
            self._down_until = now + back if back is not None else float("inf")
            self.stats.crashes += 1
            self.events.append((now, "emulator crash"))
            log.warning("fault: emulator crash%s", "" if back is None else f", restart in {back:g} s")

    def dropped(self, now: float) -> bool:
        """The link is silent (no byte either way) right now."""
        self._update(now)
        return self._drop_until is not None or self._down_until is not None

    # ---- the Link hooks --------------------------------------------------------------------

    def inbound(self, data: bytes, now: float) -> bytes:
        if self.dropped(now):
            self.stats.dropped_bytes_in += len(data)
            return b""
        return data

    def outbound(self, data: bytes, now: float) -> bytes:
        if self.dropped(now):
            self.stats.dropped_bytes_out += len(data)
            return b""
        f = self.f
        if f.packet_loss_pct or f.corrupt_pct:
            kept = []
            for pkt in split_packets(data):
                self.stats.packets_out += 1
                if f.packet_loss_pct and self.rng.random() * 100.0 < f.packet_loss_pct:
                    self.stats.lost_packets += 1
                    self.stats.dropped_bytes_out += len(pkt)
                    continue
                if f.corrupt_pct and self.rng.random() * 100.0 < f.corrupt_pct:
                    b = bytearray(pkt)
                    b[self.rng.randrange(len(b))] ^= self.rng.randrange(1, 256)
                    pkt = bytes(b)
                    self.stats.corrupted_packets += 1
                kept.append(pkt)
            data = b"".join(kept)
        if not data:
            return b""
        self.stats.bytes_out += len(data)
        if not (f.link_latency_ms or f.link_jitter_ms or f.fragment_bytes):
            return data
        due = now + f.link_latency_ms / 1000.0
        if f.link_jitter_ms:
            due += self.rng.uniform(-f.link_jitter_ms, f.link_jitter_ms) / 1000.0
        chunks = [data]
        if f.fragment_bytes:
            lo = max(1, min(f.fragment_min_bytes, f.fragment_bytes))
            chunks, i = [], 0
            while i < len(data):
                k = self.rng.randint(lo, f.fragment_bytes)
                chunks.append(data[i:i + k])
                i += k
        with self._lock:
            for c in chunks:
                due = max(due, self._last_due)  # a serial line delays, it never reorders
                self._queue.append((due, c))
                self._last_due = due + (FRAGMENT_GAP_S if f.fragment_bytes else 0.0)
                self.stats.delayed_chunks += 1
        return b""

    def due(self, now: float) -> tuple[bytes, bytes]:
        out = []
        with self._lock:
            while self._queue and self._queue[0][0] <= now:
                out.append(self._queue.popleft()[1])
                if self.f.fragment_bytes:
                    break  # one chunk per write
        if out and self.dropped(now):
            self.stats.dropped_bytes_out += sum(map(len, out))
            return b"", b""
        return b"", b"".join(out)

    def next_deadline(self) -> float | None:
        with self._lock:
            t = self._queue[0][0] if self._queue else None
        for end in (self._drop_until, self._down_until):
            if end is not None and end != float("inf"):
                t = end if t is None else min(t, end)
        return t

    def down(self, now: float) -> bool:
        """The emulator has crashed and not yet restarted (the endpoint closes its sockets)."""
        self._update(now)
        if self._down_until is not None and now >= self._down_until:
            self._down_until = None
            self.stats.restarts += 1
            self.events.append((now, "emulator restart"))
            log.warning("fault: emulator restarts (power-on state)")
        return self._down_until is not None

    def reset(self) -> None:
        with self._lock:
            self._queue.clear()
            self._last_due = 0.0


def link_factory_for(scenario: Scenario | None):
    """The default LinkFactory: a FaultLink when the scenario has faults, else a plain Link."""
    f = scenario.faults if scenario is not None else Faults()
    if not faults_active(f):
        return lambda emu: Link()
    return lambda emu: FaultLink(f, emu, seed=emu.firmware.seed)


# ---- the --fault syntax ----------------------------------------------------------------------

FAULT_HELP = (
    "loss=PCT | corrupt=PCT | latency=MS | jitter=MS | fragment=MAX or MIN..MAX (bytes) | "
    "drop=AT:FOR (s) | crash=AT[:RESTART] (s; RESTART 'never' = stay down) | "
    "stall=AT:FOR[:left|right|both] (s) | estop=AT[:RELEASE] (s) | battery=VOLTS[:SAG_V_PER_H]; "
    "several in one flag with commas, e.g. --fault latency=30,jitter=5"
)


USAGE = {
    "loss": "loss=PCT", "corrupt": "corrupt=PCT", "latency": "latency=MS", "jitter": "jitter=MS",
    "fragment": "fragment=MAX or MIN..MAX", "drop": "drop=AT:FOR", "crash": "crash=AT[:RESTART|never]",
    "stall": "stall=AT:FOR[:left|right|both]", "estop": "estop=AT[:RELEASE]",
    "battery": "battery=VOLTS[:SAG_V_PER_H]",
}


def _num(name: str, text: str) -> str:
    try:
        float(text)
    except ValueError:
        raise UsageError(f"--fault {name}={text}: {text!r} is not a number") from None
    return text


def _parts(name: str, value: str, lo: int, hi: int) -> list[str]:
    parts = value.split(":")
    if not lo <= len(parts) <= hi or any(p == "" for p in parts):
        raise UsageError(f"--fault {name}={value}: expected {USAGE[name]}")
    return parts


def fault_overrides(items: list[str]) -> list[str]:
    """`--fault` items -> scenario `--set` overrides (`faults.x=v`, `estop.x=v`, `battery.x=v`)."""
    out: list[str] = []
    for item in items:
        for spec in filter(None, (s.strip() for s in item.split(","))):
            name, eq, value = spec.partition("=")
            name, value = name.strip().lower(), value.strip()
            if not eq or not value:
                raise UsageError(f"--fault {spec!r}: expected NAME=VALUE, NAME one of {', '.join(USAGE)}")
            if name == "loss":
                out.append(f"faults.packet_loss_pct={_num(name, value)}")
            elif name == "corrupt":
                out.append(f"faults.corrupt_pct={_num(name, value)}")
            elif name == "latency":
                out.append(f"faults.link_latency_ms={_num(name, value)}")
            elif name == "jitter":
                out.append(f"faults.link_jitter_ms={_num(name, value)}")
            elif name == "fragment":
                lo, dots, hi = value.partition("..")
                if not dots:
                    lo, hi = "1", value
                for v in (lo, hi):
                    if not v.isdigit():
                        raise UsageError(f"--fault fragment={value}: expected MAX or MIN..MAX bytes")
                if int(lo) > int(hi):
                    raise UsageError(f"--fault fragment={value}: MIN is above MAX")
                out += [f"faults.fragment_min_bytes={lo}", f"faults.fragment_bytes={hi}"]
            elif name == "drop":
                at, dur = _parts(name, value, 2, 2)
                out += [f"faults.drop_at_s={_num(name, at)}", f"faults.drop_for_s={_num(name, dur)}"]
            elif name == "crash":
                p = _parts(name, value, 1, 2)
                out.append(f"faults.crash_at_s={_num(name, p[0])}")
                if len(p) == 2:
                    back = "null" if p[1].lower() == "never" else _num(name, p[1])
                    out.append(f"faults.restart_after_s={back}")
            elif name == "stall":
                p = _parts(name, value, 2, 3)
                out += [f"faults.stall_at_s={_num(name, p[0])}", f"faults.stall_for_s={_num(name, p[1])}"]
                if len(p) == 3:
                    out.append(f"faults.stall_wheel={p[2]}")
            elif name == "estop":
                p = _parts(name, value, 1, 2)
                out.append(f"estop.pressed_at_s={_num(name, p[0])}")
                if len(p) == 2:
                    out.append(f"estop.released_at_s={_num(name, p[1])}")
            elif name == "battery":
                p = _parts(name, value, 1, 2)
                out.append(f"battery.start_v={_num(name, p[0])}")
                if len(p) == 2:
                    out.append(f"battery.sag_v_per_h={_num(name, p[1])}")
            else:
                raise UsageError(f"--fault {name!r}: unknown fault; known are {', '.join(USAGE)}")
    return out


FAULT_FIELDS = tuple(f.name for f in fields(Faults))
