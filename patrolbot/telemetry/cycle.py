"""One control cycle's telemetry records, built straight from the loop's values (the hot path).

`CycleRecords(robot_id).build(...)` gives the records the builders of `records` and `adapters`
give for a cycle (state/pose, odom, tf, wheels, battery, sip, link; control/reference, error,
surfaces, command, timing; sim/truth), with the same topics, schemas and bytes
(tests/test_telemetry_cycle.py compares them), but with one timestamp and one quaternion per
cycle, the names resolved once per robot, one finiteness check over every float, and orjson for
the bytes. A cycle with a NaN or an infinity in it returns None: the caller then goes through the
builders, which refuse that payload and count it (TelemetryBus.encode_errors), as before.
"""

from __future__ import annotations

import math
from operator import attrgetter
from typing import Any

import orjson

from .adapters import command_limit
from .records import ROOT, STREAMS, Record, check_robot_id, new_record

_STATE = ("state/pose", "state/odom", "state/tf", "state/wheels", "state/battery", "state/sip", "state/link")
_CONTROL = ("control/reference", "control/error", "control/surfaces", "control/command", "control/timing")
_SIP_SKIP = ("sonar",)
_ATTRS: dict[type, tuple[tuple[str, ...], Any]] = {}  # dataclass type -> (field names, getter)


def _getter(obj: Any, skip: tuple[str, ...]) -> tuple[tuple[str, ...], Any]:
    """The field names of `obj`'s dataclass (less `skip`) and one attrgetter for all of them."""
    t = type(obj)
    hit = _ATTRS.get(t)
    if hit is None:
        import dataclasses

        names = tuple(f.name for f in dataclasses.fields(obj) if f.name not in skip)
        hit = _ATTRS[t] = (names, attrgetter(*names))
    return hit


def sip_fields_fast(sip: Any) -> dict[str, Any]:
    """adapters.sip_fields, without walking dataclasses.fields every time."""
    if sip is None:
        return {}
    names, get = _getter(sip, _SIP_SKIP)
    out = dict(zip(names, get(sip)))
    out["sonar"] = [[int(i), int(r)] for i, r in sip.sonar]
    return out


def link_counters(health: Any) -> dict[str, float]:
    """adapters.link_payload's counters: the numeric fields of a LinkHealth (None, bools, non-finite
    floats and the state left out)."""
    names, get = _getter(health, ("state",))
    out: dict[str, float] = {}
    for name, v in zip(names, get(health)):
        t = type(v)
        if t is int or (t is float and math.isfinite(v)):
            out[name] = v
        elif v is None or t is bool or t is float:
            continue
        elif isinstance(v, int | float) and not isinstance(v, bool):
            if isinstance(v, float) and not math.isfinite(v):
                continue
            out[name] = v
    return out


