"""Run reports from an MCAP log: the run's metrics recomputed from its records, and the figures.

`load_run(path)` reads a finished, unfinished (`.active`) or recovered log into columns;
`run_metrics(run)` replays the logged cycles through `controller.metrics.MetricsAccumulator`
exactly as the loop does; `make_report(path, out_dir)` does both and writes the PNG plots.
"""

from __future__ import annotations

import json
import logging
import math
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import IOFailure, UsageError
from .mcap_log import ACTIVE_SUFFIX, is_finished, iter_log
from .records import ROOT

log = logging.getLogger(__name__)

# MCAP metadata record names a run may use for its final result (the `run --json` object)
RESULT_METADATA = ("result", "run_result", "summary")
# recomputed from the records (or the report's own), never copied from the run's logged result
RECOMPUTED = ("metrics", "truth_metrics", "extended", "cross_check", "plots", "log", "finished")

# stream -> {column: path into the payload}
COLUMNS: dict[str, dict[str, tuple[str, ...]]] = {
    "control/reference": {k: (k,) for k in ("t", "x", "y", "theta", "v", "omega")},
    "control/error": {k: (k,) for k in ("xe", "ye", "theta_e")},
    "control/surfaces": {k: (k,) for k in ("s1", "s2")},
    "control/command": {k: (k,) for k in ("v", "omega", "left_vel", "right_vel", "a_v", "a_omega")},
    "control/timing": {k: (k,) for k in ("period_s", "late", "missed", "sip_to_command_s")},
    "state/odom": {"x": ("pose", "x"), "y": ("pose", "y"), "theta": ("pose", "theta"),
                   "v": ("v",), "omega": ("omega",)},
    "state/battery": {"voltage": ("voltage",)},
    "sim/truth": {k: (k,) for k in ("sim_time_s", "x", "y", "theta", "v", "omega")},
}


@dataclass(frozen=True)
class Series:
    """One stream as columns: `stamp_ns` (the payload timestamp) and float arrays (NaN = missing)."""

    stamp_ns: np.ndarray
    cols: dict[str, np.ndarray]

    def __len__(self) -> int:
        return len(self.stamp_ns)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.cols[name]


@dataclass
class RunLog:
    """The parts of a log a report needs, for one robot."""

    path: str
    robot: str
    finished: bool
    series: dict[str, Series]
    metadata: dict[str, dict[str, Any]] = field(default_factory=dict)
    robots: list[str] = field(default_factory=list)
    messages: int = 0

    def get(self, stream: str) -> Series | None:
        s = self.series.get(stream)
        return s if s is not None and len(s) else None

    @property
    def result(self) -> dict[str, Any] | None:
        """The run's own final result, if it logged one as MCAP metadata."""
        for name in RESULT_METADATA:
            if name in self.metadata:
                return self.metadata[name]
        return None


def _stamp_ns(payload: dict[str, Any], fallback: int) -> int:
    ts = payload.get("timestamp") if isinstance(payload, dict) else None
    if isinstance(ts, dict) and isinstance(ts.get("sec"), int) and isinstance(ts.get("nsec"), int):
        return ts["sec"] * 1_000_000_000 + ts["nsec"]
    return fallback


def _dig(payload: Any, path: tuple[str, ...]) -> float:
    for k in path:
        if not isinstance(payload, dict):
            return math.nan
        payload = payload.get(k)
    if isinstance(payload, bool) or not isinstance(payload, int | float):
        return math.nan
    return float(payload)


def _decode_meta(values: dict[str, str]) -> dict[str, Any]:
    # McapLogger stores nested values as compact JSON strings; plain strings stay strings
    out: dict[str, Any] = {}
    for k, v in values.items():
        try:
            out[k] = json.loads(v)
        except (TypeError, ValueError):
            out[k] = v
    return out


