"""The compiled driving loop (the `fast` extra) gives the interpreted loop's numbers to the last bit,
and is loaded only where it pays, never in the middle of a drive."""

from __future__ import annotations

import random
import subprocess
import sys

import pytest
from helpers_extras import needs

from patrolbot.params import load_robot_params
from sim_server import fast_plant
from sim_server.plant import Plant
from sim_server.scenario import Friction, Geometry, OdometryNoise, Scenario, Timing


@pytest.fixture(scope="module")
def kernel():
    k = fast_plant.kernel()
    if k is None:
        pytest.skip("the compiled loop is off here (PATROLBOT_NUMBA=0)")
    return k


def _pair(scenario: Scenario, model: str = "patrolbot") -> tuple[Plant, Plant]:
    params = load_robot_params(model)
    out = []
    for compiled in (True, False):
        p = Plant(params, scenario, 7)
        p.motors_enabled = True
        p.driving_compiled = compiled
        if scenario.timing.model == "stage":  # updates inside the steps: the loop stops and resumes
            p.use_updates(0.1, True, 1.5, 2.5)
        out.append(p)
    return out[0], out[1]


def _same(a: Plant, b: Plant) -> dict:
    skip = ("_rng_slip", "_rng_odo", "scenario", "params", "driving_compiled")
    return {k: (v, vars(b)[k]) for k, v in vars(a).items() if k not in skip and v != vars(b)[k]}


@needs("fast")
@pytest.mark.parametrize("scenario", [
    Scenario(),
    Scenario(friction=Friction(coulomb_nm=0.8, viscous_nm_s=0.05)),
    Scenario(geometry=Geometry(left_radius_pct=1.0, right_radius_pct=-0.5, track_pct=2.0)),
    Scenario(timing=Timing(model="stage"), odometry_noise=OdometryNoise(mode="each_update")),
])
def test_the_compiled_loop_drives_to_the_interpreted_loops_last_bit(kernel, scenario):
    fast, slow = _pair(scenario)
    for p in (fast, slow):  # steep ramps: the wheel torques reach their limit
        p.acc_v = p.dec_v = 8.0
        p.acc_w = p.dec_w = 30.0
    plan = [(0.3, 0.0)] * 20 + [(0.6, 0.8)] * 15 + [(-0.2, -1.5)] * 10 + [(2.0, 3.0)] * 10 + [(0.0, 0.0)] * 30
    saturated = False
    for v, w in plan:
        for p in (fast, slow):
            p.set_velocity(v, w)
            p.advance(0.1)
        assert not _same(fast, slow)
        saturated = saturated or abs(fast.tq_left) == fast.torque_limit
    assert fast.x != 0.0 and fast.v == fast.w == 0.0
    assert saturated or scenario.timing.model == "stage"  # (the stepped velocities stay within it)


@needs("fast")
@pytest.mark.parametrize("model", ["patrolbot", "p3dx"])
def test_random_drives_in_odd_chunks_agree_bit_for_bit(kernel, model, monkeypatch):
    calls: list[int] = []
    monkeypatch.setattr(fast_plant, "_kernel", lambda *a: calls.append(a[1]) or kernel(*a))
    rng = random.Random(model)
    stage = Scenario(timing=Timing(model="stage"), odometry_noise=OdometryNoise(mode="each_update"))
    fast, slow = _pair(stage, model)
    for _ in range(300):
        v, w = rng.uniform(-1.2, 1.2), rng.uniform(-3.0, 3.0)
        dt = rng.choice([0.001, 0.013, 0.05, 0.1, 0.237])  # remainders carried, updates mid-call
        for p in (fast, slow):
            p.set_velocity(v, w)
            p.advance(dt)
        assert not _same(fast, slow)
    assert fast.os != 0.0
    assert len(calls) > 300 and any(calls)  # compiled throughout, resumed after updates mid-call


def test_a_plant_never_loads_numba_itself():
    code = ("import sys\nfrom patrolbot.params import load_robot_params\nfrom sim_server.plant import Plant\n"
            "from sim_server import fast_plant\n"
            "p = Plant(load_robot_params('patrolbot')); p.motors_enabled = True\n"
            "p.set_velocity(0.5, 0.2)\n[p.advance(0.1) for _ in range(20)]\n"
            "assert p.x > 0.5 and fast_plant.loaded() is None and 'numba' not in sys.modules\n"
            "print('ok')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


@needs("fast")
def test_an_emulator_of_a_fleet_loads_the_compiled_loop_before_any_drive():
    code = ("from patrolbot.params import load_robot_params\nfrom sim_server import fast_plant\n"
            "from sim_server.server import EmulatorServer\n"
            "from patrolbot.world import fast\n"
            "EmulatorServer(load_robot_params('patrolbot'), port=0, robots=2)\n"
            "print(fast_plant.loaded() is not None, fast.available())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    # loaded unless switched off (PATROLBOT_NUMBA=0: the interpreted loop, as without numba)
    assert out.returncode == 0 and out.stdout.split() in (["True", "True"], ["False", "False"]), out.stderr
