"""What the open-source Foxglove-compatible viewer Lichtblick accepts, as read from its source.

We cannot run Lichtblick in the tests (building it from source needs its sources and a browser),
so these helpers implement the rules its code states, and the tests check every schema and the
layout against them. Sources (repository lichtblick-suite/lichtblick, read with the search tool):

- `packages/mcap-support/src/parseJsonSchema.ts` at d99b4751a1edbe64b76cbd2290233c2ecabf1fe3 and
  3845f41691c1ba03e1c01f60a5c71182e065d118 (the same rules; the file is Foxglove Studio's
  `parseJsonSchema`, inherited), and a later copy (fork mrkbac/lichtblick at 76904978...) that
  also tolerates an object without `properties` (`schema.properties ?? {}`) and maps integers to
  int32/uint32. `parseChannel.ts` (055383803a...) calls it for every `json` channel whose schema
  encoding is `jsonschema` and whose schema is not empty; a throw rejects the channel
  ("Failed to parse channel schema on <topic>: <message>").
- `packages/suite-base/src/panels/Plot/utils/config.ts` (6173e467...): the Plot panel's config.
- `packages/suite-base/src/panels/Plot/PlotCoordinator.ts` (067c2df9...): `followingViewWidth`.
- `packages/suite-base/src/panels/ThreeDeeRender/renderables/FrameAxes.ts` (00a90217...) and
  `Poses.ts` (1452d4cb...): the 3D panel's transform and pose settings.

`json_schema_problems(schema, name)` walks a schema as `addFieldsRecursive` does and returns the
messages it would throw, in the order it meets them: the first one is what the viewer shows.
"""

from __future__ import annotations

import json
import re
from typing import Any

_INDEX_KEY = re.compile(r"^(0|[1-9][0-9]*)$")  # JS objects iterate array-index keys first, ascending


def _js_stringify(value: Any) -> str:
    """JSON.stringify(value) as the messages print it (undefined prints as `undefined`)."""
    return "undefined" if value is _UNDEFINED else json.dumps(value, separators=(",", ":"))


class _Undefined:
    pass


_UNDEFINED: Any = _Undefined()


def _get(obj: Any, key: str) -> Any:
    return obj.get(key, _UNDEFINED) if isinstance(obj, dict) else _UNDEFINED


def _entries(props: dict[str, Any]) -> list[tuple[str, Any]]:
    """Object.entries order: integer-like keys ascending, then the others as written."""
    index = sorted((k for k in props if _INDEX_KEY.match(k) and int(k) < 2**32 - 1), key=int)
    return [(k, props[k]) for k in index] + [(k, v) for k, v in props.items() if k not in index]


def json_schema_problems(schema: Any, name: str, *, require_properties: bool = True) -> list[str]:
    """What Lichtblick's parseJsonSchema throws for `schema` (empty: the viewer takes it).

    The reader stops at its first throw; this goes on (skipping the faulty field) to list all.
    `require_properties`: an object with no `properties` is refused, as by the releases whose
    reader calls Object.entries(schema.properties) unguarded (TypeError); later ones accept it.
    """
    problems: list[str] = []
    _object(schema, name, [], problems, require_properties)
    return problems


def _object(schema: Any, type_name: str, key_path: list[str], problems: list[str], strict: bool) -> None:
    kind = _get(schema, "type")
    if kind != "object":
        problems.append(f'Expected "type": "object" for schema {type_name}, got {_js_stringify(kind)}')
        return
    props = _get(schema, "properties")
    if props is _UNDEFINED or props is None:
        if strict:
            problems.append(f"{type_name}: no properties (Cannot convert undefined or null to object)")
        return
    if not isinstance(props, dict):
        problems.append(f"{type_name}: properties is not an object")
        return
    for field_name, field in _entries(props):
        path = ".".join([*key_path, field_name])
        if not isinstance(field, dict):  # a boolean schema: no oneOf, no type
            problems.append(f"Unsupported type undefined for {path}")
            continue
        one_of = field.get("oneOf", _UNDEFINED)
        if isinstance(one_of, list):
            if not all(isinstance(a, dict) and _is_js_number(a.get("const", _UNDEFINED)) for a in one_of):
                problems.append(f"Unsupported type for {path}: oneOf alternatives must have number values")
            continue  # an enum of numeric constants (uint32)
        kind = field.get("type", _UNDEFINED)
        if kind in ("boolean", "number", "integer") and isinstance(kind, str):
            continue
        if kind == "string":
            enc = field.get("contentEncoding", _UNDEFINED)
            if enc is not _UNDEFINED and enc != "base64":
                problems.append(f"Unsupported contentEncoding {_js_stringify(enc)} in {path}")
        elif kind == "object":
            _object(field, f"{type_name}.{field_name}", [*key_path, field_name], problems, strict)
        elif kind == "array":
            _array(field, f"{type_name}.{field_name}", [*key_path, field_name], problems, strict)
        else:  # "null", a list of types, anyOf/allOf/$ref without a type, ...
            problems.append(f"Unsupported type {_js_stringify(kind)} for {path}")


