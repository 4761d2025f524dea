"""Many processes, one machine, the default Zenoh profile as a user starts it (no endpoints given).

An emulator with 3 robots (publishing ground truth), a `serve` per robot, a replay, a live
dashboard and a subscriber, started in three orders; then the process holding the hub
(tcp/127.0.0.1:7447, read from /proc) is killed and a new one of its kind started: every robot
is seen by the dashboard, every `cmd` is answered, and no stream whose publisher lives stops for
longer than a reconnect. Also: a second driver for a robot id is refused.

These are the only tests that use the fixed port 7447 (the default profile's hub); they leave
no process behind.
"""

from __future__ import annotations

import json
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from helpers_cli import ENV, cli, listening, one_line
from helpers_emu import wait_until

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not Path("/proc/self/net/tcp").exists(), reason="needs Linux /proc"),
              pytest.mark.skipif(bool(os.environ.get("ZENOH_CONFIG")),
                                 reason="$ZENOH_CONFIG replaces the default profile these tests are about")]

HUB = ("127.0.0.1", 7447)
ROBOTS = ("emu0001", "emu0002", "emu0003")
RECONNECT_S = 1.5  # the hub is taken over within 0.5 s; a session retries it at least every 1 s
PROBE = str(Path(__file__).with_name("zenoh_probe.py"))


def _hub_free() -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(HUB)
        except OSError:
            return False
        return True


