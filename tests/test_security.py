"""`serve` with the secured Zenoh profile (configs/zenoh/secured.json5 over tcp/127.0.0.1, the
usrpwd dictionary users.txt): no login, no session; a viewer reads state but its commands never
reach the robot; an operator's do."""

from __future__ import annotations

import time

import pytest
import zenoh
from helpers_serve import (
    RID,
    Collector,
    Emulator,
    ServiceThread,
    endpoint,
    free_port,
    latest,
    loopback_conf,
    put_json,
    wait_until,
)

from patrolbot.paths import bundled_dir
from patrolbot.protocol.commands import Cmd

# real time, subprocesses or full runs: not in the fast subset (pytest -m "not slow")
pytestmark = pytest.mark.slow

SECURED = str(bundled_dir() / "zenoh" / "secured.json5")
USERS = bundled_dir() / "zenoh" / "users.txt"
CMD = f"patrolbot/{RID}/cmd"


def creds(user: str) -> dict[str, str]:
    passwords = dict(line.split(":", 1) for line in USERS.read_text().split())
    return {"transport/auth/usrpwd/user": user, "transport/auth/usrpwd/password": passwords[user]}


def login(ep: str, user: str | None, **extra) -> zenoh.Config:
    return loopback_conf(connect=[ep], mode="client", extra={**(creds(user) if user else {}), **extra})


@pytest.fixture()
def secured():
    ep = endpoint(free_port())
    # the robot's side: the shipped profile, its TLS endpoint swapped for tcp on loopback
    conf = loopback_conf(listen=[ep], config_file=SECURED,
                         extra={"transport/auth/usrpwd/dictionary_file": str(USERS)})
    emu = Emulator()
    svc = ServiceThread(emu.url, conf)
    try:
        yield ep, emu, svc
    finally:
        svc.stop()
        emu.stop()


def test_no_credentials_no_session(secured):
    ep, emu, svc = secured
    with pytest.raises(zenoh.ZError):
        zenoh.open(login(ep, None))
    with pytest.raises(zenoh.ZError):
        zenoh.open(login(ep, None, **{"transport/auth/usrpwd/user": "operator",
                                      "transport/auth/usrpwd/password": "guess"}))


def test_viewer_commands_are_not_executed_operator_commands_are(secured):
    ep, emu, svc = secured
    viewer = zenoh.open(login(ep, "viewer"))
    operator = zenoh.open(login(ep, "operator"))
    try:
        seen = Collector(viewer, f"patrolbot/{RID}/state/**")
        assert wait_until(lambda: latest(seen, "state/pose") is not None, 10.0), "the viewer sees no state"
        t0 = time.monotonic()
        for _ in range(15):  # 1.5 s of a viewer's velocity stream, plus the other commands
            put_json(viewer, f"{CMD}/vel", {"v": 0.3, "w": 0.0})
            time.sleep(0.1)
        put_json(viewer, f"{CMD}/enable", {"enable": False})
        put_json(viewer, f"{CMD}/estop", {})
        replies = list(viewer.get(f"{CMD}/stop", timeout=1.0))
        assert all(r.ok is None for r in replies)  # the query never reaches the robot's queryable
        time.sleep(0.3)
        assert svc.service.counters.received == 0, "a viewer's command reached the service"
        assert emu.link.motion(since=t0) == [] and emu.link.commands(Cmd.ENABLE, Cmd.ESTOP, since=t0) == []
        assert emu.speed() == (0.0, 0.0) and abs(emu.truth()[0]) < 1e-6
        # the operator's stream is executed
        for _ in range(10):
            put_json(operator, f"{CMD}/vel", {"v": 0.3, "w": 0.0})
            time.sleep(0.1)
        assert wait_until(lambda: emu.speed()[0] > 0.2, 2.0), "the operator's cmd/vel did not move the robot"
        c = svc.service.counters
        assert c.accepted >= 10 and c.received == c.accepted
        replies = list(operator.get(f"{CMD}/stop", timeout=3.0))
        assert len(replies) == 1 and replies[0].ok is not None
        assert wait_until(lambda: abs(emu.speed()[0]) < 1e-3, 2.0)
    finally:
        viewer.close()
        operator.close()
