"""Lockstep busy-polling (RobotOptions.lockstep_spin_s, the emulator's lockstep_spin_s) changes
only how the two ends wait for each other, never what they say: a run polls or sleeps to the
same bytes. Over TCP to another process both ends poll by default; sim:// does not."""

import pytest

from patrolbot.app.runner import run_tracking
from patrolbot.errors import ConfigError
from patrolbot.options import RobotOptions
from patrolbot.params import load_robot_params
from patrolbot.robot import LOCKSTEP_SPIN_S, Robot
from sim_server.listeners import LOCKSTEP_SPIN_S as EMU_SPIN_S
from sim_server.server import EmulatorServer


@pytest.mark.parametrize("bad", [-0.001, 2.0, float("nan"), "1"])
def test_bad_spin_is_refused(bad):
    with pytest.raises(ConfigError, match="lockstep_spin_s"):
        RobotOptions(lockstep_spin_s=bad).check()


def test_defaults_poll_over_tcp_not_in_process():
    assert LOCKSTEP_SPIN_S > 0 and EMU_SPIN_S > 0
    assert Robot("tcp://127.0.0.1:9")._spin_s == LOCKSTEP_SPIN_S
    assert Robot("sim://nominal")._spin_s == 0.0
    assert Robot("tcp://127.0.0.1:9", lockstep_spin_s=0)._spin_s == 0.0
    params = load_robot_params("patrolbot")
    # the emulator polls only as the one robot of a lockstep server
    assert EmulatorServer(params, port=0, allow_lockstep=True, lockstep_spin_s=EMU_SPIN_S).lockstep_spin_s > 0
    assert EmulatorServer(params, port=0, allow_lockstep=False,
                          lockstep_spin_s=EMU_SPIN_S).lockstep_spin_s == 0
    assert EmulatorServer(params, port=0, robots=2, allow_lockstep=True,
                          lockstep_spin_s=EMU_SPIN_S).lockstep_spin_s == 0


def _run(spin_emu: float, spin_client: float):
    params = load_robot_params("patrolbot")
    with EmulatorServer(params, port=0, allow_lockstep=True, lockstep_spin_s=spin_emu) as srv:
        assert srv._threads[0].spin_s == spin_emu
        rob = Robot("tcp://" + srv.endpoints[0]["tcp"], lockstep=True, lockstep_spin_s=spin_client)
        rob.connect()
        try:
            return run_tracking(rob, "circle", settle_s=0.5, realtime=False)
        finally:
            rob.close()


def test_polling_and_sleeping_give_the_same_run():
    slept = _run(0.0, 0.0)
    polled = _run(EMU_SPIN_S, LOCKSTEP_SPIN_S)
    assert not slept.aborted and not polled.aborted
    assert slept.cycles == polled.cycles > 100
    assert slept.metrics == polled.metrics
