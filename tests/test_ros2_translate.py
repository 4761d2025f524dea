"""Records -> ROS 2 messages (pure): values, units, frames, and what is published when."""

from __future__ import annotations

import math

import pytest
from helpers_extras import require

require("ros2")

from patrolbot.ros2 import messages as m  # noqa: E402
from patrolbot.ros2.options import build_ros2_options  # noqa: E402
from patrolbot.ros2.translate import DRIVER, TRACKING, TRUTH, Translator, endpoints_for_streams  # noqa: E402
from patrolbot.telemetry import records as rec  # noqa: E402

RID = "emu0001"
T0 = 1_700_000_000_000_000_000


def record(stream, payload, t=T0):
    return rec.make_record(RID, stream, payload, t)


def translator(**opts):
    return Translator(build_ros2_options({"enabled": True, **opts}), RID, endpoints=DRIVER + TRACKING + TRUTH)


def one(outs, ep):
    got = [msg for e, msg in outs if e == ep]
    assert len(got) == 1, outs
    return got[0]


def test_odometry_tf_and_static_frames():
    tr = translator()
    odom = one(tr.feed(record("state/odom", rec.odometry(T0 + 5, 1.5, -0.25, 2.0, 0.3, -0.2))), "odom")
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert (odom.header.stamp.sec, odom.header.stamp.nanosec) == (1_700_000_000, 5)
    assert (odom.pose.pose.position.x, odom.pose.pose.position.y) == (1.5, -0.25)
    assert m.quaternion_yaw(odom.pose.pose.orientation) == pytest.approx(2.0)
    assert (odom.twist.twist.linear.x, odom.twist.twist.angular.z) == (0.3, -0.2)
    assert list(odom.pose.covariance[::7]) == [1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2]
    tf = one(tr.feed(record("state/tf", rec.transforms(T0, 1.5, -0.25, -3.0))), "tf").transforms
    assert len(tf) == 1 and (tf[0].header.frame_id, tf[0].child_frame_id) == ("odom", "base_link")
    assert m.quaternion_yaw(tf[0].transform.rotation) == pytest.approx(-3.0)
    static = one(tr.static_messages(T0), "tf_static").transforms
    # the sonar cloud's frame (RosAria's sonar_frame) is the robot's: an identity transform
    assert [(s.header.frame_id, s.child_frame_id) for s in static] == [("base_link", "base_footprint"),
                                                                        ("base_link", "sonar_frame")]
    tr2 = translator(odom_frame="pb/odom", base_frame="pb/base_link",
                     static_transforms=[{"parent": "pb/base_link", "child": "pb/laser", "x": 0.2,
                                         "yaw_deg": 90}])
    tf = one(tr2.feed(record("state/tf", rec.transforms(T0, 0, 0, 0))), "tf").transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("pb/odom", "pb/base_link")
    s = one(tr2.static_messages(T0), "tf_static").transforms[0]
    assert s.transform.translation.x == 0.2
    assert m.quaternion_yaw(s.transform.rotation) == pytest.approx(math.pi / 2)


def test_joint_states_from_encoder_ticks_or_integrated_speeds():
    tr = translator()
    info = rec.info(T0, RID, {"ticks_mm": 100, "serial": "EMU0001"}, {"physical": {"wheel_radius_m": 0.1}})
    assert tr.feed(record("state/info", info)) == []
    js = one(tr.feed(record("state/wheels", rec.wheels(T0, 0.2, -0.1, 10000, -5000))), "joint_states")
    assert list(js.name) == ["left_wheel_joint", "right_wheel_joint"]
    assert list(js.velocity) == pytest.approx([2.0, -1.0])  # m/s / 0.1 m
    assert list(js.position) == pytest.approx([1.0, -0.5])  # 10000 ticks = 100 mm = 1 rad at 0.1 m
    tr = translator()  # no ticks: integrated, bundled radius 0.095 m
    tr.feed(record("state/wheels", rec.wheels(T0, 0.095, 0.0)))
    js = one(tr.feed(record("state/wheels", rec.wheels(T0 + 500_000_000, 0.095, 0.0), T0 + 500_000_000)),
             "joint_states")
    assert list(js.position) == pytest.approx([0.5, 0.0])


