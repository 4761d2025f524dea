"""`patrolbot dashboard`: real Zenoh sessions on 127.0.0.1, publishers made of TelemetryBus + ZenohSink."""

from __future__ import annotations

import io
import math
import os
import pty
import re
import select
import signal
import subprocess
import sys
import threading
import time

import pytest

from patrolbot.app.dashboard import LEAVE_ALT, DashboardModel, ZenohFeed, run_dashboard
from patrolbot.telemetry import records as rec
from patrolbot.telemetry.bus import TelemetryBus
from patrolbot.telemetry.mcap_log import McapLogger
from patrolbot.telemetry.replay import replay_log
from patrolbot.telemetry.zenoh_sink import ZenohSink, open_session
from tests.helpers_zenoh import endpoint, free_port, loopback_conf, wait_until

FRAME_RE = re.compile(r"^patrolbot dashboard  frame (\d+)  t=\+([0-9.]+)s", re.M)


def publish_cycle(bus: TelemetryBus, k: int, t_ns: int | None = None) -> None:
    """One control cycle's worth of synthetic records; values depend on k so updates are visible."""
    t_ns = time.time_ns() if t_ns is None else t_ns
    x, y, th = 1.0 + 0.01 * k, -0.5, math.radians(30.0)
    bus.publish("state/odom", rec.odometry(t_ns, x, y, th, 0.25, 0.1), t_ns)
    bus.publish("state/battery", rec.battery(t_ns, 12.6, 87.0), t_ns)
    bus.publish("state/link", rec.link(t_ns, "connected", {"sip_rate_hz": 10.0, "last_sip_age_s": 0.03,
                                                           "checksum_errors": 2, "reconnects": 1}), t_ns)
    bus.publish("control/reference", rec.reference(t_ns, 0.1 * k, x, y, th, 0.3, 0.12), t_ns)
    bus.publish("control/error", rec.tracking_error(t_ns, 0.0123, -0.0456, math.radians(2.5)), t_ns)
    bus.publish("control/surfaces", rec.surfaces(t_ns, 0.01, -0.02), t_ns)
    bus.publish("control/command", rec.command(t_ns, 0.28, 0.11, 0.25, 0.31), t_ns)
    bus.publish("control/timing", rec.timing(t_ns, 0.1002, late=3, missed=1, sip_to_command_s=0.0021), t_ns)


class Publisher:
    """A robot publishing synthetic cycles at `hz` through a real ZenohSink (with its liveliness token)."""

    def __init__(self, robot: str, conf, hz: float = 10.0, root: str = "patrolbot") -> None:
        self.sink = ZenohSink(conf, robot, "driver", required=True, root=root)
        self.bus = TelemetryBus(robot, [self.sink])
        # published once, before any dashboard: a late joiner gets it from the info queryable
        ident = {"name": "PB-Test", "robot_class": "Pioneer", "subclass": "patrolbot-sh"}
        self.bus.publish("state/info", rec.info(time.time_ns(), robot, ident, {}))
        self.hz = hz
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        k = 0
        while not self._stop.wait(1.0 / self.hz):
            publish_cycle(self.bus, k)
            k += 1

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.bus.close()


@pytest.fixture
def hub():
    """A listening peer on a free loopback port: what `patrolbot run` is to a dashboard."""
    port = free_port()
    yield port, loopback_conf(listen=[endpoint(port)])


def client_conf(port: int):
    return loopback_conf(connect=[endpoint(port)], mode="client")


def frames_of(text: str) -> list[tuple[int, float, str]]:
    """(frame number, elapsed s, frame text) for each plain frame."""
    ms = list(FRAME_RE.finditer(text))
    ends = [m.start() for m in ms[1:]] + [len(text)]
    return [(int(m.group(1)), float(m.group(2)), text[m.start():end])
            for m, end in zip(ms, ends, strict=True)]


# ---- the model alone ------------------------------------------------------------------------

