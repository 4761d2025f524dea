"""ARCOS client commands: spec section 8 vectors, argument encodings, tolerant decoding, VEL2."""

from __future__ import annotations

import pytest
from helpers_codec import h, unframe
from hypothesis import given, settings
from hypothesis import strategies as st

from patrolbot.protocol.commands import (
    ARG_INT,
    ARG_NINT,
    ARG_STR,
    Cmd,
    CommandPacket,
    command_body,
    decode_command,
    decode_sim_set_pose,
    decode_vel2,
    encode_command,
    round_short,
    sim_set_pose_body,
    two_bytes_value,
    vel2_value,
)
from patrolbot.protocol.framing import encode_packet

# (vector #, command, argument, expected bytes, expected decode (argtype, value))
INT_VECTORS = [
    (1, Cmd.SYNC0, None, "FA FB 03 00 00 00", (None, None)),
    (2, Cmd.SYNC1, None, "FA FB 03 01 00 01", (None, None)),
    (3, Cmd.SYNC2, None, "FA FB 03 02 00 02", (None, None)),
    (4, Cmd.OPEN, 1, "FA FB 06 01 3B 01 00 02 3B", (ARG_INT, 1)),
    (5, Cmd.CLOSE, 1, "FA FB 06 02 3B 01 00 03 3B", (ARG_INT, 1)),
    (6, Cmd.ENABLE, 1, "FA FB 06 04 3B 01 00 05 3B", (ARG_INT, 1)),
    (7, Cmd.ENABLE, 0, "FA FB 06 04 3B 00 00 04 3B", (ARG_INT, 0)),
    (8, Cmd.VEL, 300, "FA FB 06 0B 3B 2C 01 37 3C", (ARG_INT, 300)),
    (9, Cmd.VEL, -300, "FA FB 06 0B 1B 2C 01 37 1C", (ARG_NINT, -300)),
    (10, Cmd.RVEL, 20, "FA FB 06 15 3B 14 00 29 3B", (ARG_INT, 20)),
    (11, Cmd.RVEL, -20, "FA FB 06 15 1B 14 00 29 1B", (ARG_NINT, -20)),
    (12, Cmd.HEAD, -90, "FA FB 06 0C 1B 5A 00 66 1B", (ARG_NINT, -90)),
    (16, Cmd.CONFIG, 1, "FA FB 06 12 3B 01 00 13 3B", (ARG_INT, 1)),
    (17, Cmd.IOREQUEST, 2, "FA FB 06 28 3B 02 00 2A 3B", (ARG_INT, 2)),
    (18, Cmd.BATTERYINFO, 1, "FA FB 06 3E 3B 01 00 3F 3B", (ARG_INT, 1)),
    (19, Cmd.HOSTBAUD, 2, "FA FB 06 32 3B 02 00 34 3B", (ARG_INT, 2)),
    (20, Cmd.SETA, 300, "FA FB 06 05 3B 2C 01 31 3C", (ARG_INT, 300)),
    (20, Cmd.SETA, -300, "FA FB 06 05 1B 2C 01 31 1C", (ARG_NINT, -300)),
]


@pytest.mark.parametrize("num, cmd, arg, wire, decoded", INT_VECTORS)
def test_spec_vectors_encode_and_decode(
    num: int, cmd: Cmd, arg: int | None, wire: str, decoded: tuple
) -> None:
    pkt = encode_command(cmd, arg)
    assert pkt == h(wire), f"vector {num}"
    assert command_body(cmd, arg) == pkt[3:-2]
    got = decode_command(unframe(pkt))
    assert got.cmd == cmd
    assert (got.argtype, got.value) == decoded


@pytest.mark.parametrize(
    "left, right, value, wire",
    [
        (100, 200, 0x050A, "FA FB 06 20 3B 0A 05 2A 40"),  # vector 13
        (-100, 100, -1275, "FA FB 06 20 1B FB 04 1B 1F"),  # vector 14
        (100, -100, 0x05FB, "FA FB 06 20 3B FB 05 1B 40"),  # vector 15
        (200, 400, 2580, "FA FB 06 20 3B 14 0A 34 45"),  # capture session D
        (-200, 200, -2550, "FA FB 06 20 1B F6 09 16 24"),  # capture session D2
    ],
)
def test_vel2_vectors(left: int, right: int, value: int, wire: str) -> None:
    assert vel2_value(left, right) == value
    pkt = encode_command(Cmd.VEL2, value)
    assert pkt == h(wire)
    got = decode_command(unframe(pkt))
    assert decode_vel2(got.value) == (left, right)
    assert got.raw16 == value & 0xFFFF


