"""rmw_zenoh wire names against the reference values of ../shared/docs/ros2-zenoh-notes.md (QoS
strings, example tokens and keys, the 33-byte attachment) and the RIHS01 type hashes."""

from __future__ import annotations

import pytest
from helpers_extras import needs

from patrolbot.ros2 import names as n

ZID = "765db1250cae00e8836120fcb0eb439b"  # the zid of the notes' examples (section 2)

# ros2-zenoh-notes.md section 4, "Hashes computed with rosbags 0.11.9", cross-checked there
NOTES_HASHES = {
    "nav_msgs/msg/Odometry": "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0",
    "geometry_msgs/msg/Twist": "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    "geometry_msgs/msg/TwistStamped":
        "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64",
    "tf2_msgs/msg/TFMessage": "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "sensor_msgs/msg/BatteryState": "RIHS01_4bee5dfce981c98faa6828b868307a0a73f992ed0789f374ee96c8f840e69741",
    "diagnostic_msgs/msg/DiagnosticArray":
        "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
    "sensor_msgs/msg/PointCloud2": "RIHS01_9198cabf7da3796ae6fe19c4cb3bdd3525492988c70522628af5daa124bae2b5",
}
# not in the notes: the values several independent rmw_zenoh-compatible code bases hard-code
# (found in the public code index); rosbags computes the same
OTHER_HASHES = {
    "sensor_msgs/msg/JointState": "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "nav_msgs/msg/Path": "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
    "geometry_msgs/msg/PoseStamped":
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
    # as published projects list it (one captured with `ros2 topic info -v` on a live ROS 2 graph)
    "rosgraph_msgs/msg/Clock": "RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564",
    # the footprint: as a C type table, a Go constant table and a Rust code generator each hard-code it
    "geometry_msgs/msg/PolygonStamped":
        "RIHS01_b7cf07932f1523d4b4088075945c1a0141f7cd21da87cc940fc61652e9138b46",
    # quoted from `ros2 topic info -v` of rviz subscribing /map, and hard-coded by several code bases
    "nav_msgs/msg/OccupancyGrid": "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
}


@pytest.mark.parametrize(("qos", "text"), [
    (n.QOS_DEFAULT, "::,10:,:,:,,"),  # rclcpp QoS(10)
    (n.Qos(depth=0), "::,:,:,:,,"),  # SystemDefaultsQoS: depth 0 -> 42 -> empty
    (n.QOS_SENSOR_DATA, "2::,5:,:,:,,"),
    (n.QOS_TF, "::,100:,:,:,,"),
    (n.QOS_LATCHED, ":1:,1:,:,:,,"),
    (n.QOS_CLOCK, "2::,1:,:,:,,"),  # rclcpp ClockQoS
    (n.Qos(history=n.KEEP_ALL, depth=0), "::2,:,:,:,,"),
    (n.Qos(depth=42), "::,:,:,:,,"),
    (n.Qos(depth=1, lifespan=(10, 0)), "::,1:,:10,0:,,"),
])
def test_qos_strings_are_the_notes_values(qos, text):
    assert qos.keyexpr() == text


def test_tokens_and_keys_reproduce_the_notes_examples():
    h = NOTES_HASHES["nav_msgs/msg/Odometry"]
    assert n.node_token(0, ZID, 0, "/patrolbot", "patrolbot_driver") == \
        f"@ros2_lv/0/{ZID}/0/0/NN/%/%patrolbot/patrolbot_driver"
    assert n.entity_token(0, ZID, 0, 1, "MP", "/patrolbot", "patrolbot_driver", "/patrolbot/odom",
                          "nav_msgs/msg/Odometry", h, n.QOS_DEFAULT) == (
        f"@ros2_lv/0/{ZID}/0/1/MP/%/%patrolbot/patrolbot_driver/%patrolbot%odom/"
        f"nav_msgs::msg::dds_::Odometry_/{h}/::,10:,:,:,,")
    tf = NOTES_HASHES["tf2_msgs/msg/TFMessage"]
    assert n.entity_token(0, ZID, 0, 3, "MP", "/patrolbot", "patrolbot_driver", "/tf_static",
                          "tf2_msgs/msg/TFMessage", tf, n.QOS_LATCHED) == (
        f"@ros2_lv/0/{ZID}/0/3/MP/%/%patrolbot/patrolbot_driver/%tf_static/tf2_msgs::msg::dds_::TFMessage_/"
        f"{tf}/:1:,1:,:,:,,")
    tw = NOTES_HASHES["geometry_msgs/msg/Twist"]
    assert n.entity_token(0, ZID, 0, 4, "MS", "/patrolbot", "patrolbot_driver", "/patrolbot/cmd_vel",
                          "geometry_msgs/msg/Twist", tw, n.QOS_DEFAULT).endswith(
        f"/0/4/MS/%/%patrolbot/patrolbot_driver/%patrolbot%cmd_vel/geometry_msgs::msg::dds_::Twist_/{tw}/"
        "::,10:,:,:,,")
    assert n.data_key(0, "/patrolbot/odom", "nav_msgs/msg/Odometry", h) == \
        f"0/patrolbot/odom/nav_msgs::msg::dds_::Odometry_/{h}"
    assert n.data_key(7, "/tf", "tf2_msgs/msg/TFMessage", tf) == f"7/tf/tf2_msgs::msg::dds_::TFMessage_/{tf}"
    with pytest.raises(ValueError):
        n.entity_token(0, ZID, 0, 1, "SS", "/", "x", "/y", "std_msgs/msg/String", "h", n.QOS_DEFAULT)


