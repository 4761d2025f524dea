"""Smoke test: every `patrolbot bench NAME --quick --json` runs and reports its keys with sane values."""

from __future__ import annotations

import json

import pytest
from helpers_extras import missing, reason, require

from patrolbot.cli import main
from patrolbot.params import known_models, load_robot_params

MACHINE_KEYS = {"cpu", "cores", "python", "os", "packages", "load_average"}


def _bench(capsys, *argv: str) -> dict:
    capsys.readouterr()
    assert main(["bench", *argv]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    res = json.loads(out[-1])
    assert MACHINE_KEYS <= set(res["machine"]), res["machine"]
    assert res["machine"]["cores"] >= 1 and "eclipse-zenoh" in res["machine"]["packages"]
    return res


@pytest.mark.slow
def test_codec(capsys):
    r = _bench(capsys, "codec", "--quick", "--json")
    assert r["sip_decode_per_s"] > 1000 and r["command_encode_per_s"] > 1000
    assert r["framing_bytes_per_s"] > r["framing_packets_per_s"] * 50
    assert r["record_encode_per_s"] > 100 and r["record_encode_us"] == pytest.approx(
        1e6 / r["record_encode_per_s"], rel=0.01)


@pytest.mark.slow
def test_world(capsys):
    r = _bench(capsys, "world", "--quick", "--json")
    assert r["map"]["lines"] == 500 and r["map"]["points"] == 60_000 and r["map"]["parse_ms"] > 0
    assert r["index"]["cells"] > 1000 and r["index"]["build_ms"] > 0
    for key in ("indexed", "near_walls", "brute_force"):
        t = r[key]
        assert t["cycles"] > 0 and 0 < t["total"]["p50_ms"] <= t["total"]["p99_ms"]
        parts = t["sonar"]["mean_ms"] + t["collision"]["mean_ms"]
        assert t["total"]["mean_ms"] == pytest.approx(parts, abs=2e-4)
    # the brute-force world looks at 60,500 items per ray: two orders of magnitude is no close call
    assert r["brute_force"]["sonar"]["mean_ms"] > 10 * r["indexed"]["sonar"]["mean_ms"]
    assert r["speedup_brute_over_indexed"] == pytest.approx(
        r["brute_force"]["total"]["mean_ms"] / r["indexed"]["total"]["mean_ms"], rel=0.01)
    assert set(r["cell_sizes"]) == {"0.25", "0.4", "0.5", "1"} and r["target_met"] in (True, False)
    assert r["beam_sonar_ms"]["mean_ms"] > 0 and r["touching_ms"]["mean_ms"] > 0
    # the emulator's own cycle, in the building and without a map, side by side
    for case in ("rooms", "walls"):
        e = r["emulator"][case]
        assert e["cycles"] > 0 and e["with_map"]["mean_ms"] > e["no_map"]["mean_ms"] > 0
        assert e["world"]["mean_ms"] == pytest.approx(e["with_map"]["mean_ms"] - e["no_map"]["mean_ms"],
                                                      abs=2e-4)
    assert r["emulator"]["rooms"]["contacts"] == 0  # the circles clear the rooms' desks
    assert r["emulator_target_met"] in (True, False)


@pytest.mark.slow
def test_lockstep(capsys):
    r = _bench(capsys, "lockstep", "--quick", "--json")
    assert 30.0 <= r["robot_s"] <= 40.0  # fig5 (~30.5 s) + 5 s of settling, in robot time
    assert r["wall_s"] > 0 and r["speedup"] == pytest.approx(r["robot_s"] / r["wall_s"], rel=0.02)
    conds = r["conditions"]
    assert set(conds) == {"bare", "mcap", "zenoh", "zenoh+mcap"}
    assert not any(c["aborted"] for c in conds.values())
    assert conds["zenoh+mcap"]["hub_received_per_run"] > 10 * conds["zenoh+mcap"]["cycles"] * 0.9
    assert conds["bare"]["hub_received_per_run"] is None
    assert r["bare_speedup"] == conds["bare"]["speedup"]
    assert r["speedup"] > 5  # lockstep is not paced by a clock at all


@pytest.mark.slow
def test_loop(capsys):
    r = _bench(capsys, "loop", "--quick", "--json", "--duration", "2")
    for cond in ("idle", "loaded"):
        c = r[cond]
        for key in ("period_p50_dev_ms", "period_p99_dev_ms", "period_max_dev_ms", "missed",
                    "sip_to_command_p50_ms", "sip_to_command_p99_ms"):
            assert c[key] is not None and c[key] >= 0, (cond, key)
        assert 15 <= c["cycles"] <= 25  # 2 s at 10 Hz, paced by the emulator's real-time clock
        assert c["period_p50_dev_ms"] <= c["period_p99_dev_ms"] <= c["period_max_dev_ms"]
        # the timing target is the benchmark's printed figure (docs/benchmarks.md), not this smoke
        # test's: on a loaded machine p99 reached 70 ms; 500 ms still catches broken pacing
        assert c["period_p99_dev_ms"] < 500 and not c["aborted"]


@pytest.mark.slow
def test_cycle(capsys):
    r = _bench(capsys, "cycle", "--quick", "--json", "--duration", "2")
    assert 0 < r["cpu_ms_p50"] <= r["cpu_ms_p99"] < 100
    assert r["budget_share"] == pytest.approx(r["cpu_ms_mean"] / 100, abs=1e-3)
    assert 0 < r["main_thread_ms_p50"] <= r["cpu_ms_p50"] + 0.5
    assert r["cycles"] >= 15
    conds = r["conditions"]
    assert set(conds) == {"zenoh+mcap", "zenoh", "none", "zenoh+mcap+sonar"}
    # in a map every SIP carries the sonar: state/sonar and viz/sonar every cycle; none without one
    per = {k: conds[k]["records_per_cycle"] for k in ("zenoh+mcap", "zenoh+mcap+sonar")}
    assert per["zenoh+mcap"]["sonar_records"] == 0
    assert per["zenoh+mcap+sonar"]["sonar_records"] == pytest.approx(2.0, abs=0.01)
    assert per["zenoh+mcap+sonar"]["bytes"] > per["zenoh+mcap"]["bytes"] + 1500  # 16 readings and points
    assert conds["zenoh+mcap"]["cpu_ms_p50"] == r["cpu_ms_p50"]
    assert conds["none"]["cpu_ms_mean"] < conds["zenoh+mcap"]["cpu_ms_mean"]  # telemetry costs something
    split = conds["zenoh+mcap"]["threads_ms"]  # per thread: the loop's, the Zenoh sink's, zenoh's own
    assert split["loop"] > 0 and split["zenoh_sink"] > 0 and conds["none"]["threads_ms"]["zenoh_sink"] == 0
    assert r["warm_none_lockstep"]["cycles"] >= 15 and r["warm_none_lockstep"]["cpu_ms_p50"] > 0


@pytest.mark.slow
def test_tracking(capsys):
    r = _bench(capsys, "tracking", "--quick", "--json")
    runs = {(x["scenario"], x["controller"], bool(any(x["initial_error"]))): x for x in r["runs"]}
    assert len(runs) == 12 and r["paper_table2"]["max_xe_m"] == 0.034
    smc = runs[("stage", "smc", False)]
    assert smc["passed"] and smc["truth_metrics"] is not None and smc["predict"]["mode"] == "auto"
    assert runs[("stage", "smc-nopred", False)]["predict"]["mode"] == "off"
    assert runs[("nominal", "smc", True)]["metrics"]["convergence_s"] < 10
    assert r["acceptance"]["checked"] == 4  # smc: fig5 nominal, stage, and their recoveries
    assert smc["seed"] == 1 and runs[("nominal", "smc", False)]["seed"] is None  # stage: by seed
    # the three windows of a run: start, path, stop (the settle included), each its own maxima
    w = smc["windows"]
    assert set(w) == {"start", "path", "stop"}
    assert max(w[k]["max_xe_m"] for k in w) == pytest.approx(smc["metrics"]["max_xe_m"])
    # the model axis (--quick: fig5 on nominal), every robot model the emulator runs, smc
    models = r["models"]
    assert {x["model"] for x in models["runs"]} == set(known_models())
    assert models["acceptance"]["checked"] == len(known_models()) and models["acceptance"]["all_passed"]
    for x in models["runs"]:
        assert x["trajectory"] == "fig5" and x["scenario"] == "nominal" and x["refused"] is None
        assert x["v_limit"] == load_robot_params(x["model"]).firmware.trans_vel_max_mm_s / 1000


@pytest.mark.slow
def test_fleet(capsys):
    r = _bench(capsys, "fleet", "--quick", "--json", "--sizes", "1,2", "--duration", "1.5")
    assert [row["robots"] for row in r["per_n"]] == [1, 2]
    for row in r["per_n"]:
        assert row["cycles"] >= row["robots"] * 10 and not row["errors"]
        assert row["hub_received"] > row["cycles"] * 5  # every controller's telemetry reached the hub
        assert 0 <= row["missed"] <= row["missed_with_startup"]
        # the host's speed while the row ran, beside it (1.5 s of tracking: a probe every 0.5 s)
        assert row["probe_samples"] >= 2 and 0 < row["probe_ms_p50"] <= row["probe_ms_p90"]
    assert r["max_robots_no_miss"] in (0, 1, 2)
    assert r["probe_quiet_ms"] > 0  # and the quiet machine's, before the first row
    # the default priorities, read back from the processes: all alike, at this process's niceness
    import os

    pr, base = r["priorities"], os.getpriority(os.PRIO_PROCESS, 0)
    assert pr["layout"] == "flat" and pr["emulator"] == pr["controllers"] == pr["hub"] == base
    assert all(row["emulator_nice"] == base for row in r["per_n"])


@pytest.mark.slow
def test_fleet_in_the_building(capsys):
    r = _bench(capsys, "fleet", "--quick", "--json", "--sizes", "2", "--duration", "1.5", "--map", "building")
    row = r["per_n"][0]
    assert r["map"] == "building" and row["robots"] == 2 and not row["errors"] and row["cycles"] >= 20
    from patrolbot.world import fast

    assert r["sonar_compiled"] is fast.available()  # the figures say how the emulator cast its sonar


@pytest.mark.slow
def test_fleet_over_two_controller_processes(capsys):
    r = _bench(capsys, "fleet", "--quick", "--json", "--sizes", "3", "--duration", "1.5", "--workers", "2",
               "--priorities", "deploy")
    row = r["per_n"][0]
    # deploy, read back from the processes: the emulator ahead (with root), the hub behind
    import os

    from patrolbot.bench.common import allowed_nice

    pr, base = r["priorities"], os.getpriority(os.PRIO_PROCESS, 0)
    assert pr["layout"] == "deploy" and pr["controllers"] == base
    assert pr["hub"] == min(19, base + 10)
    assert pr["emulator"] == row["emulator_nice"] == base + allowed_nice(-5)
    assert r["workers"] == 2 and row["workers"] == 2 and row["robots"] == 3 and not row["errors"]
    assert row["cycles"] >= 30 and row["hub_received"] > row["cycles"] * 5  # both processes published
    assert row["controller_cpu_share"] > 0  # the workers' CPU, not this idle parent's
    assert row["hub_cpu_share"] is not None and row["hub_cpu_share"] > 0  # the hub read every sample
    assert 0 <= row["missed"] <= row["missed_with_startup"]


@pytest.mark.slow
def test_ros2(capsys):
    r = _bench(capsys, "ros2", "--quick", "--json", "--duration", "2")
    if missing("ros2"):  # the benchmark says what it needs instead of failing
        assert "needs the extra patrolbot[ros2]" in r["skipped"], r
        pytest.skip(reason("ros2"))
    c = r["convert"]
    assert c["convert_us_per_cycle"] > 0 and c["cycles"] > 300
    # odom, tf x2, ...; the JSON input includes the 3D scene's viz/* records (about 2.5 a cycle)
    assert 6 <= c["ros2_msgs_per_cycle"] <= 7 and 12 <= c["records_per_cycle"] <= 18
    assert c["ros2_bytes_per_cycle"] > 1000
    conds = r["conditions"]
    assert set(conds) == {"zenoh", "zenoh+ros2"} and r["ros2_worker_ms_per_cycle"] > 0
    assert conds["zenoh+ros2"]["ros2_published"] > 5 * conds["zenoh+ros2"]["cycles"]
    assert conds["zenoh+ros2"]["ros2_dropped"] == 0
    # the hub subscribes to 0/** as well: it receives the ROS 2 samples on top of the JSON ones
    assert conds["zenoh+ros2"]["hub_samples_per_cycle"] > conds["zenoh"]["hub_samples_per_cycle"] + 5
    assert r["added_cpu_ms_mean"] == pytest.approx(
        conds["zenoh+ros2"]["cpu_ms_mean"] - conds["zenoh"]["cpu_ms_mean"], abs=2e-3)


@pytest.mark.slow
def test_tables_without_json(capsys):
    assert main(["bench", "codec", "--quick"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("machine: ") and "| SIP decode" in out


def test_bad_options_are_one_line_errors(capsys):
    assert main(["bench", "loop", "--duration", "0"]) == 2
    assert main(["bench", "fleet", "--sizes", "1,x"]) == 2
    assert main(["bench", "fleet", "--sizes", "129"]) == 2  # beyond the emulator's MAX_ROBOTS (128)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("patrolbot bench: error: ") for e in err)
    with pytest.raises(SystemExit) as exc:
        main(["bench", "fleet", "--priorities", "high"])
    assert exc.value.code == 2 and "invalid choice: 'high'" in capsys.readouterr().err


@pytest.mark.slow
def test_foxglove():
    require("foxglove")
    from helpers_cli import cli

    p = cli("bench", "foxglove", "--quick", "--json")  # a process of its own: its stderr as a user sees it
    assert p.returncode == 0, p.stderr
    r = json.loads(p.stdout.strip().splitlines()[-1])
    for key in ("write_no_client_us", "write_reading_client_us", "write_stuck_client_us", "viz_per_cycle_us"):
        assert 0 < r[key] < 5000, (key, r[key])
    assert r["lockstep_cycles"] > 300 and r["lockstep_view_stuck_us_per_cycle"] > 0
    # the benchmark's own misbehaving clients leave no line on stderr: no traceback of theirs, no
    # SDK error about them ("attempted to subscribe to unknown channel")
    assert p.stderr == "", p.stderr


@pytest.mark.slow
def test_the_foxglove_benchmark_keeps_the_sdks_errors_about_its_own_clients_off_stderr(caplog):
    """A subscription to a channel that is gone (the benchmark's stuck client races the run's end)
    makes the SDK log an error; inside the benchmark it is not shown."""
    require("foxglove")
    import logging
    import time

    from websockets.sync.client import connect
    from websockets.typing import Subprotocol

    from patrolbot.bench.foxglove import _sdk_quiet
    from patrolbot.telemetry.foxglove_live import FoxgloveSink

    def subscribe_to_a_gone_channel() -> None:
        fox = FoxgloveSink(0)
        try:
            with connect(f"ws://127.0.0.1:{fox.port}", subprotocols=[Subprotocol("foxglove.sdk.v1")]) as ws:
                ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 9999}]}))
                time.sleep(0.3)
        finally:
            fox.close()

    def sdk_errors() -> list[str]:
        return [r.getMessage() for r in caplog.records if r.name.startswith("foxglove")
                and r.levelno >= logging.WARNING]

    caplog.set_level(logging.DEBUG, logger="foxglove")
    with _sdk_quiet():
        subscribe_to_a_gone_channel()
    assert sdk_errors() == []
    subscribe_to_a_gone_channel()  # outside the benchmark the SDK's error is left as it is
    assert any("unknown channel" in m for m in sdk_errors()), sdk_errors()


