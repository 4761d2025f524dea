"""Picking the emulated robot model: `patrolbot sim --model`, a mixed fleet, a scenario's
robot_model, `sim://?model=`; bad names are one line. Over real TCP, with the independent minimal
client (the emulator side) or the driver (sim://)."""

from __future__ import annotations

import signal

import pytest
from helpers_cli import cli, one_line, ready_lines, spawn
from minimal_client import MinimalClient

from patrolbot.app import simlink
from patrolbot.driver.robot import Robot
from patrolbot.errors import ConfigError, UsageError
from patrolbot.transport import parse_robot


def _identity(ep: dict) -> tuple[str, str, str]:
    """(SYNC2 subclass, CONFIG subclass, CONFIG serial) of one robot endpoint."""
    with MinimalClient.endpoint(ep) as c:
        ident = c.connect(enable=False)
        cfg = c.config()
        c.disconnect()
    return ident.subclass, cfg.subclass, cfg.serial


def _stop(proc) -> int:
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=20)
    return proc.returncode


def test_a_fleet_mixes_models_one_per_robot():
    proc = spawn("sim", "--port", "0", "--json", "--model", "p3dx-sh,p3at-sh,patrolbot-sh")
    try:
        eps = ready_lines(proc, 3)  # --robots defaults to the number of models listed
        assert [e["robot"] for e in eps] == ["emu0001", "emu0002", "emu0003"]
        got = [_identity(e) for e in eps]
        assert got == [("p3dx-sh", "p3dx-sh", "EMU0001"), ("p3at-sh", "p3at-sh", "EMU0002"),
                       ("patrolbot-sh", "patrolbot-sh", "EMU0003")]
    finally:
        rc = _stop(proc)
    assert rc == 0


def test_one_model_serves_every_robot():
    proc = spawn("sim", "--port", "0", "--json", "--robots", "2", "--model", "amigo-sh")
    try:
        eps = ready_lines(proc, 2)
        assert [_identity(e)[1:] for e in eps] == [("amigo-sh", "EMU0001"), ("amigo-sh", "EMU0002")]
    finally:
        assert _stop(proc) == 0


def test_the_scenario_names_the_model(tmp_path):
    sc = tmp_path / "amigo-demo.yaml"
    sc.write_text("name: amigo-demo\nrobot_model: amigo-sh\n")
    proc = spawn("sim", "--port", "0", "--json", "--scenario", str(sc))
    try:
        (ep,) = ready_lines(proc, 1)
        assert _identity(ep) == ("amigo-sh", "amigo-sh", "EMU0001")
    finally:
        assert _stop(proc) == 0


@pytest.mark.parametrize(("argv", "code", "needles"), [
    (["--model", "p3dz-sh"], 78, ["unknown robot model 'p3dz-sh'", "known models are", "amigo-sh",
                                  "p3dx-sh", "patrolbot-sh", "powerbot-sh"]),
    (["--model", "p3dx-sh,,p3at-sh"], 2, ["--model", "comma list"]),
    (["--robots", "2", "--model", "p3dx-sh,p3at-sh,amigo-sh"], 2, ["3 models for 2 robots"]),
    (["--model", "p3dx-sh", "--robot-config", "patrolbot"], 2, ["not allowed with argument"]),
    # the paper's uncertainty bounds are relative to the model: +3 kg on a 3.6 kg AmigoBot is far out
    (["--model", "amigo-sh", "--scenario", "case-b"], 78, ["case-b.yaml", "outside the paper's bound"]),
    (["--model", "p3dx-sh", "--set", "robot.client.sonar_count=8"], 78, ["p3dx-sh.yaml",
                                                                         "client.sonar_count"]),
])
def test_bad_model_choices_are_one_line(argv, code, needles):
    one_line(cli("sim", "--port", "0", *argv, timeout=30), code, *needles)


def test_a_scenario_with_an_unknown_model_names_its_key(tmp_path):
    sc = tmp_path / "bad.yaml"
    sc.write_text("robot_model: p3dz-sh\n")
    one_line(cli("sim", "--port", "0", "--scenario", str(sc), timeout=30), 78,
             "bad.yaml: robot_model: unknown robot model 'p3dz-sh'")


def test_sim_url_picks_the_model_for_the_driver():
    simlink.register()
    with Robot("sim://nominal?model=p3at-sh") as rob:
        assert rob.info is not None
        assert (rob.info.name, rob.info.subclass) == ("Pioneer 3-AT", "p3at-sh")
        assert rob.params is not None and rob.params.physical.drive == "skid-steer"
        st = rob.next_state(timeout=2.0)
        assert st is not None
    with Robot("sim://?model=p3dx") as rob:  # the older firmware: positions in 0.485 mm units
        assert rob.info.subclass == "p3dx" and rob.params.client.dist_conv == 0.485


def test_sim_url_options_are_checked():
    simlink.register()
    assert parse_robot("sim://case-b?model=p3dx-sh").target == "case-b"
    assert simlink.sim_query("sim://?model=amigo-sh") == {"model": "amigo-sh"}
    for bad, phrase in [("sim://?model=", "needs one value"), ("sim://?colour=red", "unknown sim:// option"),
                        ("sim://?model=a&model=b", "needs one value")]:
        with pytest.raises(UsageError, match=phrase):
            parse_robot(bad)
    with pytest.raises(UsageError, match="not both"):
        Robot("sim://?model=p3dx-sh", transport_options={"robot_params": "patrolbot"}).connect()
    with pytest.raises(ConfigError, match="unknown robot model 'nosuch'"):
        Robot("sim://?model=nosuch").connect()
