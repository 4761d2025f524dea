#!/usr/bin/env bash
# CI job "the installed copy is the product": build a wheel, install it (not editable, no extras)
# into a fresh venv, and from a folder outside the checkout run `patrolbot demo`, `patrolbot info
# sim://` and `patrolbot serve sim://` until it is ready on Zenoh (.ci/serve_ready.py); then follow
# docs/robot-pc.md step by step with that wheel (.ci/robot_pc_check.py: every command block of the
# page, in a sandbox root, the robot emulated on a pty, the systemd unit run as systemd runs it);
# then install it again with every extra (plots, foxglove, ros2, dask, fast) in a second venv and use each.
# Every Zenoh endpoint is an explicit free loopback port (never the default 7447), multicast off.
#
#   bash .ci/wheel_check.sh            # from anywhere; exits non-zero on the first failure
set -euo pipefail
repo="$(cd "$(dirname "$0")/.." && pwd)"
work="$(mktemp -d "${TMPDIR:-/tmp}/patrolbot-wheel.XXXXXX")"
trap 'rm -rf "$work"' EXIT
step() { printf '\n== wheel: %s\n' "$*"; }
free_port() { python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }

step "build"
python3 -m venv "$work/venv"
"$work/venv/bin/python" -m pip install -q --upgrade pip
# build from a copy of what git would commit (tracked and new, not ignored): no stale build/ folder
# or stray local file can end up in the wheel
mkdir "$work/src"
(cd "$repo" && git ls-files -z --cached --others --exclude-standard) | python3 -c '
import shutil, sys
from pathlib import Path
repo, dest = Path(sys.argv[1]), Path(sys.argv[2])
for name in sys.stdin.buffer.read().decode().split("\0"):
    if name and (repo / name).is_file():  # a tracked file deleted in the working tree is left out
        (dest / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(repo / name, dest / name)
' "$repo" "$work/src"
"$work/venv/bin/pip" wheel -q --no-deps -w "$work/dist" "$work/src" >"$work/build.log" 2>&1 \
    || { cat "$work/build.log"; exit 1; }
wheel=$(ls "$work"/dist/patrolbot-*.whl)
"$work/venv/bin/python" - "$wheel" <<'PY'
import sys, zipfile
names = zipfile.ZipFile(sys.argv[1]).namelist()
need = ["patrolbot/py.typed", "patrolbot/_configs/robots/patrolbot.yaml", "patrolbot/_configs/zenoh/default.yaml",
        "patrolbot/_configs/serve/example.yaml",
        "patrolbot/_configs/zenoh/secured.json5", "patrolbot/_configs/zenoh/users.txt",
        "patrolbot/_configs/systemd/patrolbot.service", "patrolbot/_configs/trajectories/fig5.yaml",
        "patrolbot/_configs/sim/nominal.yaml", "patrolbot/_configs/controllers/smc.yaml",
        "patrolbot/_configs/maps/room.map", "patrolbot/_configs/maps/corridor.map",
        "patrolbot/_configs/maps/office.map", "patrolbot/world/__init__.py",
        "controller/__init__.py", "sim_server/__init__.py"]
missing = [n for n in need if n not in names]
configs = [n for n in names if n.startswith("patrolbot/_configs/")]
print(f"{sys.argv[1].rsplit('/', 1)[-1]}: {len(names)} files, {len(configs)} under patrolbot/_configs/")
if missing or any(n.startswith(("tests/", "configs/")) for n in names):
    sys.exit(f"wheel content wrong: missing {missing}")
PY

step "install (not editable, core only: no matplotlib)"
"$work/venv/bin/pip" install -q "$wheel"
mkdir "$work/run" && cd "$work/run"       # outside the checkout: nothing can come from it
export PATH="$work/venv/bin:$PATH"
unset PATROLBOT_CONFIGS ZENOH_CONFIG
python -c 'import patrolbot, sys; assert "site-packages" in patrolbot.__file__, patrolbot.__file__; print(patrolbot.__file__)'
if python -c 'import matplotlib' 2>/dev/null; then echo "matplotlib should not be installed by the core wheel"; exit 1; fi
patrolbot --version

step "patrolbot info sim://"
patrolbot info sim://

step "patrolbot demo (figures skipped without the plots extra)"
patrolbot demo --zenoh-listen "tcp/127.0.0.1:$(free_port)" 2>&1 | tee demo.out
grep -q "figures skipped: matplotlib is not installed" demo.out
ls patrolbot-demo-*/case-a.mcap >/dev/null

step "patrolbot serve sim:// (ready on Zenoh, SIGTERM, exit 0)"
python "$repo/.ci/serve_ready.py"

step "docs/robot-pc.md, step by step, on this wheel"
python3 "$repo/.ci/robot_pc_check.py" --wheel "$wheel" --emulator "$work/venv/bin/patrolbot" \
    --work "$work/robot-pc" >"$work/robot-pc.log" 2>&1 || { cat "$work/robot-pc.log"; exit 1; }
tail -1 "$work/robot-pc.log"

step "the extras on this wheel: plots, foxglove, ros2, dask, fast (a second fresh venv)"
python3 -m venv "$work/venv-extras"
"$work/venv-extras/bin/python" -m pip install -q --upgrade pip >/dev/null 2>&1
"$work/venv-extras/bin/pip" install -q "$wheel[plots,foxglove,ros2,dask,fast]" >"$work/extras-install.log" 2>&1 \
    || { cat "$work/extras-install.log"; exit 1; }
mkdir "$work/extras" && (
    cd "$work/extras"
    export PATH="$work/venv-extras/bin:$PATH"
    # the fast extra: the installed copy's world casts compiled, and the same as in numpy
    python - <<'PY'
import numpy as np
from patrolbot.bench.world import scanned_building
from patrolbot.world import World
wm = scanned_building(seed=3, n_lines=100, n_points=5000)
a, b = World(wm), World(wm, compiled=False)
assert a.compiled and not b.compiled
rng = np.random.default_rng(0)
t = rng.uniform(-np.pi, np.pi, 2000)
rays = np.column_stack((rng.uniform(0, 60, 2000), rng.uniform(0, 40, 2000), np.cos(t), np.sin(t)))
assert np.array_equal(a.cast(rays, 5.0).distance, b.cast(rays, 5.0).distance)
print("fast: compiled cast equals numpy on", len(rays), "rays")
from patrolbot.params import load_robot_params
from sim_server import fast_plant
from sim_server.plant import Plant
assert fast_plant.kernel() is not None
p, q = Plant(load_robot_params("patrolbot")), Plant(load_robot_params("patrolbot"))
q.driving_compiled = False
for pl in (p, q):
    pl.motors_enabled = True
    pl.set_velocity(0.6, 0.4)
    for _ in range(30):
        pl.advance(0.1)
assert (p.x, p.y, p.th, p.v, p.w, p.os) == (q.x, q.y, q.th, q.v, q.w, q.os) and p.os > 1.0
print("fast: the compiled driving loop equals the interpreted one")
PY
    patrolbot foxglove-layout --out layout.json
    python -c 'import json; json.load(open("layout.json"))'
    mkdir logs
    # a lockstep run with the live view and the ROS 2 node on an explicit loopback Zenoh port,
    # its JSON and ROS 2 logs, then the report's figures from the JSON log
    patrolbot run sim:// --trajectory circle --foxglove 0 --ros2 --log-format both --log logs/ \
        --zenoh-listen "tcp/127.0.0.1:$(free_port)" --json > run.json
    python -c 'import json; r = json.load(open("run.json")); assert not r["aborted"], r["reason"]; print("run:", r["cycles"], "cycles, max|xe|", r["metrics"]["max_xe_m"])'
    json_log=$(ls logs/*.mcap | grep -v ros2 | head -1)
    ros_log=$(ls logs/*ros2*.mcap | head -1)
    patrolbot report "$json_log" --out figs
    ls figs/*.png >/dev/null
    python - "$ros_log" <<'PY'
import sys
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    r = make_reader(f)
    summary = r.get_summary()
    enc = {s.encoding for s in summary.schemas.values()}
    n = sum(summary.statistics.channel_message_counts.values())
assert enc == {"ros2msg"}, enc
print(f"ros2 log: {n} messages, schemas {sorted(enc)}")
PY
    patrolbot sweep --param d_alpha=-0.033,0.033 --param d_beta=-0.12,0.12 --scenario nominal --workers 2 \
        --out sweep --no-progress --json | tail -1 | python -c 'import json, sys; s = json.load(sys.stdin)["summary"]; assert s["runs"] == 4 and not s["aborted"], s; print("sweep:", s["runs"], "runs, worst", round(s["worst_fraction_of_bar"], 3), "of the bar")'
    ls sweep/heatmap_*.png  # the plots extra draws the worst figure over the swept pair
)

step "ok"
