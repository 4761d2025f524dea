"""Shared by the codec tests: hex literals and un-framing one packet."""

from __future__ import annotations

from patrolbot.protocol.framing import PacketReader


def h(s: str) -> bytes:
    return bytes.fromhex(s)


def unframe(pkt: bytes) -> bytes:
    """The body of exactly one framed packet (the reader must consume every byte)."""
    r = PacketReader()
    (body,) = r.feed(pkt)
    assert r.pending == 0 and r.dropped_bytes == 0
    return body
