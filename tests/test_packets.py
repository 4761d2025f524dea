"""Server packets: spec section 8 vectors 24-28 and the CONFIG example, tolerance, round trips."""

from __future__ import annotations

import dataclasses

import pytest
from helpers_codec import h, unframe
from hypothesis import given, settings
from hypothesis import strategies as st

from patrolbot.protocol.framing import ProtocolError, encode_packet
from patrolbot.protocol.packets import (
    CONFIG_FIELD_NAMES,
    CONFIG_FIELDS,
    LATLON_SCALE,
    ConfigPacket,
    EncoderPacket,
    IoPacket,
    LockstepAck,
    SimStat,
    StandardSip,
    SyncReply,
    UnknownPacket,
    decode_server_packet,
)

V24 = (
    "FA FB 22 02 50 61 74 72 6F 6C 42 6F 74 00 50 69 6F 6E 65 65 72 00 70 61 74 72 6F 6C 62 6F 74 2D"
    " 73 68 00 35 1B"
)
V25 = "FA FB 16 32 E8 03 F4 01 00 04 64 00 64 00 7D 00 00 00 04 01 00 00 00 3E 25"
V26 = (
    "FA FB 29 33 E8 03 F4 01 00 04 C8 00 FA 00 7D 00 00 00 04 1F 00 00 01 03 DC 05 00 00 00 FF 00 FA 00"
    " 00 B3 00 00 00 00 00 80 57 61 78"
)
V27 = "FA FB 0B 90 A0 86 01 00 FB FF FF FF 17 64"
V28 = "FA FB 0C F0 01 FF 01 00 02 00 02 FF 03 EE 09"
CONFIG_EXAMPLE = """
FA FB 9D 20 50 69 6F 6E 65 65 72 00 70 61 74 72 6F 6C 62 6F 74 2D 73 68 00
45 4D 55 30 30 30 31 00 00 F4 01 98 08 F4 01 D0 07 E8 03 50 61 74 72 6F 6C
42 6F 74 00 64 00 00 00 00 01 00 01 00 00 00 00 D0 07 00 00 00 00 00 00 00
00 00 2C 01 DC 05 64 00 64 00 00 00 00 00 00 00 F4 01 F4 01 00 00 00 00 00
00 06 06 00 28 02 00 00 00 00 00 00 00 00 00 45 4D 55 2D 31 2E 30 00 00 00
00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00 00
00 00 00 00 00 00 00 00 2D 12
"""

V25_SIP = StandardSip(
    x=1000, y=500, th=1024, left_vel=100, right_vel=100, battery=125, control=1024, flags=0x0001
)
V26_SIP = StandardSip(
    x=1000,
    y=500,
    th=1024,
    left_vel=200,
    right_vel=250,
    battery=125,
    stall_bumpers=0,
    control=1024,
    flags=0x001F,
    compass=0,
    sonar=((3, 1500),),
    moving=True,
    grip_state=0,
    anport=0,
    analog=0,
    digin=0xFF,
    digout=0x00,
    battery_x10=250,
    charge_state=0,
    rot_vel=179,
    fault_flags=0,
    lat_vel=0,
    temperature=-128,
    state_of_charge=87,
)
CONFIG_EXAMPLE_PKT = ConfigPacket(
    robot_class="Pioneer",
    subclass="patrolbot-sh",
    serial="EMU0001",
    rot_vel_top=500,
    trans_vel_top=2200,
    rot_accel_top=500,
    trans_accel_top=2000,
    pwm_max=1000,
    name="PatrolBot",
    sip_cycle=100,
    front_sonar=1,
    rear_sonar=1,
    watchdog=2000,
    rot_vel_max=300,
    trans_vel_max=1500,
    rot_accel=100,
    rot_decel=100,
    trans_accel=500,
    trans_decel=500,
    front_bumps=6,
    rear_bumps=6,
    sonar_cycle=40,
    auto_baud=2,
    firmware_version="EMU-1.0",
)


# -- spec vectors -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "wire, packet",
    [
        (V24, SyncReply(2, "PatrolBot", "Pioneer", "patrolbot-sh")),
        ("FA FB 03 00 00 00", SyncReply(0)),
        ("FA FB 03 01 00 01", SyncReply(1)),
        (V25, V25_SIP),
        (V26, V26_SIP),
        (V27, EncoderPacket(100_000, -5)),
        (V28, IoPacket(digin=(0xFF,), digout=(0x00,), analog=(512, 1023))),
        (CONFIG_EXAMPLE, CONFIG_EXAMPLE_PKT),
    ],
)
def test_spec_vectors(wire: str, packet: object) -> None:
    raw = h(wire)
    assert encode_packet(packet.encode()) == raw  # type: ignore[attr-defined]
    assert decode_server_packet(unframe(raw)) == packet