def test_battery_state_units_and_unknowns():
    tr = translator()
    b = one(tr.feed(record("state/battery", rec.battery(T0, 12.7, 87, 0))), "battery_state")
    assert b.voltage == pytest.approx(12.7) and b.percentage == pytest.approx(0.87)
    assert b.power_supply_status == m.BatteryState.POWER_SUPPLY_STATUS_DISCHARGING and b.present
    assert math.isnan(b.current) and math.isnan(b.charge) and math.isnan(b.temperature)
    b = one(tr.feed(record("state/battery", rec.battery(T0, 13.1, None, 3))), "battery_state")
    assert math.isnan(b.percentage) and b.power_supply_status == m.BatteryState.POWER_SUPPLY_STATUS_FULL
    b = one(tr.feed(record("state/battery", rec.battery(T0, 13.1))), "battery_state")
    assert b.power_supply_status == m.BatteryState.POWER_SUPPLY_STATUS_UNKNOWN


def _diag(tr, t, state="connected", flags=0x0001, stall=False, volts=12.0):
    tr.feed(record("state/sip", rec.sip(t, 0x32, {"flags": flags}, b"\x32"), t))
    tr.feed(record("state/wheels", rec.wheels(t, 0.0, 0.0, left_stall=stall), t))
    tr.feed(record("state/battery", rec.battery(t, volts), t))
    return tr.feed(record("state/link", rec.link(t, state, {"sip_rate_hz": 10.0, "reconnects": 0}), t))


def test_diagnostics_levels_and_rate():
    tr = translator(diagnostics_period_s=1.0)
    info = rec.info(T0, RID, {"serial": "EMU0001"}, {"firmware": {"battery_low_v": 11.5}})
    tr.feed(record("state/info", info))
    arr = one(_diag(tr, T0), "diagnostics")
    st = {s.name: s for s in arr.status}
    assert set(st) == {f"emu0001/patrolbot: {k}" for k in ("link", "motors", "e-stop", "bumpers", "wheels",
                                                          "battery")}
    assert all(s.level == m.OK and s.hardware_id == "EMU0001" for s in st.values())
    assert {kv.key: kv.value for kv in st["emu0001/patrolbot: link"].values}["sip_rate_hz"] == "10"
    assert _diag(tr, T0 + 500_000_000) == []  # at most once per diagnostics_period_s (record time)
    arr = one(_diag(tr, T0 + 1_000_000_000, flags=0x0020, stall=True, volts=11.0), "diagnostics")
    st = {s.name.split(": ")[1]: s for s in arr.status}
    assert st["motors"].level == m.WARN and st["motors"].message == "disabled"
    assert st["e-stop"].level == m.ERROR and st["e-stop"].message == "pressed"
    assert st["wheels"].level == m.ERROR and "left" in st["wheels"].message
    assert st["battery"].level == m.WARN and "low" in st["battery"].message
    arr = one(_diag(tr, T0 + 2_000_000_000, state="lost"), "diagnostics")
    st = {s.name.split(": ")[1]: s for s in arr.status}
    assert st["link"].level == m.ERROR and st["motors"].level == m.STALE


def test_reference_path_tracking_error_and_reference_frame():
    tr = translator(path_period_s=1.0)
    outs = []
    for k in range(30):  # 2.5 s along x at 0.6 m/s, then 0.5 s at rest (kept once)
        t = T0 + k * 100_000_000
        x = min(k, 24) * 0.06
        outs.append(tr.feed(record("control/reference", rec.reference(t, k * 0.1, x, 0.0, 0.0, 0.2, 0.0), t)))
    assert [e for e, _ in outs[0]] == ["tf"]  # a period in (a plan sent on the first cycle comes first)
    first = one(outs[10], "reference_path")
    assert first.header.frame_id == "odom" and len(first.poses) == 11
    paths = [one(o, "reference_path") for o in outs if any(e == "reference_path" for e, _ in o)]
    assert len(paths) == 2  # t = 1, 2 s
    assert len(paths[-1].poses) == 21 and paths[-1].poses[-1].pose.position.x == pytest.approx(1.2)
    tf = one(outs[3], "tf").transforms[0]
    assert (tf.header.frame_id, tf.child_frame_id) == ("odom", "reference")
    end = one(tr.feed(record("control/summary", rec.run_summary(T0 + 3_000_000_000, {}))), "reference_path")
    assert len(end.poses) == 26 and end.poses[0].header.frame_id == "odom"  # 25 kept + the latest
    assert end.poses[-1].pose.position.x == pytest.approx(1.44)
    assert end.poses[-1].header.stamp.nanosec == 900_000_000  # t = 2.9 s, not kept (at rest)
    # a new run (trajectory time starts again) starts a new path
    tr.feed(record("control/reference", rec.reference(T0, 0.0, 5.0, 5.0, 0.0, 0.0, 0.0)))
    t1 = T0 + 1_000_000_000
    again = one(tr.feed(record("control/reference", rec.reference(t1, 1.0, 5.0, 5.0, 0.0, 0.0, 0.0), t1)),
                "reference_path")
    assert [q.pose.position.x for q in again.poses] == [5.0, 5.0]  # the one kept + the latest
    err = one(tr.feed(record("control/error", rec.tracking_error(T0, 0.3, -0.2, 0.1))), "tracking_error")
    assert err.header.frame_id == "reference"
    assert (err.pose.position.x, err.pose.position.y) == (0.3, -0.2)
    assert m.quaternion_yaw(err.pose.orientation) == pytest.approx(0.1)


