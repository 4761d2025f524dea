"""Shared benchmark pieces: statistics, tables, helper processes (emulator, Zenoh hub, busy loop),
and a real-time tracking run that records when each SIP arrived and each command left."""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from patrolbot.errors import UnavailableError

TS = 0.1  # the control period (s)
START_TIMEOUT_S = 20.0


# ---- statistics and tables ---------------------------------------------------------------------

def percentile(values: list[float], q: float) -> float | None:
    """Linear-interpolated q-th percentile (0..100); None for no values."""
    if not values:
        return None
    s = sorted(values)
    pos = (len(s) - 1) * q / 100.0
    lo = math.floor(pos)
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def rnd(v: float | None, digits: int = 3) -> float | None:
    return None if v is None else round(float(v), digits)


def fmt(v: Any, spec: str = "{:.3f}") -> str:
    if v is None:
        return "-"
    if isinstance(v, bool) or isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return spec.format(v)
    return str(v)


def md_table(headers: list[str], rows: list[list[Any]], spec: str = "{:.3f}") -> str:
    """A markdown table (pastes into docs/benchmarks.md as it is)."""
    cells = [[fmt(c, spec) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(headers)]
    line = "| " + " | ".join(h.ljust(w) for h, w in zip(headers, widths)) + " |"
    sep = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    body = ["| " + " | ".join(c.ljust(w) for c, w in zip(r, widths)) + " |" for r in cells]
    return "\n".join([line, sep, *body])


# ---- helper processes ----------------------------------------------------------------------------

def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _python() -> list[str]:
    return [sys.executable]


def allowed_nice(nice: int) -> int:
    """The niceness this process may give a child: a value below 0 (a higher priority) needs
    root (or CAP_SYS_NICE, which is not asked for here), so without it such a value becomes 0."""
    if nice < 0 and (not hasattr(os, "geteuid") or os.geteuid() != 0):
        return 0
    return nice


def nice_prefix(nice: int) -> list[str]:
    """`nice -n N` in front of a command, so that the process and every thread and process it
    starts run at niceness N (Linux counts it per thread, inherited at creation: it has to be set
    before the program starts its threads); nothing when N is 0 or there is no `nice` program."""
    nice = allowed_nice(nice)
    if nice == 0 or shutil.which("nice") is None:
        return []
    return ["nice", "-n", str(nice)]


def niceness(pid: int) -> int | None:
    """A process's niceness (that of its main thread), None when it cannot be read."""
    try:
        return os.getpriority(os.PRIO_PROCESS, pid)
    except (OSError, AttributeError):
        return None


def _stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 5.0) -> None:
    if proc.poll() is not None:
        return
    try:
        proc.send_signal(sig)
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout)


