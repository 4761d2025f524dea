"""Emulator scenarios (configs/sim/*.yaml): uncertainties, disturbances and faults.

A `Scenario` is a frozen value loaded strictly with `patrolbot.config.build`; every bad key,
type or range is a one-line ConfigError naming the file and the key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path
from typing import Literal

from patrolbot.config import apply_overrides, bounded, build, load_yaml
from patrolbot.errors import ConfigError
from patrolbot.params import PhysicalParams, load_robot_params
from patrolbot.paths import resolve_config

# The paper's uncertainty bounds (section IV): |delta alpha| <= 0.033, |delta beta| <= 0.12.
ALPHA_BOUND = 0.033
BETA_BOUND = 0.12


@dataclass(frozen=True)
class Profile:
    """A time profile for an offset: constant, a step at `at_s`, or a sine."""

    kind: Literal["constant", "step", "sine"] = "constant"
    value: float = 0.0  # constant offset (before the step; the mean of the sine)
    at_s: float = bounded(0.0, min=0, unit="s")  # step time
    step_to: float = 0.0  # value from at_s on (kind: step)
    amplitude: float = 0.0  # kind: sine
    period_s: float = bounded(10.0, gt=0, unit="s")

    def at(self, t: float) -> float:
        """The offset at virtual time t (s)."""
        if self.kind == "constant":
            return self.value
        if self.kind == "step":
            return self.step_to if t >= self.at_s else self.value
        return self.value + self.amplitude * math.sin(2.0 * math.pi * t / self.period_s)

    def extremes(self) -> tuple[float, float]:
        """The lowest and highest value the profile ever takes."""
        if self.kind == "constant":
            return self.value, self.value
        if self.kind == "step":
            return min(self.value, self.step_to), max(self.value, self.step_to)
        a = abs(self.amplitude)
        return self.value - a, self.value + a

    @cached_property  # the profile never changes (frozen), the plant asks at every step batch
    def varies(self) -> bool:
        lo, hi = self.extremes()
        return lo != hi


@dataclass(frozen=True)
class Uncertainty:
    """Mass/inertia offsets (kg, kg m^2) and/or direct alpha/beta offsets, checked against the paper."""

    delta_mass_kg: Profile = field(default_factory=Profile)
    delta_inertia_kgm2: Profile = field(default_factory=Profile)
    # Case B of the paper: the inertia grows in proportion to the mass (I = I0 * m / m0).
    inertia_scales_with_mass: bool = False
    delta_alpha: Profile = field(default_factory=Profile)  # added to alpha = 1/(R m)
    delta_beta: Profile = field(default_factory=Profile)  # added to beta = L/(R I)
    allow_out_of_bounds: bool = False

    @cached_property  # as Profile.varies
    def varies(self) -> bool:
        return any(p.varies for p in (self.delta_mass_kg, self.delta_inertia_kgm2,
                                      self.delta_alpha, self.delta_beta))

    def alpha_beta(self, phys: PhysicalParams, t: float) -> tuple[float, float]:
        """The plant's alpha and beta at time t (the model (7) gains)."""
        m = phys.mass_kg + self.delta_mass_kg.at(t)
        inertia = phys.inertia_kgm2 * (m / phys.mass_kg if self.inertia_scales_with_mass else 1.0)
        inertia += self.delta_inertia_kgm2.at(t)
        r, half_track = phys.wheel_radius_m, phys.half_track_m
        alpha = 1.0 / (r * m) + self.delta_alpha.at(t)
        beta = half_track / (r * inertia) + self.delta_beta.at(t)
        return alpha, beta

    def delta_range(self, phys: PhysicalParams) -> tuple[float, float, float, float]:
        """(min dalpha, max dalpha, min dbeta, max dbeta) over every combination of extremes."""
        a0, b0 = phys.alpha, phys.beta
        das, dbs = [], []
        for dm in self.delta_mass_kg.extremes():
            for di in self.delta_inertia_kgm2.extremes():
                for da in self.delta_alpha.extremes():
                    for db in self.delta_beta.extremes():
                        u = replace(self, delta_mass_kg=Profile(value=dm),
                                    delta_inertia_kgm2=Profile(value=di),
                                    delta_alpha=Profile(value=da), delta_beta=Profile(value=db))
                        a, b = u.alpha_beta(phys, 0.0)
                        das.append(a - a0)
                        dbs.append(b - b0)
        return min(das), max(das), min(dbs), max(dbs)


