#!/usr/bin/env python3
"""CI: follow docs/robot-pc.md step by step on a wheel install -- every ```sh block, in order.

    python3 .ci/robot_pc_check.py --wheel dist/patrolbot-X-py3-none-any.whl --emulator PATROLBOT_EXE

The page is written for a real robot PC; this runs it in a sandbox folder standing in for `/`:

* paths: /opt/patrolbot, /etc/patrolbot, /etc/systemd/system, /etc/default, /etc/udev,
  /var/lib/patrolbot, /usr/local/bin, /dev/patrolbot and /dev/serial become folders under the
  sandbox (in the commands, and in the configuration files the commands write); a block that
  still names a system path after that is refused, so nothing outside the sandbox is touched.
  `$PATROLBOT_CONFIGS` points at the sandbox's etc/patrolbot (what /etc/patrolbot is on a robot PC).
* the robot: `patrolbot sim --pty` (from --emulator, the robot's side of the cable), its
  pseudo-terminal linked as /dev/serial/by-id/usb-FTDI_..._A10K5XYZ-if00-port0 as the kernel would.
* shims, first on PATH: `sudo` (drops -u USER, runs the rest), `useradd`, `usermod`, `chgrp`
  (recorded), `udevadm` (`trigger` makes the rule's SYMLINK), `install` (drops -g/-o), `editor`
  (a no-op), `systemctl` and `journalctl` (below).
* systemd: `systemctl start|enable --now|restart|stop|status|is-active|daemon-reload` run the
  unit the way systemd runs a Type=notify service: ExecStart with the unit's Environment and
  EnvironmentFile, StateDirectory made, a real NOTIFY_SOCKET (READY=1 ends `start`, STATUS= is
  shown by `status`, WATCHDOG=1 is checked against WatchdogSec), KillSignal on stop, Restart=
  on-failure except RestartPreventExitStatus; the journal is the service's stdout and stderr.
* placeholders: <robot> emu0001, <robot-ip> 127.0.0.1, <robot-hostname> localhost, <operator
  password>/<viewer password> from the users file; the Zenoh port 7447 is a free loopback port
  (0.0.0.0:7447 becomes 127.0.0.1:PORT, or localhost:PORT for the TLS endpoint).
* `# shows: TEXT` comments: TEXT (with the same substitutions) must be in the block's output.

Exit 0 when every block ran without error and showed what it says; 1 otherwise, with the block,
its output and the journal.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SYSTEM_PATHS = ("/opt/patrolbot", "/etc/patrolbot", "/etc/systemd/system", "/etc/default", "/etc/udev",
                "/var/lib/patrolbot", "/usr/local/bin", "/dev/patrolbot", "/dev/serial")
FORBIDDEN = re.compile(r"(?<![\w.~])/(etc|opt|var|usr/local|srv|home|root|boot)(/|\b)")
BY_ID = "usb-FTDI_FT232R_USB_UART_A10K5XYZ-if00-port0"
ROBOT_ID = "emu0001"
BLOCK = re.compile(r"^```sh\n(.*?)^```", re.S | re.M)
SHOWS = re.compile(r"#\s*shows:\s*(.+?)\s*$", re.M)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Sandbox:
    def __init__(self, work: Path, port: int = 0) -> None:
        self.work = work
        self.root = work / "root"
        if port:
            (work / "zenoh-port").write_text(str(port))
        elif (work / "zenoh-port").is_file():
            port = int((work / "zenoh-port").read_text())
        self.port = port
        self.run = self.root / "run"
        self.shims = work / "shims"

    def path(self, p: str) -> str:
        return str(self.root) + p

    def rewrite(self, text: str) -> str:
        """System paths to the sandbox (idempotent: a path already inside it is left alone),
        placeholders to values, the Zenoh port to a free one."""
        for p in SYSTEM_PATHS:
            text = re.sub(r"(?<![\w.~])" + re.escape(p) + r"(?=[/\s'\"|)>;:,]|$)", self.path(p), text)
        text = text.replace("tls/0.0.0.0:7447", f"tls/localhost:{self.port}")
        text = text.replace("0.0.0.0:7447", f"127.0.0.1:{self.port}").replace(":7447", f":{self.port}")
        subs = {"<robot>": ROBOT_ID, "<robot-ip>": "127.0.0.1", "<robot-hostname>": "localhost"}
        users = Path(self.path("/etc/patrolbot/zenoh-users.txt"))
        if users.is_file():
            for line in users.read_text().split():
                name, _, password = line.partition(":")
                subs[f"<{name} password>"] = password
        for k, v in subs.items():
            text = text.replace(k, v)
        return text

    def fix_files(self) -> None:
        """What the commands wrote under etc/ names system paths and port 7447: into the sandbox."""
        for f in (self.root / "etc").rglob("*"):
            if (f.is_file() and f.suffix in (".yaml", ".json5", ".service", ".rules", "")
                    and f.stat().st_size < 1e6):
                try:
                    text = f.read_text()
                except UnicodeDecodeError:
                    continue
                new = self.rewrite(text)
                if new != text:
                    f.write_text(new)


# ---- shims -----------------------------------------------------------------------------------

SUDO = """#!/bin/bash
while [ $# -gt 0 ]; do
  case "$1" in
    -u|-g) shift 2 ;;
    -E|-H|-n) shift ;;
    *) break ;;
  esac
