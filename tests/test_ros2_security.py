"""The secured profile (configs/zenoh/secured.json5) with `serve --ros2`: everyone who logged in
sees the ROS 2 graph and reads the topics (also the transient-local history of /tf_static); only
the operator drives through cmd_vel, a viewer's Twist samples never reach the service."""

from __future__ import annotations

import time

import pytest
import zenoh
import zenoh.ext as zext
from helpers_ros2 import TS, Ros2Service, Topic, TwistPublisher, graph, wait_until
from helpers_serve import Emulator, endpoint, free_port, loopback_conf

from patrolbot.paths import bundled_dir
from patrolbot.protocol.commands import Cmd

SECURED = str(bundled_dir() / "zenoh" / "secured.json5")
USERS = bundled_dir() / "zenoh" / "users.txt"
NS = "/emu0001"


def login(ep: str, user: str) -> zenoh.Session:
    passwords = dict(line.split(":", 1) for line in USERS.read_text().split())
    return zenoh.open(loopback_conf(connect=[ep], mode="client", extra={
        "transport/auth/usrpwd/user": user, "transport/auth/usrpwd/password": passwords[user]}))


@pytest.fixture()
def secured():
    ep = endpoint(free_port())
    conf = loopback_conf(listen=[ep], config_file=SECURED,
                         extra={"transport/auth/usrpwd/dictionary_file": str(USERS)})
    emu = Emulator()
    svc = Ros2Service(emu.url, zconf=conf)
    try:
        yield ep, emu, svc
    finally:
        svc.stop()
        emu.stop()


@pytest.mark.slow
def test_viewer_reads_ros2_topics_but_cannot_drive_operator_can(secured):
    ep, emu, svc = secured
    viewer, operator = login(ep, "viewer"), login(ep, "operator")
    try:
        ents = graph(viewer, want=10)
        assert {(e.namespace, e.node) for e in ents if e.kind == "NN"} == {(NS, "patrolbot")}
        odom = Topic(viewer, f"{NS}/odom", "nav_msgs/msg/Odometry")
        diag = Topic(viewer, "/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        assert wait_until(lambda: len(odom) >= 5 and len(diag) >= 1, 10.0), "the viewer reads no ROS 2 topic"
        late: list = []
        adv = zext.declare_advanced_subscriber(
            viewer, "0/tf_static/tf2_msgs::msg::dds_::TFMessage_/*", lambda s: late.append(s),
            history=zext.HistoryConfig(detect_late_publishers=True),
            recovery=zext.RecoveryConfig(heartbeat=True), subscriber_detection=True)
        assert wait_until(lambda: len(late) == 1, 5.0), "no /tf_static history for the viewer"
        adv.undeclare()
        msg = TS.deserialize_cdr(late[0].payload.to_bytes(), "tf2_msgs/msg/TFMessage")
        assert msg.transforms[0].child_frame_id == "base_footprint"
        t0 = time.monotonic()
        as_viewer = TwistPublisher(viewer, f"{NS}/cmd_vel")
        for _ in range(15):
            as_viewer.send(0.3)
            time.sleep(0.1)
        time.sleep(0.3)
        assert svc.node.cmd.received == 0 and svc.service.counters.received == 0, "a viewer's cmd_vel got in"
        assert emu.link.motion(since=t0) == [] and emu.speed() == (0.0, 0.0)
        as_operator = TwistPublisher(operator, f"{NS}/cmd_vel")
        for _ in range(10):
            as_operator.send(0.3)
            time.sleep(0.1)
        assert wait_until(lambda: emu.speed()[0] > 0.2, 2.0), "the operator's cmd_vel did not move the robot"
        assert svc.node.cmd.accepted >= 10 and svc.node.cmd.received == svc.node.cmd.accepted
        assert wait_until(lambda: any(s.value == 0 for s in emu.link.commands(Cmd.VEL, since=t0)), 3.0)
    finally:
        viewer.close()
        operator.close()
