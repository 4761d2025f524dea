"""`patrolbot sweep`: robustness sweeps (grid or Monte Carlo) of lockstep runs, local or on Dask."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ..errors import UsageError

EPILOG = """parameters (--param NAME=SPEC, repeatable; SPEC = LO:HI:N or A,B,C):
  d_alpha, d_beta         offsets of alpha and beta (paper: |d_alpha| <= 0.033, |d_beta| <= 0.12)
  mass_kg, inertia_kgm2   mass and inertia offsets
  payload_kg              a payload (mass offset, inertia scaled with the mass: the paper's case B)
  delay_ms                command latency (scenario latency.delay_ms)
  odo_noise               odometry error per update, times AMRISim's (0 none, 1 AMRISim's)
  scenario, trajectory    names, e.g. scenario=nominal,stage,serial-9600
  ie_x, ie_y, ie_theta_deg   initial error (m, m, degrees)
  gain.NAME               a gain of the controller, e.g. gain.gamma0=3:6:4

examples:
  patrolbot sweep           # the box's corners and centre x scenario x latency x odometry noise: 108 runs
  patrolbot sweep --param d_alpha=-0.033:0.033:10 --param d_beta=-0.12:0.12:10   # the paper's box, stage
  patrolbot sweep --monte-carlo 200 --seed 7 --param d_alpha=-0.033:0.033:2 --param delay_ms=0:60:2
  patrolbot sweep --param scenario=nominal,stage,serial-9600 --param mass_kg=0,3,6
  patrolbot sweep --beyond-bounds --param d_alpha=-0.06:0.06:7 --param d_beta=-0.2:0.2:5
  patrolbot sweep --executor dask://127.0.0.1:8786