def _array(field: dict[str, Any], type_name: str, key_path: list[str], problems: list[str],
           strict: bool) -> None:
    path = ".".join(key_path)
    items = field.get("items", _UNDEFINED)
    if not isinstance(items, dict):  # items missing: TypeError reading items.type
        problems.append(f"{path}: array without an items schema (Cannot read properties of undefined)")
        return
    kind = items.get("type", _UNDEFINED)
    if kind in ("boolean", "number", "integer") and isinstance(kind, str):
        return
    if kind == "string":
        enc = items.get("contentEncoding", _UNDEFINED)
        if enc is not _UNDEFINED and enc is not None:
            problems.append(f"Unsupported contentEncoding {_js_stringify(enc)} for array item {path}")
    elif kind == "object":
        _object(items, type_name, key_path, problems, strict)
    else:  # arrays of arrays, of enums (oneOf), of anything typeless
        problems.append(f"Unsupported type {_js_stringify(kind)} for array item {path}")


def _is_js_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


# ---- panel settings, as the viewer's config types spell them -----------------------------------

# Plot panel: PlotConfig and PlotPath in panels/Plot/utils/config.ts, PANEL_TITLE_CONFIG_KEY
# ("foxglovePanelTitle" in releases whose util/layout.ts says so; "lichtblickPanelTitle" later).
PLOT_CONFIG_KEYS = frozenset({
    "paths", "minXValue", "maxXValue", "minYValue", "maxYValue", "showLegend", "legendDisplay",
    "showPlotValuesInLegend", "showXAxisLabels", "showYAxisLabels", "isSynced", "xAxisVal", "xAxisPath",
    "followingViewWidth", "sidebarDimension", "showSidebar", "sidebarWidth", "xAxisLabel", "yAxisLabel"})
PLOT_PATH_KEYS = frozenset({"value", "enabled", "color", "label", "timestampMethod", "showLine", "lineSize"})
PLOT_X_AXIS = frozenset({"timestamp", "index", "custom", "currentCustom"})
PLOT_LEGEND = frozenset({"floating", "top", "left", "none"})
TIMESTAMP_METHODS = frozenset({"receiveTime", "headerStamp"})
TITLE_KEYS = frozenset({"foxglovePanelTitle", "lichtblickPanelTitle"})

# 3D panel: scene.transforms fields of FrameAxes.settingsNodes; LayerSettingsPose (+ BaseSettings)
TRANSFORM_KEYS = frozenset({"editable", "showLabel", "labelSize", "axisScale", "lineWidth", "lineColor",
                            "enablePreloading", "maxPreloadMessages"})
POSE_TOPIC_KEYS = frozenset({"visible", "frameLocked", "type", "axisScale", "arrowScale", "color",
                             "showCovariance", "covarianceColor"})
POSE_TYPES = frozenset({"axis", "arrow"})
# point clouds: LayerSettingsPointExtension (pointExtensionUtils.ts) = BaseSettings + ColorModeSettings
POINT_TOPIC_KEYS = frozenset({"visible", "frameLocked", "pointSize", "pointShape", "cubeSize", "decayTime",
                              "colorMode", "flatColor", "colorField", "gradient", "colorMap", "explicitAlpha",
                              "minValue", "maxValue"})
POINT_SHAPES = frozenset({"circle", "square", "cube"})
COLOR_MODES = frozenset({"flat", "gradient", "colormap", "rgb", "rgba", "rgba-fields"})
COLOR_MAPS = frozenset({"turbo", "rainbow"})


# ---- a log file, read as the viewer reads it ---------------------------------------------------

def mcap_viewer_problems(path: Any) -> tuple[dict[str, bytes], list[str]]:
    """({schema name: schema bytes}, problems) of an MCAP file: every JSON channel's schema as
    stored in the file, through the reader's rules, and every message validated against it."""
    import jsonschema
    from mcap.reader import make_reader

    schemas: dict[str, bytes] = {}
    problems: list[str] = []
    validators: dict[int, Any] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            if channel.message_encoding != "json":
                continue
            if schema is None or schema.encoding != "jsonschema":
                problems.append(f"{channel.topic}: JSON without a jsonschema schema")
                continue
            if schema.id not in validators:
                body = json.loads(schema.data)
                schemas[schema.name] = schema.data
                problems += [f"{channel.topic} ({schema.name}): {p}"
                             for p in json_schema_problems(body, schema.name)]
                jsonschema.Draft202012Validator.check_schema(body)
                validators[schema.id] = jsonschema.Draft202012Validator(body)
            for err in validators[schema.id].iter_errors(json.loads(message.data)):
                problems.append(f"{channel.topic} @ {message.log_time}: {err.message}")
                break
    return schemas, problems
