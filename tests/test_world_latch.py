"""The map is latched on Zenoh: published once, a `get` on its key answers the latest record (Zenoh keeps
no sample for a subscriber that comes later); under a replay's prefix too. Real sessions on loopback."""

from __future__ import annotations

import zenoh
from helpers_zenoh import endpoint, free_port, loopback_conf, wait_until

from patrolbot.telemetry.mapview import map_records
from patrolbot.telemetry.records import Record
from patrolbot.telemetry.replay import retopic
from patrolbot.telemetry.zenoh_sink import ZenohSink
from patrolbot.world import load_map

T = 1_765_000_000_000_000_000


def _answers(session: zenoh.Session, key: str) -> list[zenoh.Sample]:
    return [r.ok for r in session.get(key, timeout=2.0) if r.ok is not None]


def test_a_late_joiner_gets_the_map_with_a_get():
    ep = endpoint(free_port())
    pub = zenoh.open(loopback_conf(listen=[ep]))
    late = zenoh.open(loopback_conf(connect=[ep]))
    sink = ZenohSink(None, "emu0001", "emulator", session=pub)
    try:
        assert _answers(late, "patrolbot/emu0001/viz/map") == []  # nothing published yet: no answer at all
        first = map_records("emu0001", load_map("room"), T)
        sink.write_many(first)
        assert sink.flush(5.0)
        assert wait_until(lambda: len(_answers(late, "patrolbot/emu0001/viz/map")) == 1, 5.0)
        newer = map_records("emu0001", load_map("corridor"), T + 1)
        for r in newer:
            sink.write(r)
        assert sink.flush(5.0)
        for r in newer:  # the latest record of each, byte for byte, with its schema
            (got,) = _answers(late, r.topic)
            assert got.payload.to_bytes() == r.data
            assert str(got.encoding) == f"application/json;{r.schema_name}"
        (info,) = [x for x in late.get("patrolbot/emu0001/state/info", timeout=2.0)]
        assert info.err is not None  # state/info's queryable is there from the start, as before
    finally:
        sink.close()
        late.close()
        pub.close()


def test_under_a_replay_prefix():
    ep = endpoint(free_port())
    pub = zenoh.open(loopback_conf(listen=[ep]))
    late = zenoh.open(loopback_conf(connect=[ep]))
    sink = ZenohSink(None, "emu0001", "replay", session=pub, root="replay", block=True)
    try:
        for r in map_records("emu0001", load_map("room"), T):
            sink.write(Record(retopic(r.topic, "replay"), r.schema_name, r.data, r.log_time_ns,
                              r.publish_time_ns))
        assert sink.flush(5.0)
        assert wait_until(lambda: len(_answers(late, "replay/emu0001/viz/map_points")) == 1, 5.0)
        assert _answers(late, "patrolbot/emu0001/viz/map") == []
    finally:
        sink.close()
        late.close()
        pub.close()
