"""A tracking run in a map, from its log: the map once, the sonar every SIP, map -> odom every cycle and
equal to the emulator's truth composed with the odometry; a run with no map logs what it did before."""

from __future__ import annotations

import json
import math
from collections import Counter

import pytest

from patrolbot.app.plan import plan_run
from patrolbot.app.runner import run_tracking
from patrolbot.telemetry.mapview import compose
from patrolbot.telemetry.mcap_log import iter_log

pytestmark = pytest.mark.slow  # two emulated runs (lockstep: a few seconds)
BASE = "patrolbot/emu0001/"
# what a map-less run logged before the world's records existed (viz/bumpers is new, and nothing else)
MAPLESS = {"state/pose", "state/odom", "state/tf", "state/wheels", "state/battery", "state/sip", "state/link",
           "state/info", "control/reference", "control/error", "control/surfaces", "control/command",
           "control/timing", "control/summary", "control/trajectory", "sim/truth", "viz/reference_point",
           "viz/truth", "viz/robot", "viz/actual_path", "viz/reference_path", "viz/truth_path"}


def _log(path):
    out: dict[str, list] = {}
    for m in iter_log(path):
        out.setdefault(m.topic.removeprefix(BASE), []).append(json.loads(m.data))
    return out


def test_a_run_in_a_map_logs_its_world(tmp_path):
    log = tmp_path / "room.mcap"
    truths: list = []
    result = run_tracking(plan_run("sim://", "circle", settle_s=0.3, log_path=log, map="room",
                                   start=(-1.0, -1.5, 0.0)),
                          on_cycle=lambda k, st, out: truths.append(st.truth))
    assert not result.aborted
    got = _log(log)
    counts = Counter({k: len(v) for k, v in got.items()})
    assert counts["viz/map"] == counts["viz/map_points"] == 1
    assert counts["state/sonar"] == counts["viz/sonar"] == counts["state/map_tf"] == result.cycles
    assert all(len(s["readings"]) == 16 for s in got["state/sonar"])  # the emulator: every one every SIP
    for tf, odom, truth in zip(got["state/map_tf"], got["state/odom"], truths):
        t = tf["transforms"][0]
        q = t["rotation"]
        o = odom["pose"]
        pose = compose((t["translation"]["x"], t["translation"]["y"], 2 * math.atan2(q["z"], q["w"])),
                       (o["x"], o["y"], o["theta"]))
        assert truth.in_map
        assert pose[:2] == pytest.approx((truth.x, truth.y), abs=1e-9)
        assert math.remainder(pose[2] - truth.theta, math.tau) == pytest.approx(0.0, abs=1e-9)
        assert t["timestamp"] == odom["timestamp"]  # the same instant
    # the start pose: the map -> odom of the first cycle is where the robot was put
    first = got["state/map_tf"][0]["transforms"][0]["translation"]
    assert (first["x"], first["y"]) == pytest.approx((-1.0, -1.5), abs=1e-3)


def test_a_run_without_a_map_logs_what_it_did(tmp_path):
    log = tmp_path / "bare.mcap"
    result = run_tracking(plan_run("sim://", "circle", settle_s=0.3, log_path=log))
    assert not result.aborted
    got = _log(log)
    assert set(got) == MAPLESS | {"viz/bumpers"}
    assert all(w["front_bumpers"] == [False] * 6 and w["rear_bumpers"] == [False] * 6
               for w in got["state/wheels"])


def test_a_real_robot_put_at_a_known_map_pose(tmp_path):
    """--map-pose: one map -> odom for the whole run, from the pose given for the first state. The
    'real robot' here is an emulator over TCP started at that pose, so its truth can judge."""
    from helpers_emu import start_emulator, tcp_url

    from patrolbot.world import load_map

    server = start_emulator("nominal", ["world.start=[-1.0, -1.5, 0.0]"], allow_lockstep=True,
                            world_map=load_map("room"))
    try:
        emu = server.robot(0)
        with emu.lock:  # where the emulator put it, in the room clear of the circle
            home = emu.firmware.truth
        log = tmp_path / "real.mcap"
        result = run_tracking(plan_run(tcp_url(server), "circle", settle_s=0.3, log_path=log, map="room",
                                       map_pose=home, realtime=False, initial_error=(0.0, 0.0, 0.0)))
        with emu.lock:
            truth = emu.firmware.truth
    finally:
        server.stop()
    got = _log(log)
    tfs = {json.dumps(tf["transforms"][0]["translation"]) + json.dumps(tf["transforms"][0]["rotation"])
           for tf in got["state/map_tf"]}
    assert len(got["state/map_tf"]) == result.cycles and len(tfs) == 1  # one transform, every cycle
    assert "viz/map" in got and "sim/truth" not in got  # a TCP robot: no truth asked for
    t = got["state/map_tf"][-1]["transforms"][0]
    o = got["state/odom"][-1]["pose"]
    q = t["rotation"]
    pose = compose((t["translation"]["x"], t["translation"]["y"], 2 * math.atan2(q["z"], q["w"])),
                   (o["x"], o["y"], o["theta"]))
    # the map pose the odometry gives at the end: where the robot is, up to the odometry's drift
    assert math.hypot(pose[0] - truth[0], pose[1] - truth[1]) < 0.05


def test_the_ros2_log_of_a_run_in_a_map(tmp_path):
    """`run --log-format ros2` in a map: the occupancy grid once, the sonar cloud and map -> odom."""
    pytest.importorskip("rosbags")
    import subprocess
    import sys

    from mcap.reader import make_reader

    from patrolbot.ros2 import messages as m

    log = tmp_path / "room.mcap"
    proc = subprocess.run([sys.executable, "-m", "patrolbot", "run", "sim://", "--trajectory", "circle",
                           "--map", "room", "--start=-1,-1.5,0", "--settle", "0.3", "--no-zenoh", "--log",
                           str(log), "--log-format", "ros2"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    seen: dict[str, list] = {}
    with open(log, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            seen.setdefault(channel.topic, []).append(m.deserialize(message.data, schema.name))
    assert len(seen["/map"]) == 1 and seen["/map"][0].info.resolution == pytest.approx(0.02)
    assert all(c.width == 16 and c.header.frame_id == "sonar_frame" for c in seen["/emu0001/sonar"])
    map_tf = [t for msg in seen["/tf"] for t in msg.transforms if t.header.frame_id == "map"]
    assert len(map_tf) == len(seen["/emu0001/odom"]) and map_tf[0].child_frame_id == "odom"
