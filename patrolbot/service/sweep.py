"""`patrolbot sweep`: the paper's robustness claim, checked over a grid or a Monte Carlo sample.

Each point is one lockstep `run_tracking(plan)` on `sim://SCENARIO` over the real protocol (an
in-process emulator over TCP, or a pty for serial scenarios), run in a worker process through a
`concurrent.futures` executor: a local process pool, or a Dask cluster (`dask://HOST:PORT`, the
optional extra `patrolbot[dask]`), whose `Client.get_executor()` is the same interface.

Parameters (NAME=SPEC; SPEC is `LO:HI:N` -- N evenly spaced values on a grid, uniform on [LO, HI]
in Monte Carlo -- or a comma list `A,B,C`):

  d_alpha, d_beta   offsets of alpha = 1/(R m) and beta = L/(R I) (the paper's |d_alpha| <= 0.033,
                    |d_beta| <= 0.12; beyond them only with allow_beyond=True, and flagged)
  mass_kg, inertia_kgm2   mass / inertia offsets (the same bounds apply through alpha, beta)
  payload_kg        a payload: the mass offset with the inertia scaled with the mass (case B)
  delay_ms          command latency of the emulator (scenario latency.delay_ms)
  odo_noise         the odometry's per-update error, as a multiple of AMRISim's (0: none; 1: its
                    +-0.0075 of the distance and +-0.000131 of the turn)
  scenario, trajectory, model    names (lists; model: the emulated robot, a subclass)
  ie_x, ie_y, ie_theta_deg   initial error
  gain.NAME         a gain of the law (e.g. gain.gamma0), the rest from its file

Results: one record per run (the parameters, Table II against the estimated pose, ci_w, the
worst figure as a fraction of the paper's bar), written as CSV and JSON with a summary (worst and
percentile figures against the bar) and, with the plots extra, a PNG heatmap of the worst figure
over each pair of swept numeric parameters. Deterministic by seed (Monte Carlo draws, the
emulator's noise streams).
"""

from __future__ import annotations

import csv
import itertools
import json
import math
import multiprocessing
import random
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from ..errors import ConfigError, MissingDependency, UnavailableError, UsageError

NUMERIC = {"d_alpha", "d_beta", "mass_kg", "inertia_kgm2", "payload_kg", "delay_ms", "odo_noise",
           "ie_x", "ie_y", "ie_theta_deg"}
CATEGORICAL = {"scenario", "trajectory", "model"}
ALPHA_BOUND, BETA_BOUND = 0.033, 0.12  # the paper's section IV (sim_server.scenario has the same)
BOX = {"d_alpha": "-0.033:0.033:10", "d_beta": "-0.12:0.12:10"}  # the paper's box, 100 runs
# The default: the box's corners and centre with what moves the figures on an emulator, where the
# firmware's velocity loops absorb the mass and inertia offsets: the scenario (the delay structure),
# an added latency, the odometry noise; each run on its own seed (the sweep's seed + its index),
# which on stage is also the phase of the simulator's main loop. 108 runs.
DEFAULT = {"d_alpha": "-0.033,0,0.033", "d_beta": "-0.12,0,0.12", "scenario": "nominal,stage,serial-9600",
           "delay_ms": "0,30", "odo_noise": "0,1"}
TABLE2 = ("max_xe_m", "rms_xe_m", "max_ye_m", "rms_ye_m", "max_theta_e_deg", "rms_theta_e_rad")


@dataclass(frozen=True)
class Param:
    name: str
    values: tuple[Any, ...] = ()  # a list, or the N grid values of LO:HI:N
    low: float | None = None  # LO:HI:N (Monte Carlo draws uniformly on [low, high])
    high: float | None = None


