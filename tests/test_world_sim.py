"""`patrolbot sim --map`: the map once per robot, latched for a late Zenoh `get`, a Foxglove viewer and a
ROS 2 late joiner; the ground truth in the frame `map` (real processes on loopback)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys

import pytest
from helpers_extras import require

require("ros2")
require("foxglove")

from helpers_foxglove import announced_port, collect  # noqa: E402
from helpers_ros2 import TS, Topic, graph, ros_session, wait_until  # noqa: E402
from helpers_zenoh import endpoint, free_port  # noqa: E402

pytestmark = pytest.mark.slow
BASE = "patrolbot/emu0001/"
GRID, ODOM = "nav_msgs/msg/OccupancyGrid", "nav_msgs/msg/Odometry"


def test_sim_in_a_map_latches_the_map_and_puts_the_truth_in_it():
    ep = endpoint(free_port())
    ros = ros_session(listen=ep)
    proc = subprocess.Popen([sys.executable, "-m", "patrolbot", "sim", "--port", "0", "--map", "room",
                             "--foxglove", "0", "--ros2", "--zenoh-connect", ep, "--zenoh-listen",
                             "tcp/127.0.0.1:0", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        port = announced_port(proc)
        assert json.loads(proc.stdout.readline())["robot"] == "emu0001"
        truth = Topic(ros, "/emu0001/ground_truth", ODOM)
        ents = {e.topic: e for e in graph(ros, timeout=10.0, want=3) if e.kind == "MP"}
        assert (ents["/map"].type, ents["/map"].qos) == (GRID, ":1:,1:,:,:,,")
        import zenoh.ext as zext

        late: list = []
        sub = zext.declare_advanced_subscriber(
            ros, "0/map/nav_msgs::msg::dds_::OccupancyGrid_/*", lambda s: late.append(s),
            history=zext.HistoryConfig(detect_late_publishers=True),
            recovery=zext.RecoveryConfig(heartbeat=True), subscriber_detection=True)
        assert wait_until(lambda: late, 8.0), "a late ROS 2 joiner got no /map"
        sub.undeclare()
        grid = TS.deserialize_cdr(late[0].payload.to_bytes(), GRID)
        assert grid.info.width > 300 and 100 in set(grid.data)
        assert wait_until(lambda: truth.last() is not None, 5.0)
        # the emulator's world frame is the map's: its truth says so, at the map's RobotHome
        last = truth.last().msg
        assert last.header.frame_id == "map"
        assert (last.pose.pose.position.x, last.pose.pose.position.y) == pytest.approx((-2.0, 0.0), abs=1e-6)
        # (asked on the session the emulator connected to: peers do not route for other peers)
        got = [r.ok for r in ros.get(BASE + "viz/map", timeout=3.0) if r.ok is not None]
        assert len(got) == 1
        zen_map = got[0].payload.to_bytes()
        want = {BASE + "viz/map", BASE + "viz/map_points", BASE + "viz/truth"}
        _, adv, fox = collect(port, lambda t: t in want, lambda g: want <= set(g), timeout=20)
        assert fox[BASE + "viz/map"][0][1] == zen_map  # one record, the same bytes on both
        assert json.loads(fox[BASE + "viz/truth"][-1][1])["frame_id"] == "map"
        assert adv[BASE + "viz/map_points"]["schemaName"] == "foxglove.PointCloud"
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            rc = proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = proc.wait()
        ros.close()
    assert rc == 0, proc.stderr.read().decode()
