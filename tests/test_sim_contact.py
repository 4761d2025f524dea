"""The body against the map in the emulator: the robot stops in contact and never passes a wall,
box or point (whatever the speed, the turn, the timing model or the disturbance), both stall bits
while the motors push, the bump ring's bits where the contact is, backing away frees it; the truth
carries the map pose (SimTruth's flag, sim/truth's `map`). Through the driver, over real TCP."""

from __future__ import annotations

import json
import math
import random

import jsonschema
import numpy as np
import orjson
import pytest
from helpers_cli import cli

from patrolbot.app import simlink
from patrolbot.driver.robot import Robot
from patrolbot.params import load_robot_params
from patrolbot.protocol.packets import SimTruth
from patrolbot.telemetry import records as rec
from patrolbot.telemetry.schemas import schema
from patrolbot.world import Body, Box, Pose, World, load_map, make_map, overlaps
from sim_server.plant import Plant
from sim_server.scenario import Scenario, load_scenario, with_start
from sim_server.world import Surroundings

WALL_X = 1.5
AMRISIM_ROOM = [(WALL_X, -1.0, WALL_X, 1.0), (-3, -3, 3, -3), (3, -3, 3, 3), (3, 3, -3, 3), (-3, 3, -3, -3)]
PATROLBOT_FRONT = 0.2605  # params/patrolbot.yaml body.polygon_mm (AMRISim's patrolbot-sh polygon)
AMRISIM_STOP_X = 1.239  # world-notes.md: AMRISim stops the robot's centre there, 300 mm/s at the wall


def _plant(walls=AMRISIM_ROOM, scenario: Scenario | None = None, model="patrolbot", worldmap=None, **kw):
    sc = scenario or Scenario()
    world = World(worldmap if worldmap is not None else make_map(lines=walls, **kw))
    s = Surroundings(world, load_robot_params(model), sc)
    p = Plant(load_robot_params(model), sc, start=s.start, contact=s.contact)
    p.motors_enabled = True
    return p, s


def test_driven_at_a_wall_it_stops_in_contact_where_amrisim_stops():
    p, s = _plant()
    p.set_velocity(0.3, 0.0)
    xs = []
    for _ in range(700):  # 7 s in steps of 10 ms: the pose after every one of them
        p.advance(0.01)
        xs.append(p.x)
    assert max(xs) == pytest.approx(WALL_X - PATROLBOT_FRONT, abs=1e-9)  # the front on the wall, no deeper
    assert abs(p.x - AMRISIM_STOP_X) <= 0.03  # AMRISim's measured stop, within 3 cm
    assert p.v == 0.0 and p.stall_left and p.stall_right
    bits = s.bumper_bits(p.x, p.y, p.th)
    assert bits & 0x7E00 and not bits & 0x7E  # front ring only
    assert s.contact.contacts >= 1


def test_a_fast_robot_meets_a_thin_wall_and_does_not_pass_it():
    p, _ = _plant([(WALL_X, -1, WALL_X, 1)])
    p.set_velocity(2.0, 0.0)  # above TransVelMax: the plant takes it as given
    for _ in range(40):
        p.advance(0.1)
    assert p.x == pytest.approx(WALL_X - PATROLBOT_FRONT, abs=1e-9)


def test_it_backs_away_and_the_bumper_lets_go():
    p, s = _plant()
    p.set_velocity(0.3, 0.0)
    for _ in range(70):
        p.advance(0.1)
    assert s.bumper_bits(p.x, p.y, p.th)
    p.set_velocity(-0.2, 0.0)
    for _ in range(20):
        p.advance(0.1)
    assert p.x < WALL_X - PATROLBOT_FRONT - 0.1
    s.bumper_bits(p.x, p.y, p.th)  # the SIP after: the push while the setpoint ramped down is latched
    p.advance(0.1)
    assert s.bumper_bits(p.x, p.y, p.th) == 0 and not (p.stall_left or p.stall_right)


def test_the_rear_ring_feels_a_wall_behind():
    p, s = _plant(scenario=with_start(Scenario(), (0.0, 0.0, 180.0)))
    p.set_velocity(-0.3, 0.0)  # backwards, towards +x: the rear at the wall
    for _ in range(70):
        p.advance(0.1)
    assert p.x == pytest.approx(WALL_X - PATROLBOT_FRONT, abs=1e-9)
    bits = s.bumper_bits(p.x, p.y, p.th)
    assert bits & 0x7E and not bits & 0x7E00


