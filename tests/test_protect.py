"""The protective layer (patrolbot/driver/protect.py) on its own: the speed cap, what `guard` does to
each kind of command, the re-application on every state, the bumper latch, the settings; and a
closed loop (a plant braking at the robot's deceleration, one cycle of delay, the single-ray sonar
of patrolbot.world against a wall) that stops where the clearance says."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import pytest

from patrolbot.driver.commands import Command, Hold, Send
from patrolbot.driver.logs import RateLimitedWarning
from patrolbot.driver.options import RobotOptions
from patrolbot.driver.protect import Protector, speed_cap
from patrolbot.driver.state import StateDecoder
from patrolbot.errors import ConfigError
from patrolbot.params import Protection, load_robot_params
from patrolbot.protocol.commands import Cmd, decode_vel2, vel2_value
from patrolbot.protocol.packets import StandardSip
from patrolbot.world import Body, Pose, SonarLayout, World, make_map, sonar_ranges

PARAMS = load_robot_params("patrolbot")
P = PARAMS.protection
DECEL = PARAMS.firmware.trans_decel_mm_s2 / 1000.0
FRONT = 1 << 9  # front bumper segment 0 in the stall/bumper word
REAR = 1 << 1


class Rig:
    """A Protector on a stand-in intake, fed states decoded from SIPs as the driver decodes them."""

    def __init__(self, **options: object) -> None:
        self.intake = SimpleNamespace(params=PARAMS, info=None, connects=1)
        self.p = Protector(self.intake, RobotOptions(**options), RateLimitedWarning())  # type: ignore[arg-type]
        self.dec = StateDecoder(PARAMS.client)
        self.t = 0.0

    def state(self, sonar: dict[int, float] | None = None, bumpers: int = 0, x_mm: int = 0, v_mm_s: int = 0,
              th: int = 0, dt: float = 0.1):
        self.t += dt
        sip = StandardSip(x=x_mm, th=th, left_vel=v_mm_s, right_vel=v_mm_s, battery=130, flags=1,
                          stall_bumpers=bumpers,
                          sonar=tuple((i, int(round(r * 1000))) for i, r in (sonar or {}).items()))
        return self.dec.decode(sip, b"", self.t)

    def feed(self, **kw: object) -> Command | None:
        return self.p.on_state(self.state(**kw))  # type: ignore[arg-type]


def vel(mm_s: int, deg_s: int = 0) -> Command:
    return Command("vel_rotvel", (Hold(Cmd.VEL, mm_s), Hold(Cmd.RVEL, deg_s)), motion=True)


def wall(gap_m: float) -> dict[int, float]:
    """Sonar 3 and 4 (x 0.263 m, 10 degrees aside) facing a wall `gap_m` ahead of the body's front."""
    r = (gap_m + 0.2605 - 0.263) / math.cos(math.radians(10))
    return {3: r, 4: r}


# ---- the cap ----------------------------------------------------------------------------------------

def test_speed_cap_stops_at_the_clearance_and_slows_from_a_metre():
    assert speed_cap(P.clearance_m, P, DECEL) == 0.0
    assert speed_cap(0.1, P, DECEL) == 0.0
    assert 0.0 < speed_cap(P.clearance_m + 0.01, P, DECEL) < 0.05
    gaps = [P.clearance_m + 0.001 * k for k in range(1, 4000)]
    caps = [speed_cap(g, P, DECEL) for g in gaps]
    assert all(b >= a for a, b in zip(caps, caps[1:]))  # never less room for more distance
    inside = [c for g, c in zip(gaps, caps) if g < P.slow_from_m]
    assert max(inside) <= P.slow_speed_m_s + 1e-9
    # beyond the slow zone: what can still stop at the clearance after the reaction time
    for g in (1.5, 2.5, 4.0):
        v = speed_cap(g, P, DECEL)
        assert v * P.reaction_s + v * v / (2 * DECEL) == pytest.approx(g - P.clearance_m, rel=1e-9)


def test_protection_settings_are_checked():
    with pytest.raises(ValueError, match="slow_from_m"):
        Protection(clearance_m=0.5, slow_from_m=0.4)
    with pytest.raises(ConfigError, match="protect_clearance_m"):
        RobotOptions(protect_clearance_m=-0.1).check()
    with pytest.raises(ConfigError, match="protect_clearance_m"):
        RobotOptions(protect_clearance_m=float("nan")).check()


# ---- commands ----------------------------------------------------------------------------------------

