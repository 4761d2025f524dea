"""Sliding-mode laws: the corrected one (controller-notes 2.3) and the paper's variants."""

from __future__ import annotations

import math

from ..gains import SmcGains, SmcPaperGains
from ..trajectories.reference import RefSample
from .base import CommandShaper, ControlOutput, LawParams, State, clip, error_rates, sat, sgn, tracking_errors


class SmcCorrected:
    """The corrected discrete-time SMC: linear lateral surface, drift cancelled, one saturation.

    s1 = xe' + g1 xe, s2 = the' + g2 the + g0 sgn(vd) ye; s' = -Q s - P sat(s/phi) is realised as
    commanded accelerations, integrated into (vc, wc) (notes E9).
    """

    name = "smc"

    def __init__(self, gains: SmcGains | None = None, params: LawParams | None = None):
        self.g = gains or SmcGains()
        self.p = params or LawParams()
        self.cmd = CommandShaper(self.p, self.g.v_max, self.g.w_max, self.g.wheel_v_max)

    def reset(self, v0: float = 0.0, w0: float = 0.0) -> None:
        """Start the integrator states at the measured velocities."""
        self.cmd.reset(v0, w0)

    def _lateral(self, ye: float, dye: float, the: float, vd: float) -> tuple[float, float]:
        """The ye term of s2 and its time derivative (linear: sgn(vd) ye)."""
        sd = 1.0 if abs(vd) < 1e-3 else sgn(vd)
        return sd * ye, sd * dye

    def step(self, st: State, ref: RefSample, dt: float) -> ControlOutput:
        g = self.g
        xe, ye, the = tracking_errors(st, ref)
        dxe, dye, dthe = error_rates(st, ref, xe, ye, the)
        lat, dlat = self._lateral(ye, dye, the, ref.v)
        s1 = dxe + g.gamma1 * xe
        s2 = dthe + g.gamma2 * the + g.gamma0 * lat
        f1 = -st.v * dthe * math.sin(the) + ref.dw * ye + ref.w * dye - ref.dv + g.gamma1 * dxe
        f2 = -ref.dw + g.gamma2 * dthe + g.gamma0 * dlat
        p1, p2 = g.p1, g.p2
        if g.robust:  # notes E6: dominate an uncertainty of either sign
            p1 += g.delta1 * abs(f1) / (1.0 - g.delta1)
            p2 += g.delta2 * abs(f2) / (1.0 - g.delta2)
        c = math.cos(the)
        cos_clamped = c < g.c_min
        a_v = (-f1 - g.q1 * s1 - p1 * sat(s1 / g.phi1)) / max(c, g.c_min)
        a_w = -f2 - g.q2 * s2 - p2 * sat(s2 / g.phi2)
        a_v, cav = clip(a_v, g.a_max)
        a_w, caw = clip(a_w, g.alpha_max)
        a_v, a_w, cramp = self.cmd.ramp(a_v, a_w)
        vel_clipped, scaled = self.cmd.set(self.cmd.vc + dt * a_v, self.cmd.wc + dt * a_w)
        wr, wl = self.cmd.wheels()
        return ControlOutput(
            self.cmd.vc, self.cmd.wc, wr, wl, xe, ye, the, s1, s2, a_v, a_w,
            a_v / self.p.alpha, a_w / self.p.beta, cav or caw or cramp, vel_clipped, scaled, cos_clamped,
        )


class SmcPaperSurface(SmcCorrected):
    """The corrected law with the paper's lateral term g0 sgn(the)|ye| (notes E7: ye freezes)."""

    name = "smc-paper-surface"

    def _lateral(self, ye: float, dye: float, the: float, vd: float) -> tuple[float, float]:
        # d/dt[sgn(the)|ye|] = sgn(the) sgn(ye) ye' almost everywhere (notes E2)
        return sgn(the) * abs(ye), sgn(the) * sgn(ye) * dye


class SmcPaperLiteral:
    """(21), (25), (27)-(29) as printed: the sign error of (27), the double saturation of (25).

    Only two additions make it runnable at all: u is integrated into (vc, wc) (E9) and cos(the)
    is clamped at c_min (E10) so a diverging run stays finite.
    """

    name = "smc-paper"

    def __init__(self, gains: SmcPaperGains | None = None, params: LawParams | None = None):
        self.g = gains or SmcPaperGains()
        self.p = params or LawParams()
        self.cmd = CommandShaper(self.p, self.g.v_max, self.g.w_max, self.g.wheel_v_max)

    def reset(self, v0: float = 0.0, w0: float = 0.0) -> None:
        self.cmd.reset(v0, w0)

    def step(self, st: State, ref: RefSample, dt: float) -> ControlOutput:
        g, alpha, beta = self.g, self.p.alpha, self.p.beta
        xe, ye, the = tracking_errors(st, ref)
        dxe, dye, dthe = error_rates(st, ref, xe, ye, the)
        xdot, ydot = st.v * math.cos(st.theta), st.v * math.sin(st.theta)
        s1 = dxe + g.gamma1 * xe
        s2 = dthe + g.gamma2 * the + g.gamma0 * sgn(the) * abs(ye)  # (21)
        d1 = (-xdot * dthe * math.sin(ref.theta) + ydot * dthe * math.cos(ref.theta)
              - ref.dw * ye - ref.w * dye - g.gamma1 * dxe)  # (28), no v_d' term
        d2 = ref.dw - g.gamma2 * dthe - g.gamma0 * sgn(the) * dye * sgn(ye)
        c = math.cos(the)
        cos_clamped = c < g.c_min
        cc = max(c, g.c_min)
        ueq1, ueq2 = -d1 / (alpha * cc), -d2 / beta  # (27)
        sat1, sat2 = sat(s1 / g.phi), sat(s2 / g.phi)
        k1 = (g.q1 * s1 + g.p1 * sat1 - d1 * g.d_alpha_max / alpha) / ((alpha + g.d_alpha_max) * cc)
        k2 = (g.q2 * s2 + g.p2 * sat2 - d2 * g.d_beta_max / beta) / (beta + g.d_beta_max)  # (29)
        u1, u2 = ueq1 - k1 * sat1, ueq2 - k2 * sat2  # (25)
        a_v, cav = clip(alpha * u1, g.a_max)
        a_w, caw = clip(beta * u2, g.alpha_max)
        vel_clipped, scaled = self.cmd.set(self.cmd.vc + dt * a_v, self.cmd.wc + dt * a_w)
        wr, wl = self.cmd.wheels()
        return ControlOutput(
            self.cmd.vc, self.cmd.wc, wr, wl, xe, ye, the, s1, s2, a_v, a_w,
            a_v / alpha, a_w / beta, cav or caw, vel_clipped, scaled, cos_clamped,
        )
