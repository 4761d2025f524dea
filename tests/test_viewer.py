"""What a Foxglove-compatible viewer reads and shows: the schemas, the 3D scene, the layout on a log.

Lichtblick (and Foxglove Studio before it) turn a channel's JSON schema into message definitions
with `parseJsonSchema`, and refuse the whole channel when it throws. Lichtblick cannot be run in
these tests (it would have to be built from source and driven in a browser), so
`helpers_viewer.json_schema_problems` implements that function's rules as its source states them
(the sources and commits are in helpers_viewer's docstring), and these tests check the checker
against the reader's own test cases and against the schemas the viewer refused, then run it over
every schema: those of `schemas.SCHEMA_NAMES` (records, the viz/* scene, the cmd/* audit; a new
schema is covered by being declared there), and those written into a real run's MCAP log.

The scene and the layout are checked the same way, against what the viewer's source says (its 3D
panel's settings and the plot panel's config, in helpers_viewer), on the records of a real run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import jsonschema
import pytest
from helpers_viewer import json_schema_problems, mcap_viewer_problems

from patrolbot.telemetry import records as r
from patrolbot.telemetry.schemas import SCHEMA_NAMES, schema, schema_bytes

T = 1_765_000_000_123_456_789
BEFORE = Path(__file__).parent / "data" / "nullable_schemas_before.json"


def problems(props: dict, **kw) -> list[str]:
    return json_schema_problems({"type": "object", "properties": props}, "X", **kw)


def test_the_checker_refuses_what_the_reader_refuses():
    # the cases of lichtblick's parseJsonSchema.test.ts ("rejects invalid schema"), same messages
    assert json_schema_problems({}, "X") == ['Expected "type": "object" for schema X, got undefined']
    assert json_schema_problems({"type": 3}, "X") == ['Expected "type": "object" for schema X, got 3']
    assert json_schema_problems({"type": "string"}, "X") == [
        'Expected "type": "object" for schema X, got "string"']
    assert problems({"x": {"type": "null"}}) == ['Unsupported type "null" for x']
    assert problems({"x": {"type": "string", "contentEncoding": "X"}}) == [
        'Unsupported contentEncoding "X" in x']
    assert problems({"x": {"type": "array", "items": {"type": "string", "contentEncoding": "base64"}}}) == [
        'Unsupported contentEncoding "base64" for array item x']
    # what the reader's switch sends to its default branch or to a throw
    assert problems({"v": {"anyOf": [{"type": "number"}, {"type": "null"}]}}) == [
        "Unsupported type undefined for v"]
    assert problems({"v": {"type": ["number", "null"]}}) == ['Unsupported type ["number","null"] for v']
    assert problems({"v": {}, "w": True}) == [
        "Unsupported type undefined for v", "Unsupported type undefined for w"]
    assert problems({"e": {"oneOf": [{"const": 1}, {"const": "b"}]}}) == [
        "Unsupported type for e: oneOf alternatives must have number values"]
    assert problems({"a": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}}}) == [
        'Unsupported type "array" for array item a']
    assert problems({"a": {"type": "array"}})[0].startswith("a: array without an items schema")
    assert problems({"o": {"type": "object", "properties": {"n": {"type": "null"}}}}) == [
        'Unsupported type "null" for o.n']
    # an object without properties: Object.entries(undefined) in the reader Foxglove Studio and
    # earlier Lichtblick releases ship; tolerated by later ones ("tolerates an 'any object' schema")
    assert problems({"o": {"type": "object"}}) == [
        "X.o: no properties (Cannot convert undefined or null to object)"]
    assert problems({"o": {"type": "object"}}, require_properties=False) == []


def test_the_checker_accepts_what_the_reader_accepts():
    # the cases of parseJsonSchema.test.ts ("converts schema to datatypes", "converts oneOf to enum")
    assert json_schema_problems({"type": "object", "properties": {}}, "Foo") == []
    assert problems({"str": {"type": "string"}, "bin": {"type": "string", "contentEncoding": "base64"},
                     "num": {"type": "number"}, "int": {"type": "integer"},
                     "uint": {"type": "integer", "minimum": 0},
                     "bool": {"type": "boolean"}}) == []
    assert problems({k: {"type": "array", "items": {"type": t}} for k, t in (
        ("s", "string"), ("n", "number"), ("i", "integer"), ("b", "boolean"))}) == []
    assert problems({"bar": {"type": "object", "properties": {"str": {"type": "string"}}},
                     "arr": {"type": "array",
                             "items": {"type": "object", "properties": {"x": {"type": "number"}}}},
                     "level": {"oneOf": [{"title": "X", "const": 1}, {"title": "Y", "const": 2}]}}) == []


def test_the_order_of_the_first_problem_is_the_readers():
    """The viewer shows the first throw: properties in Object.entries order (index-like keys first)."""
    assert problems({"b": {}, "10": {}, "a": {}, "2": {}}) == [
        f"Unsupported type undefined for {k}" for k in ("2", "10", "b", "a")]


def test_the_schemas_the_viewer_refused_are_refused_with_its_messages():
    """The six topics Lichtblick 1.28.1 refused, live and in a file, with the messages it showed;
    the schemas as they were shipped (anyOf [T, null]); cmd/* (not in that run's log) too."""
    old = json.loads(BEFORE.read_text(encoding="utf-8"))
    first = {name: json_schema_problems(body, name)[0] for name, body in old.items()}
    assert first == {
        "patrolbot.RobotInfo": "Unsupported type undefined for config",
        "patrolbot.Odometry": "Unsupported type undefined for encoder_pose",
        "patrolbot.Wheels": "Unsupported type undefined for left_ticks",
        "patrolbot.Battery": "Unsupported type undefined for charge_state",
        "patrolbot.LoopTiming": "Unsupported type undefined for sip_to_command_s",
        "patrolbot.RunSummary": "Unsupported type undefined for metrics.convergence_s",
        "patrolbot.Command": "Unsupported type undefined for payload",
    }
    for name in old:  # and the same names are readable now
        assert json_schema_problems(json.loads(schema_bytes(name)), name) == [], name


@pytest.mark.parametrize("name", SCHEMA_NAMES)
def test_every_published_schema_is_readable_by_the_viewer(name):
    """As the bytes every carrier sends (MCAP schema record, Foxglove channel, Zenoh's schema name)."""
    body = json.loads(schema_bytes(name))
    assert json_schema_problems(body, name) == []
    jsonschema.Draft202012Validator.check_schema(body)


def _no_nulls(value, path="") -> list[str]:
    if value is None:
        return [path]
    if isinstance(value, dict):
        return [p for k, v in value.items() for p in _no_nulls(v, f"{path}.{k}")]
    if isinstance(value, list):
        return [p for v in value for p in _no_nulls(v, path + "[]")]
    return []


def test_unknown_values_are_left_out_and_the_payloads_still_validate():
    cases = {
        "state/odom": (r.odometry(T, 1.0, 2.0, 0.3, 0.5, -0.1), "encoder_pose"),
        "state/wheels": (r.wheels(T, 0.4, 0.6), "left_ticks"),
        "state/battery": (r.battery(T, 12.6), "state_of_charge"),
        "state/info": (r.info(T, "emu0001", {"name": "emu0001"}, {"ticks_mm": 128.0}), "config"),
        "control/timing": (r.timing(T, 0.1, 0, 0, None), "sip_to_command_s"),
        "control/summary": (r.run_summary(T, {"metrics": {"max_xe_m": 0.1, "rms_xe_m": 0.05, "max_ye_m": 0.1,
                                                          "rms_ye_m": 0.0, "max_theta_e_deg": 1.0,
                                                          "rms_theta_e_rad": 0.01, "convergence_s": None},
                                              "truth_metrics": None, "aborted": True, "reason": None}),
                            "reason"),
        "control/trajectory": (r.trajectory_progress(T, "fig5", "", "smc", 40.0, 5.0, 12.5, 1.0, 0.3, 0.3),
                               "metrics"),
        "cmd/vel": (r.command_received(T, "vel", "not json", True), "reason"),
    }
    for stream, (payload, absent) in cases.items():
        assert absent not in payload, stream
        assert _no_nulls(payload) == [], stream
        jsonschema.validate(payload, schema(r.schema_for_stream(stream)), cls=jsonschema.Draft202012Validator)
    summary = cases["control/summary"][0]
    assert "convergence_s" not in summary["metrics"] and "truth_metrics" not in summary
    # the audit keeps any payload, unambiguously, as JSON text
    assert cases["cmd/vel"][0]["payload"] == '"not json"'
    assert r.command_received(T, "vel", {"v": 0.2}, False, "too fast")["payload"] == '{"v":0.2}'
    assert r.command_received(T, "vel", {"v": math.nan}, False, "x")["payload"] == '{"v":NaN}'


@pytest.fixture(scope="module")
def run_log(tmp_path_factory) -> tuple[Path, object]:
    from patrolbot.app.plan import plan_run
    from patrolbot.app.runner import run_tracking

    log = tmp_path_factory.mktemp("viewer") / "run.mcap"
    # in a map (its scene, the sonar, map -> odom), the circle clear of the walls
    result = run_tracking(plan_run("sim://", "circle", settle_s=1.0, log_path=log, map="room",
                                   start=(-1.0, -1.5, 0.0)))
    assert not result.aborted
    return log, result


@pytest.mark.slow
def test_a_run_log_is_what_the_viewer_reads(run_log):
    """The schemas written into a real run's MCAP, and every message in it, as the viewer reads them."""
    log, _ = run_log
    stored, found = mcap_viewer_problems(log)
    assert found == []
    assert {"patrolbot.RobotInfo", "patrolbot.Odometry", "patrolbot.Wheels", "patrolbot.Battery",
            "patrolbot.LoopTiming", "patrolbot.RunSummary", "foxglove.SceneUpdate", "patrolbot.Sonar",
            "foxglove.PointCloud"} <= set(stored)
    for name, data in stored.items():
        assert data == schema_bytes(name), name


def _records(log: Path) -> dict[str, list[tuple[int, dict]]]:
    from patrolbot.telemetry.mcap_log import iter_log

    out: dict[str, list[tuple[int, dict]]] = {}
    for m in iter_log(log):
        out.setdefault(m.topic.split("/", 2)[2], []).append((m.log_time_ns, json.loads(m.data)))
    return out


@pytest.mark.slow
def test_the_scene_markers_and_the_label_show_from_above(run_log):
    """The layout's camera looks straight down (orthographic, phi 0): what lies inside the
    translucent body is hidden, the higher of two coinciding markers covers the lower, and labels
    at one x, y overlap whatever their heights."""
    from patrolbot.app.foxglove_layout import layout

    log, result = run_log
    recs = _records(log)
    body = recs["viz/robot"][-1][1]["entities"][0]
    cube = body["cubes"][0]
    top = cube["pose"]["position"]["z"] + cube["size"]["z"] / 2
    half_length, half_width = cube["size"]["x"] / 2, cube["size"]["y"] / 2
    (heading,) = body["arrows"]
    assert heading["pose"]["position"]["z"] > top
    heading_len = heading["shaft_length"] + heading["head_length"]
    assert heading_len > half_length + 0.1  # and it reaches out past the front
    ref_z = {p["pose"]["position"]["z"] for _, p in recs["viz/reference_point"]}
    truth_z = {p["pose"]["position"]["z"] for _, p in recs["viz/truth"]}
    assert len(ref_z) == len(truth_z) == 1
    assert heading["pose"]["position"]["z"] < min(ref_z) < min(truth_z)
    scene = layout(result.robot_id)["configById"]["3D!scene"]
    topics = {t.split("/", 2)[2]: cfg for t, cfg in scene["topics"].items() if cfg.get("visible")}
    # higher is shorter, so that the three arrows all show when the robot is on its reference
    assert topics["viz/truth"]["arrowScale"][0] < topics["viz/reference_point"]["arrowScale"][0] < heading_len
    assert "state/pose" not in topics  # at z = 0 it would be inside the body: the heading arrow shows it
    # one label: the robot id, beside the body; the frame labels (base_link's on the robot) are off
    assert scene["scene"]["transforms"]["showLabel"] is False
    (text,) = body["texts"]
    assert text["text"] == result.robot_id
    at = text["pose"]["position"]
    assert abs(at["y"]) > half_width + 0.1 and abs(at["x"]) < half_length  # clear of the body and the arrows
    assert 0.2 < 0.2126 * text["color"]["r"] + 0.7152 * text["color"]["g"] + 0.0722 * text["color"]["b"] < 0.8


@pytest.mark.slow
def test_the_run_panel_shows_the_run_live_and_its_result_at_the_end(run_log):
    from controller.metrics import table2
    from patrolbot.app.foxglove_layout import layout, split_path

    log, result = run_log
    panel = layout(result.robot_id)["configById"]["RawMessages!run"]
    assert split_path(panel["topicPath"]) == (f"patrolbot/{result.robot_id}/control/trajectory", [])
    recs = _records(log)
    errors, progress = recs["control/error"], recs["control/trajectory"]
    assert progress[0][0] - errors[0][0] <= 1.5e9 and progress[0][1]["state"] == "running"
    assert len(progress) >= 0.8 * (errors[-1][0] - errors[0][0]) / 1e9  # 1 Hz while it runs
    for t_ns, p in progress[:-1]:  # the errors so far (the record goes out with its cycle's state)
        so_far = [e for t, e in errors if t < t_ns]
        want = table2([0.0] * len(so_far), *([e[k] for e in so_far] for k in ("xe", "ye", "theta_e")))
        for key, value in p["metrics"].items():
            assert math.isclose(value, want[key], rel_tol=1e-9, abs_tol=1e-12), (key, value, want[key])
        assert "convergence_s" not in p["metrics"] and "aborted" not in p
    summary = recs["control/summary"][-1][1]
    last = progress[-1][1]
    assert last["state"] == "finished" and last["percent"] == 100.0
    assert (last["metrics"], last["truth_metrics"], last["aborted"]) == (
        summary["metrics"], summary["truth_metrics"], summary["aborted"])


@pytest.mark.slow
@pytest.mark.parametrize("follow_s", [None, 30.0])
def test_every_topic_and_field_the_layout_reads_is_in_a_run_log(run_log, follow_s):
    from patrolbot.app.foxglove_layout import layout, layout_reads
    from patrolbot.telemetry.mcap_log import log_info
    from patrolbot.telemetry.records import schema_for_stream

    log, result = run_log
    info = log_info(log)
    last = {f"patrolbot/{result.robot_id}/{s}": items[-1][1] for s, items in _records(log).items()}
    for topic, paths in layout_reads(layout(result.robot_id, follow_s=follow_s)).items():
        assert info.topics[topic][1] > 0, topic
        assert info.topics[topic][0] == schema_for_stream(topic.split("/", 2)[2])
        for path in paths:
            value = last[topic]
            for key in path:
                value = value[key]
            if path:
                assert isinstance(value, int | float) and not isinstance(value, bool), (topic, path)
