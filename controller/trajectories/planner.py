"""Paths (arc-length sampled curves) and the rest-to-rest speed planner of controller-notes 1.2.

A path is turned into a time-parameterised reference: curvature- and lateral-acceleration
limited speed, forward/backward acceleration passes, a moving-average jerk limit, re-integration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .reference import TS_DEFAULT, TrajLimits

DS = 0.005  # m, arc-length step of every path
DT_FINE = 0.01  # s, grid the planner works on before sampling at Ts


@dataclass(frozen=True, eq=False)
class Path:
    """A planar curve sampled by arc length: s, x, y, theta (unwrapped), kappa."""

    s: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    kappa: np.ndarray

    @property
    def length(self) -> float:
        return float(self.s[-1])


def _natural_spline_coeffs(u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per-segment cubic coefficients (a, b, c, d) of the natural spline through (u, y)."""
    n = len(u) - 1
    h = np.diff(u)
    m = np.zeros(n + 1)  # second derivatives; natural ends: m[0] = m[n] = 0
    if n >= 2:
        a = np.zeros((n - 1, n - 1))
        rhs = np.zeros(n - 1)
        for i in range(1, n):
            r = i - 1
            a[r, r] = 2.0 * (h[i - 1] + h[i])
            if r > 0:
                a[r, r - 1] = h[i - 1]
            if r < n - 2:
                a[r, r + 1] = h[i]
            rhs[r] = 6.0 * ((y[i + 1] - y[i]) / h[i] - (y[i] - y[i - 1]) / h[i - 1])
        m[1:n] = np.linalg.solve(a, rhs)
    ca = y[:-1]
    cb = np.diff(y) / h - h * (2.0 * m[:-1] + m[1:]) / 6.0
    cc = m[:-1] / 2.0
    cd = np.diff(m) / (6.0 * h)
    return ca, cb, cc, cd


def _eval_spline(u: np.ndarray, coeffs: tuple[np.ndarray, ...], q: np.ndarray) -> tuple[np.ndarray, ...]:
    """Value, first and second derivative of the spline at parameters q."""
    ca, cb, cc, cd = coeffs
    k = np.clip(np.searchsorted(u, q, side="right") - 1, 0, len(u) - 2)
    t = q - u[k]
    val = ca[k] + t * (cb[k] + t * (cc[k] + t * cd[k]))
    d1 = cb[k] + t * (2.0 * cc[k] + 3.0 * t * cd[k])
    d2 = 2.0 * cc[k] + 6.0 * t * cd[k]
    return val, d1, d2


def spline_path(waypoints: np.ndarray, ds: float = DS) -> Path:
    """Natural cubic spline in x and y over the chord-length parameter, re-sampled by arc length.

    Waypoints must be distinct from their neighbours (the caller checks and names the bad one).
    """
    wp = np.asarray(waypoints, dtype=float)
    u = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(wp, axis=0).T))])
    cx = _natural_spline_coeffs(u, wp[:, 0])
    cy = _natural_spline_coeffs(u, wp[:, 1])
    # Dense parameter grid to measure arc length (arc >= chord, so ds/10 in u is finer than ds).
    uq = np.linspace(0.0, u[-1], max(int(u[-1] / (ds / 10.0)), 100) + 1)
    _, dx, _ = _eval_spline(u, cx, uq)
    _, dy, _ = _eval_spline(u, cy, uq)
    speed = np.hypot(dx, dy)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(uq))])
    n = max(int(round(arc[-1] / ds)), 2)
    s = np.linspace(0.0, arc[-1], n + 1)
    us = np.interp(s, arc, uq)
    x, dx, ddx = _eval_spline(u, cx, us)
    y, dy, ddy = _eval_spline(u, cy, us)
    sp = np.hypot(dx, dy)
    theta = np.unwrap(np.arctan2(dy, dx))
    kappa = (dx * ddy - dy * ddx) / sp**3
    return Path(s, x, y, theta, kappa)