def test_model_render_fields():
    now = [100.0]
    m = DashboardModel(clock=lambda: now[0])
    bus_records = []

    class Cap:
        def write(self, r):
            bus_records.append(r)

        def close(self):
            pass

    bus = TelemetryBus("emu0001", [Cap()])
    publish_cycle(bus, 0)
    for r in bus_records:
        m.on_sample(r.topic, r.data)
    m.on_liveliness("patrolbot/emu0001/alive/driver", True)
    text = "\n".join(m.render())
    assert "== emu0001" in text and "[alive: driver]" in text
    assert "x +1.000 m" in text and "y -0.500 m" in text and "θ +30.0°" in text
    assert "xe +0.012 m" in text and "ye -0.046 m" in text and "θe +2.5°" in text
    # v in mm/s and ω in °/s, as teleop and the command line; the convention on the screen
    assert "v   mm/s  desired +300   commanded +280   measured +250" in text
    assert "units: x, y m; θ °; v mm/s, ω °/s (+ω turns left), as on the command line" in text
    # an 80-column terminal shows every line whole (the sparklines are drawn to the width)
    assert all(len(line) <= 80 for line in text.splitlines() if "|max|" not in line), text
    assert "12.60 V" in text and "charge 87 %" in text
    assert "SIP 10.0 Hz" in text and "checksum errors 2" in text and "reconnects 1" in text
    assert "period 100.2 ms" in text and "late 3" in text and "missed 1" in text
    now[0] += 5.0
    assert "no data for 5.0 s" in "\n".join(m.render())


def test_the_protection_line_says_why_the_speed_is_limited_in_80_columns():
    from patrolbot.telemetry import records as r

    m = DashboardModel(clock=lambda: 100.0)

    def show(prot: dict | None, **cmd: object) -> str:
        m.on_sample("patrolbot/emu0001/state/link", r.make_record(
            "emu0001", "state/link", r.link(1, "connected", {"sips": 3}, prot), 1).data)
        if cmd:
            m.on_sample("patrolbot/emu0001/control/command", r.make_record(
                "emu0001", "control/command", r.command(1, 0.4, 0, 0.4, 0.4, **cmd), 1).data)
        lines = [ln for ln in m.render() if ln.startswith("  protect")]
        assert len(lines) == 1 and len(lines[0]) <= 80, lines
        return lines[0]

    base = {"enabled": True, "latched": False, "clearance_m": 0.25, "wanted_m_s": 0.4}
    line = show({**base, "limit": "none", "cause": "", "allowed_m_s": 0.4, "ahead_m": 1.84,
                 "ahead_sonar": [3, 4]})
    assert "ahead 1.84 m (sonar 3, 4)" in line and "behind -" in line
    line = show({**base, "limit": "slow", "cause": "obstacle 0.62 m ahead (sonar 3, 4)", "allowed_m_s": 0.21,
                 "ahead_m": 0.62, "ahead_sonar": [3, 4]})
    assert "SLOW 0.21 of 0.40 m/s: obstacle 0.62 m ahead (sonar 3, 4)" in line
    line = show({**base, "limit": "bumper", "latched": True, "allowed_m_s": 0.0,
                 "cause": "front bumper 2, 3 and rear bumper 1 pressed: motors disabled (enable them to go "
                          "on)"})
    assert line.startswith("  protect   BUMPER front bumper 2, 3") and line.endswith("…")
    assert "OFF (--protect off)" in show({**base, "enabled": False, "limit": "off", "cause": "protection off",
                                          "allowed_m_s": 0.0})
    # a log without the layer's state/link field: control/command's limit
    m2 = DashboardModel(clock=lambda: 100.0)
    m2.on_sample("patrolbot/emu0001/control/command", r.make_record("emu0001", "control/command", r.command(
        1, 0.4, 0, 0.4, 0.4, limit="stop", limit_cause="obstacle 0.24 m ahead (sonar 3, 4)", v_sent=0.0),
        1).data)
    assert "STOP 0.00 of 0.40 m/s: obstacle 0.24 m ahead" in "\n".join(m2.render())


def test_model_liveliness_filter_prefix_and_garbage():
    now = [0.0]
    m = DashboardModel(prefix="replay", robot="b", clock=lambda: now[0])
    m.on_liveliness("replay/a/alive/driver", True)  # filtered out
    m.on_liveliness("patrolbot/b/alive/driver", True)  # other prefix
    assert m.listed() == []
    m.on_liveliness("replay/b/alive/driver", True)
    m.on_liveliness("replay/b/alive/loop", True)
    assert m.listed() == ["b"]
    m.on_liveliness("replay/b/alive/driver", False)
    assert m.listed() == ["b"]  # still one token
    m.on_liveliness("replay/b/alive/loop", False)
    assert m.listed() == []
    m.on_sample("replay/b/state/odom", b"not json")
    m.on_sample("replay/b/state/odom", b"[1, 2]")
    assert m.bad_samples == 2
    # data without any token ever: listed while fresh
    m2 = DashboardModel(clock=lambda: now[0])
    m2.on_sample("patrolbot/x/state/battery", rec.encode(rec.battery(0, 12.0)))
    assert m2.listed() == ["x"]
    now[0] += 10.0
    assert m2.listed() == []


