"""`serve --ros2` seen from the wire only: a stand-in ROS 2 process (tests/helpers_ros2.py) lists the
graph from liveliness tokens, subscribes with a wildcard type hash, checks attachments and CDR
against the emulator's state, and drives the robot through cmd_vel. Real sessions on loopback."""

from __future__ import annotations

import math
import time

import pytest
from helpers_ros2 import TS, Emulator, Ros2Service, Topic, TwistPublisher, graph, ros_session, wait_until

from patrolbot.protocol.commands import Cmd

RID = "emu0001"
NS = f"/{RID}"
ODOM, TF, JS = "nav_msgs/msg/Odometry", "tf2_msgs/msg/TFMessage", "sensor_msgs/msg/JointState"
BATT, DIAG = "sensor_msgs/msg/BatteryState", "diagnostic_msgs/msg/DiagnosticArray"
PUBLISHED = {  # topic -> (type, QoS in the token)
    f"{NS}/odom": (ODOM, "::,10:,:,:,,"),
    "/tf": (TF, "::,100:,:,:,,"),
    "/tf_static": (TF, ":1:,1:,:,:,,"),
    f"{NS}/battery_state": (BATT, "2::,5:,:,:,,"),
    f"{NS}/joint_states": (JS, "2::,5:,:,:,,"),
    "/diagnostics": (DIAG, "::,10:,:,:,,"),
    f"{NS}/footprint": ("geometry_msgs/msg/PolygonStamped", ":1:,1:,:,:,,"),
    f"{NS}/reference_path": ("nav_msgs/msg/Path", ":1:,1:,:,:,,"),
    f"{NS}/tracking_error": ("geometry_msgs/msg/PoseStamped", "::,10:,:,:,,"),
    f"{NS}/sonar": ("sensor_msgs/msg/PointCloud2", "2::,5:,:,:,,"),  # SensorDataQoS, as RosAria's sonar
}


@pytest.fixture()
def rig():
    emu = Emulator()
    svc = Ros2Service(emu.url)
    ros = ros_session(svc.ep)
    try:
        yield emu, svc, ros
    finally:
        ros.close()
        svc.stop()
        emu.stop()


def test_graph_lists_the_node_and_its_entities_as_rmw_zenoh_does(rig):
    emu, svc, ros = rig
    ents = graph(ros, want=1 + len(PUBLISHED) + 1)
    nodes = [e for e in ents if e.kind == "NN"]
    assert [(e.namespace, e.node, e.enclave) for e in nodes] == [(NS, "patrolbot", "/")]
    node = nodes[0]
    assert node.zid == str(svc.service.session.zid()) and node.eid == node.nid
    mine = [e for e in ents if e.kind != "NN"]
    assert all((e.zid, e.nid, e.namespace, e.node) == (node.zid, node.nid, NS, "patrolbot") for e in mine)
    assert len({e.eid for e in ents}) == len(ents)  # one id counter for node and entities
    pubs = {e.topic: (e.type, e.qos) for e in mine if e.kind == "MP"}
    assert pubs == PUBLISHED
    subs = [(e.topic, e.type, e.qos) for e in mine if e.kind == "MS"]
    assert subs == [(f"{NS}/cmd_vel", "geometry_msgs/msg/Twist", "::,10:,:,:,,")]
    for e in mine:  # the hash a ROS 2 process with its own message definitions would compute
        assert e.hash == TS.hash_rihs01(e.type), e.token
    # the graph cleans itself up when the service ends
    svc.stop()
    assert wait_until(lambda: not [e for e in graph(ros, timeout=1.0, want=0) if e.zid == node.zid], 5.0)