def curvature_path(kappa: np.ndarray, ds: float = DS, start: tuple[float, float, float] = (0, 0, 0)) -> Path:
    """Integrate a curvature profile kappa(s) (sampled every ds) into a path from `start`."""
    s = np.arange(len(kappa)) * ds
    theta = start[2] + np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * ds)])
    c, sn = np.cos(theta), np.sin(theta)
    x = start[0] + np.concatenate([[0.0], np.cumsum(0.5 * (c[1:] + c[:-1]) * ds)])
    y = start[1] + np.concatenate([[0.0], np.cumsum(0.5 * (sn[1:] + sn[:-1]) * ds)])
    return Path(s, x, y, theta, np.asarray(kappa, dtype=float))


def _accel_passes(vlim: np.ndarray, ds: np.ndarray, a_max: float) -> np.ndarray:
    """Forward then backward pass: v_i <= sqrt(v_(i-1)^2 + 2 a ds), starting and ending at rest."""
    v = vlim.copy()
    v[0] = 0.0
    v[-1] = 0.0
    two_a_ds = 2.0 * a_max * ds
    for i in range(1, len(v)):
        cap = np.sqrt(v[i - 1] ** 2 + two_a_ds[i - 1])
        if v[i] > cap:
            v[i] = cap
    for i in range(len(v) - 2, -1, -1):
        cap = np.sqrt(v[i + 1] ** 2 + two_a_ds[i])
        if v[i] > cap:
            v[i] = cap
    return v


def _profile(path: Path, vlim: np.ndarray, lim: TrajLimits, window_s: float, dt: float) -> tuple:
    """One planner pass: speed over s -> smoothed v(t) -> s(t) on the fine grid."""
    v_s = _accel_passes(vlim, np.diff(path.s), lim.a_max)
    seg_dt = 2.0 * np.diff(path.s) / np.maximum(v_s[1:] + v_s[:-1], 1e-9)
    t_nodes = np.concatenate([[0.0], np.cumsum(seg_dt)])
    tg = np.arange(0.0, t_nodes[-1] + dt, dt)
    v_t = np.interp(tg, t_nodes, v_s)
    v_t[-1] = 0.0
    nw = max(int(round(window_s / dt)), 1)
    # Causal moving average with zero (rest) padding: starts at rest, lasts window_s longer.
    v_f = np.convolve(v_t, np.ones(nw) / nw, mode="full")
    s_f = np.concatenate([[0.0], np.cumsum(0.5 * (v_f[1:] + v_f[:-1]) * dt)])
    scale = path.length / s_f[-1]  # the box filter keeps the integral; fix the rounding left
    return v_f * scale, np.minimum(s_f * scale, path.length)


def plan_reference_arrays(path: Path, lim: TrajLimits, ts: float = TS_DEFAULT, dt: float = DT_FINE) -> dict:
    """Time-parameterise `path` rest-to-rest within `lim`; arrays sampled at ts (t, x, ..., dw)."""
    k_abs = np.maximum(np.abs(path.kappa), 1e-12)
    vlim = np.minimum.reduce([
        np.full_like(k_abs, lim.v_max), np.sqrt(lim.a_lat_max / k_abs), lim.w_max / k_abs,
    ])
    window = lim.a_max / lim.j_max
    shrink = np.ones_like(vlim)
    # Averaging a kinked profile overshoots a curvature limit slightly, and an accel->decel flip
    # doubles the jerk bound; iterate: shrink v_lim where the smoothed result breaks a limit.
    for _ in range(12):
        v_f, s_f = _profile(path, vlim * shrink, lim, window, dt)
        kap = np.interp(s_f, path.s, path.kappa)
        ratio = np.maximum(np.abs(kap) * v_f / lim.w_max, np.abs(kap) * v_f**2 / lim.a_lat_max)
        jerk = np.abs(np.diff(v_f, 2)) / dt**2
        over_curv = ratio.max() > 1.0 + 1e-3
        over_jerk = jerk.max() > lim.j_max * (1.0 + 1e-2)
        if not over_curv and not over_jerk:
            break
        if over_jerk:
            window *= 1.25
        if over_curv:
            bad_s = s_f[ratio > 1.0 + 1e-3]
            reach = lim.v_max * window + 2 * DS  # the smoothing spreads over this distance
            near = np.zeros(len(path.s), dtype=bool)
            for s_bad in np.unique(np.round(bad_s / DS) * DS):
                near |= np.abs(path.s - s_bad) <= reach
            shrink[near] *= 1.0 / min(float(ratio.max()), 1.05) ** 0.5
    return _sample_arrays(path, v_f, s_f, ts, dt)


