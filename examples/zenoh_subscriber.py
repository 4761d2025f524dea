"""Print a robot's pose and tracking errors as they arrive on Zenoh.

    python examples/zenoh_subscriber.py                       # the local patrolbot network
    python examples/zenoh_subscriber.py --robot emu0001 --connect tcp/192.168.1.10:7447

Start something that publishes first, e.g. `patrolbot serve sim://` (pose) and send it a
cmd/run, or `patrolbot run sim:// --trajectory fig5 --realtime` (pose and errors).
Payloads: docs/telemetry.md.
"""

import argparse
import json
import math
import threading

import zenoh

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("--robot", default="emu0001", help="robot id (default emu0001, the emulator's first)")
p.add_argument("--connect", default="tcp/127.0.0.1:7447", help="Zenoh endpoint (default: the local hub)")
p.add_argument("--count", type=int, default=0, help="stop after this many error samples (0: never)")
args = p.parse_args()

conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([args.connect]))
conf.insert_json5("scouting/multicast/enabled", "false")

base = f"patrolbot/{args.robot}"
pose = {}
done = threading.Event()
seen = 0


def on_pose(sample):
    p = json.loads(sample.payload.to_bytes())["pose"]  # state/odom: x, y (m), theta (rad)
    pose.update(p)


def on_error(sample):
    global seen
    e = json.loads(sample.payload.to_bytes())  # control/error: xe, ye (m), theta_e (rad)
    print(f"x {pose.get('x', float('nan')):+.3f} m  y {pose.get('y', float('nan')):+.3f} m  "
          f"θ {math.degrees(pose.get('theta', float('nan'))):+6.1f}°   "
          f"xe {e['xe']:+.4f} m  ye {e['ye']:+.4f} m  θe {math.degrees(e['theta_e']):+.2f}°", flush=True)
    seen += 1
    if args.count and seen >= args.count:
        done.set()


with zenoh.open(conf) as session:
    session.declare_subscriber(f"{base}/state/odom", on_pose)
    session.declare_subscriber(f"{base}/control/error", on_error)
    print(f"listening on {base}/state/odom and {base}/control/error (Ctrl-C to stop)", flush=True)
    try:
        done.wait()
    except KeyboardInterrupt:
        pass
