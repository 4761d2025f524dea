"""`loop`: a real-time tracking run against the emulator over TCP, other core idle, then loaded.

Emulator: a separate `patrolbot sim` process (real time). Controller: this process, telemetry on
(Zenoh to a hub process, MCAP to a temporary file). Loaded: one pure-Python busy-loop process.
Period = time between consecutive commands leaving the host; deviation from 100 ms.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

from .common import BusyLoad, Emulator, Hub, long_circle, md_table, timed_run

DEFAULT_S = 120.0
QUICK_S = 3.0
KEYS = ("period_p50_dev_ms", "period_p99_dev_ms", "period_max_dev_ms", "missed",
        "sip_to_command_p50_ms", "sip_to_command_p99_ms")


def run(quick: bool = False, duration: float | None = None, **_: Any) -> dict[str, Any]:
    dur = duration or (QUICK_S if quick else DEFAULT_S)
    ref = long_circle(dur)
    out: dict[str, Any] = {"duration_s": dur}
    with Emulator() as emu, Hub() as hub, tempfile.TemporaryDirectory() as tmp:
        session = hub.session()
        try:
            for cond, busy in (("idle", 0), ("loaded", 1)):
                with BusyLoad(busy):
                    cpu0 = emu.cpu_s()
                    log = timed_run(emu.urls[0], ref, session=session,
                                    mcap_path=os.path.join(tmp, f"{cond}.mcap"))
                    cpu1 = emu.cpu_s()
                t = log.timing()
                t["emulator_cpu_share"] = (None if cpu0 is None or cpu1 is None
                                           else round((cpu1 - cpu0) / max(1e-9, log.result.wall_s), 4))
                out[cond] = t
        finally:
            session.close()
    return out


def table(res: dict[str, Any]) -> str:
    conds = [c for c in ("idle", "loaded") if c in res]
    keys = [*KEYS, "sip_to_command_max_ms", "sip_period_p99_dev_ms", "late", "cycles"]
    rows = [[k, *(res[c].get(k) for c in conds)] for k in keys]
    return (md_table(["metric", *conds], rows, "{:.3f}")
            + f"\n\n{res['duration_s']:g} s real time per condition (targets, idle: "
              "period_p99_dev_ms <= 0.5, missed = 0)")
