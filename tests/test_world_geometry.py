"""The spatial index and the sonar: the grid finds exactly what a loop over every item finds, and the
single-ray sonar reads the geometry to the millimetre (the figures measured on the independent ARCOS
simulator, AMRISim, with PatrolBot's transducers: world-notes section 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from patrolbot.errors import ConfigError
from patrolbot.world import Box, Pose, SonarLayout, World, make_map, sonar_ranges
from patrolbot.world.grid import KIND_BOX, KIND_LINE, KIND_POINT

# PatrolBot's transducers (AMRISim PioneerRobotModels.world.inc, patrolbot-sh; ARIA's patrolbot-sh.p
# SonarUnit lines give the same layout in mm)
PATROLBOT_SONAR = [(0.083, 0.229, 90), (0.169, 0.202, 55), (0.232, 0.134, 30), (0.263, 0.046, 10),
                   (0.263, -0.046, -10), (0.232, -0.134, -30), (0.169, -0.202, -55), (0.083, -0.229, -90),
                   (-0.083, -0.229, -90), (-0.169, -0.202, -125), (-0.232, -0.134, -150),
                   (-0.263, -0.046, -170), (-0.263, 0.046, 170), (-0.232, 0.134, 150), (-0.169, 0.202, 125),
                   (-0.083, 0.229, 90)]
LAYOUT = SonarLayout.from_degrees(PATROLBOT_SONAR)
ROOM = [(-3, -3, 3, -3), (3, -3, 3, 3), (3, 3, -3, 3), (-3, 3, -3, -3)]


def reference_ray(ox, oy, dx, dy, segments, points, r, max_range):
    """A plain loop over every segment and point, written independently of the library."""
    best = max_range
    for x1, y1, x2, y2 in segments:
        ex, ey = x2 - x1, y2 - y1
        den = dx * ey - dy * ex
        if abs(den) < 1e-12:
            continue
        t = ((x1 - ox) * ey - (y1 - oy) * ex) / den
        u = ((x1 - ox) * dy - (y1 - oy) * dx) / den
        if t >= 0 and 0 <= u <= 1:
            best = min(best, t)
    for px, py in points:
        fx, fy = ox - px, oy - py
        b = fx * dx + fy * dy
        c = fx * fx + fy * fy - r * r
        if c <= 0:
            best = 0.0
            continue
        disc = b * b - c
        if disc >= 0 and -b - math.sqrt(disc) >= 0:
            best = min(best, -b - math.sqrt(disc))
    return best


def test_the_measured_figures_of_the_independent_simulator():
    # robot at the origin, heading 0, a wall x = 1.5 m from y = -1..1, the room's walls at +-3 m
    w = World(make_map(lines=[(1.5, -1, 1.5, 1), *ROOM]))
    r = sonar_ranges(w, Pose(0, 0, 0), LAYOUT)
    assert r[3] == pytest.approx(1.256, abs=0.0005) and r[4] == pytest.approx(1.256, abs=0.0005)
    assert r[2] == pytest.approx(1.464, abs=0.0005)
    assert r[3] == pytest.approx((1.5 - 0.263) / math.cos(math.radians(10)), abs=1e-9)
    assert r[2] == pytest.approx((1.5 - 0.232) / math.cos(math.radians(30)), abs=1e-9)
    # the side transducers see the room's walls: 3 - 0.229 m
    assert r[0] == pytest.approx(2.771, abs=1e-9) and r[7] == pytest.approx(2.771, abs=1e-9)
    # nothing within 5 m reads 5.0; closer than 0.1 m reads 0.1
    open_map = World(make_map(lines=[(1.5, -1, 1.5, 1)]))
    r = sonar_ranges(open_map, Pose(0, 0, 0), LAYOUT)
    assert (r[[0, 7, 8, 9, 10, 11, 12, 13, 14, 15]] == 5.0).all() and r[3] < 5.0
    near = World(make_map(lines=[(0.3, -1, 0.3, 1)]))
    assert sonar_ranges(near, Pose(0, 0, 0), LAYOUT)[3] == 0.1


@pytest.mark.parametrize("pose", [Pose(0, 0, 0), Pose(1.2, -0.7, 0.3), Pose(-2.0, 2.1, 2.5),
                                  Pose(0.4, 0.4, -1.9), Pose(2.5, -1.5, math.pi / 4), Pose(0, 0, 1.5708)])
def test_every_transducer_reads_the_hand_computed_geometry_to_the_millimetre(pose):
    # a room of known walls, x = +-3 and y = -2, +2.5: the range along a ray to an axis-aligned wall
    walls = [(-3, -2, 3, -2), (3, -2, 3, 2.5), (3, 2.5, -3, 2.5), (-3, 2.5, -3, -2)]
    r = sonar_ranges(World(make_map(lines=walls)), pose, LAYOUT, max_range=10.0)
    for i, (tx, ty, th) in enumerate(PATROLBOT_SONAR):
        c, s = math.cos(pose.theta), math.sin(pose.theta)
        ox, oy = pose.x + c * tx - s * ty, pose.y + s * tx + c * ty
        h = pose.theta + math.radians(th)
        dx, dy = math.cos(h), math.sin(h)
        cands = [(3 - ox) / dx if dx > 1e-12 else math.inf, (-3 - ox) / dx if dx < -1e-12 else math.inf,
                 (2.5 - oy) / dy if dy > 1e-12 else math.inf, (-2 - oy) / dy if dy < -1e-12 else math.inf]
        expect = min(max(min(cands), 0.1), 10.0)
        assert abs(r[i] - expect) < 0.001, (i, r[i], expect)
        assert r[i] == pytest.approx(expect, abs=1e-9)


def test_noise_is_uniform_within_its_bound_and_leaves_no_echo_alone():
    w = World(make_map(lines=[(1.5, -1, 1.5, 1)]))
    clean = sonar_ranges(w, Pose(0, 0, 0), LAYOUT)
    rng = np.random.default_rng(4)
    noisy = np.array([sonar_ranges(w, Pose(0, 0, 0), LAYOUT, noise_m=0.0005, rng=rng) for _ in range(200)])
    assert (np.abs(noisy - clean) <= 0.0005 + 1e-12).all() and noisy[:, 3].std() > 0.0001
    assert (noisy[:, clean == 5.0] == 5.0).all()


def random_world(seed: int, n_seg: int, n_pts: int, radius: float = 0.02) -> tuple[World, World, np.ndarray,
                                                                                   np.ndarray]:
    rng = np.random.default_rng(seed)
    a = rng.uniform(-6, 6, (n_seg, 2))
    b = a + rng.normal(0, 1.5, (n_seg, 2))
    segs = np.hstack([a, b])
    segs[:4] = [(-5, -5, 5, -5), (0.5, 0.5, 0.5, 0.5), (-2, 1, 2, 1), (1, -4, 1, 4)]  # long, degenerate, axis
    pts = rng.uniform(-6, 6, (n_pts, 2))
    boxes = (Box.from_corners(2, 2, 3, 2.5, 0.4), Box.from_corners(-4, -1, -3.5, 1))
    m = make_map(lines=segs, points=pts, boxes=boxes, resolution_m=2 * radius)
    return World(m, cell_m=0.4), World(m, indexed=False), segs, pts


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000))
def test_the_index_finds_exactly_what_a_loop_over_every_item_finds(seed):
    w, brute, segs, pts = random_world(seed, 40, 300)
    rng = np.random.default_rng(seed + 1)
    n = 200
    ox, oy = rng.uniform(-8, 8, n), rng.uniform(-8, 8, n)
    h = rng.uniform(-math.pi, math.pi, n)
    h[:20] = np.arange(20) * math.pi / 4  # along the grid's axes and diagonals, the awkward cases
    ox[:5] = pts[:5, 0]  # from inside a point's disc
    oy[:5] = pts[:5, 1]
    dx, dy = np.cos(h), np.sin(h)
    got = w.raycast(ox, oy, dx, dy, 5.0).distance
    same = brute.raycast(ox, oy, dx, dy, 5.0).distance
    all_segs = np.vstack([segs, np.array([s for b in w.map.boxes for s in b.segments()])])
    ref = np.array([reference_ray(ox[i], oy[i], dx[i], dy[i], all_segs, pts, 0.02, 5.0) for i in range(n)])
    assert got == pytest.approx(ref, abs=1e-9) and same == pytest.approx(ref, abs=1e-9)
    assert (got[:5] == 0.0).all()


def test_raycast_detail_names_what_was_hit_and_its_normal():
    m = make_map(lines=[(2, -1, 2, 1)], points=[(0, 2)], boxes=(Box.from_corners(-3, -1, -2, 1),),
                 resolution_m=0.2)
    w = World(m)
    hits = w.raycast(np.zeros(4), np.zeros(4), np.array([1.0, 0, -1, 0]), np.array([0.0, 1, 0, -1]), 5.0,
                     detail=True)
    assert hits.distance.tolist() == pytest.approx([2.0, 1.9, 2.0, 5.0])
    assert hits.kind.tolist() == [KIND_LINE, KIND_POINT, KIND_BOX, -1]
    assert hits.normal == pytest.approx(np.array([[-1, 0], [0, -1], [1, 0], [0, 0]]))


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000), st.floats(-7, 7), st.floats(-7, 7), st.floats(0.01, 3), st.floats(0.01, 3))
def test_a_region_query_returns_every_item_in_the_region(seed, x, y, wx, wy):
    w, _, segs, pts = random_world(seed, 30, 200)
    got_s, got_p = w.query(x, y, x + wx, y + wy)
    inside_p = {i for i, (px, py) in enumerate(pts) if x <= px <= x + wx and y <= py <= y + wy}
    assert inside_p <= set(got_p.tolist())
    for i, (x1, y1, x2, y2) in enumerate(w.segments):  # a segment sample inside the region: found
        u = np.linspace(0, 1, 50)
        sx, sy = x1 + u * (x2 - x1), y1 + u * (y2 - y1)
        if ((sx >= x) & (sx <= x + wx) & (sy >= y) & (sy <= y + wy)).any():
            assert i in set(got_s.tolist())


def test_a_huge_sparse_map_gets_bigger_cells_not_a_huge_grid():
    w = World(make_map(lines=[(0, 0, 1, 0), (90_000, 90_000, 90_001, 90_000)]))
    assert w.ncells <= 4_100_000 and w.cell > 40
    r = w.raycast(np.array([0.5]), np.array([-1.0]), np.array([0.0]), np.array([1.0]), 5.0).distance
    assert r[0] == pytest.approx(1.0)


def test_an_empty_map_reads_max_range():
    assert (sonar_ranges(World(make_map()), Pose(0, 0, 0), LAYOUT) == 5.0).all()


def test_a_bad_sonar_layout_is_a_config_error():
    with pytest.raises(ConfigError, match="transducer 1: expected"):
        SonarLayout.from_degrees([(0, 0, 0), (0, 0)], "robots/x.yaml: sonar")
    with pytest.raises(ConfigError, match="not on a robot"):
        SonarLayout.from_degrees([(263, 46, 10)])  # millimetres


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 10_000))
def test_free_radius_never_promises_more_room_than_there_is(seed):
    w, _, _, pts = random_world(seed, 12, 40)
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-9, 9, (400, 2))
    seen_room = False
    for x, y in xy:
        free = w.free_radius(float(x), float(y))
        s = w.segments
        ex, ey = s[:, 2] - s[:, 0], s[:, 3] - s[:, 1]
        u = np.clip(((x - s[:, 0]) * ex + (y - s[:, 1]) * ey) / np.maximum(ex * ex + ey * ey, 1e-18), 0, 1)
        d_seg = np.hypot(x - s[:, 0] - u * ex, y - s[:, 1] - u * ey).min()
        d_pt = (np.hypot(x - pts[:, 0], y - pts[:, 1]) - w.point_radius).min()
        assert free <= max(min(d_seg, d_pt), 0.0) + 1e-12, (x, y, free, d_seg, d_pt)
        seen_room |= free > 0
    assert seen_room  # an open stretch of the map gets a radius: the shortcut is used
    assert w.free_radius(1e6, 1e6) == 0.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_rays_from_just_outside_the_grid_find_what_a_loop_finds(seed):
    """Origins a fraction of a cell (and more) left of and below the grid, rays going in and along
    its edges: the cells they sample are the grid's, never one short."""
    w, _, segs, pts = random_world(seed, 40, 300)
    rng = np.random.default_rng(seed)
    frac = np.array([0.01, 0.5, 0.99, 1.0, 1.5, 3.0])
    n = 120
    f = rng.choice(frac, n)
    left = rng.random(n) < 0.5
    ox = np.where(left, w.x0 - f * w.cell, rng.uniform(w.x0, w.x0 + w.nx * w.cell, n))
    oy = np.where(left, rng.uniform(w.y0, w.y0 + w.ny * w.cell, n), w.y0 - f * w.cell)
    h = rng.uniform(-math.pi / 2, math.pi / 2, n)
    h = np.where(left, h, h + math.pi / 2)  # into the grid
    h[:8] = [0.0, math.pi / 2, math.pi / 4, -math.pi / 4, 0.0, math.pi / 2, 3 * math.pi / 4, math.pi / 4]
    dx, dy = np.cos(h), np.sin(h)
    got = w.raycast(ox, oy, dx, dy, 5.0).distance
    all_segs = np.vstack([segs, np.array([s for b in w.map.boxes for s in b.segments()])])
    ref = np.array([reference_ray(ox[i], oy[i], dx[i], dy[i], all_segs, pts, 0.02, 5.0) for i in range(n)])
    assert got == pytest.approx(ref, abs=1e-9)
