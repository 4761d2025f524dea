"""Acceptance of the protective layer over the real protocol against the emulator in a map: a robot
driven at a wall stops at the clearance; a tracking run that meets a box on its path ends with the
obstacle's reason, clear of it; the same path in a room that leaves it room runs exactly as with no
map; `serve`'s cmd/vel is held to it; a run told to wait goes on once the way clears."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from helpers_cli import SHORT, cli
from helpers_emu import tcp_url, wait_until
from test_protect_wire import SonarServer, capture_b  # noqa: F401 - the fixture

from patrolbot.app.plan import plan_run
from patrolbot.app.runner import run_tracking
from patrolbot.params import load_robot_params
from patrolbot.telemetry.mcap_log import read_log
from patrolbot.world import Body, Box, Pose, World, format_map, make_map, nearest_obstacle
from sim_server.scenario import load_scenario
from sim_server.server import EmulatorServer

pytestmark = pytest.mark.slow

PARAMS = load_robot_params("patrolbot")
BODY = Body.from_points(PARAMS.body.polygon_m)
ROOM = [(-1.5, -1.5, 5.8, -1.5), (5.8, -1.5, 5.8, 5.7), (5.8, 5.7, -1.5, 5.7), (-1.5, 5.7, -1.5, -1.5)]
CRATE = Box(((1.6, -0.2), (2.0, -0.2), (2.0, 0.2), (1.6, 0.2)), "crate")  # on fig5's first straight
WALL_X = 3.0


def write_map(tmp_path: Path, name: str, **kw) -> Path:
    path = tmp_path / f"{name}.map"
    path.write_text(format_map(make_map(**kw)))
    return path


def gap_to_map(worldmap, x: float, y: float, th: float) -> float:
    found = nearest_obstacle(World(worldmap), BODY, Pose(x, y, th), 2.0)
    return math.inf if found is None else found.distance_m


def test_drive_at_a_wall_stops_between_20_and_30_cm(tmp_path):
    path = write_map(tmp_path, "wall", lines=[(WALL_X, -2.0, WALL_X, 2.0), *ROOM[:1]])
    p = cli("drive", "sim://", "--map", str(path), "--vel", "400", "--duration", "12", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    final = out["truth_final"]
    gap = WALL_X - (final["x"] + BODY.front)
    assert out["accepted"] and out["stopped"] and 0.2 <= gap <= 0.3, (gap, out)
    assert abs(final["y"]) < 0.01  # straight at it, not round it
    assert out["protection"]["limit"] == "stop" and out["protection"]["ahead_sonar"] == [3, 4]
    assert "stopped: obstacle 0.2" in p.stderr and "ahead (sonar 3, 4)" in p.stderr  # the driver's warning
    assert out["contact"] == {"stall_sips": {"left": 0, "right": 0}, "front_bumpers": [], "rear_bumpers": []}


def test_drive_with_protection_off_says_it_touched_the_wall(tmp_path):
    """0.3 m/s at the wall, the layer off: the drive ends in contact, and says so (both stall bits
    while the motors pushed, the front bumper segments that closed)."""
    path = write_map(tmp_path, "wall", lines=[(WALL_X, -2.0, WALL_X, 2.0), *ROOM[:1]])
    p = cli("drive", "sim://", "--map", str(path), "--vel", "300", "--duration", "14", "--protect", "off")
    assert p.returncode == 0, p.stderr
    line = next(ln for ln in p.stdout.splitlines() if ln.startswith("contact "))
    assert "left wheel stalled in" in line and "right wheel stalled in" in line and "front bumper" in line
    p = cli("drive", "sim://", "--map", str(path), "--vel", "300", "--duration", "14", "--protect", "off",
            "--json")
    out = json.loads(p.stdout)
    gap = WALL_X - (out["truth_final"]["x"] + BODY.front)
    assert -0.005 <= gap <= 0.02, gap  # at the wall, never through it
    c = out["contact"]
    assert c["stall_sips"]["left"] > 0 and c["stall_sips"]["right"] > 0 and c["front_bumpers"], c
    assert c["rear_bumpers"] == []


def test_a_fig5_run_stops_before_a_box_with_the_obstacle_reason(tmp_path):
    worldmap = make_map(lines=ROOM, boxes=(CRATE,))
    srv = EmulatorServer(PARAMS, load_scenario("nominal"), port=0, allow_lockstep=True,
                         world_map=worldmap).start()
    try:
        log = tmp_path / "crate.mcap"
        result = run_tracking(plan_run(tcp_url(srv), "fig5", realtime=False, log_path=log))
        x, y, th = srv.robot(0).truth()
    finally:
        srv.stop()
    out = result.as_dict()
    assert out["aborted"] and out["abort"] == "obstacle", out["reason"]
    assert out["reason"].startswith("obstacle 0.2") and "m ahead (sonar " in out["reason"]
    assert gap_to_map(worldmap, x, y, th) >= 0.2
    assert x < CRATE.corners[0][0]  # before the box, never past it
    prot = out["protection"]
    assert prot["enabled"] and prot["stopped_cycles"] >= 1 and prot["limited_cycles"] > prot["stopped_cycles"]
    assert prot["first"].startswith("obstacle ") and 0.2 <= prot["closest_m"] <= 0.3
    recs = [(topic, json.loads(data)) for topic, _, _, data in read_log(log)]

    def stream(name: str) -> list[dict]:
        return [p for topic, p in recs if topic.endswith("/" + name)]

    cmds = stream("control/command")
    assert {c["limit"] for c in cmds} >= {"none", "slow", "stop"}
    slow = [c for c in cmds if c["limit"] == "slow"]
    assert all(c["v_sent"] < c["v"] for c in slow) and slow[0]["limit_cause"].startswith("obstacle")
    logs = [p["message"] for p in stream("log")]
    assert any(m.startswith("speed limited: obstacle") for m in logs)
    assert any(m.startswith("stopped: obstacle") for m in logs)
    links = stream("state/link")
    assert links[-1]["protection"]["ahead_sonar"] and links[-1]["protection"]["ahead_m"] < 0.3
    summary = stream("control/summary")
    assert summary[-1]["protection"] == prot and summary[-1]["abort"] == "obstacle"
    # the Table II footer says what limited it
    from patrolbot.cli.run import format_result

    text = format_result(out)
    assert "ABORTED: obstacle 0.2" in text and "protection: speed limited in " in text


def test_the_same_path_in_a_room_with_room_runs_as_with_no_map(tmp_path):
    room = write_map(tmp_path, "room", lines=ROOM)
    with_map = run_tracking(plan_run("sim://", "fig5", map=str(room))).as_dict()
    without = run_tracking(plan_run("sim://", "fig5")).as_dict()
    assert not with_map["aborted"] and not without["aborted"]
    assert with_map["protection"]["limited_cycles"] == 0 and with_map["protection"]["closest_m"] > 1.0
    assert "closest_m" not in without["protection"]  # no echo at all
    assert with_map["metrics"] == without["metrics"] and with_map["truth_metrics"] == without["truth_metrics"]
    assert with_map["cycles"] == without["cycles"]


def test_serve_cmd_vel_is_held_to_it_and_says_so(tmp_path):
    from helpers_serve import RID, Collector, ServiceThread, client, latest, payloads, put_json

    worldmap = make_map(lines=[(WALL_X, -2.0, WALL_X, 2.0)])
    srv = EmulatorServer(PARAMS, load_scenario("nominal"), port=0, world_map=worldmap).start()
    svc = ServiceThread(tcp_url(srv), cmd_timeout_s=0.5)
    sess = client(svc.ep)
    col = Collector(sess, f"patrolbot/{RID}/**")
    try:
        assert wait_until(lambda: latest(col, "state/link") is not None, 10)
        assert latest(col, "state/link")["protection"]["limit"] == "none"

        def moving() -> bool:
            put_json(sess, f"patrolbot/{RID}/cmd/vel", {"v": 0.4, "w": 0.0})
            return srv.robot(0).firmware.truth_velocity[0] < 0.001 and srv.robot(0).truth()[0] > 1.0

        assert wait_until(moving, 25, step=0.1), srv.robot(0).truth()
        x = srv.robot(0).truth()[0]
        assert 0.2 <= WALL_X - (x + BODY.front) <= 0.3
        prot = latest(col, "state/link")["protection"]
        assert prot["limit"] == "stop" and prot["cause"].startswith("obstacle 0.2") and prot["ahead_sonar"]
        logs = [p["message"] for p in payloads(col, "log")]
        assert any(m.startswith("stopped: obstacle 0.2") for m in logs), logs
    finally:
        sess.close()
        svc.stop()
        srv.stop()


def test_a_run_told_to_wait_goes_on_once_the_way_clears(capture_b, tmp_path):  # noqa: F811
    """Over real TCP against the scripted server (its sonar set here): the way is blocked at the
    start, the run waits, the way clears after about a second, the run goes on and completes."""
    import threading

    short = tmp_path / "short.yaml"
    short.write_text(SHORT)
    server = SonarServer(*capture_b)  # (one connection each)
    server.sonar, server.bumpers = {3: 200, 4: 200}, 0  # 0.2 m ahead: inside the clearance
    timer = threading.Timer(1.5, lambda: setattr(server, "sonar", {i: 5000 for i in range(16)}))
    timer.start()
    try:
        result = run_tracking(plan_run(server.url, str(short), settle_s=0.5, on_obstacle="wait:5",
                                       link_timeout_s=1.0, stale_s=1.0))
    finally:
        timer.cancel()
        server.close()
    out = result.as_dict()
    assert not out["aborted"], out["reason"]
    assert out["protection"]["waits"] == 1 and 0.8 < out["protection"]["waited_s"] < 3.0
    # blocked for good: the wait ends the run with the obstacle's reason
    server = SonarServer(*capture_b)
    server.sonar, server.bumpers = {3: 200, 4: 200}, 0
    try:
        result = run_tracking(plan_run(server.url, str(short), settle_s=0.5, on_obstacle="wait:1",
                                       link_timeout_s=1.0, stale_s=1.0))
    finally:
        server.close()
    out = result.as_dict()
    assert out["aborted"] and out["abort"] == "obstacle"
    assert out["reason"].endswith("the way did not clear within 1 s") and "sonar 3, 4" in out["reason"]


# ---- contact (the emulator's bump ring and stall) ------------------------------------------------

POLE = (1.0, 0.0)  # a scan point straight ahead, between the rays of sonar 3 and 4: no echo from it


def test_a_bumper_contact_disables_the_motors_until_enabled():
    from patrolbot.app import simlink
    from patrolbot.driver.robot import Robot

    simlink.register()
    worldmap = make_map(points=[POLE])
    with Robot("sim://", lockstep=True, transport_options={"world_map": worldmap}) as robot:
        robot.next_state()
        assert robot.vel(300)
        for _ in range(60):
            st = robot.next_state()
            if robot.protection.latched:
                break
        prot = robot.protection
        assert prot.latched and prot.limit == "bumper"
        assert prot.cause.startswith("front bumper 3 pressed: motors disabled"), prot.cause
        assert st.bumpers_front[3]
        for _ in range(3):
            st = robot.next_state()
        assert not st.motors_enabled and abs(st.v) < 1e-3  # ENABLE 0 reached the firmware
        x_stop = st.truth.x
        assert POLE[0] - (x_stop + BODY.front) < 0.02  # it stopped at the touch, never through it
        assert robot.vel(200) is False  # refused with the latch's reason
        assert robot.enable(True)
        for _ in range(3):
            st = robot.next_state()
        assert st.motors_enabled and not robot.protection.latched
        assert robot.vel(200)  # forwards into the pole: held at zero while it is pressed
        for _ in range(5):
            st = robot.next_state()
        assert st.truth.x == pytest.approx(x_stop, abs=0.002)
        assert robot.protection.cause == "front bumper pressed"
        assert robot.vel(-200)  # away from it: free
        for _ in range(10):
            st = robot.next_state()
        assert st.truth.x < x_stop - 0.1 and not any(st.bumpers_front)


def test_serve_cmd_enable_ends_a_bumper_latch():
    from helpers_serve import RID, Collector, ServiceThread, ask, client, latest, payloads, put_json

    srv = EmulatorServer(PARAMS, load_scenario("nominal"), port=0, world_map=make_map(points=[POLE])).start()
    svc = ServiceThread(tcp_url(srv), cmd_timeout_s=0.5)
    sess = client(svc.ep)
    col = Collector(sess, f"patrolbot/{RID}/**")
    base = f"patrolbot/{RID}"
    try:
        assert wait_until(lambda: latest(col, "state/link") is not None, 10)

        def latched() -> bool:
            put_json(sess, f"{base}/cmd/vel", {"v": 0.3, "w": 0.0})
            link = latest(col, "state/link") or {}
            return bool((link.get("protection") or {}).get("latched"))

        assert wait_until(latched, 15, step=0.1)
        ok, reply = ask(sess, f"{base}/cmd/vel", {"v": 0.2})
        assert not ok and "front bumper 3 pressed: motors disabled; send cmd/enable" in reply["reason"]
        assert any(m.startswith("bumper: front bumper 3 pressed") for m in
                   (p["message"] for p in payloads(col, "log")))
        ok, _ = ask(sess, f"{base}/cmd/enable", {"enable": True})
        assert ok
        x0 = srv.robot(0).truth()[0]

        def backed_off() -> bool:
            put_json(sess, f"{base}/cmd/vel", {"v": -0.2, "w": 0.0})
            return srv.robot(0).truth()[0] < x0 - 0.1

        assert wait_until(backed_off, 10, step=0.1)
    finally:
        sess.close()
        svc.stop()
        srv.stop()


def test_teleop_r_ends_a_bumper_latch(tmp_path):
    import time

    from helpers_pty import PtyProcess

    pole = write_map(tmp_path, "pole", points=[POLE])
    term = PtyProcess(["teleop", "sim://", "--map", str(pole), "--vel-step", "150"])
    try:
        term.wait_for(r"waiting for a key")
        term.send("ww")
        end = time.monotonic() + 15
        while time.monotonic() < end and "BUMPER front bumper 3" not in term.text():
            term.send("k")
            time.sleep(0.12)
        assert "BUMPER front bumper 3 pressed" in term.text()
        term.send(" ")
        term.send("w")
        term.wait_for(r"motors OFF  e-stop button released")
        term.wait_for(r"message   refused: front bumper 3 pressed, motors disabled \(r to enable\)")
        n = len(term.text())
        term.send("r")
        term.send("s")  # backwards, away from the pole
        for _ in range(10):
            term.send("k")
            time.sleep(0.12)
        term.wait_for(r"protect   on", since=n)
        term.wait_for(r"motors on", since=n)
        term.send("q")
        assert term.wait(10) == 0
    finally:
        term.close()


def test_protect_off_drives_into_the_wall_and_stalls_there():
    from patrolbot.app import simlink
    from patrolbot.driver.robot import Robot

    simlink.register()
    worldmap = make_map(lines=[(WALL_X - 1.5, -2.0, WALL_X - 1.5, 2.0)])
    wall = WALL_X - 1.5
    with Robot("sim://", lockstep=True, protect=False, transport_options={"world_map": worldmap}) as robot:
        robot.next_state()
        assert robot.vel(300)
        worst = -math.inf
        stalled = []
        for _ in range(90):
            st = robot.next_state()
            worst = max(worst, st.truth.x + BODY.front - wall)
            if st.stall_left and st.stall_right:
                stalled.append(st)
        assert robot.protection.limit == "off" and not robot.protection.latched
    assert worst <= 1e-3  # in contact, never past the wall
    assert worst > -0.005
    assert stalled, "both stall bits while it pushes"
    assert any(any(s.bumpers_front) for s in stalled)  # and a front bumper bit
    assert stalled[-1].stall_bumpers & 0x0101 == 0x0101