@dataclass(frozen=True)
class Geometry:
    """True wheel radii and track vs the nominal values the firmware odometry uses (percent)."""

    left_radius_pct: float = bounded(0.0, min=-20, max=20, unit="%")
    right_radius_pct: float = bounded(0.0, min=-20, max=20, unit="%")
    track_pct: float = bounded(0.0, min=-20, max=20, unit="%")


@dataclass(frozen=True)
class Slip:
    """Per-wheel multiplicative ground-contact noise N(0, sigma), redrawn every `period_s`."""

    sigma: float = bounded(0.0, min=0, max=0.5)  # 0.01 = 1 %
    period_s: float = bounded(0.1, gt=0, max=10, unit="s")


@dataclass(frozen=True)
class Push:
    """A lateral (body-frame, + = left) slip velocity for a while, e.g. a shove."""

    at_s: float = bounded(0.0, min=0, unit="s")
    duration_s: float = bounded(0.5, gt=0, unit="s")
    lateral_m_s: float = bounded(0.2, min=-5, max=5, unit="m/s")


@dataclass(frozen=True)
class Friction:
    """Per-wheel Coulomb and viscous friction torques (0 = none)."""

    coulomb_nm: float = bounded(0.0, min=0, unit="N m")
    viscous_nm_s: float = bounded(0.0, min=0, unit="N m s/rad")


@dataclass(frozen=True)
class Latency:
    """Command latency: a command received at t takes effect at t + delay +/- jitter (uniform)."""

    delay_ms: float = bounded(0.0, min=0, max=5000, unit="ms")
    jitter_ms: float = bounded(0.0, min=0, max=5000, unit="ms")


@dataclass(frozen=True)
class MainLoop:
    """The host times of AMRISim's main loop (`timing.loop: amrisim`, sim_server/amrisim_loop.py).

    They are the simulator host's, not its code's, so assumed: the sleep overshoot from Linux's
    default timer slack (50 us), the run times small for one robot in an empty world, the reply
    time that of patrolbot's own loop measured against the emulator (about 1 ms, SIP in to
    command out). A faster Stage update or a slower client changes which replies make the update.
    """

    overshoot_ms: float = bounded(0.05, min=0, max=20, unit="ms")  # a sleep wakes this late, + U(0, this)
    update_run_ms: float = bounded(0.5, min=0, max=50, unit="ms")  # the Stage update's own run time
    output_run_ms: float = bounded(0.05, min=0, max=20, unit="ms")  # sending the SIPs
    input_run_ms: float = bounded(0.03, min=0, max=20, unit="ms")  # reading the clients' input
    reply_min_ms: float = bounded(0.5, min=0, max=99, unit="ms")  # lockstep: the client answers a SIP
    reply_max_ms: float = bounded(1.5, min=0, max=99, unit="ms")  # after U(min, max)

    def __post_init__(self) -> None:
        if self.reply_max_ms < self.reply_min_ms:
            raise ValueError("main_loop: reply_max_ms is below reply_min_ms")