def _iter_metadata(path: str | os.PathLike[str]) -> Iterator[tuple[str, dict[str, str]]]:
    """Metadata records of a finished file (indexed) or an unfinished one (read in order)."""
    from mcap.reader import make_reader
    from mcap.records import Metadata
    from mcap.stream_reader import StreamReader

    with open(path, "rb") as f:
        try:
            reader = make_reader(f)
            if reader.get_summary() is not None:
                for m in reader.iter_metadata():
                    yield m.name, dict(m.metadata)
                return
        except Exception:  # unfinished: fall through to the sequential scan
            pass
        f.seek(0)
        try:
            for rec in StreamReader(f, record_size_limit=256 * 2**20).records:
                if isinstance(rec, Metadata):
                    yield rec.name, dict(rec.metadata)
        except Exception as exc:  # the truncation point of a crashed file
            log.debug("metadata scan stopped: %r", exc)


def load_run(path: str | os.PathLike[str], robot: str | None = None, prefix: str = ROOT) -> RunLog:
    """Read a log: per-stream columns for `robot` (default: the first robot with control records)."""
    p = Path(path)
    if not p.is_file():
        raise IOFailure(f"{p}: no such log file")
    raw: dict[str, dict[str, list[tuple[int, dict[str, Any]]]]] = {}  # robot -> stream -> rows
    messages = 0
    try:
        for m in iter_log(p):
            parts = m.topic.split("/", 2)
            if len(parts) < 3 or parts[0] != prefix:
                continue
            messages += 1
            stream = parts[2]
            if stream not in COLUMNS:
                continue
            try:
                payload = json.loads(m.data)
            except ValueError:
                continue
            raw.setdefault(parts[1], {}).setdefault(stream, []).append((m.log_time_ns, payload))
    except IOFailure:
        raise
    except Exception as exc:  # mcap raises many types on garbage
        raise IOFailure(f"{p}: cannot read MCAP ({exc})") from None
    robots = sorted(raw)
    if robot is None:
        with_ctrl = [r for r in robots if "control/error" in raw[r]]
        robot = with_ctrl[0] if with_ctrl else (robots[0] if robots else None)
        if robot is None:
            raise UsageError(f"{p}: no {prefix}/<robot>/... telemetry in this log")
    elif robot not in raw:
        raise UsageError(f"{p}: robot {robot!r} not in this log (robots: {', '.join(robots) or 'none'})")
    series: dict[str, Series] = {}
    for stream, rows in raw[robot].items():
        cols = COLUMNS[stream]
        stamps = np.array([_stamp_ns(pl, lt) for lt, pl in rows], dtype=np.int64)
        series[stream] = Series(stamps, {c: np.array([_dig(pl, path_) for _, pl in rows], dtype=float)
                                         for c, path_ in cols.items()})
    metadata = {name: _decode_meta(vals) for name, vals in _iter_metadata(p)}
    finished = is_finished(p) and not p.name.endswith(ACTIVE_SUFFIX)
    return RunLog(str(p), robot, finished, series, metadata, robots, messages)


# ---- metrics ---------------------------------------------------------------------------------

def pair_index(stamps: np.ndarray, ref_stamps: np.ndarray) -> np.ndarray:
    """For each record, the index of the reference with the same timestamp (-1 if none).

    Records of one cycle share their timestamp; when they do not (a loop that stamps each record
    separately), fall back to the k-th record belonging to the k-th reference.
    """
    where = {int(s): i for i, s in enumerate(ref_stamps)}
    idx = np.array([where.get(int(s), -1) for s in stamps], dtype=np.int64)
    if len(idx) and np.mean(idx >= 0) < 0.5:
        idx = np.arange(len(stamps), dtype=np.int64)
        idx[idx >= len(ref_stamps)] = -1
    return idx


def _cycles(run: RunLog, stream: str) -> tuple[Series, Series, np.ndarray] | None:
    """(records, references, reference index per record) for the records with a reference."""
    ref, s = run.get("control/reference"), run.get(stream)
    if ref is None or s is None:
        return None
    return s, ref, pair_index(s.stamp_ns, ref.stamp_ns)


