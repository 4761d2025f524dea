"""The emulated firmware: ARCOS command semantics, SIP/CONFIG/ENCODER/SIMSTAT contents, watchdog."""

from __future__ import annotations

import math
import struct

import pytest

from patrolbot.params import RobotParams, load_robot_params
from patrolbot.protocol.commands import Cmd, command_body, decode_command, sim_set_pose_body, vel2_value
from patrolbot.protocol.packets import ConfigPacket, EncoderPacket, SimStat, StandardSip
from sim_server.firmware import Firmware
from sim_server.scenario import EStop, Latency, Scenario, Slip, load_scenario

CYCLE = 0.1


@pytest.fixture(scope="module")
def params() -> RobotParams:
    return load_robot_params()


class Bench:
    """A firmware with a virtual clock that moves in SIP cycles."""

    def __init__(self, params: RobotParams, scenario: Scenario | None = None, enable: bool = True):
        self.fw = Firmware(params, scenario, seed=0)
        self.t = 0.0
        self.fw.on_open(self.t)
        if enable:
            self.cmd(Cmd.ENABLE, 1)

    def cmd(self, c: int, arg: int | str | bytes | None = None) -> list[bytes]:
        return self.fw.handle_command(decode_command(command_body(c, arg)), self.t)

    def raw(self, body: bytes) -> list[bytes]:
        return self.fw.handle_command(decode_command(body), self.t)

    def run(self, seconds: float) -> StandardSip:
        for _ in range(round(seconds / CYCLE)):
            self.t += CYCLE
            self.fw.advance(self.t)
        return self.sip()

    def sip(self) -> StandardSip:
        # through the wire format, as a client would see it
        return StandardSip.decode(self.fw.sip().encode())


def test_vel_drives_and_the_sip_reports_it(params):
    b = Bench(params)
    sip = b.run(3.0)
    assert sip.ptype == 0x32 and sip.motors_enabled
    b.cmd(Cmd.VEL, 300)
    sip = b.run(3.0)
    assert sip.ptype == 0x33  # moving
    assert sip.x == pytest.approx(750, abs=8)  # 0.15 m of ramp + 2 s at 0.3 m/s
    assert (sip.left_vel, sip.right_vel) == (300, 300)
    assert sip.th == 0 and sip.rot_vel == 0
    assert sip.uctime == 6_000_000
    assert b.fw.truth_velocity == (pytest.approx(0.3, abs=1e-3), pytest.approx(0.0, abs=1e-9))
    b.cmd(Cmd.VEL, 0)
    sip = b.run(1.5)
    assert sip.ptype == 0x32 and sip.left_vel == 0


def test_vel_is_clamped_to_setv_and_setv_to_the_top(params):
    b = Bench(params)
    b.cmd(Cmd.SETV, 200)
    b.cmd(Cmd.VEL, 1000)
    sip = b.run(3.0)
    assert sip.left_vel == 200 and sip.right_vel == 200
    b.cmd(Cmd.SETV, 30000)
    assert b.fw.trans_vel_max == params.firmware.trans_vel_top_mm_s
    b.cmd(Cmd.VEL, -32000)
    sip = b.run(8.0)
    assert sip.left_vel == -params.firmware.trans_vel_top_mm_s


def test_rvel_is_clamped_to_setrv(params):
    b = Bench(params)
    b.cmd(Cmd.SETRV, 20)
    b.cmd(Cmd.SETRA, 500)
    b.cmd(Cmd.RVEL, -90)
    sip = b.run(2.0)
    assert sip.rot_vel == pytest.approx(-200, abs=2)  # 0.1 deg/s units
    assert sip.left_vel == -sip.right_vel
    assert sip.right_vel == pytest.approx(-math.radians(20) * 240, abs=2)


