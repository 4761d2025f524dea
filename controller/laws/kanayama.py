"""Kanayama et al. 1990 kinematic tracking law, the baseline (controller-notes 3.2)."""

from __future__ import annotations

import math

from ..gains import KanayamaGains
from ..trajectories.reference import RefSample
from .base import CommandShaper, ControlOutput, LawParams, State, clip, tracking_errors, wrap


class Kanayama:
    """v = vd cos e3 + kx e1, w = wd + vd (ky e2 + ktheta sin e3), e = desired minus robot (robot frame).

    The command is rate-limited by a_max / alpha_max so it sees the same actuator as the SMC.
    """

    name = "kanayama"

    def __init__(self, gains: KanayamaGains | None = None, params: LawParams | None = None):
        self.g = gains or KanayamaGains()
        self.p = params or LawParams()
        self.cmd = CommandShaper(self.p, self.g.v_max, self.g.w_max, self.g.wheel_v_max)

    def reset(self, v0: float = 0.0, w0: float = 0.0) -> None:
        self.cmd.reset(v0, w0)

    def step(self, st: State, ref: RefSample, dt: float) -> ControlOutput:
        g = self.g
        xe, ye, the = tracking_errors(st, ref)
        c, s = math.cos(st.theta), math.sin(st.theta)
        dx, dy = ref.x - st.x, ref.y - st.y
        e1, e2, e3 = c * dx + s * dy, -s * dx + c * dy, wrap(ref.theta - st.theta)
        v = ref.v * math.cos(e3) + g.kx * e1
        w = ref.w + ref.v * (g.ky * e2 + g.ktheta * math.sin(e3))
        a_v, cav = clip((v - self.cmd.vc) / dt, g.a_max)
        a_w, caw = clip((w - self.cmd.wc) / dt, g.alpha_max)
        a_v, a_w, cramp = self.cmd.ramp(a_v, a_w)
        caw = caw or cramp
        vel_clipped, scaled = self.cmd.set(self.cmd.vc + dt * a_v, self.cmd.wc + dt * a_w)
        wr, wl = self.cmd.wheels()
        return ControlOutput(
            self.cmd.vc, self.cmd.wc, wr, wl, xe, ye, the, 0.0, 0.0, a_v, a_w,
            a_v / self.p.alpha, a_w / self.p.beta, cav or caw, vel_clipped, scaled, False,
        )
