"""Lockstep (docs/architecture.md): a client that opts in steps the virtual clock itself; a stock
client on the same server still gets real-time SIPs."""

from __future__ import annotations

import time

import pytest
from minimal_client import MinimalClient, odometry_mm, speed_mm_s

from patrolbot.params import load_robot_params
from patrolbot.protocol.commands import Cmd, decode_command, decode_sim_step, encode_command, sim_step_body
from patrolbot.protocol.framing import encode_packet
from patrolbot.protocol.packets import EncoderPacket, LockstepAck, StandardSip, StepAck
from sim_server.clock import ClockMode, VirtualClock
from sim_server.scenario import load_scenario
from sim_server.server import EmulatorServer


def make(allow: bool = True, overrides: list[str] | None = None, speed: float = 1.0) -> EmulatorServer:
    params = load_robot_params("patrolbot", overrides)
    return EmulatorServer(params, load_scenario("nominal"), port=0, allow_lockstep=allow,
                          speed=speed).start()


@pytest.fixture()
def server():
    srv = make()
    yield srv
    srv.stop()


def test_virtual_clock_modes():
    c = VirtualClock(real_now=100.0, speed=2.0)
    assert c.now(101.0) == pytest.approx(2.0)
    c.freeze(101.5)
    assert c.mode is ClockMode.LOCKSTEP and c.now(500.0) == pytest.approx(3.0)
    assert c.step(0.1) == pytest.approx(3.1)
    c.resume(600.0)
    assert c.now(601.0) == pytest.approx(5.1)  # continuous across the switch
    with pytest.raises(RuntimeError):
        c.step(0.1)
    with pytest.raises(ValueError):
        VirtualClock(0.0, speed=0)


@pytest.mark.slow
def test_one_sip_per_step_and_100_ms_virtual_per_step(server):
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect()
        ack = c.lockstep(True)
        assert isinstance(ack, LockstepAck) and ack.enabled
        c.drain(0.3)  # SIPs already in flight before the switch
        assert not [p for p in c.collect(0.4) if isinstance(p, StandardSip)]  # the clock stands still
        (s1,) = c.step()
        time.sleep(0.35)  # wall time between steps must not matter
        (s2,) = c.step()
        assert (s2.uctime - s1.uctime) & 0xFFFFFFFF == 100_000
        assert abs(s1.uctime - (ack.sim_time_ms * 1000 + 100_000)) < 1000  # one cycle after the ack
        five = c.step(5)
        assert [((b.uctime - a.uctime) & 0xFFFFFFFF) for a, b in zip([s2, *five], five)] == [100_000] * 5
        assert not [p for p in c.collect(0.25) if isinstance(p, StandardSip)]  # exactly n, no more


@pytest.mark.slow
def test_300_steps_drive_fast_and_deterministically():
    def run() -> tuple[list[bytes], float]:
        srv = make()
        try:
            with MinimalClient.endpoint(srv.endpoints[0]) as c:
                c.connect()
                assert c.lockstep(True).enabled
                c.drain(0.25)
                c.send(Cmd.VEL, 300)
                t0 = time.monotonic()
                sips = []
                for _ in range(300):
                    sips += c.step()
                wall = time.monotonic() - t0
                return sips, wall
        finally:
            srv.stop()

    sips, wall = run()
    assert wall < 10.0, wall  # 30 s of robot time in far less than 30 s
    x, _ = odometry_mm(sips[-1])
    # 30 s at 300 mm/s after a 1 s ramp: about 8850 mm (the i16 counter wraps past 32767)
    assert 8500 < x < 9100, x
    assert abs(speed_mm_s(sips[-1]) - 300) < 5
    sips2, _ = run()
    strip = [(s.x, s.y, s.th, s.left_vel, s.right_vel) for s in sips]
    assert strip == [(s.x, s.y, s.th, s.left_vel, s.right_vel) for s in sips2]  # same seed, same run


@pytest.mark.slow
def test_watchdog_counts_virtual_time(server):
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect()
        assert c.lockstep(True).enabled
        c.drain(0.25)
        c.send(Cmd.VEL, 300)
        sips = c.step(15)  # 1.5 s of robot time: up to speed
        time.sleep(2.3)  # wall time over the 2 s watchdog: it must not fire
        assert server.robot(0).stats.watchdog_expiries == 0
        sips = c.step(30)  # the STEP fed it at 0 s; 3 s of robot time without a packet
        assert server.robot(0).stats.watchdog_expiries == 1
        assert speed_mm_s(sips[-1]) < 5 and speed_mm_s(sips[4]) > 250


def test_encoder_stream_follows_each_stepped_sip(server):
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect()
        assert c.lockstep(True).enabled
        c.send(Cmd.ENCODER, 2)
        c.drain(0.25)
        c.send_step(3)
        pkts = []
        deadline = time.monotonic() + 3
        while len(pkts) < 9 and time.monotonic() < deadline:
            pkts.append(c.next_packet(1.0))
        kinds = [type(p) for p in pkts]
        assert kinds == [StandardSip, EncoderPacket, StepAck] * 3  # each cycle ends with its StepAck
        assert [p.cycle for p in pkts[2::3]] == [1, 2, 3] and not any(p.repeat for p in pkts[2::3])


