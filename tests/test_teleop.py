"""Keyboard teleop, used as a person uses it: the real command in a pseudo-terminal (and in tmux
for job control), keys typed, the screen read, and the emulator's ground truth saying whether
the robot moved, stopped when the keys stopped, and stopped on quit."""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
import sys
import time
import uuid

import pytest
from helpers_pty import PtyProcess
from helpers_serve import RID, Emulator, ServiceThread, wait_until

from patrolbot.app.teleop import (
    STATUS_LINES,
    KeyDecoder,
    Limits,
    TeleopCore,
    effective_limits,
    protection_line,
    status_lines,
)
from patrolbot.app.teleop import Status as TStatus
from patrolbot.protocol.commands import Cmd

# ---- the policy, without a terminal ------------------------------------------------------------


def test_steps_limits_deadman_and_latches():
    c = TeleopCore(Limits(120.0, 25.0), vel_step=50, rot_step=10, deadman_s=0.5)
    assert c.key("up", 0.0) == [("vel", 50.0, 0.0)]
    c.key("w", 0.1)
    assert c.key("w", 0.2) == [("vel", 120.0, 0.0)]  # clamped to the limit
    assert c.key("a", 0.3) == [("vel", 120.0, 10.0)] and c.key("left", 0.3)[0][2] == 20.0
    assert c.key("a", 0.3)[0][2] == 25.0 and c.key("right", 0.35)[0][2] == 15.0
    assert c.key("x", 0.4) == [("vel", 120.0, 15.0)]  # any other key keeps it alive
    assert c.tick(0.85) == [] and c.driving
    assert c.tick(0.9) == [("stop",)] and (c.v, c.w) == (0.0, 0.0) and "dead man" in c.stopped_by
    assert c.tick(2.0) == []  # once
    assert c.key("up", 3.0) == [("vel", 50.0, 0.0)]  # from zero, not the old speed
    assert c.key("focus-out", 3.1) == [("stop",)] and c.v == 0 and "focus" in c.stopped_by
    c.key("s", 4.0)
    assert c.v == -50.0  # backwards
    assert c.key(" ", 4.1) == [("stop",)] and c.v == 0
    c.key("w", 5.0)
    assert c.key("e", 5.1) == [("estop",)] and c.v == 0 and c.estopped
    assert c.key("w", 5.2) == [] and c.key("x", 5.2) == [] and c.v == 0  # latched
    assert c.key("r", 5.3) == [("enable",)] and not c.estopped and c.key("w", 5.4) == [("vel", 50.0, 0.0)]
    assert c.suspend("suspended") == [("stop",)] and c.v == 0 and not c.driving
    assert c.key("q", 6.0) == [("stop",), ("quit",)] and c.quit


def test_keys_from_terminal_bytes():
    d = KeyDecoder()
    assert d.feed(b"w\x1b[A\x1bOB\x1b[C\x1b[Dq") == ["w", "up", "down", "right", "left", "q"]
    assert d.feed(b"\x1b[") == [] and d.feed(b"I ") == ["focus-in", " "]
    assert d.feed(b"\x1b[O\x03") == ["focus-out", "ctrl-c"]
    assert d.feed(b"\x1b") == [] and d.flush() == ["esc"]
    assert d.feed(b"\x1b[1;5A") == ["up"]  # modifiers: still an arrow


def test_limits_only_tighten_and_the_status_line_shows_units():
    assert effective_limits(1500, 300, 400, None) == Limits(400, 300)
    assert effective_limits(1500, 300, 5000, 1000) == Limits(1500, 300)
    c = TeleopCore(Limits(400, 45))
    c.key("w", 0.0)
    note = "cmd/vel refused (rejected): motors disabled; send cmd/enable {\"enable\": true} to the service"
    st = TStatus(v_mm_s=48.0, w_deg_s=0.0, battery_v=12.9, link="serve: connected", sip_rate_hz=10.0,
                 motors=False, estop_pressed=True, note=note)
    lines = status_lines(c, st, 80)
    # everything fits an 80-column terminal: nothing cut but the message, which takes two lines
    assert len(lines) == STATUS_LINES and all(len(line) <= 79 for line in lines), lines
    assert "v   +50 mm/s" in lines[0] and "measured  v   +48 mm/s" in lines[0] and "°/s" in lines[0]
    assert lines[1] == "motors OFF  e-stop button PRESSED  batt 12.9 V  link serve: connected 10.0 Hz"
    assert lines[2] == "state     driving; hold a key (dead man 0.5 s)"
    assert lines[3] == "protect   -"  # the protective layer's status not known yet
    assert (lines[4] + lines[5]).replace("message   ", "", 1) == note
    c.tick(1.0)  # released: the dead man says so
    assert status_lines(c, st, 80)[2] == "state     dead man: no key for 0.5 s, stopped"
    assert all(len(line) <= 39 for line in status_lines(c, TStatus(), 40))