class CycleRecords:
    """Builds the records of a cycle for one robot (see the module docstring)."""

    def __init__(self, robot_id: str, root: str = ROOT) -> None:
        rid = check_robot_id(robot_id)
        self.routes = {s: (f"{root}/{rid}/{s}", STREAMS[s]) for s in (*_STATE, *_CONTROL, "sim/truth")}
        self._prot_of: Any = None  # the protection status last turned into a dict, and that dict
        self._prot: dict[str, object] | None = None

    def build(self, t_ns: int, st: Any, pose: tuple[float, float, float], pose_source: str, health: Any,
              ref: Any, out: Any, *, wheel_radius: float, period_s: float, late: int, missed: int,
              sip_to_command_s: float | None,
              truth: tuple[float, float, float, float, float] | None = None,
              truth_map: tuple[float, float, float] | None = None,
              protection: Any = None) -> list[Record] | None:
        """The cycle's records in the order the loop publishes them; None if a value is not finite.
        `protection`: the protective layer's status after the command (`Robot.protection`)."""
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
        v, w = float(st.v), float(st.w)
        rt, rx, ry, rth, rv, rw = (float(ref.t), float(ref.x), float(ref.y), float(ref.theta), float(ref.v),
                                   float(ref.w))
        xe, ye, the, s1, s2 = float(out.xe), float(out.ye), float(out.theta_e), float(out.s1), float(out.s2)
        vc, wc = float(out.v_cmd), float(out.w_cmd)
        lv, rvel = float(out.wheel_l * wheel_radius), float(out.wheel_r * wheel_radius)
        av, aw = float(out.a_v), float(out.a_w)
        period = float(period_s)
        limit, cause, v_sent = command_limit(out, protection)
        if protection is None:
            prot = None
        elif protection is self._prot_of:  # the layer's status object is reused while unchanged
            prot = self._prot
        else:
            prot = self._prot = protection.as_dict()
            self._prot_of = protection
        lat = None if sip_to_command_s is None else float(sip_to_command_s)
        enc = st.enc_pose
        total = (x + y + th + v + w + rt + rx + ry + rth + rv + rw + xe + ye + the + s1 + s2 + vc + wc + lv
                 + rvel + av + aw + period + v_sent)
        if lat is not None:
            total += lat
        if enc is not None:
            ex, ey, eth = float(enc.x), float(enc.y), float(enc.theta)
            total += ex + ey + eth
        if truth is not None:
            tx, ty, tth, tv, tw = (float(truth[0]), float(truth[1]), float(truth[2]), float(truth[3]),
                                   float(truth[4]))
            sim_t = float(st.robot_time)
            total += tx + ty + tth + tv + tw + sim_t
        if not math.isfinite(total):
            return None
        sec, nsec = divmod(int(t_ns), 1_000_000_000)
        stamp = {"sec": sec, "nsec": nsec}
        h = 0.5 * th
        quat = {"x": 0.0, "y": 0.0, "z": math.sin(h), "w": math.cos(h)}
        ticks = st.encoder_ticks
        sip = st.sip
        ptype = sip.ptype if sip is not None else (st.raw_sip[0] if st.raw_sip else 0)
        soc, charge = st.state_of_charge, st.charge_state
        dumps = orjson.dumps
        # unknown values are left out, as the builders leave them out (the schemas have no null)
        odom = {"timestamp": stamp, "frame_id": "odom", "body_frame_id": "base_link",
                "pose": {"x": x, "y": y, "theta": th}, "v": v, "omega": w, "pose_source": pose_source}
        if enc is not None:
            odom["encoder_pose"] = {"x": ex, "y": ey, "theta": eth}
        wheels: dict[str, Any] = {"timestamp": stamp, "left_vel": float(st.v_left),
                                  "right_vel": float(st.v_right)}
        if ticks is not None:
            wheels["left_ticks"], wheels["right_ticks"] = int(ticks[0]), int(ticks[1])
        wheels["left_stall"], wheels["right_stall"] = bool(st.stall_left), bool(st.stall_right)
        wheels["front_bumpers"] = [bool(b) for b in st.bumpers_front]
        wheels["rear_bumpers"] = [bool(b) for b in st.bumpers_rear]
        battery: dict[str, Any] = {"timestamp": stamp, "voltage": float(st.battery_real_v or st.battery_v)}
        if soc is not None:
            battery["state_of_charge"] = float(soc)
        if charge is not None:
            battery["charge_state"] = int(charge)
        timing: dict[str, Any] = {"timestamp": stamp, "period_s": period, "late": int(late),
                                  "missed": int(missed)}
        if lat is not None:
            timing["sip_to_command_s"] = lat
        payloads = (
            {"timestamp": stamp, "frame_id": "odom",
             "pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": quat}},
            odom,
            {"transforms": [{"timestamp": stamp, "parent_frame_id": "odom", "child_frame_id": "base_link",
                             "translation": {"x": x, "y": y, "z": 0.0}, "rotation": quat}]},
            wheels,
            battery,
            {"timestamp": stamp, "ptype": int(ptype), "fields": sip_fields_fast(sip),
             "hex": bytes(st.raw_sip).hex()},
            ({"timestamp": stamp, "state": health.state, "counters": link_counters(health)} if prot is None
             else {"timestamp": stamp, "state": health.state, "counters": link_counters(health),
                   "protection": prot}),
            {"timestamp": stamp, "t": rt, "x": rx, "y": ry, "theta": rth, "v": rv, "omega": rw},
            {"timestamp": stamp, "xe": xe, "ye": ye, "theta_e": the},
            {"timestamp": stamp, "s1": s1, "s2": s2},
            {"timestamp": stamp, "v": vc, "omega": wc, "left_vel": lv, "right_vel": rvel, "a_v": av,
             "a_omega": aw, "limit": limit, "limit_cause": cause, "v_sent": v_sent},
            timing,
        )
        routes = self.routes
        try:
            recs = [new_record(*routes[s], dumps(p), t_ns, t_ns)
                    for s, p in zip((*_STATE, *_CONTROL), payloads)]
            if truth is not None:
                tp = {"timestamp": stamp, "sim_time_s": sim_t, "x": tx, "y": ty, "theta": tth, "v": tv,
                      "omega": tw}
                if truth_map is not None:
                    tp["map"] = {"x": float(truth_map[0]), "y": float(truth_map[1]),
                                 "theta": float(truth_map[2])}
                recs.append(new_record(*routes["sim/truth"], dumps(tp), t_ns, t_ns))
        except TypeError:  # a value orjson does not take (e.g. a numpy integer): the builders' path
            return None
        return recs