@pytest.mark.slow
def test_stock_client_on_a_lockstep_server_gets_real_time(server):
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect(enable=False)
        c.drain(0.1)
        sips = [p for p in c.collect(1.0) if isinstance(p, StandardSip)]
        assert 8 <= len(sips) <= 12
        c.send(Cmd.SIM_STEP, 5)  # a stray STEP in real time does nothing
        sips = [p for p in c.collect(0.5) if isinstance(p, StandardSip)]
        assert 3 <= len(sips) <= 7


@pytest.mark.slow
def test_lockstep_refused_unless_allowed_and_close_ends_it():
    srv = make(allow=False)
    try:
        with MinimalClient.endpoint(srv.endpoints[0]) as c:
            c.connect(enable=False)
            ack = c.lockstep(True)
            assert not ack.enabled
            assert len([p for p in c.collect(0.5) if isinstance(p, StandardSip)]) >= 3
    finally:
        srv.stop()
    srv = make(allow=True)
    try:
        with MinimalClient.endpoint(srv.endpoints[0]) as c:
            c.connect(enable=False)
            assert c.lockstep(True).enabled
            c.disconnect()
        assert not srv.robot(0).clock.lockstep or _wait(lambda: not srv.robot(0).clock.lockstep)
        with MinimalClient.endpoint(srv.endpoints[0]) as c:
            c.connect(enable=False)
            c.drain(0.1)
            assert len([p for p in c.collect(0.5) if isinstance(p, StandardSip)]) >= 3
            assert not c.lockstep(False).enabled
    finally:
        srv.stop()


@pytest.mark.slow
def test_scaled_speed_runs_virtual_time_faster():
    srv = make(allow=False, speed=5.0)
    try:
        with MinimalClient.endpoint(srv.endpoints[0]) as c:
            c.connect(enable=False)
            c.drain(0.1)
            sips = [p for p in c.collect(0.6) if isinstance(p, StandardSip)]
            # SIPs every 100 ms of robot time = every 20 ms of wall time
            assert 20 <= len(sips) <= 32, len(sips)
            dts = {(b.uctime - a.uctime) & 0xFFFFFFFF for a, b in zip(sips, sips[1:])}
            assert all(abs(d - 100_000) < 2000 for d in dts), dts
    finally:
        srv.stop()


def _wait(pred, timeout: float = 2.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def test_a_repeated_step_resends_its_cycle_and_does_not_advance(server):
    """The same SIM_STEP twice (a client whose SIP was late re-sends it): the second is answered
    with the packets of that cycle again, flagged as a repeat; the robot does not move on."""
    emu = server.robot(0)
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect()
        assert c.lockstep(True).enabled
        c.drain(0.25)
        c.send(Cmd.VEL, 300)
        first = c.step(5)
        assert c.wait_for(StepAck) == StepAck(5)
        c.write(encode_packet(sim_step_body(5)))  # the same target again
        again = c.wait_for(StandardSip)
        assert c.next_packet() == StepAck(5, repeat=True)
        assert again == first[-1]  # the same SIP: same robot time, same pose
        assert (emu.lockstep_cycle, emu.stats.steps, emu.stats.step_repeats) == (5, 5, 1)
        (nxt,) = c.step()
        assert (nxt.uctime - first[-1].uctime) & 0xFFFFFFFF == 100_000  # one cycle later, not two
        assert emu.lockstep_cycle == 6 and emu.stats.steps == 6


@pytest.mark.slow
def test_steps_that_are_not_a_next_target_are_ignored(server):
    """The old relative form (int argument), a target behind the last cycle and one more than 100
    cycles ahead run nothing; the emulator counts them and stays where it was."""
    emu = server.robot(0)
    with MinimalClient.endpoint(server.endpoints[0]) as c:
        c.connect()
        assert c.lockstep(True).enabled
        c.drain(0.25)
        c.step(3)
        c.drain(0.1)
        for bad in (encode_command(Cmd.SIM_STEP, 2), encode_command(Cmd.SIM_STEP),
                    encode_packet(sim_step_body(2)), encode_packet(sim_step_body(3 + 101))):
            c.write(bad)
        assert not [p for p in c.collect(0.3) if isinstance(p, StandardSip | StepAck)]
        assert emu.lockstep_cycle == 3 and emu.stats.steps_refused == 4
        assert len(c.step(100)) == 100  # 100 ahead is the limit, and allowed
        assert emu.lockstep_cycle == 103


def test_step_wire_format_is_the_documented_bytes():
    """docs/architecture.md shows these bytes (checksums worked by hand: F22B+0401+0000, odd 00
    -> F62C; F22B+0404+0302, odd 01 -> F930; F201+0000+0000 -> F201; F201+0000+0001 -> F202)."""
    assert encode_packet(sim_step_body(1)) == bytes.fromhex("fafb09f22b0401000000f62c")
    assert encode_packet(sim_step_body(0x01020304)) == bytes.fromhex("fafb09f22b0404030201f930")
    assert encode_packet(StepAck(1).encode()) == bytes.fromhex("fafb08f20100000000f201")
    assert encode_packet(StepAck(1, repeat=True).encode()) == bytes.fromhex("fafb08f20100000001f202")
    assert encode_command(Cmd.SIM_LOCKSTEP, 1) == bytes.fromhex("fafb06f13b0100f23b")  # F13B+0100
    assert encode_packet(LockstepAck(True, 200).encode()) == bytes.fromhex("fafb08f101c8000000b901")
    assert decode_sim_step(decode_command(sim_step_body(7))) == 7
    assert decode_sim_step(decode_command(encode_command(Cmd.SIM_STEP, 7)[3:-2])) is None  # old form
