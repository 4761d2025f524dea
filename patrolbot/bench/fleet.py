"""`fleet`: N emulated robots and N controllers, all publishing to one Zenoh network, real time.

One `patrolbot sim --robots N` emulator (its robots over processes as `--processes auto` puts
them); N controllers (one thread each, with its own driver I/O thread) spread over W controller
processes (`--workers`; default one per core, or one per ROBOTS_PER_PROCESS robots when that is
more; `--quick`: W = 1, this process), each process sharing one Zenoh session connected to a hub
process that subscribes to `patrolbot/**`. A robot misses a deadline when a SIP period passes
without its command (lost or stale SIP, or a command later than 100 ms after its SIP); a run that
ends early (its reason in `aborted`) counts one more. All N controllers start tracking in the same
instant (a barrier, once each has set up), so what their first cycles do at once (Zenoh
declarations, anchoring) piles up there: `missed` counts from the 11th cycle on,
`missed_with_startup` from the first.

With `--map` every robot lives in that map (`patrolbot sim --map`): its sonar in every SIP, the
contact guard in its plant. `--map building` is the generated building of `bench world` (500 walls,
60,000 scan points) with its RobotHome where the bench circle clears everything; every robot starts
there (the robots do not see or touch each other).

`--priorities deploy` runs the emulator's processes at niceness -5 (with root) and the hub's at
+10, as a deployment may run the robots' own firmware and a dashboard (PRIORITIES); `flat` (the
default) runs everything at the caller's niceness. The figures say which niceness each ran at.
"""

from __future__ import annotations

import gc
import math
import os
import threading
import time
from collections import Counter
from typing import Any

from sim_server import ROBOTS_PER_PROCESS  # controllers a process, as the emulator's robots

from .common import (
    Emulator,
    Hub,
    SpeedProbe,
    allowed_nice,
    long_circle,
    md_table,
    niceness,
    quiet_probe,
    timed_run,
)

SIZES = (1, 5, 10, 20, 30, 40, 50, 64, 80, 96, 128)  # 128: the emulator's limit (MAX_ROBOTS)
QUICK_SIZES = (1, 3)
TARGET = 64  # robots with no missed cycle on 2 cores (docs/benchmarks.md, the targets)
DEFAULT_S = 20.0
QUICK_S = 2.0
WARMUP_CYCLES = 10  # the first second: every controller starting in the same 100 ms
SETUP_AT_ONCE = 2
START_S = 60.0  # all robots connected within this
# The niceness of the fleet's processes. flat (the default): all at the caller's. deploy, as a
# deployment may run them: the emulator ahead, since each robot's firmware runs on its own
# microcontroller and sends its SIPs on time whatever the PC does (below 0 needs root: without it,
# 0); the controllers at the user's own; the hub, which stands for a dashboard reading everything,
# behind: it yields to control, and when the CPU is short it loses samples (`hub samples`).
PRIORITIES = {"deploy": {"emulator": -5, "hub": 10}, "flat": {"emulator": 0, "hub": 0}}


