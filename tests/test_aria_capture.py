"""The codec against bytes the real ARIA client sent and received (shared/vectors capture)."""

from __future__ import annotations

import pytest
from aria_capture import Line, load_capture, parse_decode, require_capture

from patrolbot.protocol.commands import ARG_INT, ARG_NINT, Cmd, decode_command, decode_vel2, encode_command
from patrolbot.protocol.framing import PacketReader, encode_packet
from patrolbot.protocol.packets import ConfigPacket, StandardSip, SyncReply, decode_server_packet


@pytest.fixture(scope="module")
def capture() -> dict[str, list[list[Line]]]:
    return require_capture()


def lines(capture: dict[str, list[list[Line]]], direction: str | None = None) -> list[tuple[str, Line]]:
    return [
        (name, ln)
        for name, conns in capture.items()
        for conn in conns
        for ln in conn
        if direction is None or ln.direction == direction
    ]


def one_body(raw: bytes) -> bytes:
    r = PacketReader()
    out = r.feed(raw)
    assert len(out) == 1 and r.pending == 0 and r.dropped_bytes == 0 and r.checksum_errors == 0
    return out[0]


def test_capture_structure(capture: dict[str, list[list[Line]]]) -> None:
    assert set(capture) == {"A", "B", "C", "D", "D2", "E", "F"}
    assert len(capture["E"]) == 2  # the reconnect
    assert all(len(conns) == 1 for name, conns in capture.items() if name != "E")
    first = capture["A"][0][0]
    assert (first.direction, first.t_ms, first.raw) == ("C>S", 70.9, bytes.fromhex("FAFB03000000"))
    assert len(lines(capture)) == 247


def test_missing_capture_file_skips_cleanly_but_fails_in_ci(tmp_path, monkeypatch) -> None:
    monkeypatch.delenv("CI", raising=False)
    with pytest.raises(pytest.skip.Exception, match="ARIA capture not found"):
        require_capture(tmp_path / "absent.txt")
    monkeypatch.setenv("PATROLBOT_ARIA_CAPTURE", str(tmp_path / "absent.txt"))
    with pytest.raises(pytest.skip.Exception, match="absent.txt"):
        require_capture()
    for value in ("true", "1"):
        monkeypatch.setenv("CI", value)
        with pytest.raises(pytest.fail.Exception, match="ARIA capture not found.*CI requires it"):
            require_capture()
    monkeypatch.setenv("CI", "false")
    with pytest.raises(pytest.skip.Exception):
        require_capture()
    with pytest.raises(FileNotFoundError):
        load_capture(tmp_path / "absent.txt")


def test_every_packet_checksum_verifies(capture: dict[str, list[list[Line]]]) -> None:
    stream = b"".join(ln.raw for _, ln in lines(capture))
    r = PacketReader()
    bodies = r.feed(stream)
    assert len(bodies) == len(lines(capture))
    assert r.checksum_errors == 0 and r.dropped_bytes == 0 and r.pending == 0
    for (_, ln), body in zip(lines(capture), bodies):
        assert encode_packet(body) == ln.raw


def test_client_commands_decode_as_the_capture_says(capture: dict[str, list[list[Line]]]) -> None:
    seen = set()
    for session, ln in lines(capture, "C>S"):
        want = parse_decode(ln.note)
        assert want is not None, f"{session} {ln.t_ms}: undecodable note {ln.note!r}"
        got = decode_command(one_body(ln.raw))
        assert got.cmd == want.cmd
        assert all(Cmd[n] == want.cmd for n in want.names), want.names
        assert got.value == want.value, (session, ln.t_ms, ln.note)
        if want.argtype is not None:
            assert got.argtype == want.argtype
        else:
            assert got.argtype in ((None,) if want.value is None else (ARG_INT, ARG_NINT))
        # Our encoder reproduces ARIA's bytes from our own decode.
        assert encode_command(got.cmd, got.value) == ln.raw
        seen.add(got.cmd)
    assert {Cmd.SYNC0, Cmd.OPEN, Cmd.CONFIG, Cmd.VEL, Cmd.VEL2, Cmd.SETA, Cmd.SETRA, Cmd.CLOSE} <= seen