def run_metrics(run: RunLog) -> tuple[dict[str, Any] | None, dict[str, Any] | None, dict[str, Any] | None]:
    """(metrics, truth_metrics, extended) recomputed from the logged cycles, as the loop computes them.

    Estimated: `add(t, xe, ye, theta_e)` per control/error record, t = its reference's `t`.
    Truth: `add_pose(t, x, y, theta, ref)` per sim/truth record against its cycle's reference.
    """
    from controller.metrics import MetricsAccumulator, extended_metrics
    from controller.trajectory import RefSample

    metrics = truth = extended = None
    c = _cycles(run, "control/error")
    if c is not None:
        err, ref, idx = c
        acc = MetricsAccumulator()
        for k in np.flatnonzero(idx >= 0):
            acc.add(float(ref["t"][idx[k]]), float(err["xe"][k]), float(err["ye"][k]),
                    float(err["theta_e"][k]))
        if len(acc):
            metrics = acc.result()
            extended = _extended(run, acc, extended_metrics)
    c = _cycles(run, "sim/truth")
    if c is not None:
        tr, ref, idx = c
        acc = MetricsAccumulator()
        for k in np.flatnonzero(idx >= 0):
            j = idx[k]
            t, x, y, th, v, w = (float(ref[n][j]) for n in ("t", "x", "y", "theta", "v", "omega"))
            r = RefSample(t, x, y, th, v, w, 0.0, 0.0)
            acc.add_pose(r.t, float(tr["x"][k]), float(tr["y"][k]), float(tr["theta"][k]), r)
        if len(acc):
            truth = acc.result()
    return metrics, truth, extended


def _extended(run: RunLog, acc: Any, extended_metrics: Any) -> dict[str, Any]:
    # effort/chattering from the logged commands; u1/u2 and saturation are not in the records
    c = acc._cols
    cmd, ref = run.get("control/command"), run.get("control/reference")
    ts = _ts(run)
    if cmd is None or ref is None:
        return extended_metrics(c["t"], c["xe"], c["ye"], c["theta_e"], ts=ts)
    idx = pair_index(cmd.stamp_ns, ref.stamp_ns)
    k = idx >= 0
    j = idx[k]
    return extended_metrics(c["t"], c["xe"], c["ye"], c["theta_e"], ts=ts, v_cmd=cmd["v"][k],
                            w_cmd=cmd["omega"][k], vd=ref["v"][j], wd=ref["omega"][j],
                            a_v=cmd["a_v"][k], a_w=cmd["a_omega"][k])


def _ts(run: RunLog) -> float:
    ref = run.get("control/reference")
    if ref is not None and len(ref) > 1:
        d = np.diff(ref["t"])
        d = d[np.isfinite(d) & (d > 0)]
        if len(d):
            return float(np.median(d))
    return 0.1


def _timing(run: RunLog) -> dict[str, Any]:
    tm = run.get("control/timing")
    if tm is None:
        return {}
    per = tm["period_s"][np.isfinite(tm["period_s"])]
    out: dict[str, Any] = {}
    # late/missed are running counts in the loop's timing record: the last one is the total
    for k in ("late", "missed"):
        v = tm[k][np.isfinite(tm[k])]
        if len(v):
            out[k] = int(v[-1])
    if len(per):
        out["period_mean_s"] = float(np.mean(per))
        out["period_max_s"] = float(np.max(per))
    return out


def build_result(run: RunLog) -> dict[str, Any]:
    """The report object in the shape of `patrolbot run --json` (+ log, finished, cross_check)."""
    metrics, truth, extended = run_metrics(run)
    logged = run.result
    out: dict[str, Any] = {
        "metrics": metrics, "truth_metrics": truth,
        "aborted": bool(logged.get("aborted")) if logged else not run.finished,
        "reason": None if run.finished or logged else "log not finished (run interrupted or crashed)",
        "robot": run.robot, "robot_id": run.robot,
    }
    ref = run.get("control/reference")
    out["cycles"] = len(run.get("control/error") or ())
    if ref is not None:
        out["duration_s"] = float(ref["t"][-1] - ref["t"][0])
    out.update(_timing(run))
    for name in ("controller", "trajectory"):
        meta = run.metadata.get(name)
        if isinstance(meta, dict) and isinstance(meta.get("name"), str):
            out[name] = meta["name"]
    if logged:  # the run's own fields (reason, lockstep, timing, initial_error...): the same shape
        out.update({k: v for k, v in logged.items() if k not in RECOMPUTED})
    out["extended"] = extended
    out["log"] = run.path
    out["finished"] = run.finished
    out["cross_check"] = cross_check(out, logged)
    return out


