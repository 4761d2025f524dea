"""ARCOS client commands: numbers, ARIA's argument encodings and the tolerant server decoder.

Spec sections 1.4 (argument encoding), 3 (command table) and 6.3 (VEL2). Pure code.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from enum import IntEnum

from .framing import ProtocolError, encode_packet

ARG_INT, ARG_NINT, ARG_STR = 0x3B, 0x1B, 0x2B
# ARIA refuses longer string / raw-data arguments (AriaCoda ArRobotPacketSender).
MAX_STR_ARG = 199
MAX_DATA_ARG = 200
VEL2_DIVISOR = 20
VEL2_LIMIT = 127  # ARIA clamps to +-128 and 128 then wraps to -128; we stop at 127
# HOSTBAUD's int argument is an index into this table (spec 3, command 50).
HOSTBAUD_RATES = (9600, 19200, 38400, 57600, 115200)


class Cmd(IntEnum):
    """Every client command number of spec section 3, aliases included."""

    SYNC0 = 0
    PULSE = 0
    SETLATV = 0  # ARIA placeholder (0): only ever sent with HasLatVel, never for a PatrolBot
    SYNC1 = 1
    OPEN = 1
    SYNC2 = 2
    CLOSE = 2
    POLLING = 3
    ENABLE = 4
    SETA = 5
    SETV = 6
    SETO = 7
    MOVE = 8
    ROTATE = 9
    SETRV = 10
    VEL = 11
    HEAD = 12
    DHEAD = 13
    SAY = 15
    JOYINFO = 17
    CONFIG = 18
    ENCODER = 19
    SETRVDIR = 20
    RVEL = 21
    DCHEAD = 22
    SETRA = 23
    IMUREQUEST = 26
    SEEKURIMU = 26
    SONAR = 28
    STOP = 29
    DIGOUT = 30
    VEL2 = 32
    GRIPPER = 33
    ADSEL = 35
    GRIPPERVAL = 36
    GRIPPERPACREQUEST = 37
    GYROCALCW = 38
    GYROCALCCW = 39
    IOREQUEST = 40
    PTUPOS = 41
    TTY2 = 42
    GETAUX = 43
    BUMPSTALL = 44
    TCM2 = 45
    JOYDRIVE = 47
    SONARCYCLE = 48
    MOVINGBLINK = 49
    HOSTBAUD = 50
    AUX1BAUD = 51
    AUX2BAUD = 52
    AUX3BAUD = 53
    ESTOP = 55
    E_STOP = 55
    ESTALL = 56
    GYRO = 58
    TTY4 = 60
    GETAUX3 = 61
    BATTERYINFO = 62
    CALCOMP = 65
    TTY3 = 66
    GETAUX2 = 67
    CHARGE = 68
    ARM_INFO = 70
    ARM_STATUS = 71
    ARM_INIT = 72
    ARM_CHECK = 73
    ARM_POWER = 74
    ARM_HOME = 75
    ARM_PARK = 76
    ARM_POS = 77
    ARM_SPEED = 78
    ARM_STOP = 79
    ARM_AUTOPARK = 80
    ARM_GRIPPARK = 81
    ROTKP = 82
    ROTKV = 83
    ROTKI = 84
    TRANSKP = 85
    TRANSKV = 86
    TRANSKI = 87
    REVCOUNT = 88
    DRIFTFACTOR = 89
    SOUND = 90
    PLAYLIST = 91
    SOUNDTOG = 92
    TICKSMM = 93
    POWER_PC = 95
    POWER_LRF = 96
    POWER_5V = 97
    POWER_12V = 98
    POWER_24V = 98
    LATVEL = 110
    LATACCEL = 113
    RECENTERWHEELS = 120
    ACCELINFO = 123
    TORQUEINFO = 124
    POWER_AUX_PC = 125
    POWER_TOUCHSCREEN = 126
    POWER_PTZ = 127
    POWER_AUDIO = 128
    POWER_LRF2 = 129
    HEADINGINFO = 149
    ROTVEL_CLOSEDLOOP_ENABLE = 150
    # Pioneer LX (MTX) only.
    SRECORD = 210
    MARCDEBUG = 211
    WHEEL_LIGHT = 212
    ABSOLUTE_MAXES = 213
    SAFETY_STATE_INFO = 214
    SAFETY_SET_STATE = 215
    SAFETY_DISABLE_POWER_OFF_TIMER = 216
    SAFETY_ZONE_ACTIVE = 217
    WHEELINFO_REQUEST = 218
    MARC_CONFIG_SET = 219
    MARC_CONFIG_GET = 220
    # Simulator only (MobileSim / AMRISim).
    SIM_SET_POSE = 224
    SIM_RESET = 225
    SIM_MODEL_CONFIG = 226
    SIM_LRF_ENABLE = 230
    SIM_LRF_SET_FOV_START = 231
    SIM_LRF_SET_FOV_END = 232
    SIM_LRF_SET_RES = 233
    SIM_CTRL = 236
    SIM_STAT = 237
    SIM_MESSAGE = 238
    SIM_EXIT = 239
    # patrolbot extensions (docs/architecture.md, "The lockstep convention").
    SIM_LOCKSTEP = 241
    SIM_STEP = 242
    SIM_TRUTH = 243  # patrolbot extension: int 1 = SimTruth (0xF3) after every SIP, 0 = off
    BATTEST = 250
    DIGTEMPTEST = 251
    SPOOFANALOGTEMP = 252
    RESET = 253
    POWERONLIKE_RESET = 253
    MAINTENANCE = 255
    # The old SRISim numbers (61-69 "LOADPARAM", "ENDSIM", ...) are left out on purpose: they
    # collide with real commands (62 is BATTERYINFO, which ARIA sends at every connect).


def _check_cmd(cmd: int) -> int:
    if not 0 <= cmd <= 255:
        raise ValueError(f"command number {cmd} is out of range 0..255")
    return int(cmd)


def command_body(cmd: int, arg: int | str | bytes | None = None, *, aria_nul: bool = False) -> bytes:
    """Command byte plus argument, encoded as ARIA does (spec 1.4).

    int >= 0: ``3B`` + u16; int < 0: ``1B`` + |v| as u16; str: ``2B`` + length + bytes (plus
    ARIA ``comStr``'s uncounted trailing ``00`` if ``aria_nul``); bytes: ``2B`` + raw bytes.
    """
    c = _check_cmd(cmd)
    if arg is None:
        return bytes((c,))
    if isinstance(arg, int):
        if not -32768 <= arg <= 32767:
            raise ValueError(f"command {c}: int argument {arg} is out of range -32768..32767")
        if arg >= 0:
            return struct.pack("<BBH", c, ARG_INT, arg)
        return struct.pack("<BBH", c, ARG_NINT, -arg)
    if isinstance(arg, str):
        try:
            raw = arg.encode("latin-1")
        except UnicodeEncodeError:
            raise ValueError(f"command {c}: string argument {arg!r} is not 8-bit text") from None
        if len(raw) > MAX_STR_ARG:
            raise ValueError(
                f"command {c}: string argument of {len(raw)} characters is too long (at most {MAX_STR_ARG})"
            )
        return bytes((c, ARG_STR, len(raw))) + raw + (b"\x00" if aria_nul else b"")
    if isinstance(arg, bytes | bytearray | memoryview):
        raw = bytes(arg)
        if len(raw) > MAX_DATA_ARG:
            raise ValueError(
                f"command {c}: data argument of {len(raw)} bytes is too long (at most {MAX_DATA_ARG})"
            )
        return bytes((c, ARG_STR)) + raw
    raise ValueError(f"command {c}: unsupported argument type {type(arg).__name__}")


def encode_command(cmd: int, arg: int | str | bytes | None = None, *, aria_nul: bool = False) -> bytes:
    """A complete framed command packet (see `command_body`)."""
    return encode_packet(command_body(cmd, arg, aria_nul=aria_nul))


@dataclass(frozen=True, slots=True)
class CommandPacket:
    """A decoded client command.

    ``argtype`` is the byte after the command (None if absent). ``value`` is the signed int of a
    ``3B``/``1B`` argument (0 if the type byte came without value bytes), else None. ``data`` is
    the string of a ``2B`` argument (by its length byte) or the raw bytes after any other type byte.
    ``body`` is the whole body as received (not compared), for commands with their own layout.
    """

    cmd: int
    argtype: int | None = None
    value: int | None = None
    data: bytes = b""
    body: bytes = field(default=b"", compare=False, repr=False)

    @property
    def int_value(self) -> int:
        """The int argument, with a missing argument read as 0 (spec 1.4 server rule)."""
        return 0 if self.value is None else self.value

    @property
    def raw16(self) -> int:
        """The argument as a 16-bit pattern, for bit-field/byte-pair commands (VEL2, DIGOUT, PTUPOS)."""
        return self.int_value & 0xFFFF

    @property
    def text(self) -> str:
        """The string argument as text (latin-1, so every byte survives)."""
        return self.data.decode("latin-1")

    @property
    def name(self) -> str:
        """The canonical command name, or ``CMD_<n>`` for numbers we do not know."""
        try:
            return Cmd(self.cmd).name
        except ValueError:
            return f"CMD_{self.cmd}"


def decode_command(body: bytes) -> CommandPacket:
    """Decode a command body tolerantly, like firmware (spec 1.4 server rule)."""
    if not body:
        raise ProtocolError("empty command packet (no command byte)")
    cmd = body[0]
    if len(body) == 1:
        return CommandPacket(cmd, body=bytes(body))
    argtype = body[1]
    rest = body[2:]
    if argtype == ARG_INT or argtype == ARG_NINT:
        # Tolerate a type byte with no or one value byte (p2os sends SETO as 07 3B).
        mag = rest[0] | (rest[1] << 8) if len(rest) >= 2 else (rest[0] if rest else 0)
        value = mag if argtype == ARG_INT else -mag
        return CommandPacket(cmd, argtype, value, bytes(rest), bytes(body))
    if argtype == ARG_STR:
        if not rest:
            return CommandPacket(cmd, argtype, None, b"", bytes(body))
        n = rest[0]
        return CommandPacket(cmd, argtype, None, bytes(rest[1 : 1 + n]), bytes(body))
    return CommandPacket(cmd, argtype, None, bytes(rest), bytes(body))


def two_bytes_value(hi: int, lo: int) -> int:
    """``(hi << 8) | lo`` read as a signed 16-bit int, as ARIA's ``com2Bytes`` sends it."""
    v = ((hi & 0xFF) << 8) | (lo & 0xFF)
    return v - 0x10000 if v & 0x8000 else v


def round_short(x: float) -> int:
    """ARIA's rounding to a short: ``floor(x + 0.49)`` (so 0.5 rounds down), clamped to i16."""
    if not math.isfinite(x):
        raise ValueError(f"cannot round {x} to an integer")
    return max(-32768, min(32767, math.floor(x + 0.49)))


def vel2_value(left_mm_s: float, right_mm_s: float, divisor: int = VEL2_DIVISOR) -> int:
    """The signed 16-bit VEL2 argument for the wheel speeds: high byte left, low byte right.

    Each wheel is rounded like ARIA to units of ``divisor`` mm/s and clamped to +-127
    (ARIA's 128 wraps to -128, spec 6.3). Send it with ``encode_command(Cmd.VEL2, value)``.
    """
    if divisor <= 0:
        raise ValueError(f"VEL2 divisor must be positive, got {divisor}")
    lft = max(-VEL2_LIMIT, min(VEL2_LIMIT, round_short(left_mm_s / divisor)))
    rgt = max(-VEL2_LIMIT, min(VEL2_LIMIT, round_short(right_mm_s / divisor)))
    return two_bytes_value(lft, rgt)


def _int8(b: int) -> int:
    return b - 0x100 if b & 0x80 else b


def decode_vel2(value: int, divisor: int = VEL2_DIVISOR) -> tuple[int, int]:
    """(left, right) mm/s from a VEL2 argument value (sign already applied), as firmware does."""
    raw = value & 0xFFFF
    return _int8(raw >> 8) * divisor, _int8(raw & 0xFF) * divisor


def sim_set_pose_body(x_mm: int, y_mm: int, th_deg: int) -> bytes:
    """SIM_SET_POSE body: command, ARIA's ignored ``00`` type byte, then three i32 (spec 3)."""
    try:
        return struct.pack("<BBiii", Cmd.SIM_SET_POSE, 0, x_mm, y_mm, th_deg)
    except struct.error:
        raise ValueError(f"SIM_SET_POSE values {x_mm}, {y_mm}, {th_deg} do not fit in 32 bits") from None


def decode_sim_set_pose(body: bytes) -> tuple[int, int, int]:
    """(x mm, y mm, th deg) from a SIM_SET_POSE body (whatever its type byte); missing bytes read 0."""
    raw = (bytes(body[2:14]) + bytes(12))[:12]
    x, y, th = struct.unpack("<iii", raw)
    return x, y, th


# ---- the lockstep extension (docs/architecture.md, "The lockstep convention") ------------------

MAX_STEP_CYCLES = 100  # a SIM_STEP may ask for at most this many cycles beyond the last one run
_SIM_STEP = struct.Struct("<BBBI")  # command, 2B, length 4, u32 target cycle


def sim_step_body(cycle: int) -> bytes:
    """SIM_STEP to cycle ``cycle``: ``F2 2B 04`` + u32 LE (a string argument of 4 bytes).

    The target is absolute, so a re-sent step is idempotent: the emulator runs the cycles up to
    ``cycle`` once, and answers a step it has already run by re-sending that cycle's packets.
    """
    if not 1 <= cycle <= 0xFFFFFFFF:
        raise ValueError(f"SIM_STEP target cycle {cycle} is out of range 1..4294967295")
    return _SIM_STEP.pack(Cmd.SIM_STEP, ARG_STR, 4, cycle)


def decode_sim_step(pkt: CommandPacket) -> int | None:
    """The target cycle of a SIM_STEP, or None if it is not the 4-byte form (an old relative
    ``SIM_STEP n`` with an int argument, or a malformed one): the emulator ignores those."""
    if pkt.cmd != Cmd.SIM_STEP or pkt.argtype != ARG_STR or len(pkt.data) != 4:
        return None
    cycle: int = struct.unpack("<I", pkt.data)[0]
    return cycle
