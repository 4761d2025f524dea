"""YAML loading and strict validation into frozen dataclasses.

Every failure is a ConfigError whose message names the file, the key and what was
expected, so the CLI can print it as one line.
"""

from __future__ import annotations

import copy
import dataclasses
import threading
import types
import typing
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import yaml

from .errors import ConfigError

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

T = TypeVar("T", bound="DataclassInstance")

# Parsed YAML by file text: a run loads the same few files again and again (every connect looks
# at every robot parameter file), and PyYAML's parser costs milliseconds per file. Keyed on the
# text itself, so an edited file is always parsed again; callers get a copy they may change.
_YAML_CACHE: dict[str, Any] = {}
_YAML_CACHE_MAX = 256
_YAML_LOCK = threading.Lock()


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML mapping; syntax errors name the file, line and column."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"{p}: file not found") from None
    except OSError as exc:
        raise ConfigError(f"{p}: cannot read ({exc.strerror})") from None
    with _YAML_LOCK:
        cached = _YAML_CACHE.get(text, _YAML_LOCK)
    if cached is not _YAML_LOCK:
        return copy.deepcopy(cached)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "?"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{p}: YAML syntax error at {where}: {problem}") from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: expected a mapping at the top level, got {type(data).__name__}")
    with _YAML_LOCK:
        if len(_YAML_CACHE) >= _YAML_CACHE_MAX:
            _YAML_CACHE.pop(next(iter(_YAML_CACHE)))
        _YAML_CACHE[text] = copy.deepcopy(data)
    return data


def parse_override(item: str) -> tuple[list[str], Any]:
    """`a.b.c=value` -> (['a','b','c'], YAML-parsed value)."""
    if "=" not in item:
        raise ConfigError(f"--set {item!r}: expected KEY=VALUE")
    key, _, raw = item.partition("=")
    key = key.strip()
    if not key:
        raise ConfigError(f"--set {item!r}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key.split("."), value


def apply_overrides(data: dict[str, Any], items: list[str] | None) -> dict[str, Any]:
    """Return a copy of `data` with each `a.b=value` override applied."""
    out = _deepcopy(data)
    for item in items or []:
        keys, value = parse_override(item)
        node = out
        for k in keys[:-1]:
            nxt = node.get(k)
            if not isinstance(nxt, dict):
                nxt = {}
                node[k] = nxt
            node = nxt
        node[keys[-1]] = value
    return out


def _deepcopy(d: Any) -> Any:
    if isinstance(d, dict):
        return {k: _deepcopy(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_deepcopy(v) for v in d]
    return d


def build(cls: type[T], data: Any, where: str) -> T:
    """Build dataclass `cls` from a mapping, strictly.

    `where` prefixes messages (e.g. "configs/robots/patrolbot.yaml"). Field metadata may
    carry `min`, `max`, `gt`, `lt` and `choices` bounds, and `doc` for error text.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping, got {_tname(data)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = [k for k in data if k not in fields]
    if unknown:
        raise ConfigError(
            f"{where}: unknown key {unknown[0]!r} (known keys: {', '.join(sorted(fields))})"
        )
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        key_where = f"{where}: {name}" if ":" not in where else f"{where}.{name}"
        if name not in data:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise ConfigError(f"{key_where}: required key is missing")
            continue
        value = _convert(hints[name], data[name], key_where)
        _check_bounds(f, value, key_where)
        kwargs[name] = value
    try:
        return cls(**kwargs)
    except (ValueError, TypeError) as exc:  # __post_init__ checks
        raise ConfigError(f"{where}: {exc}") from None


def _tname(v: Any) -> str:
    return "null" if v is None else type(v).__name__


def _convert(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if tp is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(a, value, where)
            except ConfigError as exc:
                errors.append(str(exc))
        raise ConfigError(errors[0] if errors else f"{where}: invalid value")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return build(tp, value, where)
    if origin is typing.Literal:
        if value not in args:
            raise ConfigError(f"{where}: expected one of {', '.join(map(repr, args))}, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {_tname(value)} {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: expected an integer, got {_tname(value)} {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: expected a number, got {_tname(value)} {value!r}")
        v = float(value)
        if v != v or v in (float("inf"), float("-inf")):
            raise ConfigError(f"{where}: expected a finite number, got {value!r}")
        return v
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: expected a string, got {_tname(value)} {value!r}")
        return value
    if origin in (list, tuple):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected a list, got {_tname(value)} {value!r}")
        if origin is tuple and args and args[-1] is not Ellipsis:
            if len(value) != len(args):
                raise ConfigError(f"{where}: expected a list of {len(args)} items, got {len(value)}")
            return tuple(_convert(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value)))
        inner = args[0] if args else Any
        items = [_convert(inner, v, f"{where}[{i}]") for i, v in enumerate(value)]
        return tuple(items) if origin is tuple else items
    if origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {_tname(value)}")
        vt = args[1] if len(args) == 2 else Any
        return {str(k): _convert(vt, v, f"{where}.{k}") for k, v in value.items()}
    return value


def _check_bounds(f: dataclasses.Field, value: Any, where: str) -> None:
    md = f.metadata
    if value is None or not md:
        return
    vals = value if isinstance(value, (list, tuple)) else [value]
    for v in vals:
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        unit = f" {md['unit']}" if "unit" in md else ""
        if "min" in md and v < md["min"]:
            raise ConfigError(f"{where}: {v}{unit} is below the minimum {md['min']}{unit}")
        if "max" in md and v > md["max"]:
            raise ConfigError(f"{where}: {v}{unit} is above the maximum {md['max']}{unit}")
        if "gt" in md and not v > md["gt"]:
            raise ConfigError(f"{where}: {v}{unit} must be greater than {md['gt']}{unit}")
    if "choices" in md and value not in md["choices"]:
        raise ConfigError(f"{where}: expected one of {', '.join(map(str, md['choices']))}, got {value!r}")


def bounded(default: Any, *, doc: str = "", **bounds: Any) -> Any:
    """A dataclass field with a default and validation bounds (min/max/gt/unit/choices)."""
    md = dict(bounds)
    if doc:
        md["doc"] = doc
    if isinstance(default, (list, dict)):
        return dataclasses.field(default_factory=lambda: _deepcopy(default), metadata=md)
    return dataclasses.field(default=default, metadata=md)


def load(cls: type[T], path: str | Path, overrides: list[str] | None = None, section: str | None = None) -> T:
    """Load a YAML file (optionally one top-level section), apply overrides, build `cls`."""
    data = apply_overrides(load_yaml(path), overrides)
    where = str(path)
    if section is not None:
        if section not in data:
            raise ConfigError(f"{path}: missing section {section!r}")
        data = data[section]
        where = f"{path}: {section}"
    return build(cls, data, where)
