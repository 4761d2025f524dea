"""Tiny test plants for the pure laws (no driver): an ideal unicycle and a lagged one.

IdealPlant: v and w follow the law's commanded accelerations exactly, integrated finely between
ticks. LagPlant: the firmware's acceleration ramp on the (v, w) setpoint, then a first-order
velocity lag per wheel. `run(law, ref, plant, ...)` closes the loop at Ts and returns arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from controller.laws import ControlOutput, State
from controller.trajectory import Reference


@dataclass
class IdealPlant:
    """Unicycle with v' = a_v, w' = a_w held over the tick (exact actuator)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    v: float = 0.0
    w: float = 0.0
    substeps: int = 20

    def state(self) -> State:
        return State(self.x, self.y, self.theta, self.v, self.w)

    def advance(self, out: ControlOutput, dt: float) -> None:
        h = dt / self.substeps
        for _ in range(self.substeps):
            # midpoint rule for the pose; v and w are exact (constant acceleration)
            vm, wm = self.v + 0.5 * h * out.a_v, self.w + 0.5 * h * out.a_w
            thm = self.theta + 0.5 * h * wm
            self.x += h * vm * math.cos(thm)
            self.y += h * vm * math.sin(thm)
            self.theta += h * wm
            self.v += h * out.a_v
            self.w += h * out.a_w


