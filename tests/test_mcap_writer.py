"""telemetry.mcap_writer against the `mcap` package: the same content written by both writers reads
back the same through the package's readers, every CRC and index checks out, and the bytes of
each record follow the spec's layout (https://mcap.dev/spec)."""

from __future__ import annotations

import io
import struct
import zlib

import pytest
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from patrolbot.telemetry.mcap_writer import MESSAGE_OVERHEAD, McapWriter

T0 = 1_765_000_000_000_000_000


def _content(w, n: int = 500) -> None:
    """Schemas, channels, messages out of time order, metadata and attachments between them."""
    w.start(profile="", library="test")
    s1 = w.register_schema("a.Pose", "jsonschema", b'{"type":"object"}')
    s2 = w.register_schema("b.Empty", "", b"")
    c1 = w.register_channel("patrolbot/x/state/pose", "json", s1)
    c2 = w.register_channel("patrolbot/x/log", "json", s2, {"k": "v", "\u00e9": "\u00fc"})
    w.add_metadata("identity", {"robot": "x", "nested": '{"a":1}'})
    for i in range(n):
        t = T0 + i * 1_000_000 + (5_000_000 if i % 7 == 3 else 0)  # a few late stamps
        w.add_message(c1 if i % 3 else c2, t, b'{"i":%d,"pad":"%s"}' % (i, b"x" * (i % 50)), t + 17, i)
        if i == 200:
            w.add_attachment(T0 - 5, T0 + 1, "robot.yaml", "application/yaml", b"identity:\n  name: x\n")
            c3 = w.register_channel("patrolbot/x/late", "json", s1)  # registered after a chunk closed
        if i > 200 and i % 50 == 0:
            w.add_message(c3, T0 + i, b"{}", T0 + i, 0)
        if i == 350:
            w.flush()  # a chunk closed on request (McapLogger does it every second)
    w.add_metadata("result", {"ok": "true"})
    w.finish()


def _both(tmp_path, chunk_size: int = 4096):
    ours = tmp_path / "ours.mcap"
    theirs = tmp_path / "theirs.mcap"
    with open(ours, "wb") as f:
        _content(McapWriter(f, chunk_size=chunk_size))
    with open(theirs, "wb") as f:
        _content(Writer(f, chunk_size=chunk_size, compression=CompressionType.ZSTD))
    return ours, theirs


def _read(path):
    with open(path, "rb") as f:
        r = make_reader(f, validate_crcs=True)
        summary = r.get_summary()
        msgs = [(ch.topic, sch.name if sch else "", m.log_time, m.publish_time, m.sequence, m.data)
                for sch, ch, m in r.iter_messages(log_time_order=True)]
        meta = [(m.name, m.metadata) for m in r.iter_metadata()]
        att = [(a.name, a.media_type, a.log_time, a.create_time, a.data) for a in r.iter_attachments()]
    with open(path, "rb") as f:
        seq = [(ch.topic, m.log_time, m.data) for _, ch, m in NonSeekingReader(f).iter_messages(
            log_time_order=False)]
    return summary, msgs, meta, att, seq


def test_reads_back_like_the_mcap_writers_file(tmp_path):
    ours, theirs = _both(tmp_path)
    s1, m1, meta1, att1, seq1 = _read(ours)
    s2, m2, meta2, att2, seq2 = _read(theirs)
    assert m1 == m2 and len(m1) == 500 + 5
    assert seq1 == seq2  # file order, read without the summary (what recovery relies on)
    assert meta1 == meta2 and att1 == att2
    st1, st2 = s1.statistics, s2.statistics
    # (chunk boundaries differ on purpose: ours closes a chunk before a record would pass the limit,
    # the mcap Writer after it has)
    assert st1.chunk_count == len(s1.chunk_indexes) > 3
    for key in ("message_count", "schema_count", "channel_count", "attachment_count", "metadata_count",
                "message_start_time", "message_end_time"):
        assert getattr(st1, key) == getattr(st2, key), key
    assert dict(st1.channel_message_counts) == dict(st2.channel_message_counts)
    assert {k: (v.topic, v.schema_id, v.metadata) for k, v in s1.channels.items()} == \
        {k: (v.topic, v.schema_id, v.metadata) for k, v in s2.channels.items()}
    assert {k: (v.name, v.encoding, v.data) for k, v in s1.schemas.items()} == \
        {k: (v.name, v.encoding, v.data) for k, v in s2.schemas.items()}
    assert all(c.uncompressed_size <= 4096 for c in s1.chunk_indexes)
    assert [a.name for a in s1.attachment_indexes] == ["robot.yaml"]
    assert [m.name for m in s1.metadata_indexes] == ["identity", "result"]