def test_fleet_controllers_go_over_more_processes_than_cores_for_a_large_fleet():
    from patrolbot.bench.fleet import ROBOTS_PER_PROCESS, default_workers

    assert default_workers(30, 2) == 2  # one per core
    assert default_workers(64, 2) == 3  # at most ROBOTS_PER_PROCESS robots a process
    assert default_workers(64, 2) * ROBOTS_PER_PROCESS >= 64
    assert default_workers(3, 8) == 8 and default_workers(128, 8) == 8
    assert default_workers(64, 2, quick=True) == 1


def test_an_emulator_of_several_processes_counts_their_cpu():
    import subprocess
    import sys
    import time

    from patrolbot.bench.common import cpu_seconds, tree_cpu_seconds

    busy = "import time\nt = time.process_time()\nwhile time.process_time() - t < 1.5: pass\ntime.sleep(5)"
    parent = subprocess.Popen([sys.executable, "-c",
                               f"import subprocess, sys; subprocess.run([sys.executable, '-c', {busy!r}])"])
    try:
        time.sleep(2.5)  # the child has burnt its 1.5 s, the parent almost nothing
        own, tree = cpu_seconds(parent.pid), tree_cpu_seconds(parent.pid)
        assert own is not None and tree is not None
        assert tree - own >= 1.0, (own, tree)
    finally:
        parent.kill()
        parent.wait()


