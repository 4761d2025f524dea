"""When the emulated firmware acts on a command and when it samples the state a SIP reports.

Pure arithmetic on virtual time (seconds); no plant, no I/O. `firmware.py` asks it when a command
takes effect, `emulator.py` when to sample a cycle's packets and when to send the SIPs. The
integrator (`plant.py`) knows nothing of it. Two models (docs/emulator-timing.md):

* continuous (the default): a command takes effect `command_pickup_ms` after its last byte
  arrived; a SIP reports the state `sip_sample_age_ms` before it is sent.
* stage: as MobileSim/AMRISim's simulation loop, on `update_ms` boundaries. A command takes
  effect at the first update after it arrived (one that arrives after an update has run -- in
  lockstep, every command sent in answer to a cycle's SIP -- waits for the next one), and the SIP
  reports the state of the last update. SIPs are sent right after an update.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from patrolbot.params import FirmwareParams

from .scenario import Timing

_EPS = 1e-9  # cycle times are sums of 0.1 s steps: a boundary within 1 ns is that boundary


@dataclass(frozen=True)
class CommandTiming:
    """The timing model in force: built from the scenario's `timing` and the firmware parameters."""

    model: str = "continuous"
    update_s: float = 0.1
    pickup_s: float = 0.0
    sample_age_s: float = 0.0

    @classmethod
    def from_config(cls, timing: Timing, fw: FirmwareParams) -> CommandTiming:
        pickup = fw.command_pickup_ms if timing.command_pickup_ms is None else timing.command_pickup_ms
        age = fw.sip_sample_age_ms if timing.sip_sample_age_ms is None else timing.sip_sample_age_ms
        return cls(timing.model, timing.update_ms / 1000.0, pickup / 1000.0, age / 1000.0)

    @property
    def stage(self) -> bool:
        return self.model == "stage"

    @property
    def immediate(self) -> bool:
        """True when a command arriving at t takes effect at t (nothing to queue)."""
        return not self.stage and self.pickup_s <= 0.0

    def effect_time(self, arrived: float) -> float:
        """When a command whose last byte reached the firmware at `arrived` takes effect."""
        t = arrived + self.pickup_s
        if self.stage:
            return (math.floor(t / self.update_s + _EPS) + 1) * self.update_s
        return t

    def sample_time(self, send: float) -> float:
        """The instant whose state a SIP sent at `send` reports (never after `send`)."""
        if self.stage:
            return min(send, math.floor(send / self.update_s + _EPS) * self.update_s)
        return send - self.sample_age_s

    def first_sip(self, opened: float, cycle_s: float) -> float:
        """The first SIP time after OPEN: one cycle on, or (stage) the first update after that."""
        t = opened + cycle_s
        if self.stage:
            return math.ceil(t / self.update_s - _EPS) * self.update_s
        return t
