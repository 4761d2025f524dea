"""Shared pieces of the tracking laws: state and output types, errors (17), rates (18), limits."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..trajectories.reference import RefSample


@dataclass(frozen=True)
class State:
    """Pose estimate and measured velocities at a tick (m, rad, m/s, rad/s)."""

    x: float
    y: float
    theta: float
    v: float = 0.0  # v_m
    w: float = 0.0  # omega_m


@dataclass(frozen=True)
class ControlOutput:
    """Velocity and wheel commands plus the law's diagnostics for one tick.

    For Kanayama s1 = s2 = 0 (no surfaces) and a_v, a_w are the command increments over dt.
    """

    v_cmd: float  # m/s
    w_cmd: float  # rad/s
    wheel_r: float  # rad/s, (30)
    wheel_l: float  # rad/s
    xe: float
    ye: float
    theta_e: float
    s1: float
    s2: float
    a_v: float  # m/s^2, after clipping
    a_w: float  # rad/s^2
    u1: float  # N m, tau_R + tau_L = a_v / alpha_nom
    u2: float  # N m, tau_R - tau_L = a_w / beta_nom
    accel_clipped: bool = False  # a_v or a_w hit a_max / alpha_max
    vel_clipped: bool = False  # vc or wc hit v_max / w_max
    wheel_scaled: bool = False  # (vc, wc) scaled for |vc| + L|wc| <= wheel_v_max
    cos_clamped: bool = False  # cos(theta_e) < c_min was clamped (notes E10)

    @property
    def saturated(self) -> bool:
        return self.accel_clipped or self.vel_clipped or self.wheel_scaled or self.cos_clamped


@dataclass(frozen=True)
class LawParams:
    """Plant constants (Table I) and command limits a law needs."""

    wheel_radius: float = 0.095  # m
    half_track: float = 0.24  # m, L
    mass: float = 46.0  # kg
    inertia: float = 2.185  # kg m^2
    v_max: float = 1.5  # m/s (firmware TransVelMax)
    w_max: float = math.radians(300.0)  # rad/s (firmware RotVelMax)
    wheel_v_max: float = 2.2  # m/s per wheel (ARIA MaxVelocity)
    # The firmware's acceleration ramps (CONFIG TransAccel/Decel, RotAccel/Decel): a command that
    # changes faster is not followed, so the laws' commanded accelerations stay within them
    # (None: no ramp known, only the gains' a_max / alpha_max).
    accel: float | None = None  # m/s^2, speeding up
    decel: float | None = None  # m/s^2, slowing down
    rot_accel: float | None = None  # rad/s^2
    rot_decel: float | None = None  # rad/s^2

    @property
    def alpha(self) -> float:
        return 1.0 / (self.wheel_radius * self.mass)

    @property
    def beta(self) -> float:
        return self.half_track / (self.wheel_radius * self.inertia)

    @classmethod
    def from_robot(cls, params: object, config: object = None) -> LawParams:
        """From a `patrolbot.params.RobotParams`, and the robot's CONFIG packet when it sent one
        (its current TransVelMax, RotVelMax and ramps win over the parameter set's)."""
        ph, fw, cl = params.physical, params.firmware, params.client  # type: ignore[attr-defined]
        vals = {"v": fw.trans_vel_max_mm_s, "w": fw.rot_vel_max_deg_s, "a": fw.trans_accel_mm_s2,
                "d": fw.trans_decel_mm_s2, "ra": fw.rot_accel_deg_s2, "rd": fw.rot_decel_deg_s2}
        if config is not None:
            for key, name in (("v", "trans_vel_max"), ("w", "rot_vel_max"), ("a", "trans_accel"),
                              ("d", "trans_decel"), ("ra", "rot_accel"), ("rd", "rot_decel")):
                got = getattr(config, name, 0) or 0
                if got > 0:
                    vals[key] = got
        return cls(
            wheel_radius=ph.wheel_radius_m, half_track=ph.half_track_m, mass=ph.mass_kg,
            inertia=ph.inertia_kgm2, v_max=vals["v"] / 1000.0, w_max=math.radians(vals["w"]),
            wheel_v_max=cl.max_velocity_mm_s / 1000.0, accel=vals["a"] / 1000.0,
            decel=vals["d"] / 1000.0, rot_accel=math.radians(vals["ra"]),
            rot_decel=math.radians(vals["rd"]),
        )


def wrap(a: float) -> float:
    """Angle to (-pi, pi]."""
    return a - 2.0 * math.pi * math.ceil((a - math.pi) / (2.0 * math.pi))


def sat(x: float) -> float:
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


def sgn(x: float) -> float:
    return 1.0 if x > 0 else (-1.0 if x < 0 else 0.0)


def clip(x: float, lim: float) -> tuple[float, bool]:
    if x > lim:
        return lim, True
    if x < -lim:
        return -lim, True
    return x, False


def _ramp(a: float, vel: float, up: float | None, down: float | None) -> tuple[float, bool]:
    lim = down if (vel > 0 and a < 0) or (vel < 0 and a > 0) else up
    if lim is None:
        return a, False
    return clip(a, lim)


def tracking_errors(st: State, ref: RefSample) -> tuple[float, float, float]:
    """(17): errors in the desired frame, robot minus desired; theta_e wrapped."""
    c, s = math.cos(ref.theta), math.sin(ref.theta)
    dx, dy = st.x - ref.x, st.y - ref.y
    return c * dx + s * dy, -s * dx + c * dy, wrap(st.theta - ref.theta)


def error_rates(st: State, ref: RefSample, xe: float, ye: float, the: float) -> tuple[float, float, float]:
    """(18) from measured velocities (never from differentiated poses)."""
    return (
        st.v * math.cos(the) - ref.v + ref.w * ye,
        st.v * math.sin(the) - ref.w * xe,
        st.w - ref.w,
    )


class CommandShaper:
    """Integrates commanded accelerations into (vc, wc) with clipping and wheel-speed scaling."""

    def __init__(self, p: LawParams, v_max: float | None, w_max: float | None, wheel_v_max: float | None):
        self.p = p
        self.v_max = v_max or p.v_max
        self.w_max = w_max or p.w_max
        self.wheel_v_max = wheel_v_max or p.wheel_v_max
        self.vc = 0.0
        self.wc = 0.0

    def reset(self, v0: float, w0: float) -> None:
        self.vc, self.wc = float(v0), float(w0)

    def ramp(self, a_v: float, a_w: float) -> tuple[float, float, bool]:
        """Clip commanded accelerations to the firmware's ramps (speeding up: accel, slowing
        down: decel), so the robot can follow every command and the integrator (vc, wc) never
        runs ahead of it (no wind-up). Returns (a_v, a_w, clipped)."""
        p = self.p
        a_v, cv = _ramp(a_v, self.vc, p.accel, p.decel)
        a_w, cw = _ramp(a_w, self.wc, p.rot_accel, p.rot_decel)
        return a_v, a_w, cv or cw

    def set(self, v: float, w: float) -> tuple[bool, bool]:
        """Take (v, w) as the new command: clip, scale to the wheel limit; returns the two flags."""
        v, cv = clip(v, self.v_max)
        w, cw = clip(w, self.w_max)
        L = self.p.half_track
        need = abs(v) + L * abs(w)
        scaled = need > self.wheel_v_max
        if scaled:
            k = self.wheel_v_max / need
            v, w = v * k, w * k
        self.vc, self.wc = v, w
        return cv or cw, scaled

    def wheels(self) -> tuple[float, float]:
        """(30): wheel angular speeds (rad/s) for the current (vc, wc)."""
        R, L = self.p.wheel_radius, self.p.half_track
        return (self.vc + L * self.wc) / R, (self.vc - L * self.wc) / R
