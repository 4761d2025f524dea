"""Records, schemas and the fan-out bus (no network)."""

from __future__ import annotations

import json
import math

import jsonschema
import pytest

from patrolbot.telemetry import records as r
from patrolbot.telemetry.bus import TelemetryBus
from patrolbot.telemetry.schemas import SCHEMA_NAMES, schema

T = 1_765_000_000_123_456_789


def sample_payloads() -> dict[str, dict]:
    """One payload per stream, built with the public builders."""
    return {
        "state/pose": r.pose(T, 1.0, -2.0, math.pi / 2),
        "state/odom": r.odometry(T, 1.0, 2.0, 0.3, 0.5, -0.1, "encoder", (1.01, 2.0, 0.29)),
        "state/wheels": r.wheels(T, 0.4, 0.6, 1200, -3, False, True),
        "state/battery": r.battery(T, 12.6, 0.9, 1),
        "state/sip": r.sip(T, 0x32, {"x_mm": 12, "flags": 3}, b"\x32\x01\xff"),
        "state/link": r.link(T, "connected", {"packets": 100, "checksum_errors": 1, "sip_rate_hz": 10.0}),
        "state/info": r.info(T, "emu0001", {"name": "emu0001", "type": "Pioneer", "subtype": "patrolbot-sh"},
                             {"ticks_mm": 128.0}, {"rev_count": 2048}, {"patrolbot": "0.1.0"}),
        "state/tf": r.transforms(T, 1.0, 2.0, 0.5),
        "control/reference": r.reference(T, 1.5, 0.1, 0.2, 0.3, 0.4, 0.05),
        "control/error": r.tracking_error(T, 0.01, -0.02, 0.003),
        "control/surfaces": r.surfaces(T, 0.1, -0.2),
        "control/command": r.command(T, 0.4, 0.1, 0.37, 0.43, 0.2, 0.0),
        "control/timing": r.timing(T, 0.1002, 1, 0, 0.0021),
        "control/summary": r.run_summary(T, {"metrics": {k: 0.01 for k in (
            "max_xe_m", "rms_xe_m", "max_ye_m", "rms_ye_m", "max_theta_e_deg", "rms_theta_e_rad")} | {
            "convergence_s": None}, "truth_metrics": None, "aborted": False, "reason": None, "cycles": 3}),
        "sim/truth": r.sim_truth(T, 12.3, 1.0, 2.0, 0.3, 0.4, 0.1),
        "log": r.log(T, "WARNING", "battery low", "patrolbot.robot", "robot.py", 42),
        "cmd/vel": r.command_received(T, "vel", {"v": 0.2, "omega": 0.0}, False, "over the limit"),
        "control/trajectory": r.trajectory_progress(T, "fig5", "Fig. 5", "smc", 40.0, 5.0, 12.5, 10.0, 3.1,
                                                    3.0),
        "viz/reference_path": r.poses_in_frame(T, [r.pose3d(0, 0, 0), r.pose3d(1, 0.5, 0.3)]),
        "viz/actual_path": r.poses_in_frame(T, []),
        "viz/truth_path": r.poses_in_frame(T, [r.pose3d(0.1, 0, 0)]),
        "viz/reference_point": r.pose(T, 1.0, 0.5, 0.3),
        "viz/truth": r.pose(T, 1.01, 0.49, 0.31),
        "viz/robot": r.robot_scene(T, label="emu0001"),
        **world_payloads(),
    }


def world_payloads() -> dict[str, dict]:
    """The sonar, bumper and map streams, built by their builders (telemetry.sensors, mapview)."""
    from patrolbot.telemetry.mapview import MapLocator, map_records
    from patrolbot.telemetry.sensors import SensorRecords
    from patrolbot.world import Box, make_map

    sensors = SensorRecords("emu0001")
    recs = sensors.sonar(T, {0: 1.2, 3: 5.0, 7: 0.45})
    recs.append(sensors.bumpers(T, (False, True, False, False, False, False), (False,) * 6))
    worldmap = make_map(lines=[(0, 0, 4, 0), (4, 0, 4, 3)], points=[(1, 1), (2, 2.5)],
                        boxes=(Box.from_corners(1, 1, 1.5, 2, 0.3),))
    recs += map_records("emu0001", worldmap, T)
    recs.append(MapLocator(start=(1.0, 2.0, 0.5)).record("emu0001", T, (0.2, 0.1, -0.3)))
    return {x.topic.split("/", 2)[2]: json.loads(x.data) for x in recs}


