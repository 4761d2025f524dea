"""Shared pieces of the `patrolbot serve` tests: an emulator whose link records every command it
receives, an in-process service on a loopback Zenoh endpoint, and small Zenoh client helpers."""

from __future__ import annotations

import json
import threading
from typing import Any

import zenoh
from helpers_emu import CommandRecorder, Seen, start_emulator, tcp_url
from helpers_zenoh import Collector, endpoint, free_port, loopback_conf, wait_until

RID = "emu0001"


RecordingLink = CommandRecorder  # the emulator link that records every command (helpers_emu)


class Emulator:
    """One emulated robot (`params`: its model) over TCP on 127.0.0.1 with a RecordingLink."""

    def __init__(self, scenario: str = "nominal", params: str = "patrolbot") -> None:
        self.link = RecordingLink()
        self.server = start_emulator(scenario, params=params, link_factory=lambda emu: self.link)
        self.url = tcp_url(self.server)
        self.emu = self.server.robot(0)

    def truth(self) -> tuple[float, float, float]:
        return self.emu.truth()

    def speed(self) -> tuple[float, float]:
        with self.emu.lock:
            return self.emu.firmware.truth_velocity

    def stop(self) -> None:
        self.server.stop()


def put_json(session: zenoh.Session, key: str, payload: Any) -> None:
    session.put(key, payload if isinstance(payload, bytes) else json.dumps(payload).encode())


def ask(session: zenoh.Session, key: str, payload: Any = b"", timeout: float = 3.0) -> tuple[bool, dict]:
    """A command sent with get: (ok, the service's JSON acknowledgement)."""
    data = payload if isinstance(payload, bytes) else json.dumps(payload).encode()
    replies = list(session.get(key, payload=data, timeout=timeout))
    assert len(replies) == 1, f"{key}: expected one reply, got {len(replies)}"
    r = replies[0]
    if r.ok is not None:
        return True, json.loads(r.ok.payload.to_bytes())
    return False, json.loads(r.err.payload.to_bytes())


def latest(col: Collector, stream: str, robot: str = RID) -> dict | None:
    key = f"patrolbot/{robot}/{stream}"
    with col._lock:
        for k, _, data in reversed(col.samples):
            if k == key:
                return json.loads(data)
    return None


def payloads(col: Collector, stream: str, robot: str = RID) -> list[dict]:
    key = f"patrolbot/{robot}/{stream}"
    with col._lock:
        return [json.loads(d) for k, _, d in col.samples if k == key]


class ServingThread:
    """Runs `service.serve()` in a thread until `stop()`; an error it raised is raised by `stop()`."""

    def __init__(self, service: Any, name: str = "test-serve", ready_s: float = 15.0,
                 stop_s: float = 10.0) -> None:
        self.service = service
        self.error: BaseException | None = None
        self._stop_s = stop_s
        self.thread = threading.Thread(target=self._run, name=name, daemon=True)
        self.thread.start()
        assert self.service.ready.wait(ready_s), "the service did not become ready"

    def _run(self) -> None:
        try:
            self.service.serve()
        except BaseException as exc:  # surfaced by stop()
            self.error = exc

    def stop(self) -> None:
        self.service.request_stop()
        self.thread.join(self._stop_s)
        assert not self.thread.is_alive(), "the service did not stop"
        if self.error is not None:
            raise self.error


class ServiceThread(ServingThread):
    """A RobotService serving `url` in a thread, its Zenoh session listening on a free loopback port."""

    def __init__(self, url: str, zconf: zenoh.Config | None = None, *, log_path: str | None = None,
                 **options: Any) -> None:
        from patrolbot.driver.robot import Robot
        from patrolbot.service import RobotService, ServiceOptions

        self.ep = endpoint(free_port())
        conf = zconf if zconf is not None else loopback_conf(listen=[self.ep])

        def open_robot() -> Robot:
            robot = Robot(url, lockstep=False, auto_reconnect=True, connect_timeout_s=5.0,
                          reconnect_initial_s=0.2, reconnect_max_s=1.0)
            robot.connect()
            return robot

        super().__init__(RobotService(open_robot, ServiceOptions(**options),
                                      zenoh_session=lambda: zenoh.open(conf), log_path=log_path))


def client(ep: str, mode: str = "client", **extra: Any) -> zenoh.Session:
    """A session connecting to `ep` (mode "peer" keeps retrying when `ep` is not up yet)."""
    return zenoh.open(loopback_conf(connect=[ep], mode=mode, extra=extra or None))


def wait_subscribed(session: zenoh.Session, col: Collector, stream: str = "state/pose",
                    timeout: float = 10.0) -> None:
    """Until the client's subscription sees state (declarations propagate asynchronously)."""
    assert wait_until(lambda: latest(col, stream) is not None, timeout), f"no {stream} within {timeout} s"


__all__ = ["RID", "Collector", "Emulator", "RecordingLink", "Seen", "ServiceThread", "ask", "client",
           "endpoint", "free_port", "latest", "loopback_conf", "payloads", "put_json", "wait_subscribed",
           "wait_until"]
