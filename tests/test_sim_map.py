"""The emulator in a map: the scenario's world keys, `--map`/`--start` on the command line and in the
run plan, the start at the map's RobotHome with the odometry at 0,0,0, bad maps and bad starts one
line each (exit 78). Over real TCP with the driver (sim://) or the independent minimal client."""

from __future__ import annotations

import json
import math
import signal

import pytest
from helpers_cli import SHORT, cli, one_line, spawn
from minimal_client import MinimalClient

from patrolbot.app import simlink
from patrolbot.app.plan import SIM_ONLY, plan_run
from patrolbot.driver.robot import Robot
from patrolbot.errors import ConfigError, UsageError
from patrolbot.params import load_robot_params
from patrolbot.protocol.commands import Cmd
from patrolbot.protocol.packets import SimStat
from patrolbot.world import load_map
from sim_server.scenario import load_scenario, with_start
from sim_server.server import EmulatorServer

BAD_MAP = "2D-Map\nLINES\n0 0 1000 0\n0 0 1000\nDATA\n"  # line 4: a LINES entry of three numbers


@pytest.fixture
def short(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    return path


@pytest.fixture
def bad_map(tmp_path):
    path = tmp_path / "bad.map"
    path.write_text(BAD_MAP)
    return path


def _server(scenario="nominal", **kw) -> EmulatorServer:
    return EmulatorServer(load_robot_params("patrolbot"), load_scenario(scenario), port=0, **kw)


# ---- the scenario's world keys ----------------------------------------------------------------------

def test_world_keys_of_a_scenario(tmp_path):
    (tmp_path / "lab.map").write_text("2D-Map\nCairn: RobotHome 500 -250 30 \"\" ICON \"home\"\n"
                                      "LINES\n-2000 -2000 2000 -2000\nDATA\n")
    sc = tmp_path / "lab.yaml"
    sc.write_text("world:\n  map: lab.map\n  start: [1.0, 0.5, 90]\n")
    s = load_scenario(sc)
    assert s.world.map == "lab.map" and s.start == (1.0, 0.5, 90.0)
    assert s.map_path() == tmp_path / "lab.map"  # a relative path: beside the scenario file
    assert load_scenario("nominal").world.map is None and load_scenario("nominal").start is None
    named = tmp_path / "named.yaml"
    named.write_text("world: {map: office}\n")
    assert load_scenario(named).map_path().name == "office.map"  # a name: on the search path
    both = tmp_path / "both.yaml"
    both.write_text("start_pose: [0, 0, 0]\nworld: {start: [1, 1, 0]}\n")
    with pytest.raises(ConfigError, match="both.yaml: start_pose and world.start both give the start"):
        load_scenario(both)
    typo = tmp_path / "typo.yaml"
    typo.write_text("world: {mapp: office}\n")
    with pytest.raises(ConfigError, match=r"typo.yaml: world: unknown key 'mapp'"):
        load_scenario(typo)
    missing = tmp_path / "missing.yaml"
    missing.write_text("world: {map: nowhere}\n")
    with pytest.raises(ConfigError, match=r"missing.yaml: world.map: unknown map 'nowhere'"):
        load_scenario(missing).map_path()


def test_the_robot_starts_at_robot_home_with_its_odometry_at_zero():
    with _server(world_map=load_map("room")) as srv:  # room.map: RobotHome -2000 0 0
        fw = srv.robot(0).firmware
        assert fw.truth == pytest.approx((-2.0, 0.0, 0.0))
        assert fw.odometry == (0.0, 0.0, 0.0)
        assert srv.world is not None and len(srv.world.map.lines) == 4
    sc = with_start(load_scenario("nominal"), (1.0, 0.5, 90.0))
    with EmulatorServer(load_robot_params("patrolbot"), sc, port=0, world_map=load_map("room")) as srv:
        assert srv.robot(0).firmware.truth == pytest.approx((1.0, 0.5, math.pi / 2))
        assert srv.robot(0).firmware.odometry == (0.0, 0.0, 0.0)
    with _server() as srv:  # no map: the origin, as always
        assert srv.world is None and srv.robot(0).firmware.truth == (0.0, 0.0, 0.0)


def test_a_fleet_shares_one_indexed_map():
    with _server(world_map=load_map("office"), robots=3) as srv:
        assert {id(srv.robot(i).firmware.world.world) for i in range(3)} == {id(srv.world)}  # type: ignore[union-attr]


@pytest.mark.parametrize("start, what", [((2.9, 0.0, 0.0), r"(line|point) at \(3.000"),
                                         ((2.5, 1.5, 0.0), "box at")])
def test_a_start_in_a_wall_or_a_box_is_refused(start, what):
    sc = with_start(load_scenario("nominal"), start)
    with pytest.raises(ConfigError, match=rf"room.map: the start \({start[0]:.3f}, {start[1]:.3f}\) m, "
                                          rf"0.0 deg puts the patrolbot-sh body into a {what}"):
        EmulatorServer(load_robot_params("patrolbot"), sc, port=0, world_map=load_map("room")).start()


# ---- the run plan ---------------------------------------------------------------------------------

def test_the_plan_loads_the_map_once_and_hands_it_to_the_emulator(short):
    plan = plan_run("sim://", short, map="room")
    assert plan.world_map is not None and len(plan.world_map.lines) == 4
    assert plan.options.transport_options["world_map"] is plan.world_map
    assert plan.scenario is not None and plan.scenario.world.map.endswith("room.map")
    assert "room.map" in [f.name for f in plan.files]  # attached to the run's log
    bare = plan_run("sim://", short)
    assert bare.world_map is None and "world_map" not in bare.options.transport_options
    # a real robot's map: loaded for the plan, nothing handed to its transport
    tcp = plan_run("tcp://127.0.0.1:1", short, map="corridor")
    assert tcp.world_map is not None and tcp.options.transport_options == {}
    started = plan_run("sim://", short, map="room", start=(1.0, 0.5, math.pi / 2))
    assert started.scenario is not None and started.scenario.start == pytest.approx((1.0, 0.5, 90.0))
    with pytest.raises(UsageError, match=f"^{SIM_ONLY['start']} needs a sim:// robot, not 'tcp://127.0.0.1:1'$"):
        plan_run("tcp://127.0.0.1:1", short, start=(1.0, 0.5, 0.0))


def test_the_plan_takes_the_scenarios_map(short, tmp_path):
    sc = tmp_path / "in-office.yaml"
    sc.write_text("world: {map: office, start: [3, 6, 0]}\n")
    # (protect=False: from there the short path passes a scan point closer than the clearance)
    plan = plan_run("sim://", short, scenario=str(sc), protect=False)
    assert plan.world_map is not None and len(plan.world_map.lines) == 26
    assert plan.options.transport_options["world_map"] is plan.world_map
    assert "office.map" in [f.name for f in plan.files]


def test_a_malformed_map_names_its_file_and_line(short, bad_map):
    with pytest.raises(ConfigError, match=rf"^{bad_map}: line 4: a LINES entry"):
        plan_run("sim://", short, map=str(bad_map))
    with pytest.raises(ConfigError, match="unknown map 'nowhere'"):
        plan_run("sim://", short, map="nowhere")


def test_a_run_in_a_map_starts_where_asked():
    simlink.register()
    opts = {"world_map": load_map("room"), "start": (1.0, 0.5, 90.0)}
    with Robot("sim://", transport_options=opts) as rob:
        st = rob.next_state(timeout=2.0)
        assert (st.x, st.y, st.theta) == (0.0, 0.0, 0.0)  # odometry: 0,0,0 as on a real robot
        assert st.truth is not None and (st.truth.x, st.truth.y, st.truth.theta) == pytest.approx(
            (1.0, 0.5, math.pi / 2))
    with pytest.raises(UsageError, match="start option must be"):
        Robot("sim://", transport_options={"start": (1.0, "north", 0.0)}).connect()
    with pytest.raises(UsageError, match="world_map option must be a loaded WorldMap"):
        Robot("sim://", transport_options={"world_map": "room"}).connect()


# ---- the command line -------------------------------------------------------------------------------

@pytest.mark.slow
def test_sim_serves_a_robot_in_the_map(tmp_path):
    proc = spawn("sim", "--port", "0", "--json", "--map", "room", "--start", "1.5,-0.5,180")
    try:
        ep = json.loads(proc.stdout.readline())
        with MinimalClient.endpoint(ep) as c:
            c.connect(enable=False)
            c.send(Cmd.SIM_STAT, 1)
            stat = c.wait_for(SimStat)
            assert (stat.true_x, stat.true_y, stat.true_th) == (1500, -500, 180)
            sip = c.sip()
            assert (sip.x, sip.y) == (0, 0)
            c.disconnect()
    finally:
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=20)
    assert proc.returncode == 0


