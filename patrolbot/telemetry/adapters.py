"""Driver and controller values -> telemetry payloads (RobotState, RobotInfo, LinkHealth, ControlOutput).

Each function returns `[(stream, payload), ...]` ready for `TelemetryBus.publish(stream, payload, t_ns)`;
all records of one control cycle should share one `t_ns` (the report pairs them by timestamp).
"""

from __future__ import annotations

import dataclasses
import math
import platform
from typing import TYPE_CHECKING, Any

from .._version import __version__
from . import records as rec

if TYPE_CHECKING:  # types only: the telemetry does not load the driver
    from ..driver.robot import RobotInfo
    from ..driver.state import LinkHealth, RobotState
    from ..protocol.packets import ConfigPacket, StandardSip
    from .bus import TelemetryBus

Payloads = list[tuple[str, dict[str, Any]]]

_SIP_SKIP = ("sonar",)  # carried separately as a list; everything else is a plain int/bool/None


def versions() -> dict[str, str]:
    """Software versions for the info record and the MCAP metadata."""
    out = {"patrolbot": __version__, "python": platform.python_version()}
    for mod in ("numpy", "mcap", "zenoh"):
        try:
            m = __import__(mod)
            out[mod] = str(getattr(m, "__version__", "?"))
        except Exception:  # an optional dependency missing must not break the run
            continue
    return out


def config_dict(config: ConfigPacket | None) -> dict[str, Any] | None:
    """A CONFIG packet as a plain JSON-able dict (None stays None)."""
    if config is None:
        return None
    return dict(dataclasses.asdict(config))


def sip_fields(sip: StandardSip | None) -> dict[str, Any]:
    """A decoded StandardSip as a JSON-able dict (sonar as [[index, range], ...])."""
    if sip is None:
        return {}
    out: dict[str, Any] = {}
    for f in dataclasses.fields(sip):
        if f.name in _SIP_SKIP:
            continue
        out[f.name] = getattr(sip, f.name)
    out["sonar"] = [[int(i), int(r)] for i, r in getattr(sip, "sonar", ())]
    return out


def pose_of(state: RobotState, pose_source: str | None = None) -> tuple[float, float, float]:
    """(x, y, theta) of the chosen pose source: 'sip' odometry or the 'encoder' estimator."""
    src = pose_source or getattr(state, "pose_source", "sip")
    if src == "encoder" and state.enc_pose is not None:
        return state.enc_pose.x, state.enc_pose.y, state.enc_pose.theta
    return state.x, state.y, state.theta


def state_payloads(state: RobotState, t_ns: int, pose_source: str | None = None,
                   pose: tuple[float, float, float] | None = None) -> Payloads:
    """state/pose, state/odom, state/tf, state/wheels, state/battery, state/sip of one RobotState.

    `pose` overrides the pose (e.g. the loop's pose in its odometry frame).
    """
    src = pose_source or state.pose_source
    x, y, th = pose if pose is not None else pose_of(state, src)
    enc = state.enc_pose
    enc_t = None if enc is None else (enc.x, enc.y, enc.theta)
    ticks = state.encoder_ticks
    sip = state.sip
    ptype = sip.ptype if sip is not None else (state.raw_sip[0] if state.raw_sip else 0)
    return [
        ("state/pose", rec.pose(t_ns, x, y, th)),
        ("state/odom", rec.odometry(t_ns, x, y, th, state.v, state.w, src, enc_t)),
        ("state/tf", rec.transforms(t_ns, x, y, th)),
        ("state/wheels", rec.wheels(t_ns, state.v_left, state.v_right,
                                    None if ticks is None else int(ticks[0]),
                                    None if ticks is None else int(ticks[1]),
                                    state.stall_left, state.stall_right, state.bumpers_front,
                                    state.bumpers_rear)),
        ("state/battery", rec.battery(t_ns, state.battery_real_v or state.battery_v,
                                      state.state_of_charge, state.charge_state)),
        ("state/sip", rec.sip(t_ns, int(ptype), sip_fields(sip), bytes(state.raw_sip))),
    ]