def test_vector_25_field_by_field() -> None:
    s = decode_server_packet(unframe(h(V25)))
    assert isinstance(s, StandardSip)
    assert h(V25)[2] == 22 and s.ptype == 0x32 and not s.moving
    assert (s.x, s.y, s.th) == (1000, 500, 1024)
    assert (s.left_vel, s.right_vel) == (100, 100)
    assert s.battery == 125 and s.battery_volts == 12.5
    assert s.stall_bumpers == 0 and s.control == 1024 and s.flags == 1 and s.compass == 0
    assert s.sonar == ()
    assert s.motors_enabled and not s.sonar_enabled and not s.estop_pressed
    assert all(getattr(s, n) is None for n in ("grip_state", "battery_x10", "rot_vel", "uctime", "flags3"))


def test_vector_26_field_by_field() -> None:
    s = decode_server_packet(unframe(h(V26)))
    assert isinstance(s, StandardSip)
    assert s.ptype == 0x33 and s.moving
    assert (s.x, s.y, s.th, s.left_vel, s.right_vel) == (1000, 500, 1024, 200, 250)
    assert s.battery == 125 and s.stall_bumpers == 0 and s.control == 1024
    assert s.flags == 0x1F and s.motors_enabled and s.sonar_enabled
    assert s.sonar == ((3, 1500),)
    assert (s.grip_state, s.anport, s.analog, s.digin, s.digout) == (0, 0, 0, 0xFF, 0)
    assert s.battery_x10 == 250 and s.battery_volts == 25.0
    assert s.charge_state == 0 and s.rot_vel == 179 and s.fault_flags == 0 and s.lat_vel == 0
    assert s.temperature == -128 and s.state_of_charge == 87
    assert s.uctime is None and s.flags3 is None


def test_config_example_field_by_field() -> None:
    c = decode_server_packet(unframe(h(CONFIG_EXAMPLE)))
    assert isinstance(c, ConfigPacket)
    assert len(h(CONFIG_EXAMPLE)) == 160
    assert (c.robot_class, c.subclass, c.serial, c.name) == (
        "Pioneer",
        "patrolbot-sh",
        "EMU0001",
        "PatrolBot",
    )
    assert (c.rot_vel_top, c.trans_vel_top, c.rot_accel_top, c.trans_accel_top) == (500, 2200, 500, 2000)
    assert (c.rot_vel_max, c.trans_vel_max, c.trans_accel, c.trans_decel) == (300, 1500, 500, 500)
    assert (c.watchdog, c.sip_cycle, c.auto_baud, c.sonar_cycle) == (2000, 100, 2, 40)
    assert c.firmware_version == "EMU-1.0" and c.bootloader_version == ""
    assert c.gyro_fw_version == 0 and c.config_flags == 0


def test_config_has_all_67_fields() -> None:
    names = [f.name for f in dataclasses.fields(ConfigPacket)]
    assert len(names) == 67 and tuple(names) == CONFIG_FIELD_NAMES
    assert names[0] == "robot_class" and names[47] == "firmware_version" and names[-1] == "gyro_fw_version"


# -- SIP bits, groups and tolerance ------------------------------------------------------------


def test_sip_bit_fields() -> None:
    s = StandardSip(stall_bumpers=0b0111_1101_0000_0011, flags=0b0000_0100_0110_0000)
    assert s.left_stalled and s.right_stalled
    assert s.rear_bumps == [0]  # bit 1
    assert s.front_bumps == [1, 2, 3, 4, 5]  # bits 10..14
    assert s.estop_pressed and s.estall and s.charger_power_good
    assert not s.motors_enabled and not s.sonar_enabled
    assert StandardSip(flags=0b10000).sonar_enabled


def test_sip_decode_accepts_every_group_prefix() -> None:
    full = dataclasses.replace(V26_SIP, uctime=123_456_789, flags3=0xDEADBEEF)
    body = full.encode()
    e = 20 + 3 * len(full.sonar)
    groups = [5, 2, 1, 2, 2, 2, 1, 1, 4, 4]
    names = ["grip_state", "battery_x10", "charge_state", "rot_vel", "fault_flags", "lat_vel"]
    names += ["temperature", "state_of_charge", "uctime", "flags3"]
    cut = e
    for i in range(len(groups) + 1):
        s = StandardSip.decode(body[:cut])
        for j, n in enumerate(names):
            assert (getattr(s, n) is not None) == (j < i), (i, n)
        assert s.encode() == body[:cut]  # re-encodes to the same prefix
        # A partial next group is ignored, as ARIA would reject it.
        if i < len(groups) and groups[i] > 1:
            assert StandardSip.decode(body[: cut + 1]) == s
        if i < len(groups):
            cut += groups[i]
    assert StandardSip.decode(body + b"\x99\x99") == full  # trailing bytes ignored


