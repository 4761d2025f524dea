"""The plant's common driving loop compiled (numba), used when the `fast` extra is installed.

Why: a robot's 100 ms between two SIPs is 50 integration steps of 2 ms, each some sixty float
operations in the interpreter, about 0.2 ms of CPU a SIP; in an emulator of a large fleet that is
a quarter of its CPU. The same loop compiled is a few microseconds.

The numbers are the interpreted loop's, bit for bit: `steps()` below is `Plant._run_driving`'s
loop, run as it is without numba and compiled with it (no fast-math, so no fused or reordered
arithmetic; `math.cos`/`math.sin` are the C library's in both). It stops before a step that an
update (a fresh odometry error, a stepped velocity) falls on, which the plant handles before it
calls again. tests/test_plant.py compares it with the general loop, tests/test_plant_fast.py the
compiled with the interpreted on random states, and the pinned plant and lockstep tests run on it
wherever numba is installed. Without numba, or with PATROLBOT_NUMBA=0,
the interpreted loop runs (`kernel()` is None); the switch is the world's (patrolbot.world.fast).
A plant uses the loop once something has loaded it (`kernel()`: the emulator server does, for a
fleet, a map or lockstep), never loading numba itself in the middle of a drive.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

_kernel: Callable[..., tuple[Any, ...]] | None = None
_loaded = False


def steps(n: int, resume: bool, t: float, nxt: float, h: float,
          x: float, y: float, th: float, ox: float, oy: float, oth: float, os_: float,
          encl: float, encr: float, v: float, w: float, sp_v: float, sp_w: float,
          il: float, ir: float, satl: float, satr: float,
          tql: float, tqr: float, vt: float, wt: float,
          tv: float, tw: float, stepped: bool, acc_v: float, dec_v: float, acc_w: float, dec_w: float,
          rl: float, rr: float, lt: float, r_nom: float, l_nom: float, kp: float, ki: float, lim: float,
          stall_e: float, visc: float, coul: float, coul_slope: float,
          noisy: bool, ex_o: float, eth_o: float, inv_m: float, inv_i: float) -> tuple[Any, ...]:
    """Up to n steps of `Plant._run_driving`'s loop; it stops before a step at which t >= nxt
    (an update is due: the caller runs it, then calls again with resume=True, which takes that step
    without looking again). -> (steps done, the state after them)."""
    two_l_nom = 2.0 * l_nom
    two_lt = 2.0 * lt
    done = 0
    for k in range(n):
        wl = (v - lt * w) / rl
        wr = (v + lt * w) / rr
        if t >= nxt and not (resume and k == 0):
            break
        if not stepped:
            if sp_v < tv:
                sp_v += (acc_v if sp_v >= 0.0 else dec_v) * h
                if sp_v > tv:
                    sp_v = tv
            elif sp_v > tv:
                sp_v -= (dec_v if sp_v > 0.0 else acc_v) * h
                if sp_v < tv:
                    sp_v = tv
            if sp_w < tw:
                sp_w += (acc_w if sp_w >= 0.0 else dec_w) * h
                if sp_w > tw:
                    sp_w = tw
            elif sp_w > tw:
                sp_w -= (dec_w if sp_w > 0.0 else acc_w) * h
                if sp_w < tw:
                    sp_w = tw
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

        fl = tql
        fr = tqr
        if visc != 0.0:
            fl -= visc * wl
            fr -= visc * wr
        if coul != 0.0:
            fl -= coul * max(-1.0, min(1.0, wl * coul_slope))
            fr -= coul * max(-1.0, min(1.0, wr * coul_slope))
        fl /= rl
        fr /= rr

        dl = wl * rl
        dr = wr * rr
        el_m = wl * r_nom * h
        er_m = wr * r_nom * h
        encl += el_m
        encr += er_m
        ds = 0.5 * (el_m + er_m)
        dth = (er_m - el_m) / two_l_nom
        if noisy:
            ds *= 1.0 + ex_o
            dth *= 1.0 + eth_o
        mid = oth + 0.5 * dth
        ox += ds * math.cos(mid)
        oy += ds * math.sin(mid)
        oth += dth
        os_ += ds
        vt = 0.5 * (dl + dr)
        wt = (dr - dl) / two_lt
        mid = th + 0.5 * wt * h
        x += vt * math.cos(mid) * h
        y += vt * math.sin(mid) * h
        th += wt * h

        v += (fl + fr) * inv_m * h
        w += lt * (fr - fl) * inv_i * h
        t += h
        done += 1
    return (done, t, x, y, th, ox, oy, oth, os_, encl, encr, v, w, sp_v, sp_w, il, ir, satl, satr,
            tql, tqr, vt, wt)


def kernel() -> Callable[..., tuple[Any, ...]] | None:
    """`steps` compiled, or None (no numba, or PATROLBOT_NUMBA=0: see patrolbot.world.fast.why_not).
    Loaded on the first call; compiled code is cached as the world's is."""
    global _kernel, _loaded
    if _loaded:
        return _kernel
    _loaded = True
    from patrolbot.world import fast

    if not fast.available():
        return None
    from numba import njit

    compiled: Any = njit(cache=True, nogil=True)(steps)
    # compiled (or read from numba's cache) now, for the one signature the plant calls it with,
    # rather than in a robot's first drive
    compiled(0, False, *([0.0] * 24), 0.0, 0.0, False, *([0.0] * 16), False, 0.0, 0.0, 0.0, 0.0)
    _kernel = compiled
    return _kernel


def loaded() -> Callable[..., tuple[Any, ...]] | None:
    """The compiled loop if `kernel()` has loaded it, else None (and nothing is loaded): a plant
    never pays numba's start-up in a drive; the emulator server loads it where it pays."""
    return _kernel


def available() -> bool:
    """Whether plants can drive compiled (loads the loop)."""
    return kernel() is not None


__all__ = ["available", "kernel", "loaded", "steps"]
