"""Sonar in the emulator's SIPs, as the driver decodes them (`RobotState.sonar`, metres): every
transducer's range along its ray to the first wall in every SIP (the geometry to the millimetre, and
AMRISim's measured figures), the sonar switched by SONAR, the beam model's firing sequence and
glancing walls, the per-SIP cap, the models' own layouts, and a map-less SIP left as it was."""

from __future__ import annotations

import math

import pytest
from minimal_client import MinimalClient

from patrolbot.app import simlink
from patrolbot.driver.robot import Robot
from patrolbot.params import load_robot_params
from patrolbot.protocol.commands import Cmd
from patrolbot.world import make_map
from sim_server.scenario import load_scenario
from sim_server.server import EmulatorServer

# AMRISim's measurement (world-notes): a wall x = 1.5 m from y = -1 to 1, the room's walls at +-3 m
AMRISIM_ROOM = [(1.5, -1.0, 1.5, 1.0), (-3, -3, 3, -3), (3, -3, 3, 3), (3, 3, -3, 3), (-3, 3, -3, -3)]
# a 12 x 5 m hall with a pillar wall: rays longer than 5 m, and one shorter than 0.1 m
HALL = [(-2, -2, 10, -2), (10, -2, 10, 3), (10, 3, -2, 3), (-2, 3, -2, -2), (0.8, 0.9, 1.2, 0.9)]


def _ray_to_walls(ox: float, oy: float, heading: float, walls: list[tuple[float, ...]]) -> float:
    """The distance along a ray to the first wall (m; inf on a miss), solved for each wall on its own."""
    dx, dy = math.cos(heading), math.sin(heading)
    best = math.inf
    for x1, y1, x2, y2 in walls:
        ex, ey = x2 - x1, y2 - y1
        den = dx * ey - dy * ex
        if abs(den) < 1e-12:
            continue
        t = ((x1 - ox) * ey - (y1 - oy) * ex) / den
        u = ((x1 - ox) * dy - (y1 - oy) * dx) / den
        if t >= 0 and 0 <= u <= 1:
            best = min(best, t)
    return best


def _expected(model: str, pose: tuple[float, float, float], walls) -> dict[int, float]:
    """Each fitted transducer's range from the robot file's poses, clamped to its 0.1 .. 5 m."""
    p = load_robot_params(model)
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    out = {}
    for i, (ux, uy, uth) in enumerate(p.sonar.units):
        if i in p.sonar.absent:
            continue
        ox, oy = x + c * ux / 1000 - s * uy / 1000, y + s * ux / 1000 + c * uy / 1000
        d = _ray_to_walls(ox, oy, th + math.radians(uth), walls)
        out[i] = min(max(d, p.sonar.min_range_mm / 1000), p.sonar.max_range_mm / 1000)
    return out


def _robot(walls, start=(0.0, 0.0, 0.0), scenario=None, model=None) -> Robot:
    simlink.register()
    opts: dict = {"world_map": make_map(lines=walls), "start": start}
    if scenario is not None:
        opts["scenario"] = scenario
    return Robot("sim://" + (f"?model={model}" if model else ""), transport_options=opts)


def _states(rob: Robot, n: int) -> list:
    return [rob.next_state(timeout=2.0) for _ in range(n)]


def test_amrisims_measured_ranges_at_the_wall():
    with _robot(AMRISIM_ROOM) as rob:
        st = rob.next_state(timeout=2.0)
    # AMRISim (world-notes.md): sonar 3 and 4 read 1.256 m, sonar 2 1.464 m
    assert st.sonar[3] == st.sonar[4] == pytest.approx(1.256, abs=0.0005)
    assert st.sonar[2] == pytest.approx(1.464, abs=0.0005)
    assert sorted(st.sonar) == list(range(16))


@pytest.mark.parametrize("start", [(0.0, 0.0, 0.0), (0.3, -0.2, 20.0), (8.9, 2.4, 135.0), (1.0, 0.55, 90.0)])
def test_every_transducer_reads_the_geometry_to_the_millimetre(start):
    pose = (start[0], start[1], math.radians(start[2]))
    want = _expected("patrolbot", pose, HALL)
    with _robot(HALL, start) as rob:
        for st in _states(rob, 3):  # every transducer in every SIP
            assert sorted(st.sonar) == sorted(want)
            for i, d in want.items():
                assert abs(st.sonar[i] - d) <= 0.0005 + 1e-9, (i, st.sonar[i], d)
    if start == (1.0, 0.55, 90.0):  # under the pillar wall: the front transducers clamp at 0.1 m
        assert want[3] == want[4] == 0.1
    assert max(want.values()) == 5.0  # a long way down the hall: nothing within 5 m reads 5 m


@pytest.mark.parametrize("model", ["p3dx-sh", "powerbot-sh", "amigo-sh"])
def test_each_model_senses_with_its_own_transducers(model):
    want = _expected(model, (0.5, 0.2, math.radians(-15)), HALL)
    with _robot(HALL, (0.5, 0.2, -15.0), model=model) as rob:
        st = rob.next_state(timeout=2.0)
    assert sorted(st.sonar) == sorted(want)  # the PowerBot's absent positions are never reported
    for i, d in want.items():
        assert abs(st.sonar[i] - d) <= 0.0005 + 1e-9, (model, i)