Writes results.csv, results.json, summary.md and heatmap_A_B.png (plots extra) into --out.
exit codes: 0 done (also when figures exceed the bar: see the summary), 1 a run failed to start,
2 usage, 69 Dask scheduler or extra unavailable, 74 output not writable, 78 bad configuration.
"""


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sweep", help="robustness sweep: many lockstep runs over a grid or a Monte Carlo sample",
        description="Run the tracking controller over a grid or a Monte Carlo sample of mass/inertia "
                    "offsets, payload, delay, scenario, trajectory, gains and initial error, each run a "
                    "lockstep run over the real protocol, in parallel processes (or on a Dask cluster); "
                    "print the worst and percentile figures against the paper's bar.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--param", action="append", default=[], metavar="NAME=SPEC",
                   help="a swept parameter (default: the paper's uncertainty box, 10 x 10)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--grid", action="store_true", help="every combination of the values (default)")
    mode.add_argument("--monte-carlo", type=int, metavar="N", help="N random points (uniform on LO..HI)")
    p.add_argument("--seed", type=int, default=0, help="random seed (draws and emulator noise; default 0)")
    p.add_argument("--scenario", default="stage", metavar="NAME|FILE",
                   help="emulator scenario (default stage)")
    p.add_argument("--trajectory", default="fig5", metavar="NAME|FILE", help="trajectory (default fig5)")
    p.add_argument("--model", default=None, metavar="SUBCLASS",
                   help="the emulated robot model, e.g. p3dx-sh (default: the scenario's, else the "
                        "PatrolBot); `--param model=A,B` sweeps over models")
    p.add_argument("--controller", default="smc",
                   choices=("smc", "smc-paper", "smc-paper-surface", "kanayama"))
    p.add_argument("--predict", default=None, metavar="off|auto|MS", help="as for patrolbot run")
    p.add_argument("--set", dest="sim_set", action="append", default=[], metavar="KEY=VALUE",
                   help="a scenario override for every run (repeatable)")
    from ._common import MAP_HELP, START_HELP

    p.add_argument("--map", metavar="NAME|FILE", default=None, help=MAP_HELP + " (every run)")
    p.add_argument("--start", metavar="X_M,Y_M,DEG", default=None, help=START_HELP)
    p.add_argument("--beyond-bounds", action="store_true",
                   help="allow offsets beyond the paper's bounds (such runs are flagged beyond_bounds)")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local worker processes (default: cores)")
    p.add_argument("--executor", default="local", metavar="local|dask://HOST:PORT",
                   help="where the runs go: a local process pool (default) or a Dask scheduler "
                        "(needs the dask extra)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="output folder (default ./patrolbot-sweep-TIME)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object (last line)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from controller.predictor import parse_predict

    from ..service import sweep as sw
    from ._common import parse_start

    if args.monte_carlo is not None and not 1 <= args.monte_carlo <= 100000:
        raise UsageError(f"--monte-carlo must be 1..100000, got {args.monte_carlo}")
    if args.workers is not None and not 1 <= args.workers <= 256:
        raise UsageError(f"--workers must be 1..256, got {args.workers}")
    try:
        predict = parse_predict(args.predict)
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    params = sw.default_params(args.param)
    if args.monte_carlo is not None:
        for prm in params:
            if prm.name in sw.NUMERIC and prm.low is None:
                raise UsageError(f"--monte-carlo: give {prm.name} as LO:HI:N (drawn uniformly on LO..HI)")
    spec = sw.SweepSpec(params, mode="monte-carlo" if args.monte_carlo else "grid",
                        samples=args.monte_carlo or 0, seed=args.seed, scenario=args.scenario,
                        trajectory=args.trajectory, controller=args.controller, predict=predict,
                        model=args.model, allow_beyond=args.beyond_bounds, overrides=list(args.sim_set),
                        map=_map_arg(args.map), start=parse_start(args.start))
    _check_first(spec)
    out = Path(args.out or f"patrolbot-sweep-{time.strftime('%Y%m%d-%H%M%S')}")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        from ..errors import IOFailure

        raise IOFailure(f"--out {out}: cannot create ({exc.strerror or exc})") from None
    progress = None if args.no_progress or not sys.stderr.isatty() else sys.stderr
    res = sw.run_sweep(spec, executor=args.executor, workers=args.workers, progress=progress)
    files = sw.write_outputs(res, out)
    if args.json:
        print(json.dumps({"summary": res["summary"], "wall_s": res["wall_s"], "workers": res["workers"],
                          "executor": res["executor"], "files": [str(f) for f in files]},
                         separators=(",", ":")))
    else:
        print(sw.summary_table(res))
        print("files: " + ", ".join(str(f) for f in files))
    return 0


def _map_arg(name: str | None) -> str | None:
    """--map checked now (78 naming the file and line), as a path every worker process finds."""
    if name is None:
        return None
    from ..paths import resolve_config
    from ..world import read_map

    path = resolve_config("maps", name, (".map",)).resolve()
    read_map(path)
    return str(path)


def _check_first(spec) -> None:
    """Bad scenario, trajectory or gains fail now with one line (78), not in every worker."""
    from controller.gains import LAW_GAINS, load_gains
    from controller.trajectory import load_trajectory
    from sim_server.scenario import load_scenario

    from ..params import load_robot_params
    from ..service.sweep import points

    pts = points(spec)
    for name in {pt.get("scenario", spec.scenario) for pt in pts}:
        load_scenario(name, spec.overrides or None)
    for model in {pt.get("model", spec.model) for pt in pts} - {None}:
        load_robot_params(model)  # an unknown model: one line naming the known ones
    for name in {pt.get("trajectory", spec.trajectory) for pt in pts}:
        load_trajectory(name)
    gains = sorted({k[5:] for pt in pts for k in pt if k.startswith("gain.")})
    if gains:
        base = load_gains(spec.controller, LAW_GAINS[spec.controller][1])
        unknown = [g for g in gains if not hasattr(base, g)]
        if unknown:
            raise UsageError(f"--param gain.{unknown[0]}: {spec.controller} has no gain {unknown[0]!r}")
