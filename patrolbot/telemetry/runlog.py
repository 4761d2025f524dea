"""A run's log as columns: `load_run(path)` reads a finished, unfinished (`.active`) or recovered
MCAP log into one `Series` per stream for one robot, plus its metadata (what reports and plots read).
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
from .mcap_log import ACTIVE_SUFFIX, ends_early, is_finished, iter_log
from .records import ROOT

log = logging.getLogger(__name__)

# MCAP metadata record names a run may use for its final result (the `run --json` object)
RESULT_METADATA = ("result", "run_result", "summary")
RECOVERED_METADATA = "recovered"  # written by `patrolbot log recover` into the file it makes

# stream -> {column: path into the payload}
COLUMNS: dict[str, dict[str, tuple[str, ...]]] = {
    "control/reference": {k: (k,) for k in ("t", "x", "y", "theta", "v", "omega")},
    "control/error": {k: (k,) for k in ("xe", "ye", "theta_e")},
    "control/surfaces": {k: (k,) for k in ("s1", "s2")},
    "control/command": {k: (k,) for k in ("v", "omega", "left_vel", "right_vel", "a_v", "a_omega", "v_sent")},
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
    counts: dict[str, int] = field(default_factory=dict)  # records per stream of this robot
    note: str | None = None  # the file is not whole: what was read of it (mcap_log.ends_early)

    @property
    def recovered(self) -> dict[str, Any] | None:
        """What `patrolbot log recover` wrote about the salvage, if this log is a recovered one."""
        meta = self.metadata.get(RECOVERED_METADATA)
        return meta if isinstance(meta, dict) else None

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
    counts: dict[str, dict[str, int]] = {}  # robot -> stream -> records
    messages = 0
    read = 0  # every message read, of any topic
    try:
        for m in iter_log(p):
            read += 1
            parts = m.topic.split("/", 2)
            if len(parts) < 3 or parts[0] != prefix:
                continue
            messages += 1
            stream = parts[2]
            per = counts.setdefault(parts[1], {})
            per[stream] = per.get(stream, 0) + 1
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
    note = None
    if not is_finished(p):
        from .recover import scan

        extent = scan(p)
        note = ends_early(p, read, extent.bytes_total - extent.bytes_lost, extent.bytes_total)
    for r in counts:
        raw.setdefault(r, {})  # a robot with records, if none of the columns' streams
    robots = sorted(raw)
    if robot is None:
        with_ctrl = [r for r in robots if "control/error" in raw[r]]
        if not (with_ctrl or robots):
            if note:
                raise IOFailure(f"{p}: no {prefix}/<robot>/... telemetry to report: {note}")
            raise UsageError(f"{p}: no {prefix}/<robot>/... telemetry in this log")
        robot = (with_ctrl or robots)[0]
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
    return RunLog(str(p), robot, finished, series, metadata, robots, messages, dict(counts.get(robot, {})),
                  note)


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


__all__ = ["COLUMNS", "RECOVERED_METADATA", "RESULT_METADATA", "RunLog", "Series", "load_run", "pair_index"]
