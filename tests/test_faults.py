"""Fault injection (sim_server/faults.py) and what the driver, loop and emulator do under it.

Real TCP on 127.0.0.1 throughout. Loss/corruption/fragmentation/latency run fig5 or a short
drive; link drop and crash run in real time with a few seconds of wall time each.
"""

from __future__ import annotations

import dataclasses
import logging
import socket
import time

import pytest
from helpers_emu import start_emulator, tcp_url, wait_until
from helpers_faults import Tap
from minimal_client import MinimalClient

from controller.metrics import versus_bar
from patrolbot.app.plan import plan_run
from patrolbot.app.runner import run_tracking
from patrolbot.driver.robot import Robot
from patrolbot.errors import LinkError, UsageError
from patrolbot.params import load_robot_params
from patrolbot.protocol.commands import Cmd, decode_command
from patrolbot.protocol.framing import PacketReader, encode_packet
from sim_server.faults import FaultLink, fault_overrides, split_packets
from sim_server.scenario import Faults, load_scenario
from sim_server.server import EmulatorServer

PARAMS = load_robot_params("patrolbot")


# ---- the --fault syntax -----------------------------------------------------------------------

def test_fault_syntax_maps_to_scenario_keys_and_every_one_loads():
    items = ["loss=10", "corrupt=1", "latency=30,jitter=5", "fragment=2..7", "drop=12:3",
             "crash=20:2", "stall=10:3:right", "estop=10:20", "battery=11.2:3"]
    over = fault_overrides(items)
    assert "faults.packet_loss_pct=10" in over and "faults.link_jitter_ms=5" in over
    assert "faults.fragment_min_bytes=2" in over and "faults.fragment_bytes=7" in over
    assert "faults.drop_at_s=12" in over and "faults.drop_for_s=3" in over
    assert "estop.released_at_s=20" in over and "battery.sag_v_per_h=3" in over
    sc = load_scenario("nominal", over)
    f = sc.faults
    assert (f.packet_loss_pct, f.corrupt_pct, f.link_latency_ms, f.link_jitter_ms) == (10, 1, 30, 5)
    assert (f.fragment_min_bytes, f.fragment_bytes, f.drop_at_s, f.drop_for_s) == (2, 7, 12, 3)
    assert (f.crash_at_s, f.restart_after_s, f.stall_at_s, f.stall_wheel) == (20, 2, 10, "right")
    assert sc.estop.pressed_at_s == 10 and sc.battery.start_v == 11.2
    assert load_scenario("nominal", fault_overrides(["crash=5:never"])).faults.restart_after_s is None


@pytest.mark.parametrize("item, needle", [
    ("loss", "NAME=VALUE"), ("loss=ten", "not a number"), ("drop=3", "drop=AT:FOR"),
    ("fragment=7..2", "MIN is above MAX"), ("wobble=1", "unknown fault"), ("crash=1:2:3", "crash=AT"),
])
def test_fault_syntax_errors_are_one_line_usage_errors(item, needle):
    with pytest.raises(UsageError, match=needle) as exc:
        fault_overrides([item])
    assert "\n" not in str(exc.value)


# ---- the link itself, no sockets ----------------------------------------------------------------

def _stream(n: int) -> bytes:
    return b"".join(encode_packet(bytes([0x32, i & 0xFF]) + bytes(range(i % 40))) for i in range(n))


def test_split_packets_keeps_junk_whole():
    data = _stream(5)
    assert b"".join(split_packets(data)) == data and len(split_packets(data)) == 5
    assert split_packets(data + b"\x01\x02")[-1] == b"\x01\x02"


def test_loss_and_corruption_are_accounted_for_by_the_client_reader():
    link = FaultLink(Faults(packet_loss_pct=10.0, corrupt_pct=5.0), seed=3)
    sent = [encode_packet(bytes([0x32, i & 0xFF]) + bytes(i % 40)) for i in range(3000)]
    reader = PacketReader()
    got = []
    for i in range(0, len(sent), 7):  # the emulator writes a few packets per poll
        got += reader.feed(link.outbound(b"".join(sent[i:i + 7]), 0.0))
    st = link.stats
    assert st.packets_out == 3000 and 200 < st.lost_packets < 400 and 80 < st.corrupted_packets < 230
    # every byte that left is a packet, a counted drop or pending in the reader
    assert reader.bytes_in == st.bytes_out == sum(map(len, sent)) - st.dropped_bytes_out
    assert reader.bytes_in == sum(len(b) + 5 for b in got) + reader.dropped_bytes + reader.pending
    assert len(got) == 3000 - st.lost_packets - st.corrupted_packets  # no corrupted packet gets through
    originals = {p[3:-2] for p in sent}
    assert all(b in originals for b in got) and reader.checksum_errors >= 1


