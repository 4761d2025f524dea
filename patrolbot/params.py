"""Robot parameter sets (configs/robots/*.yaml), shared by the driver and the emulator.

One file per robot model, found by the subclass the firmware reports. `identity` is what the
firmware reports in SYNC2/CONFIG, `client` is what the driver needs (the facts ARIA keeps in
params/<subclass>.p), `physical` the body's mass, inertia and wheels, `firmware` what the
microcontroller runs, `body`, `sonar` and `bumpers` the footprint and the sensors' layout,
`simulator` the independent simulator's hard maxima for the model, `protection` the driver's
protective layer (speed limited near obstacles, bumper stops).
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import yaml

from .config import bounded, build, load_yaml
from .errors import ConfigError
from .paths import config_files, resolve_config, search_path

DEFAULT_MODEL = "patrolbot"  # the parameter file used when nothing names a model

Point = tuple[float, float]


@dataclass(frozen=True)
class Identity:
    name: str = "PatrolBot"
    robot_class: str = "Pioneer"
    subclass: str = "patrolbot-sh"
    serial: str = "EMU0001"
    firmware: str = "EMU-1.0"

    def __post_init__(self) -> None:
        for key in ("name", "robot_class", "subclass", "serial", "firmware"):
            value = getattr(self, key)
            if not value or not value.isprintable() or len(value) > 40:
                raise ValueError(f"{key}: expected 1..40 printable characters, got {value!r}")


@dataclass(frozen=True)
class ClientParams:
    """What the driver needs to interpret SIPs and shape commands (ARIA params/<subclass>.p)."""

    max_velocity_mm_s: float = bounded(2200.0, gt=0, unit="mm/s")
    max_rot_velocity_deg_s: float = bounded(500.0, gt=0, unit="deg/s")
    max_accel_mm_s2: float = bounded(1000.0, gt=0, unit="mm/s^2")
    max_rot_accel_deg_s2: float = bounded(100.0, gt=0, unit="deg/s^2")
    vel2_divisor: int = bounded(20, min=1)
    angle_conv_rad: float = bounded(2 * math.pi / 4096, gt=0)
    dist_conv: float = bounded(1.0, gt=0, max=100)
    vel_conv: float = bounded(1.0, gt=0, max=100)
    diff_conv: float = bounded(0.0056, gt=0)
    range_conv: float = bounded(1.0, gt=0)
    request_io_packets: bool = True
    request_encoder_packets: bool = True
    switch_to_baud: int = bounded(38400, choices=(0, 9600, 19200, 38400, 57600, 115200))
    front_bumpers: int = bounded(6, min=0, max=7)
    rear_bumpers: int = bounded(6, min=0, max=7)
    sonar_count: int = bounded(16, min=0, max=32)
    ticks_mm: float = bounded(134.0, gt=0, unit="ticks/mm")
    # The predictor's delay from a SIP's sample to its command acting (controller/predictor.py);
    # null: estimated online from how the SIP velocities answer the commands (--predict auto).
    control_delay_ms: float | None = bounded(None, min=0, max=400, unit="ms")


@dataclass(frozen=True)
class PhysicalParams:
    """Mass, inertia and wheels (the PatrolBot's are the paper's Table I: m, I, R, 2L)."""

    mass_kg: float = bounded(46.0, gt=0, max=2000, unit="kg")
    inertia_kgm2: float = bounded(2.185, gt=0, max=2000, unit="kg m^2")
    wheel_radius_m: float = bounded(0.095, gt=0, max=1, unit="m")
    half_track_m: float = bounded(0.24, gt=0, max=2, unit="m")
    # True when no source gives the inertia and it is estimated from the mass and the body.
    inertia_estimated: bool = False
    # How the wheels steer; the emulator drives a skid-steer base as a differential drive with
    # the effective track (docs/robot-models.md).
    drive: Literal["differential", "skid-steer"] = "differential"

    @property
    def alpha(self) -> float:
        """1/(R m): forward acceleration per unit of u1 = tau_R + tau_L."""
        return 1.0 / (self.wheel_radius_m * self.mass_kg)

    @property
    def beta(self) -> float:
        """L/(R I): angular acceleration per unit of u2 = tau_R - tau_L."""
        return self.half_track_m / (self.wheel_radius_m * self.inertia_kgm2)


# (current setting, the ceiling it may not exceed)
_CEILINGS = (("trans_vel_max_mm_s", "trans_vel_top_mm_s"), ("rot_vel_max_deg_s", "rot_vel_top_deg_s"),
             ("trans_accel_mm_s2", "trans_accel_top_mm_s2"), ("trans_decel_mm_s2", "trans_accel_top_mm_s2"),
             ("rot_accel_deg_s2", "rot_accel_top_deg_s2"), ("rot_decel_deg_s2", "rot_accel_top_deg_s2"))


@dataclass(frozen=True)
class FirmwareParams:
    """What the microcontroller runs; reported in the CONFIG packet."""

    sip_cycle_ms: int = bounded(100, min=10, max=255, unit="ms")
    watchdog_ms: int = bounded(2000, min=100, max=60000, unit="ms")
    trans_vel_top_mm_s: int = bounded(2200, min=1, max=32767)
    rot_vel_top_deg_s: int = bounded(500, min=1, max=32767)
    trans_accel_top_mm_s2: int = bounded(2000, min=1, max=32767)
    rot_accel_top_deg_s2: int = bounded(500, min=1, max=32767)
    trans_vel_max_mm_s: int = bounded(1500, min=1, max=32767)
    rot_vel_max_deg_s: int = bounded(300, min=1, max=32767)
    trans_accel_mm_s2: int = bounded(300, min=1, max=32767)
    trans_decel_mm_s2: int = bounded(600, min=1, max=32767)
    rot_accel_deg_s2: int = bounded(100, min=1, max=32767)
    rot_decel_deg_s2: int = bounded(100, min=1, max=32767)
    wheel_kp: float = bounded(30.0, min=0, unit="N m per rad/s")
    wheel_ki: float = bounded(300.0, min=0, unit="N m per rad")
    torque_limit_nm: float = bounded(15.0, gt=0, unit="N m")
    ticks_mm: int = bounded(134, min=1, max=65535)
    rev_count: int = bounded(16000, min=1, max=65535)
    battery_full_v: float = bounded(13.2, gt=0, unit="V")
    battery_sag_v_per_h: float = bounded(0.8, min=0, unit="V/h")
    battery_low_v: float = bounded(11.5, gt=0, unit="V")
    integration_step_ms: float = bounded(2.0, gt=0, max=5.0, unit="ms")
    # When a command takes effect after its last byte arrived, and how old the state in a SIP is
    # when it is sent (docs/emulator-timing.md: what is known of uARCS and what is assumed).
    command_pickup_ms: float = bounded(0.0, min=0, max=1000, unit="ms")
    sip_sample_age_ms: float = bounded(0.0, min=0, max=100, unit="ms")
    auto_baud: int = bounded(2, min=0, max=2)

    def __post_init__(self) -> None:
        # The firmware never runs above its own ceilings (SETV/SETA clamp to them).
        for cur, top in _CEILINGS:
            if getattr(self, cur) > getattr(self, top):
                raise ValueError(f"{cur}: {getattr(self, cur)} is above {top} {getattr(self, top)}")
        if not self.battery_low_v < self.battery_full_v:
            raise ValueError(f"battery_low_v: {self.battery_low_v} V must be below battery_full_v "
                             f"{self.battery_full_v} V")


# The PatrolBot's footprint (AMRISim patrolbot-sh: an octagon fitted to 521 x 435 mm), mm, CCW.
_PATROLBOT_POLYGON: tuple[Point, ...] = (
    (-260.5, 108.5), (-260.5, -108.5), (-155.7, -217.5), (155.7, -217.5),
    (260.5, -108.5), (260.5, 108.5), (155.7, 217.5), (-155.7, 217.5),
)
# ARIA params/patrolbot-sh.p SonarUnit lines: x mm, y mm, heading deg.
_PATROLBOT_SONAR: tuple[tuple[float, float, float], ...] = (
    (83, 229, 90), (169, 202, 55), (232, 134, 30), (263, 46, 10),
    (263, -46, -10), (232, -134, -30), (169, -202, -55), (83, -229, -90),
    (-83, -229, -90), (-169, -202, -125), (-232, -134, -150), (-263, -46, -170),
    (-263, 46, 170), (-232, 134, 150), (-169, 202, 125), (-83, 229, 90),
)
_MAX_MM = 5000.0  # no robot of the family reaches beyond 5 m from its centre


@dataclass(frozen=True)
class Body:
    """The footprint, mm, about the centre of rotation (x forward, y left).

    The box and radius are ARIA's (RobotLength, RobotWidth, RobotLengthFront/Rear, RobotRadius),
    the polygon the simulator's collision shape; kept counter-clockwise whatever the file's order.
    """

    radius_mm: float = bounded(250.0, gt=0, max=_MAX_MM, unit="mm")
    diagonal_mm: float = bounded(120.0, min=0, max=_MAX_MM, unit="mm")
    width_mm: float = bounded(425.0, gt=0, max=_MAX_MM, unit="mm")
    length_mm: float = bounded(510.0, gt=0, max=_MAX_MM, unit="mm")
    length_front_mm: float = bounded(255.0, gt=0, max=_MAX_MM, unit="mm")
    length_rear_mm: float = bounded(255.0, gt=0, max=_MAX_MM, unit="mm")
    height_mm: float = bounded(380.0, gt=0, max=_MAX_MM, unit="mm")  # floor to the top plate
    polygon_mm: tuple[Point, ...] = _PATROLBOT_POLYGON

    def __post_init__(self) -> None:
        if abs(self.length_front_mm + self.length_rear_mm - self.length_mm) > 1.0:
            raise ValueError(f"length_front_mm + length_rear_mm = "
                             f"{self.length_front_mm + self.length_rear_mm:g} mm, expected length_mm "
                             f"{self.length_mm:g} mm")
        poly = self.polygon_mm
        check_simple_polygon(poly, "polygon_mm")
        if not point_in_polygon((0.0, 0.0), poly):
            raise ValueError("polygon_mm: the centre of rotation (0, 0) must lie inside the body")
        if signed_area(poly) < 0:
            object.__setattr__(self, "polygon_mm", tuple(reversed(poly)))

    @property
    def polygon_m(self) -> tuple[Point, ...]:
        """The polygon in metres, counter-clockwise."""
        return tuple((x / 1000.0, y / 1000.0) for x, y in self.polygon_mm)


@dataclass(frozen=True)
class Sonar:
    """Every transducer's position (mm) and heading (deg), in the firmware's order."""

    units: tuple[tuple[float, float, float], ...] = _PATROLBOT_SONAR
    # Positions the layout numbers but where no transducer is fitted (the PowerBot's 7, 15, 23, 31).
    absent: tuple[int, ...] = ()
    min_range_mm: float = bounded(100.0, min=0, max=_MAX_MM, unit="mm")
    max_range_mm: float = bounded(5000.0, gt=0, max=65535, unit="mm")

    def __post_init__(self) -> None:
        if len(self.units) > 32:
            raise ValueError(f"units: {len(self.units)} transducers, at most 32")
        for i, (x, y, th) in enumerate(self.units):
            if abs(x) > _MAX_MM or abs(y) > _MAX_MM:
                raise ValueError(f"units[{i}]: ({x:g}, {y:g}) mm is more than {_MAX_MM:g} mm off the centre")
            if not -180.0 <= th <= 180.0:
                raise ValueError(f"units[{i}]: heading {th:g} deg is outside -180..180")
        for i in self.absent:
            if not 0 <= i < len(self.units):
                raise ValueError(f"absent: {i} is not a transducer index 0..{len(self.units) - 1}")
        if len(set(self.absent)) != len(self.absent):
            raise ValueError("absent: an index is listed twice")
        if not self.min_range_mm < self.max_range_mm:
            raise ValueError(f"min_range_mm: {self.min_range_mm:g} must be below max_range_mm "
                             f"{self.max_range_mm:g}")


@dataclass(frozen=True)
class Bumpers:
    """Which bump rings are fitted and the arc ARIA spreads each ring's segments over.

    The segment counts are `client.front_bumpers` / `client.rear_bumpers` (the SIP's bits).
    """

    front_ring: bool = True
    rear_ring: bool = True
    arc_deg: float = bounded(135.0, gt=0, max=360, unit="deg")

    def angles_deg(self, count: int, rear: bool = False) -> tuple[float, ...]:
        """Segment i's direction from the centre: evenly over the arc, segment 0 on the left of the
        front ring (and on the right of the rear one, +180 deg), as ARIA's ArBumpers places them."""
        step = self.arc_deg / count if count else 0.0
        out = []
        for i in range(count):
            deg = self.arc_deg / 2.0 - (i + 0.5) * step
            out.append(deg + 180.0 if rear else deg)
        return tuple(out)


@dataclass(frozen=True)
class SimulatorLimits:
    """The independent simulator's hard maxima for this model (AMRISim: Stage's `max_speed`), which
    the emulator's `stage` timing keeps to; the scenario's `timing.max_speed_m_s` may override."""

    max_speed_m_s: float = bounded(2.0, gt=0, max=10, unit="m/s")
    max_rot_speed_rad_s: float = bounded(3.49, gt=0, max=20, unit="rad/s")


@dataclass(frozen=True)
class Protection:
    """The driver's protective layer for this robot: the forward (or backward) speed limited by the
    nearest sonar echo in the body's path, and a bumper contact that stops the robot and disables
    its motors (README "Protection"). The distances are gaps from the body's outline."""

    enabled: bool = True  # RobotOptions.protect (--protect off) overrides it per command
    clearance_m: float = bounded(0.25, min=0.0, max=2.0, unit="m")  # stop this far from an obstacle
    slow_from_m: float = bounded(1.0, gt=0, max=5.0, unit="m")  # slow down from this far
    slow_speed_m_s: float = bounded(0.3, gt=0, max=5.0, unit="m/s")  # the most allowed at slow_from_m
    reaction_s: float = bounded(0.2, min=0, max=2.0, unit="s")  # echo to braking: a SIP and the pickup
    side_margin_m: float = bounded(0.05, min=0, max=1.0, unit="m")  # the path's extra width each side
    reading_max_age_s: float = bounded(1.0, gt=0, max=10.0, unit="s")  # an older sonar reading is dropped
    bumpers: bool = True  # a bumper contact stops the robot and disables the motors until enabled

    def __post_init__(self) -> None:
        if not self.slow_from_m > self.clearance_m:
            raise ValueError(f"slow_from_m: {self.slow_from_m:g} m must be beyond clearance_m "
                             f"{self.clearance_m:g} m")


@dataclass(frozen=True)
class RobotParams:
    identity: Identity = field(default_factory=Identity)
    client: ClientParams = field(default_factory=ClientParams)
    physical: PhysicalParams = field(default_factory=PhysicalParams)
    firmware: FirmwareParams = field(default_factory=FirmwareParams)
    body: Body = field(default_factory=Body)
    sonar: Sonar = field(default_factory=Sonar)
    bumpers: Bumpers = field(default_factory=Bumpers)
    simulator: SimulatorLimits = field(default_factory=SimulatorLimits)
    protection: Protection = field(default_factory=Protection)
    sources: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.sonar.units)
        if self.client.sonar_count != n:
            raise ValueError(f"client.sonar_count: {self.client.sonar_count} but sonar.units lists {n} "
                             f"transducer{'s' if n != 1 else ''}")

    def bumper_positions_mm(self, rear: bool = False) -> tuple[tuple[float, float, float], ...]:
        """(x mm, y mm, direction deg) of each segment of a ring, on RobotRadius as ARIA reports a bump;
        empty when that ring is not fitted."""
        fitted = self.bumpers.rear_ring if rear else self.bumpers.front_ring
        count = self.client.rear_bumpers if rear else self.client.front_bumpers
        if not fitted:
            return ()
        r = self.body.radius_mm
        return tuple((r * math.cos(math.radians(a)), r * math.sin(math.radians(a)), a)
                     for a in self.bumpers.angles_deg(count, rear))