@dataclass
class SweepSpec:
    params: list[Param]
    mode: str = "grid"  # grid | monte-carlo
    samples: int = 100  # Monte Carlo
    seed: int = 0
    scenario: str = "stage"
    trajectory: str = "fig5"
    controller: str = "smc"
    predict: str | float | None = None
    model: str | None = None  # the emulated robot model (None: the scenario's, else the PatrolBot)
    allow_beyond: bool = False
    overrides: list[str] = field(default_factory=list)  # --set on every run
    map: str | None = None  # every run in this map (a name under configs/maps/ or a .map path)
    start: tuple[float, float, float] | None = None  # ... starting here (x m, y m, heading deg)


def parse_param(text: str) -> Param:
    """NAME=LO:HI:N or NAME=A,B,C (UsageError otherwise)."""
    name, eq, spec = text.partition("=")
    name, spec = name.strip(), spec.strip()
    if not eq or not name or not spec:
        raise UsageError(f"--param {text!r}: expected NAME=LO:HI:N or NAME=A,B,C")
    if name not in NUMERIC | CATEGORICAL and not name.startswith("gain."):
        known = ", ".join(sorted(NUMERIC | CATEGORICAL)) + ", gain.NAME"
        raise UsageError(f"--param {name!r}: unknown parameter (known: {known})")
    if name in CATEGORICAL:
        return Param(name, tuple(v.strip() for v in spec.split(",") if v.strip()))
    if ":" in spec:
        parts = spec.split(":")
        try:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
        except (ValueError, IndexError):
            raise UsageError(f"--param {text!r}: expected LO:HI:N with N a whole number") from None
        if len(parts) != 3 or n < 1 or not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
            raise UsageError(f"--param {text!r}: expected LO:HI:N with LO <= HI and N >= 1")
        vals = tuple(lo + (hi - lo) * i / (n - 1) for i in range(n)) if n > 1 else (lo,)
        return Param(name, vals, lo, hi)
    try:
        vals = tuple(float(v) for v in spec.split(","))
    except ValueError:
        raise UsageError(f"--param {text!r}: values must be numbers") from None
    if not all(math.isfinite(v) for v in vals):
        raise UsageError(f"--param {text!r}: values must be finite")
    return Param(name, vals)


def points(spec: SweepSpec) -> list[dict[str, Any]]:
    """The parameter sets to run, in order (grid: the product; Monte Carlo: seeded draws)."""
    if spec.mode == "grid":
        names = [p.name for p in spec.params]
        return [dict(zip(names, combo)) for combo in itertools.product(*(p.values for p in spec.params))]
    rng = random.Random(f"sweep-{spec.seed}")
    out = []
    for _ in range(spec.samples):
        pt: dict[str, Any] = {}
        for p in spec.params:
            if p.low is not None and p.high is not None:
                pt[p.name] = rng.uniform(p.low, p.high)
            else:
                pt[p.name] = rng.choice(p.values)
        out.append(pt)
    return out


def _uncertainty_overrides(pt: dict[str, Any]) -> list[str]:
    over = []
    keys = {"d_alpha": "uncertainty.delta_alpha.value", "d_beta": "uncertainty.delta_beta.value",
            "mass_kg": "uncertainty.delta_mass_kg.value",
            "inertia_kgm2": "uncertainty.delta_inertia_kgm2.value"}
    for name, key in keys.items():
        if name in pt:
            over.append(f"{key}={pt[name]!r}")
    if "payload_kg" in pt:
        over += [f"uncertainty.delta_mass_kg.value={pt['payload_kg']!r}",
                 "uncertainty.inertia_scales_with_mass=true"]
    return over


def _odometry_overrides(factor: float) -> list[str]:
    """The odometry noise at `factor` times AMRISim's (sim_server.scenario.OdometryNoise)."""
    from sim_server.scenario import OdometryNoise

    if factor < 0 or not math.isfinite(factor):
        raise UsageError(f"odo_noise {factor!r}: expected a factor >= 0")
    if factor == 0:
        return ["odometry_noise.mode=none"]
    base = OdometryNoise()
    return ["odometry_noise.mode=each_update", f"odometry_noise.x={base.x * factor!r}",
            f"odometry_noise.theta={base.theta * factor!r}"]