def cpu_seconds(pid: int) -> float | None:
    """utime + stime of a process from /proc (Linux), in seconds."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


def tree_cpu_seconds(pid: int) -> float | None:
    """cpu_seconds of a process and of every live process under it (an emulator of several
    processes); None when the process itself cannot be read."""
    own = cpu_seconds(pid)
    if own is None:
        return None
    total, todo, seen = own, [pid], {pid}
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/task/{p}/children", encoding="ascii") as f:
                kids = [int(k) for k in f.read().split()]
        except (OSError, ValueError):
            continue
        for k in kids:
            if k not in seen:
                seen.add(k)
                todo.append(k)
                total += cpu_seconds(k) or 0.0
    return total


def thread_cpu() -> dict[int, tuple[str, float]]:
    """CPU seconds of each live thread of this process, by native id, with its name: Python threads
    by their threading name, native ones (zenoh's runtime) by their kernel name. Linux
    (/proc/self/task/*/schedstat, nanoseconds); {} elsewhere."""
    names = {t.native_id: t.name for t in threading.enumerate()}
    out: dict[int, tuple[str, float]] = {}
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return out
    for tid in tids:
        try:
            with open(f"/proc/self/task/{tid}/schedstat", encoding="ascii") as f:
                ns = int(f.read().split()[0])
            name = names.get(int(tid))
            if name is None:
                with open(f"/proc/self/task/{tid}/comm", encoding="ascii") as f:
                    name = f.read().strip()
        except (OSError, ValueError, IndexError):
            continue
        out[int(tid)] = (name, ns / 1e9)
    return out


class Emulator:
    """`patrolbot sim` as a separate process on 127.0.0.1 (ephemeral ports); `urls` after start."""

    def __init__(self, robots: int = 1, lockstep: bool = False, scenario: str = "nominal",
                 world_map: str | None = None, extra: tuple[str, ...] = (), nice: int = 0) -> None:
        """`world_map`: a map name or file every robot lives in (None: no map); `extra`: more
        `patrolbot sim` arguments (e.g. --start 0,-1.5,0); `nice`: the niceness its processes run
        at (below 0 only with the right to: `allowed_nice`)."""
        self.robots, self.lockstep, self.scenario, self.extra = robots, lockstep, scenario, tuple(extra)
        self.world_map = world_map
        self.nice = nice
        self.proc: subprocess.Popen | None = None
        self.urls: list[str] = []

    def __enter__(self) -> Emulator:
        cmd = [*_python(), "-m", "patrolbot", "sim", "--port", "0", "--robots", str(self.robots),
               "--json", "--scenario", self.scenario, *self.extra]
        if self.lockstep:
            cmd.append("--lockstep")
        if self.world_map is not None:
            cmd += ["--map", self.world_map]
        self.proc = subprocess.Popen([*nice_prefix(self.nice), *cmd], stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True)
        deadline = time.monotonic() + START_TIMEOUT_S
        lines: list[str] = []
        reader = threading.Thread(target=lambda: lines.extend(
            self.proc.stdout.readline() for _ in range(self.robots)), daemon=True)  # type: ignore[union-attr]
        reader.start()
        reader.join(max(0.0, deadline - time.monotonic()))
        good = [json.loads(ln) for ln in lines if ln.strip()]
        if len(good) < self.robots:
            self.__exit__()
            raise UnavailableError(f"the emulator did not report {self.robots} endpoint(s) in time")
        self.urls = [f"tcp://{ep['tcp']}" for ep in good]
        return self

    def cpu_s(self) -> float | None:
        return tree_cpu_seconds(self.proc.pid) if self.proc is not None else None

    def __exit__(self, *exc: object) -> None:
        if self.proc is not None:
            _stop(self.proc)
            if self.proc.stdout is not None:
                self.proc.stdout.close()


class Hub:
    """A Zenoh peer in another process listening on 127.0.0.1 and counting `patrolbot/**` samples.

    It stands for the dashboard/recorder a deployment would have; the benchmarks connect to it.
    """

    def __init__(self, keys: tuple[str, ...] = (), nice: int = 0) -> None:
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.keys = keys  # what the hub subscribes to (default patrolbot/**)
        self.nice = nice  # the niceness it runs at (a dashboard may be made to yield to control)
        self.proc: subprocess.Popen | None = None

    def __enter__(self) -> Hub:
        self.proc = subprocess.Popen([*nice_prefix(self.nice), *_python(), "-m", "patrolbot.bench.hub",
                                      self.endpoint, *self.keys],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.DEVNULL, text=True)
        if self._ask("ready") is None:
            self.__exit__()
            raise UnavailableError("the Zenoh hub process did not start")
        return self

    def _ask(self, what: str) -> str | None:
        assert self.proc is not None and self.proc.stdin is not None and self.proc.stdout is not None
        try:
            self.proc.stdin.write(what + "\n")
            self.proc.stdin.flush()
        except OSError:
            return None
        out: list[str] = []
        t = threading.Thread(target=lambda: out.append(self.proc.stdout.readline()), daemon=True)  # type: ignore[union-attr]
        t.start()
        t.join(START_TIMEOUT_S)
        return out[0].strip() if out and out[0] else None

    def count(self) -> int | None:
        """Samples received so far."""
        ans = self._ask("count")
        return int(ans) if ans and ans.isdigit() else None

    def cpu_s(self) -> float | None:
        """CPU seconds the hub process has used (it stands for a dashboard reading everything)."""
        return cpu_seconds(self.proc.pid) if self.proc is not None else None

    def session(self) -> Any:
        """A Zenoh session in this process connected to the hub (loopback only, no scouting)."""
        from patrolbot.telemetry.zenoh_config import zenoh_config
        from patrolbot.telemetry.zenoh_sink import open_session

        return open_session(zenoh_config(connect=[self.endpoint]))

    def __exit__(self, *exc: object) -> None:
        if self.proc is not None:
            try:
                if self.proc.stdin is not None:
                    self.proc.stdin.close()
            except OSError:
                pass
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                _stop(self.proc, signal.SIGKILL)
            if self.proc.stdout is not None:
                self.proc.stdout.close()


PROBE_LOOPS = 60_000  # ~4-7 ms of pure Python on the reference machine


def probe_unit(loops: int = PROBE_LOOPS) -> float:
    """One fixed unit of pure-Python work; -> the CPU time it took this thread (ms)."""
    c = time.thread_time()
    s = 0
    for i in range(loops):
        s += i * i % 7
    return (time.thread_time() - c) * 1000.0


def quiet_probe(units: int = 5) -> float:
    """The fastest of a few probe units (ms): the host's speed before a benchmark starts anything."""
    best = math.inf
    for _ in range(max(1, units)):
        best = min(best, probe_unit())
        time.sleep(0.02)
    return best


class SpeedProbe:
    """The host's speed while a benchmark runs: one probe unit every `period_s` in a thread of this
    process, timed by that thread's CPU clock (waiting for a core or the interpreter lock does not
    count; a slower core does). On a shared virtual machine the same work takes up to 1.8 times the
    CPU time in some minutes as in others (docs/benchmarks.md, "Reading the figures"), so a row of a
    real-time benchmark is read beside the probe of its minutes. Costs ~1 % of a core."""

    def __init__(self, period_s: float = 0.5) -> None:
        self.period_s = period_s
        self.samples: list[float] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __enter__(self) -> SpeedProbe:
        self._thread = threading.Thread(target=self._run, name="speed-probe", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            self.samples.append(probe_unit())

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    def summary(self) -> dict[str, float | int | None]:
        """probe_ms_p50 / _p90 (None before the first sample) and the number of samples."""
        s = list(self.samples)
        return {"probe_ms_p50": rnd(percentile(s, 50), 2), "probe_ms_p90": rnd(percentile(s, 90), 2),
                "probe_samples": len(s)}


class BusyLoad:
    """`n` pure-Python busy-loop processes (the 'loaded' condition); stopped on exit."""

    def __init__(self, n: int = 1) -> None:
        self.n = n
        self.procs: list[subprocess.Popen] = []

    def __enter__(self) -> BusyLoad:
        for _ in range(self.n):
            self.procs.append(subprocess.Popen([*_python(), "-c", "while True: pass"]))
        time.sleep(0.2)  # let them reach the loop
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            _stop(p, signal.SIGKILL)


# ---- a timed tracking run ------------------------------------------------------------------------

@dataclass
class CycleLog:
    """Per cycle: SIP arrival and command sent (host monotonic s), process and thread CPU time (s)."""

    sip_t: list[float] = field(default_factory=list)
    cmd_t: list[float] = field(default_factory=list)
    proc_cpu: list[float] = field(default_factory=list)
    thread_cpu: list[float] = field(default_factory=list)
    robot_t: list[float] = field(default_factory=list)  # the SIP's robot time (UCTIME), s
    result: Any = None
    connect_s: float = 0.0
    close_s: float = 0.0

    def periods_ms(self) -> list[float]:
        return [(b - a) * 1000.0 for a, b in zip(self.cmd_t, self.cmd_t[1:])]

    def sip_periods_ms(self) -> list[float]:
        return [(b - a) * 1000.0 for a, b in zip(self.sip_t, self.sip_t[1:])]

    def sip_to_command_ms(self) -> list[float]:
        return [(c - s) * 1000.0 for s, c in zip(self.sip_t, self.cmd_t)]

    def overruns(self, ts: float = TS, first: int = 0) -> int:
        """Cycles (from index `first`) whose command left more than one period after their SIP."""
        return sum(1 for v in self.sip_to_command_ms()[first:] if v > ts * 1000.0)

    def gaps(self, ts: float = TS, first: int = 0) -> int:
        """SIP periods without a cycle (lost or stale-skipped SIPs), from cycle index `first` on."""
        rt = self.robot_t
        return sum(max(0, int(round((b - a) / ts)) - 1) for a, b in zip(rt[first:], rt[first + 1:]))

    def missed(self, ts: float = TS, first: int = 0) -> int:
        """Deadlines missed from cycle `first` on: periods without a command plus overruns (+1 if aborted)."""
        r = self.result
        aborted = 1 if r is not None and r.aborted else 0
        return self.gaps(ts, first) + self.overruns(ts, first) + aborted

    def timing(self, ts: float = TS, first: int = 0) -> dict[str, Any]:
        """The loop benchmark's keys for this run (milliseconds), from cycle index `first` on."""
        dev = [abs(p - ts * 1000.0) for p in self.periods_ms()[first:]]
        lat = self.sip_to_command_ms()[first:]
        sip_dev = [abs(p - ts * 1000.0) for p in self.sip_periods_ms()[first:]]
        r = self.result
        return {
            "cycles": len(self.cmd_t),
            "period_p50_dev_ms": rnd(percentile(dev, 50)), "period_p99_dev_ms": rnd(percentile(dev, 99)),
            "period_max_dev_ms": rnd(max(dev, default=None)), "missed": self.missed(ts, first),
            "sip_to_command_p50_ms": rnd(percentile(lat, 50)),
            "sip_to_command_p99_ms": rnd(percentile(lat, 99)),
            "sip_to_command_max_ms": rnd(max(lat, default=None)),
            "sip_period_p99_dev_ms": rnd(percentile(sip_dev, 99)),
            "late": r.late if r is not None else None, "aborted": bool(r.aborted) if r is not None else None,
            "missed_at": self.missed_at(ts, first),
        }

    def missed_at(self, ts: float = TS, first: int = 0, most: int = 8) -> list[int]:
        """The cycle indices (from `first` on) after which a SIP period passed without a command or
        whose command left late: where in a run the deadlines were missed (at most `most`)."""
        at: list[int] = []
        rt, lat = self.robot_t, self.sip_to_command_ms()
        for k in range(first, len(lat)):
            if lat[k] > ts * 1000.0 or (k + 1 < len(rt) and int(round((rt[k + 1] - rt[k]) / ts)) > 1):
                at.append(k)
                if len(at) >= most:
                    break
        return at


def long_circle(duration_s: float, settle_s: float = 1.0) -> Any:
    """A circle (R 1.5 m, 0.4 m/s) lasting about `duration_s` including `settle_s` (for timed runs).
    A run too short for the 3 s ramp ramps faster at a lower speed, so that the robot can still
    follow it (its peak acceleration, 1.5 v / ramp, within 0.25 m/s^2: the run plan checks it)."""
    from controller.trajectory import TrajLimits, circle

    ramp = min(3.0, max(0.3, duration_s / 4))
    speed = min(0.4, 0.25 * ramp / 1.5)
    lap_s = 2 * math.pi * 1.5 / speed
    laps = max(0.2, duration_s - settle_s - ramp) / lap_s
    lim = TrajLimits(v_max=0.4, a_max=0.25, j_max=0.5, a_lat_max=0.3, w_max=0.8)
    return circle(1.5, speed, laps=laps, ramp_time=ramp, limits=lim, name="bench-circle",
                  label=f"circle R 1.5 m, {speed:.2g} m/s, {duration_s:g} s")


def timed_run(url: str, reference: Any, *, lockstep: bool = False, settle_s: float = 1.0,
              session: Any = None, mcap_path: str | None = None, controller: str = "smc",
              stale_s: float = 0.3, on_connected: Any = None, on_ready: Any = None, params: Any = None,
              before_connect: Any = None, extra_sinks: Any = None, after_cycle: Any = None,
              cpu_times: bool = True) -> CycleLog:
    """One tracking run on `url` recording per-cycle times; telemetry on when session/mcap_path given.

    on_connected(robot) runs right after the connection; on_ready(robot) after all set-up (the law,
    the sinks, the run's info record), just before the first cycle (fleet: a start barrier);
    before_connect() just before the handshake. params: RobotParams given to the driver and the law
    (None: chosen from the robot's subclass, as `patrolbot run` does). extra_sinks(robot_id) adds
    sinks (placed before the Zenoh sink, so they close before it). after_cycle(k) runs after cycle
    k's times are taken (its own cost falls in cycle k+1). cpu_times=False: no per-cycle CPU times
    (`proc_cpu`, `thread_cpu` stay empty): a process's CPU time sums all its threads, a system call
    that costs a fleet of robot threads in one process more than some of what it measures.
    """
    from patrolbot.driver.robot import Robot

    from ..app.plan import plan_run
    from ..app.runner import run_tracking

    log = CycleLog()
    rob = Robot(url, lockstep=lockstep, link_timeout_s=0.5, connect_timeout_s=15.0, params=params)
    if before_connect is not None:
        before_connect()
    t0 = time.perf_counter()
    rob.connect()
    log.connect_s = time.perf_counter() - t0
    send = rob.vel_rotvel

    def timed_vel(mm_s: float, deg_s: float) -> bool:
        ok = send(mm_s, deg_s)
        log.cmd_t.append(time.monotonic())
        return ok

    rob.vel_rotvel = timed_vel  # type: ignore[method-assign]

    def on_cycle(k: int, st: Any, out: Any) -> None:
        log.sip_t.append(st.t)
        log.robot_t.append(st.robot_time)
        if cpu_times:
            log.proc_cpu.append(time.process_time())
            log.thread_cpu.append(time.thread_time())
        if after_cycle is not None:
            after_cycle(k)

    sinks = None
    if session is not None or extra_sinks is not None:
        from patrolbot.telemetry.zenoh_sink import ZenohSink

        def sinks(robot_id: str) -> list[Any]:
            out = list(extra_sinks(robot_id)) if extra_sinks is not None else []
            if session is not None:
                out.append(ZenohSink(None, robot_id, "bench", session=session))
            return out

    try:
        plan = plan_run(None, reference, controller=controller, settle_s=settle_s, realtime=not lockstep,
                        log_path=mcap_path, stale_s=stale_s, robot_params=params)
        log.result = run_tracking(plan, robot=rob, sinks=sinks, on_cycle=on_cycle, on_connected=on_connected,
                                  on_ready=on_ready)
    finally:
        t1 = time.perf_counter()
        rob.close()
        log.close_s = time.perf_counter() - t1
    return log
