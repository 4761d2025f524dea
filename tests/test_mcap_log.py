"""MCAP logger, reader, info and recover on real files."""

from __future__ import annotations

import json
import shutil

import jsonschema
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader
from test_telemetry_records import sample_payloads

from patrolbot.cli import main
from patrolbot.telemetry import records as r
from patrolbot.telemetry.bus import TelemetryBus
from patrolbot.telemetry.mcap_log import CHUNK_LIMIT, McapLogger, log_info, read_log
from patrolbot.telemetry.recover import recover, scan

T0 = 1_765_000_000_000_000_000


def write_log(path, n_cycles=600, **kw):
    """A log with every stream at 10 Hz for n_cycles (plus metadata and an attachment)."""
    cfg = path.parent / "robot.yaml"
    cfg.write_text("identity:\n  name: emu0001\n")
    lg = McapLogger(path, {"robot": {"id": "emu0001", "serial": "EMU0001"}}, [cfg], **kw)
    bus = TelemetryBus("emu0001", [lg])
    payloads = sample_payloads()
    for i in range(n_cycles):
        t = T0 + i * 100_000_000
        for stream, p in payloads.items():
            bus.publish(stream, {**p, "timestamp": r.stamp(t)} if "timestamp" in p else p, t)
    lg.add_metadata("versions", {"patrolbot": "0.1.0", "nested": {"a": 1}})
    return lg, bus, len(payloads) * n_cycles


def test_logger_writes_active_then_renames(tmp_path):
    lg, bus, n = write_log(tmp_path / "run", n_cycles=50)
    assert (tmp_path / "run.mcap.active").exists() and not (tmp_path / "run.mcap").exists()
    bus.close()
    lg.close()  # idempotent
    assert (tmp_path / "run.mcap").exists() and not (tmp_path / "run.mcap.active").exists()
    lg.write(r.make_record("emu0001", "log", r.log(T0, 2, "late")))  # ignored after close
    assert sum(1 for _ in read_log(tmp_path / "run.mcap")) == n


@pytest.mark.slow
def test_every_message_validates_and_chunks_are_small(tmp_path):
    lg, bus, n = write_log(tmp_path / "run.mcap", n_cycles=600)
    bus.close()
    path = tmp_path / "run.mcap"
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == n
        validators = {}
        seen_topics = set()
        for sch, ch, msg in reader.iter_messages():
            assert sch.encoding == "jsonschema" and ch.message_encoding == "json"
            v = validators.get(sch.id)
            if v is None:
                v = validators[sch.id] = jsonschema.Draft202012Validator(json.loads(sch.data))
            v.validate(json.loads(msg.data))
            seen_topics.add(ch.topic)
        assert {f"patrolbot/emu0001/{s}" for s in sample_payloads()} == seen_topics
        assert {m.name for m in reader.iter_metadata()} == {"robot", "versions"}
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert json.loads(meta["versions"]["nested"]) == {"a": 1}
        att = list(reader.iter_attachments())
        assert [a.name for a in att] == ["robot.yaml"] and b"emu0001" in att[0].data
    with open(path, "rb") as f:
        chunks = [rec for rec in StreamReader(f, emit_chunks=True).records if isinstance(rec, Chunk)]
    assert len(chunks) > 5
    assert max(c.uncompressed_size for c in chunks) <= CHUNK_LIMIT
    assert all(c.compression == "zstd" for c in chunks)


def test_same_bytes_in_mcap_as_built(tmp_path):
    class Keep:
        def __init__(self):
            self.recs = []

        def write(self, rec):
            self.recs.append(rec)

        def close(self):
            pass

    keep = Keep()
    lg = McapLogger(tmp_path / "x.mcap")
    with TelemetryBus("pb1", [keep, lg]) as bus:
        for i in range(20):
            bus.publish("state/pose", r.pose(T0 + i, i, 0, 0), T0 + i)
    got = list(read_log(tmp_path / "x.mcap"))
    assert [(t, s, lt, d) for t, s, lt, d in got] == [
        (k.topic, k.schema_name, k.log_time_ns, k.data) for k in keep.recs]


def truncated_copy(tmp_path, frac=0.5):
    lg, bus, n = write_log(tmp_path / "full.mcap", n_cycles=400)
    bus.close()
    data = (tmp_path / "full.mcap").read_bytes()
    dst = tmp_path / "cut.mcap.active"
    dst.write_bytes(data[: int(len(data) * frac)])
    return dst, n