def _sample_arrays(path: Path, v_f: np.ndarray, s_f: np.ndarray, ts: float, dt: float) -> dict:
    step = int(round(ts / dt))
    n_out = int(np.ceil((len(v_f) - 1) / step))
    pad = n_out * step + 1 - len(v_f)  # rest samples so the last Ts sample is the end
    v_f = np.concatenate([v_f, np.zeros(pad)])
    s_f = np.concatenate([s_f, np.full(pad, s_f[-1])])
    kap = np.interp(s_f, path.s, path.kappa)
    w_f = kap * v_f
    arrays = {
        "x": np.interp(s_f, path.s, path.x),
        "y": np.interp(s_f, path.s, path.y),
        "theta": np.interp(s_f, path.s, path.theta),
        "v": v_f,
        "w": w_f,
        "dv": np.gradient(v_f, dt),
        "dw": np.gradient(w_f, dt),
    }
    out = {k: a[::step].copy() for k, a in arrays.items()}
    out["t"] = np.arange(n_out + 1) * ts
    return out


def phase_reference_arrays(
    curve, total_phase: float, rate: float, ramp_time: float, ts: float = TS_DEFAULT, dt: float = DT_FINE
) -> dict:
    """Arrays for a curve given analytically in a phase phi, run at `rate` rad/s.

    `curve(phi) -> (x, y, x', y', x'', y'')`. With ramp_time > 0 the phase rate rises and falls
    smoothly (smoothstep) over ramp_time at both ends, so the reference is rest-to-rest.
    """
    step = int(round(ts / dt))
    # Stretch the run (by < Ts) so it ends on a Ts sample: the rate drops by well under 1 %.
    duration = float(np.ceil((total_phase / rate + ramp_time) / ts - 1e-9) * ts)
    n = int(round(duration / dt))
    tg = np.arange(n + 1) * dt
    h = np.ones_like(tg)
    if ramp_time > 0:
        up = np.clip(tg / ramp_time, 0.0, 1.0)
        down = np.clip((duration - tg) / ramp_time, 0.0, 1.0)
        h = np.minimum(up * up * (3 - 2 * up), down * down * (3 - 2 * down))
    rate_t = rate * h
    phi = np.concatenate([[0.0], np.cumsum(0.5 * (rate_t[1:] + rate_t[:-1]) * dt)])
    phi *= total_phase / phi[-1]
    rate_t *= total_phase / np.sum(0.5 * (rate_t[1:] + rate_t[:-1]) * dt)
    x, y, dx, dy, ddx, ddy = curve(phi)
    sp = np.hypot(dx, dy)
    v = sp * rate_t
    kap = (dx * ddy - dy * ddx) / sp**3
    w = kap * v
    arrays = {
        "x": x, "y": y, "theta": np.unwrap(np.arctan2(dy, dx)), "v": v, "w": w,
        "dv": np.gradient(v, dt), "dw": np.gradient(w, dt),
    }
    out = {k: a[::step].copy() for k, a in arrays.items()}
    out["t"] = tg[::step].copy()
    return out
