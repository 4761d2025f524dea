"""A lean MCAP writer: the records our logs need, written straight from bytes (https://mcap.dev/spec).

The `mcap` package's Writer builds a record object and writes it field by field through a
BytesIO for every message: about 10 us per message, some 15 messages per control cycle
(patrolbot bench lockstep). Here a message is one struct pack appended to the open chunk, and
the chunk's message index is a flat list packed once when the chunk closes. Reading, recovery and
the ROS 2 log keep using the `mcap` package; tests/test_mcap_writer.py checks this writer's files
against its reader record by record.

What the files hold, as the `mcap` Writer writes them with its defaults: the header; schema and
channel records inside the chunk where they are first used; zstd chunks with the CRC of their
records and a message index per channel after each chunk; metadata and attachments (with their
CRC) between chunks; then data end, the summary (schemas, channels, statistics, chunk, attachment
and metadata indexes, each group with its summary offset) and the footer with the summary CRC.
The data section CRC is 0 ("not computed"), as there.
"""

from __future__ import annotations

import struct
import zlib
from typing import IO

import zstandard

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
OP_CHUNK, OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x06, 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0B, 0x0C, 0x0D, 0x0E, 0x0F

# opcode, record length, channel id, sequence, log time, publish time: 31 bytes before the data
_MESSAGE = struct.Struct("<BQHIQQ")
MESSAGE_OVERHEAD = _MESSAGE.size
_RECORD = struct.Struct("<BQ")
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
ZSTD_LEVEL = 1  # chunks close every second for crash safety: speed over the last percent of size


def _string(s: str) -> bytes:
    b = s.encode()
    return _U32.pack(len(b)) + b