@pytest.mark.slow
def test_unfinished_file_reads_sequentially_and_recovers(tmp_path, caplog):
    cut, n = truncated_copy(tmp_path)
    with caplog.at_level("INFO", logger="patrolbot.telemetry.mcap_log"):
        seq = list(read_log(cut))
    assert 0.3 * n < len(seq) < 0.6 * n
    # said at INFO (issue 11: not a warning with the reader's details on every report of an .active)
    assert [r.levelname for r in caplog.records if "not finished" in r.getMessage()] == ["INFO"]
    info = log_info(cut)
    assert not info.finished and info.messages == len(seq) and info.metadata == ["robot"]
    res = recover(cut)
    assert res.output == str(tmp_path / "cut.mcap") and res.messages_kept == len(seq)
    assert res.data_lost and res.bytes_lost > 0 and res.attachment_names == ["robot.yaml"]
    with open(tmp_path / "cut.mcap", "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == len(seq)
    # the recovered prefix is exactly the original's first messages
    full = list(read_log(tmp_path / "full.mcap"))
    assert list(read_log(tmp_path / "cut.mcap")) == sorted(full[: len(seq)], key=lambda m: m[2])
    with pytest.raises(Exception, match="already exists"):
        recover(cut)


def test_recover_of_finished_file_loses_nothing(tmp_path):
    lg, bus, n = write_log(tmp_path / "ok.mcap", n_cycles=30)
    bus.close()
    res = scan(tmp_path / "ok.mcap")
    assert res.finished and not res.data_lost and res.messages_kept == n


@pytest.mark.slow
def test_cli_log_info_and_recover(tmp_path, capsys):
    cut, n = truncated_copy(tmp_path, 0.7)
    assert main(["log", "info", str(tmp_path / "full.mcap")]) == 0
    out = capsys.readouterr().out
    assert f"messages:    {n}" in out and "patrolbot/emu0001/state/pose" in out and "robot.yaml" in out
    assert "duration:    39.900 s" in out
    code = main(["log", "recover", str(cut), "-o", str(tmp_path / "out.mcap")])
    out = capsys.readouterr().out
    assert code == 3 and out.startswith("recovered ") and "lost" in out
    kept = int(out.split()[1])
    assert kept == sum(1 for _ in read_log(tmp_path / "out.mcap")) and 0.5 * n < kept < n
    # an unfinished file cut exactly at a record boundary loses no bytes: exit 0
    shutil.copy(tmp_path / "full.mcap", tmp_path / "whole.mcap")
    assert main(["log", "recover", str(tmp_path / "whole.mcap")]) == 0
    assert "already finished" in capsys.readouterr().out


def test_cli_errors_are_one_line(tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap at all")
    assert main(["log", "recover", str(junk)]) == 74
    assert main(["log", "info", str(tmp_path / "missing.mcap")]) == 74
    assert main(["log", "info", str(junk)]) == 74
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("patrolbot log: error: ") for e in err)


def test_a_signal_inside_the_writer_is_raised_after_the_record_is_written(tmp_path, monkeypatch):
    """SIGTERM arriving while the MCAP writer is half-way through a message record (here: sent
    inside the writer's add_message, before the record's bytes are appended) used to leave a
    finished file with a corrupt chunk ("corrupt MCAP data", seen once in a full run). With the
    CLI's handler the Terminated is raised right after the write, and every record, the
    interrupted one too, reads back. Another thread is alive, as in any real run: the kernel may
    deliver the signal to it, so blocking the signal in the main thread alone would not help.
    (Since issue 15 the writer is telemetry.mcap_writer, no longer the mcap package's Writer, so
    the signal is sent from its add_message instead of the package's RecordBuilder.write.)"""
    import os
    import signal
    import threading

    import patrolbot.cli as cli
    from patrolbot.telemetry.mcap_writer import McapWriter

    original = McapWriter.add_message
    fired = []

    def signal_then_write(self, channel_id, log_time, data, *args, **kw):
        # the 6th message: nothing of its record is in the chunk yet
        if b'"message":"5"' in data and not fired:
            fired.append(True)
            os.kill(os.getpid(), signal.SIGTERM)  # the handler would run at the next bytecode
        return original(self, channel_id, log_time, data, *args, **kw)

    monkeypatch.setattr(McapWriter, "add_message", signal_then_write)
    done = threading.Event()
    other = threading.Thread(target=done.wait, daemon=True)
    other.start()
    previous = signal.signal(signal.SIGTERM, cli._on_sigterm)
    path = tmp_path / "sig.mcap"
    lg = McapLogger(path)
    try:
        with pytest.raises(cli.Terminated):
            for i in range(10):
                lg.write(r.make_record("emu0001", "log", r.log(1000 + i, 2, str(i)), 1000 + i))
    finally:
        lg.close()  # as the CLI's cleanup does on the way out
        signal.signal(signal.SIGTERM, previous)
        done.set()
    assert fired
    got = [json.loads(data)["message"] for _, _, _, data in read_log(path)]  # was: corrupt MCAP data
    assert got == [str(i) for i in range(6)] and lg.messages == 6  # the interrupted write completed