def test_sonar_is_on_from_open_in_a_map_and_follows_the_sonar_command():
    with EmulatorServer(load_robot_params("patrolbot"), load_scenario("nominal"), port=0,
                        world_map=make_map(lines=AMRISIM_ROOM)) as srv:
        with MinimalClient.endpoint(srv.endpoints[0]) as c:
            c.connect(enable=False)
            sip = c.sip()
            assert sip.flags & 0x1E == 0x1E and len(sip.sonar) == 16
            c.send(Cmd.SONAR, 0)
            c.drain(0.3)
            sip = c.sip()
            assert sip.flags & 0x1E == 0 and sip.sonar == ()
            c.send(Cmd.SONAR, 1)
            c.drain(0.3)
            sip = c.sip()
            assert sip.flags & 0x1E == 0x1E and dict(sip.sonar)[3] == 1256
            c.disconnect()


def test_without_a_map_the_sip_carries_no_readings_as_before():
    with EmulatorServer(load_robot_params("patrolbot"), load_scenario("nominal"), port=0) as srv:
        assert srv.robot(0).firmware.world is None
        with MinimalClient.endpoint(srv.endpoints[0]) as c:
            c.connect(enable=False)
            sip = c.sip()
            assert sip.flags & 0x1E == 0 and sip.sonar == ()
            c.send(Cmd.SONAR, 1)
            c.drain(0.3)
            sip = c.sip()
            assert sip.flags & 0x1E == 0x1E and sip.sonar == ()  # nothing to echo
            c.disconnect()


def test_the_empty_map_reads_five_metres_everywhere_as_amrisim_without_a_map():
    simlink.register()
    from patrolbot.world import load_map

    with Robot("sim://", transport_options={"world_map": load_map("empty")}) as rob:
        st = rob.next_state(timeout=2.0)
    assert st.sonar == {i: 5.0 for i in range(16)}


def _scenario(tmp_path, text: str):
    path = tmp_path / "sc.yaml"
    path.write_text(text)
    return load_scenario(path)


def test_the_beam_model_fires_in_turn_and_loses_glancing_walls(tmp_path):
    # along a wall 0.5 m to the left: transducer 0 (90 deg) meets it square, 2 (30 deg) at 60 deg
    # from its normal, beyond the 35 deg at which an echo still returns to it
    wall = [(-5, 0.5, 5, 0.5)]
    beam = _scenario(tmp_path, "world:\n  sonar: {model: beam}\n")
    seen: dict[int, float] = {}
    counts = []
    with _robot(wall, scenario=beam) as rob:
        for st in _states(rob, 12):  # 1.2 s: a whole round of 16 firings at 40 ms
            counts.append(len(st.sonar))
            seen.update(st.sonar)
    assert sorted(seen) == list(range(16)) and max(counts) <= 3 and sum(counts[2:]) >= 24
    assert seen[0] == pytest.approx(0.5 - 0.229, abs=0.0005)  # square on: its perpendicular distance
    assert seen[2] == 5.0  # glancing: no echo, the maximum range
    with _robot(wall) as rob:  # the single ray reads the wall along its axis
        along = (0.5 - 0.134) / math.sin(math.radians(30))
        assert rob.next_state(timeout=2.0).sonar[2] == pytest.approx(along, abs=0.0005)


def test_a_cap_of_readings_per_sip_goes_round_the_ring(tmp_path):
    capped = _scenario(tmp_path, "world:\n  sonar: {per_sip: 5}\n")
    with _robot(AMRISIM_ROOM, scenario=capped) as rob:
        got = [list(st.sonar) for st in _states(rob, 4)]  # in the order the SIPs carry them
    assert [len(g) for g in got] == [5, 5, 5, 5]
    flat = [i for g in got for i in g]
    assert flat == [(flat[0] + k) % 16 for k in range(20)]  # each SIP goes on where the last stopped


def test_sonar_noise_is_seeded_and_small(tmp_path):
    noisy = _scenario(tmp_path, "seed: 4\nworld:\n  sonar: {noise_m: 0.0005}\n")
    runs = []
    for _ in range(2):
        with _robot(AMRISIM_ROOM, scenario=noisy) as rob:
            runs.append([st.sonar for st in _states(rob, 6)])
    assert runs[0] == runs[1]  # the same seed, the same readings (lockstep)
    flat = [r[3] for r in runs[0]]
    assert all(abs(d - 1.2560) <= 0.0011 for d in flat) and len(set(flat)) > 1


def test_sonar_off_in_the_scenario(tmp_path):
    off = _scenario(tmp_path, "world:\n  sonar: {model: none}\n")
    with _robot(AMRISIM_ROOM, scenario=off) as rob:
        assert rob.next_state(timeout=2.0).sonar == {}
