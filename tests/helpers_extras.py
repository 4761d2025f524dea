"""Tests that need an optional extra skip, with a reason that names it, when it is not installed,
so that `pip install -e '.[test]'` alone runs everything else.

    from helpers_extras import needs, require
    require("ros2")            # at the top of a module that needs the extra throughout,
                               # or first thing in a test (the extra is imported only then)
    @needs("plots")            # on one test (the extra is imported at collection)
"""

from __future__ import annotations

import functools
import importlib
import sys
from pathlib import Path

import pytest

# extra (pyproject.toml [project.optional-dependencies]) -> the modules it brings
EXTRAS: dict[str, tuple[str, ...]] = {
    "foxglove": ("foxglove",),
    "ros2": ("rosbags", "xxhash"),
    "dask": ("distributed",),
    "plots": ("matplotlib",),
    "fast": ("numba",),
}


@functools.cache
def missing(extra: str) -> tuple[str, ...]:
    """The modules of `extra` that do not import (absent, or installed but broken)."""
    out = []
    for name in EXTRAS[extra]:
        try:
            importlib.import_module(name)
        except ImportError:
            out.append(name)
    return tuple(out)


def reason(extra: str) -> str:
    return (f"needs the {extra} extra ({', '.join(missing(extra))} not installed): "
            f"pip install -e '.[{extra}]'")


def require(extra: str) -> None:
    """Skip the module (called at its top) or the test (called in it) when `extra` is not installed.
    The reason names the test module: pytest reports a module-level skip where it was raised."""
    if missing(extra):
        frame = sys._getframe(1)
        while frame.f_back is not None and not Path(frame.f_code.co_filename).name.startswith("test_"):
            frame = frame.f_back
        pytest.skip(f"{Path(frame.f_code.co_filename).name}: {reason(extra)}", allow_module_level=True)


def needs(extra: str) -> pytest.MarkDecorator:
    """A mark that skips one test when `extra` is not installed."""
    gone = bool(missing(extra))
    return pytest.mark.skipif(gone, reason=reason(extra) if gone else "")
