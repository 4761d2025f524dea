"""Where the bundled configuration lives."""

from __future__ import annotations

import os
from pathlib import Path

from .errors import ConfigError


def configs_dir() -> Path:
    """The `configs/` folder: $PATROLBOT_CONFIGS if set, else the one beside the packages."""
    env = os.environ.get("PATROLBOT_CONFIGS")
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent / "configs"


def resolve_config(kind: str, name_or_path: str | os.PathLike[str]) -> Path:
    """A config file given as a path, or as a bare name under `configs/<kind>/NAME.yaml`."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml", ".json5", ".json") or p.is_file() or os.sep in str(name_or_path):
        if not p.exists():
            raise ConfigError(f"{p}: file not found")
        return p
    candidate = configs_dir() / kind / f"{name_or_path}.yaml"
    if not candidate.exists():
        known = sorted(q.stem for q in (configs_dir() / kind).glob("*.yaml"))
        names = {"trajectories": "trajectory", "sim": "scenario", "robots": "robot"}
        singular = names.get(kind, kind.rstrip("s"))
        raise ConfigError(
            f"unknown {singular} {str(name_or_path)!r}: known names are {', '.join(known) or 'none'}"
        )
    return candidate