def test_without_a_ring_no_bumper_bits_as_amrisim(tmp_path):
    path = tmp_path / "amrisim.yaml"
    path.write_text("world: {bumpers: false}\n")
    p, s = _plant(scenario=load_scenario(path))
    p.set_velocity(0.3, 0.0)
    for _ in range(70):
        p.advance(0.1)
    assert p.stall_left and p.stall_right and s.bumper_bits(p.x, p.y, p.th) == 0


def test_turning_into_a_wall_at_an_angle_stops_at_the_corner():
    p, _ = _plant(scenario=with_start(Scenario(), (0.5, 0.0, 30.0)))
    p.set_velocity(0.4, -0.3)
    for _ in range(80):
        p.advance(0.1)
    body = Body.from_points(load_robot_params("patrolbot").body.polygon_m)
    corners = Pose(p.x, p.y, p.th).to_world(body.points)
    assert corners[:, 0].max() == pytest.approx(WALL_X, abs=1e-9)  # a corner on the wall
    assert p.v == 0.0


def test_boxes_and_scan_points_stop_it_too():
    crate = Box.from_corners(1.0, -0.3, 1.4, 0.3)
    p, _ = _plant([], boxes=(crate,))
    p.set_velocity(0.3, 0.0)
    for _ in range(50):
        p.advance(0.1)
    assert p.x == pytest.approx(1.0 - PATROLBOT_FRONT, abs=1e-9)
    dots = [(1.0, y) for y in np.arange(-0.3, 0.31, 0.02)]  # a scanned wall: 10 mm discs every 2 cm
    p, _ = _plant([], points=dots, resolution_m=0.02)
    p.set_velocity(0.3, 0.0)
    for _ in range(50):
        p.advance(0.1)
    assert p.x == pytest.approx(1.0 - 0.01 - PATROLBOT_FRONT, abs=1e-6)


@pytest.mark.parametrize("scenario", ["nominal", "stage", "slip", "push", "realistic"])
def test_a_random_drive_through_the_office_never_overlaps_anything(scenario):
    sc = with_start(load_scenario(scenario), (1.0, 6.0, 0.0))
    p, s = _plant(scenario=sc, worldmap=load_map("office"))
    # touching is allowed, overlapping is not: the body shrunk by a few micrometres never overlaps
    world, body = s.world, Body(tuple((x * (1 - 1e-5), y * (1 - 1e-5)) for x, y in s.body.vertices))
    rng = random.Random(scenario)
    for i in range(300):  # 30 s of random commands, looked at every 0.1 s
        if i % 10 == 0:
            p.set_velocity(rng.uniform(-0.6, 1.2), rng.uniform(-1.5, 1.5))
        p.advance(0.1)
        assert not overlaps(world, body, Pose(p.x, p.y, p.th)), (i, p.x, p.y, p.th)
    assert s.contact.contacts > 0  # it did meet the walls


def test_in_open_space_the_guard_changes_no_number():
    # the same drive with and without an (empty) map: the free chunks run the plant's own steps
    free, _ = _plant(worldmap=load_map("empty"))
    bare = Plant(load_robot_params("patrolbot"), Scenario())
    bare.motors_enabled = True
    for p in (free, bare):
        p.set_velocity(0.4, 0.3)
    for _ in range(60):
        free.advance(0.1)
        bare.advance(0.1)
    assert (free.x, free.y, free.th, free.ox, free.oy, free.oth, free.v, free.w) == (
        bare.x, bare.y, bare.th, bare.ox, bare.oy, bare.oth, bare.v, bare.w)


def test_a_transducer_pressed_past_the_wall_reads_the_minimum_range():
    p, s = _plant()
    p.set_velocity(0.3, 0.0)
    for _ in range(70):
        p.advance(0.1)
    sonar = dict(s.sonar(p.x, p.y, p.th, p.t))
    # transducers 3 and 4 stand 2.5 mm in front of the body's face: at the wall they are in it
    assert sonar[3] == sonar[4] == 100


# ---- through the driver ---------------------------------------------------------------------------

def _room_robot(start=(0.0, 0.0, 0.0)) -> Robot:
    simlink.register()
    # the protective layer off: these tests drive into the wall on purpose (the emulator's contact)
    return Robot("sim://", transport_options={"world_map": make_map(lines=AMRISIM_ROOM), "start": start},
                 protect=False)