def _drive(urls: list[str], dur: float, session: Any, start: Any, setup: Any) -> dict[str, Any]:
    """Run one controller thread per url in this process; the robots' logs, errors and the CPU
    this process used from the common start (the barrier) to the end."""
    from patrolbot.params import load_robot_params

    ref = long_circle(dur)
    params = load_robot_params("patrolbot")  # parsed once, not once per robot
    n = len(urls)
    logs: list[Any] = [None] * n
    errors: list[str] = []
    cpu0: list[float] = []
    # Every controller starts tracking at once, after all of them have connected and loaded
    # their configuration: the start-up of one must not count as the run time of another.
    # At most SETUP_AT_ONCE handshakes and set-ups at a time, so the robots already connected
    # keep getting their SIPs read (40 parallel handshakes starved some links past 0.5 s).

    def ready(_robot: Any) -> None:
        setup.release()
        start.wait()
        if not cpu0:
            cpu0.append(time.process_time())
            gc.freeze()  # every robot of this process set up: as `patrolbot run` does after set-up

    def drive(i: int) -> None:
        try:
            logs[i] = timed_run(urls[i], ref, session=session, params=params, cpu_times=False,
                                before_connect=lambda: setup.acquire(timeout=START_S), on_ready=ready)
        except Exception as exc:  # one robot failing to connect is a result, not a crash
            setup.release()  # (an extra permit after a failure only speeds up the others)
            start.abort()
            errors.append(f"{urls[i]}: {type(exc).__name__}: {exc}")

    threads = [threading.Thread(target=drive, args=(i,), daemon=True) for i in range(n)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(dur + START_S + 30.0)
    cpu1 = time.process_time()
    done = [lg for lg in logs if lg is not None and lg.result is not None]
    aborts = [f"{lg.result.reason} (cycle {len(lg.cmd_t)})" for lg in done if lg.result.aborted]
    return {"timings": [lg.timing(first=WARMUP_CYCLES) for lg in done], "aborts": aborts,
            "missed_with_startup": [lg.missed() for lg in done], "lost": n - len(done), "errors": errors,
            "cpu_s": cpu1 - (cpu0[0] if cpu0 else cpu1)}


def _compiled() -> bool:
    """Whether the emulator's sonar casts compiled (it runs with this environment: the same answer)."""
    from patrolbot.world import fast

    return fast.available()


def _worker(urls: list[str], dur: float, endpoint: str, start: Any, setup: Any, out: Any) -> None:
    """A controller process: its share of the robots, its own Zenoh session to the hub."""
    from patrolbot.telemetry.zenoh_config import zenoh_config
    from patrolbot.telemetry.zenoh_sink import open_session

    session = open_session(zenoh_config(connect=[endpoint]))
    try:
        res = _drive(urls, dur, session, start, setup)
    except BaseException as exc:  # noqa: BLE001 - reported as the share's result
        res = {"timings": [], "missed_with_startup": [], "lost": len(urls), "cpu_s": 0.0, "aborts": [],
               "errors": [f"worker: {type(exc).__name__}: {exc}"]}
    finally:
        session.close()
    out.put(res)


def _step(n: int, dur: float, hub: Hub, session: Any, workers: int = 1,
          world_map: str | None = None, emulator_nice: int = 0) -> dict[str, Any]:
    workers = max(1, min(workers, n))
    with Emulator(robots=n, world_map=world_map, nice=emulator_nice) as emu, SpeedProbe() as probe:
        emu_nice = niceness(emu.proc.pid) if emu.proc is not None else None
        before = hub.count() or 0
        if workers == 1:
            t_go: list[tuple[float, float | None, float | None]] = []  # (monotonic, emulator, hub CPU)
            start = threading.Barrier(
                n, timeout=START_S, action=lambda: t_go.append((time.monotonic(), emu.cpu_s(), hub.cpu_s())))
            shares = [_drive(emu.urls, dur, session, start, threading.Semaphore(SETUP_AT_ONCE))]
        else:
            import multiprocessing as mp

            ctx = mp.get_context("spawn")
            # the parent is one more party: it notes when the tracking starts
            start = ctx.Barrier(n + 1, timeout=START_S)
            setup = ctx.Semaphore(SETUP_AT_ONCE)
            out = ctx.Queue()
            procs = [ctx.Process(target=_worker, daemon=True,
                                 args=(emu.urls[w::workers], dur, hub.endpoint, start, setup, out))
                     for w in range(workers)]
            for pr in procs:
                pr.start()
            t_go = []
            try:
                start.wait()
                t_go.append((time.monotonic(), emu.cpu_s(), hub.cpu_s()))
            except threading.BrokenBarrierError:
                pass
            shares = [out.get(timeout=dur + 2 * START_S + 60.0) for _ in procs]
            for pr in procs:
                pr.join(10.0)
        t1, ecpu1, hcpu1 = time.monotonic(), emu.cpu_s(), hub.cpu_s()
        t0, ecpu0, hcpu0 = t_go[0] if t_go else (t1, ecpu1, hcpu1)
        wall = max(1e-6, t1 - t0)  # the tracking part: from the common start to the last robot's end
    time.sleep(0.3)  # the hub's last samples
    received = (hub.count() or 0) - before
    timings = [t for sh in shares for t in sh["timings"]]
    lost = sum(sh["lost"] for sh in shares)
    errors = [e for sh in shares for e in sh["errors"]]
    return {
        "robots": n, "workers": workers, "missed": sum(t["missed"] for t in timings) + lost,
        "missed_with_startup": sum(m for sh in shares for m in sh["missed_with_startup"]) + lost,
        "robots_missing": sum(1 for t in timings if t["missed"]) + lost,
        "late": sum(t["late"] or 0 for t in timings),
        "period_p99_dev_ms_worst": max((t["period_p99_dev_ms"] or 0 for t in timings), default=None),
        "sip_to_command_p99_ms_worst": max((t["sip_to_command_p99_ms"] or 0 for t in timings), default=None),
        "cycles": sum(t["cycles"] for t in timings),
        "controller_cpu_share": round(sum(sh["cpu_s"] for sh in shares) / wall, 3),
        "emulator_cpu_share": None if ecpu0 is None or ecpu1 is None else round((ecpu1 - ecpu0) / wall, 3),
        "hub_cpu_share": None if hcpu0 is None or hcpu1 is None else round((hcpu1 - hcpu0) / wall, 3),
        "hub_received": received, "errors": errors[:3], "emulator_nice": emu_nice,
        # where the misses fell (cycle index counted from each robot's start: all start together)
        "missed_at_cycles": sorted(k for t in timings for k in t["missed_at"]),
        # runs that ended early, by reason (each counts as a missed cycle)
        "ended_early": sum(len(sh.get("aborts", ())) for sh in shares),
        "aborted": dict(Counter(a.partition(":")[0] for sh in shares for a in sh.get("aborts", ()))),
        "aborted_examples": [a for sh in shares for a in sh.get("aborts", ())][:3],
        # the host's speed in these minutes: the CPU time of a fixed unit of work (ms; higher = slower)
        **probe.summary(),
    }


def default_workers(n: int, cores: int, quick: bool = False) -> int:
    """Controller processes for N robots: one per core, and more when a process would carry more
    than ROBOTS_PER_PROCESS (its threads then spend their time handing the interpreter lock round:
    64 robots took 0.91 cores of controllers in 2 processes and 0.66 in 3, docs/benchmarks.md);
    --quick: this process."""
    if quick:
        return 1
    return max(cores, math.ceil(n / ROBOTS_PER_PROCESS))


def run(quick: bool = False, duration: float | None = None, sizes: list[int] | None = None,
        workers: int | None = None, world_map: str | None = None, priorities: str = "flat",
        **_: Any) -> dict[str, Any]:
    if world_map == "building":
        import tempfile

        from .world import building_map_file

        with tempfile.TemporaryDirectory(prefix="patrolbot-fleet-") as tmp:
            path = os.path.join(tmp, "building.map")
            building_map_file(path)
            res = run(quick, duration, sizes, workers, path, priorities)
        res["map"] = "building"
        return res
    layout = PRIORITIES[priorities]
    dur = duration or (QUICK_S if quick else DEFAULT_S)
    cores = max(1, os.cpu_count() or 1)
    plan = list(sizes or (QUICK_SIZES if quick else SIZES))
    rows: list[dict[str, Any]] = []
    best = 0
    failures = 0
    quiet = quiet_probe()  # the host's speed before anything starts (ms a probe unit)
    with Hub(nice=layout["hub"]) as hub:
        session = hub.session()
        hub_nice = niceness(hub.proc.pid) if hub.proc is not None else None
        try:
            for n in plan:
                row = _step(n, dur, hub, session, workers or default_workers(n, cores, quick), world_map,
                            layout["emulator"])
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
            "sizes_tried": plan, "quick": quick, "workers": workers or "auto", "map": world_map,
            "sonar_compiled": _compiled() if world_map else None, "probe_quiet_ms": round(quiet, 2),
            # asked for and as the processes ran (read back from them)
            "priorities": {"layout": priorities, "asked": dict(layout),
                           "emulator": rows[0].get("emulator_nice") if rows else None,
                           "controllers": niceness(os.getpid()), "hub": hub_nice}}


