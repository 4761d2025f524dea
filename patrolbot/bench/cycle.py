"""`cycle`: CPU time per control cycle of the controller process (driver, law, telemetry).

Real-time runs against a separate emulator process, side by side: telemetry Zenoh + MCAP (the
headline, what `patrolbot run --log` does), Zenoh only, none; and Zenoh + MCAP against an emulator
in a map (16 sonar readings a SIP: state/sonar and viz/sonar every cycle). process = time.process_time()
between consecutive cycles: every thread of the controller process (driver I/O thread, law,
telemetry encoding, MCAP, Zenoh). loop thread = time.thread_time() of the loop's thread alone.
threads: the process's CPU per cycle split by thread (/proc/self/task/*/schedstat, from cycle
SNAP_FIRST to a few cycles before the end; the two cycles the snapshots fall in are left out of
the percentiles): the loop thread, the driver's I/O thread, the Zenoh sink thread, other Python
threads, and zenoh's own runtime threads (native, not ours to schedule).
"""

from __future__ import annotations

import os
import tempfile
import threading
from typing import Any

from .common import TS, Emulator, Hub, long_circle, md_table, percentile, rnd, thread_cpu, timed_run

DEFAULT_S = 20.0
QUICK_S = 2.0
CONDITIONS = (("zenoh+mcap", True, True), ("zenoh", True, False), ("none", False, False))
# the same run in a map: 16 sonar readings in every SIP, so state/sonar and viz/sonar every cycle
# (the long circle, started where it stays clear of the room's walls and its crate)
SONAR = ("zenoh+mcap+sonar", ("--map", "room", "--start", "0,-1.5,0"))
SNAP_FIRST = 5  # first cycle of the per-thread split (after the start-up cycles)
THREAD_GROUPS = ("loop", "io", "zenoh_sink", "other_python", "zenoh_runtime")


class _ThreadSplit:
    """Snapshots of every thread's CPU at cycle `first` and `last` (see the module docstring)."""

    def __init__(self, first: int, last: int) -> None:
        self.first, self.last = first, max(first + 1, last)
        self.a: dict[int, tuple[str, float]] = {}
        self.b: dict[int, tuple[str, float]] = {}
        self.loop_tid = threading.get_native_id()
        self.python: set[int] = set()

    def __call__(self, k: int) -> None:
        if k == self.first:
            self.a = thread_cpu()
        elif k == self.last:
            self.b = thread_cpu()
            self.python = {t.native_id for t in threading.enumerate() if t.native_id is not None}

    def groups(self) -> dict[str, float | None] | None:
        if not self.a or not self.b:
            return None
        n = self.last - self.first
        out = dict.fromkeys(THREAD_GROUPS, 0.0)
        for tid, (name, cpu) in self.b.items():
            used = cpu - self.a.get(tid, (name, 0.0))[1]
            if tid == self.loop_tid:
                g = "loop"
            elif name == "patrolbot-io":
                g = "io"
            elif name.startswith("zenoh-sink"):
                g = "zenoh_sink"
            elif tid in self.python:
                g = "other_python"
            else:
                g = "zenoh_runtime"
            out[g] += used
        return {g: rnd(v * 1000.0 / n) for g, v in out.items()}


def _stats(log: Any, split: _ThreadSplit) -> dict[str, Any]:
    skip = {split.first, split.last}  # the cycles the snapshots' own cost fell in (intervals k -> k+1)
    proc = [(b - a) * 1000 for i, (a, b) in enumerate(zip(log.proc_cpu, log.proc_cpu[1:])) if i not in skip]
    main = [(b - a) * 1000 for i, (a, b) in enumerate(zip(log.thread_cpu, log.thread_cpu[1:]))
            if i not in skip]
    mean = sum(proc) / len(proc) if proc else None
    return {
        "cpu_ms_p50": rnd(percentile(proc, 50)), "cpu_ms_p99": rnd(percentile(proc, 99)),
        "budget_share": None if mean is None else round(mean / (TS * 1000), 4),
        "cpu_ms_mean": rnd(mean), "cpu_ms_max": rnd(max(proc, default=None)),
        "loop_thread_ms_p50": rnd(percentile(main, 50)), "loop_thread_ms_p99": rnd(percentile(main, 99)),
        "cycles": len(proc), "threads_ms": split.groups(),
    }


def _records_per_cycle(path: str) -> dict[str, float]:
    """Records and bytes a cycle in a log (per state/odom record), and of them the sonar's."""
    from ..telemetry.mcap_log import iter_log

    n = size = cycles = sonar = 0
    for m in iter_log(path):
        n += 1
        size += len(m.data)
        cycles += m.topic.endswith("/state/odom")
        sonar += m.topic.endswith(("/state/sonar", "/viz/sonar"))
    per = max(cycles, 1)
    return {"records": round(n / per, 2), "bytes": round(size / per), "sonar_records": round(sonar / per, 2)}