def test_sip_encode_rejects_gaps_and_bad_values() -> None:
    with pytest.raises(ValueError, match="earlier extension field grip_state"):
        StandardSip(uctime=5).encode()
    with pytest.raises(ValueError, match="incomplete"):
        StandardSip(grip_state=0, anport=0).encode()
    with pytest.raises(ValueError, match="field x=70000"):
        StandardSip(x=70000).encode()
    with pytest.raises(ValueError, match="field th=-40000"):
        StandardSip(th=-40000).encode()
    with pytest.raises(ValueError, match="field temperature=200"):
        dataclasses.replace(V26_SIP, temperature=200).encode()
    with pytest.raises(ValueError, match="sonar"):
        StandardSip(sonar=((300, 5),)).encode()


def test_sip_decode_errors() -> None:
    with pytest.raises(ProtocolError, match="too short"):
        StandardSip.decode(h(V25)[3:-3])
    with pytest.raises(ProtocolError, match="sonar list truncated"):
        StandardSip.decode(V25_SIP.encode()[:-1] + b"\x02\x01\x00\x00")
    with pytest.raises(ProtocolError, match="not a SIP"):
        StandardSip.decode(b"\x20" + bytes(19))


def test_sip_uctime_wraps_as_u32() -> None:
    s = dataclasses.replace(V26_SIP, uctime=0xFFFFFFFF, flags3=0)
    assert StandardSip.decode(s.encode()).uctime == 0xFFFFFFFF


# -- CONFIG tolerance --------------------------------------------------------------------------


def test_config_short_packet_reads_missing_fields_as_zero() -> None:
    body = CONFIG_EXAMPLE_PKT.encode()
    short = ConfigPacket.decode(body[:40])
    assert short.robot_class == "Pioneer" and short.serial == "EMU0001"
    assert short.trans_vel_top == 2200 and short.name == "" and short.watchdog == 0
    for n in range(1, len(body) + 1):  # every prefix decodes: each field complete, cut or default
        c = ConfigPacket.decode(body[:n])
        for name in CONFIG_FIELD_NAMES:
            got, full = getattr(c, name), getattr(CONFIG_EXAMPLE_PKT, name)
            if isinstance(full, str):
                assert full.startswith(got), (n, name)
            else:
                assert got in (full, 0), (n, name)
    assert ConfigPacket.decode(body) == CONFIG_EXAMPLE_PKT


def test_config_encode_errors() -> None:
    with pytest.raises(ValueError, match="field watchdog=70000"):
        ConfigPacket(watchdog=70000).encode()
    with pytest.raises(ValueError, match="NUL"):
        ConfigPacket(name="a\x00b").encode()
    with pytest.raises(ValueError, match="must be a string"):
        ConfigPacket(serial=5).encode()  # type: ignore[arg-type]
    with pytest.raises(ProtocolError):
        ConfigPacket.decode(b"\x32")


# -- other packets -----------------------------------------------------------------------------


def test_sync_reply_rules() -> None:
    assert SyncReply.decode(b"\x02PatrolBot\x00Pioneer") == SyncReply(2, "PatrolBot", "Pioneer", "")
    with pytest.raises(ValueError, match="carries no strings"):
        SyncReply(0, name="x").encode()
    with pytest.raises(ValueError, match="step must be"):
        SyncReply(3).encode()
    with pytest.raises(ProtocolError):
        SyncReply.decode(b"\x05")


def test_lockstep_ack() -> None:
    ack = LockstepAck(True, 123_456)
    body = ack.encode()
    assert body == b"\xf1\x01" + (123_456).to_bytes(4, "little")
    assert decode_server_packet(body) == ack
    assert decode_server_packet(LockstepAck(False, 0).encode()) == LockstepAck(False, 0)
    with pytest.raises(ValueError, match="u32"):
        LockstepAck(True, -1).encode()
    with pytest.raises(ProtocolError):
        LockstepAck.decode(b"\xf1\x01")


def test_simstat_layout_and_scale() -> None:
    s = SimStat(flags=0b011, sim_interval=100, real_interval=100, last_interval=101, true_x=1000,
                true_y=-2000, true_z=0, true_th=90, latitude=473_977_000, longitude=85_416_000,
                altitude=40_800, gps_dop=150, odom_err_x=3, odom_err_y=-4, odom_err_th=1)  # fmt: skip
    body = s.encode()
    assert body[:7] == b"\x62\x00\x00\x03\x00\x00\x00" and len(body) == 57
    assert int.from_bytes(body[13:17], "little", signed=True) == 1000
    assert decode_server_packet(body) == s
    assert s.latitude_deg == pytest.approx(47.3977) and LATLON_SCALE == 1e7
    assert SimStat.decode(body[:17]) == SimStat(0b011, 100, 100, 101, 1000, 0, gps_dop=0)
    assert SimStat().gps_dop == -1