def test_without_an_echo_every_command_goes_out_as_it_is():
    rig = Rig()
    for sonar in (None, {i: 5.0 for i in range(16)}):
        assert rig.feed(sonar=sonar) is None
        for c in (vel(400, 10), Command("vel2", (Hold(Cmd.VEL2, vel2_value(200, 400, 20)),), motion=True),
                  Command("move", (Send(Cmd.MOVE, 3000),), motion=True), vel(-300)):
            assert rig.p.guard(c, None) is c
            assert rig.feed(sonar=sonar) is None
    st = rig.p.status()
    assert st.limit == "none" and st.ahead is None and st.behind is None


def test_a_wall_ahead_caps_forward_speed_never_backward():
    rig = Rig()
    rig.feed(sonar=wall(0.6))
    st = rig.p.status()
    assert st.ahead is not None and st.ahead.sonar == (3, 4)
    assert st.ahead.distance_m == pytest.approx(0.6, abs=0.03)
    out = rig.p.guard(vel(400, 10), None)
    cap = speed_cap(st.ahead.distance_m, P, DECEL)
    assert out.ops[0] == Hold(Cmd.VEL, math.floor(cap * 1000)) and out.ops[1] == Hold(Cmd.RVEL, 10)
    st = rig.p.status()
    assert st.limit == "slow" and st.cause.startswith("obstacle 0.6")
    assert st.cause.endswith("ahead (sonar 3, 4)")
    assert st.wanted_m_s == 0.4 and st.allowed_m_s == pytest.approx(cap, abs=0.001)
    back = vel(-400)
    assert rig.p.guard(back, None) is back and rig.p.status().limit == "none"
    slow = vel(50)
    assert rig.p.guard(slow, None) is slow  # under the cap: unchanged


def test_the_held_setpoint_is_limited_again_on_each_state():
    rig = Rig()
    rig.feed()
    c = vel(400)
    assert rig.p.guard(c, None) is c
    assert rig.feed(sonar=wall(2.0)) is None  # 0.4 m/s can stop in 2 m: nothing to do
    sent = []
    for gap in (0.9, 0.6, 0.4, 0.3, 0.26):
        out = rig.feed(sonar=wall(gap))
        assert out is not None and out.name == "protect" and len(out.ops) == 1
        sent.append(out.ops[0].value)
        assert out.ops[0].cmd == Cmd.VEL
    assert sent == sorted(sent, reverse=True) and sent[0] <= 300
    out = rig.feed(sonar=wall(0.24))
    assert out is not None and out.ops == (Hold(Cmd.VEL, 0),)
    st = rig.p.status()
    assert st.limit == "stop" and st.cause.startswith("obstacle 0.2") and st.allowed_m_s == 0.0
    assert rig.feed(sonar=wall(0.24)) is None  # the same limit: nothing new to send
    out = rig.feed(sonar={i: 5.0 for i in range(16)})  # the obstacle went away
    assert out is not None and out.ops == (Hold(Cmd.VEL, 400),) and rig.p.status().limit == "none"


def test_stop_forgets_the_setpoint_and_a_reconnect_too():
    rig = Rig()
    rig.feed()
    rig.p.guard(vel(400), None)
    rig.p.guard(Command("stop", (Hold(Cmd.VEL, 0, force=True), Hold(Cmd.RVEL, 0, force=True))), None)
    assert rig.feed(sonar=wall(0.5)) is None  # nothing held: nothing to limit
    rig.p.guard(vel(400), None)
    rig.intake.connects = 2  # a new session holds nothing of the old one's
    assert rig.feed(sonar=wall(0.3)) is None


def test_vel2_keeps_the_turn_and_caps_the_mean():
    rig = Rig()
    rig.feed(sonar=wall(0.5))
    c = Command("vel2", (Hold(Cmd.VEL2, vel2_value(300, 500, 20)),), motion=True)
    out = rig.p.guard(c, None)
    left, right = decode_vel2(out.ops[0].value, 20)
    assert right - left == 200  # the same turn
    cap = speed_cap(rig.p.status().ahead.distance_m, P, DECEL)
    assert (left + right) / 2000 <= cap and (left + right) / 2000 > cap - 0.02
    rig.feed(sonar=wall(0.2))
    out = rig.feed(sonar=wall(0.2))  # held: limited on the state
    left, right = decode_vel2(rig.p._want.sent, 20)  # noqa: SLF001
    assert left + right == 0 and right - left == 200  # turning on the spot is still allowed


