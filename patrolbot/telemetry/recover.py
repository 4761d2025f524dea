"""Salvage an unfinished (crashed) MCAP log into a valid, finished, indexed file."""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path

from mcap.records import Attachment, Channel, Chunk, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from ..errors import IOFailure
from .mcap_format import ACTIVE_SUFFIX, CHUNK_LIMIT, LIBRARY

log = logging.getLogger(__name__)
MAGIC = b"\x89MCAP0\r\n"


@dataclass
class RecoverResult:
    """What a salvage kept and whether it knows something was lost."""

    source: str
    output: str | None
    messages_kept: int = 0
    chunks: int = 0  # complete chunks read
    schemas: int = 0
    channels: int = 0
    metadata_names: list[str] = field(default_factory=list)
    attachment_names: list[str] = field(default_factory=list)
    finished: bool = False  # the source had its footer: nothing to recover
    bytes_total: int = 0
    bytes_lost: int = 0  # bytes after the last record that could be read
    corrupt_chunks: int = 0
    orphan_messages: int = 0  # messages whose channel record was lost

    @property
    def data_lost(self) -> bool:
        """True if bytes in the file could not be salvaged (exit code 3)."""
        return self.bytes_lost > 0 or self.corrupt_chunks > 0 or self.orphan_messages > 0


def default_output(src: str | os.PathLike[str]) -> Path:
    """`x.mcap.active` -> `x.mcap`; anything else -> `x.recovered.mcap`."""
    p = Path(src)
    if p.name.endswith(".mcap" + ACTIVE_SUFFIX):
        return p.with_name(p.name[: -len(ACTIVE_SUFFIX)])
    stem = p.name[:-5] if p.name.endswith(".mcap") else p.name
    return p.with_name(stem + ".recovered.mcap")


def _salvage(src: Path, writer: Writer | None, result: RecoverResult) -> None:
    smap: dict[int, int] = {}
    cmap: dict[int, int] = {}
    seen_schema: set[int] = set()

    def handle(rec: object) -> None:
        if isinstance(rec, Schema) and rec.id not in seen_schema:
            seen_schema.add(rec.id)
            result.schemas += 1
            if writer is not None:
                smap[rec.id] = writer.register_schema(rec.name, rec.encoding, rec.data)
        elif isinstance(rec, Channel) and rec.id not in cmap:
            result.channels += 1
            cmap[rec.id] = (writer.register_channel(rec.topic, rec.message_encoding,
                                                    smap.get(rec.schema_id, 0), rec.metadata)
                            if writer is not None else rec.id)
        elif isinstance(rec, Message):
            if rec.channel_id not in cmap:
                result.orphan_messages += 1
                return
            if writer is not None:
                writer.add_message(cmap[rec.channel_id], rec.log_time, rec.data, rec.publish_time,
                                   rec.sequence)
            result.messages_kept += 1
        elif isinstance(rec, Metadata):
            result.metadata_names.append(rec.name)
            if writer is not None:
                writer.add_metadata(rec.name, dict(rec.metadata))
        elif isinstance(rec, Attachment):
            result.attachment_names.append(rec.name)
            if writer is not None:
                writer.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)

    try:
        f = open(src, "rb")  # noqa: SIM115
    except OSError as exc:
        raise IOFailure(f"{src}: cannot read ({exc.strerror})") from None
    with f:
        result.bytes_total = os.fstat(f.fileno()).st_size
        if f.read(8) != MAGIC:
            raise IOFailure(f"{src}: not an MCAP file")
        f.seek(0)
        good_end = 8
        try:
            for rec in StreamReader(f, emit_chunks=True, record_size_limit=256 * 2**20).records:
                if isinstance(rec, Chunk):
                    try:
                        inner = breakup_chunk(rec, validate_crc=True)
                    except Exception as exc:  # a corrupt chunk: skip it, keep going
                        result.corrupt_chunks += 1
                        log.warning("%s: skipping a corrupt chunk (%s)", src, exc)
                        inner = []
                    else:
                        result.chunks += 1
                    for r in inner:
                        handle(r)
                else:
                    handle(rec)
                good_end = f.tell()
                if isinstance(rec, Footer):
                    result.finished = True
                    good_end = result.bytes_total
                    break
        except Exception as exc:  # EndOfFile or garbage where the writer was cut off
            log.debug("%s: stopped at byte %d: %r", src, good_end, exc)
        result.bytes_lost = max(0, result.bytes_total - good_end)


def _profile(src: Path) -> str:
    """The source's header profile ("" for patrolbot JSON logs, "ros2" for ROS 2 logs), kept as is."""
    try:
        with open(src, "rb") as f:
            for rec in StreamReader(f, record_size_limit=2**20).records:
                return rec.profile if isinstance(rec, Header) else ""
    except Exception:
        pass
    return ""


def scan(src: str | os.PathLike[str]) -> RecoverResult:
    """Read what `recover` would keep without writing anything."""
    result = RecoverResult(str(src), None)
    _salvage(Path(src), None, result)
    return result


def recover(src: str | os.PathLike[str], dst: str | os.PathLike[str] | None = None, *,
            overwrite: bool = False) -> RecoverResult:
    """Copy everything readable from `src` into a finished MCAP at `dst` (default: see default_output)."""
    src = Path(src)
    out = Path(dst) if dst is not None else default_output(src)
    if out.resolve() == src.resolve():
        raise IOFailure(f"{out}: output would overwrite the input; give another -o")
    if out.exists() and not overwrite:
        raise IOFailure(f"{out}: already exists; give another -o")
    tmp = out.with_name(out.name + ".partial")
    result = RecoverResult(str(src), str(out))
    try:
        fout = open(tmp, "wb")  # noqa: SIM115
    except OSError as exc:
        raise IOFailure(f"{tmp}: cannot write ({exc.strerror})") from None
    try:
        with fout:
            w = Writer(fout, chunk_size=CHUNK_LIMIT - 4096, compression=CompressionType.ZSTD)
            w.start(profile=_profile(src), library=f"{LIBRARY} (recovered)")
            _salvage(src, w, result)
            # says what this file is: `patrolbot report` reports a run that did not finish
            w.add_metadata("recovered", {
                "source": src.name, "messages_kept": str(result.messages_kept),
                "bytes_lost": str(result.bytes_lost), "data_lost": json.dumps(result.data_lost),
                "source_finished": json.dumps(result.finished)})
            w.finish()
        os.replace(tmp, out)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return result