def test_the_driver_sees_the_stop_the_stall_and_the_bump():
    with _room_robot() as rob:
        states = [rob.next_state(timeout=2.0)]
        rob.vel_rotvel(300, 0)
        for _ in range(70):  # 7 s of SIPs, the motors pushing from about 4.2 s on
            states.append(rob.next_state(timeout=2.0))
        rob.stop()
    xs = [st.truth.x for st in states]
    assert max(xs) <= WALL_X - PATROLBOT_FRONT + 1e-6 and xs[-1] == pytest.approx(AMRISIM_STOP_X, abs=0.03)
    last = states[-1]
    assert last.truth.in_map and last.stall_left and last.stall_right and last.v == 0.0
    assert any(last.bumpers_front) and not any(last.bumpers_rear)
    assert states[0].sonar[3] == pytest.approx(1.256, abs=0.0005)  # AMRISim's reading at the start
    assert last.sonar[3] == last.sonar[4] == 0.1  # in contact: the minimum
    # the odometry stopped with the body (the wheels are held), as the truth did
    assert last.x == pytest.approx(xs[-1] - xs[0], abs=0.002)


def test_simtruth_carries_the_map_flag_and_leaves_a_mapless_packet_as_it_was():
    plain = SimTruth(7, 1.0, 2.0, 0.5, 0.1, 0.2)
    assert len(plain.encode()) == 45 and SimTruth.decode(plain.encode()) == plain
    mapped = SimTruth(7, 1.0, 2.0, 0.5, 0.1, 0.2, in_map=True)
    assert mapped.encode()[:45] == plain.encode() and len(mapped.encode()) == 46
    assert SimTruth.decode(mapped.encode()).in_map
    with _room_robot((1.0, 0.5, 90.0)) as rob:
        st = rob.next_state(timeout=2.0)
        assert st.truth.in_map and (st.truth.x, st.truth.y) == pytest.approx((1.0, 0.5))
    simlink.register()
    with Robot("sim://") as rob:
        assert not rob.next_state(timeout=2.0).truth.in_map


def test_sim_truth_records_carry_the_map_pose_beside_the_loops_frame():
    bare = rec.sim_truth(5, 1.0, 0.1, 0.2, 0.3, 0.0, 0.0)
    assert "map" not in bare
    jsonschema.validate(bare, schema("patrolbot.SimTruth"))
    mapped = rec.sim_truth(5, 1.0, 0.1, 0.2, 0.3, 0.0, 0.0, (-2.0, 0.5, 1.0))
    assert mapped["map"] == {"x": -2.0, "y": 0.5, "theta": 1.0}
    jsonschema.validate(mapped, schema("patrolbot.SimTruth"))
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**mapped, "map": {"x": 1.0}}, schema("patrolbot.SimTruth"))


@pytest.mark.slow
def test_a_run_in_a_map_logs_the_map_pose(tmp_path):
    from patrolbot.app.plan import plan_run
    from patrolbot.app.runner import run_tracking
    from patrolbot.telemetry.mcap_log import read_log

    log = tmp_path / "run.mcap"
    # (protect=False: the circle from there meets a scan point; the map pose is what is checked here)
    plan = plan_run("sim://", "circle", map="office", start=(10.0, 6.0, 0.0), settle_s=0.5, log_path=log,
                    protect=False)
    res = run_tracking(plan, viz=False)
    assert res.truth_metrics is not None
    truths = [orjson.loads(data) for topic, _, _, data in read_log(log) if topic.endswith("/sim/truth")]
    assert truths and all("map" in t for t in truths)
    first = truths[0]
    assert (first["map"]["x"], first["map"]["y"]) == pytest.approx((10.0, 6.0), abs=0.01)
    assert (first["x"], first["y"]) == pytest.approx((0.0, 0.0), abs=0.01)  # the loop's odom frame


@pytest.mark.slow
def test_patrolbot_drive_at_the_wall_stops_in_contact():
    p = cli("drive", "sim://", "--map", "room", "--start", "0,0,0", "--vel", "300", "--duration", "12",
            "--json", "--protect", "off", timeout=120)  # into the wall on purpose
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    # room.map: the wall at x = 3 m, scanned (10 mm discs on it): the robot's front on them, no further
    assert out["truth_final"]["x"] == pytest.approx(3.0 - 0.01 - PATROLBOT_FRONT, abs=1e-4)
    assert math.isclose(out["final"]["x"], out["truth_final"]["x"], abs_tol=0.01)
