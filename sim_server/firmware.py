"""The emulated microcontroller: ARCOS command semantics over the plant, no I/O.

Virtual time (seconds) is passed in by the caller, who calls `advance(t)` before anything
time-dependent. Spec sections 2.1, 2.5, 4, 5 and 6 of arcos-protocol.md; the I/O side
(sessions, clocks, lockstep) lives in `emulator.py`. Choices where the spec is silent: commands
pass through the scenario's latency queue in arrival order (CONFIG and SIM_STAT 1 are answered at
once); motion commands are dropped, not remembered, while the motors are off or the e-stop button
is pressed; an ESTOP deceleration runs to rest before later setpoints apply.
"""

from __future__ import annotations

import heapq
import math
import random
import struct

from patrolbot.errors import ConfigError
from patrolbot.params import RobotParams
from patrolbot.protocol.commands import Cmd, CommandPacket, decode_sim_set_pose, decode_vel2
from patrolbot.protocol.packets import ConfigPacket, EncoderPacket, SimStat, SimTruth, StandardSip

from .amrisim_loop import LoopSchedule
from .plant import ROT_HEAD, Plant
from .scenario import Scenario
from .timing import CommandTiming
from .world import Surroundings

_TH_UNITS = 4096 / (2 * math.pi)  # THPOS units per radian (spec 4.4: true 2 pi / 4096)
_I32 = 1 << 32

# Commands that move the robot: no effect while the motors are off or the e-stop is pressed.
_MOTION = frozenset({Cmd.VEL, Cmd.RVEL, Cmd.ROTATE, Cmd.VEL2, Cmd.MOVE, Cmd.HEAD, Cmd.DHEAD,
                     Cmd.DCHEAD})


def _wrap_pi(a: float) -> float:
    """An angle in (-pi, pi]."""
    a = math.fmod(a + math.pi, 2 * math.pi)
    if a <= 0.0:
        a += 2 * math.pi
    return a - math.pi


def _i16_wrap(v: float) -> int:
    """Round to an int and keep the low 16 bits as a signed value (the SIP counters wrap)."""
    n = int(round(v)) & 0xFFFF
    return n - 0x10000 if n & 0x8000 else n


def _i32_wrap(v: float) -> int:
    n = int(round(v)) & (_I32 - 1)
    return n - _I32 if n & 0x80000000 else n


def _clamp(v: float, lim: float) -> float:
    return max(-lim, min(lim, v))