@pytest.mark.slow
def test_samples_carry_rmw_attachments_and_the_emulator_state(rig):
    emu, svc, ros = rig
    topics = {name: Topic(ros, name, t) for name, t in (
        (f"{NS}/odom", ODOM), ("/tf", TF), (f"{NS}/joint_states", JS), (f"{NS}/battery_state", BATT),
        ("/diagnostics", DIAG))}
    odom = topics[f"{NS}/odom"]
    assert wait_until(lambda: len(odom) >= 1, 10.0), "no odom sample"
    teleop = TwistPublisher(ros, f"{NS}/cmd_vel")
    t_end = time.monotonic() + 2.0
    while time.monotonic() < t_end:  # drive a curve, then let the watchdog stop the robot
        teleop.send(0.3, 0.4)
        time.sleep(0.1)
    assert wait_until(lambda: emu.speed() == (0.0, 0.0), 3.0), "the robot did not come to rest"
    time.sleep(0.5)
    for t in topics.values():
        assert not t.errors, t.errors
    # attachments: per-publisher sequence numbers +1, source time in ns, the GID of the MP token
    tokens = {e.topic: e for e in graph(ros, want=10) if e.kind == "MP"}
    for name, t in topics.items():
        samples = t.all()
        assert len(samples) >= (1 if name == "/diagnostics" else 20), (name, len(samples))
        seqs = [s.seq for s in samples]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), name
        assert all(s.gid == tokens[name].gid for s in samples), name
        assert all(0 <= s.received_ns - s.source_ns < 1_000_000_000 for s in samples), name
        assert all(s.raw[:4] == b"\x00\x01\x00\x00" for s in samples), name  # CDR little-endian
        assert samples[0].key.endswith(TS.hash_rihs01(t.type)), name
    # values: REP 103 units and REP 105 frames, equal to the emulator's own state
    with emu.emu.lock:
        fw = emu.emu.firmware
        ox, oy, oth = fw.odometry
        ticks = fw.encoder_ticks
        volts, soc, motors = fw.battery_v, fw.state_of_charge, fw.motors_enabled
    last = odom.last().msg
    assert (last.header.frame_id, last.child_frame_id) == ("odom", "base_link")
    p = last.pose.pose.position
    assert math.hypot(p.x - ox, p.y - oy) < 0.005 and math.hypot(ox, oy) > 0.3
    q = last.pose.pose.orientation
    assert abs(math.remainder(2 * math.atan2(q.z, q.w) - oth, math.tau)) < math.radians(0.5)
    twists = [(s.msg.twist.twist.linear.x, s.msg.twist.twist.angular.z) for s in odom.all()]
    assert any(abs(v - 0.3) < 0.01 and abs(w - 0.4) < 0.01 for v, w in twists), twists  # m/s, rad/s
    tf = topics["/tf"].last().msg.transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("odom", "base_link")
    assert abs(tf.transform.translation.x - ox) < 0.005
    js = topics[f"{NS}/joint_states"].last().msg
    per_rad = 134 * 1000 * 0.095  # ticks per radian of wheel: TicksMM and the wheel radius
    assert list(js.name) == ["left_wheel_joint", "right_wheel_joint"]
    assert js.position[0] == pytest.approx(ticks[0] / per_rad, abs=0.05)
    assert js.position[1] == pytest.approx(ticks[1] / per_rad, abs=0.05) and js.position[1] > js.position[0]
    batt = topics[f"{NS}/battery_state"].last().msg
    assert batt.voltage == pytest.approx(volts, abs=0.06)
    assert batt.percentage == pytest.approx(soc / 100, abs=0.011)
    assert math.isnan(batt.current) and batt.present
    status = {s.name.split(": ")[1]: s for s in topics["/diagnostics"].last().msg.status}
    assert status["link"].level == 0 and status["link"].message == "connected"
    assert status["motors"].level == (0 if motors else 1) and status["e-stop"].level == 0
    values = {kv.key: kv.value for kv in status["cmd_vel"].values}
    assert int(values["accepted"]) >= 15 and values["refused"] == "0" and values["publishers"] == "1"
    robot = {kv.key: kv.value for kv in status["robot"].values}  # the model and its parameter file
    assert status["robot"].message == "PatrolBot (patrolbot-sh)" and robot["subclass"] == "patrolbot-sh"
    assert robot["parameter_file"].endswith("patrolbot.yaml") and robot["body_mm"] == "510 x 425"
    # /tf_static: transient local, so a subscriber joining now still gets the one message
    import zenoh.ext as zext

    late: list = []
    key = f"0/tf_static/{'tf2_msgs::msg::dds_::TFMessage_'}/*"
    adv = zext.declare_advanced_subscriber(ros, key, lambda s: late.append(s),
                                           history=zext.HistoryConfig(detect_late_publishers=True),
                                           recovery=zext.RecoveryConfig(heartbeat=True),
                                           subscriber_detection=True)
    try:
        assert wait_until(lambda: len(late) >= 1, 5.0), "a late joiner got no /tf_static"
        s = late[0]
        msg = TS.deserialize_cdr(s.payload.to_bytes(), TF)
        frames = [(t.header.frame_id, t.child_frame_id) for t in msg.transforms]
        assert frames == [("base_link", "base_footprint"), ("base_link", "sonar_frame")]
        assert len(s.attachment.to_bytes()) == 33
    finally:
        adv.undeclare()
    # the model's footprint, latched too: the PatrolBot's octagon in base_link, m
    feet: list = []
    key = f"0/{NS.strip('/')}/footprint/geometry_msgs::msg::dds_::PolygonStamped_/*"
    adv = zext.declare_advanced_subscriber(ros, key, lambda s: feet.append(s),
                                           history=zext.HistoryConfig(detect_late_publishers=True),
                                           recovery=zext.RecoveryConfig(heartbeat=True),
                                           subscriber_detection=True)
    try:
        assert wait_until(lambda: len(feet) >= 1, 5.0), "a late joiner got no footprint"
        msg = TS.deserialize_cdr(feet[0].payload.to_bytes(), "geometry_msgs/msg/PolygonStamped")
        assert msg.header.frame_id == "base_link"
        pts = [(round(q.x, 4), round(q.y, 4)) for q in msg.polygon.points]
        assert len(pts) == 8 and (0.2605, 0.1085) in pts and (-0.1557, -0.2175) in pts
    finally:
        adv.undeclare()
    teleop.close()