def test_io_packet_errors() -> None:
    with pytest.raises(ProtocolError, match="truncated"):
        IoPacket.decode(h("F0 02 FF"))
    with pytest.raises(ProtocolError, match="truncated"):
        IoPacket.decode(h("F0 00 00 02 00"))
    with pytest.raises(ValueError):
        IoPacket(digin=(256,)).encode()


def test_unknown_and_malformed() -> None:
    assert decode_server_packet(b"\xfa\x01\x02") == UnknownPacket(0xFA, b"\x01\x02")
    assert decode_server_packet(b"\x34" + bytes(19)) == UnknownPacket(0x34, bytes(19))
    assert UnknownPacket(0xB0, b"ab").encode() == b"\xb0ab"
    with pytest.raises(ProtocolError):
        decode_server_packet(b"")
    with pytest.raises(ProtocolError):
        decode_server_packet(b"\x90\x01")
    with pytest.raises(ValueError):
        EncoderPacket(2**31, 0).encode()


# -- round-trip properties ---------------------------------------------------------------------

u8, i8 = st.integers(0, 255), st.integers(-128, 127)
u16, i16 = st.integers(0, 0xFFFF), st.integers(-32768, 32767)
u32, i32 = st.integers(0, 0xFFFFFFFF), st.integers(-(2**31), 2**31 - 1)
EXT = [
    ("grip_state", u8), ("anport", u8), ("analog", u8), ("digin", u8), ("digout", u8),
    ("battery_x10", u16), ("charge_state", u8), ("rot_vel", i16), ("fault_flags", u16),
    ("lat_vel", i16), ("temperature", i8), ("state_of_charge", i8), ("uctime", u32), ("flags3", u32),
]  # fmt: skip
GROUP_ENDS = [5, 6, 7, 8, 9, 10, 11, 12, 13, 14]  # index into EXT after each complete group


@st.composite
def sips(draw: st.DrawFn) -> StandardSip:
    n_groups = draw(st.integers(0, len(GROUP_ENDS)))
    ext = {name: draw(s) for name, s in EXT[: GROUP_ENDS[n_groups - 1] if n_groups else 0]}
    return StandardSip(
        x=draw(u16), y=draw(u16), th=draw(i16), left_vel=draw(i16), right_vel=draw(i16),
        battery=draw(u8), stall_bumpers=draw(u16), control=draw(i16), flags=draw(u16),
        compass=draw(u8), sonar=tuple(draw(st.lists(st.tuples(u8, u16), max_size=32))),
        moving=draw(st.booleans()), **ext,
    )  # fmt: skip


@pytest.mark.slow
@settings(max_examples=200, deadline=None)
@given(sips())
def test_sip_round_trip(sip: StandardSip) -> None:
    pkt = encode_packet(sip.encode())
    assert decode_server_packet(unframe(pkt)) == sip


text = st.text(st.characters(min_codepoint=1, max_codepoint=255), max_size=12)
CONFIG_STRATEGIES = {"s": text, "B": u8, "H": u16, "h": i16, "b": i8, "I": u32}


@st.composite
def configs(draw: st.DrawFn) -> ConfigPacket:
    return ConfigPacket(**{name: draw(CONFIG_STRATEGIES[code]) for name, code in CONFIG_FIELDS})


@pytest.mark.slow
@settings(max_examples=200, deadline=None)
@given(configs())
def test_config_round_trip(cfg: ConfigPacket) -> None:
    assert decode_server_packet(unframe(encode_packet(cfg.encode()))) == cfg


@settings(max_examples=100, deadline=None)
@given(
    st.one_of(
        st.builds(EncoderPacket, i32, i32),
        st.builds(LockstepAck, st.booleans(), u32),
        st.builds(SimStat, u32, u16, u16, u16, *([i32] * 11)),
        st.builds(
            IoPacket,
            st.lists(u8, max_size=20).map(tuple),
            st.lists(u8, max_size=20).map(tuple),
            st.lists(u16, max_size=20).map(tuple),
        ),  # fmt: skip
        st.builds(SyncReply, st.just(2), text, text, text),
    )
)
def test_other_packets_round_trip(packet: object) -> None:
    assert decode_server_packet(packet.encode()) == packet  # type: ignore[attr-defined]