@dataclass(frozen=True)
class Timing:
    """When the firmware acts on a command and when it samples the state a SIP reports
    (sim_server/timing.py, docs/emulator-timing.md).

    continuous: a command takes effect `command_pickup_ms` after its last byte arrived; a SIP
    reports the state `sip_sample_age_ms` before it is sent. stage: as MobileSim/AMRISim's
    simulation loop, commands take effect and the state is sampled on `update_ms` boundaries
    (a command arriving after an update waits for the next one; the SIP reports the pose of the
    last update). null: the robot's firmware parameter.

    stage also stands for the independent simulator's other habits (AMRISim: Stage behind its
    Pioneer emulation), each a key (null: on with the stage model, off otherwise):
    velocity: stage steps the velocity once per update, by at most the acceleration times the
    update step, a small change at once, never above `max_speed_m_s` / `max_rot_speed_rad_s`
    (Stage's position model; null: the emulated model's own, its file's `simulator` section);
    ramp is a uARCS firmware's continuous ramp.
    sip_before_update: the SIP leaves just before the update of its instant, so it reports the
    update before (the simulator's main loop; a reply then acts one cycle later still).
    sip_resolution: whole_degrees fills the SIP as that simulator does (heading and turn rate in
    whole degrees); firmware keeps ARCOS's 4096ths of a turn and 0.1 deg/s.
    motion: stage moves the body by the stepped velocity itself, once per update (Stage's
    position model has no wheels; the SIP reports that velocity), and reads commands after the
    update as that simulator does; wheels drives the firmware's wheel loops and model (7).
    loop (motion stage): amrisim runs the simulator's main loop (`main_loop` times), whose update
    drifts against the SIP, so a reply is used two or three SIPs on; fixed keeps the update right
    after the SIP and every reply three SIPs on.
    """

    model: Literal["continuous", "stage"] = "continuous"
    update_ms: float = bounded(100.0, gt=0, max=1000, unit="ms")
    command_pickup_ms: float | None = bounded(None, min=0, max=1000, unit="ms")
    sip_sample_age_ms: float | None = bounded(None, min=0, max=100, unit="ms")
    velocity: Literal["ramp", "stage"] | None = None
    sip_before_update: bool | None = None
    sip_resolution: Literal["firmware", "whole_degrees"] | None = None
    motion: Literal["wheels", "stage"] | None = None
    loop: Literal["fixed", "amrisim"] | None = None
    main_loop: MainLoop = field(default_factory=MainLoop)
    # the simulator's hard limits; null: the emulated model's (its file's simulator section:
    # AMRISim PioneerRobotModels.world.inc, that model's max_speed)
    max_speed_m_s: float | None = bounded(None, gt=0, max=10, unit="m/s")
    max_rot_speed_rad_s: float | None = bounded(None, gt=0, max=20, unit="rad/s")


@dataclass(frozen=True)
class OdometryNoise:
    """Odometry error drawn afresh every update (Stage's `random_each_update` mode): over each
    `timing.update_ms` the odometry's distance is scaled by 1 + U(-x, x) and its turn by
    1 + U(-theta, theta); the true motion is not. Off (`mode: none`) unless a scenario asks."""

    mode: Literal["none", "each_update"] = "none"
    x: float = bounded(0.0075, min=0, max=0.5)  # m of error per m moved (AMRISim odom_error x)
    theta: float = bounded(0.000131, min=0, max=0.5)  # rad per rad turned (odom_error a: 0.0075 deg)


@dataclass(frozen=True)
class Wire:
    """Serial-line timing (sim_server/wire.py): every byte takes bits_per_byte/baud seconds.

    With `pace: true` the emulator sends each packet when its last byte would have left a UART at
    the line's baud (real time), and a command takes effect only once its last byte has arrived
    (virtual time, so lockstep sees the same delays). The line starts at `baud`; HOSTBAUD switches
    it (`hostbaud: false`: the firmware ignores HOSTBAUD). Packets only an emulator sends (SIMSTAT,
    SimTruth, the lockstep acks) take no line time: a real robot does not send them.
    """

    pace: bool = False
    baud: int = bounded(9600, choices=(9600, 19200, 38400, 57600, 115200))
    hostbaud: bool = True
    bits_per_byte: int = bounded(10, min=8, max=12)  # 8N1: start + 8 data + stop


@dataclass(frozen=True)
class Battery:
    """Battery model: start voltage and sag rate (null = the robot parameters)."""

    start_v: float | None = bounded(None, gt=0, max=60, unit="V")
    sag_v_per_h: float | None = bounded(None, min=0, unit="V/h")


@dataclass(frozen=True)
class EStop:
    """The robot's e-stop button: pressed at `pressed_at_s`, released at `released_at_s` (null: never)."""

    pressed_at_s: float | None = bounded(None, min=0, unit="s")
    released_at_s: float | None = bounded(None, min=0, unit="s")


@dataclass(frozen=True)
class Drive:
    """Low-level drive details the robot parameters do not carry."""

    stall_time_s: float = bounded(0.5, gt=0, unit="s")  # saturated this long -> stall bit
    stall_error_rad_s: float = bounded(1.0, gt=0, unit="rad/s")  # ... while the speed error is this big
    disabled_damping_nm_s: float = bounded(2.0, min=0, unit="N m s/rad")  # motor off: back-EMF drag


