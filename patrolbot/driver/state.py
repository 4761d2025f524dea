"""Typed, timestamped robot state decoded from SIPs, and link health.

Pose follows ARIA's rules (arcos-protocol.md 4.4): X/Y are 15-bit counters differenced with
the +-4096 unwrap, theta is summed from raw deltas and normalised to (-pi, pi]; `theta_cont`
is the same heading unwrapped. The first SIP sets the pose to the firmware's own values
(X/Y read as signed 16-bit); after a reconnect the pose continues from where it was.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from .odometry import EncoderPose, normalize_angle

UNITS_PER_TURN = 4096  # THPOS units per revolution


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    theta: float

    def as_dict(self) -> dict[str, float]:
        return {"x": self.x, "y": self.y, "theta": self.theta}


@dataclass(frozen=True)
class Truth:
    """Emulator ground truth (m, rad), from SimTruth or SIMSTAT: the true pose in the emulator's world
    frame, which is its map's when `in_map` (SimTruth's flag; SIMSTAT cannot tell)."""

    x: float
    y: float
    theta: float
    raw: Any = None
    in_map: bool = False


@dataclass(frozen=True)
class RobotState:
    """One SIP's worth of state. Units: m, rad, m/s, rad/s, V; `t` is host monotonic seconds."""

    t: float
    robot_time: float  # s, from UCTIME (unwrapped) if present, else host time
    seq: int
    x: float
    y: float
    theta: float
    theta_cont: float
    v: float
    w: float
    v_left: float
    v_right: float
    battery_v: float
    battery_real_v: float | None
    state_of_charge: float | None
    charge_state: int | None
    stall_left: bool
    stall_right: bool
    bumpers_front: tuple[bool, ...]
    bumpers_rear: tuple[bool, ...]
    motors_enabled: bool
    estop_pressed: bool
    moving: bool
    flags: int
    stall_bumpers: int
    sonar: dict[int, float]  # index -> range, m (only the readings in this SIP)
    control_heading: float  # rad, firmware heading setpoint
    encoder_ticks: tuple[int, int] | None  # (left, right)
    enc_pose: EncoderPose | None
    truth: Truth | None
    raw_sip: bytes
    sip: Any = None  # the decoded patrolbot.protocol.packets.StandardSip
    stale: bool = False
    pose_source: str = "sip"

    @property
    def pose(self) -> Pose:
        """The selected pose source (`sip` or `encoder`)."""
        if self.pose_source == "encoder" and self.enc_pose is not None:
            return Pose(self.enc_pose.x, self.enc_pose.y, self.enc_pose.theta)
        return Pose(self.x, self.y, self.theta)


@dataclass(frozen=True)
class LinkHealth:
    state: str  # connecting | connected | lost | closed
    sip_rate_hz: float
    last_sip_age_s: float | None
    sips: int
    packets: int
    checksum_errors: int
    dropped_bytes: int
    reconnects: int
    refused_commands: int
    clipped_commands: int
    missed_states: int  # states dropped because the consumer fell behind the queue
    baud: int | None = None
    resteps: int = 0  # lockstep: SIM_STEPs re-sent because their cycle was late or lost
    duplicate_cycles: int = 0  # lockstep: cycles received twice after a re-step (dropped, not run twice)


