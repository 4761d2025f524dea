#!/usr/bin/env python3
"""CI check of an installed patrolbot: `patrolbot serve sim://` becomes ready on Zenoh, then stops
cleanly on SIGTERM (exit 0).

Run with the Python of the venv under test (it needs only the stdlib and eclipse-zenoh, which
patrolbot depends on); the `patrolbot` console script beside that Python is the one started. The
service listens on a free loopback port given explicitly (never the default 7447, so runs on a
shared machine do not meet), and both sessions have multicast and gossip scouting off.

Ready means: the service's liveliness token `patrolbot/<robot>/alive/driver` is seen and a
`state/pose` sample arrives. Exit 0 when ready and the service exits 0 after SIGTERM, 1 otherwise
(with the service's stderr).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import zenoh


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def observer(endpoint: str) -> zenoh.Session:
    conf = zenoh.Config()
    for key, value in (("mode", "peer"), ("connect/endpoints", [endpoint]), ("listen/endpoints", []),
                       ("connect/exit_on_failure", False), ("scouting/multicast/enabled", False),
                       ("scouting/gossip/enabled", False)):
        conf.insert_json5(key, json.dumps(value))
    return zenoh.open(conf)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--timeout", type=float, default=90.0, help="seconds to wait for readiness")
    ap.add_argument("robot", nargs="?", default="sim://")
    args = ap.parse_args()

    exe = Path(sys.executable).parent / "patrolbot"
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    token, pose = threading.Event(), threading.Event()
    seen: list[str] = []

    def on_token(s: zenoh.Sample) -> None:
        if s.kind == zenoh.SampleKind.PUT and str(s.key_expr).endswith("/alive/driver"):
            seen.append(str(s.key_expr))
            token.set()

    session = observer(endpoint)
    subs = [session.liveliness().declare_subscriber("patrolbot/*/alive/**", on_token, history=True),
            session.declare_subscriber("patrolbot/*/state/pose", lambda s: pose.set())]
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    env.pop("ZENOH_CONFIG", None)
    argv = [str(exe), "--log-level", "INFO", "serve", args.robot, "--zenoh-listen", endpoint]
    print(f"serve_ready: {' '.join(argv)}", flush=True)
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env, text=True)
    ok = False
    try:
        deadline = t0 + args.timeout
        while time.monotonic() < deadline and proc.poll() is None:
            if token.is_set() and pose.is_set():
                ok = True
                break
            time.sleep(0.05)
        ready_s = time.monotonic() - t0
        if ok:
            print(f"serve_ready: ready after {ready_s:.1f} s (token {seen[0]}, state/pose received)")
        else:
            print(f"serve_ready: NOT ready after {ready_s:.1f} s (token {token.is_set()}, "
                  f"pose {pose.is_set()}, exit {proc.poll()})")
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
        try:
            rc = proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            rc = proc.wait()
            print("serve_ready: serve did not exit within 20 s of SIGTERM (killed)")
        out, err = proc.communicate()
        for sub in subs:
            sub.undeclare()
        session.close()
    print(f"serve_ready: serve exited {rc} after SIGTERM")
    if not ok or rc != 0:
        sys.stdout.write(err[-4000:])
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
