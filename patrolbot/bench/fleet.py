"""`fleet`: N emulated robots and N controllers, all publishing to one Zenoh network, real time.

One `patrolbot sim --robots N` process; N controllers (one thread each, with its own driver I/O
thread) in this process, sharing one Zenoh session connected to a hub process that subscribes to
`patrolbot/**`. A robot misses a deadline when a SIP period passes without its command (lost or
stale SIP, or a command later than 100 ms after its SIP). All N controllers start tracking in
the same instant (a barrier), so their start-up work (Zenoh declarations, anchoring, the info
record) piles into the first cycles: `missed` counts from the 11th cycle on, `missed_with_startup`
from the first.
"""

from __future__ import annotations

import os
import threading
import time
from typing import Any

from .common import Emulator, Hub, long_circle, md_table, timed_run

SIZES = (1, 5, 10, 20, 30, 40, 50, 64, 80, 96, 128)  # 128: the emulator's limit (MAX_ROBOTS)
QUICK_SIZES = (1, 3)
TARGET = 64  # issue 15: robots with no missed cycle on 2 cores
DEFAULT_S = 20.0
QUICK_S = 2.0
WARMUP_CYCLES = 10  # the first second: every controller starting in the same 100 ms
SETUP_AT_ONCE = 2
START_S = 60.0  # all robots connected within this


def _step(n: int, dur: float, hub: Hub, session: Any) -> dict[str, Any]:
    from patrolbot.params import load_robot_params

    ref = long_circle(dur)
    params = load_robot_params("patrolbot")  # parsed once, not once per robot
    with Emulator(robots=n) as emu:
        logs: list[Any] = [None] * n
        errors: list[str] = []
        # Every controller starts tracking at once, after all of them have connected and loaded
        # their configuration: the start-up of one must not count as the run time of another.
        # At most SETUP_AT_ONCE handshakes and set-ups at a time, so the robots already connected
        # keep getting their SIPs read (40 parallel handshakes starved some links past 0.5 s).
        t_go: list[tuple[float, float, float | None]] = []  # (monotonic, process CPU, emulator CPU)

        def go() -> None:
            t_go.append((time.monotonic(), time.process_time(), emu.cpu_s()))

        start = threading.Barrier(n, timeout=START_S, action=go)
        setup = threading.Semaphore(SETUP_AT_ONCE)

        def ready(_robot: Any) -> None:
            setup.release()
            start.wait()

        def drive(i: int) -> None:
            try:
                logs[i] = timed_run(emu.urls[i], ref, session=session, params=params,
                                    before_connect=lambda: setup.acquire(timeout=START_S), on_connected=ready)
            except Exception as exc:  # one robot failing to connect is a result, not a crash
                setup.release()  # (an extra permit after a failure only speeds up the others)
                start.abort()
                errors.append(f"robot {i + 1}: {type(exc).__name__}: {exc}")

        before = hub.count() or 0
        threads = [threading.Thread(target=drive, args=(i,), daemon=True) for i in range(n)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(dur + START_S + 30.0)
        t1, cpu1, ecpu1 = time.monotonic(), time.process_time(), emu.cpu_s()
        t0, cpu0, ecpu0 = t_go[0] if t_go else (t1, cpu1, ecpu1)
        wall = max(1e-6, t1 - t0)  # the tracking part: from the common start to the last robot's end
    time.sleep(0.3)  # the hub's last samples
    received = (hub.count() or 0) - before
    done = [lg for lg in logs if lg is not None and lg.result is not None]
    timings = [lg.timing(first=WARMUP_CYCLES) for lg in done]
    lost = n - len(done)
    return {
        "robots": n, "missed": sum(t["missed"] for t in timings) + lost,
        "missed_with_startup": sum(lg.missed() for lg in done) + lost,
        "robots_missing": sum(1 for t in timings if t["missed"]) + lost,
        "late": sum(t["late"] or 0 for t in timings),
        "period_p99_dev_ms_worst": max((t["period_p99_dev_ms"] or 0 for t in timings), default=None),
        "sip_to_command_p99_ms_worst": max((t["sip_to_command_p99_ms"] or 0 for t in timings), default=None),
        "cycles": sum(t["cycles"] for t in timings),
        "controller_cpu_share": round((cpu1 - cpu0) / wall, 3),
        "emulator_cpu_share": None if ecpu0 is None or ecpu1 is None else round((ecpu1 - ecpu0) / wall, 3),
        "hub_received": received, "errors": errors[:3],
    }


def run(quick: bool = False, duration: float | None = None, sizes: list[int] | None = None,
        **_: Any) -> dict[str, Any]:
    dur = duration or (QUICK_S if quick else DEFAULT_S)
    plan = list(sizes or (QUICK_SIZES if quick else SIZES))
    rows: list[dict[str, Any]] = []
    best = 0
    failures = 0
    with Hub() as hub:
        session = hub.session()
        try:
            for n in plan:
                row = _step(n, dur, hub, session)
                rows.append(row)
                if row["missed"] == 0 and failures == 0:
                    best = n
                elif row["missed"]:
                    failures += 1
                    if failures >= 2:  # confirmed past the limit: larger fleets only take longer
                        break
        finally:
            session.close()
    return {"max_robots_no_miss": best, "duration_s": dur, "cores": os.cpu_count(), "per_n": rows,
            "sizes_tried": plan, "quick": quick}


def table(res: dict[str, Any]) -> str:
    hdr = ["N", "missed", "missed incl. first 1 s", "robots missing", "late (all)",
           "period p99 dev ms (worst)", "SIP->cmd p99 ms (worst)", "controller CPU (cores)",
           "emulator CPU (cores)", "hub samples"]
    rows = [[r["robots"], r["missed"], r["missed_with_startup"], r["robots_missing"], r["late"],
             r["period_p99_dev_ms_worst"], r["sip_to_command_p99_ms_worst"], r["controller_cpu_share"],
             r["emulator_cpu_share"],
             r["hub_received"]] for r in res["per_n"]]
    head = md_table(hdr, rows, "{:.3f}")
    if res.get("quick"):
        tried = ", ".join(str(n) for n in res.get("sizes_tried") or [r["robots"] for r in res["per_n"]])
        return (head + f"\n\n--quick: only N = {tried}, {res['duration_s']:g} s each -- a check that the "
                f"fleet benchmark runs, not a measure of the limit: max_robots_no_miss = "
                f"{res['max_robots_no_miss']} of those (the full run tries N up to {SIZES[-1]}, "
                f"{DEFAULT_S:g} s each; target >= {TARGET})")
    return (head + f"\n\nmax_robots_no_miss = {res['max_robots_no_miss']} "
            f"({res['duration_s']:g} s real time per N, {res['cores']} cores; target >= {TARGET})")