def test_move_is_cut_to_end_at_the_clearance():
    rig = Rig()
    rig.feed(sonar=wall(1.0))
    out = rig.p.guard(Command("move", (Send(Cmd.MOVE, 3000),), motion=True), None)
    gap = rig.p.status().ahead.distance_m
    assert out.ops[0] == Send(Cmd.MOVE, math.floor((gap - P.clearance_m) * 1000))
    back = Command("move", (Send(Cmd.MOVE, -3000),), motion=True)
    assert rig.p.guard(back, None) is back
    # a move under way towards an obstacle that came into the clearance: stopped
    rig.p.guard(Command("move", (Send(Cmd.MOVE, 500),), motion=True), None)
    out = rig.feed(sonar=wall(0.2), v_mm_s=200)
    assert out is not None and out.ops == (Hold(Cmd.VEL, 0, force=True), Hold(Cmd.RVEL, 0, force=True))


def test_a_bumper_stops_and_disables_until_enabled():
    rig = Rig()
    rig.feed()
    rig.p.guard(vel(300), None)
    out = rig.feed(bumpers=FRONT | 0x0101)  # the stall bits are not bumpers; front segment 0 is
    assert out is not None and out.name == "protect_bumper" and out.motors is False
    assert out.ops == (Hold(Cmd.VEL, 0, force=True), Hold(Cmd.RVEL, 0, force=True), Send(Cmd.ENABLE, 0))
    st = rig.p.status()
    assert st.latched and st.limit == "bumper" and st.cause.startswith("front bumper 0 pressed")
    assert rig.feed(bumpers=FRONT) is None  # still pressed: no second latch
    rig.p.guard(Command("enable", (Send(Cmd.ENABLE, 1),), motors=True), None)
    assert not rig.p.latched and rig.p.status().limit == "none"
    assert rig.feed(bumpers=FRONT) is None  # pressed at the enable: known, no new latch
    out = rig.p.guard(vel(200), None)
    assert out.ops[0] == Hold(Cmd.VEL, 0)  # but not forwards into it
    assert rig.p.status().cause == "front bumper pressed"
    back = vel(-200)
    assert rig.p.guard(back, None) is back  # backing away is allowed
    assert rig.feed() is None  # let go
    out = rig.feed(bumpers=REAR << 2)  # rear segment 2 closes: a new latch
    assert out is not None and out.motors is False and rig.p.status().cause.startswith("rear bumper 2")


def test_bumpers_can_be_left_to_the_firmware():
    rig = Rig()
    rig.intake.params = replace(PARAMS, protection=replace(P, bumpers=False))
    rig.feed()
    assert rig.feed(bumpers=FRONT) is None and not rig.p.latched


def test_protection_off_changes_nothing_and_says_so(caplog):
    rig = Rig(protect=False)
    with caplog.at_level("WARNING", "patrolbot.robot"):
        rig.feed(sonar=wall(0.1))
    assert any("protection is off" in r.getMessage() for r in caplog.records)
    c = vel(400)
    assert rig.p.guard(c, None) is c
    assert rig.feed(sonar=wall(0.1), bumpers=FRONT) is None
    st = rig.p.status()
    assert not st.enabled and st.limit == "off"
    # the parameter file may turn it off too; the option wins over it
    rig = Rig(protect=True)
    rig.intake.params = replace(PARAMS, protection=replace(P, enabled=False))
    rig.feed(sonar=wall(0.5))
    assert rig.p.guard(vel(400), None).ops[0].value < 400


def test_the_clearance_option_wins_over_the_file():
    rig = Rig(protect_clearance_m=0.5)
    rig.feed(sonar=wall(0.45))
    assert rig.p.guard(vel(300), None).ops[0].value == 0
    assert rig.p.status().clearance_m == 0.5
    rig = Rig()
    rig.feed(sonar=wall(0.45))
    assert rig.p.guard(vel(300), None).ops[0].value > 0


def test_old_readings_are_shortened_by_the_drive_and_dropped_when_stale_or_turned():
    rig = Rig()
    rig.feed(sonar=wall(1.5), x_mm=0)
    rig.feed(x_mm=500)  # no reading this SIP: the old one, 0.5 m nearer now
    assert rig.p.status().ahead.distance_m == pytest.approx(1.0, abs=0.03)
    rig.feed(x_mm=500, dt=1.2)  # older than reading_max_age_s
    assert rig.p.status().ahead is None
    rig.feed(sonar=wall(1.0))
    rig.feed(th=int(4096 * 20 / 360))  # a 20 degree turn: the ring looks elsewhere now
    assert rig.p.status().ahead is None


