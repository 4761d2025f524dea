"""`world`: what sonar and collision cost one robot per 100 ms cycle on a map the size of a scanned building.

The map is generated (seeded): a 60 x 40 m floor of 5 m rooms with doors and desks, 500 wall
segments, and 60,000 scanned points along the walls (1 cm of scatter, on a 20 mm grid, as a laser
scan leaves them), written as a .map file and read back. The robot visits random places in the
rooms, and places 2..30 cm from a wall (the costly case); each cycle is one single-ray sonar
reading of its 16 transducers (PatrolBot's layout) and one collision check (`travel_limit` over the
cycle's 0.1 s, straight and turning in turn), timed as this thread's CPU time so that other work
on the machine does not count. The same calls on the same map run on the grid index and on a
brute-force world (one cell: every segment and point looked at), side by side, and for three cell
sizes beside the default (0.4 m). Also: the parse and index build times, the beam model, the contact
test at a wall.

And what it costs the emulator itself: one emulated PatrolBot (firmware, plant and SIP) driven through
its commands in the building, beside the same robot with no map, cycle by cycle: circles in the
rooms, and drives from 2..30 cm off a wall (into it, along it, pushing against it). The difference is
the world's real per-cycle cost: the SIP's 16 sonar readings and the contact guard in the plant.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from patrolbot.world import (
    BeamSonar,
    Body,
    Pose,
    SonarLayout,
    World,
    WorldMap,
    fast,
    format_map,
    make_map,
    nearest_obstacle,
    parse_map,
    path_clearance,
    sonar_ranges,
    touching,
    travel_limit,
)

from .common import md_table, percentile

TARGET_MS = 0.5
# PatrolBot's transducers (AMRISim PioneerRobotModels.world.inc, patrolbot-sh: x m, y m, heading deg)
PATROLBOT_SONAR = [
    (0.083, 0.229, 90),
    (0.169, 0.202, 55),
    (0.232, 0.134, 30),
    (0.263, 0.046, 10),
    (0.263, -0.046, -10),
    (0.232, -0.134, -30),
    (0.169, -0.202, -55),
    (0.083, -0.229, -90),
    (-0.083, -0.229, -90),
    (-0.169, -0.202, -125),
    (-0.232, -0.134, -150),
    (-0.263, -0.046, -170),
    (-0.263, 0.046, 170),
    (-0.232, 0.134, 150),
    (-0.169, 0.202, 125),
    (-0.083, 0.229, 90),
]
# its body as AMRISim simulates it: the model's octagon scaled by Stage to the model's size [0.521 0.435]
PATROLBOT_BODY = [
    (-0.1557, 0.2175),
    (0.1557, 0.2175),
    (0.2605, 0.1085),
    (0.2605, -0.1085),
    (0.1557, -0.2175),
    (-0.1557, -0.2175),
    (-0.2605, -0.1085),
    (-0.2605, 0.1085),
]


def scanned_building(seed: int = 1, n_lines: int = 500, n_points: int = 60_000) -> WorldMap:
    """A generated office floor: exactly n_lines wall segments and n_points scan points (seeded)."""
    rng = np.random.default_rng(seed)
    w, h, room = 60.0, 40.0, 5.0
    segs: list[tuple[float, float, float, float]] = [(0, 0, w, 0), (w, 0, w, h), (w, h, 0, h), (0, h, 0, 0)]

    def wall(x0: float, y0: float, x1: float, y1: float) -> None:  # a wall with a 0.9 m door in it
        if rng.random() < 0.8:
            u = rng.uniform(0.2, 0.8)
            a, b = u - 0.45 / room, u + 0.45 / room
            segs.append((x0, y0, x0 + a * (x1 - x0), y0 + a * (y1 - y0)))
            segs.append((x0 + b * (x1 - x0), y0 + b * (y1 - y0), x1, y1))
        else:
            segs.append((x0, y0, x1, y1))

    for x in np.arange(room, w, room):
        for y in np.arange(0, h, room):
            wall(x, y, x, y + room)
    for y in np.arange(room, h, room):
        for x in np.arange(0, w, room):
            wall(x, y, x + room, y)
    segs = segs[:n_lines]
    while len(segs) < n_lines:  # desks and cabinets: short segments in the rooms
        cx, cy = rng.uniform(0.5, w - 0.5), rng.uniform(0.5, h - 0.5)
        a = rng.uniform(0, math.pi)
        ln = rng.uniform(0.4, 1.6)
        segs.append((cx, cy, cx + ln * math.cos(a), cy + ln * math.sin(a)))
    s = np.array(segs, dtype=np.float64)
    length = np.hypot(s[:, 2] - s[:, 0], s[:, 3] - s[:, 1])
    which = rng.choice(len(s), n_points, p=length / length.sum())
    u = rng.random(n_points)[:, None]
    pts = s[which, 0:2] + u * (s[which, 2:4] - s[which, 0:2]) + rng.normal(0, 0.01, (n_points, 2))
    pts = np.round(pts / 0.02) * 0.02
    return make_map(lines=s, points=pts, source=f"scanned-building(seed={seed})", resolution_m=0.02)


def _poses(n: int, seed: int) -> list[Pose]:
    """Random places in the rooms (within 1.2 m of a room's centre), random headings."""
    rng = np.random.default_rng(seed)
    cx = rng.integers(0, 12, n) * 5.0 + 2.5
    cy = rng.integers(0, 8, n) * 5.0 + 2.5
    return [Pose(float(x + rng.uniform(-1.2, 1.2)), float(y + rng.uniform(-1.2, 1.2)),
                 float(rng.uniform(-3, 3))) for x, y in zip(cx, cy, strict=True)]


def _wall_poses(world: World, body: Body, n: int, seed: int) -> list[Pose]:
    """Places where the body is 2..30 cm from something, facing any way: the expensive case."""
    rng = np.random.default_rng(seed)
    out: list[Pose] = []
    while len(out) < n:
        p = Pose(float(rng.uniform(0.5, 59.5)), float(rng.uniform(0.5, 39.5)), float(rng.uniform(-3, 3)))
        near = nearest_obstacle(world, body, p, 0.3)
        if near is not None and near.distance_m >= 0.02:
            out.append(p)
    return out


def _per_call_ms(fn: Callable[[int], object], n: int) -> list[float]:
    """CPU time of this thread per call (ms): what the call costs, whatever else runs on the machine."""
    fn(0)
    out = []
    for i in range(n):
        t0 = time.thread_time_ns()
        fn(i)
        out.append((time.thread_time_ns() - t0) / 1e6)
    return out


def _stats(ms: list[float]) -> dict[str, float]:
    return {"mean_ms": round(sum(ms) / len(ms), 4), "p50_ms": round(percentile(ms, 50) or 0.0, 4),
            "p99_ms": round(percentile(ms, 99) or 0.0, 4)}


def _cycle_costs(cases: dict[str, tuple[World, list[Pose]]], n: int) -> dict[str, dict[str, Any]]:
    """Each case's sonar and collision cost per cycle, the cases taking turns cycle by cycle, so that
    a change in the machine's load touches them all alike."""
    layout = SonarLayout.from_degrees(PATROLBOT_SONAR)
    body = Body.from_points(PATROLBOT_BODY)
    ms: dict[str, tuple[list[float], list[float]]] = {k: ([], []) for k in cases}
    clock = time.thread_time_ns
    for i in range(-1, n):  # one round to warm up
        for name, (world, poses) in cases.items():
            p = poses[i % len(poses)]
            t0 = clock()
            sonar_ranges(world, p, layout)
            t1 = clock()
            travel_limit(world, body, p, 0.5, 0.4 * (i % 2), 0.1)
            t2 = clock()
            if i >= 0:
                ms[name][0].append((t1 - t0) / 1e6)
                ms[name][1].append((t2 - t1) / 1e6)
    out = {}
    for name, (sonar, coll) in ms.items():
        total = [a + b for a, b in zip(sonar, coll, strict=True)]
        out[name] = {"cycles": n, "sonar": _stats(sonar), "collision": _stats(coll), "total": _stats(total)}
    return out


def _checksum(world: World, poses: list[Pose]) -> float:
    layout = SonarLayout.from_degrees(PATROLBOT_SONAR)
    body = Body.from_points(PATROLBOT_BODY)
    total = 0.0
    for i, p in enumerate(poses):
        total += float(sonar_ranges(world, p, layout).sum())
        total += travel_limit(world, body, p, 0.5, 0.4 * (i % 2), 0.1).time_s
    return total


def circle_poses(x: float, y: float, radius: float = 1.5, n: int = 180) -> list[Pose]:
    """A circle driven counter-clockwise from (x, y) heading +x (the fleet's bench circle)."""
    out = []
    for i in range(n + 1):
        a = 2 * math.pi * i / n
        out.append(Pose(x + radius * math.sin(a), y + radius * (1 - math.cos(a)), a))
    return out


def clear_circles(world: World, body: Body, n: int, seed: int, clearance_m: float = 0.05) -> list[Pose]:
    """Up to n start poses in the rooms from which the bench circle (R 1.5 m) clears everything."""
    rng = np.random.default_rng(seed)
    out: list[Pose] = []
    for _ in range(60 * n):
        if len(out) >= n:
            break
        x = float(rng.integers(0, 12) * 5.0 + 2.5 + rng.uniform(-0.3, 0.3))
        y = float(rng.integers(0, 8) * 5.0 + 1.0 + rng.uniform(-0.3, 0.3))
        if path_clearance(world, body, circle_poses(x, y), clearance_m).ok:
            out.append(Pose(x, y, 0.0))
    return out


def building_map_file(path: Any, seed: int = 1) -> Pose:
    """Write the generated building as a .map file whose RobotHome starts a clear bench circle."""
    from dataclasses import replace

    m = scanned_building(seed)
    world = World(m)
    home = clear_circles(world, Body.from_points(PATROLBOT_BODY), 1, seed)[0]
    with open(path, "w", encoding="utf-8") as f:
        f.write(format_map(replace(m, home=home)))
    return home


def _emulator_cycles(world: World, cases: dict[str, list[tuple[Pose, float, float]]],
                     cycles: int) -> dict[str, dict[str, Any]]:
    """Per case, drives of `cycles` SIP cycles (start pose, v m/s, w rad/s): the CPU time of each
    cycle (commands, the firmware's integration, the SIP) with the map and without, side by side."""
    from patrolbot.params import load_robot_params
    from patrolbot.protocol.commands import Cmd, command_body, decode_command
    from sim_server.firmware import Firmware
    from sim_server.scenario import Scenario, with_start
    from sim_server.world import Surroundings

    params = load_robot_params("patrolbot")
    clock = time.thread_time_ns

    def cmd(c: int, v: int) -> Any:
        return decode_command(command_body(c, v))

    out: dict[str, dict[str, Any]] = {}
    for name, drives in cases.items():
        ms: dict[str, list[float]] = {"map": [], "none": []}
        contacts = 0
        for start, v, w in drives:
            sc = with_start(Scenario(), (start.x, start.y, math.degrees(start.theta)))
            fws = {"map": Firmware(params, sc, world=Surroundings(world, params, sc)),
                   "none": Firmware(params, sc)}
            for fw in fws.values():
                fw.on_open(0.0)
                fw.handle_command(cmd(Cmd.ENABLE, 1), 0.0)
                fw.handle_command(cmd(Cmd.VEL, int(round(v * 1000))), 0.0)
                fw.handle_command(cmd(Cmd.RVEL, int(round(math.degrees(w)))), 0.0)
            for k in range(1, cycles + 1):
                for key, fw in fws.items():
                    t0 = clock()
                    fw.advance(k * 0.1)
                    fw.sip()
                    ms[key].append((clock() - t0) / 1e6)
            contacts += fws["map"].world.contact.contacts  # type: ignore[union-attr]
        world_ms = [a - b for a, b in zip(ms["map"], ms["none"], strict=True)]
        out[name] = {"cycles": len(world_ms), "with_map": _stats(ms["map"]), "no_map": _stats(ms["none"]),
                     "world": _stats(world_ms), "contacts": contacts}
    return out


def run(quick: bool = False, **_: Any) -> dict[str, Any]:
    m = scanned_building()
    text = format_map(m)
    t0 = time.perf_counter()
    parsed = parse_map(text, "building.map")
    parse_ms = (time.perf_counter() - t0) * 1000.0
    builds = []
    World(parsed)  # untimed: the first one in a process loads (or compiles) the compiled cast
    for _i in range(1 if quick else 3):
        t0 = time.perf_counter()
        world = World(parsed)
        builds.append((time.perf_counter() - t0) * 1000.0)
    brute = World(parsed, indexed=False)
    body = Body.from_points(PATROLBOT_BODY)
    rooms = _poses(2000, 3)
    walls = _wall_poses(world, body, 40 if quick else 400, 5)
    # the two worlds must agree, or the comparison would time different answers
    check = rooms[:10] + walls[:10]
    if abs(_checksum(world, check) - _checksum(brute, check)) > 1e-6:
        raise RuntimeError("the indexed and the brute-force world disagree; the benchmark would mislead")
    n = 200 if quick else 3000
    others = {f"cell_{c:g}": World(parsed, cell_m=c) for c in (0.25, 0.5, 1.0)}
    # the same index cast in numpy beside the compiled one (world.fast, the `fast` extra)
    plain = World(parsed, compiled=False) if world.compiled else None
    if plain is not None and abs(_checksum(world, check) - _checksum(plain, check)) > 1e-9:
        raise RuntimeError("the compiled and the numpy world disagree; the benchmark would mislead")
    runs = _cycle_costs({"indexed": (world, rooms), "near_walls": (world, walls),
                         **({"numpy": (plain, rooms)} if plain is not None else {}),
                         **{k: (w, rooms) for k, w in others.items()}}, n)
    indexed, near_walls = runs["indexed"], runs["near_walls"]
    bf = _cycle_costs({"brute": (brute, rooms)}, 5 if quick else 40)["brute"]
    sizes = sorted([("indexed", world), *others.items()], key=lambda kw: kw[1].cell)
    cells = {f"{w.cell:g}": {"total_mean_ms": runs[key]["total"]["mean_ms"], "cells": w.ncells,
                             "filed_items": w.filed} for key, w in sizes}
    layout = SonarLayout.from_degrees(PATROLBOT_SONAR)
    beam = BeamSonar(layout)
    beam_ms = _per_call_ms(lambda i: beam.ranges(world, rooms[i % len(rooms)]), 50 if quick else 500)
    wall = Pose(5.0 - body.front - 1e-4, 2.0, 0.0)  # resting against the first vertical wall
    touch_ms = _per_call_ms(lambda i: touching(world, body, wall), 50 if quick else 500)
    ratio = bf["total"]["mean_ms"] / max(indexed["total"]["mean_ms"], 1e-9)
    rng = np.random.default_rng(11)
    circles = [(p, 0.4, 0.4 / 1.5) for p in clear_circles(world, body, 4 if quick else 12, 7)]
    drives = [(p, 0.3, float(rng.uniform(-0.4, 0.4))) for p in walls[: 8 if quick else 60]]
    emu = _emulator_cycles(world, {"rooms": circles, "walls": drives}, 10 if quick else 40)
    return {
        "map": {"lines": len(m.lines), "points": len(m.points), "size_m": [60, 40], "file_bytes": len(text),
                "parse_ms": round(parse_ms, 1)},
        "index": {"cell_m": world.cell, "cells": world.ncells, "build_ms": round(min(builds), 1)},
        "compiled": world.compiled, "compiled_off_because": fast.why_not(),
        "indexed": indexed, "near_walls": near_walls, "brute_force": bf, "numpy": runs.get("numpy"),
        "speedup_brute_over_indexed": round(ratio, 1), "cell_sizes": cells,
        "beam_sonar_ms": _stats(beam_ms), "touching_ms": _stats(touch_ms),
        "target_ms": TARGET_MS, "target_met": indexed["total"]["mean_ms"] <= TARGET_MS,
        "emulator": emu, "emulator_target_met": emu["rooms"]["world"]["mean_ms"] <= TARGET_MS,
    }


def table(res: dict[str, Any]) -> str:
    rows = []
    how = "compiled" if res.get("compiled") else "numpy"
    for name, key in ((f"grid index ({how}), in the rooms", "indexed"),
                      (f"grid index ({how}), 2-30 cm from a wall", "near_walls"),
                      ("grid index in numpy (no numba), in the rooms", "numpy"),
                      (f"brute force (every item, {how}), in the rooms", "brute_force")):
        r = res.get(key)
        if r is None:
            continue
        rows.append([name, r["cycles"], r["sonar"]["mean_ms"], r["collision"]["mean_ms"],
                     r["total"]["mean_ms"], r["total"]["p50_ms"], r["total"]["p99_ms"]])
    out = md_table(["world", "cycles", "sonar ms", "collision ms", "cycle ms (mean)", "p50", "p99"], rows,
                   spec="{:.4f}")
    cells = md_table(["cell (m)", "cells", "items filed", "cycle ms (mean)"],
                     [[k, v["cells"], v["filed_items"], v["total_mean_ms"]]
                      for k, v in res["cell_sizes"].items()], spec="{:.4f}")
    m, ix = res["map"], res["index"]
    verdict = "met" if res["target_met"] else "NOT met"
    emu = res["emulator"]
    erows = [[label, e["cycles"], e["no_map"]["mean_ms"], e["with_map"]["mean_ms"], e["world"]["mean_ms"],
              e["world"]["p50_ms"], e["world"]["p99_ms"], e["contacts"]]
             for label, e in (("circles in the rooms", emu["rooms"]),
                              ("drives from 2-30 cm off a wall", emu["walls"]))]
    etable = md_table(["emulated PatrolBot", "cycles", "no map ms", "in the building ms", "world ms (mean)",
                       "p50", "p99", "contacts"], erows, spec="{:.4f}")
    everdict = "met" if res["emulator_target_met"] else "NOT met"
    return (f"map: {m['lines']} lines, {m['points']} points, {m['size_m'][0]} x {m['size_m'][1]} m "
            f"(generated; a {m['file_bytes'] // 1024} KiB .map file, parsed in {m['parse_ms']} ms); index: "
            f"{ix['cells']} cells of {ix['cell_m']:.2f} m, built in {ix['build_ms']} ms. "
            f"CPU time of one robot's cycle (16 sonar rays + one collision check):\n\n{out}\n\n"
            f"brute force / index: {res['speedup_brute_over_indexed']}x; target {res['target_ms']} ms a "
            f"cycle (mean, in the rooms): {verdict}\n\n{cells}\n\n"
            f"beam sonar (16 transducers x 7 rays): {res['beam_sonar_ms']['mean_ms']} ms; "
            f"contact test at a wall (touching): {res['touching_ms']['mean_ms']} ms\n\n"
            f"The emulator's own CPU time per 100 ms cycle (commands, integration, SIP), one robot with "
            f"the map and without, cycle by cycle; world = the difference (sonar and contact):\n\n"
            f"{etable}\n\ntarget {res['target_ms']} ms of world a cycle (mean, in the rooms): {everdict}")
