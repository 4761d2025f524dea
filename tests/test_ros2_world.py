"""The robot's world in ROS 2 (pure): sonar as PointCloud2 (RosAria's shape), the map as an OccupancyGrid,
map -> odom on /tf, the bumpers in /diagnostics; from the same records every sink gets."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers_extras import require

require("ros2")

from patrolbot.ros2 import messages as m  # noqa: E402
from patrolbot.ros2.grid import MAX_CELLS, rasterise  # noqa: E402
from patrolbot.ros2.names import QOS_LATCHED, QOS_SENSOR_DATA  # noqa: E402
from patrolbot.ros2.options import build_ros2_options  # noqa: E402
from patrolbot.ros2.translate import DRIVER, ENDPOINTS, MAP, Translator, endpoints_for_streams  # noqa: E402
from patrolbot.telemetry import records as rec  # noqa: E402
from patrolbot.telemetry.mapview import MapLocator, map_records  # noqa: E402
from patrolbot.telemetry.sensors import SensorRecords  # noqa: E402
from patrolbot.world import Box, load_map, make_map  # noqa: E402

RID = "emu0001"
T0 = 1_700_000_000_000_000_000


def translator(**opts):
    return Translator(build_ros2_options({"enabled": True, **opts}), RID, endpoints=DRIVER + MAP)


def feed(tr, records):
    out = []
    for r in records:
        out += tr.feed(r)
    return out


def only(outs, ep):
    got = [msg for e, msg in outs if e == ep]
    assert len(got) == 1, outs
    return got[0]


def test_endpoints_types_and_qos():
    assert (ENDPOINTS["sonar"].type, ENDPOINTS["sonar"].qos) == (m.POINT_CLOUD2, QOS_SENSOR_DATA)
    assert (ENDPOINTS["map"].name, ENDPOINTS["map"].type, ENDPOINTS["map"].qos) == ("/map", m.OCCUPANCY_GRID,
                                                                                   QOS_LATCHED)
    assert QOS_LATCHED.keyexpr() == ":1:,1:,:,:,," and QOS_SENSOR_DATA.keyexpr() == "2::,5:,:,:,,"
    assert endpoints_for_streams(["state/sonar", "viz/map", "state/map_tf"]) == ["tf", "sonar", "map"]


def test_sonar_is_a_pointcloud2_shaped_as_rosaria_publishes_it():
    sensors = SensorRecords(RID)
    recs = sensors.sonar(T0, {0: 1.5, 3: 5.0, 7: 0.45})
    cloud = only(translator().feed(recs[0]), "sonar")
    assert cloud.header.frame_id == "sonar_frame"
    assert (cloud.header.stamp.sec, cloud.header.stamp.nanosec) == (1_700_000_000, 0)
    f32 = m.PointField.FLOAT32
    assert [(f.name, f.offset, f.datatype, f.count) for f in cloud.fields] == [
        ("x", 0, f32, 1), ("y", 4, f32, 1), ("z", 8, f32, 1)]
    assert (cloud.height, cloud.width, cloud.point_step, cloud.row_step) == (1, 3, 12, 36)
    assert not cloud.is_bigendian and not cloud.is_dense
    xyz = np.frombuffer(bytes(cloud.data), dtype="<f4").reshape(-1, 3)
    for (x, y, z), i in zip(xyz, (0, 3, 7)):  # every transducer, the maximum range too (as RosAria)
        tx, ty, th = sensors.transducers[i]
        rng = {0: 1.5, 3: 5.0, 7: 0.45}[i]
        assert (x, y, z) == pytest.approx((tx + rng * math.cos(th), ty + rng * math.sin(th), 0.0), abs=1e-6)
    raw = m.serialize(cloud)
    assert raw[:4] == b"\x00\x01\x00\x00" and m.deserialize(raw, m.POINT_CLOUD2).width == 3
    # the sonar frame is the robot's: one identity transform on /tf_static (unless the user gives one)
    static = only(translator().static_messages(T0), "tf_static").transforms
    assert ("base_link", "sonar_frame") in [(s.header.frame_id, s.child_frame_id) for s in static]
    own = translator(static_transforms=[{"parent": "base_link", "child": "sonar_frame", "z": 0.3}])
    static = only(own.static_messages(T0), "tf_static").transforms
    assert [(s.child_frame_id, s.transform.translation.z) for s in static] == [("sonar_frame", 0.3)]


def test_the_map_becomes_a_latched_occupancy_grid_when_both_records_are_in():
    wm = load_map("room")
    points, scene = map_records(RID, wm, T0)
    tr = translator()
    assert tr.feed(scene) == []  # the map says it has scan points: wait for them
    grid = only(tr.feed(points), "map")
    assert grid.header.frame_id == "map" and grid.info.map_load_time.sec == 1_700_000_000
    res = wm.resolution_m
    assert grid.info.resolution == pytest.approx(res)
    xmin, ymin, xmax, ymax = wm.bounds()
    o = grid.info.origin.position
    assert (o.x, o.y) == pytest.approx((xmin - 1.5 * res, ymin - 1.5 * res))
    assert grid.info.width == math.ceil((xmax - xmin) / res) + 3 and len(grid.data) == grid.info.width * \
        grid.info.height
    cells = np.asarray(grid.data).reshape(grid.info.height, grid.info.width)

    def at(x, y):
        return int(cells[int((y - o.y) // grid.info.resolution), int((x - o.x) // grid.info.resolution)])

    for x, y in wm.points.tolist()[::50]:
        assert at(x, y) == 100
    for x1, y1, x2, y2 in wm.lines.tolist():
        assert at((x1 + x2) / 2, (y1 + y2) / 2) == 100
    box = wm.boxes[0]
    cx, cy = (sum(c[0] for c in box.corners) / 4, sum(c[1] for c in box.corners) / 4)
    assert at(cx, cy) == 100  # a box is solid
    assert at(wm.home.x, wm.home.y) == 0 and at(0.0, 0.0) == 0  # the room is free
    assert set(np.unique(cells)) <= {0, 100}
    # either order: the points first, then the scene
    tr2 = translator()
    assert tr2.feed(points) == []
    assert bytes(only(tr2.feed(scene), "map").data) == bytes(grid.data)


def test_grid_boxes_turned_lines_any_direction_and_the_cell_cap():
    box = Box.from_corners(1.0, 1.0, 2.0, 1.5, math.radians(30))
    wm = make_map(lines=[(0, 0, 3, 2.2), (3, 0, 0, 2.2)], boxes=(box,))
    g = rasterise(wm.lines, [box.corners], np.zeros((0, 2)), 0.05, wm.bounds())
    for f in np.linspace(0.0013, 0.9987, 41):  # a diagonal wall leaves no gap between its cells
        assert g.cell(3 * f, 2.2 * f) == 100 and g.cell(3 - 3 * f, 2.2 * f) == 100
    cx, cy = (sum(c[0] for c in box.corners) / 4, sum(c[1] for c in box.corners) / 4)
    assert g.cell(cx, cy) == 100
    assert g.cell(2.5, 0.1) == 0 and g.cell(1.5, 2.0) == 0
    big = rasterise([(0, 0, 1000, 500)], [], np.zeros((0, 2)), 0.02, (0, 0, 1000, 500))
    assert big.width * big.height <= MAX_CELLS and big.resolution_m in (0.32, 0.64)


def test_an_empty_map_has_no_grid():
    (scene,) = map_records(RID, load_map("empty"), T0)
    assert translator().feed(scene) == []


def test_map_to_odom_goes_on_tf_between_the_map_and_odom_frames():
    r = MapLocator(start=(2.0, 1.0, math.pi / 2)).record(RID, T0, (0.0, 0.0, 0.0))
    (tf,) = only(translator().feed(r), "tf").transforms
    assert (tf.header.frame_id, tf.child_frame_id) == ("map", "odom")
    assert (tf.transform.translation.x, tf.transform.translation.y) == pytest.approx((2.0, 1.0))
    assert m.quaternion_yaw(tf.transform.rotation) == pytest.approx(math.pi / 2)
    (tf,) = only(translator(map_frame="world_map", odom_frame="pb/odom").feed(r), "tf").transforms
    assert (tf.header.frame_id, tf.child_frame_id) == ("world_map", "pb/odom")


def _diag(tr, t, front=(), rear=()):
    tr.feed(rec.make_record(RID, "state/sip", rec.sip(t, 0x32, {"flags": 1}, b"\x32"), t))
    wheels = rec.wheels(t, 0.0, 0.0, front_bumpers=front, rear_bumpers=rear)
    tr.feed(rec.make_record(RID, "state/wheels", wheels, t))
    arr = only(tr.feed(rec.make_record(RID, "state/link", rec.link(t, "connected", {}), t)), "diagnostics")
    return {s.name.split(": ")[1]: s for s in arr.status}


def test_the_bumpers_in_diagnostics():
    tr = translator()
    st = _diag(tr, T0, (False,) * 6, (False,) * 6)
    assert st["bumpers"].level == m.OK and st["bumpers"].message == "released"
    st = _diag(tr, T0 + 2_000_000_000, (False, False, True, False, False, False), (True,) + (False,) * 5)
    b = st["bumpers"]
    assert b.level == m.ERROR and b.message == "pressed: front 2, rear 0"
    assert {kv.key: kv.value for kv in b.values} == {"front": "001000", "rear": "100000",
                                                      "pressed": "front 2, rear 0"}
