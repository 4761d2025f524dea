"""The emulator's virtual clock: real time, scaled time (--speed X) or lockstep.

Virtual time is continuous across mode changes: a robot whose client switches to lockstep and
back keeps one monotonic time line. Real time comes from the caller (time.monotonic()), so
the clock itself is pure and testable.
"""

from __future__ import annotations

from enum import Enum


class ClockMode(Enum):
    REAL = "real"  # virtual advances with real time × speed (speed 1.0 = real time)
    LOCKSTEP = "lockstep"  # virtual stands still; only step() advances it


class VirtualClock:
    """Virtual seconds since power-on, anchored to a real monotonic time."""

    def __init__(self, real_now: float, speed: float = 1.0, start: float = 0.0) -> None:
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed!r}")
        self.speed = float(speed)
        self.mode = ClockMode.REAL
        self._anchor_real = real_now
        self._anchor_virtual = float(start)

    def now(self, real_now: float) -> float:
        """Virtual time at real time `real_now` (never goes backwards)."""
        if self.mode is ClockMode.LOCKSTEP:
            return self._anchor_virtual
        return self._anchor_virtual + max(0.0, real_now - self._anchor_real) * self.speed

    def to_real(self, virtual: float) -> float | None:
        """The real time at which virtual time `virtual` is reached (None in lockstep)."""
        if self.mode is ClockMode.LOCKSTEP:
            return None
        return self._anchor_real + (virtual - self._anchor_virtual) / self.speed

    def freeze(self, real_now: float) -> None:
        """Enter lockstep: virtual time stops at its current value."""
        if self.mode is ClockMode.LOCKSTEP:
            return
        self._anchor_virtual = self.now(real_now)
        self._anchor_real = real_now
        self.mode = ClockMode.LOCKSTEP

    def resume(self, real_now: float) -> None:
        """Leave lockstep: virtual time runs on from where it stood."""
        if self.mode is ClockMode.REAL:
            return
        self._anchor_real = real_now
        self.mode = ClockMode.REAL

    def step(self, dt: float) -> float:
        """Advance virtual time by dt seconds (lockstep only); returns the new time."""
        if self.mode is not ClockMode.LOCKSTEP:
            raise RuntimeError("step() is only valid in lockstep mode")
        if dt < 0:
            raise ValueError("dt must be >= 0")
        self._anchor_virtual += dt
        return self._anchor_virtual

    @property
    def lockstep(self) -> bool:
        return self.mode is ClockMode.LOCKSTEP
