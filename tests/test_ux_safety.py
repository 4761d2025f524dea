"""Issue 11, part 1: inputs that would be dangerous on a real robot, run as a person runs them.

Each case is the command from the issue in a real subprocess: a value in the wrong unit is refused
with one line that names the likely mistake, the trajectory is summed up before the robot moves,
a robot that is not sim:// needs a confirmation (a real pty) or --yes, and --dry-run moves nothing
(checked on the emulator's side: no motion command reaches it).
"""

from __future__ import annotations

import time

import pytest
from helpers_cli import SHORT, cli, one_line
from helpers_emu import tcp_url
from helpers_pty import PtyProcess

from patrolbot.protocol.commands import Cmd

# real time, subprocesses or full runs: not in the fast subset (pytest -m "not slow")
pytestmark = pytest.mark.slow


def test_initial_error_typed_in_centimetres_is_refused_naming_the_unit():
    # issue: `--initial-error 30,30,0` (cm) completed with max|xe| 39 m and exit 0
    p = cli("run", "sim://", "--trajectory", "fig5", "--initial-error", "30,30,0", "--no-zenoh")
    line = one_line(p, 2, "--initial-error 30,30,0", "42.4 m off the reference", "metres",
                    "in centimetres that is 0.3,0.3,0")
    assert p.stdout == "", "nothing ran"
    one_line(cli("run", "sim://", "--trajectory", "fig5", "--initial-error", "0,0,270", "--no-zenoh"), 2,
             "degrees within -180..180")
    assert "patrolbot run: error:" in line


def test_waypoints_in_millimetres_are_refused_naming_the_unit(tmp_path):
    # issue: [[0,0],[1500,0],[3000,500]] was accepted: 7729 s, a 3 km drive
    (tmp_path / "mm.yaml").write_text("kind: spline\nwaypoints: [[0, 0], [1500, 0], [3000, 500]]\n")
    p = cli("run", "sim://", "--trajectory", str(tmp_path / "mm.yaml"), "--no-zenoh")
    one_line(p, 78, "mm.yaml", "spans 3000 x", "at most 50 m", "written in millimetres this path is 3 x",
             "--max-extent")
    # a long one: beyond --max-duration (the same path in metres is fine)
    (tmp_path / "m.yaml").write_text("kind: spline\nwaypoints: [[0, 0], [1.5, 0], [3.0, 0.5]]\n")
    metres = str(tmp_path / "m.yaml")
    one_line(cli("run", "sim://", "--trajectory", metres, "--no-zenoh", "--max-duration", "5"),
             78, "takes", "--max-duration")
    ok = cli("run", "sim://", "--trajectory", metres, "--no-zenoh", "--settle", "0", "--json")
    assert ok.returncode == 0, ok.stderr


def test_drive_speeds_in_the_wrong_unit_are_refused_and_nothing_moves(recorded_emulator):
    server, rec = recorded_emulator
    url = tcp_url(server)
    # issue: `drive ... --vel 0.3` (m/s) printed "driven 0.000 m", exit 0
    one_line(cli("drive", url, "--vel", "0.3", "--duration", "1"), 2,
             "--vel 0.3 mm/s is below the 1 mm/s resolution", "for 0.3 m/s give --vel 300")
    one_line(cli("drive", url, "--vel", "300", "--rotvel", "0.2", "--duration", "1"), 2,
             "--rotvel 0.2 deg/s", "for 0.2 rad/s give --rotvel 11.46")
    # above the robot's limit (TransVelMax 1500 from CONFIG): refused after connecting, not clipped
    one_line(cli("drive", url, "--vel", "3000", "--duration", "1"), 2, "above the robot's limit of 1500 mm/s")
    one_line(cli("drive", url, "--wheels", "10,10", "--duration", "1"), 2, "20 mm/s resolution of VEL2")
    assert rec.motion() == [], "a refused drive must not move the robot"
    assert abs(server.robot(0).truth()[0]) < 1e-9