@pytest.mark.slow
def test_cmd_vel_drives_the_robot_and_the_watchdog_stops_it(rig):
    emu, svc, ros = rig
    teleop = TwistPublisher(ros, f"{NS}/cmd_vel")
    assert wait_until(lambda: any(e.kind == "MS" for e in graph(ros, want=10)), 5.0)
    x0 = emu.truth()[0]
    t_end = time.monotonic() + 2.0
    while time.monotonic() < t_end:
        teleop.send(0.3, 0.0)
        t_last = time.monotonic()
        time.sleep(0.1)
    assert emu.speed()[0] > 0.25, "cmd_vel did not bring the robot to speed"
    assert emu.truth()[0] - x0 > 0.2
    # the samples stop: the service's watchdog sends VEL 0 after its 0.5 s timeout
    assert wait_until(lambda: any(s.value == 0 for s in emu.link.commands(Cmd.VEL, since=t_last)), 2.0)
    stop = next(s for s in emu.link.commands(Cmd.VEL, since=t_last) if s.value == 0)
    assert 0.4 <= stop.t - t_last <= 0.6, f"stopped {stop.t - t_last:.3f} s after the last cmd_vel"
    assert wait_until(lambda: abs(emu.speed()[0]) < 1e-3, 1.5)
    c = svc.service.counters
    assert c.watchdog_stops == 1 and c.accepted >= 18 and c.rejected == c.malformed == 0
    assert svc.node.cmd.accepted == c.accepted and svc.node.cmd.received == c.received
    teleop.close()


@pytest.mark.slow
def test_refused_cmd_vel_samples_are_counted_and_never_reach_the_robot(rig):
    emu, svc, ros = rig
    teleop = TwistPublisher(ros, f"{NS}/cmd_vel")
    assert wait_until(lambda: any(e.kind == "MS" for e in graph(ros, want=10)), 5.0)
    t0 = time.monotonic()
    good = teleop.cdr(0.3, 0.0)
    rejected = [(1.6, 0.0), (-2.0, 0.0), (0.0, math.radians(301))]  # beyond 1500 mm/s, 300 deg/s
    malformed = [dict(raw=good, attachment=None), dict(raw=good, attachment=b"\x01" * 20),
                 dict(raw=b"\x00\x01\x00\x00garbage"), dict(raw=b""), dict(raw=teleop.cdr(float("nan"), 0.0)),
                 dict(raw=teleop.cdr(0.1, float("inf")))]
    for v, w in rejected:
        teleop.send(v, w)
    for kw in malformed:
        teleop.send(0.0, **kw)
    assert wait_until(lambda: svc.node.cmd.received == len(rejected) + len(malformed), 5.0)
    time.sleep(0.3)
    n = svc.node.cmd
    assert (n.rejected, n.malformed, n.accepted) == (len(rejected), len(malformed), 0)
    c = svc.service.counters
    assert (c.rejected, c.malformed, c.accepted) == (len(rejected), len(malformed), 0)
    assert emu.link.motion(since=t0) == [] and emu.speed() == (0.0, 0.0)
    assert "beyond the limit" in svc.node.cmd.last_reason or "NaN" in svc.node.cmd.last_reason
    teleop.close()


@pytest.mark.slow
def test_twist_stamped_is_selectable():
    emu = Emulator()
    svc = Ros2Service(emu.url, {"cmd_vel_type": "twist_stamped"})
    ros = ros_session(svc.ep)
    try:
        subs = [e for e in graph(ros, want=10) if e.kind == "MS"]
        assert [(e.topic, e.type) for e in subs] == [(f"{NS}/cmd_vel", "geometry_msgs/msg/TwistStamped")]
        plain = TwistPublisher(ros, f"{NS}/cmd_vel")  # another type, another key: never matched
        stamped = TwistPublisher(ros, f"{NS}/cmd_vel", stamped=True)
        for _ in range(5):
            plain.send(0.3)
            time.sleep(0.1)
        assert svc.node.cmd.received == 0 and emu.speed() == (0.0, 0.0)
        for _ in range(10):
            stamped.send(0.3)
            time.sleep(0.1)
        assert wait_until(lambda: emu.speed()[0] > 0.2, 2.0), "TwistStamped did not move the robot"
        assert svc.node.cmd.accepted >= 10 and svc.node.cmd.malformed == 0
        plain.close()
        stamped.close()
    finally:
        ros.close()
        svc.stop()
        emu.stop()


@pytest.mark.slow
def test_domain_and_namespace_options():
    emu = Emulator()
    svc = Ros2Service(emu.url, {"domain": 5, "namespace": "/lab/pb1"})
    ros = ros_session(svc.ep)
    try:
        assert graph(ros, domain=0, timeout=1.0, want=0) == []
        ents = graph(ros, domain=5, want=10)
        assert {(e.namespace, e.node) for e in ents} == {("/lab/pb1", "patrolbot")}
        assert "/lab/pb1/odom" in {e.topic for e in ents}
        odom = Topic(ros, "/lab/pb1/odom", ODOM, domain=5)
        assert wait_until(lambda: len(odom) >= 3, 5.0)
        assert odom.last().key.startswith("5/lab/pb1/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_")
    finally:
        ros.close()
        svc.stop()
        emu.stop()