def test_vector_21_seto_type_byte_without_value() -> None:
    body = unframe(h("FA FB 04 07 3B 07 3B"))
    got = decode_command(body)
    assert got == CommandPacket(Cmd.SETO, ARG_INT, 0, b"")
    assert got.int_value == 0


def test_vector_22_sim_message_with_aria_terminator() -> None:
    pkt = encode_command(Cmd.SIM_MESSAGE, "hi", aria_nul=True)
    assert pkt == h("FA FB 08 EE 2B 02 68 69 00 59 93")
    got = decode_command(unframe(pkt))
    assert got.argtype == ARG_STR and got.data == b"hi" and got.text == "hi"  # trailing 00 ignored
    assert encode_command(Cmd.SIM_MESSAGE, "hi") == encode_packet(b"\xee\x2b\x02hi")


def test_vector_23_sim_set_pose() -> None:
    pkt = encode_packet(sim_set_pose_body(1000, -2000, 90))
    assert pkt == h("FA FB 10 E0 00 E8 03 00 00 30 F8 FF FF 5A 00 00 00 52 FA")
    body = unframe(pkt)
    got = decode_command(body)
    assert got.cmd == Cmd.SIM_SET_POSE and got.argtype == 0x00 and len(got.data) == 12
    assert decode_sim_set_pose(body) == (1000, -2000, 90)
    assert decode_sim_set_pose(body[:6]) == (1000, 0, 0)  # missing bytes read as 0
    with pytest.raises(ValueError, match="32 bits"):
        sim_set_pose_body(2**31, 0, 0)


def test_command_table_numbers_and_aliases() -> None:
    assert Cmd.PULSE is Cmd.SYNC0 and Cmd.OPEN is Cmd.SYNC1 and Cmd.CLOSE is Cmd.SYNC2
    assert Cmd(0).name == "SYNC0"
    assert Cmd.ESTOP == 55 and Cmd["E_STOP"] is Cmd.ESTOP
    assert Cmd.POWER_12V is Cmd.POWER_24V and Cmd.IMUREQUEST is Cmd.SEEKURIMU
    assert Cmd.RESET == Cmd.POWERONLIKE_RESET == 253
    assert (Cmd.VEL2, Cmd.MOVINGBLINK, Cmd.BATTERYINFO, Cmd.CHARGE, Cmd.TICKSMM) == (32, 49, 62, 68, 93)
    sim = {c.name: c.value for c in Cmd if 224 <= c.value <= 239}
    assert sim == {
        "SIM_SET_POSE": 224,
        "SIM_RESET": 225,
        "SIM_MODEL_CONFIG": 226,
        "SIM_LRF_ENABLE": 230,
        "SIM_LRF_SET_FOV_START": 231,
        "SIM_LRF_SET_FOV_END": 232,
        "SIM_LRF_SET_RES": 233,
        "SIM_CTRL": 236,
        "SIM_STAT": 237,
        "SIM_MESSAGE": 238,
        "SIM_EXIT": 239,
    }
    assert (Cmd.SIM_LOCKSTEP, Cmd.SIM_STEP) == (241, 242)
    assert decode_command(b"\x20\x3b\x00\x00").name == "VEL2"
    assert decode_command(b"\xc8").name == "CMD_200"


def test_int_extremes() -> None:
    assert command_body(Cmd.VEL, 32767) == b"\x0b\x3b\xff\x7f"
    assert command_body(Cmd.VEL, -32768) == b"\x0b\x1b\x00\x80"  # magnitude 0x8000
    assert decode_command(b"\x0b\x1b\x00\x80").value == -32768
    assert decode_command(b"\x0b\x1b\xff\xff").value == -65535  # magnitude read unsigned
    assert decode_command(b"\x0b\x1b\xff\xff").raw16 == 1