def cross_check(result: dict[str, Any], logged: dict[str, Any] | None) -> dict[str, Any] | None:
    """Compare the recomputed metrics with the run's logged result: None when nothing was logged."""
    if not logged:
        return None
    diffs = {}
    for group in ("metrics", "truth_metrics"):
        mine, theirs = result.get(group), logged.get(group)
        if theirs is None and mine is None:
            continue
        if not isinstance(theirs, dict) or not isinstance(mine, dict):
            diffs[group] = {"report": mine, "run": theirs}
            continue
        for k, v in theirs.items():
            if mine.get(k) != v:
                diffs[f"{group}.{k}"] = {"report": mine.get(k), "run": v}
    return {"ok": not diffs, "diffs": diffs}


# ---- the whole report ------------------------------------------------------------------------

def default_out_dir(path: str | os.PathLike[str]) -> Path:
    """Plots go next to the log, in `<log stem>-report/`."""
    p = Path(path)
    name = p.name
    for suffix in (ACTIVE_SUFFIX, ".mcap"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
    return p.with_name(f"{name}-report")


def make_report(path: str | os.PathLike[str], out_dir: str | os.PathLike[str] | None = None, *,
                robot: str | None = None, plots: bool = True, prefix: str = ROOT) -> dict[str, Any]:
    """Metrics (the `run --json` shape) and PNG plots of one log; `result["plots"]` lists the files."""
    run = load_run(path, robot, prefix)
    result = build_result(run)
    written: list[str] = []
    if plots:
        from .plots import write_plots

        out = Path(out_dir) if out_dir is not None else default_out_dir(path)
        written = [str(f) for f in write_plots(run, out)]
    result["plots"] = written
    return result


TABLE_ROWS = (
    ("max |xe|", "max_xe_m", "m"), ("RMS xe", "rms_xe_m", "m"), ("max |ye|", "max_ye_m", "m"),
    ("RMS ye", "rms_ye_m", "m"), ("max |θe|", "max_theta_e_deg", "deg"),
    ("RMS θe", "rms_theta_e_rad", "rad"), ("convergence", "convergence_s", "s"),
)


def format_table(result: dict[str, Any]) -> str:
    """A Table II-style text table: estimated, truth (if any) and the paper's bar."""
    from controller.metrics import PAPER_BAR, PAPER_CONVERGENCE_S

    est, tru = result.get("metrics") or {}, result.get("truth_metrics")
    head = f"{'':<13}{'estimated':>12}" + (f"{'truth':>12}" if tru else "") + f"{'paper bar':>12}"
    lines = [head]

    def cell(v: Any) -> str:
        return f"{'-':>12}" if v is None else f"{v:>12.4f}"

    for label, key, unit in TABLE_ROWS:
        bar = PAPER_BAR.get(key, PAPER_CONVERGENCE_S if key == "convergence_s" else None)
        line = f"{label + ' ' + unit:<13}{cell(est.get(key))}"
        if tru:
            line += cell(tru.get(key))
        lines.append(line + cell(bar))
    status = "ABORTED" if result.get("aborted") else "completed"
    if result.get("reason"):
        status += f" ({result['reason']})"
    lines.append(f"run {status}; {result.get('cycles', 0)} cycles; robot "
                 f"{result.get('robot_id') or result.get('robot')}")
    cc = result.get("cross_check")
    if cc is not None:
        lines.append("matches the run's logged result" if cc["ok"] else
                     f"DIFFERS from the run's logged result: {', '.join(cc['diffs'])}")
    return "\n".join(lines)


__all__ = ["RunLog", "Series", "build_result", "default_out_dir", "format_table", "load_run",
           "make_report", "pair_index", "run_metrics"]
