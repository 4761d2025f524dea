"""telemetry.cycle (the loop's hot path) gives exactly the records of the builders it stands for."""

from __future__ import annotations

import math
import random

import pytest

from controller.laws.base import ControlOutput
from controller.trajectories.reference import RefSample
from patrolbot.driver.odometry import EncoderPose
from patrolbot.driver.protect import ProtectStatus
from patrolbot.driver.state import LinkHealth, StateDecoder, Truth
from patrolbot.params import ClientParams
from patrolbot.protocol.packets import StandardSip
from patrolbot.telemetry import adapters as ad
from patrolbot.telemetry import records as r
from patrolbot.telemetry.bus import TelemetryBus
from patrolbot.telemetry.cycle import CycleRecords
from patrolbot.world import PathObstacle


def _state(rng: random.Random, encoder: bool, truth: bool):
    dec = StateDecoder(ClientParams())
    sip = StandardSip(
        x=rng.randrange(65536), y=rng.randrange(65536), th=rng.randrange(-2048, 2048),
        left_vel=rng.randrange(-700, 700), right_vel=rng.randrange(-700, 700), battery=rng.randrange(256),
        stall_bumpers=rng.choice([0, 1, 0x100, 0x7E03]), flags=rng.choice([0, 1, 0x21]),
        sonar=((0, 1500), (3, 2500)) if rng.random() < 0.5 else (), moving=rng.random() < 0.5,
        grip_state=0, anport=0, analog=0, digin=0, digout=0, battery_x10=rng.randrange(1000),
        charge_state=rng.randrange(3), rot_vel=rng.randrange(-900, 900), fault_flags=0, lat_vel=0,
        temperature=-128, state_of_charge=rng.randrange(101), uctime=rng.randrange(1 << 32))
    enc_pose = (EncoderPose(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3), 0.0, 1.0)
                if encoder else None)
    tr = Truth(rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3)) if truth else None
    ticks = (rng.randrange(-(1 << 31), 1 << 31), rng.randrange(-(1 << 31), 1 << 31)) if encoder else None
    return dec.decode(sip, sip.encode(), rng.uniform(0, 100), ticks, enc_pose, tr)


def _inputs(rng: random.Random):
    ref = RefSample(*(rng.uniform(-3, 3) for _ in range(8)))
    out = ControlOutput(*(rng.uniform(-2, 2) for _ in range(13)))
    health = LinkHealth(state=rng.choice(["connected", "lost"]), sip_rate_hz=rng.uniform(0, 11),
                        last_sip_age_s=rng.choice([None, 0.01, math.inf]), sips=rng.randrange(10**6),
                        packets=5, checksum_errors=1, dropped_bytes=0, reconnects=0, refused_commands=0,
                        clipped_commands=2, missed_states=0, baud=rng.choice([None, 38400]), resteps=3,
                        duplicate_cycles=0)
    return ref, out, health


def _protection(rng: random.Random) -> ProtectStatus | None:
    """None (no layer), or a status with what the layer may say."""
    kind = rng.choice([None, "none", "slow", "stop", "bumper", "off"])
    if kind is None:
        return None
    gap = PathObstacle(rng.uniform(0, 3), (3, 4), (1.0, 0.0)) if rng.random() < 0.7 else None
    return ProtectStatus(kind != "off", kind, "" if kind in ("none", "off") else "obstacle 0.42 m ahead",
                         gap, None, rng.uniform(-1, 1), rng.uniform(-1, 1), kind == "bumper", 0.25, 3)


def _builders(rid, t_ns, st, pose, src, health, ref, out, R, period, late, missed, lat, truth, prot=None):
    items = ad.state_payloads(st, t_ns, src, pose)
    items += ad.link_payload(health, t_ns, None if prot is None else prot.as_dict())
    items += ad.control_payloads(t_ns, ref, out, wheel_radius=R, period_s=period, late=late, missed=missed,
                                 sip_to_command_s=lat, protection=prot)
    if truth is not None:
        items += ad.truth_payload(t_ns, st.robot_time, truth[:3], truth[3], truth[4])
    return [r.make_record(rid, s, p, t_ns) for s, p in items]