def test_vel2_in_capture(capture: dict[str, list[list[Line]]]) -> None:
    wheel = {}
    for session in ("D", "D2"):
        for ln in capture[session][0]:
            if ln.direction == "C>S":
                got = decode_command(one_body(ln.raw))
                if got.cmd == Cmd.VEL2:
                    wheel[session] = decode_vel2(got.value)
    assert wheel == {"D": (200, 400), "D2": (-200, 200)}


def test_server_packets_decode_plausibly(capture: dict[str, list[list[Line]]]) -> None:
    kinds: dict[str, int] = {}
    for session, ln in lines(capture, "S>C"):
        body = one_body(ln.raw)
        pkt = decode_server_packet(body)
        kinds[type(pkt).__name__] = kinds.get(type(pkt).__name__, 0) + 1
        if isinstance(pkt, ConfigPacket):
            # The capture's CONFIG replies stop early; ours is complete and starts with them.
            assert pkt.encode().startswith(body)
            assert pkt.robot_class == "Pioneer" and pkt.trans_vel_top > 0 and pkt.rot_vel_max > 0
        else:
            assert pkt.encode() == body  # type: ignore[union-attr]
        if isinstance(pkt, SyncReply) and pkt.step == 2:
            assert pkt.robot_class == "Pioneer"
            assert pkt.subclass == ("p3dx" if session == "F" else "patrolbot-sh")
    assert kinds == {"SyncReply": 24, "StandardSip": 5, "ConfigPacket": 7}  # 8 connections


def test_session_a_sip(capture: dict[str, list[list[Line]]]) -> None:
    sip = next(decode_server_packet(one_body(ln.raw)) for ln in capture["A"][0] if ln.note == "(SIP)")
    assert isinstance(sip, StandardSip)
    assert sip.battery == 130 and sip.battery_volts == 13.0 and sip.battery_x10 == 130
    assert (sip.x, sip.y, sip.th, sip.left_vel, sip.right_vel) == (0, 0, 0, 0, 0)
    assert not sip.moving and not sip.motors_enabled and sip.sonar == ()
    assert sip.fault_flags == 0 and sip.lat_vel is None  # the scratch server stops after FAULTFLAGS


def test_session_b_config(capture: dict[str, list[list[Line]]]) -> None:
    cfg = next(
        decode_server_packet(one_body(ln.raw)) for ln in capture["B"][0] if ln.note == "(CONFIG reply)"
    )
    assert isinstance(cfg, ConfigPacket)
    assert (cfg.subclass, cfg.serial, cfg.name) == ("patrolbot-sh", "SCRATCH0001", "PatrolBot")
    assert (cfg.rot_vel_top, cfg.trans_vel_top) == (500, 2200)
    # ARIA answered this CONFIG with SETV 1000, SETA +-300, SETRV 300, SETRA +-100.
    assert (cfg.trans_vel_max, cfg.trans_accel, cfg.trans_decel) == (1000, 300, 300)
    assert (cfg.rot_vel_max, cfg.rot_accel, cfg.rot_decel) == (300, 100, 100)
    assert (cfg.watchdog, cfg.sip_cycle, cfg.front_bumps, cfg.rear_bumps) == (2000, 100, 6, 6)
    assert cfg.firmware_version == "" and cfg.ticks_mm == 0  # beyond the end: defaults


def test_session_f_amrisim_sip(capture: dict[str, list[list[Line]]]) -> None:
    sips = [
        decode_server_packet(one_body(ln.raw))
        for ln in capture["F"][0]
        if ln.direction == "S>C" and ln.raw[3] == 0x32
    ]
    assert len(sips) == 2
    moving = sips[1]
    assert isinstance(moving, StandardSip)
    assert (moving.x, moving.th, moving.left_vel, moving.right_vel) == (507, 34, 177, 302)
    assert moving.flags == 0x1F and moving.sonar_enabled
    assert moving.sonar == tuple((i, 5000) for i in range(16))
    assert (moving.digin, moving.digout, moving.battery_x10, moving.rot_vel) == (0xFF, 0xFF, 130, 200)
    assert moving.temperature == -127 and moving.state_of_charge == 0 and moving.uctime is None
