"""`patrolbot sim --processes N`: a fleet's robots split over several emulator processes, each
robot the same as in one process (id, serial, model, seed, port), over real TCP with the
independent minimal client; the parent stops them all and reports one that dies."""

from __future__ import annotations

import os
import signal
import time

import pytest
from helpers_cli import cli, one_line, ready_lines, spawn
from minimal_client import MinimalClient

from patrolbot.cli.sim import _slices, process_count
from patrolbot.errors import UsageError
from patrolbot.params import load_robot_params
from sim_server.server import EmulatorServer


def _children(pid: int) -> list[int]:
    with open(f"/proc/{pid}/task/{pid}/children", encoding="ascii") as f:
        return [int(k) for k in f.read().split()]


def _emulators(pid: int) -> list[int]:
    """The emulator processes under `pid` (multiprocessing's resource tracker left out)."""
    out = []
    for k in _children(pid):
        try:
            with open(f"/proc/{k}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ").decode()
        except OSError:
            continue
        if "resource_tracker" not in cmd:
            out.append(k)
    return out


def _gone(pids: list[int], within_s: float = 10.0) -> bool:
    """Every one of these processes has ended (not merely a zombie waiting for its parent)."""
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        alive = []
        for k in pids:
            try:
                with open(f"/proc/{k}/stat", encoding="ascii") as f:
                    if f.read().rsplit(")", 1)[1].split()[0] != "Z":
                        alive.append(k)
            except OSError:
                pass
        if not alive:
            return True
        time.sleep(0.1)
    return False


def _identity(ep: dict) -> tuple[str, str]:
    with MinimalClient.endpoint(ep) as c:
        ident = c.connect(enable=False)
        cfg = c.config()
        c.disconnect()
    return ident.subclass, cfg.serial


def test_slices_are_consecutive_and_even():
    assert _slices(5, 2) == [(1, 3), (4, 2)]
    assert _slices(64, 3) == [(1, 22), (23, 21), (44, 21)]
    assert sum(n for _, n in _slices(128, 7)) == 128


def test_auto_is_one_process_for_a_small_fleet_and_one_per_core_at_most():
    assert process_count(None, 3) == 1
    assert process_count("auto", 24) == 1
    cores = os.cpu_count() or 1
    assert process_count("auto", 64) == min(cores, 3)
    assert process_count(None, 64, single_port=True) == 1  # a live view / ROS 2 graph: one process
    assert process_count("2", 3) == 2


@pytest.mark.parametrize("spec, robots, needle", [("0", 3, "1..3"), ("4", 3, "1..3"), ("two", 3, "auto")])
def test_bad_process_counts_are_usage_errors(spec, robots, needle):
    with pytest.raises(UsageError, match=needle):
        process_count(spec, robots)
    with pytest.raises(UsageError, match="--foxglove"):
        process_count("2", 3, single_port=True)


def test_bad_process_count_on_the_command_line_is_one_line():
    one_line(cli("sim", "--port", "0", "--robots", "3", "--processes", "4"), 2, "--processes 4", "1..3")


def test_a_slice_of_a_fleet_has_those_robots_ids_serials_and_seeds():
    params = load_robot_params("patrolbot")
    with EmulatorServer(params, port=0, robots=2, first_robot=3, fleet_size=4, seed=10) as srv:
        ids = [ep["robot"] for ep in srv.endpoints]
        serials = [srv.robot(i).params.identity.serial for i in range(2)]
        seeds = [srv.robot(i).firmware.plant._seed for i in range(2)]
    assert ids == ["emu0003", "emu0004"] and serials == ["EMU0003", "EMU0004"]
    assert seeds == [12, 13]  # robot i uses SEED + i - 1, as in one process
    with pytest.raises(UsageError):
        EmulatorServer(params, port=0, robots=3, first_robot=3, fleet_size=4)


def test_a_fleet_in_two_processes_is_the_fleet_of_one():
    proc = spawn("sim", "--port", "0", "--json", "--processes", "2",
                 "--model", "p3dx-sh,p3at-sh,patrolbot-sh")
    try:
        eps = ready_lines(proc, 3)
        assert [e["robot"] for e in eps] == ["emu0001", "emu0002", "emu0003"]
        assert len(_emulators(proc.pid)) == 2
        # each robot answers on its own port with the model and serial it has in one process
        assert [_identity(e) for e in eps] == [("p3dx-sh", "EMU0001"), ("p3at-sh", "EMU0002"),
                                               ("patrolbot-sh", "EMU0003")]
        kids = _emulators(proc.pid)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert proc.returncode == 0
    assert _gone(kids)  # Ctrl-C on the emulator stops every process of it


def test_a_given_base_port_numbers_the_robots_across_processes():
    import socket

    # a block of four free ports: bind them all, then release them
    for _ in range(20):
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            base = s.getsockname()[1]
        if base + 4 > 65535:
            continue
        socks = []
        try:
            for p in range(base, base + 4):
                t = socket.socket()
                t.bind(("127.0.0.1", p))
                socks.append(t)
        except OSError:
            continue
        finally:
            for t in socks:
                t.close()
        break
    proc = spawn("sim", "--port", str(base), "--json", "--robots", "4", "--processes", "2")
    try:
        eps = ready_lines(proc, 4)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=30)
    assert [e["tcp"] for e in eps] == [f"127.0.0.1:{base + i}" for i in range(4)]
    assert proc.returncode == 0


def test_an_emulator_process_that_dies_ends_the_emulator_with_one_line():
    proc = spawn("sim", "--port", "0", "--json", "--robots", "2", "--processes", "2")
    try:
        ready_lines(proc, 2)
        victim, other = _emulators(proc.pid)
        os.kill(victim, signal.SIGKILL)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1
    lines = [ln for ln in err.strip().splitlines() if ln]
    assert len(lines) == 1 and "emulator process of robots from" in lines[0] and "Traceback" not in err, err
    assert _gone([other])  # the other process is stopped too


def test_a_model_list_that_does_not_match_the_fleet_is_the_usage_error_of_one_process():
    r = cli("sim", "--port", "0", "--robots", "4", "--processes", "2", "--model", "p3dx-sh,patrolbot-sh")
    one_line(r, 2, "--model: 2 models for 4 robots")


def test_a_bad_map_is_refused_before_any_process_starts(tmp_path):
    bad = tmp_path / "bad.map"
    bad.write_text("2D-Map\nLINES\n1 2 3\nDATA\n")
    r = cli("sim", "--port", "0", "--robots", "4", "--processes", "2", "--map", str(bad))
    one_line(r, 78, "bad.map")