def test_latency_keeps_order_and_fragments_are_bounded():
    link = FaultLink(Faults(link_latency_ms=30.0, link_jitter_ms=20.0, fragment_bytes=7,
                            fragment_min_bytes=2), seed=1)
    data = _stream(50)
    for i, p in enumerate(split_packets(data)):
        assert link.outbound(p, i * 0.001) == b""
    out, now, sizes = b"", 0.0, []
    while len(out) < len(data):
        now = max(now, link.next_deadline() or now)
        _, chunk = link.due(now)
        if chunk:
            sizes.append(len(chunk))
            out += chunk
        assert now < 5.0
    assert out == data  # nothing reordered or lost
    # chunks of 2..7 bytes; only the tail of a write may be shorter
    assert max(sizes) <= 7 and sum(1 for n in sizes if n < 2) <= 50 and len(sizes) >= len(data) / 7
    assert now >= 0.049 + 0.010  # the last packet left 49 ms in, delayed at least 30 - 20 ms


# ---- fig5 under loss and corruption (lockstep, real sockets) -----------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("scenario, counter", [("fault-loss", "lost_packets"),
                                               ("fault-corrupt", "corrupted_packets")])
def test_fig5_meets_the_paper_bar_under_10pct_loss_or_1pct_corruption(scenario, counter):
    seen = {}

    def on_connected(robot):
        seen["link"] = robot.endpoint.server.endpoint(0).link
        seen["robot"] = robot

    res = run_tracking(plan_run(f"sim://{scenario}", "fig5"), on_connected=on_connected)
    assert res.lockstep and not res.aborted, res.reason
    assert all(versus_bar(res.metrics, 1.0).values()), res.metrics
    st = seen["link"].stats
    assert getattr(st, counter) >= (20 if counter == "lost_packets" else 2)
    # every lost SIP is a cycle the loop did not see: it never used a state twice
    assert 356 - st.lost_packets - st.corrupted_packets <= res.cycles <= 356
    if counter == "corrupted_packets":
        assert seen["robot"].health.checksum_errors + seen["robot"].health.dropped_bytes > 0


@pytest.mark.slow
def test_fragmented_and_delayed_link_loses_nothing():
    server = start_emulator("nominal", fault_overrides(["fragment=1..7", "latency=10,jitter=3"]))
    try:
        with Robot(tcp_url(server), connect_timeout_s=5.0) as robot:
            robot.vel(200)
            states = [robot.next_state(timeout=1.0) for _ in range(15)]
            h = robot.health
        link = server.endpoint(0).link
        assert link.stats.delayed_chunks > 15 * 8  # a SIP is ~40 bytes: at least 6 chunks each
        assert h.checksum_errors == 0 and h.dropped_bytes == 0
        seqs = [s.seq for s in states]
        assert seqs == list(range(seqs[0], seqs[0] + 15))
        assert states[-1].v > 0.1
    finally:
        server.stop()


def test_link_latency_delays_the_sync_reply():
    server = start_emulator("nominal", ["faults.link_latency_ms=40"])
    try:
        host, _, port = server.endpoints[0]["tcp"].rpartition(":")
        with socket.create_connection((host, int(port)), timeout=2) as s:
            t0 = time.monotonic()
            s.sendall(encode_packet(bytes([0])))
            s.settimeout(2)
            assert s.recv(64).startswith(b"\xfa\xfb")
            assert 0.035 <= time.monotonic() - t0 < 0.5
    finally:
        server.stop()


# ---- link drop --------------------------------------------------------------------------------