# ---- geometry checks (pure; the world package uses the same conventions) ----------------------

def signed_area(poly: tuple[Point, ...]) -> float:
    """The area (shoelace formula), positive when the vertices run counter-clockwise."""
    n = len(poly)
    return 0.5 * sum(poly[i][0] * poly[(i + 1) % n][1] - poly[(i + 1) % n][0] * poly[i][1] for i in range(n))


def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _on_segment(p: Point, a: Point, b: Point) -> bool:
    return (min(a[0], b[0]) <= p[0] <= max(a[0], b[0]) and min(a[1], b[1]) <= p[1] <= max(a[1], b[1])
            and _cross(a, b, p) == 0.0)


def segments_intersect(a: Point, b: Point, c: Point, d: Point) -> bool:
    """Whether segments ab and cd share a point (touching counts)."""
    d1, d2 = _cross(c, d, a), _cross(c, d, b)
    d3, d4 = _cross(a, b, c), _cross(a, b, d)
    if ((d1 > 0 > d2) or (d1 < 0 < d2)) and ((d3 > 0 > d4) or (d3 < 0 < d4)):
        return True
    return _on_segment(a, c, d) or _on_segment(b, c, d) or _on_segment(c, a, b) or _on_segment(d, a, b)


def check_simple_polygon(poly: tuple[Point, ...], key: str) -> None:
    """ValueError naming `key` unless `poly` is a simple polygon: 3+ distinct vertices, edges that
    meet only at their shared corners, no spike folding back on itself (so it has an area)."""
    n = len(poly)
    if n < 3:
        raise ValueError(f"{key}: a polygon needs at least 3 vertices, got {n}")
    for i in range(n):
        a, b, c = poly[i], poly[(i + 1) % n], poly[(i + 2) % n]
        if a == b:
            raise ValueError(f"{key}: vertices {i} and {(i + 1) % n} are the same point {a}")
        if _cross(a, b, c) == 0.0 and ((b[0] - a[0]) * (c[0] - b[0]) + (b[1] - a[1]) * (c[1] - b[1])) < 0:
            raise ValueError(f"{key}: the edges at vertex {(i + 1) % n} fold back on each other")
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue  # adjacent through the closing edge
            if segments_intersect(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]):
                raise ValueError(f"{key}: edges {i}-{(i + 1) % n} and {j}-{(j + 1) % n} cross "
                                 f"(not a simple polygon)")


