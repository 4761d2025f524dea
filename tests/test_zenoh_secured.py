"""The secured profile (configs/zenoh/secured.json5): login, deny-by-default ACL, TLS."""

from __future__ import annotations

import shutil
import subprocess
import time

import pytest
import zenoh
from helpers_zenoh import Collector, endpoint, free_port, loopback_conf, wait_until

from patrolbot.paths import bundled_dir
from patrolbot.telemetry import records as r
from patrolbot.telemetry.bus import TelemetryBus
from patrolbot.telemetry.zenoh_sink import ZenohSink

# real time, subprocesses or full runs: not in the fast subset (pytest -m "not slow")
pytestmark = pytest.mark.slow

SECURED = str(bundled_dir() / "zenoh" / "secured.json5")
USERS = bundled_dir() / "zenoh" / "users.txt"
T0 = 1_765_000_000_000_000_000


def creds(user: str) -> dict[str, str]:
    passwords = dict(line.split(":", 1) for line in USERS.read_text().split())
    return {"transport/auth/usrpwd/user": user, "transport/auth/usrpwd/password": passwords[user]}


def robot_conf(ep: str, **extra) -> zenoh.Config:
    return loopback_conf(listen=[ep], config_file=SECURED,
                         extra={"transport/auth/usrpwd/dictionary_file": str(USERS), **extra})


def client_conf(ep: str, user: str | None, **extra) -> zenoh.Config:
    return loopback_conf(connect=[ep], mode="client", extra={**(creds(user) if user else {}), **extra})


def run_acl_scenario(rconf: zenoh.Config, cconf) -> None:
    robot = zenoh.open(rconf)
    sessions = [robot]
    try:
        received = Collector(robot, "patrolbot/emu0001/cmd/**")
        sink = ZenohSink(None, "emu0001", "driver", session=robot)
        bus = TelemetryBus("emu0001", [sink])
        viewer = zenoh.open(cconf("viewer"))
        operator = zenoh.open(cconf("operator"))
        sessions += [viewer, operator]
        telemetry = Collector(viewer, "patrolbot/emu0001/state/**")
        time.sleep(0.5)

        def publish_until_seen() -> bool:
            bus.publish("state/pose", r.pose(T0, 0, 0, 0), T0)
            return len(telemetry) > 0

        assert wait_until(publish_until_seen, 5.0, step=0.1), "viewer got no telemetry"
        viewer.put("patrolbot/emu0001/cmd/vel", b'{"v":0.5,"omega":0.0,"who":"viewer"}')
        operator.put("patrolbot/emu0001/cmd/vel", b'{"v":0.1,"omega":0.0,"who":"operator"}')
        assert wait_until(lambda: len(received) >= 1, 5.0)
        time.sleep(0.5)  # give a wrongly allowed viewer put every chance to arrive
        whos = [data for _, _, data in received.samples]
        assert whos == [b'{"v":0.1,"omega":0.0,"who":"operator"}']
        sink.close()
    finally:
        for s in reversed(sessions):
            s.close()


def test_login_and_acl_over_tcp():
    ep = endpoint(free_port())
    rconf = robot_conf(ep)
    robot = zenoh.open(rconf)
    try:
        with pytest.raises(zenoh.ZError):  # no credentials: the client cannot open at all
            zenoh.open(client_conf(ep, None))
        with pytest.raises(zenoh.ZError):  # wrong password
            zenoh.open(client_conf(ep, None, **{"transport/auth/usrpwd/user": "operator",
                                                "transport/auth/usrpwd/password": "guess"}))
    finally:
        robot.close()
    run_acl_scenario(robot_conf(ep), lambda user: client_conf(ep, user))


def _openssl(*args: str, cwd) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True, timeout=60)


@pytest.mark.skipif(shutil.which("openssl") is None, reason="no openssl CLI to make a throw-away cert")
def test_tls_endpoint(tmp_path):
    # a throw-away CA and a server certificate for localhost signed by it
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem",
             "-days", "1", "-subj", "/CN=patrolbot-test-ca", cwd=tmp_path)
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "robot.key", "-out", "robot.csr",
             "-subj", "/CN=localhost", cwd=tmp_path)
    (tmp_path / "ext.cnf").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\n")
    _openssl("x509", "-req", "-in", "robot.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
             "-out", "robot.pem", "-days", "1", "-extfile", "ext.cnf", cwd=tmp_path)
    port = free_port()
    ep = f"tls/localhost:{port}"
    tls = {"transport/link/tls/listen_private_key": str(tmp_path / "robot.key"),
           "transport/link/tls/listen_certificate": str(tmp_path / "robot.pem")}
    ca = {"transport/link/tls/root_ca_certificate": str(tmp_path / "ca.pem")}
    robot = zenoh.open(robot_conf(ep, **tls))
    try:
        with pytest.raises(zenoh.ZError):  # right login, but it does not trust the robot's cert
            zenoh.open(client_conf(ep, "operator"))
    finally:
        robot.close()
    run_acl_scenario(robot_conf(ep, **tls), lambda user: client_conf(ep, user, **ca))