def test_the_protection_line_fits_and_says_why():
    st = TStatus(protection={"enabled": True, "limit": "stop", "cause": "obstacle 0.24 m ahead (sonar 3, 4)",
                             "wanted_m_s": 0.3, "allowed_m_s": 0.0, "latched": False, "clearance_m": 0.25})
    line = protection_line(st, 80)
    assert line == "protect   STOP 0.00 of 0.30 m/s: obstacle 0.24 m ahead (sonar 3, 4)"
    assert len(protection_line(st, 40)) <= 39
    assert protection_line(TStatus(), 80) == "protect   -"


# ---- the real command in a pty on the emulator --------------------------------------------------


def _speed(emu: Emulator) -> float:
    v, _ = emu.speed()
    return abs(v)


def _hold(term: PtyProcess, key: str, seconds: float, every: float = 0.12) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        term.send(key)
        time.sleep(every)


@pytest.fixture
def emulator():
    emu = Emulator()
    yield emu
    emu.stop()


@pytest.mark.slow
def test_drive_release_and_quit_on_the_emulator(emulator):
    term = PtyProcess(["teleop", emulator.url, "--vel-step", "100", "--max-vel", "400"])
    try:
        term.wait_for(r"waiting for a key")
        assert "limits 400 mm/s" in term.text()
        x0 = emulator.truth()[0]
        term.send("www")  # three steps: 300 mm/s
        _hold(term, "k", 2.0)  # any key keeps it going
        assert term.wait_for(r"command   v\s+\+300 mm/s")
        assert 0.25 < _speed(emulator) < 0.35, emulator.speed()
        assert emulator.truth()[0] - x0 > 0.3
        term.wait_for(r"measured  v\s+\+\d+ mm/s")
        term.wait_for(r"motors on  e-stop button released  batt \d+\.\d V  link connected")
        # the protective layer's line: no echo, nothing limits
        term.wait_for(r"protect   on   ahead -   behind -")
        # release: the dead man stops it (0.5 s) and the status line says so
        t_release = time.monotonic()
        assert wait_until(lambda: _speed(emulator) < 0.005, 3.0), emulator.speed()
        assert time.monotonic() - t_release < 2.0
        term.wait_for(r"dead man: no key for 0.5 s, stopped")
        # again, then quit while driving: stopped, motors off, link closed, terminal restored
        term.send("w")
        _hold(term, "k", 1.0)
        assert _speed(emulator) > 0.05
        since = time.monotonic()
        term.send("q")
        assert term.wait(10) == 0
        assert wait_until(lambda: _speed(emulator) < 0.005, 3.0)
        link = emulator.link
        assert link.commands(Cmd.ENABLE, since=since)[-1].value == 0
        assert link.commands(Cmd.CLOSE, since=since)
        assert term.modes_now() == term.modes_before
        out = term.output()
        # focus reports off and the cursor back, after the last time they were turned on
        assert out.rfind(b"\x1b[?1004l\x1b[?25h") > out.rfind(b"\x1b[?1004h")
        term.wait_for(r"teleop: emu0001 stopped")
    finally:
        term.close()


@pytest.mark.slow
def test_focus_loss_and_ctrl_c_stop_it(emulator):
    term = PtyProcess(["teleop", emulator.url, "--vel-step", "150"])
    try:
        term.wait_for(r"waiting for a key")
        term.send("ww")
        _hold(term, "k", 1.5)
        assert _speed(emulator) > 0.2
        term.send(b"\x1b[O")  # the terminal reports: focus lost
        _hold(term, "k", 1.5)  # keys keep coming, yet it stays stopped
        assert _speed(emulator) < 0.005
        term.wait_for(r"terminal lost focus: stopped")
        term.send("w")
        _hold(term, "k", 1.0)
        assert _speed(emulator) > 0.05
        term.send(b"\x03")  # Ctrl-C: the kernel sends SIGINT to the foreground process
        assert term.wait(10) == 130
        assert wait_until(lambda: _speed(emulator) < 0.005, 3.0)
        assert term.modes_now() == term.modes_before
    finally:
        term.close()


@pytest.mark.slow
def test_through_serve_on_zenoh(emulator):
    svc = ServiceThread(emulator.url, cmd_timeout_s=0.5, max_vel_mm_s=300.0)
    term = PtyProcess(["teleop", "--zenoh", RID, "--zenoh-connect", svc.ep, "--vel-step", "100"])
    try:
        term.wait_for(r"limits 300 mm/s")  # the service's limit, from its state/info
        term.send("wwww")  # the fourth step is clamped to 300
        _hold(term, "k", 2.0)
        assert 0.25 < _speed(emulator) < 0.32, emulator.speed()
        term.wait_for(r"link serve: connected")
        term.wait_for(r"measured  v\s+\+\d+ mm/s")
        term.wait_for(r"protect   on   ahead -")  # serve's protective layer, from its state/link
        assert wait_until(lambda: _speed(emulator) < 0.005, 3.0)  # released: stopped
        term.send("w")
        _hold(term, "k", 1.0)
        assert _speed(emulator) > 0.05
        term.send("q")
        assert term.wait(10) == 0
        assert wait_until(lambda: _speed(emulator) < 0.005, 2.0)
        assert term.modes_now() == term.modes_before
        assert svc.service.counters.accepted > 10 and svc.service.counters.rejected == 0
    finally:
        term.close()
        svc.stop()