def point_in_polygon(p: Point, poly: tuple[Point, ...]) -> bool:
    """Whether p lies strictly inside the polygon (on an edge counts as outside)."""
    n = len(poly)
    inside = False
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        if _on_segment(p, a, b):
            return False
        if (a[1] > p[1]) != (b[1] > p[1]):
            x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
            if x > p[0]:
                inside = not inside
    return inside


# ---- loading ---------------------------------------------------------------------------------

def _looks_like_path(name: str) -> bool:
    p = Path(name)
    return bool(p.suffix) or "/" in name or p.is_file()


def _file_subclass(path: Path) -> str:
    """The identity.subclass a parameter file declares (the default's when it declares none)."""
    try:
        text: str | None = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        text = None  # load_yaml reports it
    data = _read_yaml(path, text)
    ident = data.get("identity")
    sub = ident.get("subclass") if isinstance(ident, dict) else None
    return sub if isinstance(sub, str) else Identity().subclass


def known_models() -> list[str]:
    """Every subclass a parameter file on the config search path declares, sorted."""
    return sorted({_file_subclass(p).lower() for p in config_files("robots").values()})


def resolve_robot_file(name_or_path: str | Path) -> Path:
    """A parameter file: a path, a file name under robots/ (`patrolbot`), or a model's subclass
    (`p3dx-sh`; the first file on the search path that declares it). ConfigError names the known
    models otherwise."""
    text = str(name_or_path)
    if _looks_like_path(text):
        return resolve_config("robots", text)
    files = config_files("robots")
    if text in files:
        return files[text]
    for path in files.values():
        if _file_subclass(path).lower() == text.lower():
            return path
    raise ConfigError(f"unknown robot model {text!r}: known models are {', '.join(known_models()) or 'none'}")


