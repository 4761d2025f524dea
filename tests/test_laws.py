"""Control laws on test plants: error dynamics, reaching law, tracking, and the paper's failures."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest
from plant_ideal import IdealPlant, LagPlant, run

from controller.gains import KanayamaGains, SmcGains, load_gains
from controller.laws import LAW_NAMES, LawParams, State, error_rates, make_law, tracking_errors
from controller.metrics import PAPER_BAR, table2
from controller.trajectory import RefSample, load_trajectory, trajectory_from_mapping
from patrolbot.errors import ConfigError

FIG9 = (0.3, 0.3, 0.0)  # the paper's Fig. 9 initial error (xe, ye, theta_e)
PLANTS = {"ideal": IdealPlant, "lag": LagPlant}


@pytest.fixture(scope="module")
def fig5():
    return load_trajectory("fig5")


def metrics_of(rec) -> dict:
    return table2(rec["t"], rec["xe"], rec["ye"], rec["the"])


def _smooth(rng, t, scale, base=0.0):
    """A random smooth signal: a few sines with random frequency and phase."""
    out = np.full_like(t, base)
    for _ in range(4):
        out += scale * rng.uniform(0.2, 1.0) * np.sin(rng.uniform(0.2, 1.5) * t + rng.uniform(0, 2 * np.pi))
    return out


def _unicycle(rng, t, v0):
    v = _smooth(rng, t, 0.1, v0)
    w = _smooth(rng, t, 0.4)
    dt = t[1] - t[0]

    def integral(f):
        return np.concatenate([[0], np.cumsum(0.5 * (f[1:] + f[:-1]) * dt)])

    th = rng.uniform(-3, 3) + integral(w)
    x = rng.uniform(-1, 1) + integral(v * np.cos(th))
    y = rng.uniform(-1, 1) + integral(v * np.sin(th))
    return x, y, th, v, w


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_error_dynamics_18_match_finite_differences_of_17(seed):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 20.0, 1e-3)
    xr, yr, thr, vr, wr = _unicycle(rng, t, 0.3)
    xd, yd, thd, vd, wd = _unicycle(rng, t, 0.4)
    errs = np.array([
        tracking_errors(State(xr[k], yr[k], thr[k]), RefSample(t[k], xd[k], yd[k], thd[k], 0, 0, 0, 0))
        for k in range(len(t))
    ])
    assert np.max(np.hypot(errs[:, 0], errs[:, 1])) > 0.3  # the check is not vacuous
    fd = np.gradient(errs, t, axis=0)
    fd[:, 2] = np.gradient(np.unwrap(errs[:, 2]), t)
    for k in range(10, len(t) - 10, 97):
        st = State(xr[k], yr[k], thr[k], vr[k], wr[k])
        ref = RefSample(t[k], xd[k], yd[k], thd[k], vd[k], wd[k], 0, 0)
        rates = error_rates(st, ref, *errs[k])
        assert rates == pytest.approx(tuple(fd[k]), abs=2e-4)


def _sdot_residual(ts: float, fig5_ts_ref) -> float:
    """Largest |ds/dt - (-Q s - P sat(s/phi))| over unclipped ticks, ideal plant from Fig. 9's error."""
    law = make_law("smc", ts=ts)
    rec = run(law, fig5_ts_ref, IdealPlant(), settle=0.0, initial_error=FIG9)
    g = law.g
    worst, seen = 0.0, 0
    for s_key, q, p, phi, a_key, lim in (("s1", g.q1, g.p1, g.phi1, "a_v", g.a_max),
                                         ("s2", g.q2, g.p2, g.phi2, "a_w", g.alpha_max)):
        s = rec[s_key]
        ds = np.diff(s) / ts
        rhs = -q * s[:-1] - p * np.clip(s[:-1] / phi, -1, 1)
        ok = np.abs(rec[a_key][:-1]) < lim * 0.999
        worst = max(worst, float(np.max(np.abs(ds - rhs)[ok])))
        seen += int(np.sum(np.abs(rhs[ok]) > 0.05))
    assert seen > 10  # the reaching phase was exercised
    return worst


