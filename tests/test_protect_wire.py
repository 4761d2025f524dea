"""The protective layer in a real `Robot` over real TCP: a scripted server sends the ARIA capture's
SIP with sonar readings and bumper bits of our choosing, and logs every command that arrives, so
what reaches the wire is checked byte for byte (the held setpoint limited again as the readings
change, the stop and ENABLE 0 of a bumper, the refusal while latched, the enable that ends it)."""

from __future__ import annotations

import logging
import math
import time
from dataclasses import replace

import pytest
from test_robot_scripted import ScriptedServer, capture_b, wait_for  # noqa: F401 - the fixture

from patrolbot.driver.robot import Robot
from patrolbot.protocol.commands import Cmd
from patrolbot.protocol.framing import encode_packet
from patrolbot.protocol.packets import StandardSip

pytestmark = pytest.mark.slow  # real time over TCP


class SonarServer(ScriptedServer):
    """The scripted server, with the sonar readings (index -> mm) and bumper bits set by the test."""

    sonar: dict[int, int] = {}
    bumpers = 0

    def _sip_with_motors(self, on: bool) -> bytes:
        sip = StandardSip.decode(self.sip[3:-2])
        return encode_packet(replace(sip, flags=(sip.flags & ~1) | int(on), stall_bumpers=self.bumpers,
                                     sonar=tuple(sorted(self.sonar.items()))).encode())


def wall_mm(gap_m: float) -> dict[int, int]:
    r = (gap_m + 0.2605 - 0.263) / math.cos(math.radians(10))
    return {3: int(r * 1000), 4: int(r * 1000)}


@pytest.fixture()
def server(capture_b):  # noqa: F811
    srv = SonarServer(*capture_b)
    srv.sonar, srv.bumpers = {}, 0
    yield srv
    srv.close()


def vels(srv: SonarServer, since: int) -> list[int]:
    return [v for c, v in srv.commands()[since:] if c == Cmd.VEL]


def settle(robot: Robot, n: int = 3) -> None:
    for _ in range(n):
        robot.next_state(timeout=1.0)


def test_the_held_setpoint_follows_the_sonar_to_the_wire(server):
    with Robot(server.url, encoder=False) as robot:
        settle(robot)
        n = len(server.commands())
        assert robot.vel(400)
        settle(robot)
        assert vels(server, n) == [400]  # no echo: the command as given
        server.sonar = wall_mm(0.5)
        settle(robot)
        limited = vels(server, n)[1:]
        assert limited and 0 < limited[0] < 300  # limited on the state, with no new command
        st = robot.protection
        assert st.limit == "slow" and st.cause.endswith("ahead (sonar 3, 4)") and st.wanted_m_s == 0.4
        server.sonar = wall_mm(0.2)
        settle(robot)
        assert vels(server, n)[-1] == 0 and robot.protection.limit == "stop"
        n = len(server.commands())
        server.sonar = {i: 5000 for i in range(16)}
        settle(robot)
        assert vels(server, n)[:1] == [400]  # clear again: the setpoint asked for
        assert robot.protection.limit == "none"


def test_a_bumper_disables_the_motors_until_enabled(server, caplog):
    with Robot(server.url, encoder=False) as robot, caplog.at_level(logging.WARNING, "patrolbot.robot"):
        settle(robot)
        assert robot.vel(300)
        n = len(server.commands())
        server.bumpers = 1 << 10  # front segment 1
        wait_for(lambda: (Cmd.ENABLE, 0) in server.commands()[n:])
        cmds = server.commands()[n:]
        i = cmds.index((Cmd.ENABLE, 0))
        assert cmds[i - 2:i] == [(Cmd.VEL, 0), (Cmd.RVEL, 0)]  # stopped first, then the motors off
        assert any("front bumper 1 pressed" in r.getMessage() for r in caplog.records)
        settle(robot)
        assert robot.protection.latched
        assert robot.vel(200) is False  # refused while latched, with the reason
        assert any("front bumper 1 pressed: motors disabled" in r.getMessage() for r in caplog.records)
        server.bumpers = 0
        settle(robot, 2)
        assert robot.vel(200) is False  # let go is not enough: the motors stay off until enabled
        n = len(server.commands())
        assert robot.enable(True)
        assert robot.vel(200)
        settle(robot)
        assert (Cmd.ENABLE, 1) in server.commands()[n:] and vels(server, n)[-1] == 200
        assert not robot.protection.latched


def test_protect_off_sends_what_is_asked(server, caplog):
    with caplog.at_level(logging.WARNING, "patrolbot.robot"), \
            Robot(server.url, encoder=False, protect=False) as robot:
        server.sonar, server.bumpers = wall_mm(0.1), 1 << 9
        settle(robot)
        n = len(server.commands())
        assert robot.vel(400)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.35:
            robot.next_state(timeout=1.0)
        assert vels(server, n) == [400] and (Cmd.ENABLE, 0) not in server.commands()[n:]
        assert robot.protection.limit == "off"
    assert any("protection is off" in r.getMessage() for r in caplog.records)