def test_attachment_layout_is_the_notes_example():
    g = bytes(range(16))
    raw = n.attachment(1, 1700000000123456789, g)
    assert raw.hex(" ") == ("01 00 00 00 00 00 00 00 15 cd 85 3d fe 9c 97 17 10 "
                            "00 01 02 03 04 05 06 07 08 09 0a 0b 0c 0d 0e 0f")
    assert n.parse_attachment(raw) == (1, 1700000000123456789, g)
    for bad in (None, raw[:-1], raw + b"\0", raw[:16] + b"\x0f" + raw[17:]):
        with pytest.raises(ValueError):
            n.parse_attachment(bad)


@needs("ros2")
def test_gid_is_xxh3_128_of_the_token_low_half_first():
    import xxhash

    tok = f"@ros2_lv/0/{ZID}/0/1/MP/%/%patrolbot/patrolbot_driver/%patrolbot%odom/x/y/::,10:,:,:,,"
    digest = xxhash.xxh3_128_intdigest(tok.encode())
    g = n.gid(tok)
    assert len(g) == 16 and g[:8] == (digest & (2**64 - 1)).to_bytes(8, "little")
    assert g[8:] == (digest >> 64).to_bytes(8, "little")
    assert n.gid(tok + "x") != g


def test_names_namespaces_and_mangling():
    assert n.normalize_namespace("emu0001") == "/emu0001"
    assert n.normalize_namespace("/lab/pb1/") == "/lab/pb1"
    assert n.normalize_namespace("") == n.normalize_namespace("/") == "/"
    for bad in ("1abc", "a//b", "a-b", "a b", "a__b"):
        with pytest.raises(ValueError):
            n.normalize_namespace(bad)
    assert n.namespace_for_robot("emu0001") == "/emu0001"
    assert n.namespace_for_robot("pb-12") == "/pb_12"
    assert n.namespace_for_robot("0042") == "/r0042"
    assert n.resolve("/emu0001", "odom") == "/emu0001/odom"
    assert n.resolve("/emu0001", "/tf") == "/tf"
    assert n.resolve("/", "odom") == "/odom"
    assert n.mangle("/emu0001/cmd_vel") == "%emu0001%cmd_vel" and n.demangle("%tf") == "/tf"
    assert n.dds_type("nav_msgs/msg/Odometry") == "nav_msgs::msg::dds_::Odometry_"
    assert n.ros_type("nav_msgs::msg::dds_::Odometry_") == "nav_msgs/msg/Odometry"


def test_domain_from_the_environment():
    assert n.domain_from_env({}) == 0
    assert n.domain_from_env({"ROS_DOMAIN_ID": ""}) == 0
    assert n.domain_from_env({"ROS_DOMAIN_ID": "42"}) == 42
    for bad in ("-1", "233", "x", "1.5"):
        with pytest.raises(ValueError):
            n.domain_from_env({"ROS_DOMAIN_ID": bad})


@needs("ros2")
def test_type_hashes_from_rosbags_are_the_notes_values():
    from patrolbot.ros2 import messages as m

    for t, h in {**NOTES_HASHES, **OTHER_HASHES}.items():
        assert m.type_hash(t) == h, t
    assert set(m.ALL_TYPES) <= set(NOTES_HASHES) | set(OTHER_HASHES)


@needs("ros2")
def test_cdr_has_the_encapsulation_header_and_round_trips():
    from patrolbot.ros2 import messages as m

    msg = m.odometry(1_700_000_000_123_456_789, "odom", "base_link", 1.0, -2.0, 0.5, 0.3, -0.1,
                     m.covariance((1e-3,) * 6), m.covariance((2e-3,) * 6))
    raw = m.serialize(msg)
    assert isinstance(raw, bytes) and raw[:4] == b"\x00\x01\x00\x00" and len(raw) == 724
    back = m.deserialize(raw, m.ODOMETRY)
    assert back.header.stamp.sec == 1_700_000_000 and back.header.stamp.nanosec == 123_456_789
    assert back.pose.pose.position.x == 1.0
    assert m.quaternion_yaw(back.pose.pose.orientation) == pytest.approx(0.5)
    assert back.twist.twist.linear.x == 0.3 and back.twist.twist.angular.z == -0.1
    assert back.pose.covariance[0] == 1e-3 and back.pose.covariance[1] == 0.0
    assert "MSG: geometry_msgs/Pose" in m.message_definition(m.ODOMETRY)
