"""`serve` of an emulated robot in a map, seen from outside: the sonar, the bumpers, the map and map -> odom
on Zenoh, in the MCAP log and in the Foxglove live view (the same bytes on all three; the map latched
for late joiners), and as ROS 2 topics to a stand-in ROS 2 process (tests/helpers_ros2.py)."""

from __future__ import annotations

import json
import math
import time

import pytest
from helpers_extras import require

require("ros2")
require("foxglove")

import zenoh  # noqa: E402
from helpers_foxglove import collect  # noqa: E402
from helpers_ros2 import TS, Topic, graph, ros_session  # noqa: E402
from helpers_serve import (  # noqa: E402
    Collector,
    ServingThread,
    ask,
    client,
    endpoint,
    free_port,
    loopback_conf,
    wait_until,
)

from patrolbot.telemetry.mapview import compose  # noqa: E402
from patrolbot.telemetry.mcap_log import iter_log  # noqa: E402
from patrolbot.world import load_map  # noqa: E402

pytestmark = pytest.mark.slow  # real time: a service, sessions, a viewer
RID = "emu0001"
BASE = f"patrolbot/{RID}/"
GRID, CLOUD, TF = "nav_msgs/msg/OccupancyGrid", "sensor_msgs/msg/PointCloud2", "tf2_msgs/msg/TFMessage"
DIAG = "diagnostic_msgs/msg/DiagnosticArray"


class MapService(ServingThread):
    """RobotService on sim:// in the room map, with a Zenoh session, an MCAP log (JSON and ROS 2),
    the Foxglove live view and the ROS 2 node."""

    def __init__(self, tmp) -> None:
        from patrolbot.driver.robot import Robot
        from patrolbot.ros2.options import build_ros2_options
        from patrolbot.ros2.service import ros2_extension, ros2_log_extension
        from patrolbot.service import RobotService, ServiceOptions
        from patrolbot.telemetry.foxglove_live import FoxgloveSink

        self.ep = endpoint(free_port())
        conf = loopback_conf(listen=[self.ep])
        conf.insert_json5("timestamping/enabled", "true")
        opts = build_ros2_options({"enabled": True})
        self.log, self.ros_log = tmp / "serve.mcap", tmp / "serve.ros2.mcap"
        self.fox = FoxgloveSink(0)
        self.map = load_map("room")

        def open_robot() -> Robot:
            robot = Robot("sim://", lockstep=False, connect_timeout_s=5.0,
                          transport_options={"world_map": self.map, "start": (-1.0, 0.0, 0.0)})
            robot.connect()
            return robot

        super().__init__(RobotService(open_robot, ServiceOptions(), zenoh_session=lambda: zenoh.open(conf),
                                      log_path=str(self.log), extra_sinks=[self.fox],
                                      extensions=[ros2_extension(opts),
                                                  ros2_log_extension(str(self.ros_log), opts)]),
                         name="test-serve-map", ready_s=20.0, stop_s=15.0)


@pytest.fixture()
def served(tmp_path):
    svc = MapService(tmp_path)
    try:
        yield svc
    finally:
        svc.stop()


def _payloads(col: Collector, stream: str) -> list[bytes]:
    with col._lock:
        return [d for k, _, d in col.samples if k == BASE + stream]


