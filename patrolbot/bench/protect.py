"""`protect`: what the driver's protective layer costs, per command and per state, side by side.

Three robots on in-process emulators (sim://, lockstep, so that no I/O is timed: in caller-driven
lockstep a command waits for the next step), connected and left at rest: one in a map with a wall
0.6 m ahead (every sonar reading fresh in every SIP; the layer limits every forward command), one
with no map (no echo: the layer passes every command unchanged) and one with the layer off
(`--protect off`). Per command: `Robot.vel_rotvel(300, 10)` through the whole command path
(builder, clip, submit, guard, the session's hold). Per state: the layer's work on a new state
(readings folded in, the nearest echo in the path ahead and behind, the caps) on that robot's
latest state, the same state again and again (a robot at rest: the layer answers repeated
readings from its last answer), and a state whose readings change every time (a robot driving).
Times are this thread's CPU time per call, the median of several rounds.
"""

from __future__ import annotations

import dataclasses
import statistics
import time
from collections.abc import Callable
from typing import Any

from .common import md_table

ROUNDS = 7


def _per_call_us(fn: Callable[[], object], n: int) -> float:
    """Median over ROUNDS of the CPU time per call (microseconds)."""
    out = []
    for _ in range(ROUNDS):
        t0 = time.thread_time_ns()
        for _ in range(n):
            fn()
        out.append((time.thread_time_ns() - t0) / n / 1000.0)
    return round(statistics.median(out), 2)


def _robot(kind: str) -> Any:
    from ..app import simlink
    from ..driver.robot import Robot
    from ..world import make_map

    simlink.register()
    opts: dict[str, Any] = {"lockstep": True}
    if kind == "echo":
        wall = 0.2605 + 0.6  # the body's front is 0.2605 m ahead of the centre
        opts["transport_options"] = {"world_map": make_map(lines=[(wall, -2.0, wall, 2.0)])}
    if kind == "off":
        opts["protect"] = False
    robot = Robot("sim://", **opts)
    robot.connect()
    for _ in range(3):
        robot.next_state(timeout=2.0)
    return robot


def run(quick: bool = False, **_: Any) -> dict[str, Any]:
    n_cmd = 2000 if quick else 20000
    n_state = 200 if quick else 3000
    res: dict[str, Any] = {"commands_per_round": n_cmd, "states_per_round": n_state}
    for kind in ("none", "echo", "off"):
        robot = _robot(kind)
        try:
            def command(r: Any = robot) -> object:
                return r.vel_rotvel(300, 10)

            res[f"command_us_{kind}"] = _per_call_us(command, n_cmd)
            status = robot.protection
            res[f"limit_{kind}"] = status.limit
            res[f"cause_{kind}"] = status.cause
            st = robot.latest
            robot.stop()  # nothing held: the state's work is the sensing alone
            layer = robot._protect  # the driver's own layer, timed on the robot's latest state
            res[f"readings_{kind}"] = len(st.sonar)
            def sense(s: Any = st, p: Any = layer) -> object:
                return p.on_state(s)

            # a robot driving: every state's readings differ from the last one's (by 1 mm here)
            moved = (st, dataclasses.replace(st, sonar={i: r - 0.001 for i, r in st.sonar.items()}))
            turn = [0]

            def sense_moving(s: Any = moved, p: Any = layer, k: list[int] = turn) -> object:
                k[0] ^= 1
                return p.on_state(s[k[0]])

            with robot._lock:
                res[f"state_us_{kind}"] = _per_call_us(sense, n_state)
                res[f"state_moving_us_{kind}"] = _per_call_us(sense_moving, n_state)
        finally:
            robot.close()
    return res


def table(res: dict[str, Any]) -> str:
    rows = [
        ["per command: Robot.vel_rotvel through the command path (us)", res["command_us_none"],
         res["command_us_echo"], res["command_us_off"]],
        ["per state: the layer's sensing and caps (us)", res["state_us_none"], res["state_us_echo"],
         res["state_us_off"]],
        ["per state, the readings changing every state (us)", res["state_moving_us_none"],
         res["state_moving_us_echo"], res["state_moving_us_off"]],
        ["sonar readings in the state", res["readings_none"], res["readings_echo"], res["readings_off"]],
        ["what limited the command", res["limit_none"], res["limit_echo"], res["limit_off"]],
    ]
    return (md_table(["", "no echo (no map)", "wall 0.6 m ahead", "protection off"], rows, "{:.2f}")
            + f"\n\nwall 0.6 m ahead: {res['cause_echo']}; CPU time of this thread, median of {ROUNDS} "
              f"rounds of {res['commands_per_round']} commands / {res['states_per_round']} states")
