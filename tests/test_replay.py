"""Replay of MCAP logs onto Zenoh, checked by an independent subscriber."""

from __future__ import annotations

import io
import re
import time

import pytest
import zenoh
from helpers_zenoh import Collector, endpoint, free_port, loopback_conf, wait_until

from patrolbot.cli import main
from patrolbot.errors import UsageError
from patrolbot.telemetry import records as r
from patrolbot.telemetry.bus import TelemetryBus
from patrolbot.telemetry.mcap_log import McapLogger, read_log
from patrolbot.telemetry.replay import replay_log, retopic
from patrolbot.telemetry.zenoh_sink import ZenohSink

T0 = 1_765_000_000_000_000_000


def make_log(path, cycles=50, dt_ns=20_000_000):
    """4 telemetry streams + a cmd/vel audit record per cycle, `dt_ns` apart."""
    with TelemetryBus("emu0001", [McapLogger(path)]) as bus:
        for i in range(cycles):
            t = T0 + i * dt_ns
            bus.publish("state/pose", r.pose(t, i * 0.1, 0, 0), t)
            bus.publish("control/error", r.tracking_error(t, 0.01 * i, 0, 0), t)
            bus.publish("cmd/vel", r.command_received(t, "vel", {"v": 0.1}, True), t)
            bus.publish("control/surfaces", r.surfaces(t, i, -i), t)
            bus.publish("log", r.log(t, 2, f"m{i}"), t)
    return list(read_log(path))


@pytest.fixture
def zenoh_pair():
    ep = endpoint(free_port())
    listener = zenoh.open(loopback_conf(listen=[ep]))  # the independent subscriber's session
    yield listener, ep
    listener.close()


@pytest.mark.slow
def test_replay_reproduces_messages_in_order_and_skips_commands(tmp_path, zenoh_pair):
    viewer, ep = zenoh_pair
    logged = make_log(tmp_path / "run.mcap")
    got = Collector(viewer, "**")
    sink = ZenohSink(loopback_conf(connect=[ep]), "emu0001", "replay", block=True)
    time.sleep(0.5)
    stats = replay_log(tmp_path / "run.mcap", sink.write, rate=0)
    expected = [(t, f"application/json;{s}", d) for t, s, _, d in logged if "/cmd/" not in t]
    assert wait_until(lambda: len(got) >= len(expected), 5.0), (len(got), len(expected))
    sink.close()
    assert got.samples == expected  # same keys, schema names, bytes, order
    assert stats.published == 200 and stats.skipped_commands == 50
    assert not any("/cmd/" in k for k in got.keys())


@pytest.mark.slow
def test_cli_replay_prefix_rate_and_timing(tmp_path, zenoh_pair, capsys):
    viewer, ep = zenoh_pair
    logged = make_log(tmp_path / "run.mcap", cycles=50, dt_ns=20_000_000)  # spans 0.98 s
    got = Collector(viewer, "replay/**")
    alive: list[str] = []
    viewer.liveliness().declare_subscriber("replay/*/alive/**", lambda s: alive.append(str(s.key_expr)))
    t0 = time.monotonic()
    assert main(["replay", str(tmp_path / "run.mcap"), "--rate", "1", "--prefix", "replay",
                 "--zenoh-connect", ep]) == 0
    wall = time.monotonic() - t0
    assert 0.9 < wall < 3.5, wall
    err = capsys.readouterr().err
    assert "replayed 200 messages" in err and "skipped 50 command" in err
    assert "\r[" not in err  # no progress bar when stderr is not a TTY
    assert wait_until(lambda: len(got) == 200, 5.0)
    assert got.keys() == [t.replace("patrolbot/", "replay/", 1) for t, *_ in logged if "/cmd/" not in t]
    assert "replay/emu0001/alive/replay" in alive
    # log-time spacing is kept: the last message arrives ~1 s after the first
    # (checked via the wall time above); at rate 0 the same log goes out at once
    # issue 11: without --prefix a replay is still apart from live robots (replay/, was patrolbot/);
    # --prefix patrolbot replays it as if live
    renamed = Collector(viewer, "replay/pb9/**")
    live = Collector(viewer, "patrolbot/**")
    t0 = time.monotonic()
    assert main(["replay", str(tmp_path / "run.mcap"), "--rate", "0", "--robot-id", "pb9",
                 "--zenoh-connect", ep]) == 0
    # the replays' own timing (from the first message out to the last; the wall time above also
    # holds the session's opening, which a loaded machine stretches): at once, not over ~1 s
    fast = float(re.search(r"replayed 200 messages in ([0-9.]+) s", capsys.readouterr().err).group(1))
    assert fast < 0.5 * float(re.search(r"replayed 200 messages in ([0-9.]+) s", err).group(1)), (fast, err)
    # two subscribers of the same samples: each gets them on its own schedule, so wait for both
    assert wait_until(lambda: len(renamed) == 200 and len(got) == 400, 5.0), (len(renamed), len(got))
    assert renamed.keys()[0] == "replay/pb9/state/pose" and len(got) == 400 and len(live) == 0
    assert main(["replay", str(tmp_path / "run.mcap"), "--rate", "0", "--prefix", "patrolbot",
                 "--zenoh-connect", ep]) == 0
    assert wait_until(lambda: len(live) == 200, 5.0), len(live)
    assert live.keys()[0] == "patrolbot/emu0001/state/pose"


def test_replay_timing_scales_with_rate(tmp_path):
    make_log(tmp_path / "run.mcap", cycles=26, dt_ns=20_000_000)  # spans 0.5 s
    stamps: list[float] = []
    stats = replay_log(tmp_path / "run.mcap", lambda rec: stamps.append(time.monotonic()), rate=2.0)
    span = stamps[-1] - stamps[0]
    assert 0.2 < span < 0.45, span
    assert stats.published == 104
    stamps.clear()
    stats = replay_log(tmp_path / "run.mcap", lambda rec: stamps.append(time.monotonic()), rate=0,
                       loop=True, max_loops=3)
    assert stats.loops == 3 and stats.published == 3 * 104 and stamps[-1] - stamps[0] < 0.2


class FakeTty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_bar_only_on_a_tty(tmp_path):
    make_log(tmp_path / "run.mcap", cycles=10)
    tty = FakeTty()
    replay_log(tmp_path / "run.mcap", lambda rec: None, rate=0, progress=tty)
    out = tty.getvalue()
    assert out.startswith("\r[") and "100.0% 50/50 msgs" in out and out.endswith("\n")
    plain = io.StringIO()
    replay_log(tmp_path / "run.mcap", lambda rec: None, rate=0, progress=plain)
    assert plain.getvalue() == ""


def test_retopic_and_bad_arguments(tmp_path, capsys):
    assert retopic("patrolbot/pb1/state/pose", "replay") == "replay/pb1/state/pose"
    assert retopic("patrolbot/pb1/state/pose", None, "pb2") == "patrolbot/pb2/state/pose"
    make_log(tmp_path / "run.mcap", cycles=2)
    with pytest.raises(UsageError):
        replay_log(tmp_path / "run.mcap", lambda rec: None, rate=-1)
    assert main(["replay", str(tmp_path / "run.mcap"), "--prefix", "a/b", "--no-zenoh"]) == 2
    assert main(["replay", str(tmp_path / "missing.mcap"), "--no-zenoh"]) == 74
    assert main(["replay", str(tmp_path / "run.mcap"), "--zenoh-connect", "bogus"]) == 78
    err = capsys.readouterr().err.splitlines()
    assert [e.split(":")[0] for e in err] == ["patrolbot replay"] * 3
