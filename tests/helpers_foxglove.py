"""An independent Foxglove WebSocket client for the tests (the `websockets` package, not the SDK).

Speaks the protocol as the SDK serves it (shared/docs/foxglove-notes.md section 3): subprotocol
`foxglove.sdk.v1`; the server sends `serverInfo`, then `advertise` (one per new channel later);
the client sends `subscribe` with ids it chooses; message data are binary frames
`0x01 | u32 LE subscription id | u64 LE log time ns | payload`.
"""

from __future__ import annotations

import asyncio
import json
import re
import struct
import subprocess
import time
from collections.abc import Callable
from typing import Any

from websockets.asyncio.client import connect

SUBPROTOCOL = "foxglove.sdk.v1"
# foxglove-sdk 0.30.3: a channel created while a client is connecting can be advertised to it and
# yet be unknown to its session for a moment; the subscribe then gets this status (level 2) and
# nothing else. Seen about once in 20 connections made just as the first channels appear; a
# second subscribe works. The client here retries, as a viewer that reconnects would.
_UNKNOWN = re.compile(r"^Unknown channel ID: (\d+)$")
Got = dict[str, list[tuple[int, bytes]]]  # topic -> [(log time ns, payload)]


async def _collect(port: int, want: Callable[[str], bool], done: Callable[[Got], bool],
                   timeout: float) -> tuple[dict[str, Any], dict[str, dict], Got]:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout
    async with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], max_size=None) as ws:
        assert ws.subprotocol == SUBPROTOCOL
        info = json.loads(await asyncio.wait_for(ws.recv(), timeout))
        assert info["op"] == "serverInfo"
        adv: dict[str, dict] = {}
        subs: dict[int, str] = {}
        got: Got = {}
        retries: list[int] = []
        while not done(got):
            left = deadline - loop.time()
            if left <= 0:
                break
            try:
                frame = await asyncio.wait_for(ws.recv(), left)
            except TimeoutError:
                break
            if isinstance(frame, str):
                m = json.loads(frame)
                bad = _UNKNOWN.match(m.get("message", "")) if m["op"] == "status" else None
                if bad:  # see below: subscribe to that channel again, once it is known
                    await asyncio.sleep(0.05)
                    cid = int(bad.group(1))
                    retry = [{"id": sid, "channelId": cid} for sid, t in subs.items() if adv[t]["id"] == cid]
                    retries.append(cid)
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": retry}))
                if m["op"] == "advertise":
                    new = []
                    for ch in m["channels"]:
                        adv[ch["topic"]] = ch
                        if want(ch["topic"]) and ch["topic"] not in subs.values():
                            sid = len(subs) + 1
                            subs[sid] = ch["topic"]
                            new.append({"id": sid, "channelId": ch["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif frame[0] == 0x01:
                sid, log_time = struct.unpack_from("<IQ", frame, 1)
                got.setdefault(subs[sid], []).append((log_time, bytes(frame[13:])))
        return info, adv, got


def collect(port: int, want: Callable[[str], bool], done: Callable[[Got], bool],
            timeout: float = 20.0) -> tuple[dict[str, Any], dict[str, dict], Got]:
    """Connect, subscribe to every advertised topic `want` accepts (also ones advertised later),
    receive until `done(got)` or `timeout`; -> (serverInfo, advertised channels by topic, got)."""
    return asyncio.run(_collect(port, want, done, timeout))


_ANNOUNCE = re.compile(r"foxglove live view on ws://([\d.]+):(\d+)")


def announced_port(proc: subprocess.Popen, timeout: float = 30.0) -> int:
    """The port a `patrolbot ... --foxglove 0` process announces on stderr (read line by line)."""
    end = time.monotonic() + timeout
    seen = []
    while time.monotonic() < end:
        line = proc.stderr.readline()
        if not line:
            if proc.poll() is not None:
                break
            continue
        text = line.decode() if isinstance(line, bytes) else line
        seen.append(text)
        m = _ANNOUNCE.search(text)
        if m:
            return int(m.group(2))
    raise AssertionError(f"no foxglove announcement; stderr so far: {''.join(seen)!r}")


def field(payload: Any, path: tuple[str, ...]) -> Any:
    """payload[path[0]][path[1]]... (KeyError when the layout reads a field that is not there)."""
    for key in path:
        payload = payload[key]
    return payload


def median_period_s(items: list[tuple[int, bytes]]) -> float:
    """Median spacing of the log times (s)."""
    ts = sorted(t for t, _ in items)
    d = sorted(b - a for a, b in zip(ts, ts[1:]))
    return d[len(d) // 2] / 1e9