def beyond_bounds(spec: SweepSpec, pt: dict[str, Any]) -> bool:
    """True when the point's alpha/beta offsets (from d_alpha/d_beta, or through the mass, inertia
    and payload, on top of the scenario's own) leave the paper's |d_alpha| <= 0.033, |d_beta| <= 0.12."""
    from sim_server.scenario import load_scenario

    from ..params import DEFAULT_MODEL, load_robot_params

    over = list(spec.overrides) + _uncertainty_overrides(pt) + ["uncertainty.allow_out_of_bounds=true"]
    sc = load_scenario(pt.get("scenario", spec.scenario), over)
    model = pt.get("model", spec.model) or sc.robot_model or DEFAULT_MODEL  # alpha, beta are the model's
    lo_a, hi_a, lo_b, hi_b = sc.uncertainty.delta_range(load_robot_params(model).physical)
    return max(-lo_a, hi_a) > ALPHA_BOUND + 1e-9 or max(-lo_b, hi_b) > BETA_BOUND + 1e-9


def job_for(spec: SweepSpec, index: int, pt: dict[str, Any]) -> dict[str, Any]:
    """A picklable job for `run_one` (scenario overrides, gains, initial error)."""
    over = list(spec.overrides) + _uncertainty_overrides(pt)
    if "delay_ms" in pt:
        over.append(f"latency.delay_ms={pt['delay_ms']!r}")
    if "odo_noise" in pt:
        over += _odometry_overrides(float(pt["odo_noise"]))
    out_of_bounds = beyond_bounds(spec, pt)
    if out_of_bounds or spec.allow_beyond:
        over.append("uncertainty.allow_out_of_bounds=true")
    over.append(f"seed={spec.seed + index}")
    return {"index": index, "params": pt, "scenario": pt.get("scenario", spec.scenario),
            "trajectory": pt.get("trajectory", spec.trajectory), "model": pt.get("model", spec.model),
            "controller": spec.controller,
            "predict": spec.predict, "overrides": over, "map": spec.map,
            "start": None if spec.start is None else (spec.start[0], spec.start[1],
                                                       math.radians(spec.start[2])),
            "gains": {k[5:]: v for k, v in pt.items() if k.startswith("gain.")},
            "initial_error": (float(pt.get("ie_x", 0.0)), float(pt.get("ie_y", 0.0)),
                              math.radians(float(pt.get("ie_theta_deg", 0.0)))),
            "beyond_bounds": out_of_bounds}


def run_one(job: dict[str, Any]) -> dict[str, Any]:
    """One lockstep run over the real protocol (in a worker process, local or Dask)."""
    import dataclasses

    from controller.gains import LAW_GAINS, load_gains
    from controller.metrics import PAPER_BAR

    from ..app.plan import plan_run
    from ..app.runner import run_tracking

    t0 = time.monotonic()
    gains = None
    if job["gains"]:
        base = load_gains(job["controller"], LAW_GAINS[job["controller"]][1])
        try:
            gains = dataclasses.replace(base, **job["gains"])
        except TypeError as exc:
            raise ConfigError(f"sweep: unknown gain in {sorted(job['gains'])}: {exc}") from None
    rec: dict[str, Any] = {"index": job["index"], **job["params"], "scenario": job["scenario"],
                           "trajectory": job["trajectory"], "beyond_bounds": job["beyond_bounds"]}
    if job.get("model"):
        rec["model"] = job["model"]
    try:
        model = job.get("model")
        robot = "sim://" + job["scenario"] + (f"?model={model}" if model else "")
        plan = plan_run(robot, job["trajectory"], controller=job["controller"],
                        gains=gains, initial_error=job["initial_error"], predict=job["predict"],
                        sim_overrides=tuple(job["overrides"]), map=job.get("map"), start=job.get("start"))
        r = run_tracking(plan, viz=False)
    except Exception as exc:  # a bad point is a result, not the end of the sweep
        rec.update({"aborted": True, "reason": f"{type(exc).__name__}: {exc}", "worst_fraction": None})
        return rec
    m = r.metrics
    rec.update({k: m.get(k) for k in (*TABLE2, "convergence_s")})
    rec["ci_w"] = (r.extended or {}).get("ci_w")
    rec["aborted"], rec["reason"] = r.aborted, r.reason
    fr = {k: m[k] / bar for k, bar in PAPER_BAR.items() if m.get(k) is not None}
    worst = max(fr, key=fr.__getitem__) if fr and not r.aborted else None
    rec["worst_fraction"] = None if worst is None else fr[worst]
    rec["worst_figure"] = worst  # which Table II figure it is
    rec["predict_delay_ms"] = (r.predict or {}).get("delay_ms")
    rec["wall_s"] = round(time.monotonic() - t0, 3)
    return rec