def _priorities_text(res: dict[str, Any]) -> str:
    pr = res.get("priorities") or {}
    if not pr:
        return ""
    text = (f"\n\npriorities ({pr['layout']}): niceness emulator {pr['emulator']}, controllers "
            f"{pr['controllers']}, hub {pr['hub']}")
    if pr["layout"] == "deploy":
        text += " (the robots' firmware ahead, a dashboard behind; the default, flat: all alike)"
        asked = pr["asked"]["emulator"]
        if pr["emulator"] is not None and asked != pr["emulator"] and allowed_nice(asked) != asked:
            text += f"; the emulator's {asked} needs root"
    return text


def table(res: dict[str, Any]) -> str:
    hdr = ["N", "missed", "missed incl. first 1 s", "robots missing", "runs ended early", "late (all)",
           "period p99 dev ms (worst)", "SIP->cmd p99 ms (worst)", "controller CPU (cores)",
           "emulator CPU (cores)", "hub CPU (cores)", "hub samples", "host probe ms (p50)"]
    rows = [[r["robots"], r["missed"], r["missed_with_startup"], r["robots_missing"],
             r.get("ended_early"), r["late"],
             r["period_p99_dev_ms_worst"], r["sip_to_command_p99_ms_worst"], r["controller_cpu_share"],
             r["emulator_cpu_share"], r.get("hub_cpu_share"),
             r["hub_received"], r.get("probe_ms_p50")] for r in res["per_n"]]
    head = md_table(hdr, rows, "{:.3f}")
    if res.get("map"):
        how = "compiled" if res.get("sonar_compiled") else "in numpy, without the fast extra"
        head = (f"every robot in the map {res['map']} (sonar and contact in the emulator; the sonar "
                f"{how}):\n\n" + head)
    if res.get("probe_quiet_ms") is not None:
        head += (f"\n\nhost probe: {res['probe_quiet_ms']:g} ms a unit of work on the quiet machine before "
                 f"the first row; a row whose probe is well above that ran while the host was slower "
                 f"(the same work took more CPU time: docs/benchmarks.md, \"Reading the figures\")")
    head += _priorities_text(res)
    if res.get("quick"):
        tried = ", ".join(str(n) for n in res.get("sizes_tried") or [r["robots"] for r in res["per_n"]])
        return (head + f"\n\n--quick: only N = {tried}, {res['duration_s']:g} s each -- a check that the "
                f"fleet benchmark runs, not a measure of the limit: max_robots_no_miss = "
                f"{res['max_robots_no_miss']} of those (the full run tries N up to {SIZES[-1]}, "
                f"{DEFAULT_S:g} s each; target >= {TARGET})")
    return (head + f"\n\nmax_robots_no_miss = {res['max_robots_no_miss']} "
            f"({res['duration_s']:g} s real time per N, {res['cores']} cores, controllers in "
            f"{_workers_text(res)} process(es); target >= {TARGET})")


def _workers_text(res: dict[str, Any]) -> str:
    """How many controller processes the rows used (one number, or a list by N)."""
    used = sorted({r.get("workers", 1) for r in res["per_n"]})
    return str(used[0]) if len(used) == 1 else "/".join(str(w) for w in used)
