"""The robot's world as telemetry (telemetry.sensors, telemetry.mapview): state/sonar and viz/sonar from
decoded SIPs, the bumpers, the map's scene and scan points, map -> odom; their schemas."""

from __future__ import annotations

import json
import math
import random

import jsonschema
import pytest

from patrolbot.driver.state import StateDecoder, Truth
from patrolbot.params import ClientParams, RobotParams, load_robot_params
from patrolbot.protocol.packets import StandardSip
from patrolbot.telemetry import adapters
from patrolbot.telemetry import records as r
from patrolbot.telemetry.mapview import (
    MapLocator,
    WorldTelemetry,
    compose,
    inverse,
    map_records,
    map_to_odom,
    scene_metadata,
)
from patrolbot.telemetry.schemas import schema
from patrolbot.telemetry.sensors import SONAR_KEEP_S, SensorRecords, unpack_points
from patrolbot.world import load_map

T = 1_765_000_000_000_000_000
PB = RobotParams()  # the bundled PatrolBot: 16 transducers, 6 + 6 bumper segments


def state(sonar_mm: dict[int, int] | None = None, stall_bumpers: int = 0, t: float = 0.0, truth=None):
    sip = StandardSip(x=0, y=0, th=0, left_vel=0, right_vel=0, battery=120, stall_bumpers=stall_bumpers,
                      flags=1, sonar=tuple(sorted((sonar_mm or {}).items())))
    return StateDecoder(ClientParams()).decode(sip, sip.encode(), t, None, None, truth)


def payloads(recs):
    return {x.topic.split("/", 2)[2]: json.loads(x.data) for x in recs}


def valid(record):
    jsonschema.validate(json.loads(record.data), schema(record.schema_name),
                        cls=jsonschema.Draft202012Validator)
    return True


def test_sonar_readings_carry_the_transducer_poses_and_the_echoes_are_points_in_base_link():
    sensors = SensorRecords("emu0001", PB)
    recs = sensors.build(T, state({0: 1500, 3: 5000, 7: 450}))
    assert [x.topic for x in recs] == ["patrolbot/emu0001/state/sonar", "patrolbot/emu0001/viz/sonar",
                                       "patrolbot/emu0001/viz/bumpers"]
    assert all(valid(x) for x in recs)
    p = payloads(recs)
    son = p["state/sonar"]
    assert (son["frame_id"], son["min_range_m"], son["max_range_m"]) == ("base_link", 0.1, 5.0)
    units = PB.sonar.units  # [x mm, y mm, heading deg] in the parameter file
    got = {d["index"]: d for d in son["readings"]}
    assert sorted(got) == [0, 3, 7]
    for i, rng in ((0, 1.5), (3, 5.0), (7, 0.45)):
        d = got[i]
        assert d["range_m"] == rng and d["age_s"] == 0.0 and d["echo"] == (rng < 5.0)
        assert (d["x"], d["y"]) == (units[i][0] / 1000, units[i][1] / 1000)
        assert d["heading"] == pytest.approx(math.radians(units[i][2]), abs=1e-6)
    cloud = p["viz/sonar"]
    assert cloud["frame_id"] == "base_link" and cloud["point_stride"] == 16
    assert [f["name"] for f in cloud["fields"]] == ["x", "y", "z", "range"]
    pts = unpack_points(cloud)
    assert len(pts) == 2  # transducer 3 read the maximum range: no echo, no point
    for pt, i in zip(pts, (0, 7)):
        x, y, th = units[i][0] / 1000, units[i][1] / 1000, math.radians(units[i][2])
        rng = got[i]["range_m"]
        assert pt["x"] == pytest.approx(x + rng * math.cos(th), abs=1e-6)
        assert pt["y"] == pytest.approx(y + rng * math.sin(th), abs=1e-6)
        assert pt["z"] == 0.0 and pt["range"] == pytest.approx(rng, abs=1e-6)


