"""`cycle`: CPU time per control cycle of the controller process (driver, law, telemetry).

Real-time runs against a separate emulator process, side by side: telemetry Zenoh + MCAP (the
headline, what `patrolbot run --log` does), Zenoh only, none. process = time.process_time()
between consecutive cycles: every thread of the controller process (driver I/O thread, law,
telemetry encoding, MCAP, Zenoh). loop thread = time.thread_time() of the loop's thread alone.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

from .common import TS, Emulator, Hub, long_circle, md_table, percentile, rnd, timed_run

DEFAULT_S = 20.0
QUICK_S = 2.0
CONDITIONS = (("zenoh+mcap", True, True), ("zenoh", True, False), ("none", False, False))


def _stats(log: Any) -> dict[str, Any]:
    proc = [(b - a) * 1000 for a, b in zip(log.proc_cpu, log.proc_cpu[1:])]
    main = [(b - a) * 1000 for a, b in zip(log.thread_cpu, log.thread_cpu[1:])]
    mean = sum(proc) / len(proc) if proc else None
    return {
        "cpu_ms_p50": rnd(percentile(proc, 50)), "cpu_ms_p99": rnd(percentile(proc, 99)),
        "budget_share": None if mean is None else round(mean / (TS * 1000), 4),
        "cpu_ms_mean": rnd(mean), "cpu_ms_max": rnd(max(proc, default=None)),
        "loop_thread_ms_p50": rnd(percentile(main, 50)), "loop_thread_ms_p99": rnd(percentile(main, 99)),
        "cycles": len(proc),
    }


def run(quick: bool = False, duration: float | None = None, **_: Any) -> dict[str, Any]:
    dur = duration or (QUICK_S if quick else DEFAULT_S)
    ref = long_circle(dur)
    rows: dict[str, Any] = {}
    with Emulator() as emu, Hub() as hub, tempfile.TemporaryDirectory() as tmp:
        session = hub.session()
        try:
            for name, zen, mcap in CONDITIONS:
                log = timed_run(emu.urls[0], ref, session=session if zen else None,
                                mcap_path=os.path.join(tmp, f"{name}.mcap") if mcap else None)
                rows[name] = _stats(log)
        finally:
            session.close()
    head = rows["zenoh+mcap"]
    return {"cpu_ms_p50": head["cpu_ms_p50"], "cpu_ms_p99": head["cpu_ms_p99"],
            "budget_share": head["budget_share"], "cpu_ms_mean": head["cpu_ms_mean"],
            "main_thread_ms_p50": head["loop_thread_ms_p50"], "cycles": head["cycles"],
            "duration_s": dur, "conditions": rows}


def table(res: dict[str, Any]) -> str:
    hdr = ["telemetry", "process p50", "process p99", "process mean", "process max", "loop thread p50",
           "loop thread p99", "budget share", "cycles"]
    rows = [[k, v["cpu_ms_p50"], v["cpu_ms_p99"], v["cpu_ms_mean"], v["cpu_ms_max"], v["loop_thread_ms_p50"],
             v["loop_thread_ms_p99"], v["budget_share"], v["cycles"]] for k, v in res["conditions"].items()]
    return (md_table(hdr, rows, "{:.3f}") + f"\n\nCPU ms per 100 ms cycle, {res['duration_s']:g} s real time "
            f"each; headline (zenoh+mcap): cpu_ms_p99 = {res['cpu_ms_p99']} (target <= 2), "
            f"budget_share = {res['budget_share']}")