def link_payload(health: LinkHealth, t_ns: int, protection: dict[str, Any] | None = None) -> Payloads:
    """state/link from a LinkHealth (None counters, e.g. no SIP yet, are left out), with the
    protective layer's status when given (`Robot.protection.as_dict()`)."""
    counters: dict[str, float] = {}
    for f in dataclasses.fields(health):
        v = getattr(health, f.name)
        if f.name == "state" or v is None or isinstance(v, bool) or not isinstance(v, int | float):
            continue
        if isinstance(v, float) and not math.isfinite(v):
            continue
        counters[f.name] = v
    return [("state/link", rec.link(t_ns, health.state, counters, protection))]


def info_payload(info: RobotInfo, t_ns: int) -> Payloads:
    """state/info from a RobotInfo (identity, CONFIG fields, parameters, versions)."""
    identity = {"robot": info.robot, "name": info.name, "robot_class": info.robot_class,
                "subclass": info.subclass, "serial": info.serial, "lockstep": info.lockstep,
                "baud": info.baud, "ticks_mm": info.ticks_mm}
    config = None if info.config is None else dataclasses.asdict(info.config)
    params = dataclasses.asdict(info.params)
    return [("state/info", rec.info(t_ns, info.robot_id, identity, params, config, versions()))]


def command_limit(out: Any, protection: Any) -> tuple[str, str, float]:
    """(limit, cause, forward speed sent m/s) of a cycle's command, from the protective layer's
    status after it (`Robot.protection`; None: no layer)."""
    if protection is None or protection.limit in ("none", "off"):
        return ("none" if protection is None else protection.limit), "", float(out.v_cmd)
    return protection.limit, protection.cause, float(protection.allowed_m_s)


def control_payloads(t_ns: int, ref: Any, out: Any, *, wheel_radius: float, period_s: float,
                     late: int, missed: int, sip_to_command_s: float | None,
                     protection: Any = None) -> Payloads:
    """control/reference, control/error, control/surfaces, control/command, control/timing of one cycle.

    `ref` is the RefSample the law used, `out` its ControlOutput; the error record carries exactly
    the (xe, ye, theta_e) the metrics accumulate, the reference record the `t` they use;
    `protection` is the layer's status after the command (see `command_limit`).
    """
    limit, cause, v_sent = command_limit(out, protection)
    return [
        ("control/reference", rec.reference(t_ns, ref.t, ref.x, ref.y, ref.theta, ref.v, ref.w)),
        ("control/error", rec.tracking_error(t_ns, out.xe, out.ye, out.theta_e)),
        ("control/surfaces", rec.surfaces(t_ns, out.s1, out.s2)),
        ("control/command", rec.command(t_ns, out.v_cmd, out.w_cmd, out.wheel_l * wheel_radius,
                                        out.wheel_r * wheel_radius, out.a_v, out.a_w, limit, cause, v_sent)),
        ("control/timing", rec.timing(t_ns, period_s, late, missed, sip_to_command_s)),
    ]


def truth_payload(t_ns: int, sim_time_s: float, pose: tuple[float, float, float], v: float,
                  omega: float, map_pose: tuple[float, float, float] | None = None) -> Payloads:
    """sim/truth (the emulator's ground truth, in whatever frame the caller expresses it; with the
    pose in the emulator's map beside it when there is one)."""
    return [("sim/truth", rec.sim_truth(t_ns, sim_time_s, pose[0], pose[1], pose[2], v, omega, map_pose))]


def publish_all(bus: TelemetryBus, payloads: Payloads, t_ns: int) -> None:
    """Publish each (stream, payload) with the same timestamp, as one batch."""
    bus.publish_many(payloads, t_ns)