# Built sets by (file, its text, overrides): every connect loads every file (load_param_sets), and
# building one costs milliseconds; keyed on the text, so an edited file is always built again.
_BUILT: dict[tuple[str, str, tuple[str, ...]], RobotParams] = {}
_BUILT_MAX = 128
_BUILT_LOCK = threading.Lock()


def _read_yaml(path: Path, text: str | None) -> dict:
    """The file's mapping, parsed by libyaml when it is there (a connect reads every robot file, and
    libyaml parses them ten times faster); anything it refuses goes to load_yaml for the error."""
    loader = getattr(yaml, "CSafeLoader", None)
    if text is not None and loader is not None:
        try:
            data = yaml.load(text, Loader=loader)  # noqa: S506 - the C *safe* loader
        except yaml.YAMLError:
            data = None
        if isinstance(data, dict):
            return data
    return load_yaml(path)


def load_robot_params(
    name_or_path: str | Path = DEFAULT_MODEL, overrides: list[str] | None = None
) -> RobotParams:
    """Load a robot parameter file by model (subclass), name (configs/robots/NAME.yaml) or path."""
    from .config import apply_overrides

    path = resolve_robot_file(name_or_path)
    try:
        key = (str(path), path.read_text(encoding="utf-8"), tuple(overrides or ()))
    except (OSError, UnicodeDecodeError):
        key = None  # load_yaml reports it
    with _BUILT_LOCK:
        cached = _BUILT.get(key) if key is not None else None
    if cached is not None:
        return replace(cached, sources=dict(cached.sources))  # the one mutable part: a copy
    data = apply_overrides(_read_yaml(path, key[1] if key else None), overrides)
    params = build(RobotParams, data, str(path))
    if "file" not in params.sources:
        params = replace(params, sources={**params.sources, "file": str(path)})
    if key is not None:
        with _BUILT_LOCK:
            if len(_BUILT) >= _BUILT_MAX:
                _BUILT.pop(next(iter(_BUILT)))
            _BUILT[key] = params
    return replace(params, sources=dict(params.sources))


