"""Read a patrolbot MCAP log into numpy arrays with the `mcap` library, and print a summary.

    patrolbot run sim:// --trajectory fig5 --log run.mcap --no-zenoh
    python examples/read_mcap_numpy.py run.mcap
"""

import json
import sys

import numpy as np
from mcap.reader import make_reader

path = sys.argv[1] if len(sys.argv) > 1 else "run.mcap"
columns = {"t": [], "xe": [], "ye": [], "theta_e": []}
poses = []
with open(path, "rb") as f:
    for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
        if channel.topic.endswith("/control/error"):
            e = json.loads(message.data)
            columns["t"].append(message.log_time / 1e9)
            for k in ("xe", "ye", "theta_e"):
                columns[k].append(e[k])
        elif channel.topic.endswith("/state/odom"):
            p = json.loads(message.data)["pose"]
            poses.append((p["x"], p["y"], p["theta"]))

t, xe, ye, theta_e = (np.array(columns[k]) for k in ("t", "xe", "ye", "theta_e"))
xy = np.array(poses)
print(f"{len(t)} control cycles over {t[-1] - t[0]:.1f} s; {len(xy)} poses")
print(f"max |xe| {np.abs(xe).max():.4f} m   RMS xe {np.sqrt(np.mean(xe ** 2)):.4f} m")
print(f"max |ye| {np.abs(ye).max():.4f} m   RMS ye {np.sqrt(np.mean(ye ** 2)):.4f} m")
print(f"max |θe| {np.degrees(np.abs(theta_e)).max():.2f} deg")
print(f"path driven {np.sum(np.hypot(*np.diff(xy[:, :2], axis=0).T)):.2f} m")
