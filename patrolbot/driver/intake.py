"""`StateIntake`: what the robot sends, turned into the states `next_state()` hands out.

Packets are decoded, paired into cycles (`CyclePairer`: which ENCODER/SIMSTAT/SimTruth go with
which SIP), then the `StateDecoder` and the encoder odometry make one `RobotState` per SIP; states
queue for the reader, the oldest dropped past `RobotOptions.queue_size` (counted in `missed`).
It also keeps what the connect learnt (parameter set, `RobotInfo`, `MotionLimits`). Every method
runs with the `Robot`'s lock held (`cond`), in whichever thread does the link's I/O.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable
from dataclasses import replace

from ..params import ParamSets, RobotParams
from ..protocol import client as cs
from ..protocol.packets import EncoderPacket, PacketType, SimStat, SimTruth, StandardSip
from .generic import complete, is_generic
from .identity import (
    MotionLimits,
    RobotInfo,
    choose_params,
    generic_warning,
    load_choices,
    motion_limits,
    robot_info,
)
from .logs import RateLimitedWarning, log
from .odometry import EncoderOdometry
from .options import RobotOptions
from .pairing import Cycle, CyclePairer, LateEncoder
from .state import (
    RateMeter,
    RobotState,
    StateDecoder,
    fitted_bumpers,
    truth_from_sim_truth,
    truth_from_simstat,
)


class StateIntake:
    """Packets in, states out (see the module docstring); also the identity learnt at connect."""

    def __init__(self, cond: threading.Condition, robot: str, options: RobotOptions, *, sim_stat: bool,
                 sim_truth: bool, warn: RateLimitedWarning) -> None:
        self._cond = cond
        self._robot = robot
        self._options = options
        self._warn = warn
        self.pairer = CyclePairer(encoder=options.encoder is not False, sim_stat=sim_stat,
                                  sim_truth=sim_truth)
        self.queue: deque[RobotState] = deque()
        self.latest: RobotState | None = None
        self.info: RobotInfo | None = None
        self.params: RobotParams | None = options.params
        self.limits: MotionLimits | None = None
        self.missed = 0  # states dropped from a full queue
        self.connect_seq = 0  # the state count when the last connect finished
        self.connects = 0  # handshakes finished (a new session holds none of the old one's setpoints)
        # called with each new state from the link (not the one flushed when it goes): the command
        # path's protective layer
        self.on_state: Callable[[RobotState], None] | None = None
        self.rate = RateMeter()
        self.last_sip_t: float | None = None
        self._param_sets: ParamSets | None = None
        self._told: set[str] = set()  # what was said once per Robot (the generic set, a mismatch)
        self._decoder: StateDecoder | None = None
        self._odom: EncoderOdometry | None = None

    @property
    def seq(self) -> int:
        """States decoded so far (over every session)."""
        return self._decoder.seq if self._decoder is not None else 0

    # ---- connect ---------------------------------------------------------------------------------

    def prepare(self) -> None:
        """Before a connect, in the caller's thread: load the parameter sets to choose from."""
        if self._param_sets is None:
            self._param_sets = load_choices(self._options.params)

    def restart(self, first: bool) -> None:
        """A fresh session: forget its half-paired cycle; after a reconnect the first SIP decides
        whether the motion carries over."""
        self.pairer.restart()
        if not first and self._decoder is not None:
            self._decoder.resync()

    def identified(self, ev: cs.Identified) -> RobotParams:
        """The robot said its subclass: its parameter set (the generic one when no file has it;
        said once, with how to add a file). A fixed set for another subclass is said once too."""
        fixed = self._options.params
        self.params = choose_params(fixed, self._param_sets, ev.subclass, name=ev.name,
                                    robot_class=ev.robot_class)
        if is_generic(self.params) and fixed is None:
            self._once("generic", f"{self._robot}: {generic_warning(ev.subclass, self._param_sets)}")
        elif fixed is not None and fixed.identity.subclass.lower() != ev.subclass.lower():
            self._once("fixed", f"{self._robot}: the robot reports subclass {ev.subclass!r}; using the "
                                f"parameter set given for it ({fixed.identity.subclass}, "
                                f"{fixed.sources.get('file', 'no file')}) as asked")
        return self.params

    def _once(self, key: str, message: str) -> None:
        if key not in self._told:
            self._told.add(key)
            log.warning("%s", message)

    def connected(self, ev: cs.Connected, opt: cs.SessionOptions) -> RobotInfo:
        """The handshake finished: decoder, odometry, limits and the streams to pair are set up."""
        params = self.params
        assert params is not None  # identified() ran first
        if is_generic(params):  # its limits, ramps, TicksMM and bumpers from the robot's CONFIG
            params = self.params = complete(params, ev.config)
        info = robot_info(self._robot, self._options.robot_id, ev, params)
        if self._decoder is None:
            self._decoder = StateDecoder(params.client, self._options.pose_source,
                                         bumpers=fitted_bumpers(params))
        if self._odom is None:
            self._odom = EncoderOdometry(info.ticks_mm, params.physical.half_track_m)
        else:
            self._odom.ticks_per_mm = info.ticks_mm
        self.limits = motion_limits(params, ev.config)
        self.pairer.expect(encoder=opt.request_encoder, sim_stat=opt.sim_stat, sim_truth=opt.sim_truth)
        self.info = info
        self.connect_seq = self._decoder.seq
        self.connects += 1
        return info

    # ---- packets and states ----------------------------------------------------------------------

    def packet(self, ev: cs.PacketReceived) -> None:
        """One server packet after OPEN; a malformed one is warned about and skipped, not fatal."""
        pt = ev.ptype
        try:
            if cs.is_sip(pt):
                sip = StandardSip.decode(ev.body)
                self.last_sip_t = ev.now
                self.rate.add(ev.now)
                out = self.pairer.sip(sip, ev.body, ev.now)
            elif pt == PacketType.ENCODER:
                enc = EncoderPacket.decode(ev.body)
                out = self.pairer.encoder(enc.left, enc.right)
            elif pt == PacketType.SIMSTAT:
                out = self.pairer.sim_stat(truth_from_simstat(SimStat.decode(ev.body)))
            elif pt == PacketType.SIM_TRUTH:
                out = self.pairer.sim_truth(truth_from_sim_truth(SimTruth.decode(ev.body)))
            else:
                return
        except ValueError as exc:  # ProtocolError
            self._warn.warn("bad-packet", f"{self._robot}: ignoring malformed packet 0x{pt:02X}: {exc}")
            return
        self.deliver(out)

    def due(self, now: float) -> None:
        """Hand on a SIP that waited long enough for its companions."""
        self.deliver(self.pairer.due(now))

    def flush(self) -> None:
        """The link is going: hand on the SIP still waiting, with what it has."""
        self.deliver(self.pairer.flush(), live=False)

    def went_stale(self) -> None:
        """The link was lost: the last state is marked stale."""
        if self.latest is not None:
            self.latest = replace(self.latest, stale=True)

    def deliver(self, items: list[Cycle | LateEncoder], live: bool = True) -> None:
        """Paired cycles become states (odometry, decoder, queue); late encoders feed the odometry.
        `live`: the link is up, so `on_state` may send (not for the SIP flushed as the link goes)."""
        for item in items:
            if isinstance(item, LateEncoder):
                if self._odom is not None:
                    self._odom.update(item.left, item.right)  # keep the odometry, skip the pairing
                continue
            assert self._decoder is not None
            enc_pose = None
            if self._decoder.after_reconnect(item.sip) and self._odom is not None:
                self._odom.resync()  # the firmware restarted: its tick counters did too
            if item.encoder is not None and self._odom is not None:
                enc_pose = self._odom.update(*item.encoder)
            elif self._odom is not None and self.pairer.seen_encoder:
                enc_pose = self._odom.pose
            st = self._decoder.decode(item.sip, item.raw, item.t, item.encoder, enc_pose, item.truth)
            self.latest = st
            if live and self.on_state is not None:
                self.on_state(st)
            if len(self.queue) >= self._options.queue_size:
                self.queue.popleft()
                self.missed += 1
            self.queue.append(st)
            self._cond.notify_all()
