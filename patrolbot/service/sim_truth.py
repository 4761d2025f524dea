"""The emulator's ground truth on Zenoh (`patrolbot/<robot>/sim/truth`), for `patrolbot sim`, and
the map the emulator runs in (viz/map, viz/map_points: once per robot, latched by the sinks).

A sampler thread reads each emulated robot's truth once per SIP period of virtual time (brief
reads under the robot's lock; the emulator never waits for Zenoh) and hands the record to a
non-blocking ZenohSink. In lockstep it samples at most once per SIP period of wall time, and
only when the virtual clock moved.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from ..telemetry import records as rec

log = logging.getLogger("patrolbot.sim")


class TruthPublisher:
    """Publishes sim/truth for every robot of a started `EmulatorServer` on `session` (or None),
    and to `extra_sinks` (e.g. the Foxglove live view), with the scene records derived from it
    (viz/truth, viz/truth_path: telemetry.viz)."""

    def __init__(self, server: Any, session: Any, extra_sinks: list[Any] | None = None,
                 robot_sinks: Callable[[str], list[Any]] | None = None) -> None:
        """`extra_sinks` get every robot's records (e.g. the Foxglove live view); `robot_sinks(robot_id)`
        adds sinks for one robot (e.g. its ROS 2 node). All are closed here too."""
        from ..telemetry.bus import TelemetryBus
        from ..telemetry.viz import attach_viz
        from ..telemetry.zenoh_sink import ZenohSink

        self.server = server
        self.session = session
        self.emulators = [server.robot(i) for i in range(server.robots)]
        self.sinks = [ZenohSink(None, emu.robot_id, "emulator", session=session) if session is not None
                      else None for emu in self.emulators]
        self.extra_sinks = [s for s in extra_sinks or [] if s is not None]
        self.buses = []
        world = getattr(server, "world", None)
        self.map = None if world is None else world.map  # the emulator's world frame is then the map's
        for emu, sink in zip(self.emulators, self.sinks):
            own = list(robot_sinks(emu.robot_id)) if robot_sinks is not None else []
            bus = TelemetryBus(emu.robot_id, [s for s in (sink, *own, *self.extra_sinks) if s is not None])
            attach_viz(bus, truth_frame="map" if self.map is not None else "odom")
            self.buses.append(bus)
        self.published = 0
        cycle = self.emulators[0].sip_cycle_s if self.emulators else 0.1
        # the SIP period in wall time (scaled clocks run faster); lockstep samples at the nominal one
        self.period_s = cycle if server.allow_lockstep else cycle / server.speed
        self._last_vt: list[float | None] = [None] * len(self.emulators)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sim-truth", daemon=True)

    def start(self) -> TruthPublisher:
        if self.map is not None:  # once per robot: latched by the sinks (a Zenoh get, a Foxglove subscribe)
            from ..telemetry.mapview import map_records

            t = time.time_ns()
            for emu, bus in zip(self.emulators, self.buses):
                bus.write_many(map_records(emu.robot_id, self.map, t))
        self._thread.start()
        return self

    def sample(self) -> int:
        """Publish one truth record per robot whose clock moved since the last sample; how many."""
        n = 0
        for i, (emu, bus) in enumerate(zip(self.emulators, self.buses)):
            with emu.lock:
                fw = emu.firmware
                vt = fw.now
                x, y, th = fw.truth
                v, w = fw.truth_velocity
                in_map = fw.world is not None
            if vt == self._last_vt[i]:
                continue
            self._last_vt[i] = vt
            t = time.time_ns()
            payload = rec.sim_truth(t, vt, x, y, th, v, w, (x, y, th) if in_map else None)
            bus.write(rec.make_record(emu.robot_id, "sim/truth", payload, t))
            n += 1
        self.published += n
        return n

    def _run(self) -> None:
        next_t = time.monotonic()
        while not self._stop.is_set():
            try:
                self.sample()
            except Exception as exc:  # telemetry must never take the emulator down
                log.warning("sim/truth sample failed: %s", exc)
            next_t += self.period_s
            delay = next_t - time.monotonic()
            if delay < 0:  # fell behind (a stalled machine): skip, do not burst
                next_t, delay = time.monotonic(), 0.0
            self._stop.wait(delay)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)
        for bus in self.buses:
            bus.close()  # the Zenoh sinks; a shared extra sink is closed once (idempotent)