class PoseTracker:
    """ARIA's X/Y/theta differencing (spec 4.4)."""

    def __init__(self, dist_conv: float = 1.0, angle_conv: float = 2 * math.pi / UNITS_PER_TURN):
        self.dist_conv = dist_conv
        self.angle_conv = angle_conv
        self._last: tuple[int, int, int] | None = None
        self._started = False
        self.x = self.y = 0.0  # mm
        self.theta = 0.0  # rad, normalised
        self.theta_cont = 0.0

    def resync(self) -> None:
        """Next SIP sets the reference without a delta (reconnect: the pose stays continuous)."""
        self._last = None

    def update(self, xpos: int, ypos: int, thpos: int) -> tuple[float, float, float, float]:
        """Feed raw XPOS, YPOS (u16), THPOS (i16); return (x m, y m, theta, theta_cont)."""
        x15, y15 = xpos & 0x7FFF, ypos & 0x7FFF
        if not self._started:
            # First SIP ever: start in the firmware's frame (16-bit signed, as AMRISim/emulator send).
            self.x = _i16(xpos) * self.dist_conv
            self.y = _i16(ypos) * self.dist_conv
            self.theta = normalize_angle(thpos * self.angle_conv)
            self.theta_cont = self.theta
            self._started = True
        elif self._last is not None:
            qx, qy = x15 - self._last[0], y15 - self._last[1]
            qx = qx - 32768 if qx > 4096 else qx + 32768 if qx < -4096 else qx
            qy = qy - 32768 if qy > 4096 else qy + 32768 if qy < -4096 else qy
            qth = thpos - self._last[2]  # ARIA applies no unwrap to theta: the sum is normalised
            self.x += qx * self.dist_conv
            self.y += qy * self.dist_conv
            self.theta = normalize_angle(self.theta + qth * self.angle_conv)
            # theta_cont: the shortest way round one revolution (less than half a turn per SIP)
            qc = (qth + UNITS_PER_TURN // 2) % UNITS_PER_TURN - UNITS_PER_TURN // 2
            self.theta_cont += qc * self.angle_conv
        self._last = (x15, y15, thpos)
        return self.x / 1000.0, self.y / 1000.0, self.theta, self.theta_cont


def _i16(v: int) -> int:
    v &= 0xFFFF
    return v - 0x10000 if v & 0x8000 else v


class ClockUnwrapper:
    """UCTIME (u32 microseconds, wrapping) -> monotonic seconds."""

    def __init__(self) -> None:
        self._last: int | None = None
        self._base = 0

    def update(self, us: int) -> float:
        us &= 0xFFFFFFFF
        if self._last is not None and us < self._last and self._last - us > 0x80000000:
            self._base += 1 << 32
        self._last = us
        return (self._base + us) / 1e6


@dataclass
class RateMeter:
    """SIP rate over a moving window of arrival times."""

    window_s: float = 2.0
    times: deque[float] = field(default_factory=deque)

    def add(self, t: float) -> None:
        self.times.append(t)
        while self.times and t - self.times[0] > self.window_s:
            self.times.popleft()

    def rate(self, now: float) -> float:
        while self.times and now - self.times[0] > self.window_s:
            self.times.popleft()
        if len(self.times) < 2:
            return 0.0
        span = self.times[-1] - self.times[0]
        return (len(self.times) - 1) / span if span > 0 else 0.0


def fitted_bumpers(params: Any) -> tuple[int, int]:
    """(front, rear) bump segments the SIP's bits stand for: a ring's count only where the model
    has that ring (`bumpers.front_ring` / `rear_ring`); the bits of a ring not fitted mean nothing."""
    cl, rings = params.client, params.bumpers
    return (cl.front_bumpers if rings.front_ring else 0, cl.rear_bumpers if rings.rear_ring else 0)


class StateDecoder:
    """Turns decoded SIPs (+ the ENCODER/SIMSTAT packets of the same cycle) into RobotStates.

    `bumpers`: the (front, rear) segments to decode (`fitted_bumpers`); None: the client counts."""

    def __init__(self, client_params: Any, pose_source: str = "sip",
                 bumpers: tuple[int, int] | None = None):
        self.p = client_params
        self.bumpers = bumpers if bumpers is not None else (client_params.front_bumpers,
                                                            client_params.rear_bumpers)
        self.pose_source = pose_source
        self.pose = PoseTracker(client_params.dist_conv, client_params.angle_conv_rad)
        self.clock = ClockUnwrapper()
        self.seq = 0

    def resync(self) -> None:
        """After a reconnect: the pose continues; see `after_reconnect` for the first SIP."""
        self._reconnected = True

    def after_reconnect(self, sip: Any) -> bool:
        """On the first SIP after a reconnect: True if the firmware restarted, or cannot be told
        not to have (no UCTIME): the SIP then becomes a fresh reference, as in ARIA. False when
        the robot clock moved on: the motion made while the link was down is kept."""
        if not getattr(self, "_reconnected", False):
            return False
        self._reconnected = False
        last, us = self.clock._last, sip.uctime
        if us is not None and last is not None and ((us - last) & 0xFFFFFFFF) < 0x80000000:
            return False
        self.pose.resync()
        return True

    def decode(self, sip: Any, raw: bytes, t: float, encoder: tuple[int, int] | None = None,
               enc_pose: EncoderPose | None = None, truth: Truth | None = None) -> RobotState:
        p = self.p
        self.after_reconnect(sip)  # no-op unless the runtime has not asked already
        x, y, th, th_cont = self.pose.update(sip.x, sip.y, sip.th)
        v_left = sip.left_vel * p.vel_conv / 1000.0
        v_right = sip.right_vel * p.vel_conv / 1000.0
        if sip.rot_vel is not None:
            w = math.radians(sip.rot_vel / 10.0)
        else:  # ARIA: (R - L)/2 x DiffConvFactor, in rad/s with wheel speeds in mm/s
            w = (sip.right_vel - sip.left_vel) * p.vel_conv / 2.0 * p.diff_conv
        robot_time = self.clock.update(sip.uctime) if sip.uctime is not None else t
        self.seq += 1
        sb = sip.stall_bumpers
        n_front, n_rear = self.bumpers
        front = tuple(bool(sb & (1 << (9 + i))) for i in range(n_front))
        rear = tuple(bool(sb & (1 << (1 + i))) for i in range(n_rear))
        return RobotState(
            t=t, robot_time=robot_time, seq=self.seq, x=x, y=y, theta=th, theta_cont=th_cont,
            v=(v_left + v_right) / 2.0, w=w, v_left=v_left, v_right=v_right,
            battery_v=sip.battery / 10.0,
            battery_real_v=None if sip.battery_x10 is None else sip.battery_x10 / 10.0,
            state_of_charge=None if sip.state_of_charge is None else float(sip.state_of_charge),
            charge_state=sip.charge_state,
            stall_left=bool(sb & 0x0001), stall_right=bool(sb & 0x0100),
            bumpers_front=front, bumpers_rear=rear,
            motors_enabled=bool(sip.flags & 0x0001), estop_pressed=bool(sip.flags & 0x0020),
            moving=bool(sip.moving), flags=sip.flags, stall_bumpers=sb,
            sonar={int(i): r * p.range_conv / 1000.0 for i, r in sip.sonar},
            control_heading=normalize_angle(sip.control * p.angle_conv_rad),
            encoder_ticks=encoder, enc_pose=enc_pose, truth=truth, raw_sip=raw, sip=sip,
            pose_source=self.pose_source,
        )


def truth_from_sim_truth(pkt: Any) -> Truth:
    """The emulator's full-precision truth (SimTruth: m, rad) -> Truth."""
    return Truth(pkt.x, pkt.y, normalize_angle(pkt.theta), pkt, bool(getattr(pkt, "in_map", False)))


def truth_from_simstat(sim: Any) -> Truth:
    """SIMSTAT true pose (mm, deg) -> Truth (m, rad)."""
    return Truth(sim.true_x / 1000.0, sim.true_y / 1000.0, normalize_angle(math.radians(sim.true_th)), sim)