def test_reaching_law_holds_to_first_order_in_ts_on_the_ideal_plant():
    data = {"kind": "spline", "waypoints": [[0, 0], [1.5, 0], [3.0, 0.5], [4.0, 1.5], [4.2, 3.0]]}
    r10 = _sdot_residual(0.1, trajectory_from_mapping({**data, "ts": 0.1}, "t"))
    r05 = _sdot_residual(0.05, trajectory_from_mapping({**data, "ts": 0.05}, "t"))
    r02 = _sdot_residual(0.02, trajectory_from_mapping({**data, "ts": 0.02}, "t"))
    assert r10 < 0.5  # |s| starts near 0.5 and reaching rates are ~1 per s
    assert 0.3 < r05 / r10 < 0.7 and 0.25 < r02 / r05 < 0.7  # O(Ts): shrinks with Ts


@pytest.mark.parametrize("plant", ["ideal", "lag"])
def test_corrected_smc_on_fig5_beats_half_the_paper_bar(fig5, plant):
    m = metrics_of(run(make_law("smc"), fig5, PLANTS[plant]()))
    for key, bar in PAPER_BAR.items():
        assert m[key] <= 0.5 * bar, (key, m[key], bar)
    assert m["convergence_s"] == 0.0


@pytest.mark.parametrize(("plant", "limit"), [("ideal", 5.0), ("lag", 10.0)])
def test_corrected_smc_recovers_from_the_fig9_initial_error(fig5, plant, limit):
    rec = run(make_law("smc"), fig5, PLANTS[plant](), initial_error=FIG9)
    m = metrics_of(rec)
    assert m["convergence_s"] is not None and 0.5 < m["convergence_s"] <= limit
    assert np.max(np.abs(rec["the"])) < math.radians(45)


@pytest.mark.parametrize("plant", ["ideal", "lag"])
def test_paper_literal_law_diverges(fig5, plant):
    for ie in ((0.0, 0.0, 0.0), FIG9):
        rec = run(make_law("smc-paper"), fig5, PLANTS[plant](), initial_error=ie)
        assert all(np.all(np.isfinite(rec[k])) for k in ("x", "y", "v_cmd", "w_cmd"))
        assert np.max(np.hypot(rec["xe"], rec["ye"])) > 1.0


def test_paper_surface_leaves_ye_unconverged(fig5):
    rec = run(make_law("smc-paper-surface"), fig5, IdealPlant(), initial_error=FIG9)
    k20 = int(round(20.0 / fig5.ts))
    assert np.min(np.abs(rec["ye"][k20:])) > 0.2
    assert np.max(np.abs(rec["the"][k20:])) < math.radians(5)  # theta_e converged, ye froze (E7)
    lag = run(make_law("smc-paper-surface"), fig5, LagPlant(), initial_error=FIG9)
    assert np.min(np.abs(lag["ye"][k20:])) > 0.1
    # the same law from zero error tracks: the surface is only blind to an existing ye
    nominal = metrics_of(run(make_law("smc-paper-surface"), fig5, IdealPlant()))
    assert nominal["max_ye_m"] < 0.01


@pytest.mark.parametrize("plant", ["ideal", "lag"])
def test_kanayama_tracks(fig5, plant):
    m = metrics_of(run(make_law("kanayama"), fig5, PLANTS[plant]()))
    for key, bar in PAPER_BAR.items():
        assert m[key] <= bar, (key, m[key], bar)
    m9 = metrics_of(run(make_law("kanayama"), fig5, PLANTS[plant](), initial_error=FIG9))
    assert m9["convergence_s"] is not None and m9["convergence_s"] <= 10.0


@pytest.mark.parametrize("name", ["circle", "figure8", "rounded-square", "fig5-fast"])
@pytest.mark.parametrize("law", ["smc", "kanayama"])
def test_other_trajectories_tracked_without_divergence(name, law):
    ref = load_trajectory(name)
    m = metrics_of(run(make_law(law), ref, LagPlant()))
    if law == "smc":  # notes 5.4 acceptance: 50 % of the bar; the rounded square may reach 5 deg
        for key, bar in PAPER_BAR.items():
            cap = 5.0 if (key == "max_theta_e_deg" and name == "rounded-square") else 0.5 * bar
            assert m[key] <= cap, (key, m[key])
    else:  # the baseline (kx = 1) lags more on the faster paths; it must still stay close
        assert m["max_xe_m"] < 0.05 and m["max_ye_m"] < 0.05 and m["max_theta_e_deg"] < 5.0, m
    m9 = metrics_of(run(make_law(law), ref, LagPlant(), initial_error=FIG9))
    assert m9["convergence_s"] is not None and m9["convergence_s"] <= 10.0


