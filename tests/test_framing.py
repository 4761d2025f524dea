"""ARCOS framing: checksum, encode_packet and the resynchronising PacketReader."""

from __future__ import annotations

import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from patrolbot.protocol.framing import (
    HEADER,
    MAX_BODY,
    MAX_EMIT_BODY,
    PacketReader,
    checksum,
    encode_packet,
)


def naive_checksum(body: bytes) -> int:
    """The spec 1.2 algorithm, step by step, as an independent reference."""
    c = 0
    i = 0
    while i + 1 < len(body):
        c = (c + ((body[i] << 8) | body[i + 1])) & 0xFFFF
        i += 2
    if len(body) % 2:
        c ^= body[-1]
    return c


def reference_scan(stream: bytes) -> list[tuple[int, bytes]]:
    """Byte-by-byte sliding-window scan of a whole stream: (offset, body) of every accepted packet."""
    out = []
    i = 0
    while i + 2 < len(stream):
        if stream[i] == 0xFA and stream[i + 1] == 0xFB:
            n = stream[i + 2]
            stop = i + 3 + n
            if n >= 3 and stop <= len(stream):
                body = stream[i + 3 : stop - 2]
                if naive_checksum(body) == (stream[stop - 2] << 8) | stream[stop - 1]:
                    out.append((i, body))
                    i = stop
                    continue
        i += 1
    return out


def assert_accounted(r: PacketReader, bodies: list[bytes]) -> None:
    assert r.bytes_in == sum(len(b) + 5 for b in bodies) + r.dropped_bytes + r.pending
    assert r.packets == len(bodies)


# -- checksum ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "hexbody, expected",
    [
        ("", 0x0000),
        ("00", 0x0000),  # vector 1: one byte, XORed
        ("0B3B2C01", 0x373C),  # vector 8 worked example
        ("201BFB04", 0x1B1F),  # vector 14: 0x11B1F wraps to 16 bits
        ("EE2B02686900", 0x5993),  # vector 22
        ("AB", 0x00AB),  # odd byte only touches the low 8 bits
        ("FFFF0001", 0x0000),  # 0xFFFF + 1 wraps to 0 (no end-around carry)
        ("FFFFFFFF", 0xFFFE),
        ("1234FF", 0x12CB),  # 0x1234 ^ 0xFF: XOR, not add
    ],
)
def test_checksum_known_values(hexbody: str, expected: int) -> None:
    assert checksum(bytes.fromhex(hexbody)) == expected


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=300))
def test_checksum_matches_step_by_step_algorithm(body: bytes) -> None:
    assert checksum(body) == naive_checksum(body)
    assert checksum(bytearray(body)) == naive_checksum(body)


# -- encode_packet ----------------------------------------------------------------------------


def test_encode_packet_layout() -> None:
    assert encode_packet(b"\x0b\x3b\x2c\x01") == bytes.fromhex("FAFB060B3B2C01373C")
    assert encode_packet(b"\x00") == bytes.fromhex("FAFB03000000")
    assert HEADER == b"\xfa\xfb"


def test_encode_packet_limits() -> None:
    assert MAX_EMIT_BODY == 200
    pkt = encode_packet(bytes(MAX_BODY))
    assert len(pkt) == 258 and pkt[2] == 255
    with pytest.raises(ValueError, match="too long"):
        encode_packet(bytes(MAX_BODY + 1))
    with pytest.raises(ValueError, match="empty"):
        encode_packet(b"")


# -- PacketReader: deterministic cases --------------------------------------------------------


def test_reader_byte_by_byte() -> None:
    stream = encode_packet(b"\x0b\x3b\x2c\x01") + encode_packet(b"\x00") + encode_packet(b"\x02abc\x00")
    r = PacketReader()
    got = []
    for b in stream:
        got += r.feed(bytes([b]))
        assert_accounted(r, got)
    assert got == [b"\x0b\x3b\x2c\x01", b"\x00", b"\x02abc\x00"]
    assert r.pending == 0 and r.dropped_bytes == 0 and r.checksum_errors == 0


def test_reader_skips_leading_garbage_like_wms2() -> None:
    r = PacketReader()
    got = r.feed(b"WMS2\r" + encode_packet(b"\x00"))
    assert got == [b"\x00"]
    assert r.dropped_bytes == 5
    assert_accounted(r, got)


def test_reader_fa_fa_fb_does_not_lose_the_packet() -> None:
    # ARIA's state machine loses this packet (spec 1.5); a sliding window must not.
    r = PacketReader()
    got = r.feed(b"\xfa" + encode_packet(b"\x01"))
    assert got == [b"\x01"]
    assert r.dropped_bytes == 1


def test_reader_keeps_a_split_header() -> None:
    r = PacketReader()
    pkt = encode_packet(b"\x04\x3b\x01\x00")
    assert r.feed(b"xx" + pkt[:1]) == []
    assert r.pending == 1 and r.dropped_bytes == 2
    assert r.feed(pkt[1:]) == [b"\x04\x3b\x01\x00"]
    assert r.pending == 0


