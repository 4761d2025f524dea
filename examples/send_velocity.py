"""Drive a robot served by `patrolbot serve` with velocity commands, and read each reply.

    patrolbot serve sim://            # in another terminal
    python examples/send_velocity.py --v 0.2 --w 0.1 --seconds 2

cmd/vel takes {"v": m/s, "w": rad/s} and must keep coming (the service stops the robot 0.5 s
after the last one); sent with a get, each command is answered with {"ok": ..., "reason": ...}.
"""

import argparse
import json
import time

import zenoh

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--robot", default="emu0001")
p.add_argument("--connect", default="tcp/127.0.0.1:7447")
p.add_argument("--v", type=float, default=0.2, help="m/s")
p.add_argument("--w", type=float, default=0.0, help="rad/s, + counter-clockwise")
p.add_argument("--seconds", type=float, default=2.0)
args = p.parse_args()

conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
conf.insert_json5("scouting/multicast/enabled", "false")


def command(session, name, payload):
    """Send one command with a get; return the service's answer (a dict)."""
    for reply in session.get(f"patrolbot/{args.robot}/cmd/{name}", payload=json.dumps(payload).encode(),
                             timeout=2.0):
        answer = reply.ok if reply.ok is not None else reply.err
        return json.loads(answer.payload.to_bytes())
    return {"command": name, "ok": False, "reason": "no reply: is `patrolbot serve` running?"}


with zenoh.open(conf) as session:
    end = time.monotonic() + args.seconds
    sent = 0
    while time.monotonic() < end:
        answer = command(session, "vel", {"v": args.v, "w": args.w})
        if sent == 0 or not answer["ok"]:
            print("cmd/vel ->", json.dumps(answer), flush=True)
        if not answer["ok"]:
            break
        sent += 1
        time.sleep(0.1)  # 10 Hz
    print(f"sent {sent} cmd/vel", flush=True)
    print("cmd/stop ->", json.dumps(command(session, "stop", {})), flush=True)