done
exec "$@"
"""
RECORD = """#!/bin/bash
echo "$(basename "$0") $*" >> "{run}/shims.log"
"""
INSTALL = """#!/bin/bash
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    -g|-o) shift 2 ;;
    *) args+=("$1"); shift ;;
  esac
done
exec /usr/bin/install "${args[@]}"
"""
UDEVADM = """#!/bin/bash
echo "udevadm $*" >> "{run}/shims.log"
if [ "$1" = trigger ]; then
  for rule in "{root}"/etc/udev/rules.d/*.rules; do
    [ -f "$rule" ] || continue
    name=$(sed -n 's/.*SYMLINK+="\\([^"]*\\)".*/\\1/p' "$rule")
    [ -n "$name" ] && ln -sfn "$(readlink "{root}/dev/serial/by-id/{by_id}")" "{root}/dev/$name"
  done
fi
exit 0
"""


def write_shims(sb: Sandbox, python: str) -> None:
    sb.shims.mkdir(parents=True)
    me = Path(__file__).resolve()
    files = {
        "sudo": SUDO,
        "useradd": RECORD.format(run=sb.run), "usermod": RECORD.format(run=sb.run),
        "chgrp": RECORD.format(run=sb.run), "editor": RECORD.format(run=sb.run),
        "install": INSTALL, "udevadm": UDEVADM.format(run=sb.run, root=sb.root, by_id=BY_ID),
        "systemctl": f"#!/bin/bash\nexec {shlex.quote(python)} {shlex.quote(str(me))} --systemctl "
                     f"{shlex.quote(str(sb.work))} \"$@\"\n",
        "journalctl": f"#!/bin/bash\nexec {shlex.quote(python)} {shlex.quote(str(me))} --journalctl "
                      f"{shlex.quote(str(sb.work))} \"$@\"\n",
    }
    for name, text in files.items():
        f = sb.shims / name
        f.write_text(text)
        f.chmod(0o755)


# ---- a small systemd for one Type=notify unit --------------------------------------------------

def unit_settings(path: Path) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for line in path.read_text().replace("\\\n", " ").splitlines():
        line = line.strip()
        if "=" in line and not line.startswith(("#", ";", "[")):
            k, _, v = line.partition("=")
            out.setdefault(k.strip(), []).append(v.strip())
    return out


def _state_file(work: Path) -> Path:
    return work / "root" / "run" / "systemd" / "patrolbot.state.json"


def _read_state(work: Path) -> dict:
    try:
        return json.loads(_state_file(work).read_text())
    except (OSError, ValueError):
        return {"active": "inactive", "sub": "dead"}


def _write_state(work: Path, **kw) -> None:
    st = _read_state(work)
    st.update(kw)
    f = _state_file(work)
    f.parent.mkdir(parents=True, exist_ok=True)
    tmp = f.with_suffix(".tmp")
    tmp.write_text(json.dumps(st))
    tmp.replace(f)


EXIT_NAMES = {1: "FAILURE", 2: "INVALIDARGUMENT", 3: "NOTIMPLEMENTED", 69: "UNAVAILABLE", 74: "IOERR",
              78: "CONFIG"}


def supervise(work: Path) -> int:
    """The service's parent, as systemd: start ExecStart, read sd_notify, restart on failure."""
    sb = Sandbox(work)
    unit_path = Path(sb.path("/etc/systemd/system")) / "patrolbot.service"
    unit = unit_settings(unit_path)
    # systemd's environment, not the shell's: a plain PATH, and the sandbox's stand-in for /etc/patrolbot
    env = {"PATH": "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin",
           "HOME": sb.path("/var/lib/patrolbot"), "LANG": os.environ.get("LANG", "C.UTF-8"),
           "PATROLBOT_CONFIGS": os.environ["PATROLBOT_CONFIGS"]}
    for item in unit.get("Environment", []):
        for kv in shlex.split(item):
            k, _, v = kv.partition("=")
            env[k] = v
    for ef in unit.get("EnvironmentFile", []):
        optional = ef.startswith("-")
        p = Path(ef.lstrip("-"))
        if p.is_file():
            for line in p.read_text().splitlines():
                if "=" in line and not line.lstrip().startswith("#"):
                    k, _, v = line.strip().partition("=")
                    env[k] = v.strip('"')
        elif not optional:
            _write_state(work, active="failed", sub="failed", result=f"EnvironmentFile {p} missing")
            return 1
    for d in unit.get("StateDirectory", []):
        Path(sb.path("/var/lib/" + d)).mkdir(parents=True, exist_ok=True)
    argv = shlex.split(re.sub(r"\$\{(\w+)\}", lambda m: env.get(m.group(1), ""), unit["ExecStart"][0]))
    watchdog_s = float(unit.get("WatchdogSec", ["0"])[0] or 0)
    stop_timeout = float(unit.get("TimeoutStopSec", ["90"])[0])
    restart = unit.get("Restart", ["no"])[0]
    restart_sec = float(unit.get("RestartSec", ["0.1"])[0])
    prevent = {int(c) for c in " ".join(unit.get("RestartPreventExitStatus", [])).split() if c.isdigit()}
    kill = getattr(signal, unit.get("KillSignal", ["SIGTERM"])[0])
    sock_path = sb.run / "systemd" / "notify"
    sock_path.parent.mkdir(parents=True, exist_ok=True)
    if sock_path.exists():
        sock_path.unlink()
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(sock_path))
    sock.settimeout(0.1)
    env["NOTIFY_SOCKET"] = str(sock_path)
    if watchdog_s > 0:
        env["WATCHDOG_USEC"] = str(int(watchdog_s * 1e6))
    stopping = [False]
    signal.signal(signal.SIGTERM, lambda *a: stopping.__setitem__(0, True))
    journal = open(sb.run / "patrolbot.journal", "ab", buffering=0)  # noqa: SIM115
    starts = 0
    while True:
        starts += 1
        proc = subprocess.Popen(argv, env=env, stdout=journal, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
        _write_state(work, active="activating", sub="start", pid=proc.pid, status="", ready=False,
                     starts=starts, code=None)
        last_wd = None
        kill_sent = None
        while proc.poll() is None:
            if stopping[0] and kill_sent is None:
                _write_state(work, active="deactivating", sub="stop-sigterm")
                proc.send_signal(kill)
                kill_sent = time.monotonic()
            if kill_sent is not None and time.monotonic() - kill_sent > stop_timeout:
                proc.kill()
            try:
                msg = sock.recv(4096).decode()
            except TimeoutError:
                msg = ""
            for line in msg.splitlines():
                k, _, v = line.partition("=")
                if k == "READY" and v == "1":
                    _write_state(work, active="active", sub="running", ready=True)
                    last_wd = time.monotonic()
                elif k == "STATUS":
                    _write_state(work, status=v)
                elif k == "WATCHDOG" and v == "1":
                    last_wd = time.monotonic()
            if (watchdog_s > 0 and last_wd is not None and not stopping[0]
                    and time.monotonic() - last_wd > watchdog_s):
                st = _read_state(work)
                _write_state(work, watchdog_misses=st.get("watchdog_misses", 0) + 1)
                last_wd = time.monotonic()
        code = proc.returncode
        if stopping[0] and code in (0, -kill, 128 + kill):
            _write_state(work, active="inactive", sub="dead", code=code, pid=None, result="success")
            return 0
        name = EXIT_NAMES.get(code, str(code))
        _write_state(work, active="failed", sub="failed", code=code, pid=None, ready=False,
                     result=f"exit-code (code=exited, status={code}/{name})")
        if stopping[0] or restart != "on-failure" or code in prevent or code == 0 or starts >= 5:
            return 0
        time.sleep(restart_sec)


def systemctl(work: Path, args: list[str]) -> int:
    sb = Sandbox(work)
    args = [a for a in args if a not in ("--no-pager", "-q", "--quiet")]
    if not args:
        return 1
    verb, *rest = args
    now = "--now" in rest
    names = [r.removesuffix(".service") for r in rest if not r.startswith("-")]
    unit_path = Path(sb.path("/etc/systemd/system")) / "patrolbot.service"
    if verb == "daemon-reload":
        return 0
    if names and names != ["patrolbot"]:
        print(f"Unit {names[0]}.service not found.", file=sys.stderr)
        return 5
    if not unit_path.is_file():
        print("Unit patrolbot.service not found.", file=sys.stderr)
        return 5
    if verb == "enable":
        _write_state(work, enabled=True)
        print("Created symlink /etc/systemd/system/multi-user.target.wants/patrolbot.service -> "
              f"{unit_path}.")
        return _start(work) if now else 0
    if verb == "start":
        return _start(work)
    if verb == "stop":
        return _stop(work)
    if verb == "restart":
        _stop(work)
        return _start(work)
    if verb == "is-active":
        st = _read_state(work)
        print(st.get("active"))
        return 0 if st.get("active") == "active" else 3
    if verb == "status":
        st = _read_state(work)
        active = st.get("active", "inactive")
        line = {"active": "active (running)", "activating": "activating (start)",
                "deactivating": "deactivating (stop-sigterm)", "inactive": "inactive (dead)",
                "failed": f"failed (Result: {st.get('result')})"}.get(active, active)
        print("● patrolbot.service - PatrolBot driver service (patrolbot serve)")
        print(f"     Loaded: loaded ({unit_path}; {'enabled' if st.get('enabled') else 'disabled'})")
        print(f"     Active: {line}")
        if st.get("status") and active in ("active", "activating", "deactivating"):
            print(f'     Status: "{st["status"]}"')
        if st.get("pid"):
            print(f"   Main PID: {st['pid']} (patrolbot)")
        return 0 if active == "active" else 3
    print(f"systemctl (sandbox): {verb} is not emulated", file=sys.stderr)
    return 1


def _start(work: Path) -> int:
    st = _read_state(work)
    if st.get("active") in ("active", "activating"):
        return 0
    unit = unit_settings(Path(Sandbox(work).path("/etc/systemd/system")) / "patrolbot.service")
    timeout = float(unit.get("TimeoutStartSec", ["90"])[0])
    Sandbox(work).fix_files()  # what the last commands wrote, into the sandbox before the service reads it
    _write_state(work, active="activating", sub="start", ready=False, result=None)
    subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--supervise", str(work)],
                     start_new_session=True, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                     stderr=subprocess.DEVNULL)
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        st = _read_state(work)
        if st.get("active") == "active" and st.get("ready"):
            return 0
        if st.get("active") == "failed":
            print("Job for patrolbot.service failed because the control process exited with error code.\n"
                  'See "systemctl status patrolbot.service" and "journalctl -xeu patrolbot.service" for '
                  "details.", file=sys.stderr)
            return 1
        time.sleep(0.1)
    print("Job for patrolbot.service failed because a timeout was exceeded.", file=sys.stderr)
    return 1