@pytest.mark.parametrize("seed", range(40))
def test_the_same_records_as_the_builders(seed):
    rng = random.Random(seed)
    st = _state(rng, encoder=seed % 2 == 0, truth=seed % 3 == 0)
    ref, out, health = _inputs(rng)
    pose = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3.2, 3.2))
    truth = tuple(rng.uniform(-3, 3) for _ in range(5)) if seed % 3 == 0 else None
    lat = None if seed % 4 == 0 else rng.uniform(0, 0.01)
    t_ns = 1_765_000_000_000_000_000 + rng.randrange(10**12)
    args = (t_ns, st, pose, rng.choice(["sip", "encoder"]), health, ref, out)
    kw = dict(wheel_radius=0.095, period_s=rng.uniform(0.05, 0.15), late=rng.randrange(5),
              missed=rng.randrange(5), sip_to_command_s=lat)
    prot = _protection(rng)
    fast = CycleRecords("emu0001").build(*args, **kw, truth=truth, protection=prot)
    slow = _builders("emu0001", *args, 0.095, kw["period_s"], kw["late"], kw["missed"], lat, truth, prot)
    assert fast is not None
    assert [(x.topic, x.schema_name, x.data, x.log_time_ns, x.publish_time_ns) for x in fast] == \
        [(x.topic, x.schema_name, x.data, x.log_time_ns, x.publish_time_ns) for x in slow]
    assert all(type(x) is r.Record for x in fast) and fast == slow


@pytest.mark.parametrize("where", ["out", "ref", "pose", "truth", "latency"])
def test_a_value_that_is_not_finite_leaves_it_to_the_builders(where):
    rng = random.Random(7)
    st = _state(rng, encoder=True, truth=True)
    ref, out, health = _inputs(rng)
    pose = (1.0, 2.0, 0.5)
    truth = (1.0, 2.0, 0.5, 0.1, 0.0)
    lat = 0.001
    bad = math.nan if where != "truth" else math.inf
    if where == "out":
        out = ControlOutput(*([bad] + [0.0] * 12))
    elif where == "ref":
        ref = RefSample(0.0, bad, 0, 0, 0, 0, 0, 0)
    elif where == "pose":
        pose = (bad, 0.0, 0.0)
    elif where == "truth":
        truth = (0.0, 0.0, bad, 0.0, 0.0)
    else:
        lat = bad
    assert CycleRecords("emu0001").build(1, st, pose, "sip", health, ref, out, wheel_radius=0.095,
                                         period_s=0.1, late=0, missed=0, sip_to_command_s=lat,
                                         truth=truth) is None
    # ... which publish the other streams and count the refused ones
    got = []

    class Keep:
        def write(self, rec):
            got.append(rec.topic)

        def close(self):
            pass

    bus = TelemetryBus("emu0001", [Keep()])
    items = ad.state_payloads(st, 1, "sip", pose) + ad.control_payloads(
        1, ref, out, wheel_radius=0.095, period_s=0.1, late=0, missed=0, sip_to_command_s=lat)
    items += ad.truth_payload(1, st.robot_time, truth[:3], truth[3], truth[4])
    ad.publish_all(bus, items, 1)
    assert bus.encode_errors >= 1 and len(got) == len(items) - bus.encode_errors


def test_records_are_real_records():
    rec = r.new_record("patrolbot/x/log", "foxglove.Log", b"{}", 1, 2)
    assert type(rec) is r.Record and rec == r.Record("patrolbot/x/log", "foxglove.Log", b"{}", 1, 2)
    with pytest.raises(AttributeError):
        rec.data = b"x"  # frozen