def test_reader_short_count_drops_only_the_header() -> None:
    good = encode_packet(b"\x00")
    r = PacketReader()
    got = r.feed(b"\xfa\xfb\x02" + good)
    assert got == [b"\x00"]
    # FA FB dropped, then the count byte 02 is garbage too.
    assert r.dropped_bytes == 3 and r.checksum_errors == 0
    assert_accounted(r, got)


def test_reader_bad_checksum_resyncs_inside_the_bad_packet() -> None:
    good = encode_packet(b"\x0b\x3b\x2c\x01")
    # A corrupted packet whose count swallows the start of the next good one.
    bad = b"\xfa\xfb\x10" + b"\x01\x02"
    r = PacketReader()
    got = r.feed(bad + good + bytes(16))
    assert got == [b"\x0b\x3b\x2c\x01"]
    assert r.checksum_errors == 1
    assert r.pending == 0
    assert_accounted(r, got)


def test_reader_accepts_count_255() -> None:
    body = bytes(range(253))
    r = PacketReader()
    assert r.feed(encode_packet(body)) == [body]


def test_reader_waits_for_incomplete_packet_and_reset_counts_it() -> None:
    r = PacketReader()
    assert r.feed(encode_packet(b"\x00" * 30)[:20]) == []
    assert r.pending == 20 and r.dropped_bytes == 0
    r.reset()
    assert r.pending == 0 and r.dropped_bytes == 20
    assert_accounted(r, [])


def test_reader_flush_stalled_delivers_packets_inside_a_false_header() -> None:
    r = PacketReader()
    good = encode_packet(b"\x0b\x3b\x2c\x01")
    assert r.feed(b"\xfa\xfb\xff" + good + b"\xfa\xfb\x40\x01") == []  # held back by FA FB FF
    assert r.pending == 3 + len(good) + 4
    assert r.flush_stalled() == [b"\x0b\x3b\x2c\x01"]
    assert r.pending == 0 and r.dropped_bytes == 3 + 4
    assert_accounted(r, [b"\x0b\x3b\x2c\x01"])
    assert r.flush_stalled() == []
    assert r.feed(good) == [b"\x0b\x3b\x2c\x01"]  # the reader carries on normally


def test_reader_decode_rate() -> None:
    """Hot-path smoke check: 100k SIP-sized packets in 4 KiB chunks, well above 20k packets/s."""
    body = bytes.fromhex("33E803F4010004C800FA007D000000041F00000103DC05000000FF00FA0000B300000000008057")
    stream = encode_packet(body) * 100_000
    r = PacketReader()
    t0 = time.perf_counter()
    n = 0
    for i in range(0, len(stream), 4096):
        n += len(r.feed(stream[i : i + 4096]))
    elapsed = time.perf_counter() - t0
    assert n == 100_000 and r.pending == 0
    assert elapsed < 5.0, f"{n / elapsed:.0f} packets/s"


# -- PacketReader: properties -----------------------------------------------------------------

bodies = st.binary(min_size=1, max_size=MAX_BODY)
garbage = st.one_of(
    st.binary(max_size=40),
    st.binary(max_size=10).map(lambda b: HEADER + b),  # false headers
    bodies.map(lambda b: encode_packet(b)[: max(1, len(b) // 2)]),  # truncated packets
    bodies.map(lambda b: (lambda p: p[:-1] + bytes([p[-1] ^ 0x01]))(encode_packet(b))),  # bad checksum
)
items = st.lists(st.one_of(bodies.map(lambda b: ("pkt", b)), garbage.map(lambda g: ("junk", g))), max_size=12)


@settings(max_examples=200, deadline=None)
@given(items, st.lists(st.integers(min_value=1, max_value=300), min_size=1, max_size=20))
def test_reader_recovers_undamaged_packets_from_garbage(
    parts: list[tuple[str, bytes]], cuts: list[int]
) -> None:
    stream = b""
    real: list[tuple[int, bytes]] = []
    for kind, data in parts:
        if kind == "pkt":
            real.append((len(stream), data))
            stream += encode_packet(data)
        else:
            stream += data
    # Zeros at the end let every pending header be decided (no FA in them).
    stream += bytes(MAX_BODY + 5)

    r = PacketReader()
    got: list[bytes] = []
    pos = 0
    k = 0
    while pos < len(stream):
        step = cuts[k % len(cuts)]
        got += r.feed(stream[pos : pos + step])
        assert_accounted(r, got)
        pos += step
        k += 1

    ref = reference_scan(stream)
    assert got == [b for _, b in ref]  # independent of how the stream was chunked
    assert r.pending == 0
    # Every real packet comes out unless a packet accepted earlier overlaps its first byte.
    spans = [(o, o + len(b) + 5) for o, b in ref]
    for off, body in real:
        if not any(a < off < z for a, z in spans):
            assert (off, body) in ref