@pytest.mark.slow
def test_no_serve_and_no_terminal_are_one_line_errors():
    from helpers_zenoh import endpoint, free_port

    term = PtyProcess(["teleop", "--zenoh", "nobody", "--zenoh-connect", endpoint(free_port()),
                       "--zenoh-mode", "peer", "--timeout", "1"])
    try:
        assert term.wait(20) == 69
        text = term.text().strip()
        assert "no patrolbot serve answers for robot 'nobody'" in text and "Traceback" not in text
    finally:
        term.close()
    p = subprocess.run([sys.executable, "-m", "patrolbot", "teleop", "sim://"], stdin=subprocess.DEVNULL,
                       capture_output=True, text=True, timeout=30)
    assert p.returncode == 2 and p.stderr.strip().splitlines() == [
        "patrolbot teleop: error: teleop reads keys from a terminal, and stdin is not one"]


# ---- job control, in tmux: Ctrl-Z stops the robot and gives the terminal back; fg goes on ----------


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("tmux") is None, reason="tmux not installed")
def test_ctrl_z_in_a_shell_stops_the_robot_and_restores_the_terminal(emulator, tmp_path):
    sock = f"pbt-{uuid.uuid4().hex[:8]}"

    def tmux(*args: str) -> str:
        return subprocess.run(["tmux", "-L", sock, *args], capture_output=True, text=True, timeout=10).stdout

    def screen() -> str:
        return tmux("capture-pane", "-p", "-t", "t")

    def wait_screen(text: str, timeout: float = 15.0) -> None:
        assert wait_until(lambda: text in screen(), timeout), screen()

    env_path = os.path.dirname(sys.executable)
    tmux("new-session", "-d", "-s", "t", "-x", "80", "-y", "24", "env",
         f"PATH={env_path}:{os.environ['PATH']}", "bash", "--norc", "--noprofile")
    try:
        tmux("send-keys", "-t", "t", f"cd {tmp_path} && PS1='$ ' && {sys.executable} -m patrolbot teleop "
             f"{emulator.url} --vel-step 150", "Enter")
        wait_screen("waiting for a key")
        tmux("send-keys", "-t", "t", "w", "w")
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            tmux("send-keys", "-t", "t", "k")
            time.sleep(0.12)
        assert _speed(emulator) > 0.2
        # at 80 columns the whole status shows, each line whole: v and ω, motors, e-stop, dead man
        shown = screen().splitlines()
        cmd_line = r"command   v\s+\+\d+ mm/s  ω\s+\+0 °/s    measured  v\s+\+\d+ mm/s  ω\s+[+-]\d+ °/s"
        assert any(re.fullmatch(cmd_line, line.rstrip()) for line in shown), shown
        assert any(re.fullmatch(r"motors on  e-stop button released  batt \d+\.\d V  link connected "
                                r"\d+\.\d Hz", line.rstrip()) for line in shown), shown
        assert any(line.startswith("state     ") for line in shown), shown
        assert any(line.startswith("message   ") for line in shown), shown
        assert any(line.startswith("units: v mm/s, ω °/s") for line in shown), shown
        tmux("send-keys", "-t", "t", "C-z")
        wait_screen("Stopped")
        assert wait_until(lambda: _speed(emulator) < 0.005, 2.0)
        tmux("send-keys", "-t", "t",
             "stty -a | tr ' ' '\\n' | grep -x -e icanon -e echo | sort | tr '\\n' ,; echo", "Enter")
        wait_screen("echo,icanon,")  # the shell got its terminal back as it was
        time.sleep(1.0)
        assert _speed(emulator) < 0.005  # still at rest while suspended
        tmux("send-keys", "-t", "t", "fg", "Enter")
        wait_screen("suspended (Ctrl-Z): stopped")
        tmux("send-keys", "-t", "t", "w")
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            tmux("send-keys", "-t", "t", "k")
            time.sleep(0.12)
        assert _speed(emulator) > 0.05
        tmux("send-keys", "-t", "t", "q")
        wait_screen("teleop: emu0001 stopped")
        tmux("send-keys", "-t", "t", "echo EXIT:$?", "Enter")  # the job's status after fg
        wait_screen("EXIT:0")
        assert wait_until(lambda: _speed(emulator) < 0.005, 2.0)
        assert math.isfinite(emulator.truth()[0])
    finally:
        tmux("kill-server")