def test_vel2_turns_left_with_the_expected_radius(params):
    b = Bench(params)
    b.cmd(Cmd.VEL2, vel2_value(200, 400))
    sip = b.run(3.0)
    assert (sip.left_vel, sip.right_vel) == (200, 400)
    x0, y0, th0 = b.fw.truth
    s = 0.0
    th = th0
    for _ in range(20):
        px, py, _ = b.fw.truth
        b.run(CYCLE)
        x, y, th = b.fw.truth
        s += math.hypot(x - px, y - py)
    assert th > th0
    radius = s / (th - th0)
    L = params.physical.half_track_m
    assert radius == pytest.approx(L * (400 + 200) / (400 - 200), rel=0.01)


def test_the_latest_command_of_either_kind_wins(params):
    b = Bench(params)
    b.cmd(Cmd.VEL2, vel2_value(200, 400))
    b.run(2.0)
    b.cmd(Cmd.RVEL, 0)  # cancels VEL2's rotation, keeps its translation
    sip = b.run(3.0)
    assert (sip.left_vel, sip.right_vel) == (300, 300)
    b.cmd(Cmd.VEL2, vel2_value(-100, 100))  # VEL2 overrides the VEL/RVEL setpoints
    sip = b.run(4.0)
    assert (sip.left_vel, sip.right_vel) == (-100, 100)


def test_seta_and_setra_change_the_ramps(params):
    b = Bench(params)
    b.cmd(Cmd.SETA, 1000)
    b.cmd(Cmd.SETA, -200)
    b.cmd(Cmd.VEL, 500)
    sip = b.run(0.5)
    assert sip.left_vel == pytest.approx(500, abs=10)  # 1000 mm/s^2
    b.cmd(Cmd.VEL, 0)
    sip = b.run(1.0)
    assert sip.left_vel == pytest.approx(300, abs=10)  # 200 mm/s^2 decel
    cfg = ConfigPacket.decode(b.cmd(Cmd.CONFIG, 1)[0])
    assert (cfg.trans_accel, cfg.trans_decel) == (1000, 200)


def test_watchdog_expiry_decelerates_and_resume_restores(params):
    b = Bench(params)
    b.cmd(Cmd.VEL, 400)
    b.cmd(Cmd.RVEL, 10)
    b.run(3.0)
    b.fw.set_watchdog(True)
    sip = b.run(0.3)
    assert 0 < sip.left_vel < 400  # decelerating, not a jump
    sip = b.run(1.5)
    assert sip.left_vel == 0 and sip.right_vel == 0 and sip.ptype == 0x32
    assert sip.motors_enabled
    b.fw.set_watchdog(False)
    sip = b.run(3.0)
    assert (sip.left_vel + sip.right_vel) / 2 == pytest.approx(400, abs=2)
    assert sip.rot_vel == pytest.approx(100, abs=2)


def test_stop_keeps_the_motors_enabled_and_estop_stops_harder(params):
    stops = {}
    for c in (Cmd.STOP, Cmd.ESTOP):
        b = Bench(params)
        b.cmd(Cmd.VEL, 1000)
        b.run(4.0)
        b.cmd(c)
        sip = b.run(0.2)
        stops[c] = sip.left_vel
        sip = b.run(2.0)
        assert sip.left_vel == 0 and sip.motors_enabled
        b.cmd(Cmd.VEL, 200)  # motion works again afterwards
        assert b.run(2.0).left_vel == 200
    assert stops[Cmd.STOP] == pytest.approx(1000 - 0.2 * 600, abs=30)
    assert stops[Cmd.ESTOP] < 700  # top decel 2000 mm/s^2


def test_motors_disabled_ignore_motion(params):
    b = Bench(params, enable=False)
    for c, a in ((Cmd.VEL, 300), (Cmd.RVEL, 30), (Cmd.VEL2, vel2_value(100, 200)), (Cmd.MOVE, 500),
                 (Cmd.HEAD, 90)):
        b.cmd(c, a)
    sip = b.run(2.0)
    assert not sip.motors_enabled
    assert (sip.x, sip.y, sip.th, sip.left_vel) == (0, 0, 0, 0)
    b.cmd(Cmd.ENABLE, 1)
    assert b.run(1.0).left_vel == 0  # the ignored VEL is not remembered
    b.cmd(Cmd.VEL, 300)
    b.run(2.0)
    b.cmd(Cmd.ENABLE, 0)
    b.cmd(Cmd.VEL, 500)
    sip = b.run(3.0)
    assert not sip.motors_enabled and abs(sip.left_vel) < 5