def test_robust_variant_still_tracks(fig5):
    gains = SmcGains(robust=True)
    m = metrics_of(run(make_law("smc", gains=gains), fig5, LagPlant(), initial_error=FIG9))
    assert m["convergence_s"] is not None and m["convergence_s"] <= 10.0


def test_output_wheel_speeds_limits_and_flags():
    law = make_law("smc")
    law.reset(0.3, 0.1)
    ref = RefSample(0.0, 0.0, 0.0, 0.0, 0.3, 0.1, 0.0, 0.0)
    out = law.step(State(0.0, 0.0, 0.0, 0.3, 0.1), ref, 0.1)
    p = LawParams()
    assert out.wheel_r == pytest.approx((out.v_cmd + p.half_track * out.w_cmd) / p.wheel_radius)
    assert out.wheel_l == pytest.approx((out.v_cmd - p.half_track * out.w_cmd) / p.wheel_radius)
    assert out.u1 == pytest.approx(out.a_v * p.wheel_radius * p.mass)
    assert not out.saturated and abs(out.a_v) < 1e-9 and abs(out.a_w) < 1e-9  # on the reference
    # far off and facing backwards: accelerations clip, cos(theta_e) is clamped, output stays finite
    out = law.step(State(0.0, 1.0, 2.0, 0.0, 0.0), ref, 0.1)
    assert out.cos_clamped and out.accel_clipped
    assert abs(out.a_v) <= law.g.a_max and abs(out.a_w) <= law.g.alpha_max
    # the wheel limit scales (vc, wc) together
    tight = make_law("smc", params=LawParams(wheel_v_max=0.3))
    tight.reset(0.3, 1.0)
    out = tight.step(State(0, 0, 0, 0.3, 1.0), RefSample(0, 0, 0, 0, 0.3, 1.0, 0, 0), 0.1)
    assert out.wheel_scaled and abs(out.v_cmd) + 0.24 * abs(out.w_cmd) <= 0.3 + 1e-12


def test_laws_are_deterministic_and_independent(fig5):
    a, b = make_law("smc"), make_law("smc")
    a.reset(0.0, 0.0)
    b.reset(0.0, 0.0)
    st = State(0.05, -0.02, 0.1, 0.0, 0.0)
    outs_a = [a.step(st, fig5.sample(0.1 * k), 0.1) for k in range(5)]
    b.step(State(3, 3, 3), fig5.sample(0.0), 0.1)  # disturb b, then reset it
    b.reset(0.0, 0.0)
    outs_b = [b.step(st, fig5.sample(0.1 * k), 0.1) for k in range(5)]
    assert outs_a == outs_b


def test_make_law_names_params_and_errors():
    from patrolbot.params import load_robot_params

    assert set(LAW_NAMES) == {"smc", "smc-paper", "smc-paper-surface", "kanayama"}
    law = make_law("kanayama", params=load_robot_params("patrolbot"))
    assert law.p.v_max == pytest.approx(1.5) and law.p.half_track == pytest.approx(0.24)
    with pytest.raises(ConfigError, match="unknown controller 'pid'"):
        make_law("pid")
    with pytest.raises(ConfigError, match="KanayamaGains"):
        make_law("kanayama", gains=SmcGains())
    with pytest.raises(ConfigError, match="phi1"):
        make_law("smc", gains=SmcGains(phi1=0.01))
    assert isinstance(load_gains("kanayama"), KanayamaGains)


@pytest.mark.parametrize(
    ("law", "text", "needle"),
    [
        ("smc", "q1: -1.5\n", "q1"),
        ("smc", "phi1: 0.05\n", "phi1"),
        ("smc", "phi2: 0.01\n", "phi2"),
        ("smc", "gamma0: fast\n", "gamma0"),
        ("smc", "gains: {q1: 1}\n", "unknown key 'gains'"),
        ("smc-paper", "phi: 0.04\n", "phi"),
        ("kanayama", "ky: 0\n", "ky"),
        ("kanayama", "kx: 12\n", "kx"),
        ("smc", "robust: maybe\n", "robust"),
        ("smc", "q1: [1\n", "YAML syntax error"),
    ],
)
def test_bad_gains_files_are_config_errors_naming_file_and_key(tmp_path, law, text, needle):
    p = tmp_path / "g.yaml"
    p.write_text(textwrap.dedent(text))
    with pytest.raises(ConfigError) as exc:
        make_law(law, gains=str(p))
    msg = str(exc.value)
    assert needle in msg and str(p) in msg and "\n" not in msg
