"""Server-to-client ARCOS packets as frozen dataclasses with ``encode()`` / ``decode()``.

Bodies only (type byte + data); frame them with `framing.encode_packet`. Layouts follow spec
sections 2.2 (SYNC), 4 (standard SIP), 5 (CONFIG, ENCODER, IO, SIMSTAT) and the lockstep
convention in docs/architecture.md. Decoders raise `ProtocolError` (a ValueError) for bodies
they cannot make sense of; the SIP and CONFIG decoders accept short packets the way ARIA does.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, fields, make_dataclass
from enum import IntEnum
from operator import attrgetter
from typing import ClassVar, Self

from .framing import ProtocolError


class PacketType(IntEnum):
    """Every server packet type (the byte after the count) this code sends or reads: the one table.

    Spec sections 2.2 (SYNC replies), 4 (SIP), 5 (CONFIG, ENCODER, IO, SIMSTAT), 1.6 (reset) and
    the lockstep convention in docs/architecture.md (LOCKSTEP_ACK, STEP_ACK: patrolbot's own).
    """

    SYNC0 = 0x00
    SYNC1 = 0x01
    SYNC2 = 0x02  # name, class, subclass
    CONFIG = 0x20
    SIP_STOPPED = 0x32
    SIP_MOVING = 0x33
    SIMSTAT = 0x62  # simulator only (MobileSim / AMRISim)
    ENCODER = 0x90
    IO = 0xF0
    LOCKSTEP_ACK = 0xF1  # patrolbot extension: answer to SIM_LOCKSTEP
    STEP_ACK = 0xF2  # patrolbot extension: ends each lockstep cycle (answer to SIM_STEP)
    SIM_TRUTH = 0xF3  # patrolbot extension: full-precision ground truth (after SIM_TRUTH 1)
    RESET_FE = 0xFE  # "microcontroller reset" to ARIA (spec 1.6): never sent
    RESET_FF = 0xFF  # the same


# Types ARIA reads as "microcontroller reset" and drops the link on (spec 1.6): never send them.
RESET_TYPES = frozenset({PacketType.RESET_FE, PacketType.RESET_FF})


def is_sip(ptype: int) -> bool:
    """Any 0x3X type counts as the cycle's SIP for timing and stale-session purposes (spec 4.1, 9).

    Only SIP_STOPPED / SIP_MOVING decode as `StandardSip` (ARIA's motor handler takes just those).
    """
    return 0x30 <= ptype <= 0x3F


# SIMSTAT latitude/longitude are i32 degrees x 1e7: AMRISim's code writes "x 10e6" (= 1e7) and
# ARIA's ArSimUtil reads it the same way; only AMRISim's README says 1e6 (spec 5.6).
LATLON_SCALE = 1e7


def _cstr(value: str, where: str) -> bytes:
    """``value`` as latin-1 bytes plus the ``00`` terminator."""
    try:
        raw = value.encode("latin-1")
    except UnicodeEncodeError:
        raise ValueError(f"{where}: {value!r} is not 8-bit text") from None
    if b"\x00" in raw:
        raise ValueError(f"{where}: {value!r} contains a NUL character")
    return raw + b"\x00"


def _read_cstr(data: bytes, off: int) -> tuple[str, int]:
    """A NUL-terminated string at ``off`` (unterminated: up to the end); returns (text, next offset)."""
    end = data.find(b"\x00", off)
    if end < 0:
        return data[off:].decode("latin-1"), len(data)
    return data[off:end].decode("latin-1"), end + 1


def _field_error(obj: object, names: tuple[str, ...], fmts: str, where: str) -> ValueError:
    """Name the first field whose value does not fit its wire type (called only on failure)."""
    for name, fmt in zip(names, fmts):
        value = getattr(obj, name)
        try:
            struct.pack("<" + fmt, value)
        except (struct.error, TypeError):
            return ValueError(f"{where}: field {name}={value!r} does not fit its wire type ({fmt})")
    return ValueError(f"{where}: a field does not fit its wire type")


# ---------------------------------------------------------------------------------------------
# SYNC replies


@dataclass(frozen=True, slots=True)
class SyncReply:
    """Wait-mode reply to SYNC0/1/2; only the SYNC2 reply carries the identification strings."""

    step: int
    name: str = ""
    robot_class: str = ""
    subclass: str = ""

    def encode(self) -> bytes:
        """Type ``step``; for step 2 followed by name, class and subclass (NUL-terminated)."""
        if self.step in (0, 1):
            if self.name or self.robot_class or self.subclass:
                raise ValueError(f"SyncReply: the SYNC{self.step} reply carries no strings")
            return bytes((self.step,))
        if self.step != 2:
            raise ValueError(f"SyncReply: step must be 0, 1 or 2, got {self.step}")
        return b"".join(
            (
                b"\x02",
                _cstr(self.name, "SyncReply.name"),
                _cstr(self.robot_class, "SyncReply.robot_class"),
                _cstr(self.subclass, "SyncReply.subclass"),
            )
        )

    @classmethod
    def decode(cls, body: bytes) -> Self:
        """Decode a type 0/1/2 body; missing SYNC2 strings read as empty."""
        if not body or body[0] > 2:
            raise ProtocolError(f"not a SYNC reply: {bytes(body[:1]).hex() or 'empty'}")
        if body[0] != 2:
            return cls(body[0])
        name, off = _read_cstr(body, 1)
        robot_class, off = _read_cstr(body, off)
        subclass, off = _read_cstr(body, off)
        return cls(2, name, robot_class, subclass)


# ---------------------------------------------------------------------------------------------
# Standard SIP

_SIP_CORE = struct.Struct("<BHHhhhBHhHBB")  # type .. sonar count: 20 bytes
_SONAR = struct.Struct("<BH")
# Extension groups in wire order, each present completely or not at all (spec 4.2): ARIA reads
# a group only if bytes remain, and GRIP_STATE..DIGOUT are one group.
_SIP_GROUPS: tuple[tuple[tuple[str, ...], struct.Struct], ...] = (
    (("grip_state", "anport", "analog", "digin", "digout"), struct.Struct("<BBBBB")),
    (("battery_x10",), struct.Struct("<H")),
    (("charge_state",), struct.Struct("<B")),
    (("rot_vel",), struct.Struct("<h")),
    (("fault_flags",), struct.Struct("<H")),
    (("lat_vel",), struct.Struct("<h")),
    (("temperature",), struct.Struct("<b")),
    (("state_of_charge",), struct.Struct("<b")),
    (("uctime",), struct.Struct("<I")),
    (("flags3",), struct.Struct("<I")),
)
_SIP_EXT_NAMES = tuple(n for names, _ in _SIP_GROUPS for n in names)
# Hot path: for every count of bytes left after the sonar list, one struct that reads all the
# complete groups at once, plus the Nones for the absent fields.
_SIP_EXT_BY_LEN: list[tuple[struct.Struct, tuple[None, ...]]] = []
for _left in range(sum(st.size for _, st in _SIP_GROUPS) + 1):
    _fmt, _size, _count = "<", 0, 0
    for _names, _st in _SIP_GROUPS:
        if _size + _st.size > _left:
            break
        _fmt, _size, _count = _fmt + _st.format[1:], _size + _st.size, _count + len(_names)
    _SIP_EXT_BY_LEN.append((struct.Struct(_fmt), (None,) * (len(_SIP_EXT_NAMES) - _count)))
del _left, _fmt, _size, _count, _names, _st
_CORE_NAMES = (
    "x", "y", "th", "left_vel", "right_vel", "battery", "stall_bumpers", "control", "flags", "compass"
)  # fmt: skip
TEMPERATURE_NONE = -128  # "no sensor" (ARIA); AMRISim sends -127


@dataclass(frozen=True, slots=True)
class StandardSip:
    """The standard server information packet (type 0x32 stopped, 0x33 moving).

    Raw wire units: x/y u16 odometry counters (DistConvFactor), th/control i16 angle units
    (4096 per turn), wheel speeds mm/s, battery 0.1 V, compass 2-degree units, sonar a tuple of
    (index, range mm). Extension fields are None when absent; set fields must form a prefix of
    the groups of spec 4.2 (grip_state..digout together). rot_vel is 0.1 deg/s, battery_x10 0.1 V.
    """

    x: int = 0
    y: int = 0
    th: int = 0
    left_vel: int = 0
    right_vel: int = 0
    battery: int = 0
    stall_bumpers: int = 0
    control: int = 0
    flags: int = 0
    compass: int = 0
    sonar: tuple[tuple[int, int], ...] = ()
    moving: bool = False
    grip_state: int | None = None
    anport: int | None = None
    analog: int | None = None
    digin: int | None = None
    digout: int | None = None
    battery_x10: int | None = None
    charge_state: int | None = None
    rot_vel: int | None = None
    fault_flags: int | None = None
    lat_vel: int | None = None
    temperature: int | None = None
    state_of_charge: int | None = None
    uctime: int | None = None
    flags3: int | None = None

    @property
    def ptype(self) -> int:
        return PacketType.SIP_MOVING if self.moving else PacketType.SIP_STOPPED

    def encode(self) -> bytes:
        """The SIP body: core, sonar list, then the extension groups that are set."""
        # Hot path (the emulator sends one per cycle): the set extension fields are a prefix of
        # whole groups and every value fits, so one pack does it; anything else takes the path
        # below, which names what is wrong.
        ext = _sip_ext_values(self)
        try:
            m = ext.index(None)
        except ValueError:
            m = len(ext)
        enc = _SIP_ENC_BY_SET.get(m)
        sonar = self.sonar
        if enc is not None and len(sonar) <= 255 and ext[m:] == _SIP_NONES[m:]:
            try:
                head = _SIP_CORE.pack(
                    PacketType.SIP_MOVING if self.moving else PacketType.SIP_STOPPED, self.x, self.y,
                    self.th, self.left_vel, self.right_vel, self.battery, self.stall_bumpers,
                    self.control, self.flags, self.compass, len(sonar))
                tail = enc.pack(*ext[:m])
                if not sonar:
                    return head + tail
                return b"".join((head, *(_SONAR.pack(i, r) for i, r in sonar), tail))
            except (struct.error, TypeError, ValueError):
                pass
        try:
            parts = [
                _SIP_CORE.pack(
                    self.ptype, self.x, self.y, self.th, self.left_vel, self.right_vel, self.battery,
                    self.stall_bumpers, self.control, self.flags, self.compass, len(self.sonar),
                )
            ]  # fmt: skip
        except struct.error:
            raise _field_error(self, _CORE_NAMES, "HHhhhBHhHB", "StandardSip") from None
        if len(self.sonar) > 255:
            raise ValueError(f"StandardSip: {len(self.sonar)} sonar readings (at most 255)")
        try:
            parts.extend(_SONAR.pack(i, r) for i, r in self.sonar)
        except (struct.error, TypeError, ValueError):
            raise ValueError(
                f"StandardSip: sonar readings must be (index 0..255, range 0..65535) pairs: {self.sonar!r}"
            ) from None
        missing: str | None = None
        for names, st in _SIP_GROUPS:
            values = [getattr(self, n) for n in names]
            absent = [n for n, v in zip(names, values) if v is None]
            if len(absent) == len(names):
                missing = missing or names[0]
                continue
            if absent:
                raise ValueError(
                    f"StandardSip: group {'/'.join(names)} is incomplete ({', '.join(absent)} unset)"
                )
            if missing is not None:
                raise ValueError(
                    f"StandardSip: {names[0]} is set but the earlier extension field {missing} is not"
                    " (extension fields are sent in order)"
                )
            try:
                parts.append(st.pack(*values))
            except struct.error:
                raise _field_error(self, names, st.format[1:], "StandardSip") from None
        return b"".join(parts)

    @classmethod
    def decode(cls, body: bytes) -> Self:
        """Decode a 0x3X SIP body; extension groups are read while complete ones remain."""
        n = len(body)
        if n < 20:
            raise ProtocolError(f"SIP too short: {n} bytes (the core needs 20)")
        ptype, x, y, th, lv, rv, batt, stall, control, flags, compass, k = _SIP_CORE.unpack_from(body)
        if ptype & 0xF0 != 0x30:
            raise ProtocolError(f"not a SIP: type 0x{ptype:02X}")
        e = 20 + 3 * k
        if e > n:
            raise ProtocolError(f"SIP sonar list truncated: {k} readings need {3 * k} bytes, {n - 20} left")
        sonar = tuple(_SONAR.iter_unpack(body[20:e])) if k else ()
        # Complete groups only: a partial group (ARIA would reject it) and trailing bytes are ignored.
        st, absent = _SIP_EXT_BY_LEN[min(n - e, len(_SIP_EXT_BY_LEN) - 1)]
        if cls is not StandardSip:  # a subclass may have another layout: its own constructor
            return cls(
                x, y, th, lv, rv, batt, stall, control, flags, compass, sonar, ptype == PacketType.SIP_MOVING,
                *st.unpack_from(body, e), *absent,
            )  # fmt: skip
        # The frozen dataclass's __init__ stores each of the 26 fields through object.__setattr__,
        # two thirds of the decode time. The twin below has the same slots and a plain __init__;
        # its instance, re-classed, is that StandardSip (same layout, same values, frozen again).
        sip = _SipSlots(
            x, y, th, lv, rv, batt, stall, control, flags, compass, sonar, ptype == PacketType.SIP_MOVING,
            *st.unpack_from(body, e), *absent,
        )  # fmt: skip
        sip.__class__ = StandardSip
        return sip  # type: ignore[no-any-return]

    # Bit fields (spec 4.3).
    @property
    def motors_enabled(self) -> bool:
        return bool(self.flags & 0x0001)

    @property
    def sonar_enabled(self) -> bool:
        """Any of the sonar arrays 1-4 enabled (FLAGS bits 1-4)."""
        return bool(self.flags & 0x001E)

    @property
    def estop_pressed(self) -> bool:
        return bool(self.flags & 0x0020)

    @property
    def estall(self) -> bool:
        return bool(self.flags & 0x0040)

    @property
    def charger_power_good(self) -> bool:
        return bool(self.flags & 0x0400)

    @property
    def left_stalled(self) -> bool:
        return bool(self.stall_bumpers & 0x0001)

    @property
    def right_stalled(self) -> bool:
        return bool(self.stall_bumpers & 0x0100)

    @property
    def front_bumps(self) -> list[int]:
        """Front bumper segments in contact (bit 9 = segment 0)."""
        return [i for i in range(7) if self.stall_bumpers & (1 << (9 + i))]

    @property
    def rear_bumps(self) -> list[int]:
        """Rear bumper segments in contact (bit 1 = segment 0)."""
        return [i for i in range(7) if self.stall_bumpers & (1 << (1 + i))]

    @property
    def battery_volts(self) -> float:
        """Real battery voltage if the SIP has it (BATTERYX10), else the 12 V-normalised one."""
        return (self.battery if self.battery_x10 is None else self.battery_x10) / 10.0


# StandardSip's hot paths (see decode and encode): a twin class with the same slots in the same
# order and a plain __init__, and one struct per count of leading extension groups that are set.
_SipSlots = make_dataclass(
    "_SipSlots", [f.name for f in fields(StandardSip)], slots=True, eq=False, repr=False, match_args=False)
assert _SipSlots.__slots__ == StandardSip.__slots__  # type: ignore[attr-defined]  # layout for __class__
_sip_ext_values = attrgetter(*_SIP_EXT_NAMES)
_SIP_NONES: tuple[None, ...] = (None,) * len(_SIP_EXT_NAMES)
_SIP_ENC_BY_SET: dict[int, struct.Struct] = {}
_fmt, _count = "<", 0
_SIP_ENC_BY_SET[0] = struct.Struct(_fmt)
for _names, _st in _SIP_GROUPS:
    _fmt, _count = _fmt + _st.format[1:], _count + len(_names)
    _SIP_ENC_BY_SET[_count] = struct.Struct(_fmt)
del _fmt, _count, _names, _st


# ---------------------------------------------------------------------------------------------
# CONFIG

# Every field of spec 5.1 in wire order: (name, struct code or "s" for a NUL-terminated string).
_CONFIG_FIELDS: tuple[tuple[str, str], ...] = (
    ("robot_class", "s"), ("subclass", "s"), ("serial", "s"), ("four_mots", "B"),
    ("rot_vel_top", "H"), ("trans_vel_top", "H"), ("rot_accel_top", "H"), ("trans_accel_top", "H"),
    ("pwm_max", "H"), ("name", "s"), ("sip_cycle", "B"), ("host_baud", "B"), ("aux1_baud", "B"),
    ("has_gripper", "H"), ("front_sonar", "H"), ("rear_sonar", "B"), ("low_battery", "H"),
    ("rev_count", "H"), ("watchdog", "H"), ("normal_mpacs", "B"), ("stall_val", "H"),
    ("stall_count", "H"), ("joy_vel", "H"), ("joy_rot_vel", "H"), ("rot_vel_max", "H"),
    ("trans_vel_max", "H"), ("rot_accel", "H"), ("rot_decel", "H"), ("rot_kp", "H"), ("rot_kv", "H"),
    ("rot_ki", "H"), ("trans_accel", "H"), ("trans_decel", "H"), ("trans_kp", "H"), ("trans_kv", "H"),
    ("trans_ki", "H"), ("front_bumps", "B"), ("rear_bumps", "B"), ("charger", "B"),
    ("sonar_cycle", "B"), ("auto_baud", "B"), ("gyro_type", "B"), ("drift_factor", "h"),
    ("aux2_baud", "B"), ("aux3_baud", "B"), ("ticks_mm", "H"), ("shutdown_voltage", "H"),
    ("firmware_version", "s"), ("gyro_cw", "H"), ("gyro_ccw", "H"), ("kinematics_delay", "B"),
    ("lat_vel_top", "H"), ("lat_accel_top", "H"), ("lat_vel_max", "H"), ("lat_accel", "H"),
    ("lat_decel", "H"), ("powerbot_charge_threshold", "H"), ("pdb_port", "B"),
    ("gyro_rate_limit", "H"), ("high_temperature_shutdown", "b"), ("power_bits", "H"),
    ("battery_type", "B"), ("state_of_charge_low", "H"), ("state_of_charge_shutdown", "H"),
    ("bootloader_version", "s"), ("config_flags", "I"), ("gyro_fw_version", "h"),
)  # fmt: skip
_CONFIG_STRUCTS = {code: struct.Struct("<" + code) for code in "BHhbI"}


@dataclass(frozen=True, slots=True)
class ConfigPacket:
    """The CONFIG packet (type 0x20): all 67 fields of spec 5.1, in wire order.

    ``robot_class``/``subclass`` are the spec's "type"/"subtype"; ``four_mots`` is the unnamed
    byte 4. ``*_top`` are absolute limits, ``rot_vel_max`` .. ``trans_decel`` the current ones.
    """

    PTYPE: ClassVar[int] = PacketType.CONFIG

    robot_class: str = ""
    subclass: str = ""
    serial: str = ""
    four_mots: int = 0
    rot_vel_top: int = 0
    trans_vel_top: int = 0
    rot_accel_top: int = 0
    trans_accel_top: int = 0
    pwm_max: int = 0
    name: str = ""
    sip_cycle: int = 0
    host_baud: int = 0
    aux1_baud: int = 0
    has_gripper: int = 0
    front_sonar: int = 0
    rear_sonar: int = 0
    low_battery: int = 0
    rev_count: int = 0
    watchdog: int = 0
    normal_mpacs: int = 0
    stall_val: int = 0
    stall_count: int = 0
    joy_vel: int = 0
    joy_rot_vel: int = 0
    rot_vel_max: int = 0
    trans_vel_max: int = 0
    rot_accel: int = 0
    rot_decel: int = 0
    rot_kp: int = 0
    rot_kv: int = 0
    rot_ki: int = 0
    trans_accel: int = 0
    trans_decel: int = 0
    trans_kp: int = 0
    trans_kv: int = 0
    trans_ki: int = 0
    front_bumps: int = 0
    rear_bumps: int = 0
    charger: int = 0
    sonar_cycle: int = 0
    auto_baud: int = 0
    gyro_type: int = 0
    drift_factor: int = 0
    aux2_baud: int = 0
    aux3_baud: int = 0
    ticks_mm: int = 0
    shutdown_voltage: int = 0
    firmware_version: str = ""
    gyro_cw: int = 0
    gyro_ccw: int = 0
    kinematics_delay: int = 0
    lat_vel_top: int = 0
    lat_accel_top: int = 0
    lat_vel_max: int = 0
    lat_accel: int = 0
    lat_decel: int = 0
    powerbot_charge_threshold: int = 0
    pdb_port: int = 0
    gyro_rate_limit: int = 0
    high_temperature_shutdown: int = 0
    power_bits: int = 0
    battery_type: int = 0
    state_of_charge_low: int = 0
    state_of_charge_shutdown: int = 0
    bootloader_version: str = ""
    config_flags: int = 0
    gyro_fw_version: int = 0

    def encode(self) -> bytes:
        """The complete CONFIG body (every field)."""
        parts = [bytes((PacketType.CONFIG,))]
        for name, code in _CONFIG_FIELDS:
            value = getattr(self, name)
            if code == "s":
                if not isinstance(value, str):
                    raise ValueError(f"ConfigPacket: field {name}={value!r} must be a string")
                parts.append(_cstr(value, f"ConfigPacket.{name}"))
                continue
            try:
                parts.append(_CONFIG_STRUCTS[code].pack(value))
            except struct.error:
                raise ValueError(
                    f"ConfigPacket: field {name}={value!r} does not fit its wire type ({code})"
                ) from None
        return b"".join(parts)

    @classmethod
    def decode(cls, body: bytes) -> Self:
        """Decode a CONFIG body; fields missing at the end read as 0 / "" (as in ARIA)."""
        if not body or body[0] != PacketType.CONFIG:
            raise ProtocolError("not a CONFIG packet (type 0x20)")
        body = bytes(body)
        n = len(body)
        off = 1
        values: dict[str, int | str] = {}
        for name, code in _CONFIG_FIELDS:
            if off >= n:
                break  # the rest keep their defaults
            if code == "s":
                values[name], off = _read_cstr(body, off)
                continue
            st = _CONFIG_STRUCTS[code]
            if off + st.size > n:
                break  # a partial field reads as 0, like ARIA's short read
            values[name] = st.unpack_from(body, off)[0]
            off += st.size
        return cls(**values)  # type: ignore[arg-type]


# ---------------------------------------------------------------------------------------------
# Other packets

_ENCODER = struct.Struct("<Bii")


@dataclass(frozen=True, slots=True)
class EncoderPacket:
    """ENCODER packet (type 0x90): accumulated left and right encoder ticks, i32 each."""

    PTYPE: ClassVar[int] = PacketType.ENCODER

    left: int
    right: int

    def encode(self) -> bytes:
        try:
            return _ENCODER.pack(PacketType.ENCODER, self.left, self.right)
        except struct.error:
            raise ValueError(f"EncoderPacket: {self.left}, {self.right} do not fit in i32") from None

    @classmethod
    def decode(cls, body: bytes) -> Self:
        if len(body) < _ENCODER.size or body[0] != PacketType.ENCODER:
            raise ProtocolError(f"not an ENCODER packet (type 0x90, 9 bytes): {bytes(body[:9]).hex()}")
        _, left, right = _ENCODER.unpack_from(body)
        return cls(left, right)


_SIMSTAT = struct.Struct("<B2xIHHH4i4i3i")
_SIMSTAT_NAMES = (
    "flags", "sim_interval", "real_interval", "last_interval", "true_x", "true_y", "true_z", "true_th",
    "latitude", "longitude", "altitude", "gps_dop", "odom_err_x", "odom_err_y", "odom_err_th",
)  # fmt: skip


@dataclass(frozen=True, slots=True)
class SimStat:
    """SIMSTAT (type 0x62, simulator only; MobileSim/AMRISim layout of spec 5.6).

    flags: bit 0 map loaded, 1 georeferenced, 2 odometry-error data. Intervals in ms; true pose
    in mm / mm / mm / deg; latitude/longitude i32 degrees x `LATLON_SCALE` (1e7), altitude cm,
    gps_dop x100 (-1 = none); odometry error mm, mm, deg.
    """

    PTYPE: ClassVar[int] = PacketType.SIMSTAT

    flags: int = 0
    sim_interval: int = 0
    real_interval: int = 0
    last_interval: int = 0
    true_x: int = 0
    true_y: int = 0
    true_z: int = 0
    true_th: int = 0
    latitude: int = 0
    longitude: int = 0
    altitude: int = 0
    gps_dop: int = -1
    odom_err_x: int = 0
    odom_err_y: int = 0
    odom_err_th: int = 0

    def encode(self) -> bytes:
        try:
            return _SIMSTAT.pack(PacketType.SIMSTAT, *(getattr(self, n) for n in _SIMSTAT_NAMES))
        except struct.error:
            raise _field_error(self, _SIMSTAT_NAMES, "IHHH" + "i" * 11, "SimStat") from None

    @classmethod
    def decode(cls, body: bytes) -> Self:
        """Decode a SIMSTAT body; a short one (older simulators) reads the missing tail as 0."""
        if not body or body[0] != PacketType.SIMSTAT:
            raise ProtocolError("not a SIMSTAT packet (type 0x62)")
        padded = bytes(body[: _SIMSTAT.size]).ljust(_SIMSTAT.size, b"\x00")
        return cls(*_SIMSTAT.unpack(padded)[1:])

    @property
    def latitude_deg(self) -> float:
        return self.latitude / LATLON_SCALE

    @property
    def longitude_deg(self) -> float:
        return self.longitude / LATLON_SCALE


_LOCKSTEP = struct.Struct("<BBI")


@dataclass(frozen=True, slots=True)
class LockstepAck:
    """Answer to SIM_LOCKSTEP (type 0xF1, patrolbot extension): u8 enabled, u32 sim_time_ms."""

    PTYPE: ClassVar[int] = PacketType.LOCKSTEP_ACK

    enabled: bool
    sim_time_ms: int

    def encode(self) -> bytes:
        try:
            return _LOCKSTEP.pack(PacketType.LOCKSTEP_ACK, 1 if self.enabled else 0, self.sim_time_ms)
        except struct.error:
            raise ValueError(f"LockstepAck: sim_time_ms={self.sim_time_ms!r} does not fit in u32") from None

    @classmethod
    def decode(cls, body: bytes) -> Self:
        if len(body) < _LOCKSTEP.size or body[0] != PacketType.LOCKSTEP_ACK:
            raise ProtocolError(f"not a LockstepAck (type 0xF1, 6 bytes): {bytes(body[:6]).hex()}")
        _, enabled, t = _LOCKSTEP.unpack_from(body)
        return cls(bool(enabled), t)


_SIM_TRUTH = struct.Struct("<BI5d")
SIM_TRUTH_IN_MAP = 0x01  # SimTruth flags bit 0: the pose is in the frame of the emulator's map


@dataclass(frozen=True, slots=True)
class SimTruth:
    """Full-precision ground truth (type 0xF3, patrolbot extension; docs/architecture.md).

    ``u32 time_us`` (the emulator clock when the cycle was sampled, as the SIP's UCTIME), then
    little-endian f64 ``x`` m, ``y`` m, ``theta`` rad (in (-pi, pi]), ``v`` m/s, ``w`` rad/s: the
    true pose and speed in the emulator's world frame. When the emulator has a map, that frame is
    the map's, and a ``u8 flags`` byte follows with bit 0 (``in_map``) set; without a map the packet
    ends after ``w`` (and reads as flags 0). Sent after the SIP (and ENCODER) of every cycle, before
    SIMSTAT, only to a client that asked with SIM_TRUTH 1; a stock client never does.
    """

    PTYPE: ClassVar[int] = PacketType.SIM_TRUTH

    time_us: int
    x: float
    y: float
    theta: float
    v: float = 0.0
    w: float = 0.0
    in_map: bool = False  # x, y, theta are the pose in the emulator's map

    def encode(self) -> bytes:
        try:
            body = _SIM_TRUTH.pack(PacketType.SIM_TRUTH, self.time_us, self.x, self.y, self.theta,
                                   self.v, self.w)
        except struct.error:
            raise ValueError(f"SimTruth: time_us={self.time_us!r} does not fit in u32") from None
        return body + bytes((SIM_TRUTH_IN_MAP,)) if self.in_map else body

    @classmethod
    def decode(cls, body: bytes) -> Self:
        if len(body) < _SIM_TRUTH.size or body[0] != PacketType.SIM_TRUTH:
            raise ProtocolError(f"not a SimTruth (type 0xF3, {_SIM_TRUTH.size} bytes): "
                                f"{bytes(body[:8]).hex()}")
        _, t, x, y, th, v, w = _SIM_TRUTH.unpack_from(body)
        flags = body[_SIM_TRUTH.size] if len(body) > _SIM_TRUTH.size else 0
        return cls(t, x, y, th, v, w, bool(flags & SIM_TRUTH_IN_MAP))


_STEP_ACK = struct.Struct("<BIB")
STEP_ACK_REPEAT = 0x01  # StepAck flags bit 0: a cycle run earlier, re-sent (not run again)


@dataclass(frozen=True, slots=True)
class StepAck:
    """End of one lockstep cycle (type 0xF2, patrolbot extension): u32 cycle, u8 flags.

    Follows the cycle's SIP, ENCODER and SIMSTAT. ``repeat`` (flags bit 0) means the emulator had
    already run this cycle and is answering a re-sent SIM_STEP with the same packets again.
    """

    PTYPE: ClassVar[int] = PacketType.STEP_ACK

    cycle: int
    repeat: bool = False

    def encode(self) -> bytes:
        try:
            return _STEP_ACK.pack(PacketType.STEP_ACK, self.cycle, STEP_ACK_REPEAT if self.repeat else 0)
        except struct.error:
            raise ValueError(f"StepAck: cycle={self.cycle!r} does not fit in u32") from None

    @classmethod
    def decode(cls, body: bytes) -> Self:
        if len(body) < _STEP_ACK.size or body[0] != PacketType.STEP_ACK:
            raise ProtocolError(f"not a StepAck (type 0xF2, 6 bytes): {bytes(body[:6]).hex()}")
        _, cycle, flags = _STEP_ACK.unpack_from(body)
        return cls(cycle, bool(flags & STEP_ACK_REPEAT))


@dataclass(frozen=True, slots=True)
class IoPacket:
    """IO packet (type 0xF0): digital input bytes, digital output bytes, analog values (u16)."""

    PTYPE: ClassVar[int] = PacketType.IO

    digin: tuple[int, ...] = ()
    digout: tuple[int, ...] = ()
    analog: tuple[int, ...] = ()

    def encode(self) -> bytes:
        if max(len(self.digin), len(self.digout), len(self.analog)) > 255:
            raise ValueError("IoPacket: at most 255 entries per list")
        try:
            return b"".join(
                (
                    bytes((PacketType.IO, len(self.digin))),
                    bytes(self.digin),
                    bytes((len(self.digout),)),
                    bytes(self.digout),
                    bytes((len(self.analog),)),
                    struct.pack(f"<{len(self.analog)}H", *self.analog),
                )
            )
        except (ValueError, TypeError, struct.error):
            raise ValueError(
                "IoPacket: digin/digout must be bytes 0..255 and analog values 0..65535"
            ) from None

    @classmethod
    def decode(cls, body: bytes) -> Self:
        if not body or body[0] != PacketType.IO:
            raise ProtocolError("not an IO packet (type 0xF0)")
        try:
            off = 1
            nd = body[off]
            digin = tuple(body[off + 1 : off + 1 + nd])
            off += 1 + nd
            no = body[off]
            digout = tuple(body[off + 1 : off + 1 + no])
            off += 1 + no
            na = body[off]
            analog = struct.unpack_from(f"<{na}H", body, off + 1)
        except (IndexError, struct.error):
            raise ProtocolError(f"IO packet truncated: {bytes(body).hex()}") from None
        if len(digin) != nd or len(digout) != no:
            raise ProtocolError(f"IO packet truncated: {bytes(body).hex()}")
        return cls(digin, digout, analog)


@dataclass(frozen=True, slots=True)
class UnknownPacket:
    """Any server packet type this module does not decode."""

    ptype: int
    data: bytes = b""

    def encode(self) -> bytes:
        if not 0 <= self.ptype <= 255:
            raise ValueError(f"UnknownPacket: type {self.ptype} is out of range 0..255")
        return bytes((self.ptype,)) + bytes(self.data)

    @classmethod
    def decode(cls, body: bytes) -> Self:
        if not body:
            raise ProtocolError("empty packet (no type byte)")
        return cls(body[0], bytes(body[1:]))


ServerPacket = (
    SyncReply | StandardSip | ConfigPacket | EncoderPacket | SimStat | LockstepAck | StepAck | SimTruth
    | IoPacket | UnknownPacket
)

_DECODERS: dict[int, Callable[[bytes], ServerPacket]] = {
    PacketType.SYNC0: SyncReply.decode,
    PacketType.SYNC1: SyncReply.decode,
    PacketType.SYNC2: SyncReply.decode,
    PacketType.SIP_STOPPED: StandardSip.decode,
    PacketType.SIP_MOVING: StandardSip.decode,
    PacketType.CONFIG: ConfigPacket.decode,
    PacketType.ENCODER: EncoderPacket.decode,
    PacketType.SIMSTAT: SimStat.decode,
    PacketType.IO: IoPacket.decode,
    PacketType.LOCKSTEP_ACK: LockstepAck.decode,
    PacketType.STEP_ACK: StepAck.decode,
    PacketType.SIM_TRUTH: SimTruth.decode,
}


def decode_server_packet(body: bytes) -> ServerPacket:
    """Decode a server packet body by its type byte; unknown types give `UnknownPacket`.

    Other 0x3X types are not SIPs to ARIA's motor handler and come back as UnknownPacket too.
    Raises `ProtocolError` if a known type is malformed.
    """
    if not body:
        raise ProtocolError("empty packet (no type byte)")
    dec = _DECODERS.get(body[0])
    if dec is None:
        return UnknownPacket(body[0], bytes(body[1:]))
    return dec(body)


CONFIG_FIELDS = _CONFIG_FIELDS  # (name, struct code or "s") in wire order, for tools and tests
CONFIG_FIELD_NAMES = tuple(name for name, _ in _CONFIG_FIELDS)
assert CONFIG_FIELD_NAMES == tuple(f.name for f in fields(ConfigPacket)), "CONFIG field table out of sync"