def test_the_speed_probe_samples_a_fixed_unit_of_work_while_it_runs():
    import time

    from patrolbot.bench.common import SpeedProbe, probe_unit, quiet_probe

    one = probe_unit()
    assert one > 0 and probe_unit(4 * 60_000) > 2 * one  # four times the work: more CPU time
    assert 0 < quiet_probe(2) <= 3 * one  # the fastest of a few (the host may change speed between)
    with SpeedProbe(period_s=0.05) as probe:
        time.sleep(0.6)
    s = probe.summary()
    assert 5 <= s["probe_samples"] <= 13, s  # one unit a period, not a busy loop
    assert s["probe_samples"] == len(probe.samples) and s["probe_ms_p50"] <= s["probe_ms_p90"]
    assert not probe._thread.is_alive()  # stopped and joined on exit
    n = len(probe.samples)
    time.sleep(0.15)
    assert len(probe.samples) == n  # and it samples nothing after
    assert SpeedProbe().summary() == {"probe_ms_p50": None, "probe_ms_p90": None, "probe_samples": 0}


def test_a_niceness_below_zero_needs_root_and_goes_in_front_of_the_command(monkeypatch):
    import os
    import shutil

    from patrolbot.bench import common

    monkeypatch.setattr(os, "geteuid", lambda: 1000)
    assert common.allowed_nice(-5) == 0 and common.allowed_nice(10) == 10 and common.allowed_nice(0) == 0
    assert common.nice_prefix(-5) == []  # not allowed: the command runs as it is
    monkeypatch.setattr(os, "geteuid", lambda: 0)
    assert common.allowed_nice(-5) == -5
    assert common.nice_prefix(0) == []
    if shutil.which("nice") is not None:
        assert common.nice_prefix(7) == ["nice", "-n", "7"]
    monkeypatch.setattr(shutil, "which", lambda _name: None)
    assert common.nice_prefix(7) == []  # no `nice` program: as it is


def test_the_emulator_and_the_hub_run_at_their_niceness_in_every_thread():
    import os
    import shutil

    from patrolbot.bench.common import Emulator, Hub, niceness

    if shutil.which("nice") is None or not os.path.isdir("/proc/self/task"):
        pytest.skip("needs the nice program and /proc")
    base = os.getpriority(os.PRIO_PROCESS, 0)
    with Hub(nice=7) as hub, Emulator(robots=2, nice=3) as emu:
        assert hub.count() == 0 and len(emu.urls) == 2  # both work as before
        assert hub.proc is not None and emu.proc is not None
        assert niceness(hub.proc.pid) == min(19, base + 7) and niceness(emu.proc.pid) == min(19, base + 3)
        # Linux keeps a niceness per thread: every one of the emulator's threads (its robots'
        # threads, started after the niceness was set) runs at it, not only the main one
        tids = [int(t) for t in os.listdir(f"/proc/{emu.proc.pid}/task")]
        assert len(tids) >= 3
        assert {os.getpriority(os.PRIO_PROCESS, t) for t in tids} == {min(19, base + 3)}
    assert niceness(os.getpid()) == base  # this process is left as it was