def _rest_time(fw, t_from: float, timeout: float) -> float | None:
    """Seconds after t_from when the plant is at rest (polled every 10 ms), None on timeout."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if abs(fw.plant.v) < 1e-3 and abs(fw.plant.w) < 1e-3:
            return time.monotonic() - t_from
        time.sleep(0.01)
    return None


@pytest.mark.slow
def test_link_drop_the_emulator_watchdog_stops_the_motors_at_2s():
    """A client that stays connected through the drop: only the firmware watchdog can stop it."""
    server = start_emulator("nominal", ["faults.drop_at_s=0.8", "faults.drop_for_s=3.5"])
    try:
        emu = server.robot(0)
        with MinimalClient.endpoint(server.endpoints[0]) as c:
            c.connect(enable=True)
            c.send(Cmd.VEL, 300)
            link = server.endpoint(0).link
            deadline = time.monotonic() + 3
            while not link.events and time.monotonic() < deadline:
                c.send(Cmd.PULSE)
                c.drain(0.05)
            assert link.events and "drop" in link.events[0][1]
            t_drop = link.events[0][0]
            assert emu.firmware.plant.v > 0.2
            while not emu.firmware.watchdog_expired and time.monotonic() < t_drop + 3.0:
                c.send(Cmd.PULSE)  # swallowed by the dead link
                time.sleep(0.01)
            t_wd = time.monotonic() - t_drop
            assert emu.firmware.watchdog_expired and 1.8 <= t_wd <= 2.25, t_wd
            assert emu.stats.watchdog_expiries == 1
            # it decelerates at the firmware's rates to rest within a second more
            assert _rest_time(emu.firmware, t_drop, 1.5) is not None
    finally:
        server.stop()


@pytest.mark.slow
def test_link_drop_loop_stops_within_300ms_never_drives_on_stale_data():
    """The drop starts right after the loop's 21st cycle (set from on_cycle), not at a fixed
    robot time: the cycle count then does not depend on how long connecting and start-up took
    (it used to: a fresh clone compiling its .pyc files ran 21 cycles before a 2.5 s drop, not 22)."""
    taps: list[Tap] = []

    def factory(emu):
        taps.append(Tap(Faults(), emu))
        return taps[-1]

    def on_cycle(k, state, out):
        if k == 20:  # the next SIP, ~100 ms from now, is the first one lost
            taps[0].f = dataclasses.replace(taps[0].f, drop_at_s=0.0, drop_for_s=3.0)

    server = start_emulator(link_factory=factory)
    try:
        res = run_tracking(plan_run(tcp_url(server), "fig5", realtime=True, connect_timeout_s=5.0),
                           on_cycle=on_cycle)
        tap = taps[0]
        t_drop = tap.events[0][0]
        assert "drop" in tap.events[0][1]
        assert res.aborted and res.reason.startswith("stale"), res.reason
        assert 21 <= res.cycles <= 22  # not one cycle on stale data (22: a SIP already on its way)
        after = [(t - t_drop, c, v) for t, c, v in tap.sent if t >= t_drop]
        vel = [(dt, v) for dt, c, v in after if c == Cmd.VEL]
        # the held command re-sent by the driver is the only motion after the drop, then zero
        zero = next(dt for dt, v in vel if v == 0)
        assert 0.2 <= zero <= 0.3 + 0.1, zero
        assert all(v == 0 for dt, v in vel if dt > zero)
        assert any(c == Cmd.ENABLE and v == 0 for dt, c, v in after)
        # the driver closed its socket: the emulator stopped the motors as on CLOSE
        assert _rest_time(server.robot(0).firmware, t_drop, 3.0) is not None
        assert not server.robot(0).firmware.motors_enabled
    finally:
        server.stop()


@pytest.mark.slow
def test_link_drop_driver_reconnects_with_backoff_and_reports_it(caplog):
    server = start_emulator("nominal", ["faults.drop_at_s=0.5", "faults.drop_for_s=2.0"])
    caplog.set_level(logging.INFO, logger="patrolbot.robot")
    try:
        robot = Robot(tcp_url(server), auto_reconnect=True, reconnect_initial_s=0.2, reconnect_max_s=1.0,
                      connect_timeout_s=5.0, lockstep=False)
        robot.connect()
        try:


            t0 = time.monotonic()
            with pytest.raises(LinkError, match="lost"):
                while time.monotonic() - t0 < 3:
                    robot.next_state(timeout=1.0)
            t_lost = time.monotonic()
            st = robot.next_state(timeout=8.0)  # back after the drop, through the backoff
            assert not st.stale and robot.health.reconnects == 1 and robot.health.state == "connected"
            assert time.monotonic() - t_lost >= 1.0  # not before the link came back
        finally:
            robot.close()
        msgs = [r.getMessage() for r in caplog.records]
        # TCP still connects during a silent link: the handshake itself retries until it is back
        assert any("link lost" in m for m in msgs) and any("reconnected (1)" in m for m in msgs), msgs
    finally:
        server.stop()


# ---- crash and restart ------------------------------------------------------------------------

@pytest.mark.slow
def test_crash_refuses_connections_then_restarts_on_the_same_port_in_power_on_state(caplog):
    caplog.set_level(logging.INFO, logger="patrolbot.robot")
    server = start_emulator("nominal", ["faults.crash_at_s=2.0", "faults.restart_after_s=2.5"])
    try:
        port = int(server.endpoints[0]["tcp"].rpartition(":")[2])
        robot = Robot(tcp_url(server), auto_reconnect=True, reconnect_initial_s=0.1, reconnect_max_s=0.4,
                      connect_timeout_s=5.0)
        robot.connect()
        try:
            robot.vel(400)


            xs = []
            with pytest.raises(LinkError):
                for _ in range(40):
                    xs.append(robot.next_state(timeout=1.0).x)
            assert max(xs) > 0.1  # it had driven off
            # it was lost because the emulator crashed: its port closed (or already open again)
            ep, emu = server.endpoint(0), server.robot(0)
            assert wait_until(lambda: ep.link.stats.crashes == 1 and (ep.lsock is None or emu.stats.restarts),
                              timeout=2.0)
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                refused = False
            except OSError:
                refused = True
            # down: connection refused. Accepted only by the restarted emulator, when this thread
            # was kept off the CPU past the 2.5 s down time (seen with two test suites on 2 cores):
            # it listens, then powers on (counted) in the same step
            assert refused or wait_until(lambda: emu.stats.restarts == 1, timeout=2.0)
            st = robot.next_state(timeout=8.0)
            assert robot.health.reconnects == 1
            assert st.robot_time < 1.0  # the robot's clock restarted (power-on)
            fw = server.robot(0).firmware
            assert max(abs(v) for v in fw.odometry) < 0.01  # power-on odometry
        finally:
            robot.close()
        assert server.robot(0).stats.restarts == 1
        fails = [r.getMessage() for r in caplog.records if "reconnect attempt" in r.getMessage()]
        assert len(fails) >= 2 and "refused" in fails[0].lower(), fails  # backoff while it was down
        times = [r.created for r in caplog.records if "reconnect attempt" in r.getMessage()]
        gaps = [b - a for a, b in zip(times, times[1:])]
        assert gaps[-1] >= gaps[0] - 0.02  # the delay doubles up to reconnect_max_s
        assert server.endpoints[0]["tcp"].endswith(f":{port}")
    finally:
        server.stop()


# ---- plant faults -----------------------------------------------------------------------------

@pytest.mark.slow
def test_wheel_stall_sets_the_stall_bit_and_pivots_on_the_blocked_wheel():
    with Robot("sim://fault-stall",
               transport_options={"overrides": ["faults.stall_at_s=1.0", "faults.stall_for_s=2.0"]},
               connect_timeout_s=5.0) as robot:
        robot.vel(300)
        states = [robot.next_state(timeout=2.0) for _ in range(40)]
    before = [s for s in states if s.robot_time < 0.9]
    during = [s for s in states if 1.0 + 0.6 < s.robot_time < 3.0]
    after = [s for s in states if s.robot_time > 3.5]
    assert not any(s.stall_left or s.stall_right for s in before)
    assert during and all(s.stall_left and not s.stall_right for s in during)
    assert all(abs(s.v_left) < 0.02 for s in during) and all(s.v_right > 0.05 for s in during)
    assert after and not any(s.stall_left for s in after)


@pytest.mark.slow
def test_low_battery_is_reported_in_the_sip():
    with Robot("sim://fault-battery", connect_timeout_s=5.0) as robot:
        st = robot.next_state(timeout=2.0)
    assert 11.0 < st.battery_v < 11.5 and st.state_of_charge is not None and st.state_of_charge < 50


@pytest.mark.slow
def test_estop_fault_file_aborts_a_run_safely():
    res = run_tracking(plan_run("sim://fault-estop", "fig5"))
    assert res.aborted and "e-stop" in res.reason and 95 <= res.cycles <= 110


# ---- the driver's lockstep under loss (sans-IO ClientSession) ----------------------------------

def _client_to_lockstep(ack: bool):
    from patrolbot.protocol import client as cs
    from patrolbot.protocol.packets import LockstepAck
    from sim_server.emulator import RobotEmulator

    sess = cs.ClientSession(cs.SessionOptions(lockstep=True))
    emu = RobotEmulator(PARAMS, allow_lockstep=True)
    emu.begin_session(0.0)
    sent = PacketReader()
    cmds: list[tuple[float, int, int | None]] = []
    now = 0.0
    sess.start(now)
    while now < 3.0 and not sess.connected:
        now += 0.01
        sess.poll(now)
        out = sess.data_to_send()
        for body in sent.feed(out):
            c = decode_command(body)
            cmds.append((now, c.cmd, c.value))
        emu.feed(out, now)
        back = emu.poll(now)
        if not ack:  # every lockstep ack is lost on the way
            back = b"".join(p for p in split_packets(back) if p[3] != LockstepAck.PTYPE)
        sess.receive_data(back, now)
    return sess, emu, cmds


def test_lost_lockstep_acks_are_retried_then_both_sides_agree_on_real_time():
    sess, emu, cmds = _client_to_lockstep(ack=False)
    requests = [v for _, c, v in cmds if c == 241]
    assert requests.count(1) >= 3 and requests[-1] == 0  # retried, then "real time" to be sure
    assert sess.connected and not sess.lockstep and not emu.clock.lockstep


def test_a_lost_sip_in_lockstep_is_re_stepped_not_a_lost_link():
    sess, emu, cmds = _client_to_lockstep(ack=True)
    assert sess.lockstep and emu.clock.lockstep
    now = 5.0
    sess.step(now, 1)
    emu.feed(sess.data_to_send(), now)
    emu.poll(now)  # this SIP is lost
    for _ in range(12):  # 120 ms later the client asks again; that SIP arrives
        now += 0.01
        sess.poll(now)
        emu.feed(sess.data_to_send(), now)
        sess.receive_data(emu.poll(now), now)
    assert sess.resteps == 1 and sess.connected and sess.steps_outstanding == 0
    # The re-step asked for the same cycle: the emulator re-sent it and did not run another.
    assert emu.stats.steps == 1 and emu.stats.step_repeats == 1
    assert sess.cycle_received == emu.lockstep_cycle == 1


def test_a_host_stall_re_steps_and_the_emulator_does_not_run_an_extra_cycle():
    """The SIP arrives, but the host reads it only after the re-step timer fired: the re-sent
    SIM_STEP names the same cycle, the emulator sends that cycle again instead of running another,
    and the client hands out the cycle once."""
    from patrolbot.protocol import client as cs

    sess, emu, _ = _client_to_lockstep(ack=True)
    while sess.next_event() is not None:
        pass
    now = 5.0
    sess.step(now, 1)
    emu.feed(sess.data_to_send(), now)
    late = emu.poll(now)  # on its way, unread
    now += 0.15
    sess.poll(now)  # the host wakes up: timers first, the cycle looks lost
    assert sess.resteps == 1
    emu.feed(sess.data_to_send(), now)
    again = emu.poll(now)
    assert again == late[:-3] + again[-3:] and again != late  # the same packets, the StepAck says "repeat"
    sess.receive_data(late + again, now)
    sips = [e for e in iter(sess.next_event, None) if isinstance(e, cs.PacketReceived) and cs.is_sip(e.ptype)]
    assert len(sips) == 1 and sess.duplicate_cycles == 1 and sess.steps_outstanding == 0
    assert emu.stats.steps == 1 and emu.stats.step_repeats == 1
    assert emu.lockstep_cycle == sess.cycle_received == 1
    t1 = emu.virtual_time(now)
    sess.step(now, 1)
    emu.feed(sess.data_to_send(), now)
    sess.receive_data(emu.poll(now), now)
    assert emu.lockstep_cycle == sess.cycle_received == 2
    assert emu.virtual_time(now) - t1 == pytest.approx(0.1)  # one cycle on, not two


@pytest.mark.slow
def test_lockstep_fig5_under_sip_loss_re_steps_without_extra_cycles():
    """10 % of the emulator's packets lost: every lost SIP or StepAck is re-stepped, each re-step is
    answered by the same cycle again, and the emulator ran exactly the cycles the client received."""
    server = start_emulator("fault-loss", allow_lockstep=True)
    try:
        robot = Robot(tcp_url(server), lockstep=True, connect_timeout_s=5.0)
        try:
            res = run_tracking(plan_run(None, "fig5"), robot=robot)
            h, sess = robot.health, robot._pump.session
        finally:
            robot.close()
        emu, link = server.robot(0), server.endpoint(0).link
    finally:
        server.stop()
    assert res.lockstep and not res.aborted, res.reason
    assert link.stats.lost_packets >= 50
    assert res.resteps == h.resteps >= 20 and res.as_dict()["resteps"] == res.resteps
    # Nothing but the server's packets is lost, so every re-step names a cycle already run.
    assert emu.stats.step_repeats == h.resteps and emu.stats.steps_refused == 0
    assert emu.stats.steps == emu.lockstep_cycle == sess.cycle_received == sess.cycle_requested == h.sips
    assert res.cycles == 356  # no cycle lost, none run twice
    assert all(versus_bar(res.metrics, 1.0).values()), res.metrics


class CorruptSyncReplies(FaultLink):
    """Corrupts the first three SYNC0 replies and the first SYNC2 reply (4 misses, server synced)."""

    def __init__(self, emu) -> None:
        super().__init__(Faults(), emu)
        self.todo = {0: 3, 2: 1}

    def outbound(self, data: bytes, now: float) -> bytes:
        out = []
        for p in split_packets(data):
            if len(p) > 3 and self.todo.get(p[3], 0) > 0 and (p[3] != 2 or self.todo[0] == 0):
                self.todo[p[3]] -= 1
                p = p[:-1] + bytes([p[-1] ^ 0xFF])
            out.append(p)
        return b"".join(out)


@pytest.mark.slow
def test_handshake_survives_a_corrupted_sync_reply_and_the_servers_close():
    """After 4 misses the client sends OPEN to dislodge a synced server (as ARIA); the SIPs that
    follow look like a stale session, so it CLOSEs, and a TCP server then ends the connection.
    The connect used to fail with 'connection closed by the robot'; it now connects again."""
    links: list[CorruptSyncReplies] = []

    def factory(emu):
        links.append(CorruptSyncReplies(emu))
        return links[-1]

    server = EmulatorServer(PARAMS, load_scenario("nominal"), port=0, allow_lockstep=True,
                            link_factory=factory).start()
    try:
        with Robot(tcp_url(server), lockstep=True, connect_timeout_s=10.0) as robot:
            assert robot.info.lockstep and robot.next_state(timeout=2.0) is not None
        assert links[0].todo == {0: 0, 2: 0} and len(links) == 1
        assert server.endpoint(0).clients_served == 2  # the second connection after the CLOSE
    finally:
        server.stop()


@pytest.mark.slow
def test_fig5_with_a_blocked_wheel_aborts_safely_instead_of_winding_up():
    """Found by the fault matrix: driving on with a blocked wheel, the law wound up and the robot
    spun at 1.5 m/s after the release (287 x the bar). The loop now stops on a persistent stall."""
    server = EmulatorServer(PARAMS, load_scenario("fault-stall"), port=0, allow_lockstep=True).start()
    try:
        res = run_tracking(plan_run(tcp_url(server), "fig5", realtime=False))
        assert res.aborted and res.reason.startswith("wheel stalled (left)"), res.reason
        assert 100 <= res.cycles <= 112  # blocked at 10 s, stall bit 0.5 s later, 5 SIPs of it
        fw = server.robot(0).firmware
        # the lockstep close does not wait for the emulator: its ENABLE 0 and CLOSE are on their way
        assert wait_until(lambda: not fw.motors_enabled, 2.0), "motors still enabled 2 s after the close"
        assert abs(fw.plant.v) < 0.05
        assert res.metrics["max_xe_m"] < 0.5  # stopped while the error was still small
    finally:
        server.stop()