def _supervisor_pids(work: Path) -> list[int]:
    me = str(Path(__file__).resolve())
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if me.encode() in cmd and b"--supervise" in cmd and str(work).encode() in cmd:
                pids.append(int(d.name))
    return pids


def _stop(work: Path) -> int:
    for pid in _supervisor_pids(work):
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    end = time.monotonic() + 30
    while _supervisor_pids(work) and time.monotonic() < end:
        time.sleep(0.1)
    if _read_state(work).get("active") not in ("failed",):
        _write_state(work, active="inactive", sub="dead", pid=None)
    return 0


def journalctl(work: Path, args: list[str]) -> int:
    text = (Sandbox(work).run / "patrolbot.journal").read_text(errors="replace") \
        if (Sandbox(work).run / "patrolbot.journal").exists() else ""
    lines = text.splitlines()
    if "-n" in args:
        lines = lines[-int(args[args.index("-n") + 1]):]
    print("\n".join(lines))
    return 0


# ---- the check -------------------------------------------------------------------------------

def blocks(doc: Path) -> list[tuple[int, str]]:
    text = doc.read_text()
    return [(text[:m.start()].count("\n") + 1, m.group(1)) for m in BLOCK.finditer(text)]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wheel", required=True, type=Path)
    ap.add_argument("--emulator", required=True, help="a patrolbot console script to run the emulated robot")
    ap.add_argument("--doc", type=Path,
                    default=Path(__file__).resolve().parent.parent / "docs" / "robot-pc.md")
    ap.add_argument("--work", type=Path, default=None, help="sandbox folder (default: a fresh temporary one)")
    ap.add_argument("--keep", action="store_true", help="keep the sandbox folder")
    args = ap.parse_args()
    work = args.work or Path(tempfile.mkdtemp(prefix="patrolbot-robot-pc."))
    work.mkdir(parents=True, exist_ok=True)
    if any(work.iterdir()):
        sys.exit(f"{work}: the sandbox folder must be new or empty")
    sb = Sandbox(work.resolve(), free_port())
    for d in ("etc/systemd/system", "etc/default", "etc/udev/rules.d", "usr/local/bin", "var/lib",
              "dev/serial/by-id", "run"):
        (sb.root / d).mkdir(parents=True, exist_ok=True)
    write_shims(sb, sys.executable)
    shutil.copy(args.wheel, sb.work / args.wheel.name)
    robot = subprocess.Popen([args.emulator, "sim", "--pty", "--json"], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
    failed = None
    try:
        pty = json.loads(robot.stdout.readline())["pty"]
        os.symlink(pty, sb.root / "dev" / "serial" / "by-id" / BY_ID)
        env = {**os.environ, "PATH": f"{sb.shims}:{sb.root}/usr/local/bin:{os.environ.get('PATH', '')}",
               "PATROLBOT_CONFIGS": sb.path("/etc/patrolbot"), "PYTHONUNBUFFERED": "1"}
        for k in ("ZENOH_CONFIG", "PIP_REQUIRE_VIRTUALENV", "VIRTUAL_ENV"):
            env.pop(k, None)
        for n, (line, text) in enumerate(blocks(args.doc), 1):
            script = sb.rewrite(text)
            bad = FORBIDDEN.search(script.replace(str(sb.root), "SANDBOX"))
            if bad:
                failed = f"block {n} (line {line}) names a system path outside the sandbox: {bad.group(0)!r}"
                break
            Path(sb.path("/etc/patrolbot")).mkdir(parents=True, exist_ok=True) if n > 1 else None
            print(f"\n== robot-pc.md block {n} (line {line})", flush=True)
            print(script.rstrip(), flush=True)
            p = subprocess.run(["bash", "-e", "-o", "pipefail", "-c", script], cwd=sb.work, env=env,
                               capture_output=True, text=True, timeout=600)
            out = p.stdout + p.stderr
            print("-- output:\n" + out.rstrip(), flush=True)
            if p.returncode != 0:
                failed = f"block {n} (line {line}) exited {p.returncode}"
                break
            missing = [s for s in (sb.rewrite(t) for t in SHOWS.findall(text)) if s not in out]
            if missing:
                failed = f"block {n} (line {line}) did not show {missing}"
                break
            sb.fix_files()
        st = _read_state(sb.work)
        if failed is None and st.get("watchdog_misses"):
            failed = f"the service missed its systemd watchdog {st['watchdog_misses']} times"
    finally:
        systemctl(sb.work, ["stop", "patrolbot"]) if _supervisor_pids(sb.work) else None
        os.killpg(robot.pid, signal.SIGTERM)
        robot.communicate(timeout=15)
    if failed is not None:
        journal = sb.run / "patrolbot.journal"
        print(f"\nrobot-pc.md check FAILED: {failed}")
        if journal.exists():
            print("-- journal (last 40 lines):\n" + "\n".join(journal.read_text().splitlines()[-40:]))
        return 1
    shims = (sb.run / "shims.log").read_text() if (sb.run / "shims.log").exists() else ""
    print(f"\nrobot-pc.md: {len(blocks(args.doc))} command blocks ran as written (sandbox {sb.root}); "
          f"recorded instead of run: {', '.join(sorted({ln.split()[0] for ln in shims.splitlines()}))}")
    if not args.keep and args.work is None:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    if len(sys.argv) > 2 and sys.argv[1] == "--systemctl":
        sys.exit(systemctl(Path(sys.argv[2]), sys.argv[3:]))
    if len(sys.argv) > 2 and sys.argv[1] == "--journalctl":
        sys.exit(journalctl(Path(sys.argv[2]), sys.argv[3:]))
    if len(sys.argv) > 2 and sys.argv[1] == "--supervise":
        sys.exit(supervise(Path(sys.argv[2])))
    sys.exit(main())