def test_open_disables_the_motors(params):
    b = Bench(params)
    b.fw.on_open(b.t)
    assert not b.sip().motors_enabled


def test_close_restores_flash_defaults(params):
    b = Bench(params)
    b.cmd(Cmd.SETV, 100)
    b.cmd(Cmd.SETA, 50)
    b.cmd(Cmd.ENCODER, 2)
    b.cmd(Cmd.VEL, 100)
    b.run(1.0)
    b.fw.on_close(b.t)
    sip = b.run(1.0)
    assert not sip.motors_enabled
    cfg = b.fw.config_packet()
    assert cfg.trans_vel_max == params.firmware.trans_vel_max_mm_s
    assert cfg.trans_accel == params.firmware.trans_accel_mm_s2
    assert b.fw.encoder_packet() is None


def test_scenario_estop_button(params):
    b = Bench(params, Scenario(estop=EStop(pressed_at_s=2.0, released_at_s=4.0)))
    b.cmd(Cmd.VEL, 500)
    sip = b.run(1.9)
    assert not sip.estop_pressed
    sip = b.run(0.2)
    assert sip.estop_pressed and not sip.motors_enabled
    b.cmd(Cmd.ENABLE, 1)
    b.cmd(Cmd.VEL, 500)
    sip = b.run(1.0)
    assert not sip.motors_enabled and abs(sip.left_vel) < 200
    sip = b.run(1.0)  # released at 4 s: still off until ENABLE
    assert not sip.estop_pressed and not sip.motors_enabled
    b.cmd(Cmd.ENABLE, 1)
    b.cmd(Cmd.VEL, 500)
    sip = b.run(3.0)
    assert sip.motors_enabled and sip.left_vel == 500


def test_shipped_estop_scenario_presses_at_10_s(params):
    b = Bench(params, load_scenario("estop"))
    assert not b.run(9.9).estop_pressed
    assert b.run(0.2).estop_pressed


def test_odometry_equals_truth_without_slip_and_drifts_with_slip(params):
    for sc, close in ((None, True), (Scenario(slip=Slip(sigma=0.02)), False)):
        b = Bench(params, sc)
        b.cmd(Cmd.VEL, 400)
        b.cmd(Cmd.RVEL, 15)
        b.run(10.0)
        x, y, th = b.fw.truth
        ox, oy, oth = b.fw.odometry
        err = math.hypot(x - ox, y - oy)
        if close:
            assert err < 1e-6 and th == pytest.approx(oth, abs=1e-9)
        else:
            assert err > 0.002
        stat = SimStat.decode(b.cmd(Cmd.SIM_STAT, 1)[0])
        assert stat.true_x == round(x * 1000) and stat.true_y == round(y * 1000)
        assert abs(math.hypot(stat.odom_err_x, stat.odom_err_y) - err * 1000) <= 1.5