@dataclass(frozen=True)
class ParamSets:
    """Every parameter file under configs/robots/, by subclass: loaded before a connect, so that
    the driver's I/O thread only looks one up (no YAML parsing there)."""

    by_subclass: dict[str, RobotParams]
    folder: str  # where they were looked for (for the error message)

    def for_subclass(self, subclass: str) -> RobotParams:
        """The set whose identity.subclass matches (case-insensitive), or a clear ConfigError."""
        found = self.by_subclass.get(subclass.lower())
        if found is not None:
            return found
        known = [p.identity.subclass for p in self.by_subclass.values()]
        raise ConfigError(
            f"no parameters for robot subclass {subclass!r} under {self.folder} "
            f"(known: {', '.join(known) or 'none'})"
        )


def load_param_sets() -> ParamSets:
    """Load every robots/*.yaml on the config search path (the file that wins for each name; the
    first file of a subclass wins; ConfigError on a bad file)."""
    table: dict[str, RobotParams] = {}
    for path in config_files("robots").values():
        params = load_robot_params(path)
        table.setdefault(params.identity.subclass.lower(), params)
    where = ", ".join(str(folder / "robots") for _, folder in search_path())
    return ParamSets(table, where)


def params_for_subclass(subclass: str) -> RobotParams:
    """The parameter set whose identity.subclass matches (case-insensitive), or a clear error."""
    return load_param_sets().for_subclass(subclass)