def test_readings_fired_earlier_are_kept_with_their_age_then_dropped():
    sensors = SensorRecords("emu0001", PB)
    sensors.build(T, state({0: 1000, 1: 2000}))
    p = payloads(sensors.build(T + 100_000_000, state({2: 3000})))
    assert [(d["index"], d["age_s"]) for d in p["state/sonar"]["readings"]] == [(0, 0.1), (1, 0.1), (2, 0.0)]
    later = T + int((SONAR_KEEP_S + 0.05) * 1e9)
    p = payloads(sensors.build(later, state({5: 800})))
    assert [d["index"] for d in p["state/sonar"]["readings"]] == [2, 5]  # 0 and 1 are older than 1 s
    assert sensors.build(later + 1, state()) == []  # no reading, no bumper change
    # an index the robot has no transducer for (a corrupt or foreign SIP) is not shown, and the
    # readings kept still age out
    p = payloads(sensors.build(later + 2, state({40: 1000, 41: 1000})))
    assert [d["index"] for d in p["state/sonar"]["readings"]] == [2, 5]
    p = payloads(sensors.build(later + int(1.05e9), state({40: 1000, 41: 1000})))
    assert [d["index"] for d in p["state/sonar"]["readings"]] == []


def test_a_model_without_sonar_and_its_absent_transducers():
    pb = load_robot_params("powerbot-sh")
    sensors = SensorRecords("pb1", pb)
    assert set(pb.sonar.absent) and not set(pb.sonar.absent) & set(sensors.transducers)
    i = pb.sonar.absent[0]
    p = payloads(sensors.build(T, state({i: 1000, 0: 1000})))
    assert [d["index"] for d in p["state/sonar"]["readings"]] == [0]


def test_bumpers_in_the_state_record_and_the_scene_on_every_change():
    st = state(stall_bumpers=(1 << 9) | (1 << 11) | (1 << 2))  # front 0 and 2, rear 1
    wheels = dict(adapters.state_payloads(st, T))["state/wheels"]
    assert wheels["front_bumpers"] == [True, False, True, False, False, False]
    assert wheels["rear_bumpers"] == [False, True, False, False, False, False]
    sensors = SensorRecords("emu0001", PB)
    first = sensors.build(T, state())
    assert [x.topic.rsplit("/", 1)[1] for x in first] == ["bumpers"]
    assert sensors.build(T + 100_000_000, state()) == []  # unchanged: nothing until a second has passed
    pressed = sensors.build(T + 200_000_000, st)
    assert len(pressed) == 1 and valid(pressed[0])
    ent = json.loads(pressed[0].data)["entities"][0]
    assert (ent["id"], ent["frame_id"], ent["frame_locked"]) == ("bumpers", "base_link", True)
    assert scene_metadata(ent) == {"pressed": "front 0, 2; rear 1"}
    red = [ln["color"]["r"] > 0.8 and ln["color"]["g"] < 0.5 for ln in ent["lines"]]
    assert red == [True, False, True, False, False, False, False, True, False, False, False, False]
    # each arc around RobotRadius, in the direction ARIA gives the segment
    radius = PB.body.radius_mm / 1000
    for ln, (_, _, deg) in zip(ent["lines"], PB.bumper_positions_mm() + PB.bumper_positions_mm(rear=True)):
        mid = ln["points"][len(ln["points"]) // 2]
        assert math.hypot(mid["x"], mid["y"]) == pytest.approx(radius + 0.03, abs=1e-3)
        assert math.degrees(math.atan2(mid["y"], mid["x"])) % 360 == pytest.approx(deg % 360, abs=0.1)
    assert sensors.build(T + 1_200_000_000, st) != []  # the same, a second later: re-sent


def test_map_to_odom_is_the_map_pose_after_the_inverse_odometry():
    rng = random.Random(3)
    for _ in range(50):
        m = (rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-3.1, 3.1))
        o = (rng.uniform(-20, 20), rng.uniform(-20, 20), rng.uniform(-3.1, 3.1))
        tf = map_to_odom(m, o)
        back = compose(tf, o)  # map -> odom -> base_link gives the robot's map pose again
        assert back[:2] == pytest.approx(m[:2], abs=1e-9)
        assert math.remainder(back[2] - m[2], math.tau) == pytest.approx(0.0, abs=1e-12)
        assert compose(inverse(o), o)[:2] == pytest.approx((0.0, 0.0), abs=1e-9)
    # the robot at (2, 1) facing +y in the map; its odometry started there: map -> odom is that pose
    assert map_to_odom((2.0, 1.0, math.pi / 2), (0.0, 0.0, 0.0)) == pytest.approx((2.0, 1.0, math.pi / 2))


