"""`python -m patrolbot.bench.hub ENDPOINT [KEY ...]`: a Zenoh peer listening on ENDPOINT, counting samples.

Line protocol on stdin: `ready` or `count` -> prints the number of samples so far on the KEYs
(default `patrolbot/**`); end of stdin -> exit. Used by the benchmarks as the other end of the
telemetry (`bench ros2` adds the ROS 2 data keys, `0/**`).
"""

from __future__ import annotations

import sys
import threading


def main(argv: list[str]) -> int:
    from patrolbot.telemetry.zenoh_config import zenoh_config
    from patrolbot.telemetry.zenoh_sink import open_session

    session = open_session(zenoh_config(listen=[argv[0]]))
    lock = threading.Lock()
    count = [0]

    def on_sample(_sample: object) -> None:
        with lock:
            count[0] += 1

    subs = [session.declare_subscriber(key, on_sample) for key in (argv[1:] or ["patrolbot/**"])]
    try:
        for line in sys.stdin:
            if line.strip() in ("ready", "count"):
                with lock:
                    n = count[0]
                print(n, flush=True)
    finally:
        for sub in subs:
            sub.undeclare()
        session.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