class Firmware:
    """An ARCOS microcontroller (the PatrolBot's uARCS and its kin) driving the emulated plant;
    the robot model is its parameter set."""

    def __init__(self, params: RobotParams, scenario: Scenario | None = None, seed: int = 0,
                 world: Surroundings | None = None):
        """`world`: the robot in a map (its sonar, bump ring and contact); None: no map."""
        self.params = params
        self.scenario = scenario or Scenario()
        self.seed = self.scenario.seed if self.scenario.seed is not None else seed
        self.world = world
        self.plant = Plant(params, self.scenario, self.seed, start=None if world is None else world.start,
                           contact=None if world is None else world.contact)
        self.timing = CommandTiming.from_config(self.scenario.timing, params.firmware)
        if self.timing.stage_motion:
            f = getattr(self.scenario, "faults", None)
            if self.scenario.pushes or (f is not None and f.stall_at_s is not None):
                # Stage's model has no wheels to stall and no forces to push: say so, do not ignore
                raise ConfigError(f"{self.scenario.source or 'scenario'}: pushes and wheel stalls need "
                                  "timing.motion: wheels (Stage's motion moves the body by its velocity)")
        self.loop: LoopSchedule | None = None  # AMRISim's main loop (timing.loop: amrisim)
        self.lockstep = False  # set by the emulator: the clock stands while the client answers
        # SIP and SETO positions count DistConvFactor mm (1 mm on the -sh firmwares, 0.485 mm on
        # an older Pioneer 3-DX): the unit ARIA's parameter file for this subclass expects.
        self._units_per_m = 1000.0 / params.client.dist_conv
        self.reset()
        if self.timing.stepped or self.plant.odo_noise is not None:
            # the simulation's updates: Stage's velocity steps, a fresh odometry error each
            tm, top = self.scenario.timing, params.simulator
            self.plant.use_updates(
                self.timing.update_s, self.timing.stepped,
                top.max_speed_m_s if tm.max_speed_m_s is None else tm.max_speed_m_s,
                top.max_rot_speed_rad_s if tm.max_rot_speed_rad_s is None else tm.max_rot_speed_rad_s,
                self.timing.stage_motion)
            self._start_loop("power-on")

    # ------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Power-on state: at rest, odometry 0,0,0, settings from flash, streams off."""
        self.plant.reset()
        if self.world is not None:
            self.world.reset()
        self.now = 0.0
        self._queue: list[tuple[float, int, CommandPacket]] = []
        self._seq = 0
        self._last_effect = 0.0
        self._rng_latency = random.Random(f"{self.seed}-latency")
        self.battest_dv = 0  # BATTEST: fake battery voltage (decivolts), 0 = real
        self.watchdog_expired = False
        self.estop_pressed = False
        self.commands_applied = 0
        self._odo_origin = self.plant.x, self.plant.y, self.plant.th  # truth at the last SETO
        self._flash_defaults()
        self._check_estop()
        if self.loop is not None:
            self._start_loop("power-on")

    def _start_loop(self, tag: str) -> None:
        """AMRISim's main loop (re)started now, its two schedules due together (a fresh
        simulator), seeded by the run's seed and `tag`."""
        if not self.timing.amrisim_loop:
            return
        tm = self.scenario.timing
        self.loop = LoopSchedule(tm.main_loop, self.params.firmware.sip_cycle_ms / 1000.0,
                                 self.timing.update_s, f"{self.seed}-{tag}", self.now)
        self.plant.schedule = self.loop
        self.plant._next_update = self.loop.next_update(self.now - 1e-6)

    def _flash_defaults(self) -> None:
        fw = self.params.firmware
        self.trans_vel_max = fw.trans_vel_max_mm_s
        self.rot_vel_max = fw.rot_vel_max_deg_s
        self.trans_accel = fw.trans_accel_mm_s2
        self.trans_decel = fw.trans_decel_mm_s2
        self.rot_accel = fw.rot_accel_deg_s2
        self.rot_decel = fw.rot_decel_deg_s2
        self.encoder_mode = 0
        self.simstat_mode = 0
        self.sim_truth_on = False  # SIM_TRUTH 1: the SimTruth extension packet after every SIP
        # In a map the sonar is on from OPEN (as AMRISim and ARCOS start it); without one there is
        # nothing to echo and the SIP carries no readings until SONAR 1 sets the flags.
        self.sonar_enabled = self.world is not None
        self._apply_ramps()

    def _apply_ramps(self) -> None:
        p = self.plant
        p.acc_v, p.dec_v = self.trans_accel / 1000.0, self.trans_decel / 1000.0
        p.acc_w, p.dec_w = math.radians(self.rot_accel), math.radians(self.rot_decel)

    def reseed(self, tag: str) -> None:
        """Restart every random stream (latency jitter, slip noise, AMRISim's main loop) under the
        name `tag`."""
        self._rng_latency = random.Random(f"{self.seed}-latency-{tag}")
        self.plant.reseed(tag)
        self._start_loop(tag)
        if self.world is not None:
            self.world.reseed(tag)

    def on_open(self, t: float) -> None:
        """OPEN: the servers start with the motors disabled (spec 2.1)."""
        self.advance(t)
        self._set_motors(False)
        self.watchdog_expired = False
        self.plant.halted = False

    def on_close(self, t: float) -> None:
        """CLOSE: stop, motors off, settings back to their flash defaults, pending commands dropped."""
        self.advance(t)
        self._queue.clear()
        self._set_motors(False)
        self.watchdog_expired = False
        self.plant.halted = False
        self.battest_dv = 0
        self._flash_defaults()

    def set_watchdog(self, expired: bool) -> None:
        """Expired: decelerate to rest keeping the setpoints; False: resume them (spec 2.5)."""
        self.watchdog_expired = expired
        self.plant.halted = expired

    # ----------------------------------------------------------------- time
    def advance(self, t: float) -> None:
        """Integrate up to virtual time t, applying due (latency-delayed) commands and e-stop events."""
        while self._queue and self._queue[0][0] <= t:
            te, _, pkt = heapq.heappop(self._queue)
            self._advance_plant(max(te, self.now))
            self._apply(pkt)
        self._advance_plant(t)

    def _advance_plant(self, t: float) -> None:
        es = self.scenario.estop
        for edge in (es.pressed_at_s, es.released_at_s):
            if edge is not None and self.now < edge <= t:
                self.plant.advance(edge - self.now)
                self.now = edge
                self._check_estop()
        if t > self.now:
            self.plant.advance(t - self.now)
            self.now = t

    def _check_estop(self) -> None:
        es = self.scenario.estop
        pressed = (es.pressed_at_s is not None and self.now >= es.pressed_at_s
                   and (es.released_at_s is None or self.now < es.released_at_s))
        if pressed and not self.estop_pressed:
            self._set_motors(False)  # the button cuts motor power; ENABLE 1 needed after release
        self.estop_pressed = pressed

    # ------------------------------------------------------------- commands
    def handle_command(self, pkt: CommandPacket, t: float, arrived: float | None = None) -> list[bytes]:
        """Apply one client command received at virtual time t (its last byte at the firmware at
        `arrived`, later than t on a paced serial line); return bodies to send at once.

        It takes effect when the timing model says (sim_server/timing.py: pick-up delay, stage
        updates), plus the scenario's command latency."""
        self.advance(t)
        out: list[bytes] = []
        c = pkt.cmd
        if c == Cmd.CONFIG:
            out.append(self.config_packet().encode())
        elif c == Cmd.SIM_STAT and pkt.int_value == 1:
            out.append(self._simstat().encode())
        lat = self.scenario.latency
        arrived = t if arrived is None else max(t, arrived)
        if (lat.delay_ms <= 0.0 and lat.jitter_ms <= 0.0 and arrived <= t and self.timing.immediate
                and not self._queue):
            self._apply(pkt)
            return out
        delay = lat.delay_ms
        if lat.jitter_ms > 0.0:
            delay += self._rng_latency.uniform(-lat.jitter_ms, lat.jitter_ms)
        # Firmware reads its input in order: jitter delays commands but never reorders them.
        late = max(0.0, delay) / 1000.0
        if self.loop is not None:
            if self.lockstep:  # the reply came at the cycle instant: the client's answer time
                arrived += self.loop.reply_s(arrived)
            # the latency is the link's: the simulator reads what has reached it after an update
            te = self.loop.effect_time(arrived + late + self.timing.pickup_s)
        elif self.timing.stage_motion:
            te = self.timing.effect_time(arrived + late)
        else:
            te = self.timing.effect_time(arrived) + late
        te = max(te, self._last_effect)
        self._last_effect = te
        self._seq += 1
        heapq.heappush(self._queue, (te, self._seq, pkt))
        return out

    def _set_motors(self, on: bool) -> None:
        p = self.plant
        p.motors_enabled = on
        if not on:
            p.set_velocity(0.0, 0.0)
            p.estop_dec = False

    def _apply(self, pkt: CommandPacket) -> None:
        """The command's effect on the firmware state (after any latency)."""
        self.commands_applied += 1
        c, v = pkt.cmd, pkt.int_value
        p = self.plant
        fw = self.params.firmware
        if c in _MOTION and (not p.motors_enabled or self.estop_pressed):
            return
        if c == Cmd.ENABLE:
            self._set_motors(bool(v) and not self.estop_pressed)
        elif c == Cmd.VEL:
            p.set_velocity(v=_clamp(v, self.trans_vel_max) / 1000.0)
        elif c in (Cmd.RVEL, Cmd.ROTATE):
            p.set_velocity(w=math.radians(_clamp(v, self.rot_vel_max)))
        elif c == Cmd.VEL2:
            left, right = decode_vel2(v, self.params.client.vel2_divisor)
            trans = _clamp((left + right) / 2.0, self.trans_vel_max) / 1000.0
            rot = (right - left) / 2000.0 / p.l_nom
            p.set_velocity(trans, _clamp(rot, math.radians(self.rot_vel_max)))
        elif c == Cmd.SETV:
            if v > 0:
                self.trans_vel_max = min(v, fw.trans_vel_top_mm_s)
        elif c == Cmd.SETRV:
            if v > 0:
                self.rot_vel_max = min(v, fw.rot_vel_top_deg_s)
        elif c == Cmd.SETA:
            if v > 0:
                self.trans_accel = min(v, fw.trans_accel_top_mm_s2)
            elif v < 0:
                self.trans_decel = min(-v, fw.trans_accel_top_mm_s2)
            self._apply_ramps()
        elif c == Cmd.SETRA:
            if v > 0:
                self.rot_accel = min(v, fw.rot_accel_top_deg_s2)
            elif v < 0:
                self.rot_decel = min(-v, fw.rot_accel_top_deg_s2)
            self._apply_ramps()
        elif c == Cmd.STOP:
            p.stop()
        elif c == Cmd.ESTOP:
            p.stop(emergency=True)
        elif c == Cmd.MOVE:
            p.start_move(v / 1000.0, self.trans_vel_max / 1000.0)
        elif c == Cmd.HEAD:
            p.start_head(_wrap_pi(math.radians(v) - p.oth), math.radians(self.rot_vel_max))
        elif c == Cmd.DHEAD:
            p.start_head(math.radians(v), math.radians(self.rot_vel_max))
        elif c == Cmd.DCHEAD:
            p.start_head(self.heading_setpoint + math.radians(v) - p.oth, math.radians(self.rot_vel_max))
        elif c == Cmd.SETO:
            self._seto(pkt)
        elif c == Cmd.ENCODER:
            self.encoder_mode = max(0, v)
        elif c == Cmd.SIM_STAT:
            self.simstat_mode = 2 if v >= 2 else 0  # 1 was answered at once
        elif c == Cmd.SIM_TRUTH:
            self.sim_truth_on = v >= 1
        elif c == Cmd.SONAR:
            self.sonar_enabled = bool(v)
        elif c == Cmd.SIM_SET_POSE:
            # The whole body: its type byte is ignored whatever it is (spec 3), a 2B one included.
            x, y, th = decode_sim_set_pose(pkt.body or bytes((c, pkt.argtype or 0)) + pkt.data)
            p.set_truth(x / 1000.0, y / 1000.0, math.radians(th))
        elif c == Cmd.SIM_RESET:
            self._sim_reset()
        elif c == Cmd.BATTEST:
            self.battest_dv = max(0, v)
        # Everything else (PULSE, IOREQUEST, BATTERYINFO, SONARCYCLE, gripper, power ...) is
        # accepted and ignored without harm, like firmware without that hardware.

    def _seto(self, pkt: CommandPacket) -> None:
        x = y = th = 0.0
        if len(pkt.data) >= 6:  # AMRISim's extension: i16 x mm, y mm, th deg after the type byte
            xi, yi, ti = struct.unpack("<hhh", pkt.data[:6])
            x, y, th = xi / self._units_per_m, yi / self._units_per_m, math.radians(ti)
        p = self.plant
        # Remember which truth pose the new odometry frame corresponds to (for SIMSTAT's error).
        c, s = math.cos(p.th - th), math.sin(p.th - th)
        self._odo_origin = (p.x - (c * x - s * y), p.y - (s * x + c * y), p.th - th)
        p.reset_odometry(x, y, th)

    def _sim_reset(self) -> None:
        p = self.plant
        sx, sy, sth = self.plant.start
        p.set_truth(sx, sy, math.radians(sth))
        p.v = p.w = p.sp_v = p.sp_w = 0.0
        p.int_left = p.int_right = 0.0
        p.set_velocity(0.0, 0.0)
        p.reset_odometry()
        self._odo_origin = p.x, p.y, p.th

    # ---------------------------------------------------------------- views
    @property
    def truth(self) -> tuple[float, float, float]:
        """Ground-truth x, y (m) and theta (rad, in (-pi, pi])."""
        p = self.plant
        return p.x, p.y, _wrap_pi(p.th)

    @property
    def truth_velocity(self) -> tuple[float, float]:
        """Ground-truth forward (m/s) and angular (rad/s) speed, slip included (push excluded)."""
        return self.plant.truth_v, self.plant.truth_w

    @property
    def odometry(self) -> tuple[float, float, float]:
        """The firmware's odometry x, y (m) and theta (rad, in (-pi, pi]), nominal geometry."""
        p = self.plant
        return p.ox, p.oy, _wrap_pi(p.oth)

    @property
    def odometry_in_world(self) -> tuple[float, float, float]:
        """The odometry pose mapped into the truth frame through the pose at the last reset."""
        p = self.plant
        x0, y0, t0 = self._odo_origin
        c, s = math.cos(t0), math.sin(t0)
        return x0 + c * p.ox - s * p.oy, y0 + s * p.ox + c * p.oy, t0 + p.oth

    @property
    def motors_enabled(self) -> bool:
        return self.plant.motors_enabled

    @property
    def heading_setpoint(self) -> float:
        """The heading the firmware is turning to (rad, odometry frame); the heading itself otherwise."""
        p = self.plant
        return p.head_goal if p.rot_mode == ROT_HEAD else p.oth

    @property
    def wheel_speeds_mm_s(self) -> tuple[float, float]:
        """Left, right wheel speeds as the encoders measure them (mm/s)."""
        vl, vr = self.plant.encoder_speeds
        return vl * 1000.0, vr * 1000.0

    @property
    def torques(self) -> tuple[float, float]:
        return self.plant.tq_left, self.plant.tq_right

    @property
    def stalled(self) -> tuple[bool, bool]:
        return self.plant.stall_left, self.plant.stall_right

    @property
    def encoder_ticks(self) -> tuple[int, int]:
        """Accumulated left, right encoder ticks (i32, wrapping)."""
        k = self.params.firmware.ticks_mm * 1000.0
        return _i32_wrap(self.plant.enc_left * k), _i32_wrap(self.plant.enc_right * k)

    @property
    def battery_v(self) -> float:
        if self.battest_dv:
            return self.battest_dv / 10.0
        fw, b = self.params.firmware, self.scenario.battery
        start = fw.battery_full_v if b.start_v is None else b.start_v
        sag = fw.battery_sag_v_per_h if b.sag_v_per_h is None else b.sag_v_per_h
        return max(0.0, start - sag * self.now / 3600.0)

    @property
    def state_of_charge(self) -> int:
        """Percent, linear from 1 V below the low-battery alarm (0 %) to full (assumed)."""
        fw = self.params.firmware
        empty = fw.battery_low_v - 1.0
        frac = (self.battery_v - empty) / max(1e-6, fw.battery_full_v - empty)
        return int(round(100.0 * max(0.0, min(1.0, frac))))

    # -------------------------------------------------------------- packets
    def sip(self) -> StandardSip:
        """The standard SIP for now: 0x33 while moving, odometry from the encoders (spec 4)."""
        p = self.plant
        vl, vr = self.wheel_speeds_mm_s
        stall = (1 if p.stall_left else 0) | (0x100 if p.stall_right else 0)
        flags = (1 if p.motors_enabled else 0) | (0x20 if self.estop_pressed else 0)
        if self.sonar_enabled:
            flags |= 0x1E
        sonar: tuple[tuple[int, int], ...] = ()
        if self.world is not None:  # what the robot senses where it truly is
            stall |= self.world.bumper_bits(p.x, p.y, p.th)
            if self.sonar_enabled:
                sonar = self.world.sonar(p.x, p.y, p.th, self.now)
        rotvel = math.degrees((vr - vl) / 2000.0 / p.l_nom) * 10.0
        th = self._th_units(p.oth)
        if self.timing.whole_degrees:
            vl, vr, rotvel, th = self._whole_degrees(vl, vr, rotvel)
        volts = self.battery_v
        return StandardSip(
            moving=p.moving,
            x=_i16_wrap(p.ox * self._units_per_m) & 0xFFFF,
            y=_i16_wrap(p.oy * self._units_per_m) & 0xFFFF,
            th=th,
            left_vel=_i16_wrap(vl),
            right_vel=_i16_wrap(vr),
            battery=max(0, min(255, int(round(volts * 10.0)))),
            stall_bumpers=stall,
            control=self._th_units(self.heading_setpoint),
            flags=flags,
            compass=0,
            sonar=sonar,
            grip_state=0,
            anport=0,
            analog=0,
            digin=0,
            digout=0,
            battery_x10=max(0, min(0xFFFF, int(round(volts * 10.0)))),
            charge_state=0,
            rot_vel=_i16_wrap(rotvel),
            fault_flags=0,
            lat_vel=0,
            temperature=-128,
            state_of_charge=self.state_of_charge,
            uctime=int(round(self.now * 1e6)) & 0xFFFFFFFF,
        )

    def _whole_degrees(self, vl: float, vr: float, rotvel: float) -> tuple[int, int, int, int]:
        """(left, right mm/s, ROTVEL, heading units) as AMRISim fills its SIP: the heading rounded to
        a whole degree, then truncated to angle units; the turn rate rounded to whole deg/s (ROTVEL
        in tenths); the wheel speeds rebuilt from the rounded speed and turn rate with DiffConvFactor,
        truncated."""
        c = self.params.client
        deg = round(math.degrees(_wrap_pi(self.plant.oth)))
        rv = round(rotvel / 10.0)
        tv = round((vl + vr) / 2.0)
        dv = math.radians(rv) / c.diff_conv
        return int(tv - dv), int(tv + dv), rv * 10, int(math.radians(deg) / c.angle_conv_rad)

    @staticmethod
    def _th_units(rad: float) -> int:
        """Heading in 4096ths of a turn, kept in -2048..2047 (spec 4.4)."""
        n = int(round(rad * _TH_UNITS)) % 4096
        return n - 4096 if n >= 2048 else n

    def encoder_packet(self) -> EncoderPacket | None:
        """None unless the ENCODER stream is on; ENCODER 1 gives exactly one packet."""
        if self.encoder_mode <= 0:
            return None
        if self.encoder_mode == 1:
            self.encoder_mode = 0
        left, right = self.encoder_ticks
        return EncoderPacket(left=left, right=right)

    def simstat(self) -> SimStat | None:
        """A SIMSTAT while SIM_STAT 2 streaming is on, else None (SIM_STAT 1 is answered at once)."""
        return self._simstat() if self.simstat_mode >= 2 else None

    def sim_truth(self) -> SimTruth | None:
        """The full-precision truth of now (SimTruth, 0xF3) while SIM_TRUTH 1 is on, else None."""
        if not self.sim_truth_on:
            return None
        x, y, th = self.truth
        v, w = self.truth_velocity
        return SimTruth(int(round(self.now * 1e6)) & 0xFFFFFFFF, x, y, th, v, w,
                        in_map=self.world is not None)

    def _simstat(self) -> SimStat:
        x, y, th = self.truth
        ox, oy, oth = self.odometry_in_world
        cycle = self.params.firmware.sip_cycle_ms
        return SimStat(
            flags=0x4,  # bit 2: odometry-error data present
            sim_interval=cycle,
            real_interval=cycle,
            last_interval=cycle,
            true_x=int(round(x * 1000.0)),
            true_y=int(round(y * 1000.0)),
            true_z=0,
            true_th=int(round(math.degrees(th))),
            latitude=0,
            longitude=0,
            altitude=0,
            gps_dop=-1,
            odom_err_x=int(round((ox - x) * 1000.0)),
            odom_err_y=int(round((oy - y) * 1000.0)),
            odom_err_th=int(round(math.degrees(_wrap_pi(oth - th)))),
        )

    def config_packet(self) -> ConfigPacket:
        """A complete, non-zero CONFIG packet from the parameters and the current settings (spec 5.1)."""
        fw, ident, client = self.params.firmware, self.params.identity, self.params.client
        bumpers = self.params.bumpers
        return ConfigPacket(
            robot_class=ident.robot_class,
            subclass=ident.subclass,
            serial=ident.serial,
            rot_vel_top=fw.rot_vel_top_deg_s,
            trans_vel_top=fw.trans_vel_top_mm_s,
            rot_accel_top=fw.rot_accel_top_deg_s2,
            trans_accel_top=fw.trans_accel_top_mm_s2,
            pwm_max=1000,
            name=ident.name,
            sip_cycle=fw.sip_cycle_ms,
            host_baud=0,
            aux1_baud=0,
            has_gripper=0,
            front_sonar=1 if client.sonar_count else 0,
            rear_sonar=1 if client.sonar_count > 8 else 0,
            low_battery=int(round(fw.battery_low_v * 10)),
            rev_count=fw.rev_count,
            watchdog=fw.watchdog_ms,
            normal_mpacs=0,
            stall_val=0,
            stall_count=0,
            joy_vel=0,
            joy_rot_vel=0,
            rot_vel_max=self.rot_vel_max,
            trans_vel_max=self.trans_vel_max,
            rot_accel=self.rot_accel,
            rot_decel=self.rot_decel,
            rot_kp=0,
            rot_kv=0,
            rot_ki=0,
            trans_accel=self.trans_accel,
            trans_decel=self.trans_decel,
            trans_kp=0,
            trans_kv=0,
            trans_ki=0,
            # a ring that is not fitted has no segments (the counts are ARIA's, for a fitted ring)
            front_bumps=client.front_bumpers if bumpers.front_ring else 0,
            rear_bumps=client.rear_bumpers if bumpers.rear_ring else 0,
            charger=0,
            sonar_cycle=40,
            auto_baud=fw.auto_baud,
            gyro_type=0,
            drift_factor=0,
            aux2_baud=0,
            aux3_baud=0,
            ticks_mm=fw.ticks_mm,
            shutdown_voltage=int(round((fw.battery_low_v - 0.5) * 10)),
            firmware_version=ident.firmware,
        )