# ---- closed loop -------------------------------------------------------------------------------------

@pytest.mark.parametrize("v0", [0.3, 0.4, 0.8])
def test_driven_at_a_wall_it_stops_at_the_clearance(v0):
    """A plant that follows VEL at the firmware's deceleration, one cycle late, sensed by the
    single-ray sonar: the body stops between 0.2 and 0.3 m from the wall."""
    world = World(make_map(lines=[(3.0, -2.0, 3.0, 2.0)]))
    layout = SonarLayout.from_degrees([(x / 1000, y / 1000, th) for x, y, th in PARAMS.sonar.units])
    body = Body.from_points(PARAMS.body.polygon_m)
    rig = Rig()
    x, v, pending, acc = 0.0, v0, None, DECEL
    rig.p.guard(vel(int(v0 * 1000)), None)
    setpoint = v0
    for _ in range(400):
        ranges = sonar_ranges(world, Pose(x, 0.0, 0.0), layout)
        out = rig.feed(sonar={i: float(r) for i, r in enumerate(ranges)}, x_mm=int(round(x * 1000)),
                       v_mm_s=int(v * 1000))
        if pending is not None:
            setpoint = pending
        pending = out.ops[0].value / 1000.0 if out is not None else None
        for _ in range(10):  # 0.1 s in 10 ms steps toward the setpoint at the deceleration
            v = max(setpoint, v - acc * 0.01) if setpoint < v else min(setpoint, v + acc * 0.01)
            x += v * 0.01
        if v == 0.0 and setpoint == 0.0:
            break
    gap = 3.0 - (x + body.front)
    assert v == 0.0 and 0.2 <= gap <= 0.3, gap


# ---- what it reports ----------------------------------------------------------------------------------

def test_its_reports_validate_against_the_schemas_with_one_type_a_field():
    import json

    import jsonschema

    from patrolbot.app.obstacle import ProtectTally
    from patrolbot.telemetry import records as r
    from patrolbot.telemetry.schemas import schema

    METRICS = ("max_xe_m", "rms_xe_m", "max_ye_m", "rms_ye_m", "max_theta_e_deg", "rms_theta_e_rad",
               "convergence_s")
    rig = Rig()
    rig.feed(sonar={**wall(0.4), 11: 0.8})
    rig.p.guard(vel(400), None)
    st = rig.p.status()
    assert st.ahead is not None and st.behind is not None
    tally = ProtectTally()
    assert tally.add(st, 3.0) == "speed limited: " + st.cause + " (t 3.0 s)"
    payloads = {
        "state/link": r.link(1, "connected", {"sips": 3}, st.as_dict()),
        "control/command": r.command(1, 0.4, 0.0, 0.4, 0.4, 0.0, 0.0, st.limit, st.cause, st.allowed_m_s),
        "control/summary": r.run_summary(1, {"metrics": {**dict.fromkeys(METRICS, 0.1),
                                                         "convergence_s": None},
                                             "truth_metrics": None,
                                             "aborted": True,
                                             "reason": st.cause, "protection": tally.summary()}),
    }
    payloads["state/link"]["protection"].pop("behind_m")  # an echo missing one way: left out
    payloads["state/link"]["protection"].pop("behind_sonar")
    for stream, payload in payloads.items():
        rec = r.make_record("emu0001", stream, payload, 1)
        sch = schema(rec.schema_name)
        jsonschema.validate(json.loads(rec.data), sch, cls=jsonschema.Draft202012Validator)

    def single_typed(node: object) -> None:
        if isinstance(node, dict):
            assert "anyOf" not in node and not isinstance(node.get("type"), list)
            for v in node.values():
                single_typed(v)
        elif isinstance(node, list):
            for v in node:
                single_typed(v)

    s = schema("patrolbot.LinkHealth")["properties"]["protection"]
    single_typed(s)
    single_typed(schema("patrolbot.RunSummary")["properties"]["protection"])
    cmd = schema("patrolbot.ControlCommand")["properties"]
    single_typed({k: cmd[k] for k in ("limit", "limit_cause", "v_sent")})
    with pytest.raises(jsonschema.ValidationError):
        bad = {**payloads["control/command"], "limit": "maybe"}
        jsonschema.validate(bad, schema("patrolbot.ControlCommand"))