def run(quick: bool = False, duration: float | None = None, **_: Any) -> dict[str, Any]:
    dur = duration or (QUICK_S if quick else DEFAULT_S)
    ref = long_circle(dur)
    rows: dict[str, Any] = {}
    with Emulator() as emu, Hub() as hub, tempfile.TemporaryDirectory() as tmp:
        session = hub.session()
        try:
            expected = int((ref.duration + 1.0) / TS)  # cycles of the run (settle 1 s)
            for name, zen, mcap in CONDITIONS:
                split = _ThreadSplit(SNAP_FIRST, expected - 4)
                log = timed_run(emu.urls[0], ref, session=session if zen else None,
                                mcap_path=os.path.join(tmp, f"{name}.mcap") if mcap else None,
                                after_cycle=split)
                rows[name] = _stats(log, split)
            with Emulator(extra=SONAR[1]) as room:
                split = _ThreadSplit(SNAP_FIRST, expected - 4)
                log = timed_run(room.urls[0], ref, session=session,
                                mcap_path=os.path.join(tmp, "sonar.mcap"), after_cycle=split)
                rows[SONAR[0]] = _stats(log, split)
                rows[SONAR[0]]["records_per_cycle"] = _records_per_cycle(os.path.join(tmp, "sonar.mcap"))
            rows["zenoh+mcap"]["records_per_cycle"] = _records_per_cycle(os.path.join(tmp, "zenoh+mcap.mcap"))
        finally:
            session.close()
    with Emulator(lockstep=True) as emu:
        # the same loop with no telemetry in lockstep: cycles back to back, so caches stay warm
        # (real time sleeps 99 ms between cycles); the gap to "none" is the cost of waking cold
        split = _ThreadSplit(SNAP_FIRST, int((ref.duration + 1.0) / TS) - 4)
        warm = _stats(timed_run(emu.urls[0], ref, lockstep=True, after_cycle=split), split)
    head = rows["zenoh+mcap"]
    return {"cpu_ms_p50": head["cpu_ms_p50"], "cpu_ms_p99": head["cpu_ms_p99"],
            "budget_share": head["budget_share"], "cpu_ms_mean": head["cpu_ms_mean"],
            "main_thread_ms_p50": head["loop_thread_ms_p50"], "cycles": head["cycles"],
            "duration_s": dur, "conditions": rows, "warm_none_lockstep": warm}


def table(res: dict[str, Any]) -> str:
    hdr = ["telemetry", "process p50", "process p99", "process mean", "process max", "loop thread p50",
           "loop thread p99", "budget share", "cycles"]
    rows = [[k, v["cpu_ms_p50"], v["cpu_ms_p99"], v["cpu_ms_mean"], v["cpu_ms_max"], v["loop_thread_ms_p50"],
             v["loop_thread_ms_p99"], v["budget_share"], v["cycles"]] for k, v in res["conditions"].items()]
    split = [[k, *(v["threads_ms"] or {}).values()] for k, v in res["conditions"].items()
             if v.get("threads_ms")]
    by_thread = ("\n\nCPU ms per cycle by thread (loop = the control loop's thread, io = the driver's I/O "
                 "thread, zenoh_runtime = zenoh's native threads):\n\n"
                 + md_table(["telemetry", *THREAD_GROUPS], split, "{:.3f}")) if split else ""
    per = {k: v["records_per_cycle"] for k, v in res["conditions"].items() if v.get("records_per_cycle")}
    if per:
        by_thread += "\n\nLogged per cycle: " + "; ".join(
            f"{k}: {v['records']} records, {v['bytes']} bytes" for k, v in per.items())
    none = res["conditions"].get("none", {})
    warm = res.get("warm_none_lockstep")
    if warm:
        by_thread += (f"\n\nThe same loop, no telemetry, in lockstep (cycles back to back, caches warm): "
                      f"process p50 {warm['cpu_ms_p50']} ms, loop thread p50 {warm['loop_thread_ms_p50']} ms "
                      f"per cycle (real time, none: {none.get('cpu_ms_p50')} / "
                      f"{none.get('loop_thread_ms_p50')})")
    return (md_table(hdr, rows, "{:.3f}") + by_thread
            + f"\n\nCPU ms per 100 ms cycle, {res['duration_s']:g} s real time each; headline (zenoh+mcap): "
              f"cpu_ms_p50 = {res['cpu_ms_p50']}, cpu_ms_p99 = {res['cpu_ms_p99']} (targets <= 0.5, <= 1.0), "
              f"none p50 = {none.get('cpu_ms_p50')} (target <= 0.3), budget_share = {res['budget_share']}")