@pytest.mark.slow
@pytest.mark.parametrize("argv, code, needles", [
    (["sim", "--port", "0", "--map", "{bad}"], 78, ["bad.map: line 4:"]),
    (["sim", "--port", "0", "--map", "nowhere"], 78, ["unknown map 'nowhere'", "office"]),
    (["sim", "--port", "0", "--map", "room", "--start", "3,0,0"], 78,
     ["room.map: the start (3.000, 0.000) m", "body into a"]),
    (["sim", "--port", "0", "--start", "1,north,0"], 2, ["--start '1,north,0': expected X_M,Y_M,DEG"]),
    (["drive", "tcp://127.0.0.1:1", "--map", "room", "--vel", "0", "--duration", "0"], 2,
     ["--map needs an emulator started here (sim://)"]),
    (["info", "sim://", "--map", "{bad}"], 78, ["bad.map: line 4:"]),
    (["run", "tcp://127.0.0.1:1", "--trajectory", "fig5", "--start", "1,1,0", "--no-zenoh"], 2,
     ["--start needs a sim:// robot"]),
    (["run", "sim://", "--trajectory", "fig5", "--map", "{bad}", "--no-zenoh"], 78, ["bad.map: line 4:"]),
    (["sweep", "--map", "{bad}", "--out", "{tmp}/sw"], 78, ["bad.map: line 4:"]),
])
def test_bad_maps_and_starts_are_one_line(argv, code, needles, bad_map, tmp_path):
    argv = [a.format(bad=bad_map, tmp=tmp_path) for a in argv]
    one_line(cli(*argv, timeout=60), code, *needles)