def test_the_summary_comes_first_and_a_robot_that_is_not_sim_needs_yes(recorded_emulator, tmp_path):
    server, rec = recorded_emulator
    url = tcp_url(server)
    (tmp_path / "short.yaml").write_text(SHORT)
    traj = str(tmp_path / "short.yaml")
    # no terminal and no --yes: refused before the robot is even opened
    one_line(cli("run", url, "--trajectory", traj, "--no-zenoh"), 2, "not sim://", "--yes", "--dry-run")
    assert rec.commands() == [], "nothing may reach the robot before the confirmation"
    p = cli("run", url, "--trajectory", traj, "--no-zenoh", "--settle", "0.5", "--yes")
    assert p.returncode == 0, p.stderr
    first = p.stdout.splitlines()[0]
    from controller.trajectory import load_trajectory

    ref = load_trajectory(traj)
    w, h = ref.x.max() - ref.x.min(), ref.y.max() - ref.y.min()
    assert first.startswith(f"trajectory short: {ref.length:.2f} m in {ref.duration:.1f} s (+ 0.5 s "
                            f"settle), extent {w:.2f} x {h:.2f} m"), first
    assert f"peak {abs(ref.v).max():.2f} m/s ({abs(ref.v).max() * 1000:.0f} mm/s)" in first, first
    assert rec.motion(), "with --yes it ran"


def test_dry_run_checks_everything_and_no_motion_command_reaches_the_emulator(recorded_emulator, tmp_path):
    server, rec = recorded_emulator
    url = tcp_url(server)
    p = cli("run", url, "--trajectory", "fig5", "--dry-run", "--no-zenoh", "--log", str(tmp_path / "x.mcap"))
    assert p.returncode == 0, p.stderr
    out = p.stdout.splitlines()
    from controller.trajectory import load_trajectory

    fig5 = load_trajectory("fig5")
    assert out[0].startswith(f"trajectory fig5: {fig5.length:.2f} m in {fig5.duration:.1f} s"), out
    assert out[1].startswith(f"robot emu0001 (PatrolBot / patrolbot-sh) on {url}: battery 13.2 V, motors "
                             "disabled, limits 1500 mm/s and 300 deg/s"), out
    assert out[-1] == "dry run: nothing wrong found; nothing moved"
    assert rec.wait_for(Cmd.CLOSE, 1)  # it did connect (and closed cleanly) ...
    assert rec.motion() == [] and rec.commands(Cmd.ENABLE) and all(
        s.value == 0 for s in rec.commands(Cmd.ENABLE)), "... with the motors off and nothing moving"
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "x.mcap.active").exists()
    # checks fail the dry run like the run: bad gains, a missing log folder
    one_line(cli("run", url, "--trajectory", "fig5", "--dry-run", "--no-zenoh", "--gains", "kanayama"), 78,
             "kanayama gains")
    one_line(cli("run", url, "--trajectory", "fig5", "--dry-run", "--no-zenoh", "--log",
                 "/nonexistent/d/x.mcap"), 74, "does not exist")
    assert rec.motion() == []


def test_confirmation_on_a_terminal(recorded_emulator, tmp_path):
    server, rec = recorded_emulator
    url = tcp_url(server)
    (tmp_path / "short.yaml").write_text(SHORT)
    args = ["run", url, "--trajectory", str(tmp_path / "short.yaml"), "--no-zenoh", "--settle", "0.5"]
    no = PtyProcess(args)
    try:
        no.wait_for(r"Start\? \[y/N\]")
        assert "trajectory short:" in no.text()
        time.sleep(0.5)
        assert rec.commands() == [], "the robot is not opened while the question waits"
        no.send("n\r")
        assert no.wait(15) == 1
        no.wait_for("not started \\(not confirmed\\): nothing moved")
    finally:
        no.close()
    assert rec.commands() == []
    yes = PtyProcess(args)
    try:
        yes.wait_for(r"Start\? \[y/N\]")
        yes.send("y\r")
        assert yes.wait(60) == 0
        yes.wait_for("completed;")
    finally:
        yes.close()
    assert rec.motion()


def test_zenoh_cmd_vel_in_mm_s_gets_a_hint():
    from patrolbot.service.commands import CommandRejected, Limits, parse_command

    with pytest.raises(CommandRejected, match=r"cmd/vel takes m/s: 300 mm/s would be 0.3"):
        parse_command("vel", b'{"v": 300}', Limits(1.5, 5.2))
    with pytest.raises(CommandRejected, match=r"cmd/vel takes rad/s: 30 deg/s would be 0.5236"):
        parse_command("vel", b'{"w": 30}', Limits(1.5, 5.2))
    with pytest.raises(CommandRejected) as e:  # 3 m/s is just too fast: no unit hint
        parse_command("vel", b'{"v": 3}', Limits(1.5, 5.2))
    assert "takes" not in e.value.reason