@dataclass(frozen=True)
class Faults:
    """Link faults, applied by the emulator's I/O side (all off by default)."""

    packet_loss_pct: float = bounded(0.0, min=0, max=100, unit="%")  # server->client packets dropped
    corrupt_pct: float = bounded(0.0, min=0, max=100, unit="%")  # packets with one flipped byte
    link_latency_ms: float = bounded(0.0, min=0, max=10000, unit="ms")  # extra delay on sent bytes
    link_jitter_ms: float = bounded(0.0, min=0, max=10000, unit="ms")
    fragment_bytes: int = bounded(0, min=0, max=258)  # >0: write in chunks of at most this many bytes
    fragment_min_bytes: int = bounded(1, min=1, max=258)  # ... and at least this many (random between)
    drop_at_s: float | None = bounded(None, min=0, unit="s")  # link goes silent at this robot time ...
    drop_for_s: float = bounded(0.0, min=0, max=3600, unit="s")  # ... for this long (wall time)
    crash_at_s: float | None = bounded(None, min=0, unit="s")  # emulator dies abruptly (robot time) ...
    # ... and back after this long (wall time) in the power-on state (null: never)
    restart_after_s: float | None = bounded(1.0, min=0, max=3600, unit="s")
    # Plant fault (sim_server/faults.py): a wheel blocked, e.g. against an obstacle; the PI then
    # saturates and the SIP stall bit follows after drive.stall_time_s.
    stall_at_s: float | None = bounded(None, min=0, unit="s")
    stall_for_s: float = bounded(0.0, min=0, unit="s")
    stall_wheel: Literal["left", "right", "both"] = "left"


@dataclass(frozen=True)
class WorldSonar:
    """What the sonar reads in a map (sim_server/world.py, docs/world.md). single: one ray per
    transducer, every transducer in every SIP (as AMRISim); beam: a beam of rays, no echo from a
    wall met at a glancing angle, the transducers firing in turn every `cycle_ms` (a SIP carries the
    readings fired since the one before); none: no readings."""

    model: Literal["single", "beam", "none"] = "single"
    noise_m: float = bounded(0.0, min=0, max=0.1, unit="m")  # uniform +-; AMRISim uses 0.0005
    per_sip: int | None = bounded(None, min=1, max=32)  # at most this many readings a SIP, in turn
    beam_deg: float = bounded(30.0, min=0, max=179, unit="deg")
    rays: int = bounded(7, min=1, max=31)
    max_incidence_deg: float = bounded(35.0, gt=0, max=90, unit="deg")
    cycle_ms: float = bounded(40.0, gt=0, max=1000, unit="ms")  # one firing (CONFIG SonarCycle)
    order: list[list[int]] | None = None  # firing groups (null: one transducer at a time, by number)


@dataclass(frozen=True)
class WorldSettings:
    """The emulated robot's surroundings: a map (walls, scan points, boxes) it senses and touches."""

    map: str | None = None  # a name under configs/maps/ or a .map path (relative: to the scenario file)
    start: tuple[float, float, float] | None = None  # x m, y m, heading deg in the map; null: RobotHome
    sonar: WorldSonar = field(default_factory=WorldSonar)
    bumpers: bool = True  # the bump ring closes its bits on contact (false: none, as AMRISim)