def test_reference_path_is_the_whole_plan_once_the_scene_sends_it():
    tr = translator(odom_frame="pb/odom")
    plan = rec.poses_in_frame(T0, [rec.pose3d(0.0, 0.0, 0.0), rec.pose3d(1.0, 0.5, 0.4),
                                   rec.pose3d(2.0, 1.0, -0.3)])
    before = tr.feed(record("control/reference", rec.reference(T0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.0)))
    assert [e for e, _ in before] == ["tf"]  # the run's first cycle: its plan follows
    path = one(tr.feed(record("viz/reference_path", plan)), "reference_path")
    assert path.header.frame_id == "pb/odom" and len(path.poses) == 3
    assert [(q.pose.position.x, q.pose.position.y) for q in path.poses] == [(0, 0), (1.0, 0.5), (2.0, 1.0)]
    assert m.quaternion_yaw(path.poses[2].pose.orientation) == pytest.approx(-0.3)
    # from now on the control cycles move the reference frame only; the plan is the path
    for k in range(1, 30):
        t = T0 + k * 100_000_000
        ref = rec.reference(t, k * 0.1, 0.06 * k, 0.0, 0.0, 0.2, 0.0)
        outs = tr.feed(record("control/reference", ref, t))
        assert [e for e, _ in outs] == ["tf"]
    assert tr.feed(record("control/summary", rec.run_summary(T0 + 3_000_000_000, {}))) == []


def test_ground_truth_frame_and_what_is_not_published():
    tr = Translator(build_ros2_options({"enabled": True}), RID, endpoints=TRUTH, truth_frame="world")
    gt = one(tr.feed(record("sim/truth", rec.sim_truth(T0, 12.5, 1.0, 2.0, 0.5, 0.2, 0.1))), "ground_truth")
    assert (gt.header.frame_id, gt.child_frame_id) == ("world", "base_link")
    assert gt.pose.pose.position.y == 2.0 and gt.twist.twist.angular.z == 0.1
    assert tr.feed(record("state/odom", rec.odometry(T0, 0, 0, 0, 0, 0))) == []  # not an endpoint here
    assert tr.static_messages(T0) == []
    assert translator().feed(record("log", rec.log(T0, "INFO", "x"))) == []
    assert endpoints_for_streams(["state/odom", "state/tf", "log", "control/error"]) == \
        ["odom", "tf", "tf_static", "tracking_error"]


@pytest.mark.parametrize("model", ["p3dx-sh", "amigo-sh", "powerbot-sh"])
def test_the_models_footprint_and_name_from_state_info(model):
    """state/info -> the model's footprint polygon (latched, base_link, m) and a `robot` status in
    the diagnostics with its name, subclass and parameter file; the joint_states' wheel radius."""
    import dataclasses

    from patrolbot.params import load_robot_params

    p = load_robot_params(model)
    tr = translator()
    info = rec.info(T0, RID, {"serial": "EMU0001", "ticks_mm": 128}, dataclasses.asdict(p))
    foot = one(tr.feed(record("state/info", info)), "footprint")
    assert foot.header.frame_id == "base_link"
    assert all(abs(q.x - x) < 1e-6 and abs(q.y - y) < 1e-6
               for q, (x, y) in zip(foot.polygon.points, p.body.polygon_m, strict=True))
    assert tr.wheel_radius_m == p.physical.wheel_radius_m
    status = {s.name.split(": ")[1]: s for s in tr.diagnostics({"state": "connected", "counters": {}})}
    robot = {kv.key: kv.value for kv in status["robot"].values}
    assert status["robot"].message == f"{p.identity.name} ({model})"
    assert robot["subclass"] == model and robot["parameter_file"].endswith(f"{model}.yaml")
