"""The Foxglove live view, checked from the outside with an independent WebSocket client.

Real processes (`python -m patrolbot run|serve|sim|replay --foxglove 0`) on the emulator, real
sockets on 127.0.0.1, the client of helpers_foxglove (the `websockets` package, subprotocol
foxglove.sdk.v1): what the layout reads is advertised with the MCAP's schema names, arrives at
the robot's rate with the fields the layout plots, and is byte for byte what the log holds.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import socket
import struct
import subprocess
import sys
import termios
import threading
from pathlib import Path

import pytest
from helpers_extras import require

require("foxglove")
pytest.importorskip("websockets", reason="the clients of these tests come from the test extra")

from helpers_foxglove import announced_port, collect, field, median_period_s  # noqa: E402
from helpers_viewer import json_schema_problems  # noqa: E402

from patrolbot.app.foxglove_layout import layout, layout_reads  # noqa: E402
from patrolbot.telemetry.foxglove_live import FoxgloveSink, parse_endpoint  # noqa: E402
from patrolbot.telemetry.mcap_log import iter_log, log_info  # noqa: E402

RID = "emu0001"
BASE = f"patrolbot/{RID}/"
SHORT = """kind: spline
label: "short test path"
waypoints: [[0, 0], [0.6, 0.2], [1.2, 0.0]]
limits: {v_max: 0.3, a_max: 0.3, j_max: 0.6, a_lat_max: 0.3, w_max: 0.8}
"""
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def patrolbot(*args: str, cwd: Path | None = None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "patrolbot", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=ENV, cwd=cwd)


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 20.0) -> tuple[int, str]:
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return proc.returncode, err.decode()


def mcap_messages(path: Path) -> tuple[dict[str, str], dict[str, dict[int, list[bytes]]]]:
    schemas = {t: s for t, (s, _) in log_info(path).topics.items()}
    msgs: dict[str, dict[int, list[bytes]]] = {}
    for m in iter_log(path):
        msgs.setdefault(m.topic, {}).setdefault(m.log_time_ns, []).append(m.data)
    return schemas, msgs


@pytest.mark.slow
def test_live_view_of_a_run_carries_what_the_layout_reads_at_the_robot_rate(tmp_path):
    (tmp_path / "short.yaml").write_text(SHORT)
    # in a map, so that its scene, the sonar and map -> odom are there too (the map was sent before
    # the viewer subscribed: it is re-sent to it)
    proc = patrolbot("run", "sim://", "--trajectory", "short.yaml", "--realtime", "--settle", "1",
                     "--map", "room", "--start=-1,0,0",
                     "--foxglove", "0", "--no-zenoh", "--log", "run.mcap", "--json", cwd=tmp_path)
    try:
        port = announced_port(proc)
        info, adv, got = collect(port, lambda t: t.startswith(BASE),
                                 lambda g: BASE + "control/summary" in g, timeout=60)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err.decode()
    assert json.loads(out.decode().splitlines()[-1])["aborted"] is False
    assert info["capabilities"] == []  # read-only: no publishing, services or parameters

    # every channel advertised is one the viewer reads (helpers_viewer: Lichtblick's schema rules)
    for topic, ch in adv.items():
        assert json_schema_problems(json.loads(ch["schema"]), ch["schemaName"]) == [], topic
    schemas, logged = mcap_messages(tmp_path / "run.mcap")
    reads = layout_reads(layout(RID))
    for topic, paths in reads.items():
        ch = adv[topic]
        assert (ch["encoding"], ch["schemaEncoding"]) == ("json", "jsonschema")
        assert ch["schemaName"] == schemas[topic]
        assert got.get(topic), f"nothing received on {topic}"
        payload = json.loads(got[topic][-1][1])
        for path in paths:
            if path:
                value = field(payload, path)
                assert isinstance(value, int | float) and not isinstance(value, bool), (topic, path, value)
    # the pose, the errors and the scene at the robot's 10 Hz (log times: the SIPs' arrival)
    for stream in ("state/pose", "state/tf", "control/error", "viz/reference_point", "viz/truth"):
        items = got[BASE + stream]
        assert len(items) >= 40, (stream, len(items))
        assert 0.08 <= median_period_s(items) <= 0.12, (stream, median_period_s(items))
    # the 1 Hz scene: the robot body to scale on base_link, paths in odom
    body = json.loads(got[BASE + "viz/robot"][-1][1])["entities"][0]
    assert (body["frame_id"], body["frame_locked"]) == ("base_link", True)
    # the model's body (the PatrolBot's file: ARIA's 510 x 425 mm, 0.38 m high, its octagon outline)
    assert body["cubes"][0]["size"] == {"x": 0.51, "y": 0.425, "z": 0.38}
    assert {"key": "model", "value": "PatrolBot (patrolbot-sh)"} in body["metadata"]
    assert len(body["lines"][0]["points"]) == 8
    ref = json.loads(got[BASE + "viz/reference_path"][-1][1])
    driven = json.loads(got[BASE + "viz/actual_path"][-1][1])
    assert ref["frame_id"] == driven["frame_id"] == "odom"
    assert len(ref["poses"]) > 10 and len(driven["poses"]) > 10
    end = ref["poses"][-1]["position"]
    here = driven["poses"][-1]["position"]
    assert abs(end["x"] - here["x"]) < 0.1 and abs(end["y"] - here["y"]) < 0.1  # it got there
    progress = json.loads(got[BASE + "control/trajectory"][-1][1])
    assert progress["state"] == "finished" and progress["percent"] == 100.0
    # identical bytes with identical log times on the live view and in the log
    live = sum(len(v) for v in got.values())
    assert live > 500
    for topic, items in got.items():
        for log_time, data in items:
            assert data in logged[topic][log_time], topic


def _busy_port() -> tuple[socket.socket, int]:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    s.listen(1)
    return s, s.getsockname()[1]


@pytest.mark.parametrize("command", ["run", "serve", "sim", "replay"])
def test_a_taken_port_is_one_line_and_exit_69_at_start(command, tmp_path):
    from patrolbot.telemetry import records as rec
    from patrolbot.telemetry.mcap_log import McapLogger

    log = tmp_path / "x.mcap"
    with McapLogger(log) as lg:
        lg.write(rec.make_record(RID, "control/error", rec.tracking_error(1, 0, 0, 0), 1))
    argv = {"run": ["run", "sim://", "--trajectory", "fig5", "--no-zenoh"],
            "serve": ["serve", "sim://", "--no-zenoh"],
            "sim": ["sim", "--port", "0"],
            "replay": ["replay", str(log), "--no-zenoh"]}[command]
    sock, port = _busy_port()
    try:
        proc = subprocess.run([sys.executable, "-m", "patrolbot", *argv, "--foxglove", str(port)],
                              capture_output=True, text=True, timeout=60, env=ENV)
    finally:
        sock.close()
    assert proc.returncode == 69, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert f"127.0.0.1:{port}" in lines[0] and "address already in use" in lines[0]
    assert "--foxglove" in lines[0] and "Traceback" not in proc.stderr
    assert proc.stdout == ""  # nothing ran: the robot was never opened


def test_without_the_extra_a_one_line_error_names_it():
    code = ("import sys; sys.modules['foxglove'] = None\n"
            "from patrolbot.cli import main\n"
            "sys.exit(main(['run', 'sim://', '--trajectory', 'fig5', '--no-zenoh', '--foxglove', '0']))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=ENV)
    assert proc.returncode == 69
    assert proc.stderr.strip().splitlines() == ["patrolbot run: error: the Foxglove live view needs the "
                                                "optional extra: pip install 'patrolbot[foxglove]'"]


def test_endpoints():
    assert (parse_endpoint("8765").host, parse_endpoint("8765").port) == ("127.0.0.1", 8765)
    assert str(parse_endpoint("0.0.0.0:9000")) == "0.0.0.0:9000"
    assert str(parse_endpoint("[::1]:9000")) == "::1:9000"
    from patrolbot.errors import UsageError

    for bad in ("", "x", "127.0.0.1:", "70000", "1.2.3.4:-1"):
        with pytest.raises(UsageError):
            parse_endpoint(bad)


@pytest.mark.slow
def test_a_stuck_viewer_does_not_change_a_lockstep_run():
    """A client that subscribes to everything and then stops reading: the run is the same run."""
    from websockets.sync.client import connect

    from patrolbot.app.plan import plan_run
    from patrolbot.app.runner import run_tracking

    traj = "fig5"  # 356 cycles, about 2.5 MB of records: more than the socket buffers hold
    plain = run_tracking(plan_run("sim://", traj, settle_s=1.0), sinks=lambda rid: [])
    fox = FoxgloveSink(parse_endpoint("0"))
    ws_cm = connect(f"ws://127.0.0.1:{fox.port}", subprotocols=["foxglove.sdk.v1"], max_queue=1,
                    max_size=None, ping_interval=None)
    ws = ws_cm.__enter__()
    subscribed = threading.Event()
    state = {"subs": 0, "adv": {}}

    class Counter:
        n = 0

        def write(self, record):  # noqa: ARG002
            Counter.n += 1

        def close(self):
            pass

    counter = Counter()

    def on_cycle(k, st, out):  # noqa: ARG001
        if k != 5 or subscribed.is_set():
            return
        # every channel exists after a few cycles: subscribe to all, then never read again
        while True:
            try:
                m = ws.recv(timeout=0.2)
            except TimeoutError:
                break
            if isinstance(m, str) and json.loads(m)["op"] == "advertise":
                state["adv"].update({c["topic"]: c["id"] for c in json.loads(m)["channels"]})
        subs = [{"id": i + 1, "channelId": cid} for i, cid in enumerate(state["adv"].values())]
        ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
        state["subs"] = len(subs)
        subscribed.set()

    try:
        with_view = run_tracking(plan_run("sim://", traj, settle_s=1.0), sinks=lambda rid: [fox, counter],
                                 on_cycle=on_cycle)
        # the viewer really was stuck: data it never read waits in its socket
        unread = struct.unpack("i", fcntl.ioctl(ws.socket.fileno(), termios.FIONREAD, b"\0" * 4))[0]
    finally:
        fox.close()
        ws_cm.__exit__(None, None, None)
    assert unread > 64 * 1024, unread
    assert subscribed.is_set() and state["subs"] >= 18  # every per-cycle stream and the 1 Hz scene
    a, b = plain.as_dict(), with_view.as_dict()
    assert a["aborted"] is b["aborted"] is False
    for key in ("cycles", "late", "missed", "skipped", "metrics", "truth_metrics", "duration_s"):
        assert a[key] == b[key], key
    assert b["late"] == b["missed"] == 0
    assert fox.errors == 0 and fox.logged == counter.n > 15 * b["cycles"]  # every record handed over


@pytest.mark.slow
def test_serve_live_view_state_scene_and_latched_info():
    proc = patrolbot("serve", "sim://", "--no-zenoh", "--foxglove", "0")
    try:
        port = announced_port(proc)
        topics = [BASE + s for s in ("state/pose", "state/info", "viz/robot", "viz/actual_path")]

        def enough(g):
            return all(g.get(t) for t in topics) and len(g.get(BASE + "state/pose", [])) >= 20

        _, adv, got = collect(port, lambda t: t in topics, enough, timeout=30)
    finally:
        rc, err = stop(proc, signal.SIGTERM)
    assert rc == 0, err
    assert 0.08 <= median_period_s(got[BASE + "state/pose"]) <= 0.12
    info = json.loads(got[BASE + "state/info"][0][1])  # sent once at start: re-sent on subscribe
    assert info["robot_id"] == RID and adv[BASE + "state/info"]["schemaName"] == "patrolbot.RobotInfo"


@pytest.mark.slow
def test_sim_live_view_shows_the_ground_truth():
    proc = patrolbot("sim", "--port", "0", "--foxglove", "0", "--json")
    try:
        port = announced_port(proc)
        topics = [BASE + s for s in ("sim/truth", "viz/truth", "viz/truth_path")]

        def enough(g):
            return all(g.get(t) for t in topics) and len(g.get(BASE + "sim/truth", [])) >= 20

        _, adv, got = collect(port, lambda t: t in topics, enough, timeout=30)
    finally:
        rc, err = stop(proc)
    assert rc == 0, err
    assert 0.08 <= median_period_s(got[BASE + "sim/truth"]) <= 0.12
    assert adv[BASE + "viz/truth"]["schemaName"] == "foxglove.PoseInFrame"
    truth = json.loads(got[BASE + "sim/truth"][-1][1])
    pose = json.loads(got[BASE + "viz/truth"][-1][1])
    assert pose["frame_id"] == "odom" and set(truth) >= {"x", "y", "theta", "sim_time_s"}


@pytest.mark.slow
def test_replay_live_view_sends_the_log_bytes(tmp_path):
    from patrolbot.app.plan import plan_run
    from patrolbot.app.runner import run_tracking

    (tmp_path / "short.yaml").write_text(SHORT)
    log = tmp_path / "run.mcap"
    run_tracking(plan_run("sim://", tmp_path / "short.yaml", settle_s=0.5, log_path=log))
    _, logged = mcap_messages(log)
    proc = patrolbot("replay", str(log), "--no-zenoh", "--foxglove", "0", "--loop")
    try:
        port = announced_port(proc)
        want = {BASE + "control/error", BASE + "viz/actual_path", BASE + "state/tf"}
        _, adv, got = collect(port, lambda t: t in want,
                              lambda g: len(g.get(BASE + "control/error", [])) >= 15, timeout=30)
    finally:
        stop(proc)
    assert len(got[BASE + "control/error"]) >= 15
    for topic, items in got.items():
        for log_time, data in items:
            assert data in logged[topic][log_time]
