"""`tracking`: the controller-notes section 5 suite through the full stack, beside the paper's Table II.

Every run is `run_tracking("sim://SCENARIO", ...)` in lockstep (an in-process emulator over a real
TCP socket, ground truth from SIMSTAT). Runs are spread over worker processes, one per core.
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor
from typing import Any

from .common import md_table

TRAJECTORIES = ("fig5", "circle", "figure8", "rounded-square")
CONDITIONS = {  # id -> (scenario, initial error)
    "nominal": ("nominal", (0.0, 0.0, 0.0)),
    "case B": ("case-b", (0.0, 0.0, 0.0)),
    "slip 1 %": ("slip", (0.0, 0.0, 0.0)),
    "latency 30 ms": ("latency", (0.0, 0.0, 0.0)),
    "init (0.3, 0.3, 0)": ("nominal", (0.3, 0.3, 0.0)),
}
CONTROLLERS = {"smc": "corrected SMC", "kanayama": "Kanayama", "smc-paper": "paper-literal"}
METRICS = (("max|xe| m", "max_xe_m", "{:.4f}"), ("RMS xe m", "rms_xe_m", "{:.4f}"),
           ("max|ye| m", "max_ye_m", "{:.4f}"), ("RMS ye m", "rms_ye_m", "{:.4f}"),
           ("max|θe| °", "max_theta_e_deg", "{:.2f}"), ("RMS θe rad", "rms_theta_e_rad", "{:.4f}"),
           ("t_c s", "convergence_s", "{:.1f}"))
PAPER_RECOVERY_S = 10.0  # Fig. 9: about 10 s from (0.3, 0.3, 0)
QUICK = (("fig5",), ("nominal", "init (0.3, 0.3, 0)"))


def _one(job: tuple[str, str, str]) -> dict[str, Any]:
    """One run (in a worker process): metrics vs the estimate and vs ground truth."""
    from ..app.runner import run_tracking

    traj, cond, ctrl = job
    scenario, ie = CONDITIONS[cond]
    r = run_tracking("sim://" + scenario, traj, controller=ctrl, initial_error=ie)
    return {"trajectory": traj, "condition": cond, "controller": ctrl, "metrics": r.metrics,
            "truth_metrics": r.truth_metrics, "aborted": r.aborted, "reason": r.reason,
            "cycles": r.cycles, "wall_s": round(r.wall_s, 3)}


def run(quick: bool = False, workers: int | None = None, **_: Any) -> dict[str, Any]:
    from controller.metrics import PAPER_BAR

    trajs, conds = QUICK if quick else (TRAJECTORIES, tuple(CONDITIONS))
    jobs = [(t, c, k) for t in trajs for c in conds for k in CONTROLLERS]
    n = workers or max(1, min(len(jobs), os.cpu_count() or 1))
    # spawn: never fork a process that may already run Zenoh's threads (bench all)
    with ProcessPoolExecutor(n, mp_context=multiprocessing.get_context("spawn")) as pool:
        runs = list(pool.map(_one, jobs))
    for r in runs:
        m = r["metrics"] or {}
        if CONDITIONS[r["condition"]][1] != (0.0, 0.0, 0.0):  # Fig. 9: judged by the recovery time
            tc = m.get("convergence_s")
            r["within_paper_bar"] = tc is not None and tc <= PAPER_RECOVERY_S
        else:
            r["within_paper_bar"] = all(m.get(k) is not None and m[k] <= bar for k, bar in PAPER_BAR.items())
    return {"paper_table2": dict(PAPER_BAR), "paper_recovery_s": PAPER_RECOVERY_S, "runs": runs,
            "within_paper_bar": {k: sum(1 for r in runs if r["controller"] == k and r["within_paper_bar"])
                                 for k in CONTROLLERS},
            "runs_per_controller": len(runs) // len(CONTROLLERS)}


def _cell(r: dict[str, Any], key: str, spec: str) -> str:
    est = (r["metrics"] or {}).get(key)
    tru = (r["truth_metrics"] or {}).get(key)
    e = "-" if est is None else spec.format(est)
    return e if tru is None else f"{e} ({spec.format(tru)})"


def table(res: dict[str, Any]) -> str:
    hdr = ["trajectory", "condition", "controller", *(m[0] for m in METRICS), "≤ bar"]
    paper = res["paper_table2"]
    rows: list[list[Any]] = [["**paper Table II**", "worst of 8 runs", "SMC (real robot)",
                              *(spec.format(paper[k]) if k in paper else f"≈ {res['paper_recovery_s']:.0f}"
                                for _, k, spec in METRICS), ""]]
    for r in res["runs"]:
        rows.append([r["trajectory"], r["condition"], CONTROLLERS[r["controller"]],
                     *(_cell(r, k, spec) for _, k, spec in METRICS),
                     ("yes" if r["within_paper_bar"] else "no") + (" (aborted)" if r["aborted"] else "")])
    summary = ", ".join(f"{CONTROLLERS[k]} {v}/{res['runs_per_controller']}"
                        for k, v in res["within_paper_bar"].items())
    return (md_table(hdr, rows) + "\n\nestimate (ground truth); t_c = time to stay within 5 cm / 5°. "
            f"Within the bar: {summary}")
