"""`RobotOptions`: every knob of a `Robot`, as one value (checked once, before anything opens).

    Robot("tcp://127.0.0.1:8101", RobotOptions(auto_reconnect=True))
    Robot("tcp://127.0.0.1:8101", auto_reconnect=True)      # the same, as keywords

`effective(options, endpoint)` resolves the options left to the endpoint (None) into what the
session will ask for, once, when the `Robot` is made.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from ..errors import ConfigError
from ..params import RobotParams
from ..protocol.client import SessionTiming

if TYPE_CHECKING:  # the options alone do not load the transports (pyserial)
    from ..transport import Endpoint

POSE_SOURCES = ("sip", "encoder")
LOCKSTEP_SPIN_S = 0.002  # RobotOptions.lockstep_spin_s's default over TCP


@dataclass(frozen=True)
class RobotOptions:
    """How a Robot connects and behaves. None for lockstep/sim_stat/encoder: the default of the
    endpoint (an in-process emulator offers lockstep and SIMSTAT) or of the parameter set."""

    baud: int | None = None  # serial baud to start at (overrides the robot string's ?baud=)
    params: RobotParams | None = None  # fixed parameter set; None: chosen from the robot's subclass
    pose_source: str = "sip"  # sip | encoder
    lockstep: bool | None = None
    sim_stat: bool | None = None
    sim_truth: bool | None = None  # the emulator's full-precision truth packet (SIM_TRUTH 1)
    encoder: bool | None = None
    enable_motors: bool = True
    link_timeout_s: float = 0.5  # no SIP for this long: the link is lost
    connect_timeout_s: float = 12.0  # the whole handshake
    tcp_connect_timeout_s: float = 3.0  # one transport open
    auto_reconnect: bool = False
    reconnect_initial_s: float = 0.2
    reconnect_max_s: float = 5.0
    max_reconnect_attempts: int = 0  # 0: no limit
    timing: SessionTiming | None = None  # ARIA's handshake timings (tests shrink them)
    # ARIA pauses 70 ms between SYNC steps and 100 ms before OPEN, for the firmware's sake. A
    # client that asks for lockstep talks to an emulator (a robot refuses lockstep), which answers
    # at once: None = skip those pauses when lockstep is asked for over a byte stream (TCP,
    # sim://), keep them on serial lines; True/False = always/never. An explicit `timing` wins.
    fast_handshake: bool | None = None
    # Lockstep: after sending a step, poll the link this long (s) without sleeping before blocking
    # for the answer. The emulator in its own process answers within a few hundred microseconds, and
    # on a machine whose idle CPUs halt, a sleeping thread costs a wake-up each cycle (docs/
    # benchmarks.md: twice the speed). None = 2 ms over TCP to another process, 0 for sim:// (its
    # emulator thread needs our GIL) and serial lines; 0 = never.
    lockstep_spin_s: float | None = None
    queue_size: int = 1000  # states kept for a slow reader before the oldest is dropped
    robot_id: str | None = None  # default: the CONFIG serial (else SYNC2 name), lower-cased
    # What a refused motion command's warning tells the user to do: a program calls enable(True),
    # a service's user sends cmd/enable (`patrolbot serve` sets it), a teleop user presses r.
    enable_hint: str = "call enable(True)"
    # The protective layer (driver/protect.py): None = the parameter set's `protection.enabled` (on
    # by default); False turns it off for this Robot (logged as a warning at connect).
    protect: bool | None = None
    protect_clearance_m: float | None = None  # None: the parameter set's protection.clearance_m
    transport_options: Mapping[str, object] = field(default_factory=dict)  # for the endpoint's scheme

    def check(self) -> None:
        """ConfigError naming the first option out of range."""
        if self.pose_source not in POSE_SOURCES:
            raise ConfigError(f"pose_source must be 'sip' or 'encoder', got {self.pose_source!r}")
        for name in ("link_timeout_s", "connect_timeout_s", "tcp_connect_timeout_s", "reconnect_initial_s",
                     "reconnect_max_s"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be a positive number of seconds, got {v!r}")
        if self.max_reconnect_attempts < 0:
            raise ConfigError(f"max_reconnect_attempts must be >= 0, got {self.max_reconnect_attempts}")
        v = self.lockstep_spin_s
        if v is not None and not (isinstance(v, int | float) and math.isfinite(v) and 0 <= v <= 1):
            raise ConfigError(f"lockstep_spin_s must be 0..1 s or None, got {v!r}")
        if self.queue_size < 1:
            raise ConfigError(f"queue_size must be >= 1, got {self.queue_size}")
        c = self.protect_clearance_m
        if c is not None and not (isinstance(c, int | float) and math.isfinite(c) and 0 <= c <= 2):
            raise ConfigError(f"protect_clearance_m must be 0..2 m or None, got {c!r}")


@dataclass(frozen=True)
class Effective:
    """The options as they apply to one endpoint: every None resolved."""

    lockstep: bool
    sim_stat: bool
    sim_truth: bool
    timing: SessionTiming
    spin_s: float  # lockstep: how long to poll for the answer before blocking


def effective(options: RobotOptions, endpoint: Endpoint) -> Effective:
    """What `options` mean on `endpoint` (its defaults stand in for the options left at None)."""
    lockstep = endpoint.lockstep_default if options.lockstep is None else options.lockstep
    sim_stat = endpoint.sim_stat_default if options.sim_stat is None else options.sim_stat
    sim_truth = endpoint.sim_truth_default if options.sim_truth is None else options.sim_truth
    timing = replace(options.timing or SessionTiming(), sip_timeout_s=options.link_timeout_s)
    fast = options.fast_handshake
    if fast is None:
        fast = bool(lockstep) and not endpoint.serial
    if fast and options.timing is None:
        timing = replace(timing, sync_step_pause_s=0.0, open_delay_s=0.0)
    spin = options.lockstep_spin_s
    if spin is None:
        spin = 0.0 if endpoint.serial or endpoint.in_process else LOCKSTEP_SPIN_S
    return Effective(lockstep, sim_stat, sim_truth, timing, float(spin))
