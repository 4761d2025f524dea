"""Shared pieces of the `patrolbot serve` tests: an emulator whose link records every command it
receives, an in-process service on a loopback Zenoh endpoint, and small Zenoh client helpers."""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass
from typing import Any

import zenoh
from helpers_zenoh import Collector, endpoint, free_port, loopback_conf, wait_until

from patrolbot.params import load_robot_params
from patrolbot.protocol.commands import Cmd, decode_command
from patrolbot.protocol.framing import PacketReader
from sim_server.listeners import Link
from sim_server.scenario import load_scenario
from sim_server.server import EmulatorServer

RID = "emu0001"


@dataclass(frozen=True)
class Seen:
    t: float  # host monotonic time the emulator received it
    cmd: int
    value: int | None


class RecordingLink(Link):
    """Passes bytes through unchanged and decodes every client command (time, number, value)."""

    def __init__(self) -> None:
        self.reader = PacketReader()
        self.seen: list[Seen] = []
        self._lock = threading.Lock()

    def inbound(self, data: bytes, now: float) -> bytes:
        for body in self.reader.feed(data):
            pkt = decode_command(body)
            with self._lock:
                self.seen.append(Seen(time.monotonic(), pkt.cmd, pkt.value))
        return data

    def commands(self, *cmds: int, since: float = 0.0) -> list[Seen]:
        with self._lock:
            return [s for s in self.seen if s.t >= since and (not cmds or s.cmd in cmds)]

    def motion(self, since: float = 0.0) -> list[Seen]:
        """VEL/RVEL/VEL2/ROTATE/MOVE/HEAD commands with a non-zero value."""
        moving = (Cmd.VEL, Cmd.RVEL, Cmd.VEL2, Cmd.ROTATE, Cmd.MOVE, Cmd.HEAD)
        return [s for s in self.commands(*moving, since=since) if s.value]


class Emulator:
    """One emulated robot over TCP on 127.0.0.1 with a RecordingLink."""

    def __init__(self, scenario: str = "nominal") -> None:
        self.link = RecordingLink()
        self.server = EmulatorServer(load_robot_params("patrolbot"), load_scenario(scenario), port=0,
                                     link_factory=lambda emu: self.link)
        self.server.start()
        self.url = "tcp://" + self.server.endpoints[0]["tcp"]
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


class ServiceThread:
    """A RobotService serving `url` in a thread, its Zenoh session listening on a free loopback port."""

    def __init__(self, url: str, zconf: zenoh.Config | None = None, *, log_path: str | None = None,
                 **options: Any) -> None:
        from patrolbot.robot import Robot
        from patrolbot.service import RobotService, ServiceOptions

        self.ep = endpoint(free_port())
        conf = zconf if zconf is not None else loopback_conf(listen=[self.ep])

        def open_robot() -> Robot:
            robot = Robot(url, lockstep=False, auto_reconnect=True, connect_timeout_s=5.0,
                          reconnect_initial_s=0.2, reconnect_max_s=1.0)
            robot.connect()
            return robot

        self.service = RobotService(open_robot, ServiceOptions(**options),
                                    zenoh_session=lambda: zenoh.open(conf), log_path=log_path)
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name="test-serve", daemon=True)
        self.thread.start()
        assert self.service.ready.wait(15), "the service did not become ready"

    def _run(self) -> None:
        try:
            self.service.serve()
        except BaseException as exc:  # surfaced by stop()
            self.error = exc

    def stop(self) -> None:
        self.service.request_stop()
        self.thread.join(10)
        assert not self.thread.is_alive(), "the service did not stop"
        if self.error is not None:
            raise self.error


def client(ep: str, mode: str = "client", **extra: Any) -> zenoh.Session:
    """A session connecting to `ep` (mode "peer" keeps retrying when `ep` is not up yet)."""
    return zenoh.open(loopback_conf(connect=[ep], mode=mode, extra=extra or None))


def wait_subscribed(session: zenoh.Session, col: Collector, stream: str = "state/pose",
                    timeout: float = 10.0) -> None:
    """Until the client's subscription sees state (declarations propagate asynchronously)."""
    assert wait_until(lambda: latest(col, stream) is not None, timeout), f"no {stream} within {timeout} s"


__all__ = ["RID", "Collector", "Emulator", "RecordingLink", "ServiceThread", "ask", "client", "endpoint",
           "free_port", "latest", "loopback_conf", "payloads", "put_json", "wait_subscribed", "wait_until"]
