"""The 3D scene as telemetry records, derived from the streams a run or a service already publishes.

`VizTracker` is a bus sink: it watches `state/odom`, `control/reference` and `sim/truth` and
writes the scene back into the same bus, so MCAP, Zenoh and the Foxglove live view all carry it
(a log opened in Foxglove shows the same picture as the live view):

    viz/reference_point  foxglove.PoseInFrame   every control cycle (the reference pose now, odom)
    viz/truth            foxglove.PoseInFrame   every truth sample (the emulator's pose, odom)

(those two are markers, lifted above the robot body so that the top-down view shows them)
    viz/robot            foxglove.SceneUpdate   first state, then 1 Hz (the model's body on base_link)
    viz/actual_path      foxglove.PosesInFrame  first state, then 1 Hz (trail: a pose per 5 cm, capped)
    viz/truth_path       foxglove.PosesInFrame  1 Hz while truth arrives
    viz/reference_path   foxglove.PosesInFrame  when a run starts, then 1 Hz during the run
    control/trajectory   patrolbot.TrajectoryProgress  1 Hz during a run, and once when it ends
                         (with the tracking errors so far from control/error; the last one with
                         the run's own figures when end_run is given them)

"1 Hz" is in record time (the records' log time), so a lockstep run writes the same scene as a
real-time one. Every record is stamped with the log time of the record it was derived from
(the clock of `state/tf`), which the 3D panel needs to place it. Paths are kept as encoded
pose fragments, so re-sending a long path costs a join, not an encode.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import orjson

from . import records as rec
from .records import Record

if TYPE_CHECKING:
    from .bus import TelemetryBus

VIZ_PERIOD_S = 1.0
PATH_SPACING_M = 0.05  # a trail pose per 5 cm ...
PATH_TURN_RAD = math.radians(10.0)  # ... or per 10 degrees turned on the spot
PATH_MAX_POSES = 2000  # the trail keeps the latest this many
REFERENCE_MAX_POSES = 2000
OWN_STREAMS = ("viz/", "control/trajectory")
# marker heights above the body's top (records.HEADING_LIFT_M is the body's own heading arrow):
# seen from above the higher marker covers the lower, so the layout draws it shorter
REFERENCE_LIFT_M = 0.06
TRUTH_LIFT_M = 0.10


def _encoded_pose(x: float, y: float, theta: float) -> bytes:
    return rec.encode(rec.pose3d(x, y, theta))


def _path_bytes(t_ns: int, frames: list[bytes] | deque[bytes], frame_id: str = "odom") -> bytes:
    head = rec.encode({"timestamp": rec.stamp(t_ns), "frame_id": frame_id})[:-1]
    return head + b',"poses":[' + b",".join(frames) + b"]}"


class _Trail:
    """A decimated path: a pose kept when it is PATH_SPACING_M or PATH_TURN_RAD from the last one."""

    def __init__(self, max_poses: int) -> None:
        self.frames: deque[bytes] = deque(maxlen=max_poses)
        self.last: tuple[float, float, float] | None = None
        self.distance_m = 0.0
        self._prev: tuple[float, float] | None = None

    def add(self, x: float, y: float, theta: float) -> None:
        if self._prev is not None:
            self.distance_m += math.hypot(x - self._prev[0], y - self._prev[1])
        self._prev = (x, y)
        last = self.last
        if last is None or math.hypot(x - last[0], y - last[1]) >= PATH_SPACING_M or \
                abs(math.remainder(theta - last[2], 2 * math.pi)) >= PATH_TURN_RAD:
            self.frames.append(_encoded_pose(x, y, theta))
            self.last = (x, y, theta)

    def reset(self) -> None:
        self.frames.clear()
        self.last = self._prev = None
        self.distance_m = 0.0


class _Errors:
    """Table II so far, from the control/error records (max |.|, RMS; theta_e wrapped, in degrees
    for the max), as controller.metrics computes them over the same samples."""

    def __init__(self) -> None:
        self.n = 0
        self.peak = [0.0, 0.0, 0.0]
        self.squares = [0.0, 0.0, 0.0]

    def add(self, xe: float, ye: float, theta_e: float) -> None:
        for i, e in enumerate((xe, ye, math.remainder(theta_e, 2 * math.pi))):
            self.squares[i] += e * e
            self.peak[i] = max(self.peak[i], abs(e))
        self.n += 1

    def metrics(self) -> dict[str, float] | None:
        if not self.n:
            return None
        rms = [math.sqrt(q / self.n) for q in self.squares]
        return {"max_xe_m": self.peak[0], "rms_xe_m": rms[0], "max_ye_m": self.peak[1], "rms_ye_m": rms[1],
                "max_theta_e_deg": math.degrees(self.peak[2]), "rms_theta_e_rad": rms[2]}


class _Run:
    """The run being tracked: its reference (resolved on the first control cycle), progress, errors."""

    def __init__(self, reference: Any, controller: str, settle_s: float) -> None:
        self.source = reference
        self.controller = controller
        self.settle_s = float(settle_s)
        self.ref: Any = None
        self.path: bytes | None = None  # encoded poses of the reference, joined
        self.t = 0.0
        self.errors = _Errors()
        self._cum: Any = None

    def resolve(self) -> bool:
        """Sample the reference once it exists (the loop anchors it at the first state)."""
        if self.ref is not None:
            return True
        ref = self.source() if callable(self.source) else self.source
        if ref is None:
            return False
        import numpy as np

        t, x, y, th = (np.asarray(getattr(ref, k), dtype=float) for k in ("t", "x", "y", "theta"))
        v = np.abs(np.asarray(ref.v, dtype=float))
        cum = np.concatenate(([0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))))
        # one pose per PATH_SPACING_M of arc length (plus the last), at most REFERENCE_MAX_POSES
        spacing = max(PATH_SPACING_M, float(cum[-1]) / REFERENCE_MAX_POSES if len(cum) else 0.0)
        keep = [0]
        for i in range(1, len(t)):
            if cum[i] - cum[keep[-1]] >= spacing:
                keep.append(i)
        if len(t) > 1 and keep[-1] != len(t) - 1:
            keep.append(len(t) - 1)
        self.path = b",".join(_encoded_pose(x[i], y[i], th[i]) for i in keep)
        self._cum = (t, cum)
        self.ref = ref
        return True

    def reference_distance(self) -> float:
        import numpy as np

        if self._cum is None:
            return 0.0
        t, cum = self._cum
        return float(np.interp(self.t, t, cum))


class VizTracker:
    """Derives the scene records from the records it is given and writes them to `emit` (the bus)."""

    def _height(self) -> float:
        """The body's height: the markers are drawn above it (the layout's camera looks down)."""
        b = self.body
        return b.height if isinstance(b, rec.RobotBody) else float(b[2])

    def __init__(self, emit: Callable[[Record], None], robot_id: str, *, period_s: float = VIZ_PERIOD_S,
                 body: rec.RobotBody | tuple[float, float, float] = rec.ROBOT_BODY,
                 max_poses: int = PATH_MAX_POSES,
                 emit_many: Callable[[list[Record]], None] | None = None, truth_frame: str = "odom") -> None:
        """`truth_frame`: the frame sim/truth is in (`patrolbot sim` in a map: `map`)."""
        self.emit = emit
        self.truth_frame = truth_frame
        self.emit_many = emit_many  # what write_many hands its records to (default: emit, one by one)
        self.robot_id = rec.check_robot_id(robot_id)
        self.period_ns = int(period_s * 1e9)
        self.body = body
        self.trail = _Trail(max_poses)
        self.truth_trail = _Trail(max_poses)
        self.run: _Run | None = None
        self.emitted = 0
        self._prefix = rec.topic(robot_id, "")
        # state/info: the robot's model, whose body the scene draws
        self._watched = {rec.topic(robot_id, s): s for s in ("state/odom", "control/reference", "sim/truth",
                                                             "control/error", "state/info")}
        self._last_tick: int | None = None
        self._last_t_ns = 0
        self._seen_state = False
        self._seen_truth = False
        self._lock = threading.Lock()

    # ---- runs ----------------------------------------------------------------------------------

    def begin_run(self, reference: Any, controller: str = "", settle_s: float = 0.0) -> None:
        """A trajectory run starts: `reference` is a Reference or a callable returning it (or None
        until the loop has anchored it). The trail restarts so it shows this run's path."""
        with self._lock:
            self.run = _Run(reference, controller, settle_s)
            self.trail.reset()
            self.truth_trail.reset()
            self._last_tick = None  # re-send the scene with the first cycle of the run

    def end_run(self, result: dict[str, Any] | None = None) -> None:
        """The run ended: a last progress record (state finished) and the final paths. `result`
        (the run's `as_dict()`) gives that record the run's own metrics, truth_metrics, aborted and
        reason in place of the errors counted here."""
        with self._lock:
            run, self.run = self.run, None
            t_ns = self._last_t_ns
            out = (self._periodic(t_ns, run, finished=True, result=result)
                   if run is not None and run.ref is not None else [])
        self._send(out)

    # ---- the sink --------------------------------------------------------------------------------

    def write(self, record: Record) -> None:
        self._send(self._derive(record))

    def write_many(self, records: list[Record]) -> None:
        """The records of one cycle: the scene records they give go out as one batch."""
        out: list[Record] = []
        watched = self._watched
        for record in records:
            if record.topic in watched:
                out += self._derive(record)
        if not out:
            return
        if self.emit_many is not None:
            self.emit_many(out)
            self.emitted += len(out)
        else:
            self._send(out)

    def _derive(self, record: Record) -> list[Record]:
        stream = self._watched.get(record.topic)  # (never one of OWN_STREAMS)
        if stream is None:
            return []
        p = orjson.loads(record.data)
        t_ns = record.log_time_ns
        out: list[Record] = []
        with self._lock:
            if stream == "control/error":
                if self.run is not None:
                    self.run.errors.add(float(p["xe"]), float(p["ye"]), float(p["theta_e"]))
                return out
            if stream == "state/info":
                body = rec.RobotBody.from_params(p.get("params") or {})
                if body is not None and body != self.body:
                    self.body = body
                    self._last_tick = None  # the new body goes out with the next state
                return out
            self._last_t_ns = t_ns
            if stream == "state/odom":
                pose = p["pose"]
                self.trail.add(pose["x"], pose["y"], pose["theta"])
                self._seen_state = True
            elif stream == "sim/truth":
                self.truth_trail.add(p["x"], p["y"], p["theta"])
                self._seen_truth = True
                z = self._height() + TRUTH_LIFT_M
                truth = rec.pose(t_ns, p["x"], p["y"], p["theta"], self.truth_frame, z=z)
                out.append(rec.make_record(self.robot_id, "viz/truth", truth, t_ns))
            else:
                z = self._height() + REFERENCE_LIFT_M
                out.append(rec.make_record(self.robot_id, "viz/reference_point",
                                           rec.pose(t_ns, p["x"], p["y"], p["theta"], z=z), t_ns))
                run = self.run
                if run is not None:
                    run.t = float(p["t"])
                    if run.ref is None and run.resolve():
                        path = _path_bytes(t_ns, [run.path or b""])
                        out.append(self._record("viz/reference_path", path, t_ns))
            if self._last_tick is None or t_ns - self._last_tick >= self.period_ns:
                self._last_tick = t_ns
                out += self._periodic(t_ns, self.run)
        return out

    def close(self) -> None:
        pass

    # ---- building --------------------------------------------------------------------------------

    def _record(self, stream: str, data: bytes, t_ns: int) -> Record:
        return Record(rec.topic(self.robot_id, stream), rec.schema_for_stream(stream), data, t_ns, t_ns)

    def _periodic(self, t_ns: int, run: _Run | None, finished: bool = False,
                  result: dict[str, Any] | None = None) -> list[Record]:
        out = []
        if self._seen_state:
            out.append(rec.make_record(self.robot_id, "viz/robot",
                                       rec.robot_scene(t_ns, self.body, label=self.robot_id), t_ns))
            out.append(self._record("viz/actual_path", _path_bytes(t_ns, self.trail.frames), t_ns))
        if self._seen_truth:
            path = _path_bytes(t_ns, self.truth_trail.frames, self.truth_frame)
            out.append(self._record("viz/truth_path", path, t_ns))
        if run is not None and run.ref is not None:
            ref = run.ref
            out.append(self._record("viz/reference_path", _path_bytes(t_ns, [run.path or b""]), t_ns))
            duration = float(ref.duration)
            state = "finished" if finished else ("settling" if run.t >= duration else "running")
            outcome: dict[str, Any] = {"metrics": run.errors.metrics()}
            if result is not None:  # the run's own figures (None and empty values: left out)
                outcome = {"metrics": result.get("metrics") or outcome["metrics"],
                           "truth_metrics": result.get("truth_metrics") or None,
                           "aborted": result.get("aborted"), "reason": result.get("reason") or None}
            out.append(rec.make_record(self.robot_id, "control/trajectory", rec.trajectory_progress(
                t_ns, str(getattr(ref, "name", "")), str(getattr(ref, "label", "") or ""), run.controller,
                duration, run.settle_s, float(ref.length), run.t, run.reference_distance(),
                self.trail.distance_m, state, **outcome), t_ns))
        return out

    def _send(self, out: list[Record]) -> None:
        for r in out:
            self.emit(r)
            self.emitted += 1


def attach_viz(bus: TelemetryBus, **kwargs: Any) -> VizTracker:
    """Add a VizTracker to `bus` (a TelemetryBus) that writes the scene back into it."""
    tracker = VizTracker(bus.write, bus.robot_id, emit_many=getattr(bus, "write_many", None), **kwargs)
    bus.add_sink(tracker)
    return tracker


__all__ = ["VizTracker", "attach_viz"]