def test_every_index_points_at_its_record_and_every_crc_holds(tmp_path):
    ours, _ = _both(tmp_path)
    data = ours.read_bytes()
    assert data[:8] == data[-8:] == b"\x89MCAP0\r\n"
    with open(ours, "rb") as f:
        records = list(StreamReader(f, emit_chunks=True, validate_crcs=True).records)
    kinds = [type(r) for r in records]
    assert kinds[0] is Header and kinds[-1] is Footer and DataEnd in kinds
    chunks = [r for r in records if isinstance(r, Chunk)]
    assert len(chunks) > 3 and all(c.compression == "zstd" for c in chunks)
    # message indexes: each entry's offset is a Message of that channel at that log time
    pos = 8
    offsets = {}
    for r in records:
        offsets[id(r)] = pos
        pos += _record_length(data, pos)
    summary = make_reader(io.BytesIO(data)).get_summary()
    for ci in summary.chunk_indexes:
        chunk = next(c for c in chunks if offsets[id(c)] == ci.chunk_start_offset)
        inner = breakup_chunk(chunk, validate_crc=True)
        assert zlib.crc32(_decompressed(chunk)) == chunk.uncompressed_crc
        at = {}
        p = 0
        raw = _decompressed(chunk)
        for rec in inner:
            at[p] = rec
            p += _record_length(raw, p)
        for cid, off in ci.message_index_offsets.items():
            mi = next(r for r in records if isinstance(r, MessageIndex) and offsets[id(r)] == off)
            assert mi.channel_id == cid and mi.records
            for log_time, moff in mi.records:
                msg = at[moff]
                assert isinstance(msg, Message) and msg.channel_id == cid and msg.log_time == log_time
        assert ci.chunk_length == _record_length(data, ci.chunk_start_offset)
        assert ci.message_index_length == sum(_record_length(data, o)
                                              for o in ci.message_index_offsets.values())
        assert ci.compressed_size == len(chunk.data) and ci.uncompressed_size == len(raw)
    for ai in summary.attachment_indexes:
        att = next(r for r in records if isinstance(r, Attachment) and offsets[id(r)] == ai.offset)
        assert ai.length == _record_length(data, ai.offset) and ai.data_size == len(att.data)
        body = data[ai.offset + 9: ai.offset + ai.length - 4]
        assert struct.unpack_from("<I", data, ai.offset + ai.length - 4)[0] == zlib.crc32(body)
    for mi in summary.metadata_indexes:
        meta = next(r for r in records if isinstance(r, Metadata) and offsets[id(r)] == mi.offset)
        assert meta.name == mi.name and mi.length == _record_length(data, mi.offset)
    # the summary section: its offsets name each group, and the footer's CRC covers it
    footer = records[-1]
    groups = [r for r in records if isinstance(r, SummaryOffset)]
    assert [g.group_opcode for g in groups] == [0x03, 0x04, 0x0B, 0x08, 0x0A, 0x0D]
    for g in groups:
        end = g.group_start + g.group_length
        p = g.group_start
        while p < end:
            assert data[p] == g.group_opcode
            p += _record_length(data, p)
        assert p == end
    foot = len(data) - 8 - 29  # the footer record: opcode, length, two offsets, the CRC
    assert data[foot] == 0x02
    # the CRC of everything from the summary's start through the footer's summary_offset_start
    assert zlib.crc32(data[footer.summary_start: foot + 1 + 8 + 8 + 8]) == footer.summary_crc
    assert any(isinstance(r, Statistics) for r in records) and any(isinstance(r, ChunkIndex) for r in records)
    assert any(isinstance(r, AttachmentIndex) for r in records) and any(isinstance(r, MetadataIndex)
                                                                       for r in records)
    assert sum(isinstance(r, Schema) for r in records) >= 2
    assert sum(isinstance(r, Channel) for r in records) >= 3


def _record_length(buf: bytes, pos: int) -> int:
    return 9 + struct.unpack_from("<Q", buf, pos + 1)[0]


def _decompressed(chunk: Chunk) -> bytes:
    import zstandard

    return zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)


@pytest.mark.parametrize("size", [200, 4096, 65536])
def test_no_chunk_passes_the_limit(tmp_path, size):
    path = tmp_path / "x.mcap"
    with open(path, "wb") as f:
        w = McapWriter(f, chunk_size=size)
        w.start()
        cid = w.register_channel("t", "json", w.register_schema("s", "jsonschema", b"{}"))
        for i in range(2000):
            w.add_message(cid, T0 + i, b"y" * (i % 120), T0 + i)
        w.finish()
    with open(path, "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    # a chunk holds at least one message; beyond that, nothing passes the limit
    assert all(c.uncompressed_size <= max(size, MESSAGE_OVERHEAD + 119 + 200) for c in chunks)
    assert sum(1 for _ in make_reader(open(path, "rb")).iter_messages()) == 2000


def test_add_records_writes_what_add_message_writes(tmp_path):
    from patrolbot.telemetry.records import Record

    recs = [Record("t", "s", b'{"i":%d}' % i + b"z" * (i % 300), T0 + 7 * i, T0 + 7 * i + 1)
            for i in range(900)]
    out = []
    for batch in (False, True):
        path = tmp_path / f"{batch}.mcap"
        with open(path, "wb") as f:
            w = McapWriter(f, chunk_size=8192)
            w.start()
            cid = w.register_channel("t", "json", w.register_schema("s", "jsonschema", b"{}"))
            if batch:
                for k in range(0, 900, 13):
                    w.add_records(recs[k:k + 13], [cid] * len(recs[k:k + 13]), k)
            else:
                for k, r in enumerate(recs):
                    w.add_message(cid, r.log_time_ns, r.data, r.publish_time_ns, k)
            w.finish()
        out.append(path.read_bytes())
    assert out[0] == out[1]
    assert [m.sequence for _, _, m in make_reader(open(tmp_path / "True.mcap", "rb")).iter_messages()] == \
        list(range(900))