@pytest.mark.parametrize(
    "cmd, arg, match",
    [
        (Cmd.VEL, 32768, "out of range -32768..32767"),
        (Cmd.VEL, -32769, "out of range"),
        (256, None, "command number 256"),
        (-1, 1, "command number -1"),
        (Cmd.SAY, "x" * 200, "too long"),
        (Cmd.TTY2, b"x" * 201, "too long"),
        (Cmd.SAY, "\u20ac", "8-bit"),
        (Cmd.VEL, 1.5, "unsupported argument type float"),
    ],
)
def test_encode_errors_are_clear_value_errors(cmd: int, arg: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        encode_command(cmd, arg)  # type: ignore[arg-type]


def test_string_and_data_arguments() -> None:
    assert command_body(Cmd.SAY, "abc") == b"\x0f\x2b\x03abc"
    assert command_body(Cmd.TTY2, b"\x01\x02") == b"\x2a\x2b\x01\x02"  # comDataN: no length byte
    assert command_body(Cmd.SAY, "x" * 199)[2] == 199


def test_decode_tolerance() -> None:
    assert decode_command(b"\x04") == CommandPacket(4)  # no argument
    assert decode_command(b"\x04").int_value == 0
    assert decode_command(b"\x04\x3b\x05").value == 5  # one value byte only
    assert decode_command(b"\x04\x1b").value == 0
    assert decode_command(b"\x04\x3b\x01\x00\xaa").value == 1  # trailing bytes ignored
    assert decode_command(b"\x0f\x2b\x05ab").data == b"ab"  # length beyond the packet
    assert decode_command(b"\x0f\x2b").data == b""
    assert decode_command(b"\x07\x00\x01\x02").data == b"\x01\x02"  # unknown type byte: raw bytes
    with pytest.raises(ValueError, match="empty"):
        decode_command(b"")


def test_round_short_is_arias() -> None:
    assert round_short(0.5) == 0  # floor(x + 0.49): 0.5 rounds down
    assert round_short(0.52) == 1
    assert round_short(-0.5) == -1
    assert round_short(-0.52) == -1
    assert round_short(-0.6) == -1
    assert round_short(1e9) == 32767 and round_short(-1e9) == -32768
    with pytest.raises(ValueError):
        round_short(float("nan"))


def test_vel2_rounding_and_clamping() -> None:
    assert decode_vel2(vel2_value(10, 10.4)) == (0, 20)  # 0.5 -> 0, 0.52 -> 1
    # ARIA would clamp to 128 and wrap to -128 (full reverse); we stop at 127.
    assert decode_vel2(vel2_value(3000, -3000)) == (127 * 20, -127 * 20)
    assert decode_vel2(vel2_value(300, 300, divisor=10), divisor=10) == (300, 300)
    assert two_bytes_value(0xFB, 0x05) == -1275
    with pytest.raises(ValueError, match="divisor"):
        vel2_value(100, 100, divisor=0)
    with pytest.raises(ValueError):
        vel2_value(float("inf"), 0)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 255), st.integers(-32768, 32767))
def test_int_command_round_trip(cmd: int, value: int) -> None:
    pkt = encode_command(cmd, value)
    got = decode_command(unframe(pkt))
    assert (got.cmd, got.value) == (cmd, value)
    assert got.argtype == (ARG_INT if value >= 0 else ARG_NINT)
    assert encode_command(got.cmd, got.value) == pkt


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 255), st.binary(max_size=199), st.booleans())
def test_string_command_round_trip(cmd: int, raw: bytes, nul: bool) -> None:
    text = raw.decode("latin-1")
    got = decode_command(unframe(encode_command(cmd, text, aria_nul=nul)))
    assert (got.cmd, got.argtype, got.data, got.text) == (cmd, ARG_STR, raw, text)


@settings(max_examples=200, deadline=None)
@given(st.integers(-127, 127), st.integers(-127, 127))
def test_vel2_round_trip(left: int, right: int) -> None:
    value = vel2_value(left * 20, right * 20)
    assert -32768 <= value <= 32767
    got = decode_command(unframe(encode_command(Cmd.VEL2, value)))
    assert decode_vel2(got.value) == (left * 20, right * 20)
