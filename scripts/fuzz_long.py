#!/usr/bin/env python3
"""Long random fuzz of both ARCOS sides, bounded by time; prints counts, exits 1 on any failure.

    python scripts/fuzz_long.py --seconds 60 [--seed 1]

Three rounds, repeated until the time is up: (1) a ClientSession against the emulator over a link
that inserts junk, flips bytes and cuts chunks in both directions; (2) a ServerSession fed random
commands and garbage with inter-byte timeouts; (3) a PacketReader on pure noise. After each
case the byte accounting must hold exactly: bytes_in == packet bytes + dropped + pending.
"""

from __future__ import annotations

import argparse
import random
import sys
import time
import traceback

from patrolbot.params import load_robot_params
from patrolbot.protocol import client as cs
from patrolbot.protocol import server as ps
from patrolbot.protocol.commands import encode_command
from patrolbot.protocol.framing import PacketReader, encode_packet
from sim_server.emulator import RobotEmulator

PARAMS = load_robot_params("patrolbot")
OPEN_PREFIX = b"".join(encode_command(n) for n in (0, 1, 2)) + encode_command(1)


def junk(rng: random.Random) -> bytes:
    k = rng.randrange(6)
    if k == 0:
        return bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60)))
    if k == 1:
        return b"\xfa\xfb" + bytes([rng.randrange(256)])
    if k == 2:
        return encode_packet(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60))))
    if k == 3:
        return encode_command(rng.randrange(256), rng.choice([None, rng.randrange(-32768, 32768)]))
    return b"\xfa"


def damage(rng: random.Random, raw: bytes, counts: dict) -> list[bytes]:
    if rng.random() < 0.1:
        at = rng.randrange(len(raw) + 1)
        raw = raw[:at] + junk(rng) + raw[at:]
        counts["junk_inserted"] += 1
    if raw and rng.random() < 0.05:
        k = rng.randrange(len(raw))
        raw = raw[:k] + bytes([raw[k] ^ rng.randrange(1, 256)]) + raw[k + 1:]
        counts["bytes_flipped"] += 1
    out, i = [], 0
    while i < len(raw):
        n = rng.randrange(1, 50)
        out.append(raw[i:i + n])
        i += n
    return out


def client_case(rng: random.Random, counts: dict) -> None:
    lockstep, serial = rng.random() < 0.5, rng.random() < 0.3
    sess = cs.ClientSession(cs.SessionOptions(lockstep=lockstep, serial=serial, sim_stat=True))
    delivered = [0]
    orig = sess._on_packet

    def on_packet(body: bytes, now: float) -> None:
        delivered[0] += len(body) + 5
        orig(body, now)

    sess._on_packet = on_packet  # type: ignore[method-assign]
    emu = RobotEmulator(PARAMS, allow_lockstep=True, serial_line=serial)
    emu.begin_session(0.0)
    now, fed_c, fed_s = 0.0, 0, 0
    sess.start(now)
    for i in range(rng.randrange(20, 200)):
        now += rng.choice([0.0, 0.02, 0.05, 0.1, 0.1, 0.1, 0.3, 0.7])
        sess.poll(now)
        if sess.connected:
            counts["connected_steps"] += 1
            if sess.lockstep and sess.steps_outstanding <= 0:  # granted (else step() is refused)
                sess.step(now, 1)
            if i % 5 == 0:
                sess.hold(11, rng.randrange(-1500, 1500), now)
        for chunk in damage(rng, sess.data_to_send(), counts):
            emu.feed(chunk, now)
            fed_s += len(chunk)
        for chunk in damage(rng, emu.poll(now), counts):
            sess.receive_data(chunk, now)
            fed_c += len(chunk)
        while (ev := sess.next_event()) is not None:
            counts["client_events"] += 1
            if isinstance(ev, cs.LinkLost):
                counts["link_lost"] += 1
    r = sess.reader
    assert r.bytes_in == fed_c == delivered[0] + r.dropped_bytes + r.pending, "client accounting"
    assert emu.session.bytes_in + emu.stats.bytes_in == fed_s, "server accounting"
    counts["client_bytes"] += fed_c
    counts["client_dropped"] += r.dropped_bytes
    counts["server_bytes"] += fed_s
    counts["sips_sent"] += emu.stats.sips_sent


def server_case(rng: random.Random, counts: dict) -> None:
    sess = ps.ServerSession("PatrolBot", "Pioneer", "patrolbot-sh", watchdog_s=2.0)
    delivered = [0]
    orig = sess._dispatch

    def dispatch(bodies: list[bytes], now: float) -> None:
        delivered[0] += sum(len(b) + 5 for b in bodies)
        orig(bodies, now)

    sess._dispatch = dispatch  # type: ignore[method-assign]
    data = OPEN_PREFIX + b"".join(junk(rng) for _ in range(rng.randrange(1, 80)))
    now, i = 0.0, 0
    while i < len(data):
        n = rng.randrange(1, 70)
        now += rng.choice([0.0, 0.05, 0.5, 2.1])
        sess.receive_data(data[i:i + n], now)
        i += n
        if rng.random() < 0.2:
            sess.discard_partial(now)
        sess.check_watchdog(now)
        while sess.next_event() is not None:
            counts["server_events"] += 1
        out = PacketReader()
        out.feed(sess.data_to_send())
        assert out.dropped_bytes == 0 and out.pending == 0, "server reply not whole packets"
    sess.discard_partial(now + 1)
    assert sess.bytes_in == len(data) == delivered[0] + sess.dropped_bytes, "server session accounting"
    counts["server_session_bytes"] += len(data)
    counts["server_session_dropped"] += sess.dropped_bytes


def reader_case(rng: random.Random, counts: dict) -> None:
    r = PacketReader()
    got = 0
    for _ in range(50):
        for body in r.feed(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400)))):
            got += len(body) + 5
    assert r.bytes_in == got + r.dropped_bytes + r.pending, "reader accounting"
    counts["noise_bytes"] += r.bytes_in
    counts["noise_packets"] += r.packets


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="how long to run (default 60)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    rng = random.Random(args.seed)
    counts: dict[str, int] = {k: 0 for k in (
        "client_cases", "server_cases", "reader_cases", "failures", "connected_steps", "client_events",
        "link_lost", "junk_inserted", "bytes_flipped", "client_bytes", "client_dropped", "server_bytes",
        "sips_sent", "server_events", "server_session_bytes", "server_session_dropped", "noise_bytes",
        "noise_packets")}
    end = time.monotonic() + args.seconds
    t0 = time.monotonic()
    while time.monotonic() < end:
        for name, case in (("client_cases", client_case), ("server_cases", server_case),
                           ("reader_cases", reader_case)):
            seed = rng.randrange(2**32)
            try:
                case(random.Random(seed), counts)
            except Exception:  # noqa: BLE001 - report every failure with its seed, keep going
                counts["failures"] += 1
                print(f"FAIL {name} seed={seed}", file=sys.stderr)
                traceback.print_exc()
            counts[name] += 1
    counts_line = " ".join(f"{k}={v}" for k, v in counts.items())
    print(f"fuzz_long: {time.monotonic() - t0:.1f} s seed={args.seed} {counts_line}")
    return 1 if counts["failures"] else 0


if __name__ == "__main__":
    sys.exit(main())