def test_ansi_mode_restores_terminal_and_plain_has_no_escapes():
    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    m = DashboardModel()
    tty = Tty()
    assert run_dashboard(m, tty, rate=50, frames=3) == 3
    s = tty.getvalue()
    assert s.startswith("\x1b[?1049h") and s.endswith(LEAVE_ALT) and s.count("\x1b[H") == 3
    plain = io.StringIO()
    run_dashboard(m, plain, rate=50, frames=2)
    assert "\x1b" not in plain.getvalue() and len(frames_of(plain.getvalue())) == 2


# ---- real Zenoh -----------------------------------------------------------------------------

@pytest.mark.slow
def test_live_publisher_shown_and_refresh_rate(hub):
    port, conf = hub
    pub = Publisher("emu0001", conf)
    session = open_session(client_conf(port))
    model = DashboardModel()
    feed = ZenohFeed(session, model)
    try:
        assert wait_until(lambda: model.listed() == ["emu0001"] and "control/error" in
                          model.robots["emu0001"].latest, 5.0)
        out = io.StringIO()
        t0 = time.monotonic()
        n = run_dashboard(model, out, rate=5.0, frames=11, plain=True)
        wall = time.monotonic() - t0
        fr = frames_of(out.getvalue())
        assert n == 11 and [f[0] for f in fr] == list(range(1, 12))
        # >= 5 Hz: 11 frames span <= 2.2 s, and at least 5 frames fall in any first second
        assert sum(1 for _, t, _ in fr if t < 1.05) >= 5
        assert wall <= 2.2 + 0.3
        last = fr[-1][2]
        assert "== emu0001 (PB-Test Pioneer patrolbot-sh)" in last and "[alive: driver]" in last
        assert "xe +0.012 m" in last and "ye -0.046 m" in last and "θe +2.5°" in last
        assert re.search(r"pose      x \+1\.\d{3} m   y -0\.500 m", last)
        # the pose updates from frame to frame (the publisher's x grows)
        xs = {re.search(r"pose      x (\S+)", f[2]).group(1) for f in fr}
        assert len(xs) >= 5
    finally:
        feed.close()
        session.close()
        pub.close()


def test_robots_appear_and_disappear_with_liveliness(hub):
    port, conf = hub
    hub_session = open_session(conf)  # the hub stays up while robots come and go
    session = open_session(client_conf(port))
    model = DashboardModel()
    feed = ZenohFeed(session, model)
    try:
        a = Publisher("robota", client_conf(port))
        assert wait_until(lambda: model.listed() == ["robota"], 5.0)
        b = Publisher("robotb", client_conf(port))
        assert wait_until(lambda: model.listed() == ["robota", "robotb"], 5.0)
        a.close()  # token undeclared
        assert wait_until(lambda: model.listed() == ["robotb"], 5.0)
        text = "\n".join(model.render())
        assert "robotb" in text and "robota" not in text
        b.close()
        assert wait_until(lambda: model.listed() == [], 5.0)
        assert "waiting for robots" in "\n".join(model.render())
    finally:
        feed.close()
        session.close()
        hub_session.close()


@pytest.mark.slow
def test_dashboard_on_a_replay_with_prefix(hub, tmp_path):
    port, conf = hub
    log = tmp_path / "run.mcap"
    with TelemetryBus("emu0007", [McapLogger(log)]) as bus:
        t0 = 1_700_000_000_000_000_000
        for k in range(40):
            publish_cycle(bus, k, t0 + k * 100_000_000)
    sink = ZenohSink(conf, "emu0007", "replay", required=True, block=True, root="replay")
    session = open_session(client_conf(port))
    model = DashboardModel(prefix="replay")
    feed = ZenohFeed(session, model)
    try:
        stop = threading.Event()
        th = threading.Thread(target=replay_log, args=(log, sink.write),
                              kwargs=dict(rate=1.0, loop=True, prefix="replay", stop=stop), daemon=True)
        th.start()
        assert wait_until(lambda: model.listed() == ["emu0007"] and "control/error" in
                          model.robots["emu0007"].latest, 5.0)
        out = io.StringIO()
        run_dashboard(model, out, rate=10.0, frames=5, plain=True)
        last = frames_of(out.getvalue())[-1][2]
        assert "== emu0007" in last and "[alive: replay]" in last and "prefix replay" in last
        assert "xe +0.012 m" in last and "SIP 10.0 Hz" in last
        stop.set()
        th.join(3.0)
    finally:
        feed.close()
        session.close()
        sink.close()


ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


