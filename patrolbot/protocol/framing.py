"""ARCOS packet framing: checksum, encoding and a streaming, resynchronising reader.

Wire format (spec section 1): ``FA FB N body chk_hi chk_lo`` with ``N = len(body) + 2``;
``body`` is the command/type byte plus data. Pure code: no I/O, clocks or logging.
"""

from __future__ import annotations

from .errors import ProtocolError

__all__ = ["HEADER", "MAX_BODY", "MAX_EMIT_BODY", "MIN_COUNT", "PacketReader", "ProtocolError", "checksum",
           "encode_packet"]

HEADER = b"\xfa\xfb"
# N is one byte, so a body can be at most 255 - 2 = 253 bytes (258 bytes on the wire).
MAX_BODY = 253
# ARIA, p2os and AMRISim never send more than 200 bytes; we keep to that when we emit.
MAX_EMIT_BODY = 200
MIN_COUNT = 3  # a command byte and the two checksum bytes


def checksum(body: bytes) -> int:
    """ARCOS checksum of ``body``: big-endian 16-bit word sum, wrapping; an odd last byte is XORed."""
    n = len(body)
    even = n & ~1
    # The word sum mod 2**16 equals 256 * sum(high bytes) + sum(low bytes) mod 2**16, and
    # sum() over a bytes slice runs in C, which keeps this out of a per-byte Python loop.
    c = ((sum(body[0:even:2]) << 8) + sum(body[1:even:2])) & 0xFFFF
    if n & 1:
        c ^= body[-1]
    return c


def encode_packet(body: bytes) -> bytes:
    """Frame ``body`` (type/command byte + data) as ``FA FB N body chk_hi chk_lo``."""
    n = len(body)
    if n == 0:
        raise ValueError("ARCOS packet body is empty (it needs at least the type/command byte)")
    if n > MAX_BODY:
        raise ValueError(f"ARCOS packet body of {n} bytes is too long (at most {MAX_BODY})")
    c = checksum(body)
    return b"".join((HEADER, bytes((n + 2,)), body, bytes((c >> 8, c & 0xFF))))


class PacketReader:
    """Streaming packet reader: feed arbitrary chunks, get complete checksum-valid bodies.

    Resynchronises with a sliding-window search for ``FA FB``; a count below 3 or a bad
    checksum discards only the two header bytes (spec 1.5). Every byte fed ends up in
    exactly one of: a returned packet (``len(body) + 5``), ``dropped_bytes`` or ``pending``.
    """

    __slots__ = ("_buf", "packets", "dropped_bytes", "checksum_errors", "bytes_in")

    def __init__(self) -> None:
        self._buf = bytearray()
        self.packets = 0
        self.dropped_bytes = 0
        self.checksum_errors = 0
        self.bytes_in = 0

    @property
    def pending(self) -> int:
        """Bytes buffered that are not yet part of a packet nor dropped."""
        return len(self._buf)

    def reset(self) -> None:
        """Discard the buffered bytes (counted as dropped), e.g. after a reconnect."""
        self.dropped_bytes += len(self._buf)
        self._buf.clear()

    def flush_stalled(self) -> list[bytes]:
        """Give up on the partial packet(s) buffered, e.g. after an inter-byte timeout.

        A false ``FA FB FF`` would otherwise hold back later packets until 255 more bytes come.
        Drops header bytes one header at a time and rescans, so complete packets inside the
        stalled bytes are still returned; afterwards nothing is pending.
        """
        out: list[bytes] = []
        buf = self._buf
        while buf:
            k = min(2, len(buf))
            self.dropped_bytes += k
            del buf[:k]
            out += self.feed(b"")
        return out

    def feed(self, data: bytes) -> list[bytes]:
        """Add received bytes; return the bodies of every packet completed by them, in order."""
        self.bytes_in += len(data)
        buf = self._buf
        buf += data
        out: list[bytes] = []
        end = len(buf)
        pos = 0
        while True:
            i = buf.find(HEADER, pos)
            if i < 0:
                # Keep a trailing FA: it may be the first half of a header split across chunks.
                keep = end - 1 if end > pos and buf[end - 1] == 0xFA else end
                self.dropped_bytes += keep - pos
                pos = keep
                break
            self.dropped_bytes += i - pos
            pos = i
            if i + 2 >= end:
                break  # the count byte has not arrived yet
            n = buf[i + 2]
            if n < MIN_COUNT:
                self.dropped_bytes += 2
                pos = i + 2
                continue
            stop = i + 3 + n
            if stop > end:
                break  # wait for the rest of this packet
            body = bytes(buf[i + 3 : stop - 2])
            if checksum(body) == (buf[stop - 2] << 8) | buf[stop - 1]:
                out.append(body)
                pos = stop
            else:
                self.checksum_errors += 1
                self.dropped_bytes += 2
                pos = i + 2
        if pos:
            del buf[:pos]
        self.packets += len(out)
        return out