def _string_map(m: dict[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in m.items())
    return _U32.pack(len(body)) + body


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD.pack(opcode, len(body)) + body


class McapWriter:
    """Writes one MCAP file to `stream` (a binary file object; not closed here).

    Not thread-safe: the caller serialises (McapLogger holds a lock). `chunk_size` bounds the
    uncompressed bytes of a chunk: a record that would pass it closes the open chunk first.
    """

    def __init__(self, stream: IO[bytes], *, chunk_size: int = 1024 * 1024, compression: str = "zstd",
                 level: int = ZSTD_LEVEL) -> None:
        if compression not in ("zstd", ""):
            raise ValueError(f"compression {compression!r}: expected 'zstd' or ''")
        self._stream = stream
        self.chunk_size = chunk_size
        self.compression = compression
        self._zstd = zstandard.ZstdCompressor(level=level) if compression == "zstd" else None
        self._pos = 0  # bytes written to the stream so far
        self._schemas: list[bytes] = []  # schema records, for the summary
        self._channels: list[bytes] = []
        self._channel_count = 0
        self._chunk = bytearray()  # the open chunk's records
        self._chunk_messages = 0
        self._chunk_start = 0  # log time span of the open chunk
        self._chunk_end = 0
        self._index: dict[int, list[int]] = {}  # channel id -> [log time, offset, log time, ...]
        self._chunk_indexes: list[bytes] = []
        self._attachment_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self.message_count = 0
        self.chunk_count = 0
        self._start_time = 0
        self._end_time = 0
        self._channel_messages: dict[int, int] = {}
        self._finished = False

    # ---- writing -------------------------------------------------------------------------------

    def _write(self, data: bytes) -> None:
        self._stream.write(data)
        self._pos += len(data)

    def start(self, profile: str = "", library: str = "") -> None:
        self._write(MAGIC + _record(OP_HEADER, _string(profile) + _string(library)))

    def _in_chunk(self, record: bytes) -> None:
        """A schema or channel record: into the open chunk, which readers read in order."""
        if self._chunk_messages and len(self._chunk) + len(record) > self.chunk_size:
            self._finalize_chunk()
        self._chunk += record

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        """A schema record; returns its id (1, 2, ...)."""
        sid = len(self._schemas) + 1
        rec = _record(OP_SCHEMA, _U16.pack(sid) + _string(name) + _string(encoding) + _U32.pack(len(data))
                      + data)
        self._schemas.append(rec)
        self._in_chunk(rec)
        return sid

    def register_channel(self, topic: str, message_encoding: str, schema_id: int,
                         metadata: dict[str, str] | None = None) -> int:
        """A channel record; returns its id (1, 2, ...)."""
        cid = self._channel_count + 1
        self._channel_count = cid
        rec = _record(OP_CHANNEL, _U16.pack(cid) + _U16.pack(schema_id) + _string(topic)
                      + _string(message_encoding) + _string_map(metadata or {}))
        self._channels.append(rec)
        self._in_chunk(rec)
        return cid

    def add_message(self, channel_id: int, log_time: int, data: bytes, publish_time: int,
                    sequence: int = 0) -> None:
        """One message record into the open chunk (the hot path: keep it short)."""
        chunk = self._chunk
        if self._chunk_messages:
            if len(chunk) + MESSAGE_OVERHEAD + len(data) > self.chunk_size:
                self._finalize_chunk()
                chunk = self._chunk
                self._chunk_start = self._chunk_end = log_time
            elif log_time < self._chunk_start:
                self._chunk_start = log_time
            elif log_time > self._chunk_end:
                self._chunk_end = log_time
        else:
            self._chunk_start = self._chunk_end = log_time
        if self.message_count:
            if log_time < self._start_time:
                self._start_time = log_time
            elif log_time > self._end_time:
                self._end_time = log_time
        else:
            self._start_time = self._end_time = log_time
        idx = self._index.get(channel_id)
        if idx is None:
            idx = self._index[channel_id] = []
        idx.append(log_time)
        idx.append(len(chunk))
        chunk += _MESSAGE.pack(OP_MESSAGE, 22 + len(data), channel_id, sequence, log_time, publish_time)
        chunk += data
        self._chunk_messages += 1
        self.message_count += 1
        counts = self._channel_messages
        counts[channel_id] = counts.get(channel_id, 0) + 1

    def add_records(self, records: list, channel_ids: list[int], sequence: int) -> None:
        """`add_message` for each record (anything with data, log_time_ns, publish_time_ns) on its
        channel, numbered from `sequence` on: a cycle's records in one call."""
        limit = self.chunk_size
        index = self._index
        counts = self._channel_messages
        pack = _MESSAGE.pack
        for cid, rec in zip(channel_ids, records):
            data = rec.data
            t = rec.log_time_ns
            chunk = self._chunk
            if self._chunk_messages:
                if len(chunk) + MESSAGE_OVERHEAD + len(data) > limit:
                    self._finalize_chunk()
                    chunk = self._chunk
                    index = self._index  # (the closed chunk's index was written with it)
                    self._chunk_start = self._chunk_end = t
                elif t < self._chunk_start:
                    self._chunk_start = t
                elif t > self._chunk_end:
                    self._chunk_end = t
            else:
                self._chunk_start = self._chunk_end = t
            if self.message_count:
                if t < self._start_time:
                    self._start_time = t
                elif t > self._end_time:
                    self._end_time = t
            else:
                self._start_time = self._end_time = t
            idx = index.get(cid)
            if idx is None:
                idx = index[cid] = []
            idx.append(t)
            idx.append(len(chunk))
            chunk += pack(OP_MESSAGE, 22 + len(data), cid, sequence & 0xFFFFFFFF, t, rec.publish_time_ns)
            chunk += data
            sequence += 1
            self._chunk_messages += 1
            self.message_count += 1
            counts[cid] = counts.get(cid, 0) + 1

    @property
    def open_chunk_bytes(self) -> int:
        """Uncompressed bytes in the open chunk."""
        return len(self._chunk)

    def _finalize_chunk(self) -> None:
        if not self._chunk_messages:
            return  # (schema/channel records stay for the next chunk, as the mcap Writer does)
        records = bytes(self._chunk)
        data = self._zstd.compress(records) if self._zstd is not None else records
        start, end = self._chunk_start, self._chunk_end
        chunk = _record(OP_CHUNK, struct.pack("<QQQI", start, end, len(records), zlib.crc32(records))
                        + _string(self.compression) + _U64.pack(len(data)) + data)
        chunk_offset = self._pos
        index_offset = chunk_offset + len(chunk)
        offsets = []
        parts = [chunk]
        at = index_offset
        for cid, flat in self._index.items():
            rec = _record(OP_MESSAGE_INDEX, _U16.pack(cid) + _U32.pack(8 * len(flat))
                          + struct.pack(f"<{len(flat)}Q", *flat))
            offsets.append(_U16.pack(cid) + _U64.pack(at))
            at += len(rec)
            parts.append(rec)
        self._write(b"".join(parts))
        offsets_map = b"".join(offsets)
        self._chunk_indexes.append(_record(OP_CHUNK_INDEX, struct.pack("<QQQQ", start, end, chunk_offset,
                                                                        len(chunk))
                                           + _U32.pack(len(offsets_map)) + offsets_map
                                           + _U64.pack(at - index_offset) + _string(self.compression)
                                           + _U64.pack(len(data)) + _U64.pack(len(records))))
        self.chunk_count += 1
        self._chunk = bytearray()
        self._chunk_messages = 0
        self._index = {}

    def flush(self) -> None:
        """Close the open chunk (if it has messages) and flush the stream (no fsync)."""
        self._finalize_chunk()
        self._stream.flush()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (between chunks: the open chunk is closed first)."""
        self._finalize_chunk()
        rec = _record(OP_METADATA, _string(name) + _string_map(data))
        self._metadata_indexes.append(_record(OP_METADATA_INDEX, _U64.pack(self._pos) + _U64.pack(len(rec))
                                              + _string(name)))
        self._write(rec)

    def add_attachment(self, create_time: int, log_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        """An attachment record with its CRC (between chunks)."""
        self._finalize_chunk()
        body = (_U64.pack(log_time) + _U64.pack(create_time) + _string(name) + _string(media_type)
                + _U64.pack(len(data)) + data)
        rec = _record(OP_ATTACHMENT, body + _U32.pack(zlib.crc32(body)))
        self._attachment_indexes.append(_record(
            OP_ATTACHMENT_INDEX, struct.pack("<QQQQQ", self._pos, len(rec), log_time, create_time, len(data))
            + _string(name) + _string(media_type)))
        self._write(rec)

    def finish(self) -> None:
        """Close the open chunk and write the summary and the footer (the stream stays open)."""
        if self._finished:
            return
        self._finished = True
        self._finalize_chunk()
        self._write(_record(OP_DATA_END, _U32.pack(0)))
        summary_start = self._pos
        groups: list[tuple[int, bytes]] = [
            (OP_SCHEMA, b"".join(self._schemas)),
            (OP_CHANNEL, b"".join(self._channels)),
            (OP_STATISTICS, _record(OP_STATISTICS, self._statistics())),
            (OP_CHUNK_INDEX, b"".join(self._chunk_indexes)),
            (OP_ATTACHMENT_INDEX, b"".join(self._attachment_indexes)),
            (OP_METADATA_INDEX, b"".join(self._metadata_indexes)),
        ]
        summary = bytearray()
        offsets = bytearray()
        for opcode, group in groups:
            offsets += _record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", opcode, summary_start + len(summary),
                                                              len(group)))
            summary += group
        offset_start = summary_start + len(summary)
        summary += offsets
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, offset_start), crc)
        self._write(bytes(summary) + _record(OP_FOOTER, struct.pack("<QQI", summary_start, offset_start, crc))
                    + MAGIC)
        self._stream.flush()

    def _statistics(self) -> bytes:
        counts = b"".join(_U16.pack(c) + _U64.pack(n) for c, n in self._channel_messages.items())
        return (struct.pack("<QHIIIIQQ", self.message_count, len(self._schemas), self._channel_count,
                            len(self._attachment_indexes), len(self._metadata_indexes), self.chunk_count,
                            self._start_time, self._end_time)
                + _U32.pack(len(counts)) + counts)
