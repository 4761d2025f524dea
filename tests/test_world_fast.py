"""The compiled single-ray cast (patrolbot.world.fast, the `fast` extra) against the numpy one.

Both must give the same distances bit for bit: every sonar reading, buried transducer and stop
position in the emulator goes through one or the other, and which one runs depends only on whether
numba is installed. Without numba these tests skip (the test-only CI job runs them so); the numpy
path is what every other world test exercises there.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers_extras import needs

from patrolbot.world import World, load_map
from patrolbot.world import fast as fast_mod

MAPS = Path(__file__).resolve().parents[1] / "configs" / "maps"

# numba missing: the extra's usual reason; installed but switched off (PATROLBOT_NUMBA=0): that
needs_numba = needs("fast") if not fast_mod.available() and fast_mod.why_not().startswith("numba is not") \
    else pytest.mark.skipif(not fast_mod.available(), reason=f"compiled world off: {fast_mod.why_not()}")


def _rays(bounds: tuple[float, float, float, float], n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = bounds
    a = rng.uniform(-math.pi, math.pi, n)
    # origins inside and a metre outside the map (the grid's margin and beyond), some on axes
    ox, oy = rng.uniform(x0 - 1.0, x1 + 1.0, n), rng.uniform(y0 - 1.0, y1 + 1.0, n)
    a[: n // 10] = rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2], n // 10)
    return np.column_stack((ox, oy, np.cos(a), np.sin(a)))


@needs_numba
@pytest.mark.parametrize("name", ["room", "corridor", "office", "building"])
def test_compiled_cast_equals_numpy_bit_for_bit(name: str) -> None:
    if name == "building":
        from patrolbot.bench.world import scanned_building

        wm = scanned_building(seed=2, n_lines=200, n_points=15_000)
    else:
        wm = load_map(MAPS / f"{name}.map")
    fast, slow = World(wm), World(wm, compiled=False)
    assert fast.compiled and not slow.compiled
    bounds = wm.bounds()
    assert bounds is not None
    rays = _rays(bounds, 4000, seed=len(name))
    for max_range in (5.0, 0.3, 12.0):
        a, b = fast.cast(rays, max_range).distance, slow.cast(rays, max_range).distance
        assert a.dtype == b.dtype and a.shape == b.shape
        assert np.array_equal(a, b), (name, max_range, np.flatnonzero(a != b)[:5])
        hits = a < max_range
        assert 0 < hits.sum() < len(a)  # the rays both hit things and miss: the test is not vacuous


@needs_numba
def test_compiled_cast_with_detail_still_reports_kind_and_normal() -> None:
    wm = load_map(MAPS / "room.map")
    w = World(wm)
    rays = _rays(wm.bounds(), 200, seed=5)  # type: ignore[arg-type]
    plain, detail = w.cast(rays, 5.0), w.cast(rays, 5.0, detail=True)
    assert np.array_equal(plain.distance, detail.distance)
    assert len(detail.kind) == len(rays) and len(plain.kind) == 0


def test_compiled_world_asked_for_without_numba_is_one_clear_error() -> None:
    """PATROLBOT_NUMBA=0 switches the compiled path off; asking for it then names why."""
    code = ("from patrolbot.world import World, load_map\nfrom patrolbot.errors import ConfigError\n"
            f"wm = load_map({str(MAPS / 'room.map')!r})\n"
            "assert not World(wm).compiled\n"
            "try:\n    World(wm, compiled=True)\nexcept ConfigError as e:\n    print(e)\n")
    env = {**os.environ, "PATROLBOT_NUMBA": "0"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "the compiled world is not available: PATROLBOT_NUMBA=0"


@needs_numba
def test_a_world_built_for_a_path_check_does_not_load_numba():
    """A run's preflight builds a world and only checks the path: numba (half a second to import)
    is loaded at the first cast, or when an emulator asks `compiled` at start-up, not before."""
    code = ("import sys\nfrom patrolbot.world import World, load_map, path_clearance, Body, Pose\n"
            f"w = World(load_map({str(MAPS / 'room.map')!r}))\n"
            "body = Body.rectangle(0.3, 0.2, 0.25)\n"
            "path_clearance(w, body, [Pose(0.0, 0.0, 0.0), Pose(0.5, 0.0, 0.0)], 0.1)\n"
            "print('numba' in sys.modules)\n"
            "print(w.compiled, 'numba' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "True", "True"]