def test_thpos_stays_in_one_revolution_over_several_turns(params):
    b = Bench(params)
    b.cmd(Cmd.SETRA, 500)
    b.cmd(Cmd.RVEL, 200)
    seen = set()
    total = 0.0
    for _ in range(80):  # 8 s at 200 deg/s: more than four turns
        sip = b.run(CYCLE)
        assert -2048 <= sip.th <= 2047
        assert -2048 <= sip.control <= 2047
        seen.add(sip.th // 512)
        _, _, oth_unwrapped = b.fw.plant.ox, b.fw.plant.oy, b.fw.plant.oth
        total = oth_unwrapped
        expect = round(math.degrees(total) / 360 * 4096) % 4096
        assert sip.th % 4096 == expect
    assert total > 4 * 2 * math.pi
    assert seen == set(range(-4, 4))  # every eighth of the circle, both signs


def test_x_wraps_at_16_bits(params):
    b = Bench(params)
    b.cmd(Cmd.SETV, 2000)
    b.cmd(Cmd.SETA, 2000)
    b.cmd(Cmd.VEL, 2000)
    last = b.sip().x
    unwrapped = 0
    for _ in range(360):  # 36 s at 2 m/s: past 65.536 m
        sip = b.run(CYCLE)
        assert 0 <= sip.x <= 0xFFFF
        d = (sip.x - last) & 0x7FFF  # ARIA's 15-bit unwrap of the low bits
        d = d - 0x8000 if d > 4096 else d
        unwrapped += d
        last = sip.x
    ox = b.fw.odometry[0] * 1000
    assert ox > 65536
    assert sip.x == round(ox) & 0xFFFF
    assert unwrapped == pytest.approx(ox, abs=2)


def test_config_packet_is_complete_and_non_zero(params):
    b = Bench(params)
    out = b.cmd(Cmd.CONFIG, 1)
    assert len(out) == 1
    cfg = ConfigPacket.decode(out[0])
    fw = params.firmware
    assert (cfg.robot_class, cfg.subclass, cfg.name) == ("Pioneer", "patrolbot-sh", "PatrolBot")
    assert cfg.serial == params.identity.serial and cfg.firmware_version == params.identity.firmware
    for name in ("rot_vel_top", "trans_vel_top", "rot_accel_top", "trans_accel_top", "rot_vel_max",
                 "trans_vel_max", "rot_accel", "rot_decel", "trans_accel", "trans_decel", "sip_cycle",
                 "watchdog", "ticks_mm", "rev_count"):
        assert getattr(cfg, name) > 0, name
    assert (cfg.trans_vel_top, cfg.trans_vel_max, cfg.watchdog) == (
        fw.trans_vel_top_mm_s, fw.trans_vel_max_mm_s, fw.watchdog_ms)
    assert (cfg.front_bumps, cfg.rear_bumps, cfg.auto_baud) == (6, 6, 2)
    b.cmd(Cmd.SETV, 700)
    b.cmd(Cmd.SETRV, 45)
    cfg = ConfigPacket.decode(b.cmd(Cmd.CONFIG)[0])
    assert (cfg.trans_vel_max, cfg.rot_vel_max) == (700, 45)


def test_encoder_stream_modes(params):
    b = Bench(params)
    assert b.fw.encoder_packet() is None
    b.cmd(Cmd.ENCODER, 1)
    assert isinstance(b.fw.encoder_packet(), EncoderPacket)
    assert b.fw.encoder_packet() is None  # one only
    b.cmd(Cmd.ENCODER, 2)
    b.cmd(Cmd.VEL2, vel2_value(100, 300))
    b.run(4.0)
    enc = EncoderPacket.decode(b.fw.encoder_packet().encode())
    pl = b.fw.plant
    ticks = params.firmware.ticks_mm
    assert enc.left == round(pl.enc_left * 1000 * ticks)
    assert enc.right == round(pl.enc_right * 1000 * ticks)
    assert 0 < enc.left < enc.right
    assert b.fw.encoder_packet() is not None  # still streaming
    b.cmd(Cmd.ENCODER, 0)
    assert b.fw.encoder_packet() is None


def test_set_pose_ignores_its_type_byte_even_when_it_reads_as_a_string(params):
    """Spec 3: one ignored type byte, then three i32. With 2B there the generic decoder reads a
    length byte; the pose must still come from the 12 bytes after the type byte (fuzz find)."""
    for type_byte in (0x00, 0x2B, 0x3B):
        b = Bench(params)
        body = bytearray(sim_set_pose_body(4, 60, -90))
        body[1] = type_byte
        b.raw(bytes(body))
        assert b.fw.truth == pytest.approx((0.004, 0.060, math.radians(-90))), hex(type_byte)


def test_simstat_modes_and_set_pose(params):
    b = Bench(params)
    assert b.fw.simstat() is None
    b.raw(sim_set_pose_body(1000, -2000, 90))
    out = b.cmd(Cmd.SIM_STAT, 1)
    stat = SimStat.decode(out[0])
    assert (stat.true_x, stat.true_y, stat.true_th) == (1000, -2000, 90)
    assert b.fw.simstat() is None
    assert (b.sip().x, b.sip().y, b.sip().th) == (0, 0, 0)  # odometry untouched
    b.cmd(Cmd.SIM_STAT, 2)
    assert b.cmd(Cmd.SIM_STAT, 2) == []
    assert isinstance(b.fw.simstat(), SimStat)
    b.cmd(Cmd.SIM_RESET)
    assert b.fw.truth == (0.0, 0.0, 0.0)
    b.cmd(Cmd.SIM_STAT, 0)
    assert b.fw.simstat() is None


def test_seto_resets_odometry(params):
    b = Bench(params)
    b.cmd(Cmd.VEL, 300)
    b.cmd(Cmd.RVEL, 10)
    b.run(3.0)
    b.cmd(Cmd.VEL, 0)
    b.cmd(Cmd.RVEL, 0)
    b.run(2.0)
    b.raw(bytes((Cmd.SETO, 0x3B)))  # as p2os sends it
    sip = b.sip()
    assert (sip.x, sip.y, sip.th) == (0, 0, 0)
    assert b.fw.truth[0] > 0.5
    # AMRISim's form with a pose; the odometry error stays what it was (0) in the world frame
    b.raw(bytes((Cmd.SETO, 0x3B)) + struct.pack("<hhh", 100, -50, 90))
    sip = b.sip()
    assert (sip.x, sip.y, sip.th) == (100, 0xFFFF & -50, 1024)
    stat = SimStat.decode(b.cmd(Cmd.SIM_STAT, 1)[0])
    assert abs(stat.odom_err_x) <= 1 and abs(stat.odom_err_y) <= 1


def test_move_drives_the_distance_and_stops(params):
    b = Bench(params)
    b.cmd(Cmd.SETV, 400)
    b.cmd(Cmd.MOVE, 1000)
    peak = 0
    for _ in range(60):
        sip = b.run(CYCLE)
        peak = max(peak, sip.left_vel)
    assert peak == pytest.approx(400, abs=2)
    assert sip.ptype == 0x32
    assert sip.x == pytest.approx(1000, abs=3)
    b.cmd(Cmd.MOVE, -300)
    sip = b.run(4.0)
    assert sip.x == pytest.approx(700, abs=3)


def test_head_dhead_and_dchead(params):
    b = Bench(params)
    b.cmd(Cmd.HEAD, 90)
    sip = b.run(0.5)
    assert sip.control == 1024  # the setpoint, while still turning
    sip = b.run(4.0)
    assert sip.th == pytest.approx(1024, abs=2) and sip.rot_vel == 0
    b.cmd(Cmd.HEAD, -90)  # absolute, 180 deg away
    sip = b.run(6.0)
    assert sip.th == pytest.approx(-1024, abs=2)
    b.cmd(Cmd.DHEAD, 45)
    sip = b.run(4.0)
    assert sip.th == pytest.approx(-512, abs=2)
    b.cmd(Cmd.SETRV, 20)
    b.cmd(Cmd.DCHEAD, -30)
    peak = 0
    for _ in range(60):
        sip = b.run(CYCLE)
        peak = max(peak, abs(sip.rot_vel))
    assert sip.th == pytest.approx(round(-75 / 360 * 4096), abs=2)
    assert 190 <= peak <= 205  # SETRV 20 deg/s (the PI loops overshoot a little)


def test_battery_sags_and_battest_fakes_it(params):
    b = Bench(params, load_scenario("low-battery"))
    first = b.sip()
    assert first.battery == 118 and first.battery_x10 == 118
    sip = b.run(600.0)
    assert sip.battery == 113  # 3 V/h for 10 min
    assert 0 <= sip.state_of_charge < first.state_of_charge
    b.cmd(Cmd.BATTEST, 125)
    assert b.sip().battery == 125
    b.cmd(Cmd.BATTEST, 0)
    assert b.sip().battery == 113


def test_latency_delays_commands_in_order(params):
    b = Bench(params, Scenario(latency=Latency(delay_ms=30.0, jitter_ms=5.0)))
    b.run(1.0)
    b.cmd(Cmd.VEL, 300)
    b.fw.advance(b.t + 0.024)
    assert b.fw.plant.target_v == 0.0
    b.fw.advance(b.t + 0.036)
    assert b.fw.plant.target_v == pytest.approx(0.3)
    # a burst sent at once is applied in order, the last one winning
    b.t += 0.1
    for v in (100, 200, 50):
        b.cmd(Cmd.VEL, v)
    b.run(1.0)
    assert b.fw.plant.target_v == pytest.approx(0.05)


def test_unknown_and_unsupported_commands_are_ignored(params):
    b = Bench(params)
    b.cmd(Cmd.VEL, 200)
    b.run(2.0)
    before = b.fw.plant.target_v
    for body in (command_body(Cmd.IOREQUEST, 2), command_body(Cmd.BATTERYINFO, 1), command_body(Cmd.PULSE),
                 command_body(Cmd.SONAR, 0), command_body(Cmd.SAY, "\x10\x40"), bytes((199, 0x3B, 1, 2)),
                 command_body(Cmd.GRIPPER, 3), command_body(Cmd.SIM_MESSAGE, "hi", aria_nul=True)):
        assert b.raw(body) == []
    assert b.fw.plant.target_v == before
    assert b.run(1.0).left_vel == 200


def test_stall_bits_from_torque_saturation(params):
    weak = load_robot_params(overrides=["firmware.torque_limit_nm=0.3"])
    b = Bench(weak)
    b.cmd(Cmd.VEL, 1000)
    assert b.run(0.3).stall_bumpers == 0
    sip = b.run(2.0)
    assert sip.left_stalled and sip.right_stalled
    assert sip.stall_bumpers == 0x0101


def test_case_b_needs_more_torque_and_still_tracks(params):
    torque = {}
    for name in ("nominal", "case-b"):
        b = Bench(params, load_scenario(name))
        b.cmd(Cmd.VEL, 600)
        b.run(1.0)
        torque[name] = b.fw.torques[0]
        sip = b.run(3.0)
        assert sip.left_vel == 600 and sip.right_vel == 600
    assert torque["case-b"] / torque["nominal"] == pytest.approx(49 / 46, rel=0.02)


def test_reset_is_power_on(params):
    b = Bench(params)
    b.cmd(Cmd.VEL, 300)
    b.run(2.0)
    b.fw.reset()
    assert b.fw.truth == (0.0, 0.0, 0.0) and b.fw.odometry == (0.0, 0.0, 0.0)
    assert not b.fw.motors_enabled


def test_same_seed_same_run_with_slip_and_latency(params):
    sc = load_scenario("realistic")
    runs = []
    for seed in (1, 1, 2):
        b = Bench(params, sc.__class__(**{**sc.__dict__, "seed": seed}))
        b.cmd(Cmd.VEL, 400)
        b.cmd(Cmd.RVEL, 20)
        b.run(5.0)
        runs.append(b.fw.truth + b.fw.odometry)
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_estop_deceleration_finishes_before_new_motion(params):
    b = Bench(params)
    b.cmd(Cmd.VEL, 1000)
    b.run(4.0)
    b.cmd(Cmd.ESTOP)
    b.cmd(Cmd.VEL, 1000)  # stored, but the emergency stop completes first
    speeds = [b.run(CYCLE).left_vel for _ in range(10)]
    assert min(abs(v) for v in speeds) < 10  # down to rest at the top decel rate ...
    assert speeds[3] < 250
    assert b.run(4.0).left_vel == 1000  # ... then the stored VEL applies