@pytest.mark.slow
def test_cli_plain_frames_subprocess(hub):
    port, conf = hub
    pub = Publisher("emu0003", conf)
    try:
        p = subprocess.run(
            [sys.executable, "-m", "patrolbot", "dashboard", "--plain", "--frames", "8", "--rate", "5",
             "--robot", "emu0003", "--zenoh-mode", "client", "--zenoh-connect", endpoint(port)],
            capture_output=True, text=True, timeout=30, env=ENV)
        assert p.returncode == 0, p.stderr
        fr = frames_of(p.stdout)
        assert len(fr) == 8
        assert sum(1 for _, t, _ in fr if t < 1.05) >= 5
        assert any("== emu0003" in f[2] and "xe +0.012 m" in f[2] for f in fr)
        once = subprocess.run(
            [sys.executable, "-m", "patrolbot", "dashboard", "--once", "--wait", "0.8",
             "--zenoh-mode", "client", "--zenoh-connect", endpoint(port)],
            capture_output=True, text=True, timeout=30, env=ENV)
        assert once.returncode == 0, once.stderr
        assert len(frames_of(once.stdout)) == 1 and "== emu0003" in once.stdout
        assert "θe +2.5°" in once.stdout
    finally:
        pub.close()


@pytest.mark.slow
def test_cli_bad_arguments_one_line():
    for argv, needle in ((["--rate", "0"], "--rate"), (["--no-zenoh"], "--no-zenoh"),
                         (["--robot", "Bad Id!"], "--robot"), (["--prefix", "a/b"], "--prefix"),
                         (["--frames", "0"], "--frames")):
        p = subprocess.run([sys.executable, "-m", "patrolbot", "dashboard", *argv], capture_output=True,
                           text=True, timeout=30, env=ENV)
        lines = p.stderr.strip().splitlines()
        assert p.returncode == 2 and len(lines) == 1 and needle in lines[0], (argv, p.stderr)
    # an explicit client endpoint nobody listens on: exit 69, one line
    p = subprocess.run([sys.executable, "-m", "patrolbot", "dashboard", "--once", "--zenoh-mode", "client",
                        "--zenoh-connect", endpoint(free_port())], capture_output=True, text=True,
                       timeout=30, env=ENV)
    assert p.returncode == 69 and len(p.stderr.strip().splitlines()) == 1, p.stderr


@pytest.mark.slow
def test_ctrl_c_restores_the_terminal(hub):
    port, _ = hub
    master, slave = pty.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-m", "patrolbot", "dashboard", "--rate", "20", "--zenoh-mode", "peer",
         "--zenoh-listen", endpoint(port)], stdin=slave, stdout=slave, stderr=slave, env=ENV)
    os.close(slave)
    buf = b""

    def read_for(seconds: float) -> None:
        nonlocal buf
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            r, _, _ = select.select([master], [], [], 0.05)
            if r:
                try:
                    buf += os.read(master, 65536)
                except OSError:
                    return

    try:
        deadline = time.monotonic() + 15
        while b"frame 3 " not in buf and time.monotonic() < deadline:
            read_for(0.1)
        assert b"\x1b[?1049h" in buf, buf[-500:]
        proc.send_signal(signal.SIGINT)
        proc.wait(10)
        read_for(0.3)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
        os.close(master)
    assert proc.returncode == 130
    tail = buf[buf.rfind(b"\x1b[?1049h"):]
    assert LEAVE_ALT.encode() in tail and b"Traceback" not in buf


@pytest.mark.slow
def test_run_dashboard_stops_on_event():
    stop = threading.Event()
    threading.Timer(0.3, stop.set).start()
    t0 = time.monotonic()
    n = run_dashboard(DashboardModel(), io.StringIO(), rate=10.0, stop=stop)
    assert time.monotonic() - t0 < 2.0 and 2 <= n <= 6