def test_path_watch_answers_as_nearest_in_path():
    import random

    from patrolbot.world import PathWatch, nearest_in_path

    rng = random.Random(3)
    bodies = [Body.from_points(PARAMS.body.polygon_m), Body.rectangle(0.3, 0.2, 0.25),
              Body.from_points([(0.3, 0.2), (0.1, 0.0), (0.3, -0.2), (-0.2, -0.2), (-0.2, 0.2)])]  # concave
    layout = SonarLayout.from_degrees([(x / 1000, y / 1000, th) for x, y, th in PARAMS.sonar.units])
    for body in bodies:
        for margin in (0.0, 0.05):
            watch = PathWatch(layout, body, margin, 5.0)
            for _ in range(120):
                readings = {i: rng.choice([5.0, rng.uniform(0.1, 3.0)]) for i in rng.sample(range(16), 8)}
                for d in (1, -1):
                    a, b = watch.nearest(readings, d), nearest_in_path(readings, layout, body, d, margin, 5.0)
                    assert (a is None) == (b is None)
                    if a is not None:
                        assert a.sonar == b.sonar and a.distance_m == pytest.approx(b.distance_m, abs=1e-6)


def test_path_watch_answers_as_nearest_in_path_on_every_ring_and_at_range_zero():
    """Every model's ring with all its transducers reading, ranges on the millimetre as a SIP gives
    them, and 0 (a reading the layer has shortened by the distance driven since): the same as the
    reference, to the micrometre (the table's stretches start at 0, so 0 is on an end)."""
    import random

    from patrolbot.params import load_robot_params
    from patrolbot.world import PathWatch, nearest_in_path

    rng = random.Random(11)
    for model in ("patrolbot", "p3dx", "powerbot-sh", "amigo-sh"):
        p = load_robot_params(model)
        layout = SonarLayout.from_degrees([(x / 1000, y / 1000, th) for x, y, th in p.sonar.units])
        body = Body.from_points(p.body.polygon_m)
        watch = PathWatch(layout, body, 0.05, 5.0)
        n = len(layout)
        for k in range(150):
            readings = {i: round(rng.uniform(0.0, 2.5), 3) for i in range(n)}
            if k % 3 == 0:
                readings[rng.randrange(n)] = 0.0
            for d in (1, -1):
                a, b = watch.nearest(readings, d), nearest_in_path(readings, layout, body, d, 0.05, 5.0)
                assert (a is None) == (b is None), (model, readings, d)
                if a is not None:
                    assert a.distance_m == pytest.approx(b.distance_m, abs=1e-6), (model, readings, d)
                    assert a.sonar == b.sonar, (model, readings, d)


def test_path_watch_repeats_its_answer_only_for_the_same_echoes():
    """A robot at rest gets the last answer again; any change of an echo (a dict changed in place
    too) is worked out afresh, never a stale obstacle."""
    from patrolbot.world import PathWatch, nearest_in_path

    layout = SonarLayout.from_degrees([(x / 1000, y / 1000, th) for x, y, th in PARAMS.sonar.units])
    body = Body.from_points(PARAMS.body.polygon_m)
    watch = PathWatch(layout, body, 0.05, 5.0)
    readings = {3: 0.8, 4: 0.9, 11: 1.5, 12: 5.0}
    first = watch.both(readings)
    assert first[0] is not None and first[0].sonar == (3,)
    assert watch.both(dict(readings)) == first
    readings[3] = 0.4  # the same dict, changed in place
    ahead, _ = watch.both(readings)
    want = nearest_in_path(readings, layout, body, 1, 0.05, 5.0)
    assert ahead is not None and want is not None
    assert ahead.distance_m == pytest.approx(want.distance_m, abs=1e-9) and ahead.sonar == want.sonar
    assert ahead.distance_m < first[0].distance_m
    readings.update({3: 5.0, 4: 5.0})  # the echoes ahead gone: nothing ahead any more
    assert watch.both(readings)[0] is None and watch.both({}) == (None, None)


def test_the_layer_is_set_up_when_connect_returns_not_in_the_first_cycle():
    """The handshake names the robot's parameter set; the layer builds its path tables then, under
    the link's lock, so that a run's first cycle (a fleet's first cycles all at once) does not."""
    from patrolbot.app import simlink
    from patrolbot.driver.robot import Robot
    from patrolbot.world import load_map

    simlink.register()
    with Robot("sim://", transport_options={"world_map": load_map("room")}) as rob:  # connects
        layer = rob._protect
        assert layer._watch is not None and layer._params is not None
        watch = layer._watch
        rob.next_state(timeout=2.0)
        assert layer._watch is watch  # the first state set nothing up again
