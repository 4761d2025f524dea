"""Pure ARCOS protocol code (bytes in, values out): framing, commands, server packets, sessions.

No sockets, threads, clocks or logging here; see docs/architecture.md for the API contract.
"""

from .commands import (
    ARG_INT,
    ARG_NINT,
    ARG_STR,
    Cmd,
    CommandPacket,
    command_body,
    decode_command,
    decode_vel2,
    encode_command,
    vel2_value,
)
from .framing import HEADER, MAX_BODY, MAX_EMIT_BODY, PacketReader, ProtocolError, checksum, encode_packet
from .packets import (
    ConfigPacket,
    EncoderPacket,
    IoPacket,
    LockstepAck,
    ServerPacket,
    SimStat,
    StandardSip,
    SyncReply,
    UnknownPacket,
    decode_server_packet,
)

__all__ = [
    "ARG_INT",
    "ARG_NINT",
    "ARG_STR",
    "HEADER",
    "MAX_BODY",
    "MAX_EMIT_BODY",
    "Cmd",
    "CommandPacket",
    "ConfigPacket",
    "EncoderPacket",
    "IoPacket",
    "LockstepAck",
    "ServerPacket",
    "SimStat",
    "StandardSip",
    "SyncReply",
    "UnknownPacket",
    "decode_server_packet",
    "PacketReader",
    "ProtocolError",
    "checksum",
    "command_body",
    "decode_command",
    "decode_vel2",
    "encode_command",
    "encode_packet",
    "vel2_value",
]