def test_sonar_bumpers_map_and_map_to_odom_everywhere_the_same(served):
    svc = served
    zs = client(svc.ep)
    ros = ros_session(svc.ep)
    try:
        col = Collector(zs, BASE + "**")
        ros_topics = {name: Topic(ros, name, t) for name, t in (
            (f"/{RID}/sonar", CLOUD), ("/tf", TF), ("/diagnostics", DIAG))}
        assert wait_until(lambda: len(_payloads(col, "state/map_tf")) >= 5, 15), "no map -> odom on Zenoh"
        # drive a little curve, so that map -> odom is checked away from the start
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            ask(zs, BASE + "cmd/vel", {"v": 0.25, "w": 0.4})
            time.sleep(0.1)
        ask(zs, BASE + "cmd/stop", {})
        time.sleep(1.0)  # at rest: the last records and the emulator agree
        # a late joiner: the map is a Zenoh queryable (it was published once, at the start)
        replies = [r.ok for r in zs.get(BASE + "viz/map", timeout=3.0) if r.ok is not None]
        assert len(replies) == 1 and str(replies[0].encoding) == "application/json;foxglove.SceneUpdate"
        zen_map = replies[0].payload.to_bytes()
        pts_reply = [r.ok for r in zs.get(BASE + "viz/map_points", timeout=3.0) if r.ok is not None]
        assert len(pts_reply) == 1
        # ... and a Foxglove viewer connecting now gets it on subscribing
        want = {BASE + s for s in ("viz/map", "viz/map_points", "state/sonar", "viz/sonar", "state/map_tf",
                                   "viz/bumpers")}
        _, adv, fox = collect(svc.fox.port, lambda t: t in want, lambda g: want <= set(g), timeout=20)
        assert want <= set(fox), set(fox)
        assert adv[BASE + "viz/sonar"]["schemaName"] == "foxglove.PointCloud"
        assert fox[BASE + "viz/map"][0][1] == zen_map
        emu = svc.service.robot.endpoint.server.robot(0)
        with emu.lock:
            truth = emu.firmware.truth
        # ROS 2: the graph lists /map (latched) and the sonar; a late joiner gets the grid
        ents = {e.topic: e for e in graph(ros, want=12) if e.kind == "MP"}
        assert (ents["/map"].type, ents["/map"].qos) == (GRID, ":1:,1:,:,:,,")
        assert (ents[f"/{RID}/sonar"].type, ents[f"/{RID}/sonar"].qos) == (CLOUD, "2::,5:,:,:,,")
        assert ents["/map"].hash == TS.hash_rihs01(GRID)
        import zenoh.ext as zext

        late: list = []
        adv_sub = zext.declare_advanced_subscriber(
            ros, f"0/map/{'nav_msgs::msg::dds_::OccupancyGrid_'}/*", lambda s: late.append(s),
            history=zext.HistoryConfig(detect_late_publishers=True),
            recovery=zext.RecoveryConfig(heartbeat=True), subscriber_detection=True)
        try:
            assert wait_until(lambda: len(late) >= 1, 8.0), "a late joiner got no /map"
            grid = TS.deserialize_cdr(late[0].payload.to_bytes(), GRID)
        finally:
            adv_sub.undeclare()
        res = grid.info.resolution
        assert grid.header.frame_id == "map" and res == pytest.approx(svc.map.resolution_m)

        def cell(x, y):
            o = grid.info.origin.position
            return grid.data[int((y - o.y) // res) * grid.info.width + int((x - o.x) // res)]

        assert cell(3.0, 0.01) == 100 and cell(0.0, 0.0) == 0  # the far wall; the middle of the room
        for t in ros_topics.values():
            assert not t.errors, t.errors
        cloud = ros_topics[f"/{RID}/sonar"].last().msg
        assert cloud.header.frame_id == "sonar_frame" and cloud.width == 16 and cloud.point_step == 12
        map_tfs = [s.msg.transforms[0] for s in ros_topics["/tf"].all()
                   if s.msg.transforms[0].header.frame_id == "map"]
        assert map_tfs and map_tfs[-1].child_frame_id == "odom"
        status = {s.name.split(": ")[1]: s for s in ros_topics["/diagnostics"].last().msg.status}
        assert status["bumpers"].level == 0 and status["bumpers"].message == "released"
    finally:
        zs.close()
        ros.close()
    svc.stop()
    # the MCAP log: the same bytes as Zenoh and Foxglove carried
    logged: dict[str, list[bytes]] = {}
    for m in iter_log(svc.log):
        logged.setdefault(m.topic, []).append(m.data)
    assert logged[BASE + "viz/map"] == [zen_map] and len(logged[BASE + "viz/map_points"]) == 1
    for stream in ("state/sonar", "viz/sonar", "state/map_tf"):
        seen = set(logged[BASE + stream])
        assert all(d in seen for d in _payloads(col, stream)), stream
        assert all(d in seen for _, d in fox[BASE + stream]), stream
    # map -> odom composed with the odometry is the emulator's truth (the robot at rest)
    tf = json.loads(logged[BASE + "state/map_tf"][-1])["transforms"][0]
    odom = json.loads(logged[BASE + "state/odom"][-1])["pose"]
    q = tf["rotation"]
    pose = compose((tf["translation"]["x"], tf["translation"]["y"], 2 * math.atan2(q["z"], q["w"])),
                   (odom["x"], odom["y"], odom["theta"]))
    assert math.hypot(pose[0] - truth[0], pose[1] - truth[1]) < 0.005
    assert abs(math.remainder(pose[2] - truth[2], math.tau)) < math.radians(0.5)
    assert math.hypot(truth[0] + 1.0, truth[1]) > 0.2  # it did move
    sonar = json.loads(logged[BASE + "state/sonar"][-1])
    assert len(sonar["readings"]) == 16 and all(d["age_s"] == 0.0 for d in sonar["readings"])
    # the ROS 2 log holds the same topics
    from mcap.reader import make_reader

    with open(svc.ros_log, "rb") as f:
        topics = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    assert {"/map", f"/{RID}/sonar", "/tf"} <= set(topics)
