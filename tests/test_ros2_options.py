"""The `ros2:` options: built strictly from a mapping (a YAML section), bounded, with defaults."""

from __future__ import annotations

import pytest

from patrolbot.config import load_yaml
from patrolbot.errors import ConfigError
from patrolbot.ros2.options import Ros2Options, StaticTransform, build_ros2_options

SNIPPET = """\
robot: /dev/patrolbot
ros2:
  enabled: true
  domain: 7
  namespace: lab/pb1
  cmd_vel_type: twist_stamped
  odom_frame: pb1/odom
  base_frame: pb1/base_link
  diagnostics_period_s: 2
  static_transforms:
    - {parent: pb1/base_link, child: pb1/laser, x: 0.12, z: 0.3, yaw_deg: 180}
    - {parent: pb1/base_link, child: pb1/base_footprint}
"""


def test_builder_on_a_yaml_section(tmp_path):
    f = tmp_path / "serve.yaml"
    f.write_text(SNIPPET)
    o = build_ros2_options(load_yaml(f)["ros2"], f"{f}: ros2")
    assert o.enabled and o.domain == 7 and o.resolved_domain() == 7
    assert o.namespace == "/lab/pb1" and o.namespace_for("emu0001") == "/lab/pb1"
    assert o.cmd_vel_type == "twist_stamped" and o.diagnostics_period_s == 2.0
    assert o.static_transforms == (StaticTransform("pb1/base_link", "pb1/laser", 0.12, 0.0, 0.3, 180.0),
                                   StaticTransform("pb1/base_link", "pb1/base_footprint"))
    assert o.node_name == "patrolbot" and o.odom_frame == "pb1/odom"


def test_defaults(monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    o = build_ros2_options(None)
    assert o == Ros2Options() and not o.enabled
    assert o.resolved_domain() == 0 and o.namespace_for("emu0001") == "/emu0001"
    assert o.cmd_vel_type == "twist" and (o.odom_frame, o.base_frame) == ("odom", "base_link")
    assert o.static_transforms == (StaticTransform("base_link", "base_footprint"),)
    monkeypatch.setenv("ROS_DOMAIN_ID", "12")
    assert o.resolved_domain() == 12
    monkeypatch.setenv("ROS_DOMAIN_ID", "nope")
    with pytest.raises(ConfigError, match="ROS_DOMAIN_ID"):
        o.resolved_domain()


@pytest.mark.parametrize(("data", "message"), [
    ({"domian": 1}, "unknown key 'domian'"),
    ({"domain": 233}, "domain: 233 is above the maximum 232"),
    ({"domain": -1}, "domain: -1 is below the minimum 0"),
    ({"domain": "0"}, "domain: expected an integer"),
    ({"enabled": "yes"}, "enabled: expected true or false"),
    ({"cmd_vel_type": "twist_stampd"}, "cmd_vel_type: expected one of"),
    ({"namespace": "1robot"}, "namespace"),
    ({"node_name": "patrol-bot"}, "node_name"),
    ({"odom_frame": "/odom"}, "odom_frame"),
    ({"odom_frame": "base_link"}, "both 'base_link'"),
    ({"diagnostics_period_s": 0}, "diagnostics_period_s: 0.0 s is below the minimum 0.1 s"),
    ({"pose_covariance": [1, 1, 1]}, "pose_covariance: expected a list of 6 items"),
    ({"pose_covariance": [1, 1, 1, 1, 1, -1]}, "below the minimum"),
    ({"wheel_joints": ["a", "a"]}, "wheel_joints"),
    ({"static_transforms": [{"parent": "base_link"}]}, "child: required key is missing"),
    ({"static_transforms": [{"parent": "a", "child": "b", "x": 1e3}]}, "x: 1000.0 m is above the maximum"),
    ({"static_transforms": [{"parent": "a", "child": "a"}]}, "parent and child are the same"),
    ([1, 2], "expected a mapping"),
])
def test_bad_values_are_config_errors_naming_the_key(data, message):
    with pytest.raises(ConfigError) as exc:
        build_ros2_options(data, "serve.yaml: ros2")
    assert str(exc.value).startswith("serve.yaml: ros2") and message in str(exc.value)


def test_the_ros2_zenoh_profile_has_the_rmw_zenoh_session_shape():
    import json

    from patrolbot.telemetry.zenoh_config import zenoh_config

    c = zenoh_config("ros2")
    get = lambda k: json.loads(c.get_json(k))  # noqa: E731
    assert get("mode") == "peer" and get("connect/endpoints") == ["tcp/localhost:7447"]
    assert get("listen/endpoints") == ["tcp/localhost:0"]  # 7447 belongs to rmw_zenohd
    assert get("scouting/multicast/enabled") is False and get("scouting/gossip/enabled") is True
    assert get("timestamping/enabled") is True
