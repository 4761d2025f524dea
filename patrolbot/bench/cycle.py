"""`cycle`: CPU time per control cycle of the controller process (driver, law, telemetry).

A real-time run against a separate emulator process with telemetry on (Zenoh + MCAP).
process = time.process_time() between consecutive cycles: every thread of the controller
process (driver I/O thread, law, telemetry encoding, MCAP, Zenoh). main = time.thread_time() of
the loop's thread alone.
"""

from __future__ import annotations

import os
import tempfile
from typing import Any

from .common import TS, Emulator, Hub, long_circle, md_table, percentile, rnd, timed_run

DEFAULT_S = 30.0
QUICK_S = 3.0


def run(quick: bool = False, duration: float | None = None, **_: Any) -> dict[str, Any]:
    dur = duration or (QUICK_S if quick else DEFAULT_S)
    with Emulator() as emu, Hub() as hub, tempfile.TemporaryDirectory() as tmp:
        session = hub.session()
        try:
            log = timed_run(emu.urls[0], long_circle(dur), session=session,
                            mcap_path=os.path.join(tmp, "cycle.mcap"))
        finally:
            session.close()
    proc = [(b - a) * 1000 for a, b in zip(log.proc_cpu, log.proc_cpu[1:])]
    main = [(b - a) * 1000 for a, b in zip(log.thread_cpu, log.thread_cpu[1:])]
    mean = sum(proc) / len(proc) if proc else None
    return {
        "cpu_ms_p50": rnd(percentile(proc, 50)), "cpu_ms_p99": rnd(percentile(proc, 99)),
        "budget_share": None if mean is None else round(mean / (TS * 1000), 4),
        "cpu_ms_mean": rnd(mean), "cpu_ms_max": rnd(max(proc, default=None)),
        "main_thread_ms_p50": rnd(percentile(main, 50)), "main_thread_ms_p99": rnd(percentile(main, 99)),
        "cycles": len(proc), "duration_s": dur,
    }


def table(res: dict[str, Any]) -> str:
    rows = [["whole process", res["cpu_ms_p50"], res["cpu_ms_p99"], res["cpu_ms_mean"], res["cpu_ms_max"]],
            ["loop thread only", res["main_thread_ms_p50"], res["main_thread_ms_p99"], None, None]]
    return (md_table(["CPU per cycle (ms)", "p50", "p99", "mean", "max"], rows, "{:.3f}")
            + f"\n\nbudget_share = {res['budget_share']} of the 100 ms period; {res['cycles']} cycles "
              "(target cpu_ms_p99 <= 2)")