def test_every_stream_validates_against_its_schema():
    payloads = sample_payloads()
    assert set(r.STREAMS) <= set(payloads)
    for stream, payload in payloads.items():
        rec = r.make_record("emu0001", stream, payload, T)
        assert rec.topic == f"patrolbot/emu0001/{stream}"
        sch = schema(rec.schema_name)
        jsonschema.Draft202012Validator.check_schema(sch)
        jsonschema.validate(json.loads(rec.data), sch, cls=jsonschema.Draft202012Validator)


def test_schemas_reject_wrong_payloads():
    bad = r.pose(T, 0, 0, 0)
    del bad["pose"]["orientation"]["w"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema("foxglove.PoseInFrame"))
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate({**r.surfaces(T, 1, 2), "s3": 0}, schema("patrolbot.SlidingSurfaces"))


def test_foxglove_layouts_and_stamps():
    assert r.stamp(T) == {"sec": 1_765_000_000, "nsec": 123_456_789}
    p = r.pose(T, 1, 2, math.pi)
    q = p["pose"]["orientation"]
    assert math.isclose(q["z"], 1.0) and abs(q["w"]) < 1e-12 and p["frame_id"] == "odom"
    tf = r.transforms(T, 1, 2, 0)["transforms"][0]
    assert (tf["parent_frame_id"], tf["child_frame_id"]) == ("odom", "base_link")
    assert r.log(T, "ERROR", "x")["level"] == 4 and r.log(T, 2, "x")["level"] == 2
    names = {r.schema_for_stream(s) for s in r.STREAMS}
    assert {"foxglove.PoseInFrame", "foxglove.FrameTransforms", "foxglove.Log"} <= names
    assert names | {r.COMMAND_SCHEMA} == set(SCHEMA_NAMES)


def test_unknown_stream_and_bad_robot_id():
    with pytest.raises(ValueError):
        r.schema_for_stream("state/nope")
    with pytest.raises(ValueError):
        TelemetryBus("PB/1")
    assert r.is_command_topic("patrolbot/pb1/cmd/vel") and r.is_command_topic("replay/pb1/srv/motors")
    assert not r.is_command_topic("patrolbot/pb1/state/cmd")


class ListSink:
    def __init__(self) -> None:
        self.records: list[r.Record] = []
        self.closed = 0

    def write(self, record: r.Record) -> None:
        self.records.append(record)

    def close(self) -> None:
        self.closed += 1


class BrokenSink:
    def write(self, record: r.Record) -> None:
        raise OSError("disk full")

    def close(self) -> None:
        raise OSError("still full")


def test_bus_fans_out_the_same_record_and_isolates_failures(caplog):
    a, b = ListSink(), ListSink()
    bus = TelemetryBus("pb1", [a, BrokenSink(), b])
    for i in range(5):
        rec = bus.publish("control/error", r.tracking_error(T + i, i, 0, 0), T + i)
        assert rec is not None
    assert [x.data for x in a.records] == [x.data for x in b.records]
    assert all(x is y for x, y in zip(a.records, b.records))  # built once
    assert bus.failures == {1: 5} and bus.failed_writes == 5
    assert sum("failed" in m for m in caplog.messages) == 1  # warned once, then counted
    bus.close()
    bus.close()
    assert a.closed == b.closed == 1
    bus.publish("control/error", r.tracking_error(T, 0, 0, 0))
    assert len(a.records) == 5  # closed bus writes nothing


def test_bus_counts_unencodable_payloads():
    sink = ListSink()
    bus = TelemetryBus("pb1", [sink])
    assert bus.publish("control/surfaces", r.surfaces(T, float("nan"), 0.0)) is None
    assert bus.publish("control/surfaces", {"timestamp": r.stamp(T), "s1": object(), "s2": 0}) is None
    assert bus.encode_errors == 2 and sink.records == []
    rec = bus.publish("control/surfaces", r.surfaces(T, 1.0, 2.0))
    assert rec is not None and rec.log_time_ns > 0 and sink.records == [rec]
