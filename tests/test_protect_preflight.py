"""The preflight with a map: the planned path (the reference placed where the run places it) swept by
the robot's body must keep the protective clearance from the map, or the plan is refused before
anything opens, with one line naming where (PathBlocked, exit 78)."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest
from helpers_cli import cli, one_line

from controller.trajectory import load_trajectory
from patrolbot.app.plan import RunRequest, at_connect, build_plan
from patrolbot.app.preflight import planned_path
from patrolbot.app.timebase import anchor_reference
from patrolbot.errors import PathBlocked, UsageError
from patrolbot.params import load_robot_params
from patrolbot.world import Box, format_map, make_map

# a room around fig5 from the origin (it spans 0..4.3 m by 0..4.2 m), walls at least 1.2 m off
ROOM = [(-1.5, -1.5, 5.8, -1.5), (5.8, -1.5, 5.8, 5.7), (5.8, 5.7, -1.5, 5.7), (-1.5, 5.7, -1.5, -1.5)]


def box(x0: float, y0: float, x1: float, y1: float) -> Box:
    return Box(((x0, y0), (x1, y0), (x1, y1), (x0, y1)), "crate")


@pytest.fixture()
def maps(tmp_path):
    """room.map (fig5 fits), crate.map (a box on fig5's first straight), wall.map (a wall across it)."""
    out = {}
    for name, m in (("room", make_map(lines=ROOM)),
                    ("crate", make_map(lines=ROOM, boxes=(box(1.6, -0.2, 2.0, 0.2),))),
                    ("wall", make_map(lines=[*ROOM, (2.5, -1.5, 2.5, 1.0)]))):
        path = tmp_path / f"{name}.map"
        path.write_text(format_map(m))
        out[name] = str(path)
    return out


def test_the_path_is_placed_where_the_run_places_it():
    ref = load_trajectory("fig5")
    pose, err = (1.0, -2.0, math.radians(30)), (0.3, -0.2, math.radians(10))
    poses = planned_path(ref, pose, err)
    placed = anchor_reference(ref, pose, err)
    assert tuple(poses[0]) == pose  # the robot's own start first
    assert np.allclose(poses[1:, 0], placed.x) and np.allclose(poses[1:, 1], placed.y)
    assert np.allclose(poses[1:, 2], placed.theta)
    # not anchored: as written in odometry, the odometry starting at its origin at the map pose
    raw = planned_path(ref, pose, anchor=False)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    assert np.allclose(raw[1:, 0], pose[0] + c * ref.x - s * ref.y)


def test_sim_with_a_map_checks_the_path_before_anything_opens(maps):
    build_plan(RunRequest("sim://", "fig5", map=maps["room"]))  # fits
    with pytest.raises(PathBlocked) as exc:
        build_plan(RunRequest("sim://", "fig5", map=maps["wall"]))
    msg = str(exc.value)
    assert "\n" not in msg and "refused before anything moved" in msg
    assert "runs into a line at (2.50," in msg and "s into the trajectory" in msg
    assert "the clearance is 0.25 m" in msg and "map pose (0.00, 0.00) m, 0 deg" in msg
    with pytest.raises(PathBlocked, match="a box"):
        build_plan(RunRequest("sim://", "fig5", map=maps["crate"]))
    # where the robot starts decides: 0.8 m to the left, fig5 passes the crate 0.38 m off
    build_plan(RunRequest("sim://", "fig5", map=maps["crate"], start=(0.0, 0.8, 0.0)))
    with pytest.raises(PathBlocked, match=r"passes 0.1\d m from a box"):
        build_plan(RunRequest("sim://", "fig5", map=maps["crate"], start=(0.0, 0.5, 0.0)))
    # ... and the initial error places the reference, as the run does
    with pytest.raises(PathBlocked):
        build_plan(RunRequest("sim://", "fig5", map=maps["room"], initial_error=(0.0, 1.3, 0.0)))
    # the protection off, or a smaller clearance: no check / the smaller one
    build_plan(RunRequest("sim://", "fig5", map=maps["crate"], protect=False))
    with pytest.raises(PathBlocked, match="the clearance is 0.05 m"):
        build_plan(RunRequest("sim://", "fig5", map=maps["crate"], clearance_m=0.05))


def test_a_real_robot_is_checked_at_the_map_pose_it_is_given(maps):
    # its model named: checked with that body before anything opens
    with pytest.raises(PathBlocked, match=r"map pose \(0.00, 0.00\) m"):
        build_plan(RunRequest("tcp://127.0.0.1:9", "fig5", map=maps["wall"], map_pose=(0.0, 0.0, 0.0),
                              robot_params="patrolbot"))
    build_plan(RunRequest("tcp://127.0.0.1:9", "fig5", map=maps["wall"], robot_params="patrolbot"))  # no pose
    # its model learnt at connect: checked then, with the body of the robot that answered, before
    # its first command (a small AmigoBot may pass where the PatrolBot would not)
    plan = build_plan(RunRequest("tcp://127.0.0.1:9", "fig5", map=maps["wall"], map_pose=(0.0, 0.0, 0.0)))
    with pytest.raises(PathBlocked, match=r"map pose \(0.00, 0.00\) m"):
        at_connect(plan, load_robot_params("patrolbot"))
    off = build_plan(RunRequest("tcp://127.0.0.1:9", "fig5", map=maps["wall"], map_pose=(0.0, 0.0, 0.0),
                                protect=False))
    at_connect(off, load_robot_params("patrolbot"))  # the protection off: nothing to check
    with pytest.raises(UsageError, match="--map-pose is for a real robot"):
        build_plan(RunRequest("sim://", "fig5", map=maps["room"], map_pose=(0.0, 0.0, 0.0)))


@pytest.mark.slow  # subprocesses
def test_the_command_line_refuses_it_with_exit_78_and_one_line(maps):
    lsock = socket.socket()
    lsock.bind(("127.0.0.1", 0))
    lsock.listen(1)
    lsock.settimeout(0.5)
    url = f"tcp://127.0.0.1:{lsock.getsockname()[1]}"
    try:
        p = cli("run", url, "--trajectory", "fig5", "--map", maps["wall"], "--map-pose", "0,0,0", "--yes",
                "--robot-params", "patrolbot")
        one_line(p, 78, "refused before anything moved", "runs into a line at (2.50,")
        with pytest.raises(TimeoutError):
            lsock.accept()  # the robot was never even connected to
    finally:
        lsock.close()
    p = cli("run", "sim://", "--trajectory", "fig5", "--map", maps["crate"])
    one_line(p, 78, "refused before anything moved", "a box")
    p = cli("run", url, "--trajectory", "fig5", "--map-pose", "0,0,0", "--yes")
    one_line(p, 2, "--map-pose", "--map")
    p = cli("run", "sim://", "--trajectory", "fig5", "--map", maps["room"], "--on-obstacle", "wait")
    one_line(p, 2, "on-obstacle 'wait'", "wait:S")


def test_protect_and_clearance_come_from_flags_and_serve_config(tmp_path):
    from patrolbot.cli import _serve_config, build_parser
    from patrolbot.cli._common import protect_options

    f = tmp_path / "s.yaml"
    f.write_text("robot: sim://\nprotect: off\nclearance_m: 0.4\n")
    args = build_parser().parse_args(["serve", "--config", str(f)])
    _serve_config.apply(args)
    assert protect_options(args) == {"protect": False, "protect_clearance_m": 0.4}
    args = build_parser().parse_args(["serve", "--config", str(f), "--protect", "on", "--clearance", "0.3"])
    _serve_config.apply(args)
    assert protect_options(args) == {"protect": True, "protect_clearance_m": 0.3}  # the flags win
    for cmd in (["drive", "sim://", "--vel", "100", "--duration", "1"], ["teleop", "sim://"],
                ["run", "sim://", "--trajectory", "fig5"]):
        args = build_parser().parse_args([*cmd, "--protect", "off"])
        assert protect_options(args) == {"protect": False}
    f.write_text("robot: sim://\nclearance_m: 3\n")
    from patrolbot.errors import ConfigError

    with pytest.raises(ConfigError, match="clearance_m"):
        _serve_config.apply(build_parser().parse_args(["serve", "--config", str(f)]))


@pytest.mark.slow  # subprocesses
def test_drive_with_protect_off_warns_and_a_bad_clearance_is_refused():
    p = cli("drive", "sim://", "--vel", "100", "--duration", "0.3", "--protect", "off")
    assert p.returncode == 0 and "protection is off" in p.stderr, p.stderr
    one_line(cli("drive", "sim://", "--vel", "100", "--duration", "0.3", "--clearance", "3"), 2,
             "--clearance must be 0..2 metres")
    one_line(cli("teleop", "--zenoh", "emu0001", "--protect", "off"), 2, "--protect/--clearance apply to a "
             "robot driven directly")


@pytest.mark.slow  # subprocesses
def test_a_run_with_protect_off_says_so_in_json_and_under_table_ii(tmp_path):
    import json

    from helpers_cli import SHORT

    short = tmp_path / "short.yaml"
    short.write_text(SHORT)
    p = cli("run", "sim://", "--trajectory", str(short), "--settle", "0.5", "--protect", "off", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout.strip().splitlines()[-1])
    assert out["protection"]["enabled"] is False and out["protection"]["limited_cycles"] == 0
    assert "protection is off" in p.stderr
    p = cli("run", "sim://", "--trajectory", str(short), "--settle", "0.5", "--protect", "off")
    assert "protection: OFF (--protect off)" in p.stdout
    p = cli("run", "sim://", "--trajectory", str(short), "--settle", "0.5")
    assert p.returncode == 0 and "protection:" not in p.stdout  # on, and nothing limited it: as before


def test_cmd_run_takes_on_obstacle_as_the_command_line_does():
    import json

    from patrolbot.errors import CommandRejected
    from patrolbot.service.commands import Limits, Run, parse_command
    from patrolbot.service.runs import prepare_run

    lim = Limits.from_robot(1500, 300)
    cmd = parse_command("run", json.dumps({"trajectory": "fig5", "on_obstacle": "wait:3"}).encode(), lim)
    assert isinstance(cmd, Run) and cmd.on_obstacle == "wait:3"
    assert prepare_run(cmd, lim, load_robot_params("patrolbot")).loop.obstacle_wait_s == 3.0
    assert parse_command("run", b'{"trajectory": "fig5"}', lim).on_obstacle == "abort"
    with pytest.raises(CommandRejected, match="abort or wait:S") as exc:
        parse_command("run", b'{"trajectory": "fig5", "on_obstacle": "wait:-1"}', lim)
    assert exc.value.kind == "rejected"
    with pytest.raises(CommandRejected, match="must be a string") as exc:
        parse_command("run", b'{"trajectory": "fig5", "on_obstacle": 5}', lim)
    assert exc.value.kind == "malformed"