# ---- executors ------------------------------------------------------------------------------------

def make_executor(target: str, workers: int) -> tuple[Executor, Callable[[], None], int]:
    """(executor, close, workers) for 'local' (`workers` processes) or 'dask://HOST:PORT' (the
    cluster's workers, as its scheduler counts them now)."""
    if target in ("local", ""):
        ex = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))
        return ex, lambda: ex.shutdown(wait=True, cancel_futures=True), workers
    if target.startswith("dask://"):
        try:
            from distributed import Client
        except ImportError:
            raise MissingDependency("--executor dask:// needs the dask extra: "
                                    "pip install 'patrolbot[dask]'") from None
        address = "tcp://" + target[len("dask://"):].strip("/")
        try:
            client = Client(address, timeout=10, set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise UnavailableError(f"--executor {target}: no Dask scheduler there ({exc})") from None
        ex = client.get_executor(pure=False)
        return ex, client.close, len(client.scheduler_info().get("workers", {}))
    raise UsageError(f"--executor {target!r}: expected local or dask://HOST:PORT")


def progress_line(done: int, total: int, t0: float, stream: TextIO | None) -> None:
    """One terminal progress bar line, redrawn in place (the CLI's shared one, cli/_progress, is a
    layer above this module)."""
    if stream is None:
        return
    width = 30
    filled = int(width * done / max(total, 1))
    elapsed = time.monotonic() - t0
    eta = elapsed / done * (total - done) if done else 0.0
    stream.write(f"\r[{'#' * filled}{'.' * (width - filled)}] {done}/{total} runs, "
                 f"{elapsed:.1f} s, ~{eta:.0f} s left ")
    if done >= total:
        stream.write("\n")
    stream.flush()


def run_sweep(spec: SweepSpec, executor: str = "local", workers: int | None = None,
              progress: TextIO | None = None) -> dict[str, Any]:
    """Run every point; returns {"runs": [...], "summary": {...}, "wall_s": ...}."""
    import os

    pts = points(spec)
    if not pts:
        raise UsageError("the sweep has no points")
    if not spec.allow_beyond:
        bad = [pt for pt in pts if beyond_bounds(spec, pt)]
        if bad:
            raise UsageError(f"{len(bad)} point(s) beyond the paper's bounds |d_alpha| <= {ALPHA_BOUND}, "
                             f"|d_beta| <= {BETA_BOUND} (allow them with --beyond-bounds)")
    jobs = [job_for(spec, i, pt) for i, pt in enumerate(pts)]
    n = workers or max(1, min(len(jobs), os.cpu_count() or 1))
    t0 = time.monotonic()
    ex, close, n = make_executor(executor, n)
    runs: list[dict[str, Any]] = []
    try:
        futures: list[Future[dict[str, Any]]] = [ex.submit(run_one, j) for j in jobs]
        progress_line(0, len(jobs), t0, progress)
        for fut in as_completed(futures):
            runs.append(fut.result())
            progress_line(len(runs), len(jobs), t0, progress)
    finally:
        close()
    runs.sort(key=lambda r: r["index"])
    wall = time.monotonic() - t0
    return {"spec": _spec_dict(spec), "executor": executor, "workers": n, "runs": runs,
            "summary": summarise(runs), "wall_s": round(wall, 2)}


def _spec_dict(spec: SweepSpec) -> dict[str, Any]:
    return {"mode": spec.mode, "samples": spec.samples, "seed": spec.seed, "scenario": spec.scenario,
            "trajectory": spec.trajectory, "controller": spec.controller, "predict": spec.predict,
            "model": spec.model, "allow_beyond": spec.allow_beyond, "overrides": spec.overrides,
            "params": [{"name": p.name, "values": list(p.values), "low": p.low, "high": p.high}
                       for p in spec.params]}


def _pct(vals: list[float], q: float) -> float | None:
    if not vals:
        return None
    s = sorted(vals)
    pos = (len(s) - 1) * q / 100.0
    lo = int(math.floor(pos))
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    from controller.metrics import PAPER_BAR

    ok = [r for r in runs if not r.get("aborted")]
    rows = {}
    for key in (*TABLE2, "ci_w", "convergence_s", "worst_fraction"):
        vals = [r[key] for r in ok if r.get(key) is not None]
        bar = PAPER_BAR.get(key)
        worst = max(vals) if vals else None
        rows[key] = {"worst": worst, "p50": _pct(vals, 50), "p95": _pct(vals, 95), "bar": bar,
                     "worst_fraction": None if bar is None or worst is None else worst / bar}
    wf = rows["worst_fraction"]["worst"]
    return {"runs": len(runs), "aborted": len(runs) - len(ok),
            "beyond_bounds": sum(1 for r in runs if r.get("beyond_bounds")), "figures": rows,
            "worst_fraction_of_bar": wf,
            "within_half_bar": wf is not None and wf <= 0.5 and len(ok) == len(runs)}


def summary_table(res: dict[str, Any]) -> str:
    from ..bench.common import md_table

    s = res["summary"]
    rows = []
    for key, f in s["figures"].items():
        def fmt(v: float | None) -> str:
            return "-" if v is None else f"{v:.4g}"
        rows.append([key, fmt(f["worst"]), fmt(f["p50"]), fmt(f["p95"]), fmt(f["bar"]),
                     "-" if f["worst_fraction"] is None else f"{100 * f['worst_fraction']:.0f} %"])
    head = md_table(["figure", "worst", "p50", "p95", "paper bar", "worst / bar"], rows)
    wf = s["worst_fraction_of_bar"]
    text = (head + f"\n\n{s['runs']} runs ({s['aborted']} aborted, {s['beyond_bounds']} beyond the paper's "
            f"bounds), worst figure {'-' if wf is None else f'{100 * wf:.0f} %'} of the bar, "
            f"{res['wall_s']:.1f} s wall on {res['workers']} worker(s) ({res['executor']})")
    same = does_not_vary(res["runs"])
    if same is not None:
        text += f"\n{same}"
    return text


def does_not_vary(runs: list[dict[str, Any]]) -> str | None:
    """A sentence when the worst figure is the same in every run (a heatmap of it would be one flat
    colour: the swept parameters do not move it, e.g. an initial error sets max_xe_m); else None."""
    vals = [r["worst_fraction"] for r in runs if r.get("worst_fraction") is not None]
    if len(vals) < 2 or max(vals) - min(vals) > 1e-9 + 1e-6 * abs(max(vals)):
        return None
    figures = sorted({str(r.get("worst_figure")) for r in runs if r.get("worst_fraction") is not None})
    return (f"the worst figure does not vary over the sweep: {100 * vals[0]:.3g} % of the bar in all "
            f"{len(vals)} runs ({', '.join(figures)}); the swept parameters do not move it")


# ---- files ------------------------------------------------------------------------------------------

def write_outputs(res: dict[str, Any], out_dir: Path) -> list[Path]:
    """results.csv, results.json, summary.md and (plots extra) heatmap_A_B.png files."""
    out_dir.mkdir(parents=True, exist_ok=True)
    runs = res["runs"]
    cols: list[str] = []
    for r in runs:
        for k in r:
            if k not in cols:
                cols.append(k)
    written = [out_dir / "results.csv", out_dir / "results.json", out_dir / "summary.md"]
    with open(written[0], "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in runs:
            w.writerow({k: r.get(k) for k in cols})
    written[1].write_text(json.dumps(res, indent=1, default=str))
    written[2].write_text(summary_table(res) + "\n")
    written += heatmaps(res, out_dir)
    return written


def swept_numeric(res: dict[str, Any]) -> list[str]:
    return [p["name"] for p in res["spec"]["params"]
            if (p["name"] in NUMERIC or p["name"].startswith("gain.")) and len(set(p["values"])) > 1
            or (p["name"] in NUMERIC and p["low"] is not None and p["low"] != p["high"])]


def heatmaps(res: dict[str, Any], out_dir: Path) -> list[Path]:
    """The worst figure (fraction of the bar) over each pair of swept numeric parameters."""
    names = swept_numeric(res)
    if len(names) < 2:
        return []
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        import numpy as np
    except ImportError:
        print("patrolbot sweep: no heatmaps (the plots extra is not installed: pip install "
              "'patrolbot[plots]')", file=sys.stderr)
        return []
    out = []
    runs = [r for r in res["runs"] if r.get("worst_fraction") is not None]
    for a, b in itertools.combinations(names, 2):
        xs = sorted({r[a] for r in runs})
        ys = sorted({r[b] for r in runs})
        fig, ax = plt.subplots(figsize=(5.5, 4.5))
        im: Any
        same = does_not_vary(runs)
        cmap = "Greys" if same else "viridis"
        scale = {"vmin": 0.0, "vmax": 2 * max(r["worst_fraction"] for r in runs)} if same else {}
        if len(xs) * len(ys) <= 4 * len(runs):  # a grid: cells hold the worst run of that pair
            grid = np.full((len(ys), len(xs)), np.nan)
            for r in runs:
                i, j = ys.index(r[b]), xs.index(r[a])
                grid[i, j] = np.nanmax([grid[i, j], r["worst_fraction"]])
            # one cell per value, centred on it and labelled with it (the values need not be evenly spaced)
            im = ax.imshow(grid, origin="lower", aspect="auto", cmap=cmap, **scale)
            for axis, vals in ((ax.xaxis, xs), (ax.yaxis, ys)):
                every = max(1, math.ceil(len(vals) / 6))  # at most six labels: they must not overlap
                axis.set_ticks(range(0, len(vals), every), [f"{v:.3g}" for v in vals[::every]])
        else:  # Monte Carlo: a scatter coloured by the worst figure
            im = ax.scatter([r[a] for r in runs], [r[b] for r in runs],
                            c=[r["worst_fraction"] for r in runs], cmap=cmap, **scale)
        if same:  # one flat colour would say nothing: say it in words
            ax.text(0.5, 0.5, "does not vary:\n" + same.split(": ", 1)[1].replace("; ", ";\n"),
                    transform=ax.transAxes, ha="center", va="center", wrap=True, fontsize=9,
                    bbox={"facecolor": "white", "alpha": 0.9, "edgecolor": "0.5"})
        else:
            fig.colorbar(im, ax=ax, label="worst Table II figure / paper bar")
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.set_title(f"{res['spec']['trajectory']} on {res['spec']['scenario']}: worst figure"
                     + (" (the same in every run)" if same else ""))
        path = out_dir / f"heatmap_{a.replace('.', '-')}_{b.replace('.', '-')}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        plt.close(fig)
        out.append(path)
    return out


def default_params(given: Iterable[str]) -> list[Param]:
    items = list(given)
    if not items:
        items = [f"{k}={v}" for k, v in DEFAULT.items()]
    params = [parse_param(t) for t in items]
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise UsageError(f"--param: a parameter is given twice ({', '.join(names)})")
    if "payload_kg" in names and "mass_kg" in names:
        raise UsageError("--param: payload_kg and mass_kg both set the mass offset; sweep one of them")
    return params