@dataclass
class LagPlant:
    """Velocity setpoint -> firmware ramp (accel/decel) -> per-wheel first-order lag tau."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    tau: float = 0.05  # s, wheel velocity-loop time constant
    accel: float = 0.3  # m/s^2 (firmware TransAccel)
    decel: float = 0.6  # m/s^2
    rot_accel: float = math.radians(100.0)  # rad/s^2
    half_track: float = 0.24
    substeps: int = 20
    v_sp: float = 0.0
    w_sp: float = 0.0
    wheels: list[float] = field(default_factory=lambda: [0.0, 0.0])  # linear wheel speeds R, L (m/s)

    @property
    def v(self) -> float:
        return 0.5 * (self.wheels[0] + self.wheels[1])

    @property
    def w(self) -> float:
        return (self.wheels[0] - self.wheels[1]) / (2 * self.half_track)

    def state(self) -> State:
        return State(self.x, self.y, self.theta, self.v, self.w)

    def advance(self, out: ControlOutput, dt: float) -> None:
        h = dt / self.substeps
        L = self.half_track
        for _ in range(self.substeps):
            lim = self.accel if abs(out.v_cmd) > abs(self.v_sp) else self.decel
            self.v_sp += max(-lim * h, min(lim * h, out.v_cmd - self.v_sp))
            self.w_sp += max(-self.rot_accel * h, min(self.rot_accel * h, out.w_cmd - self.w_sp))
            targets = (self.v_sp + L * self.w_sp, self.v_sp - L * self.w_sp)
            k = 1.0 - math.exp(-h / self.tau)
            v0, w0 = self.v, self.w
            self.wheels = [wh + k * (tg - wh) for wh, tg in zip(self.wheels, targets)]
            vm, wm = 0.5 * (v0 + self.v), 0.5 * (w0 + self.w)
            thm = self.theta + 0.5 * h * wm
            self.x += h * vm * math.cos(thm)
            self.y += h * vm * math.sin(thm)
            self.theta += h * wm


def place(plant, ref: Reference, initial_error: tuple[float, float, float] = (0.0, 0.0, 0.0)):
    """Put the plant at the reference start offset by (xe, ye, theta_e) in the desired frame."""
    x0, y0, th0 = ref.start_pose
    xe, ye, the = initial_error
    c, s = math.cos(th0), math.sin(th0)
    plant.x, plant.y, plant.theta = x0 + c * xe - s * ye, y0 + s * xe + c * ye, th0 + the
    return plant


def run(law, ref: Reference, plant, settle: float = 5.0, initial_error=(0.0, 0.0, 0.0),
        start_moving: bool = False) -> dict[str, np.ndarray]:
    """Close the loop at ref.ts over [0, duration + settle]; returns per-tick arrays."""
    place(plant, ref, initial_error)
    if start_moving and isinstance(plant, IdealPlant):
        plant.v, plant.w = float(ref.v[0]), float(ref.w[0])
    st = plant.state()
    law.reset(st.v, st.w)
    n = int(round((ref.duration + settle) / ref.ts)) + 1
    keys = ("t", "x", "y", "theta", "v", "w", "xd", "yd", "thd", "vd", "wd", "xe", "ye", "the",
            "s1", "s2", "a_v", "a_w", "u1", "u2", "v_cmd", "w_cmd", "sat")
    rec = {k: np.zeros(n) for k in keys}
    for k in range(n):
        t = k * ref.ts
        st = plant.state()
        r = ref.sample(t)
        out = law.step(st, r, ref.ts)
        row = (t, st.x, st.y, st.theta, st.v, st.w, r.x, r.y, r.theta, r.v, r.w, out.xe, out.ye,
               out.theta_e, out.s1, out.s2, out.a_v, out.a_w, out.u1, out.u2, out.v_cmd, out.w_cmd,
               float(out.saturated))
        for key, val in zip(keys, row):
            rec[key][k] = val
        plant.advance(out, ref.ts)
    return rec


@dataclass
class DelayedPlant(IdealPlant):
    """The ideal unicycle, but each command acts `delay` seconds after it was given: the law's
    accelerations reach the robot late (a stage update step, a serial line, a firmware pick-up)."""

    delay: float = 0.1
    t: float = 0.0
    _queue: list = field(default_factory=list)  # (time it acts from, a_v, a_w)

    def advance(self, out: ControlOutput, dt: float) -> None:
        self._queue.append((self.t + self.delay, out.a_v, out.a_w))
        h = dt / self.substeps
        for _ in range(self.substeps):
            tm = self.t + 0.5 * h
            a_v = a_w = 0.0
            for te, av, aw in self._queue:
                if te <= tm + 1e-12:
                    a_v, a_w = av, aw
            vm, wm = self.v + 0.5 * h * a_v, self.w + 0.5 * h * a_w
            thm = self.theta + 0.5 * h * wm
            self.x += h * vm * math.cos(thm)
            self.y += h * vm * math.sin(thm)
            self.theta += h * wm
            self.v += h * a_v
            self.w += h * a_w
            self.t += h
        while len(self._queue) > 1 and self._queue[1][0] <= self.t:
            self._queue.pop(0)


def run_predicted(law, ref: Reference, plant, predictor, settle: float = 5.0,
                  initial_error=(0.0, 0.0, 0.0)) -> dict[str, np.ndarray]:
    """`run` with a `controller.predictor.Predictor` in the loop, as controller/loop.py does it:
    the law at the predicted state against the reference at t + delay; errors of the real state."""
    from controller.laws import tracking_errors

    place(plant, ref, initial_error)
    st = plant.state()
    law.reset(st.v, st.w)
    n = int(round((ref.duration + settle) / ref.ts)) + 1
    keys = ("t", "xe", "ye", "the", "v_cmd", "w_cmd", "vd", "wd", "delay")
    rec = {k: np.zeros(n) for k in keys}
    for k in range(n):
        t = k * ref.ts
        st = plant.state()
        r = ref.sample(t)
        p = predictor.predict(st, t)
        out = law.step(p.state, ref.sample(t + p.delay_s) if p.delay_s > 0 else r, ref.ts)
        predictor.commanded(t, out.v_cmd, out.w_cmd)
        xe, ye, the = tracking_errors(st, r)
        for key, val in zip(keys, (t, xe, ye, the, out.v_cmd, out.w_cmd, r.v, r.w, p.delay_s)):
            rec[key][k] = val
        plant.advance(out, ref.ts)
    return rec