def test_the_locator_from_truth_or_from_a_pose_given_once():
    fixed = MapLocator(start=(1.0, 2.0, 0.5))
    first = fixed.transform((0.3, -0.1, 0.2))
    assert first == pytest.approx(map_to_odom((1.0, 2.0, 0.5), (0.3, -0.1, 0.2)))
    assert fixed.transform((5.0, 5.0, 1.0)) == first  # the map pose is known at the first state only
    live = MapLocator(truth=True)
    assert live.transform((0.0, 0.0, 0.0), None) is None  # no truth on this state: nothing to say
    assert live.transform((1.0, 0.0, 0.0), (3.0, 2.0, 0.0)) == pytest.approx((2.0, 2.0, 0.0))
    assert not MapLocator().active
    rec = fixed.record("emu0001", T, (0.3, -0.1, 0.2))
    assert rec is not None and valid(rec)
    tfm = json.loads(rec.data)["transforms"][0]
    assert (tfm["parent_frame_id"], tfm["child_frame_id"]) == ("map", "odom")


def test_the_map_scene_and_its_scan_points():
    wm = load_map("office")
    recs = map_records("emu0001", wm, T)
    assert [x.topic.split("/", 2)[2] for x in recs] == ["viz/map_points", "viz/map"]
    assert all(valid(x) for x in recs)
    pts = unpack_points(json.loads(recs[0].data))
    assert len(pts) == len(wm.points)
    assert max(abs(p["x"] - x) + abs(p["y"] - y) for p, (x, y) in zip(pts, wm.points.tolist())) < 1e-5
    ent = json.loads(recs[1].data)["entities"][0]
    assert (ent["id"], ent["frame_id"]) == ("map", "map")
    meta = scene_metadata(ent)
    assert meta["source"] == "office.map" and meta["resolution_m"] == "0.02"
    assert (meta["lines"], meta["points"], meta["boxes"]) == (str(len(wm.lines)), str(len(wm.points)),
                                                              str(len(wm.boxes)))
    assert [float(v) for v in meta["bounds_m"].split()] == pytest.approx(wm.bounds())
    (walls,) = ent["lines"]
    assert walls["type"] == 2 and len(walls["points"]) == 2 * len(wm.lines)
    assert [walls["points"][0][k] for k in "xy"] == pytest.approx(wm.lines[0][:2].tolist())
    assert len(ent["cubes"]) == len(wm.boxes)
    for cube, box in zip(ent["cubes"], wm.boxes):
        cx = sum(c[0] for c in box.corners) / 4
        assert cube["pose"]["position"]["x"] == pytest.approx(cx)
        area = cube["size"]["x"] * cube["size"]["y"]
        xs, ys = zip(*box.corners)
        shoelace = 0.5 * abs(sum(xs[i] * ys[(i + 1) % 4] - xs[(i + 1) % 4] * ys[i] for i in range(4)))
        assert area == pytest.approx(shoelace)
    empty = map_records("emu0001", load_map("empty"), T)
    assert [x.topic.rsplit("/", 1)[1] for x in empty] == ["map"] and "bounds_m" not in scene_metadata(
        json.loads(empty[0].data)["entities"][0])


def test_world_telemetry_puts_it_together():
    wt = WorldTelemetry("emu0001", PB, load_map("room"), MapLocator(truth=True))
    assert [x.topic.rsplit("/", 1)[1] for x in wt.start(T)] == ["map_points", "map"]
    st = state({4: 1200}, truth=Truth(-2.0, 0.5, 0.1, in_map=True))
    out = payloads(wt.state(T, st, (0.0, 0.0, 0.0)))
    assert set(out) == {"state/sonar", "viz/sonar", "viz/bumpers", "state/map_tf"}
    tfm = out["state/map_tf"]["transforms"][0]
    assert (tfm["translation"]["x"], tfm["translation"]["y"]) == (-2.0, 0.5)
    # a truth in the emulator's world frame with no map is no map pose
    world_frame = state(truth=Truth(-2.0, 0.5, 0.1))
    assert "state/map_tf" not in payloads(wt.state(T + 1, world_frame, (0.0, 0.0, 0.0)))
    # no map: no map records, and no map -> odom however much truth there is
    bare = WorldTelemetry("emu0001", PB, None, MapLocator())
    assert bare.start(T) == [] and "state/map_tf" not in payloads(bare.state(T, st, (0.0, 0.0, 0.0)))


def test_new_streams_are_declared_with_their_schemas():
    for stream, name in (("state/sonar", "patrolbot.Sonar"), ("viz/sonar", "foxglove.PointCloud"),
                         ("viz/map_points", "foxglove.PointCloud"), ("viz/map", "foxglove.SceneUpdate"),
                         ("viz/bumpers", "foxglove.SceneUpdate"),
                         ("state/map_tf", "foxglove.FrameTransforms")):
        assert r.schema_for_stream(stream) == name