def _three_free_ports() -> int:
    """A base port P with P, P+1, P+2 free now (the emulator's robots 1..3)."""
    for _ in range(200):
        base = random.randrange(20000, 60000)
        socks = []
        try:
            for p in range(base, base + 3):
                s = socket.socket()
                socks.append(s)
                s.bind(("127.0.0.1", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no three consecutive free ports")


class Proc:
    """A process of the fleet and the lines it printed (read by a thread: never a full pipe)."""

    def __init__(self, name: str, argv: list[str]) -> None:
        self.name, self.argv = name, argv
        self.lines: list[str] = []
        self.popen = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True, env=ENV)
        self.err: list[str] = []
        threading.Thread(target=self._read, args=(self.popen.stdout, self.lines), daemon=True).start()
        threading.Thread(target=self._read, args=(self.popen.stderr, self.err), daemon=True).start()

    @staticmethod
    def _read(stream, into: list[str]) -> None:
        for line in stream:
            into.append(line.rstrip("\n"))

    def wait_line(self, pred, timeout: float = 30.0) -> str:
        found: list[str] = []

        def seen() -> bool:
            found[:] = [ln for ln in list(self.lines) if pred(ln)]
            return bool(found) or self.popen.poll() is not None

        wait_until(seen, timeout, step=0.05)
        assert found, f"{self.name}: no such line within {timeout} s; stderr: {self.err[-5:]}"
        return found[0]


class Fleet:
    """The processes of one scenario, by name; `stop()` ends every one of them."""

    def __init__(self, port: int, mcap: str) -> None:
        self.port, self.mcap = port, mcap
        self.procs: dict[str, Proc] = {}

    def argv(self, name: str) -> list[str]:
        pb = [sys.executable, "-m", "patrolbot"]
        if name == "sim":
            return [*pb, "sim", "--robots", "3", "--port", str(self.port), "--json",
                    "--zenoh-config", "default"]  # the emulator publishes truth with a Zenoh flag only
        if name.startswith("serve"):
            return [*pb, "serve", f"tcp://127.0.0.1:{self.port + int(name[5:]) - 1}", "--reconnect-max", "1"]
        if name == "replay":
            return [*pb, "replay", self.mcap, "--loop"]
        if name == "dashboard":
            return [*pb, "dashboard", "--plain", "--rate", "2"]
        if name == "probe":
            return [sys.executable, PROBE, "patrolbot/*/state/pose", "patrolbot/*/sim/truth",
                    "replay/*/state/pose"]
        raise ValueError(name)

    def start(self, name: str) -> None:
        self.procs[name] = Proc(name, self.argv(name))

    def ready(self) -> None:
        """Every process up: the emulator's robots, each service's ready line, the probe's streams."""
        if "sim" in self.procs:
            self.procs["sim"].wait_line(lambda ln: '"robot": "emu0003"' in ln)
        for i in (1, 2, 3):
            self.procs[f"serve{i}"].wait_line(lambda ln: ln.startswith("patrolbot serve: ready:"), 60)
        assert wait_until(lambda: not self.missing(), 30, step=0.25), self.missing()

    def probe(self) -> dict:
        """The probe's latest figures, by key."""
        lines = self.procs["probe"].lines
        out = json.loads(lines[-1]) if lines else {}
        out.pop("resets", None)
        return out

    def reset_probe(self) -> None:
        """Longest gaps counted from now on."""
        probe = self.procs["probe"]
        n = json.loads(probe.lines[-1])["resets"] + 1
        probe.popen.stdin.write("reset\n")
        probe.popen.stdin.flush()
        assert wait_until(lambda: json.loads(probe.lines[-1])["resets"] == n, 5), "the probe did not reset"

    def missing(self) -> list[str]:
        """The streams the probe has not received in the last second."""
        now = self.probe()
        keys = ([f"patrolbot/{r}/state/pose" for r in ROBOTS] + [f"patrolbot/{r}/sim/truth" for r in ROBOTS]
                + ["replay/emu0001/state/pose"])
        return [k for k in keys if k not in now or now[k]["age"] > 1.0]

    def hub_holder(self) -> str | None:
        for name, p in self.procs.items():
            if p.popen.poll() is None and HUB in listening(p.popen.pid):
                return name
        return None

    def kill(self, name: str) -> None:
        p = self.procs.pop(name)
        p.popen.kill()
        p.popen.wait(10)

    def stop(self) -> None:
        for p in self.procs.values():
            if p.popen.poll() is None:
                p.popen.send_signal(signal.SIGINT)
        for p in self.procs.values():
            try:
                p.popen.wait(10)
            except subprocess.TimeoutExpired:
                p.popen.kill()
                p.popen.wait(5)
        self.procs.clear()


def check_everyone(fleet: Fleet) -> None:
    """A new dashboard sees the 3 robots, a `cmd` per robot is answered, the live dashboard too."""
    cmds = [subprocess.Popen([sys.executable, "-m", "patrolbot", "cmd", r, "stop"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, env=ENV) for r in ROBOTS]
    dash = cli("dashboard", "--once", "--wait", "2")
    assert dash.returncode == 0, dash.stderr
    assert "robots: 3" in dash.stdout and all(f"== {r} " in dash.stdout for r in ROBOTS), dash.stdout
    for r, p in zip(ROBOTS, cmds):
        out, err = p.communicate(timeout=60)
        for _ in range(5):  # the service answered, but its robot link was down (a SIP gap on a
            if "not connected to the robot" not in out:  # loaded machine): it answers again once up
                break
            time.sleep(1.0)
            p = subprocess.run([sys.executable, "-m", "patrolbot", "cmd", r, "stop"], capture_output=True,
                               text=True, env=ENV, timeout=60)
            out, err = p.stdout, p.stderr
        assert p.returncode == 0 and "cmd/stop: ok" in out, (r, p.returncode, out, err)
    live = fleet.procs["dashboard"]
    assert wait_until(lambda: any("robots: 3" in ln for ln in live.lines[-150:]), 10), live.lines[-5:]
    assert not fleet.missing(), fleet.missing()


ORDERS = {
    "emulator first": ["sim", "serve1", "serve2", "serve3", "replay", "dashboard", "probe"],
    "viewers first": ["dashboard", "probe", "replay", "serve1", "serve2", "serve3", "sim"],
    "mixed": ["replay", "serve3", "sim", "probe", "serve1", "dashboard", "serve2"],
}
SOURCES = {"sim": [f"patrolbot/{r}/sim/truth" for r in ROBOTS],  # and every pose: the services lose
           "replay": ["replay/emu0001/state/pose"],            # their robots while it is gone
           **{f"serve{i}": [f"patrolbot/{r}/state/pose"] for i, r in enumerate(ROBOTS, 1)}}


@pytest.fixture(scope="module")
def replay_log(tmp_path_factory) -> str:
    path = str(tmp_path_factory.mktemp("matrix") / "run.mcap")
    p = cli("run", "sim://", "--trajectory", "circle", "--yes", "--no-zenoh", "--log", path)
    assert p.returncode == 0, p.stderr
    return path


@pytest.fixture
def fleet(replay_log):
    if not _hub_free():
        pytest.skip("tcp/127.0.0.1:7447 is held by a process outside this test")
    f = Fleet(_three_free_ports(), replay_log)
    try:
        yield f
    finally:
        f.stop()
        assert wait_until(_hub_free, 10), "a process of the test still holds 7447"


def _replace_holder(fleet: Fleet) -> str:
    """Kill -9 the process holding the hub; another takes it over; a new one of its kind starts."""
    holder = fleet.hub_holder()
    assert holder is not None, "none of the processes holds the hub"
    fleet.kill(holder)
    assert wait_until(lambda: fleet.hub_holder() is not None, 5, step=0.1), "nobody took the hub over"
    fleet.start(holder)
    return holder


def _assert_no_long_gap(fleet: Fleet, killed: str) -> None:
    """Since the probe's reset, no stream whose publisher stayed up (and does not hang on the
    killed one) paused longer than a reconnect."""
    if killed == "probe":
        return  # the new probe only saw what came after
    lost = set(SOURCES.get(killed, []))
    if killed == "sim":
        lost |= {f"patrolbot/{r}/state/pose" for r in ROBOTS}
    gaps = {k: v["gap"] for k, v in fleet.probe().items() if k not in lost}
    assert gaps and max(gaps.values()) <= RECONNECT_S, gaps


@pytest.mark.parametrize("order", list(ORDERS))
def test_every_process_sees_every_other_in_any_order_and_when_the_hub_holder_goes(fleet, order):
    first, *rest = ORDERS[order]
    fleet.start(first)  # the first one up holds the hub; the others then start as they come
    assert wait_until(lambda: fleet.hub_holder() == first, 30, step=0.1), fleet.hub_holder()
    for name in rest:
        fleet.start(name)
    fleet.ready()
    check_everyone(fleet)
    killed: list[str] = []
    for _ in range(2 if order == "mixed" else 1):  # mixed: and the one that took over goes too
        fleet.reset_probe()
        killed.append(_replace_holder(fleet))
        fleet.ready()
        check_everyone(fleet)
        _assert_no_long_gap(fleet, killed[-1])
    assert killed[0] == first


def test_a_second_driver_for_a_robot_id_is_refused_naming_the_first(tmp_path):
    if not _hub_free():
        pytest.skip("tcp/127.0.0.1:7447 is held by a process outside this test")
    first = Proc("serve", [sys.executable, "-m", "patrolbot", "serve", "sim://"])
    other = None
    try:
        line = first.wait_line(lambda ln: "ready:" in ln, 60)
        assert "holds the hub tcp/127.0.0.1:7447" in line, line  # the ready lines say what is true
        zid = line.split("zenoh peer ", 1)[1][:8]
        want = ("emu0001 is already driven on this Zenoh network by `patrolbot serve`", f"zenoh id {zid}",
                "robot sim://", "--robot-id")
        one_line(cli("serve", "sim://", timeout=60), 69, *want)
        one_line(cli("run", "sim://", "--trajectory", "circle", "--yes", timeout=60), 69, *want)
        other = Proc("serve", [sys.executable, "-m", "patrolbot", "serve", "sim://", "--robot-id", "emu0009"])
        line = other.wait_line(lambda ln: "ready:" in ln, 60)
        assert "ready: emu0009" in line and "holds the hub" not in line, line
        assert "joined the hub tcp/127.0.0.1:7447, held by another process" in line, line
    finally:
        for p in (first, other):
            if p is not None and p.popen.poll() is None:
                p.popen.send_signal(signal.SIGINT)
                try:
                    p.popen.wait(15)
                except subprocess.TimeoutExpired:
                    p.popen.kill()
    assert first.popen.returncode == 0, first.err
    assert wait_until(_hub_free, 10)