@pytest.mark.slow
def test_info_and_drive_start_their_emulator_in_the_map():
    p = cli("info", "sim://", "--map", "room", "--start", "1,0.5,90", "--json", timeout=60)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["robot"] == "sim://"
    p = cli("drive", "sim://", "--map", "room", "--start", "1,0.5,90", "--vel", "200", "--duration", "1",
            "--json", timeout=60)
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    # driving +y from (1, 0.5): the truth moved in the map, the odometry from 0,0,0 along its own x
    assert out["truth_final"]["y"] > 0.6 and out["truth_final"]["x"] == pytest.approx(1.0, abs=0.01)
    assert out["final"]["x"] > 0.1 and abs(out["final"]["y"]) < 0.01


def test_a_scenario_given_by_its_absolute_path(tmp_path):
    # sim:///abs/path.yaml (and --scenario /abs/path.yaml) once lost the leading slash
    sc = tmp_path / "lab.yaml"
    sc.write_text("name: lab\n")
    simlink.register()
    assert simlink.parse_sim(f"sim://{sc}").target == str(sc)
    assert simlink.parse_sim("sim://case-b/").target == "case-b"
    short = tmp_path / "short.yaml"
    short.write_text(SHORT)
    plan = plan_run("sim://", short, scenario=str(sc))
    assert plan.scenario is not None and plan.scenario.name == "lab"


@pytest.mark.parametrize("which", ["FULL", "EXTRAS"])
def test_maps_with_the_constructs_of_arias_and_amrisims_load_in_the_emulator(which, tmp_path):
    # the header constructs of AMRISim's AMROffice.map (FULL) and ARIA's columbia.map (EXTRAS): the
    # emulator reads the file, starts at its RobotHome and its sonar sees its walls
    import test_world_mapfile as fixtures

    path = tmp_path / f"{which.lower()}.map"
    path.write_text(getattr(fixtures, which))
    simlink.register()
    with Robot("sim://", transport_options={"world_map": load_map(str(path))}) as rob:
        st = rob.next_state(timeout=2.0)
        home = load_map(str(path)).home
        assert home is not None and (st.truth.x, st.truth.y, st.truth.theta) == pytest.approx(
            (home.x, home.y, home.theta))
        assert sorted(st.sonar) == list(range(16)) and all(0.1 <= d <= 5.0 for d in st.sonar.values())
        if which == "FULL":  # inside the 6 x 4 m walls: every ray meets something
            assert max(st.sonar.values()) < 5.0
