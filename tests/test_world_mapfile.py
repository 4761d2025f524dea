"""The ARIA `.map` reader: every construct the public ARIA and AMRISim maps use, the SI values it
returns, one ConfigError (file, line, what) for each kind of malformed file, and a fuzz that no other
exception escapes. The fixtures are our own text with the same constructs, not copies of those maps."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from patrolbot import paths
from patrolbot.errors import ConfigError
from patrolbot.world import (
    Body,
    Box,
    World,
    format_map,
    load_map,
    make_map,
    overlaps,
    parse_map,
    path_clearance,
    read_map,
)

# the header constructs of a Mapper3/MobileEyes map (as in AMRISim's AMROffice.map): MapInfo lines
# with quoted key=value pairs and '|' lists, ForbiddenLine cairns with from-to, a Dock with a
# fractional negative heading and a trailing space, goals whose labels hold spaces, boxes
FULL = """2D-Map
MinPos: -1000 -1000
MaxPos: 1000 1000
NumPoints: 3
LineMinPos: -3000 -2000
LineMaxPos: 3000 2000
NumLines: 4
MapInfo: DockType "Name=Dock" "Label=Dock" "Color0=0xffff00"
MapInfo: SectorType Name=Sim.BoxObstacle "Label=Sim.BoxObstacle" "Desc=Movable box for the simulator" \
Shape=Plain
MapInfo: DockType Name=DockX "Label=X dock" TaskListCount=2 TaskListIds=A|B \
"TaskListLabels=Forced dock|Idle dock" TaskClasses=Instant NameRequired=1
MapInfo: BoundaryType Name=Reflector Desc=Reflector Label=Reflector Color0=0x8080ff Vis=DefaultOff IsData=1
Cairn: ForbiddenLine -2500 1500 0 "" ICON "" -2500 1500 2500 1500
Cairn: Dock -2822 -1937 -91.9 "" ICON "Dock" \n\
Cairn: Goal 2471 -1473 0 "" ICON "Far Away" \n\
Cairn: Sim.BoxObstacle 0 0 0 "" ICON "" 500 -500 1000 0
Cairn: Sim.BoxObstacle 0 0 90 "" ICON "turned" 0 -1000 200 -800
Cairn: RobotHome -1000 500 45 "" ICON "start"
LINES
-3000 -2000 3000 -2000
3000 -2000 3000 2000
3000 2000 -3000 2000
-3000 2000 -3000 -2000
DATA
-1000 -1000
1000 1000
0 20
"""

# the header constructs of an outdoor/MOGS map (as in ARIA's columbia.map)
EXTRAS = """2D-Map
MinPos: -4780 -27000
NumPoints: 1
PointsAreSorted: true
Resolution: 40
NumLines: 1
LinesAreSorted: true
OriginLatLongAlt: 42.807191 -71.578661 72.000000
MapInfo: GoalType Name=Goal
Cairn: ForbiddenArea 0 0 0.000000 "" ICON "" -4540 -10800 -3080 -7780
Cairn: GoalWithHeading -1860 -22440 -48.576300 "" ICON "Lobby door"
Cairn: RobotHome -182 176 0.000000 "" ICON ""
LINES
-4756 7542 -4756 3523
DATA
-4780 -16460
"""


def test_every_construct_is_read_in_si_units():
    m = parse_map(FULL, "full.map")
    assert m.lines.shape == (4, 2 + 2) and m.lines[1].tolist() == [3.0, -2.0, 3.0, 2.0]
    assert m.points.tolist() == [[-1.0, -1.0], [1.0, 1.0], [0.0, 0.02]]
    assert m.home is not None and (m.home.x, m.home.y) == (-1.0, 0.5)
    assert m.home.theta == pytest.approx(math.pi / 4)
    kinds = [c.kind for c in m.cairns]
    assert kinds == ["ForbiddenLine", "Dock", "Goal", "Sim.BoxObstacle", "Sim.BoxObstacle", "RobotHome"]
    dock = m.cairns[1]
    assert dock.label == "Dock" and math.degrees(dock.theta) == pytest.approx(-91.9) and dock.line == 13
    assert m.cairns[2].label == "Far Away" and m.cairns[0].from_to == (-2.5, 1.5, 2.5, 1.5)
    assert m.boxes[0].corners == ((0.5, -0.5), (1.0, -0.5), (1.0, 0.0), (0.5, 0.0))
    # a box's TH turns its corners about the map origin (ARIA's rectangles, AMRISim's boxes)
    turned = np.array(m.boxes[1].corners)
    assert turned == pytest.approx(np.array([(1.0, 0.0), (1.0, 0.2), (0.8, 0.2), (0.8, 0.0)]), abs=1e-12)
    assert m.boxes[1].label == "turned" and m.resolution_m == 0.02  # no Resolution: header: 20 mm


def test_outdoor_header_lines_are_skipped_and_resolution_sizes_the_points():
    m = parse_map(EXTRAS, "columbia-like.map")
    assert len(m.lines) == 1 and len(m.points) == 1 and m.resolution_m == 0.04
    assert World(m).point_radius == 0.02
    assert m.home is not None and (m.home.x, m.home.y, m.home.theta) == (-0.182, 0.176, 0.0)
    area, goal = m.cairns[0], m.cairns[1]
    assert area.kind == "ForbiddenArea" and area.from_to == (-4.54, -10.8, -3.08, -7.78)
    assert goal.label == "Lobby door" and math.degrees(goal.theta) == pytest.approx(-48.5763)
    assert m.boxes == ()


def test_no_robot_home_falls_back_to_the_dock_as_the_simulator_does():
    text = FULL.replace('Cairn: RobotHome -1000 500 45 "" ICON "start"\n', "")
    m = parse_map(text, "x.map")
    assert m.home is not None and (m.home.x, m.home.y) == (-2.822, -1.937)
    bare = parse_map("2D-Map\nLINES\n0 0 1000 0\nDATA\n", "bare.map")
    assert bare.home is None and bare.cairns == () and len(bare.points) == 0


def test_layout_freedoms_crlf_blank_lines_floats_and_the_extended_intro():
    text = ("\r\n\r\n2D-Map-Ex2\r\nSources: laser sonar\r\n\r\nLINES\r\n0 0 1000.5 -0\r\n\r\n"
            "DATA\r\n+10 1e3\r\n")
    m = parse_map(text, "crlf.map")
    assert m.lines.tolist() == [[0.0, 0.0, 1.0005, 0.0]] and m.points.tolist() == [[0.01, 1.0]]
    # another sensor's sections in the extended formats are checked and left out
    ex = "2D-Map-Ex\nLINES\n0 0 1 1\nsonar_LINES\n5 5 6 6\nsonar_DATA\n1 1\nDATA\n2 2\n"
    m = parse_map(ex, "ex.map")
    assert len(m.lines) == 1 and m.points.tolist() == [[0.002, 0.002]]
    with pytest.raises(ConfigError, match=r"ex\.map: line 5: a LINES entry"):
        parse_map(ex.replace("5 5 6 6", "5 5 6"), "ex.map")


@pytest.mark.parametrize("text, line, what", [
    ("Map-2D\nLINES\n", 1, "not an ARIA map: the first line must be '2D-Map'"),
    ("", 1, "the file is empty"),
    ("\n\n   \n", 1, "the file is empty"),
    ("2D-Map\nLINES\n0 0 1 x\n", 3, "LINES: expected a number, got 'x'"),
    ("2D-Map\nLINES\n0 0 1\n", 3, "a LINES entry is x1 y1 x2 y2 (4 numbers, mm), got '0 0 1'"),
    ("2D-Map\nDATA\n1 2 3\n", 3, "a DATA entry is x y (2 numbers, mm)"),
    ("2D-Map\nNumPoints: 0\nDATA\n", 2, "NumPoints: 0 is refused by ARIA's map reader"),
    ("2D-Map\nNumPoints: 2\nDATA\n1 1\n", 2, "NumPoints: 2, but DATA has 1 entries"),
    ("2D-Map\nNumPoints: two\nDATA\n1 1\n", 2, "NumPoints: expected one whole number, got 'two'"),
    ("2D-Map\nNumPoints: 1 1\nDATA\n1 1\n", 2, "NumPoints: expected one whole number"),
    ("2D-Map\nNumLines: 3\nLINES\n0 0 1 1\n", 2, "NumLines: 3, but LINES has 1 entries"),
    ("2D-Map\nResolution: 0\n", 2, "Resolution: must be more than 0 mm"),
    ("2D-Map\nResolution:\n", 2, "Resolution: expected one number (mm)"),
    ('2D-Map\nCairn: Goal 0 0 0 "" ICON "unclosed\n', 2, "a quoted string is not closed"),
    ('2D-Map\nCairn: Goal 0 0 0 ""\n', 2, 'a Cairn is TYPE X Y TH "name" ICON "label"'),
    ('2D-Map\nCairn: Goal 0 north 0 "" ICON "g"\n', 2, "Cairn Goal Y: expected a number, got 'north'"),
    ('2D-Map\nCairn: Sim.BoxObstacle 0 0 0 "" ICON "" 1 2 3\n', 2, "a Sim.BoxObstacle needs its corners"),
    ('2D-Map\nCairn: Sim.BoxObstacle 0 0 0 "" ICON ""\n', 2, "a Sim.BoxObstacle needs its corners"),
    ("2D-Map\nthis is not a header\n", 2, "expected a header line 'Key: values' or a LINES/DATA section"),
    ("2D-Map\nLINE\n0 0 1 1\n", 2, "expected a header line"),  # a misspelt section is not skipped
    ("2D-Map\nLINES\n0 0 1 1\nCairn: Goal 0 0 0 \"\" ICON \"late\"\n", 4, "a LINES entry"),
    ("2D-Map\nLINES\n0 0 nan 1\n", 3, "expected a number, got 'nan'"),
    ("2D-Map\nLINES\n0 0 inf 1\n", 3, "expected a number, got 'inf'"),
    ("2D-Map\nLINES\n0 0 1_000 1\n", 3, "expected a number, got '1_000'"),
    ("2D-Map\nLINES\n0 0 \u0661\u0662 1\n", 3, "expected a number"),  # digits of another script
    ("2D-Map\nLINES\n0 0 1e300 1\n", 3, "1e300 is out of range"),
    ("2D-Map\nsonar_LINES\n0 0 1 1\n", 2, "expected a header line"),  # sensor sections are Ex-only
])
def test_a_malformed_file_is_one_error_naming_file_line_and_what(text, line, what):
    with pytest.raises(ConfigError) as e:
        parse_map(text, "maps/bad.map")
    msg = str(e.value)
    assert msg.startswith(f"maps/bad.map: line {line}: "), msg
    assert what in msg and "\n" not in msg


def test_a_long_bad_token_is_shortened_in_the_message():
    with pytest.raises(ConfigError) as e:
        parse_map("2D-Map\nLINES\n0 0 1 " + "x" * 500 + "\n", "m.map")
    assert len(str(e.value)) < 200


def test_read_map_file_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.map: file not found"):
        read_map(tmp_path / "nope.map")
    with pytest.raises(ConfigError, match=r"cannot read"):
        read_map(tmp_path)
    f = tmp_path / "latin.map"
    f.write_bytes('2D-Map\nCairn: Goal 0 0 0 "" ICON "Büro"\n'.encode("latin-1"))
    assert read_map(f).cairns[0].label == "Büro"
    f.write_bytes(b"\x00\xff\xfe garbage")
    with pytest.raises(ConfigError, match=r"latin\.map: line 1: not an ARIA map"):
        read_map(f)


def test_make_map_refuses_what_the_reader_would():
    with pytest.raises(ConfigError, match="finite"):
        make_map(lines=[(0, 0, math.nan, 1)])
    with pytest.raises(ConfigError, match="resolution"):
        make_map(resolution_m=0.0)
    m = make_map(lines=[(0, 0, 1, 0)], points=[(0.5, 0.5)])
    assert m.bounds() == (0.0, 0.0, 1.0, 0.5) and make_map().bounds() is None
    with pytest.raises(ValueError):
        m.lines[0, 0] = 5.0  # the arrays of a map are read-only values


# ---------------------------------------------------------------- fuzz: only ConfigError escapes

VALID = FULL + "\n"


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.integers(0, len(VALID)), st.integers(0, 8),
                          st.text(alphabet=st.sampled_from(list('0123456789 -.e"\n:xLINESDATA_+\r\t\x00é')),
                                  max_size=8)), max_size=6))
def test_fuzz_mutated_maps_load_or_fail_with_one_config_error(edits):
    text = VALID
    for pos, cut, insert in edits:
        text = text[:pos] + insert + text[pos + cut:]
    try:
        m = parse_map(text, "fuzz.map")
    except ConfigError as e:
        msg = str(e)
        assert msg.startswith("fuzz.map: line ") and "\n" not in msg
        return
    assert np.isfinite(m.lines).all() and np.isfinite(m.points).all()
    World(m)  # whatever the reader accepts, the index builds


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=300))
def test_fuzz_any_text(text):
    try:
        parse_map("2D-Map\n" + text, "any.map")
    except ConfigError:
        pass


# ---------------------------------------------------------------- bundled maps and the search path

PATROLBOT = Body.from_points([(-0.1557, 0.2175), (0.1557, 0.2175), (0.2605, 0.1085), (0.2605, -0.1085),
                              (0.1557, -0.2175), (-0.1557, -0.2175), (-0.2605, -0.1085), (-0.2605, 0.1085)])


@pytest.mark.parametrize("name, lines, boxes", [("room", 4, 1), ("corridor", 6, 0), ("office", 26, 5)])
def test_bundled_maps_load_by_name_and_the_robot_starts_clear(name, lines, boxes):
    m = load_map(name)
    assert m.source.endswith(f"maps/{name}.map") and len(m.lines) == lines and len(m.boxes) == boxes
    assert len(m.points) > 500 and m.home is not None
    assert not overlaps(World(m), PATROLBOT, m.home)


def test_the_corridor_doorway_lets_the_body_through_with_the_protective_clearance():
    w = World(load_map("corridor"))
    through = np.array([(x, 0.0, 0.0) for x in np.linspace(1.0, 11.0, 101)])
    assert path_clearance(w, PATROLBOT, through, 0.25).ok
    beside = np.array([(x, 0.7, 0.0) for x in np.linspace(1.0, 11.0, 101)])
    r = path_clearance(w, PATROLBOT, beside, 0.25)
    assert not r.ok and r.point is not None and abs(r.point[0] - 6.0) < 0.05  # the door post at x = 6 m


def test_maps_use_the_search_path_like_every_kind(tmp_path, monkeypatch):
    monkeypatch.setattr(paths, "SYSTEM_DIR", tmp_path / "absent")
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "lab.map").write_text("2D-Map\nLINES\n0 0 2000 0\nDATA\n")
    (tmp_path / "maps" / "room.map").write_text("2D-Map\nLINES\n0 0 1000 0\nDATA\n")
    monkeypatch.setenv(paths.ENV_VAR, str(tmp_path))
    assert len(load_map("lab").lines) == 1 and load_map("room").lines.tolist() == [[0.0, 0.0, 1.0, 0.0]]
    assert paths.config_files("maps", (".map",)).keys() >= {"lab", "room", "corridor", "office"}
    assert len(load_map(str(tmp_path / "maps" / "lab.map")).lines) == 1  # a path is used as it is
    with pytest.raises(ConfigError,
                       match="unknown map 'nope': known names are corridor, empty, lab, office, room"):
        load_map("nope")


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*[st.integers(-50_000, 50_000)] * 4), max_size=20),
       st.lists(st.tuples(*[st.integers(-50_000, 50_000)] * 2), max_size=30),
       st.lists(st.tuples(st.integers(-9000, 9000), st.integers(-9000, 9000), st.integers(1, 3000),
                          st.integers(1, 3000), st.integers(-179, 180)), max_size=3))
def test_format_map_writes_what_parse_map_reads_back(lines, points, boxes):
    bx = tuple(Box.from_corners(x / 1000, y / 1000, (x + w) / 1000, (y + h) / 1000, math.radians(th), "b")
               for x, y, w, h, th in boxes)
    m = make_map(lines=np.array(lines, dtype=float).reshape(-1, 4) / 1000,
                 points=np.array(points, dtype=float).reshape(-1, 2) / 1000, boxes=bx, home=None)
    back = parse_map(format_map(m), "round.map")
    assert np.array_equal(back.lines, m.lines) and np.array_equal(back.points, m.points)
    assert len(back.boxes) == len(bx)
    for a, b in zip(back.boxes, bx, strict=True):
        assert np.array(a.corners) == pytest.approx(np.array(b.corners), abs=1e-9)
    full = parse_map(FULL, "full.map")
    again = parse_map(format_map(full), "again.map")
    assert again.home == full.home
    assert sorted(c.kind for c in again.cairns) == sorted(c.kind for c in full.cairns)
    corners = np.array([b.corners for b in full.boxes])
    assert np.array([b.corners for b in again.boxes]) == pytest.approx(corners)


def test_a_long_section_with_one_bad_entry_at_its_end_is_named_at_once():
    # the whole section is checked in one regular-expression match; a number pattern that could
    # split a run of digits two ways made a failing match backtrack exponentially (a hang, found by
    # the fuzz test above): this file took forever to fail then
    rows = "\n".join(f"{1234567 + i} {7654321 - i}" for i in range(20_000))
    text = f"2D-Map\nDATA\n{rows}\n12345678 x\n"
    with pytest.raises(ConfigError, match=r"big\.map: line 20003: DATA: expected a number, got 'x'"):
        parse_map(text, "big.map")
    m = parse_map(text.replace(" x\n", " 9\n"), "big.map")
    assert len(m.points) == 20_001 and m.points[0].tolist() == [1234.567, 7654.321]


def test_the_configs_command_lists_and_prints_maps(capsys):
    from patrolbot.cli import main

    assert main(["configs", "--json"]) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    assert {"room", "corridor", "office"} <= set(files["maps"])
    assert main(["configs", "show", "maps/corridor"]) == 0
    text = capsys.readouterr().out
    assert text.startswith("2D-Map\n") and len(parse_map(text, "corridor.map").lines) == 6
    assert main(["configs", "show", "maps/corridor.map"]) == 0  # the file name works too
    assert capsys.readouterr().out == text
    assert main(["configs", "show", "maps/nope"]) == 78
    assert "unknown map 'nope'" in capsys.readouterr().err


def test_the_example_of_docs_world_runs():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parent.parent / "docs" / "world.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text, re.S)
    assert code is not None
    ns: dict = {}
    exec(compile(code.group(1), "docs/world.md", "exec"), ns)
    assert ns["step"].time_s == 0.1 and not ns["step"].blocked and len(ns["ranges"]) == 2
