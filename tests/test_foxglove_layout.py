"""The shipped Foxglove layouts: the files are the generator's output, their keys are spelled as
the viewers spell them (Lichtblick's source, as read into helpers_viewer; the Foxglove SDK's
layout model), and their plots draw on a log file. That every topic and field they read is in a
run's MCAP log is in test_viewer.py. Lichtblick itself cannot run here: see helpers_viewer."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import helpers_viewer as viewer
import pytest
from helpers_extras import require

from patrolbot.app.foxglove_layout import (
    DEFAULT_ROBOT,
    LIVE_FOLLOW_S,
    dumps,
    layout,
    layout_reads,
    message_path,
    split_path,
)
from patrolbot.paths import bundled_dir
from patrolbot.telemetry.records import STREAMS, schema_for_stream

SHIPPED = bundled_dir() / "foxglove" / "patrolbot.json"
SHIPPED_LIVE = bundled_dir() / "foxglove" / "patrolbot-live.json"


def test_the_shipped_files_are_the_generated_layouts():
    assert SHIPPED.read_text(encoding="utf-8") == dumps(layout(DEFAULT_ROBOT))
    assert SHIPPED_LIVE.read_text(encoding="utf-8") == dumps(layout(DEFAULT_ROBOT, follow_s=LIVE_FOLLOW_S))


@pytest.mark.slow
def test_the_command_writes_it(tmp_path):
    out = tmp_path / "l.json"
    p = subprocess.run([sys.executable, "-m", "patrolbot", "foxglove-layout", "--out", str(out)],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and out.read_text(encoding="utf-8") == SHIPPED.read_text(encoding="utf-8")
    p = subprocess.run([sys.executable, "-m", "patrolbot", "foxglove-layout", "--robot", "pb-1"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and json.loads(p.stdout) == layout("pb-1")
    p = subprocess.run([sys.executable, "-m", "patrolbot", "foxglove-layout", "--follow", "30"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and p.stdout == SHIPPED_LIVE.read_text(encoding="utf-8")
    for bad in ("0", "-5", "inf"):
        p = subprocess.run([sys.executable, "-m", "patrolbot", "foxglove-layout", "--follow", bad],
                           capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "> 0 s" in p.stderr, bad
    p = subprocess.run([sys.executable, "-m", "patrolbot", "foxglove-layout", "--robot", "PB/1"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr
    p = subprocess.run([sys.executable, "-m", "patrolbot", "foxglove-layout", "--out",
                        str(tmp_path / "no/x")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 74 and len(p.stderr.strip().splitlines()) == 1


def test_exported_format_tree_and_known_streams():
    doc = layout("emu0001")
    assert set(doc) == {"configById", "globalVariables", "userNodes", "playbackConfig", "layout"}

    def leaves(n):
        return [n] if isinstance(n, str) else leaves(n["first"]) + leaves(n["second"])

    ids = leaves(doc["layout"])
    assert sorted(ids) == sorted(doc["configById"]) and len(set(ids)) == len(ids)
    reads = layout_reads(doc)
    for topic in reads:
        stream = topic.split("/", 2)[2]
        assert stream in STREAMS, topic
    # the panels: 3D scene, xe/ye/θe, v and ω desired/commanded/measured, surfaces, battery and
    # link health, the run (its progress and errors so far, then its result)
    streams = {t.split("/", 2)[2] for t in reads}
    assert {"viz/reference_path", "viz/actual_path", "viz/robot", "viz/reference_point", "viz/truth",
            "control/error", "control/reference", "control/command", "state/odom", "control/surfaces",
            "state/battery", "state/link", "control/trajectory"} <= streams
    assert reads["patrolbot/emu0001/control/error"] == {("xe",), ("ye",), ("theta_e",)}


def test_message_paths_quote_topics_with_other_characters():
    assert message_path("patrolbot/pb1/control/error", "xe") == "patrolbot/pb1/control/error.xe"
    assert message_path("patrolbot/pb-1/control/error", "xe") == '"patrolbot/pb-1/control/error".xe'
    assert split_path('"patrolbot/pb-1/state/link".counters.sip_rate_hz') == (
        "patrolbot/pb-1/state/link", ["counters", "sip_rate_hz"])
    assert set(layout_reads(layout("pb-1"))) == {t.replace("emu0001", "pb-1") for t in layout_reads(layout())}


@pytest.mark.parametrize("follow_s", [None, LIVE_FOLLOW_S])
def test_keys_are_those_of_lichtblicks_panel_configs(follow_s):
    """Plot: PlotConfig/PlotPath (Plot/utils/config.ts); 3D: FrameAxes' transform settings and
    LayerSettingsPose (ThreeDeeRender/renderables); the panel title under both of its keys."""
    doc = layout("emu0001", follow_s=follow_s)
    for pid, cfg in doc["configById"].items():
        assert cfg["foxglovePanelTitle"] == cfg["lichtblickPanelTitle"], pid
        if pid.startswith("Plot!"):
            assert set(cfg) <= viewer.PLOT_CONFIG_KEYS | viewer.TITLE_KEYS, pid
            assert cfg["xAxisVal"] in viewer.PLOT_X_AXIS and cfg["legendDisplay"] in viewer.PLOT_LEGEND
            for s in cfg["paths"]:
                assert set(s) <= viewer.PLOT_PATH_KEYS, pid
                assert s["timestampMethod"] in viewer.TIMESTAMP_METHODS, pid
    for pid in ("3D!scene", "3D!map"):
        scene = doc["configById"][pid]
        # axisSize is the Foxglove app's spelling of Lichtblick's axisScale (both kept)
        assert set(scene["scene"]["transforms"]) <= viewer.TRANSFORM_KEYS | {"axisSize"}
        assert "axisScale" in scene["scene"]["transforms"], pid
        for topic, tcfg in scene["topics"].items():
            schema = schema_for_stream(topic.split("/", 2)[2])
            if schema == "foxglove.PoseInFrame":
                assert set(tcfg) <= viewer.POSE_TOPIC_KEYS and tcfg["type"] in viewer.POSE_TYPES, topic
                assert len(tcfg["arrowScale"]) == 3
            elif schema == "foxglove.PointCloud":
                assert set(tcfg) <= viewer.POINT_TOPIC_KEYS, topic
                assert tcfg["pointShape"] in viewer.POINT_SHAPES and tcfg["colorMode"] in viewer.COLOR_MODES
                assert tcfg.get("colorMap", "turbo") in viewer.COLOR_MAPS, topic


def test_the_plots_draw_on_a_log_file_and_the_live_layout_says_it_is_for_live():
    """PlotCoordinator: with `followingViewWidth` the x-axis is the window ending at the current
    time, recomputed only when the panel re-renders; a file (a fixed range) does not re-render it
    in Lichtblick 1.28.1, so every plot stayed empty. Without it (and without fixed min/max x) the
    x-axis is the data's range, on a file as live."""
    for pid, cfg in layout()["configById"].items():
        if pid.startswith("Plot!"):
            assert not {"followingViewWidth", "minXValue", "maxXValue"} & set(cfg), pid
            assert cfg["xAxisVal"] == "timestamp"
    live = layout(follow_s=LIVE_FOLLOW_S)["configById"]
    plots = [cfg for pid, cfg in live.items() if pid.startswith("Plot!")]
    assert plots and all(cfg["followingViewWidth"] == LIVE_FOLLOW_S for cfg in plots)
    assert "live" in SHIPPED_LIVE.name and "live" not in SHIPPED.name
    with pytest.raises(ValueError):
        layout(follow_s=0)


