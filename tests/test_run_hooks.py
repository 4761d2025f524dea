"""run_tracking's hooks, in the order a caller relies on: on_connected right after the connection,
on_ready once everything is set up (the sinks open, the run's info record out) and before the first
cycle, on_cycle after each command. A fleet starts its robots together at on_ready, so that one
robot's set-up never falls in another's run (lockstep emulator, real sockets)."""

from __future__ import annotations

from patrolbot.app.plan import plan_run
from patrolbot.app.runner import run_tracking


class _Recorder:
    """A sink noting the topics it is given, in order, into a shared event list."""

    def __init__(self, events: list) -> None:
        self.events = events

    def write(self, record) -> None:
        kind, stream = record.topic.rsplit("/", 2)[-2:]
        self.events.append(("record", f"{kind}/{stream}"))

    def close(self) -> None:
        self.events.append(("closed", None))


def test_on_ready_comes_after_set_up_and_before_the_first_cycle():
    events: list = []

    def sinks(robot_id):
        events.append(("sinks", robot_id))
        return [_Recorder(events)]

    res = run_tracking(plan_run("sim://", "circle", settle_s=0.5), sinks=sinks, viz=False,
                       on_connected=lambda rob: events.append(("connected", rob.connected)),
                       on_ready=lambda rob: events.append(("ready", rob.connected)),
                       on_cycle=lambda k, st, out: events.append(("cycle", k)))
    assert not res.aborted, res.reason
    kinds = [e[0] for e in events]
    assert kinds.count("connected") == 1 and kinds.count("ready") == 1
    i_conn, i_sinks, i_ready = kinds.index("connected"), kinds.index("sinks"), kinds.index("ready")
    i_cycle = kinds.index("cycle")
    assert events[i_conn][1] and events[i_ready][1]  # connected both times
    assert i_conn < i_sinks < i_ready < i_cycle
    # the run's info record is out before the common start; no cycle record is
    before = [e[1] for e in events[:i_ready] if e[0] == "record"]
    assert "state/info" in before
    assert not any(t in before for t in ("control/command", "state/pose"))
    assert [e[1] for e in events if e[0] == "cycle"][:3] == [0, 1, 2]
