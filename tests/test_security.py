"""`serve` with the secured Zenoh profile (configs/zenoh/secured.json5 over tcp/127.0.0.1, the
usrpwd dictionary users.txt): no login, no session; a viewer reads state but its commands never
reach the robot; an operator's do."""

from __future__ import annotations

import json
import os
import subprocess
import sys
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


SPOOFED = ["state/pose", "state/battery", "state/link", "control/error", "sim/truth", "viz/robot", "log"]


def test_only_the_service_publishes_its_state_a_viewers_or_operators_put_never_reaches_a_subscriber(secured):
    # issue 11: the secured profile let any logged-in viewer put on state/**, i.e. spoof telemetry
    ep, emu, svc = secured
    watcher = zenoh.open(login(ep, "viewer"))
    spoofers = [zenoh.open(login(ep, "viewer")), zenoh.open(login(ep, "operator"))]
    tokens: list[str] = []
    try:
        # one subscription per readable part (a subscription to patrolbot/<robot>/** would cover
        # cmd/** too, which the profile does not let a viewer read)
        seen = Collector(watcher, f"patrolbot/{RID}/state/**")
        others = [Collector(watcher, f"patrolbot/{RID}/{part}")
                  for part in ("control/**", "sim/**", "viz/**", "log")]
        alive = watcher.liveliness().declare_subscriber(f"patrolbot/{RID}/alive/**",
                                                         lambda s: tokens.append(str(s.key_expr)),
                                                         history=True)
        assert wait_until(lambda: latest(seen, "state/pose") is not None, 10.0), "the watcher sees no state"
        assert wait_until(lambda: f"patrolbot/{RID}/alive/driver" in tokens, 5.0)
        n0 = len(seen)
        fake_tokens = []
        for who, s in zip(("viewer", "operator"), spoofers):
            fake_tokens.append(s.liveliness().declare_token(f"patrolbot/{RID}/alive/spoof-{who}"))
            for _ in range(5):
                for stream in SPOOFED:
                    s.put(f"patrolbot/{RID}/{stream}", f'{{"spoofed_by": "{who}"}}'.encode())
                time.sleep(0.05)
        time.sleep(1.0)  # every chance for a wrongly allowed put to arrive
        with seen._lock:
            real = [k for k, _, d in seen.samples[n0:] if k.endswith("state/pose")]
        spoofed = []
        for col in (seen, *others):
            with col._lock:
                spoofed += [k for k, _, d in col.samples if b"spoofed_by" in d]
        assert spoofed == [], f"spoofed telemetry reached a subscriber: {spoofed[:5]}"
        assert len(real) >= 5, "the service's own state must keep arriving"
        assert not any("spoof" in t for t in tokens), tokens
        for t in fake_tokens:
            t.undeclare()
        alive.undeclare()
    finally:
        for s in [watcher, *spoofers]:
            s.close()


def _client_file(tmp_path, ep: str, user: str) -> str:
    """A client file like docs/robot-pc.md's operator.json5, over tcp on loopback."""
    password = creds(user)["transport/auth/usrpwd/password"]
    f = tmp_path / f"{user}.json5"
    conf = {"mode": "client", "connect": {"endpoints": [ep]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
            "transport": {"auth": {"usrpwd": {"user": user, "password": password}}}}
    f.write_text(json.dumps(conf, indent=2))  # JSON is JSON5
    return str(f)


def _patrolbot(*argv: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "patrolbot", *argv], capture_output=True, text=True,
                          timeout=timeout, env={**os.environ, "PYTHONUNBUFFERED": "1"})


def test_the_dashboard_and_cmd_under_the_secured_profile(secured, tmp_path):
    # the dashboard used to subscribe to patrolbot/<robot>/** (cmd/** included), which the profile
    # refuses as a whole: a viewer saw nothing. `patrolbot cmd` is refused for a viewer (no reply,
    # exit 69) and executed for the operator.
    ep, emu, svc = secured
    viewer, operator = _client_file(tmp_path, ep, "viewer"), _client_file(tmp_path, ep, "operator")
    dash = _patrolbot("dashboard", "--once", "--wait", "2", "--zenoh-config", viewer)
    assert dash.returncode == 0, dash.stderr
    assert f"== {RID}" in dash.stdout and "pose      x +0.000 m" in dash.stdout, dash.stdout
    assert "battery   13.2" in dash.stdout, dash.stdout
    refused = _patrolbot("cmd", RID, "enable", "--zenoh-config", viewer, "--timeout", "2")
    assert refused.returncode == 69, refused.stderr
    assert "only the user 'operator' may send commands" in refused.stderr
    assert svc.service.counters.received == 0
    ok = _patrolbot("cmd", RID, "enable", "--zenoh-config", operator)
    assert ok.returncode == 0 and ok.stdout.strip() == 'cmd/enable {"enable": true}: ok', ok.stderr
    assert svc.service.counters.accepted == 1
