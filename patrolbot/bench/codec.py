"""`codec`: ARCOS codec throughput (pure functions of patrolbot.protocol, one thread).

sip_decode: `StandardSip.decode` of a full emulator-style SIP body (all extension fields).
command_encode: `encode_command(VEL, n)` (framed, checksum). framing: `PacketReader.feed` of a
stream of framed SIPs in 4 KiB reads, in bytes/s and packets/s. record_encode: one telemetry
record (`make_record` of a state/odom payload: the JSON bytes that go to Zenoh and MCAP alike;
the loop encodes about 12 per cycle).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from patrolbot.protocol.commands import Cmd, encode_command
from patrolbot.protocol.framing import PacketReader, encode_packet
from patrolbot.protocol.packets import StandardSip

from ..telemetry import records
from .common import md_table

SAMPLE_SIP = StandardSip(
    x=12345, y=54321, th=-1024, left_vel=305, right_vel=295, battery=132, stall_bumpers=0,
    control=-1000, flags=1, compass=0, sonar=((0, 1500), (3, 2500)), moving=True, grip_state=0,
    anport=0, analog=0, digin=0, digout=0, battery_x10=132, charge_state=0, rot_vel=-23,
    fault_flags=0, lat_vel=0, temperature=-128, state_of_charge=90, uctime=123456789, flags3=0)


def _rate(fn: Callable[[int], object], seconds: float, batch: int) -> float:
    """Calls per second of fn (called with a counter), measured over at least `seconds`."""
    fn(0)
    n = 0
    t0 = time.perf_counter()
    while True:
        for i in range(batch):
            fn(i)
        n += batch
        el = time.perf_counter() - t0
        if el >= seconds:
            return n / el


def run(quick: bool = False, seconds: float | None = None, **_: Any) -> dict[str, Any]:
    sec = seconds or (0.2 if quick else 2.0)
    body = SAMPLE_SIP.encode()
    if StandardSip.decode(body) != SAMPLE_SIP:
        raise RuntimeError("SIP round trip failed; the codec benchmark would measure nonsense")
    decode = StandardSip.decode
    sip_rate = _rate(lambda i: decode(body), sec, 1000)
    enc_rate = _rate(lambda i: encode_command(Cmd.VEL, i % 1000), sec, 1000)
    frame = encode_packet(body)
    stream = frame * 200
    chunks = [stream[i:i + 4096] for i in range(0, len(stream), 4096)]

    def feed(_i: int) -> None:
        r = PacketReader()
        for c in chunks:
            r.feed(c)

    feeds = _rate(feed, sec, 5)
    t_ns = 1_765_000_000_123_456_789
    rec_rate = _rate(lambda i: records.make_record(
        "emu0001", "state/odom", records.odometry(t_ns, 1.0, 2.0, 0.3, 0.5, -0.1, "sip", (1.0, 2.0, 0.3)),
        t_ns), sec, 200)
    return {
        "sip_decode_per_s": round(sip_rate), "command_encode_per_s": round(enc_rate),
        "framing_bytes_per_s": round(feeds * len(stream)), "framing_packets_per_s": round(feeds * 200),
        "record_encode_per_s": round(rec_rate), "record_encode_us": round(1e6 / rec_rate, 2),
        "sip_body_bytes": len(body), "seconds_each": sec,
    }


def table(res: dict[str, Any]) -> str:
    rows = [["SIP decode (StandardSip.decode)", res["sip_decode_per_s"], "SIPs/s"],
            ["command encode (encode_command VEL)", res["command_encode_per_s"], "commands/s"],
            ["framing (PacketReader.feed)", res["framing_bytes_per_s"], "bytes/s"],
            ["framing (PacketReader.feed)", res["framing_packets_per_s"], "packets/s"],
            ["telemetry record encode (make_record state/odom)", res["record_encode_per_s"], "records/s"]]
    return (md_table(["operation", "rate", "unit"], [[a, f"{b:,}", c] for a, b, c in rows])
            + f"\n\none SIP body = {res['sip_body_bytes']} bytes; at 10 Hz the driver needs 10 SIPs/s; "
              f"one record = {res['record_encode_us']} us (the loop encodes ~12 per 100 ms cycle)")