def test_keys_are_spelled_as_the_sdk_layout_model_spells_them():
    """foxglove.layouts (SDK 0.30.3, model 0.62) emits panel configs with the keys a configById entry
    uses; a key it lacks must be one Lichtblick's source names (helpers_viewer)."""
    require("foxglove")
    import foxglove.layouts as fl

    def keys(cls):
        obj = cls.__new__(cls)
        for f in dataclasses.fields(cls):
            setattr(obj, f.name, None)
        return set(obj._to_dict())

    title = viewer.TITLE_KEYS  # what exported layouts carry
    doc = layout()
    for pid, cfg in doc["configById"].items():
        kind = pid.split("!")[0]
        if kind == "Plot":
            assert set(cfg) <= keys(fl.PlotConfig) | title, pid
            for s in cfg["paths"]:
                assert set(s) <= keys(fl.PlotSeries), pid
        elif kind == "RawMessages":
            assert set(cfg) <= keys(fl.RawMessagesConfig) | title, pid
        elif kind == "3D":
            assert set(cfg) <= keys(fl.ThreeDeeConfig) | title
            assert set(cfg["cameraState"]) <= keys(fl.ThreeDeeCameraState)
            assert set(cfg["scene"]) <= keys(fl.BaseRendererSceneSettings)
            assert set(cfg["scene"]["transforms"]) <= keys(fl.BaseRendererTransforms) | viewer.TRANSFORM_KEYS
            assert set(cfg["layers"]["grid"]) <= keys(fl.BaseRendererGridLayerSettings)
            per_schema = {"foxglove.PosesInFrame": fl.BaseRendererPosesTopicSettings,
                          "foxglove.PoseInFrame": fl.BaseRendererPoseTopicSettings,
                          "foxglove.SceneUpdate": fl.BaseRendererSceneUpdateTopicSettings,
                          "foxglove.PointCloud": fl.BaseRendererPointCloudTopicSettings}
            for topic, tcfg in cfg["topics"].items():
                cls = per_schema[schema_for_stream(topic.split("/", 2)[2])]
                assert set(tcfg) <= keys(cls), topic
        else:
            raise AssertionError(pid)
