"""Robot parameter sets (configs/robots/*.yaml), shared by the driver and the emulator.

One file per robot model. `identity` is what the firmware reports in SYNC2/CONFIG,
`client` is what the driver needs (the facts ARIA keeps in params/<subclass>.p),
`physical` is the paper's Table I, `firmware` is what the microcontroller runs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .config import bounded, build, load_yaml
from .errors import ConfigError
from .paths import config_files, resolve_config, search_path


@dataclass(frozen=True)
class Identity:
    name: str = "PatrolBot"
    robot_class: str = "Pioneer"
    subclass: str = "patrolbot-sh"
    serial: str = "EMU0001"
    firmware: str = "EMU-1.0"


@dataclass(frozen=True)
class ClientParams:
    """What the driver needs to interpret SIPs and shape commands (ARIA patrolbot-sh.p)."""

    max_velocity_mm_s: float = bounded(2200.0, gt=0, unit="mm/s")
    max_rot_velocity_deg_s: float = bounded(500.0, gt=0, unit="deg/s")
    max_accel_mm_s2: float = bounded(1000.0, gt=0, unit="mm/s^2")
    max_rot_accel_deg_s2: float = bounded(100.0, gt=0, unit="deg/s^2")
    vel2_divisor: int = bounded(20, min=1)
    angle_conv_rad: float = bounded(2 * math.pi / 4096, gt=0)
    dist_conv: float = bounded(1.0, gt=0)
    vel_conv: float = bounded(1.0, gt=0)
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
    """The paper's Table I (m, I, R, 2L)."""

    mass_kg: float = bounded(46.0, gt=0, unit="kg")
    inertia_kgm2: float = bounded(2.185, gt=0, unit="kg m^2")
    wheel_radius_m: float = bounded(0.095, gt=0, unit="m")
    half_track_m: float = bounded(0.24, gt=0, unit="m")

    @property
    def alpha(self) -> float:
        """1/(R m): forward acceleration per unit of u1 = tau_R + tau_L."""
        return 1.0 / (self.wheel_radius_m * self.mass_kg)

    @property
    def beta(self) -> float:
        """L/(R I): angular acceleration per unit of u2 = tau_R - tau_L."""
        return self.half_track_m / (self.wheel_radius_m * self.inertia_kgm2)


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


@dataclass(frozen=True)
class RobotParams:
    identity: Identity = field(default_factory=Identity)
    client: ClientParams = field(default_factory=ClientParams)
    physical: PhysicalParams = field(default_factory=PhysicalParams)
    firmware: FirmwareParams = field(default_factory=FirmwareParams)
    sources: dict[str, str] = field(default_factory=dict)


def load_robot_params(
    name_or_path: str | Path = "patrolbot", overrides: list[str] | None = None
) -> RobotParams:
    """Load a robot parameter file by name (configs/robots/NAME.yaml) or path."""
    from .config import apply_overrides

    path = resolve_config("robots", name_or_path)
    data = apply_overrides(load_yaml(path), overrides)
    return build(RobotParams, data, str(path))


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
