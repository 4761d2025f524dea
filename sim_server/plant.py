"""The emulated robot's physics: model (7) with per-wheel PI loops, ramps and disturbances.

Pure numerics, deterministic for a given seed. Internally SI units (m, rad, s). The firmware
(`firmware.py`) sets the motion targets; `advance(dt)` integrates fixed steps of
`firmware.integration_step_ms` and carries the remainder. Plain floats in one loop: the
lockstep benchmark needs a 100 ms cycle to cost well under a millisecond.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass
from typing import Any, Protocol

from patrolbot.params import RobotParams

from . import fast_plant
from .scenario import Scenario, check_scenario
from .stage_body import run_until
from .timing import SNAP_V, SNAP_W, stage_step

TRANS_VEL, TRANS_MOVE = 0, 1  # translation channel: velocity or MOVE (position) mode
ROT_VEL, ROT_HEAD = 0, 1  # rotation channel: velocity or HEAD (heading) mode
_MOVE_DONE_M = 0.0005  # MOVE finished within 0.5 mm of the goal
_HEAD_DONE_RAD = math.radians(0.05)
_POS_GAIN = 6.0  # 1/s: MOVE/HEAD end their approach exponentially
_WHEEL_LAG_S = 0.08  # about the PI loops' lag behind the setpoint
_REST = 1e-4  # below this (m/s, rad/s) an idle robot is snapped to an exact rest
_COULOMB_SLOPE = 1.0 / 0.05  # full Coulomb torque from 0.05 rad/s of wheel speed on
_UPDATE_EPS = 1e-9  # step times are sums of 2 ms: an update within 1 ns is due


class UpdateSchedule(Protocol):
    def next_update(self, after: float) -> float: ...


@dataclass(frozen=True)
class PlantState:
    """A read-only snapshot for tests and telemetry."""

    t: float
    truth: tuple[float, float, float]  # x m, y m, theta rad (unwrapped)
    odometry: tuple[float, float, float]  # firmware odometry, nominal geometry
    v: float  # true body speed from the wheel rotation (m/s)
    w: float  # rad/s
    setpoint: tuple[float, float]  # ramped (v, w) setpoints
    wheel_speeds: tuple[float, float]  # left, right wheel angular speed rad/s
    torques: tuple[float, float]  # left, right N m
    stalled: tuple[bool, bool]  # left, right


class Plant:
    """Rigid differential-drive body (7), two PI-driven wheels, truth and odometry kept apart."""

    driving_fast_path = True  # False: always the general loop (tests compare the two)
    driving_compiled = True  # False: the driving loop interpreted even with numba (tests compare)

    def __init__(self, params: RobotParams, scenario: Scenario | None = None, seed: int = 0, *,
                 start: tuple[float, float, float] | None = None, contact: Any = None):
        """`start`: the true start pose (x m, y m, heading deg; default the scenario's, else the
        origin); `contact`: a sim_server.contact.ContactGuard that keeps the body out of a map."""
        self.params = params
        self.scenario = sc = scenario or Scenario()
        check_scenario(sc, params.physical, sc.source or "scenario")
        self.start = start if start is not None else (sc.start or (0.0, 0.0, 0.0))
        self.contact = contact
        self.pinned = False  # the contact guard holds the body against an obstacle: wheels blocked
        ph, fw = params.physical, params.firmware
        self.dt = fw.integration_step_ms / 1000.0
        self.r_nom = ph.wheel_radius_m
        self.l_nom = ph.half_track_m
        g = sc.geometry
        self.r_left = ph.wheel_radius_m * (1.0 + g.left_radius_pct / 100.0)
        self.r_right = ph.wheel_radius_m * (1.0 + g.right_radius_pct / 100.0)
        self.l_true = ph.half_track_m * (1.0 + g.track_pct / 100.0)
        self.kp, self.ki = fw.wheel_kp, fw.wheel_ki
        self.torque_limit = fw.torque_limit_nm
        self._seed = sc.seed if sc.seed is not None else seed
        # The simulation's update step (set by the firmware, see use_updates): None = no updates,
        # continuous ramps and a noiseless odometry.
        self.update_s: float | None = None
        self.stepped = False  # velocity setpoint moved once per update (Stage's position model)
        self.max_v, self.max_w = math.inf, math.inf  # ... and clipped at the simulator's maxima
        self.stage_motion = False  # the body moved by that velocity per update (sim_server/stage_body)
        self.schedule: UpdateSchedule | None = None  # update instants off the grid (AMRISim's loop)
        n = sc.odometry_noise
        self.odo_noise = (n.x, n.theta) if n.mode == "each_update" else None
        self.reset()

    def use_updates(self, update_s: float, stepped: bool, max_v: float = math.inf,
                    max_w: float = math.inf, stage_motion: bool = False) -> None:
        """Run on the firmware's update step: with `stepped` the velocity setpoints change only at
        an update (sim_server/timing.stage_step, clipped at max_v, max_w); with `stage_motion` that
        velocity moves the body itself, once per update (sim_server/stage_body: no wheel loops, no
        model (7)); a scenario's odometry noise is drawn afresh at every update."""
        self.update_s = update_s
        self.stepped = stepped or stage_motion
        self.stage_motion = stage_motion
        self.max_v, self.max_w = (max_v, max_w) if self.stepped else (math.inf, math.inf)
        self._next_update = self._update_after(self.t - update_s)

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Power-on: at rest at the scenario's start pose, odometry 0, default ramps."""
        fw = self.params.firmware
        self.t = 0.0
        self._carry = 0.0
        sx, sy, sth = self.start
        self.x, self.y, self.th = sx, sy, math.radians(sth)
        self.ox = self.oy = self.oth = 0.0  # firmware odometry
        self.os = 0.0  # signed odometry path length (MOVE goals are measured on it)
        self.enc_left = self.enc_right = 0.0  # wheel contact distance without slip, nominal R (m)
        self.v = self.w = 0.0
        self.truth_v = self.truth_w = 0.0  # ground speeds with slip (the last step's)
        self.sp_v = self.sp_w = 0.0
        self.target_v = self.target_w = 0.0
        self.trans_mode, self.rot_mode = TRANS_VEL, ROT_VEL
        self.move_goal = 0.0
        self.head_goal = 0.0
        self.move_speed = fw.trans_vel_max_mm_s / 1000.0
        self.head_speed = math.radians(fw.rot_vel_max_deg_s)
        self.acc_v = fw.trans_accel_mm_s2 / 1000.0
        self.dec_v = fw.trans_decel_mm_s2 / 1000.0
        self.acc_w = math.radians(fw.rot_accel_deg_s2)
        self.dec_w = math.radians(fw.rot_decel_deg_s2)
        self.estop_dec = False  # ESTOP: decelerate at the top rates until at rest
        self.motors_enabled = False
        self.halted = False  # watchdog expired: targets read as 0, kept for the resume
        self.int_left = self.int_right = 0.0
        self.tq_left = self.tq_right = 0.0
        self.sat_time_left = self.sat_time_right = 0.0
        self.stall_left = self.stall_right = False
        self._rng_slip = random.Random(f"{self._seed}-slip")
        self.slip_left = self.slip_right = 0.0
        self._slip_next = 0.0
        u = self.scenario.uncertainty
        self._alpha, self._beta = u.alpha_beta(self.params.physical, 0.0)
        self._rng_odo = random.Random(f"{self._seed}-odometry")
        self.odo_err = (0.0, 0.0)  # the current update's odometry error (distance, turn fractions)
        self._next_update = 0.0 if self.update_s is not None else math.inf
        self.pinned = False
        if self.contact is not None:
            self.contact.reset()

    def snapshot(self) -> PlantState:
        return PlantState(
            t=self.t,
            truth=(self.x, self.y, self.th),
            odometry=(self.ox, self.oy, self.oth),
            v=self.v,
            w=self.w,
            setpoint=(self.sp_v, self.sp_w),
            wheel_speeds=self.wheel_speeds,
            torques=(self.tq_left, self.tq_right),
            stalled=(self.stall_left, self.stall_right),
        )

    @property
    def wheel_speeds(self) -> tuple[float, float]:
        """Left, right wheel angular speeds (rad/s), from the true geometry."""
        return ((self.v - self.l_true * self.w) / self.r_left,
                (self.v + self.l_true * self.w) / self.r_right)

    @property
    def encoder_speeds(self) -> tuple[float, float]:
        """Left, right wheel speeds as the encoders report them (m/s, nominal radius)."""
        wl, wr = self.wheel_speeds
        return wl * self.r_nom, wr * self.r_nom

    @property
    def moving(self) -> bool:
        return (abs(self.v) > 1e-4 or abs(self.w) > 1e-4 or self.sp_v != 0.0 or self.sp_w != 0.0)

    def at_rest(self) -> bool:
        return (self.v == 0.0 and self.w == 0.0 and self.sp_v == 0.0 and self.sp_w == 0.0
                and self.int_left == 0.0 and self.int_right == 0.0)

    # ---------------------------------------------------------- integration
    def advance(self, dt: float) -> None:
        """Integrate whole steps covering `dt` seconds; the remainder is carried to the next call.
        (Stage motion has no steps: every update before the new time runs, nothing else moves.)"""
        if dt <= 0.0:
            return
        if self.stage_motion:
            run_until(self, self.t + dt)
            return
        total = self._carry + dt
        n = int(total / self.dt + 1e-9)
        self._carry = total - n * self.dt
        if n > 0:
            if self.contact is None:
                self._run(n)
            else:  # in a map: the same steps, the body stopped at the first contact
                self.contact.run(self, n)

    def _targets_idle(self) -> bool:
        return (self.halted or not self.motors_enabled
                or (self.target_v == 0.0 and self.target_w == 0.0
                    and self.trans_mode == TRANS_VEL and self.rot_mode == ROT_VEL))

    def reseed(self, tag: str) -> None:
        """Restart the slip-noise stream (named by `tag`) from now: lockstep runs then do not
        depend on how much time passed before they started."""
        self._rng_slip = random.Random(f"{self._seed}-slip-{tag}")
        self._slip_next = self.t
        self.slip_left = self.slip_right = 0.0
        self._rng_odo = random.Random(f"{self._seed}-odometry-{tag}")

    def _update_after(self, t: float) -> float:
        """The first update instant after t (inf without updates)."""
        if self.update_s is None:
            return math.inf
        if self.schedule is not None:
            return self.schedule.next_update(t)
        return (math.floor(t / self.update_s + _UPDATE_EPS) + 1) * self.update_s

    def _update(self, t: float) -> None:
        """An update of the simulation at t: a fresh odometry error; schedule the next update."""
        if self.odo_noise is not None:
            ex, eth = self.odo_noise
            rng = self._rng_odo
            self.odo_err = (rng.uniform(-ex, ex), rng.uniform(-eth, eth))
        self._next_update = self._update_after(t)

    def _stall_window(self) -> tuple[float, float, bool, bool] | None:
        """(start, end, left blocked, right blocked) of the scenario's wheel-stall fault, or None;
        both wheels, throughout, while the body is held against an obstacle."""
        if self.pinned:
            return (-math.inf, math.inf, True, True)
        f = getattr(self.scenario, "faults", None)
        if f is None or f.stall_at_s is None or f.stall_for_s <= 0:
            return None
        return (f.stall_at_s, f.stall_at_s + f.stall_for_s, f.stall_wheel in ("left", "both"),
                f.stall_wheel in ("right", "both"))

    def _disturbed(self, t0: float, t1: float) -> bool:
        for p in self.scenario.pushes:
            if p.at_s < t1 and p.at_s + p.duration_s > t0:
                return True
        return False

    def _run(self, n: int) -> None:
        h = self.dt
        # Fast path: a robot at rest with nothing to do stays exactly where it is.
        if self.at_rest() and self._targets_idle() and not self._disturbed(self.t, self.t + n * h):
            self.t += n * h
            if self._next_update <= self.t + _UPDATE_EPS and self.update_s is not None:
                # updates while at rest change nothing; the next one is the first not yet run
                self._next_update = math.ceil(self.t / self.update_s - _UPDATE_EPS) * self.update_s
            self.truth_v = self.truth_w = 0.0
            self.tq_left = self.tq_right = 0.0
            self.sat_time_left = self.sat_time_right = 0.0
            self.stall_left = self.stall_right = False
            if self.scenario.uncertainty.varies:
                self._alpha, self._beta = self.scenario.uncertainty.alpha_beta(self.params.physical, self.t)
            return
        sc = self.scenario
        phys = self.params.physical
        unc = sc.uncertainty
        varies = unc.varies
        pushes = sc.pushes
        slip_sigma = sc.slip.sigma
        slip_period = sc.slip.period_s
        rng = self._rng_slip
        coul = sc.friction.coulomb_nm
        visc = sc.friction.viscous_nm_s
        drv = sc.drive
        stall_t, stall_e = drv.stall_time_s, drv.stall_error_rad_s
        damping = drv.disabled_damping_nm_s
        kp, ki, lim = self.kp, self.ki, self.torque_limit
        r_nom, l_nom = self.r_nom, self.l_nom
        rl, rr, lt = self.r_left, self.r_right, self.l_true
        blocked = self._stall_window()
        t_end = self.t + n * h
        if (self.driving_fast_path and self.motors_enabled and not self.halted and not self.estop_dec
                and self.trans_mode == TRANS_VEL
                and self.rot_mode == ROT_VEL and not varies and not pushes and not slip_sigma
                and (blocked is None or blocked[1] <= self.t or blocked[0] >= t_end)):
            self._run_driving(n)
            return
        fw = self.params.firmware
        top_dec_v = fw.trans_accel_top_mm_s2 / 1000.0
        top_dec_w = math.radians(fw.rot_accel_top_deg_s2)

        t = self.t
        x, y, th = self.x, self.y, self.th
        ox, oy, oth, os_ = self.ox, self.oy, self.oth, self.os
        encl, encr = self.enc_left, self.enc_right
        v, w = self.v, self.w
        sp_v, sp_w = self.sp_v, self.sp_w
        il, ir = self.int_left, self.int_right
        satl, satr = self.sat_time_left, self.sat_time_right
        alpha, beta = self._alpha, self._beta
        enabled = self.motors_enabled
        halted = self.halted
        tmode, rmode = self.trans_mode, self.rot_mode
        tgt_v, tgt_w = self.target_v, self.target_w
        nl, nr = self.slip_left, self.slip_right
        slip_next = self._slip_next
        estop = self.estop_dec
        tql = tqr = 0.0
        vt = wt = 0.0
        acc_v, dec_v, acc_w, dec_w = self.acc_v, self.dec_v, self.acc_w, self.dec_w
        two_l_nom, two_lt = 2.0 * l_nom, 2.0 * lt
        stepped, us, mv, mw = self.stepped, self.update_s or 0.0, self.max_v, self.max_w
        nxt = self._next_update - _UPDATE_EPS
        ex_o, eth_o = self.odo_err
        noisy = self.odo_noise is not None

        for _ in range(n):
            upd = t >= nxt
            if upd:  # an update of the simulation (stage timing): see use_updates
                self._update(t)
                nxt = self._next_update - _UPDATE_EPS
                ex_o, eth_o = self.odo_err
            if varies:
                alpha, beta = unc.alpha_beta(phys, t)
            # Effective masses for the force form of (7): v' = (F_R+F_L)/m, w' = L(F_R-F_L)/I.
            inv_m = alpha * r_nom
            inv_i = beta * r_nom / l_nom

            wl = (v - lt * w) / rl
            wr = (v + lt * w) / rr
            if enabled:
                # ---- the firmware's setpoint generator (position modes, then ramps)
                if halted:
                    tv = tw = 0.0
                else:
                    if tmode == TRANS_MOVE:
                        rem = self.move_goal - os_
                        if abs(rem) < _MOVE_DONE_M and abs(v) < 0.002:
                            tmode = TRANS_VEL
                            tgt_v = tv = 0.0
                        else:
                            # braking curve, and a linear end so the lag of the wheels cannot overshoot
                            rem -= v * _WHEEL_LAG_S  # where the lagging wheels will really stop
                            tv = min(self.move_speed, math.sqrt(2.0 * dec_v * abs(rem)),
                                     _POS_GAIN * abs(rem))
                            tv = tv if rem > 0 else -tv
                    else:
                        tv = tgt_v
                    if rmode == ROT_HEAD:
                        rem = self.head_goal - oth
                        if abs(rem) < _HEAD_DONE_RAD and abs(w) < 0.005:
                            rmode = ROT_VEL
                            tgt_w = tw = 0.0
                        else:
                            rem -= w * _WHEEL_LAG_S
                            tw = min(self.head_speed, math.sqrt(2.0 * dec_w * abs(rem)),
                                     _POS_GAIN * abs(rem))
                            tw = tw if rem > 0 else -tw
                    else:
                        tw = tgt_w
                if estop:
                    tv = tw = 0.0
                    da_v = dd_v = top_dec_v
                    da_w = dd_w = top_dec_w
                else:
                    da_v, dd_v, da_w, dd_w = acc_v, dec_v, acc_w, dec_w
                if stepped:
                    if upd:  # stepped at the start of an update, held through it
                        sp_v = stage_step(max(-mv, min(mv, tv)), sp_v, da_v, dd_v, us, SNAP_V)
                        sp_w = stage_step(max(-mw, min(mw, tw)), sp_w, da_w, dd_w, us, SNAP_W)
                else:
                    if sp_v < tv:
                        sp_v += (da_v if sp_v >= 0.0 else dd_v) * h
                        if sp_v > tv:
                            sp_v = tv
                    elif sp_v > tv:
                        sp_v -= (dd_v if sp_v > 0.0 else da_v) * h
                        if sp_v < tv:
                            sp_v = tv
                    if sp_w < tw:
                        sp_w += (da_w if sp_w >= 0.0 else dd_w) * h
                        if sp_w > tw:
                            sp_w = tw
                    elif sp_w > tw:
                        sp_w -= (dd_w if sp_w > 0.0 else da_w) * h
                        if sp_w < tw:
                            sp_w = tw
                if estop and sp_v == 0.0 and sp_w == 0.0:
                    estop = False
                # ---- per-wheel PI in the firmware's nominal geometry, conditional anti-windup
                # (written out for both wheels: this runs 50x per SIP cycle, a call would cost more)
                el = (sp_v - l_nom * sp_w) / r_nom - wl
                er = (sp_v + l_nom * sp_w) / r_nom - wr
                nil = il + el * h
                tql = kp * el + ki * nil
                if tql > lim:
                    tql = lim
                    if el > 0.0:
                        nil = il
                    satl = satl + h if abs(el) > stall_e else 0.0
                elif tql < -lim:
                    tql = -lim
                    if el < 0.0:
                        nil = il
                    satl = satl + h if abs(el) > stall_e else 0.0
                else:
                    satl = 0.0
                il = nil
                nir = ir + er * h
                tqr = kp * er + ki * nir
                if tqr > lim:
                    tqr = lim
                    if er > 0.0:
                        nir = ir
                    satr = satr + h if abs(er) > stall_e else 0.0
                elif tqr < -lim:
                    tqr = -lim
                    if er < 0.0:
                        nir = ir
                    satr = satr + h if abs(er) > stall_e else 0.0
                else:
                    satr = 0.0
                ir = nir
            else:
                # Motors off: no drive, only back-EMF drag; the firmware forgets its setpoints.
                sp_v = sp_w = 0.0
                il = ir = 0.0
                satl = satr = 0.0
                tql = max(-lim, min(lim, -damping * wl))
                tqr = max(-lim, min(lim, -damping * wr))

            # ---- wheel torques to ground forces, friction opposing the wheel's turn
            fl, fr = tql, tqr
            if visc:
                fl -= visc * wl
                fr -= visc * wr
            if coul:
                # Coulomb friction, regularised near zero speed so explicit steps cannot chatter.
                fl -= coul * max(-1.0, min(1.0, wl * _COULOMB_SLOPE))
                fr -= coul * max(-1.0, min(1.0, wr * _COULOMB_SLOPE))
            fl /= rl
            fr /= rr

            # ---- kinematics with the speeds at the start of the step (explicit, consistent)
            dl = wl * rl  # wheel contact speeds without slip
            dr = wr * rr
            # the encoders count what the wheel turned; the firmware converts with the nominal R
            el_m = wl * r_nom * h
            er_m = wr * r_nom * h
            encl += el_m
            encr += er_m
            ds = 0.5 * (el_m + er_m)
            dth = (er_m - el_m) / two_l_nom
            if noisy:  # the odometry's error of this update (Stage's random_each_update)
                ds *= 1.0 + ex_o
                dth *= 1.0 + eth_o
            mid = oth + 0.5 * dth
            ox += ds * math.cos(mid)
            oy += ds * math.sin(mid)
            oth += dth
            os_ += ds
            # ground truth: the contact slips by a random fraction per wheel
            if slip_sigma:
                if t >= slip_next:
                    nl = rng.gauss(0.0, slip_sigma)
                    nr = rng.gauss(0.0, slip_sigma)
                    slip_next = t + slip_period
                dl *= 1.0 + nl
                dr *= 1.0 + nr
            vt = 0.5 * (dl + dr)
            wt = (dr - dl) / two_lt
            mid = th + 0.5 * wt * h
            c, s = math.cos(mid), math.sin(mid)
            x += vt * c * h
            y += vt * s * h
            if pushes:
                for p in pushes:
                    if p.at_s <= t < p.at_s + p.duration_s:
                        x -= p.lateral_m_s * s * h
                        y += p.lateral_m_s * c * h
            th += wt * h

            # ---- dynamics (7)
            v += (fl + fr) * inv_m * h
            w += lt * (fr - fl) * inv_i * h
            if blocked is not None and blocked[0] <= t < blocked[1]:
                # A blocked wheel does not turn: the body pivots about it (or stands, both blocked).
                wl_n = 0.0 if blocked[2] else (v - lt * w) / rl
                wr_n = 0.0 if blocked[3] else (v + lt * w) / rr
                v = 0.5 * (wl_n * rl + wr_n * rr)
                w = (wr_n * rr - wl_n * rl) / two_lt
            t += h

        # Snap a robot that has come to rest with nothing commanded to an exact rest.
        if (abs(v) < _REST and abs(w) < _REST and sp_v == 0.0 and sp_w == 0.0
                and (not enabled or halted or (tgt_v == 0.0 and tgt_w == 0.0
                                               and tmode == TRANS_VEL and rmode == ROT_VEL))):
            # like firmware switching the PWM off at a zero setpoint: no creeping integrators
            v = w = 0.0
            il = ir = 0.0

        self.t = t
        self.x, self.y, self.th = x, y, th
        self.ox, self.oy, self.oth, self.os = ox, oy, oth, os_
        self.enc_left, self.enc_right = encl, encr
        self.v, self.w = v, w
        self.truth_v, self.truth_w = vt, wt
        self.sp_v, self.sp_w = sp_v, sp_w
        self.int_left, self.int_right = il, ir
        self.tq_left, self.tq_right = tql, tqr
        self.sat_time_left, self.sat_time_right = satl, satr
        self.stall_left, self.stall_right = satl > stall_t, satr > stall_t
        self._alpha, self._beta = alpha, beta
        self.trans_mode, self.rot_mode = tmode, rmode
        self.target_v, self.target_w = tgt_v, tgt_w
        self.slip_left, self.slip_right = nl, nr
        self._slip_next = slip_next
        self.estop_dec = estop

    def _run_driving(self, n: int) -> None:
        """`_run` for the common case, written out without its other branches: motors on, velocity
        mode on both channels, no e-stop ramp, watchdog, slip, push, stall window or time-varying
        uncertainty in these steps: `fast_plant.steps`, the same operations in the same order as the
        general loop, so the same numbers to the last bit (tests/test_plant.py compares the two); a
        third faster interpreted, and with numba (the `fast` extra) compiled, the same numbers again."""
        kern = (fast_plant.loaded() if self.driving_compiled else None) or fast_plant.steps
        self._drive(kern, n)

    def _drive(self, kern: Any, n: int) -> None:
        """n steps of the driving loop `kern` (fast_plant.steps, interpreted or compiled): it stops
        before a step an update falls on; the update runs here and the loop goes on from that step."""
        sc = self.scenario
        visc, coul = float(sc.friction.viscous_nm_s), float(sc.friction.coulomb_nm)
        stall_t, stall_e = sc.drive.stall_time_s, sc.drive.stall_error_rad_s
        l_nom, r_nom = self.l_nom, self.r_nom
        inv_m = self._alpha * r_nom
        inv_i = self._beta * r_nom / l_nom
        stepped, us, mv, mw = self.stepped, self.update_s or 0.0, self.max_v, self.max_w
        nxt = self._next_update - _UPDATE_EPS
        ex_o, eth_o = self.odo_err
        noisy = self.odo_noise is not None
        tv, tw = self.target_v, self.target_w
        acc_v, dec_v, acc_w, dec_w = self.acc_v, self.dec_v, self.acc_w, self.dec_w
        # floats throughout (a whole number from a YAML file is an int): one compiled signature
        fl = float
        const = (fl(tv), fl(tw), bool(stepped), fl(acc_v), fl(dec_v), fl(acc_w), fl(dec_w),
                 fl(self.r_left), fl(self.r_right), fl(self.l_true), fl(r_nom), fl(l_nom), fl(self.kp),
                 fl(self.ki), fl(self.torque_limit), fl(stall_e), visc, coul, _COULOMB_SLOPE)
        state = tuple(map(fl, (self.t, nxt, self.dt, self.x, self.y, self.th, self.ox, self.oy, self.oth,
                               self.os, self.enc_left, self.enc_right, self.v, self.w, self.sp_v, self.sp_w,
                               self.int_left, self.int_right, self.sat_time_left, self.sat_time_right,
                               0.0, 0.0, 0.0, 0.0)))
        tail = (bool(noisy), fl(ex_o), fl(eth_o), fl(inv_m), fl(inv_i))
        resume = False
        while True:
            out = kern(int(n), resume, *state, *const, *tail)
            n -= out[0]
            t = out[1]
            if n <= 0:
                break
            # an update is due at the step from t: as the interpreted loop does at its top
            self._update(t)
            nxt = self._next_update - _UPDATE_EPS
            ex_o, eth_o = self.odo_err
            tail = (bool(noisy), fl(ex_o), fl(eth_o), fl(inv_m), fl(inv_i))
            sp_v, sp_w = out[13], out[14]
            if stepped:
                sp_v = stage_step(max(-mv, min(mv, tv)), sp_v, acc_v, dec_v, us, SNAP_V)
                sp_w = stage_step(max(-mw, min(mw, tw)), sp_w, acc_w, dec_w, us, SNAP_W)
            state = (t, fl(nxt), fl(self.dt), *out[2:13], fl(sp_v), fl(sp_w), *out[15:])
            resume = True
        self._end_drive(*out[1:], stall_t=stall_t)

    def _end_drive(self, t: float, x: float, y: float, th: float, ox: float, oy: float, oth: float,
                   os_: float, encl: float, encr: float, v: float, w: float, sp_v: float, sp_w: float,
                   il: float, ir: float, satl: float, satr: float, tql: float, tqr: float, vt: float,
                   wt: float, *, stall_t: float) -> None:
        """The driving loop's state after its steps (either loop), an idle robot snapped to rest."""
        if (abs(v) < _REST and abs(w) < _REST and sp_v == 0.0 and sp_w == 0.0 and self.target_v == 0.0
                and self.target_w == 0.0):
            v = w = 0.0
            il = ir = 0.0
        self.t = t
        self.x, self.y, self.th = x, y, th
        self.ox, self.oy, self.oth, self.os = ox, oy, oth, os_
        self.enc_left, self.enc_right = encl, encr
        self.v, self.w = v, w
        self.truth_v, self.truth_w = vt, wt
        self.sp_v, self.sp_w = sp_v, sp_w
        self.int_left, self.int_right = il, ir
        self.tq_left, self.tq_right = tql, tqr
        self.sat_time_left, self.sat_time_right = satl, satr
        self.stall_left, self.stall_right = satl > stall_t, satr > stall_t

    # ---------------------------------------------------- firmware-facing setters
    def set_velocity(self, v: float | None = None, w: float | None = None) -> None:
        """Velocity mode on either channel (m/s, rad/s); None leaves that channel alone."""
        if v is not None:
            self.trans_mode, self.target_v = TRANS_VEL, v
        if w is not None:
            self.rot_mode, self.target_w = ROT_VEL, w

    def start_move(self, distance_m: float, speed_m_s: float) -> None:
        self.trans_mode = TRANS_MOVE
        self.move_goal = self.os + distance_m
        self.move_speed = abs(speed_m_s)

    def start_head(self, delta_rad: float, speed_rad_s: float) -> None:
        """Turn by `delta_rad` from the current odometry heading (the caller picks the way round)."""
        self.rot_mode = ROT_HEAD
        self.head_goal = self.oth + delta_rad
        self.head_speed = abs(speed_rad_s)

    def stop(self, emergency: bool = False) -> None:
        self.set_velocity(0.0, 0.0)
        if emergency:
            self.estop_dec = True

    def reset_odometry(self, x: float = 0.0, y: float = 0.0, th: float = 0.0) -> None:
        """Odometry to (x, y, th); pending MOVE/HEAD goals move with it."""
        self.move_goal -= self.os
        self.head_goal += th - self.oth
        self.ox, self.oy, self.oth, self.os = x, y, th, 0.0

    def set_truth(self, x: float, y: float, th: float) -> None:
        self.x, self.y, self.th = x, y, th
        if self.contact is not None:
            self.contact.moved()