@dataclass(frozen=True)
class Scenario:
    """Everything that makes one emulator run differ from the nominal robot."""

    name: str = "nominal"
    description: str = ""
    # The robot model this scenario runs (a subclass such as p3dx-sh, or a configs/robots/ name);
    # null: the one the command names (`--model`, `sim://?model=`), else the PatrolBot.
    robot_model: str | None = None
    seed: int | None = None  # overrides the Firmware seed when set
    # truth x m, y m, theta deg (the same as world.start; null: the map's RobotHome, else the origin)
    start_pose: tuple[float, float, float] | None = None
    uncertainty: Uncertainty = field(default_factory=Uncertainty)
    geometry: Geometry = field(default_factory=Geometry)
    slip: Slip = field(default_factory=Slip)
    pushes: list[Push] = field(default_factory=list)
    friction: Friction = field(default_factory=Friction)
    latency: Latency = field(default_factory=Latency)
    timing: Timing = field(default_factory=Timing)
    odometry_noise: OdometryNoise = field(default_factory=OdometryNoise)
    wire: Wire = field(default_factory=Wire)
    battery: Battery = field(default_factory=Battery)
    estop: EStop = field(default_factory=EStop)
    drive: Drive = field(default_factory=Drive)
    faults: Faults = field(default_factory=Faults)
    world: WorldSettings = field(default_factory=WorldSettings)
    source: str = ""  # the file it came from (set by load_scenario)

    @property
    def start(self) -> tuple[float, float, float] | None:
        """The start pose asked for (x m, y m, heading deg): world.start or start_pose, or None."""
        return self.world.start if self.world.start is not None else self.start_pose

    def map_path(self) -> Path | None:
        """The map file world.map names (a name on the search path, or a path; a relative path is
        taken from the scenario file's folder when it is there), or None. ConfigError if missing."""
        name = self.world.map
        if name is None:
            return None
        if self.source and not Path(name).is_absolute():
            beside = Path(self.source).parent / name
            if beside.is_file():
                return beside
        try:
            return resolve_config("maps", name, (".map",))
        except ConfigError as exc:
            raise ConfigError(f"{self.source or 'scenario'}: world.map: {exc}") from None


def with_start(sc: Scenario, start: tuple[float, float, float] | None) -> Scenario:
    """The scenario with its start pose (x m, y m, heading deg; in the map when there is one) replaced
    (None: left as it is); what `--start` does."""
    if start is None:
        return sc
    x, y, deg = (float(v) for v in start)
    return replace(sc, start_pose=None, world=replace(sc.world, start=(x, y, deg)))


def check_scenario(sc: Scenario, phys: PhysicalParams, where: str) -> None:
    """Refuse uncertainties outside the paper's bounds unless allowed; alpha, beta must stay > 0."""
    u = sc.uncertainty
    m_min = phys.mass_kg + u.delta_mass_kg.extremes()[0]
    i_min = phys.inertia_kgm2 * (m_min / phys.mass_kg if u.inertia_scales_with_mass else 1.0)
    if m_min <= 0 or i_min + u.delta_inertia_kgm2.extremes()[0] <= 0:
        raise ConfigError(f"{where}: uncertainty: the offsets make the mass or inertia non-positive")
    dmin, dmax, bmin, bmax = u.delta_range(phys)
    if phys.alpha + dmin <= 0 or phys.beta + bmin <= 0:
        raise ConfigError(f"{where}: uncertainty: the offsets make alpha or beta non-positive")
    if u.allow_out_of_bounds:
        return
    eps = 1e-9
    if max(-dmin, dmax) > ALPHA_BOUND + eps:
        raise ConfigError(
            f"{where}: uncertainty: |delta alpha| reaches {max(-dmin, dmax):.4f}, outside the paper's "
            f"bound {ALPHA_BOUND} (set uncertainty.allow_out_of_bounds: true to allow it)"
        )
    if max(-bmin, bmax) > BETA_BOUND + eps:
        raise ConfigError(
            f"{where}: uncertainty: |delta beta| reaches {max(-bmin, bmax):.4f}, outside the paper's "
            f"bound {BETA_BOUND} (set uncertainty.allow_out_of_bounds: true to allow it)"
        )


def load_scenario(
    name_or_path: str | Path = "nominal",
    overrides: list[str] | None = None,
    phys: PhysicalParams | None = None,
) -> Scenario:
    """Load configs/sim/NAME.yaml (or a path), apply `a.b=value` overrides and validate (against
    `phys`, else the physical parameters of the scenario's robot_model, else the PatrolBot's)."""
    path = resolve_config("sim", name_or_path)
    data = apply_overrides(load_yaml(path), overrides)
    if "source" in data:
        raise ConfigError(f"{path}: unknown key 'source' (it is set by the loader)")
    where = str(path)
    sc = build(Scenario, data, where)
    if sc.start_pose is not None and sc.world.start is not None:
        raise ConfigError(f"{where}: start_pose and world.start both give the start pose: keep one")
    if phys is None and sc.robot_model is not None:
        try:
            phys = load_robot_params(sc.robot_model).physical
        except ConfigError as exc:
            raise ConfigError(f"{where}: robot_model: {exc}") from None
    check_scenario(sc, phys or PhysicalParams(), where)
    return replace(sc, source=where)
