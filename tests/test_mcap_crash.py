"""kill -9 of a process writing a log at ~60 msg/s, then `patrolbot log recover`."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from patrolbot.cli import main
from patrolbot.telemetry.mcap_log import is_finished, read_log

# real time, subprocesses or full runs: not in the fast subset (pytest -m "not slow")
pytestmark = pytest.mark.slow

CHILD = r"""
import sys, time
from patrolbot.telemetry import records as r
from patrolbot.telemetry.bus import TelemetryBus
from patrolbot.telemetry.mcap_log import McapLogger
lg = McapLogger(sys.argv[1], {"robot": {"id": "emu0001"}})
bus = TelemetryBus("emu0001", [lg])
n, i, start = 0, 0, time.monotonic()
next_report = start + 1.0
while True:
    t = time.time_ns()
    bus.publish("state/pose", r.pose(t, i * 0.01, 0.0, 0.0), t)
    bus.publish("state/odom", r.odometry(t, i * 0.01, 0.0, 0.0, 0.1, 0.0), t)
    bus.publish("control/error", r.tracking_error(t, 0.01, 0.0, 0.0), t)
    bus.publish("control/surfaces", r.surfaces(t, 0.0, 0.0), t)
    bus.publish("control/command", r.command(t, 0.1, 0.0, 0.1, 0.1), t)
    bus.publish("log", r.log(t, 2, str(i)), t)
    n += 6
    i += 1
    now = time.monotonic()
    if now >= next_report:
        print(n, time.time(), flush=True)
        next_report += 1.0
    time.sleep(max(0.0, start + i * 0.1 - time.monotonic()))
"""


def test_kill_9_then_recover_keeps_old_messages(tmp_path, capsys):
    target = tmp_path / "crash.mcap"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(target)], stdout=subprocess.PIPE,
                             text=True, env=env)
    lines: list[tuple[int, float]] = []
    try:
        deadline = time.monotonic() + 30
        while len(lines) < 8 and time.monotonic() < deadline:
            line = child.stdout.readline()
            if not line:
                break
            n, t = line.split()
            lines.append((int(n), float(t)))
        time.sleep(0.5)  # kill between two report lines, mid-chunk
        kill_time = time.time()
        child.send_signal(signal.SIGKILL)
    finally:
        child.kill()
        child.wait(10)
        child.stdout.close()
    assert len(lines) == 8, "child did not report"
    rate = (lines[-1][0] - lines[0][0]) / (lines[-1][1] - lines[0][1])
    assert 50 < rate < 70, rate  # ~60 msg/s
    old = [n for n, t in lines if t <= kill_time - 5.0]
    assert old, "no report older than 5 s"
    written_5s_before = old[-1]

    active = tmp_path / "crash.mcap.active"
    assert active.exists() and not target.exists()
    code = main(["log", "recover", str(active)])
    out = capsys.readouterr().out
    assert code in (0, 3), out
    kept = int(out.split()[1])
    msgs = list(read_log(target))
    assert kept == len(msgs)
    assert kept >= 0.95 * written_5s_before, (kept, written_5s_before)
    print(f"written {lines[-1][0]}+, 5 s before kill {written_5s_before}, kept {kept}")
    # what was kept is a gap-free prefix of what was written
    idx = [int(json.loads(d)["message"]) for topic, _, _, d in msgs if topic.endswith("/log")]
    assert idx == list(range(len(idx)))


SIGNALLED = r"""
import sys, time
from patrolbot.cli import main
import argparse

def run(args):
    from patrolbot.telemetry import records as r
    from patrolbot.telemetry.bus import TelemetryBus
    from patrolbot.telemetry.mcap_log import McapLogger
    bus = TelemetryBus("emu0001", [McapLogger(args.path)])
    try:
        i = 0
        while True:
            t = time.time_ns()
            bus.publish("log", r.log(t, 2, str(i)), t)
            i += 1
            if i == 20:
                print("ready", flush=True)
            time.sleep(0.002)
    finally:
        bus.close()

import patrolbot.cli as cli
orig = cli.build_parser
def build_parser():
    p = orig()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    s = sub.add_parser("writer"); s.add_argument("path"); s.set_defaults(func=run)
    return p
cli.build_parser = build_parser
sys.exit(main(["writer", sys.argv[1]]))
"""


def test_sigterm_and_sigint_finish_the_file(tmp_path):
    for sig, code in ((signal.SIGTERM, 143), (signal.SIGINT, 130)):
        target = tmp_path / f"{sig.name}.mcap"
        child = subprocess.Popen([sys.executable, "-c", SIGNALLED, str(target)], stdout=subprocess.PIPE,
                                 text=True)
        try:
            assert child.stdout.readline().strip() == "ready"
            time.sleep(0.2)
            child.send_signal(sig)
            assert child.wait(10) == code
        finally:
            child.kill()
            child.wait(10)
            child.stdout.close()
        assert target.exists() and not (tmp_path / f"{sig.name}.mcap.active").exists()
        assert is_finished(target)
        msgs = list(read_log(target))
        idx = [int(json.loads(d)["message"]) for *_, d in msgs]
        assert len(idx) >= 20 and idx == list(range(len(idx)))
