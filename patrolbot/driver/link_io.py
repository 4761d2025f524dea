"""`LinkIO`: which thread does the link's I/O, and when; the connect and close that bracket it.

* The I/O thread (`_run`, a selector over the link and the `Waker`) runs the handshake, the close,
  reconnects (`LinkSupervisor.reconnect`) and a link nobody is waiting on.
* Real time, connected: a thread waiting in `next_state()` takes the reader lease and reads the
  link itself (one wake-up per SIP, no hand-off between threads); the I/O thread keeps off the
  link while one does and for `READ_LEASE_S` after it returns (a loop computes its command and
  comes back well within that), then takes the link back.
* Lockstep, connected: the caller always does the I/O and the I/O thread parks; each cycle is one
  write (the commands held for it and its SIM_STEP) and one read, polled without sleeping for
  `spin_s` first (the answer is due within microseconds).

Each round of I/O itself is `SessionPump.round`, with the lock held.
"""

from __future__ import annotations

import os
import select
import selectors
import threading
import time
from collections.abc import Callable

from ..errors import LinkError, LinkTimeout, PatrolbotError
from ..transport import Transport
from .intake import StateIntake
from .link import LinkState
from .pump import MAX_WAIT_S, POLL_S, SessionPump, drain
from .state import RobotState

# While a caller reads, the I/O thread looks every READER_CHECK_S: a caller that stops reading
# delays a SIP's reading (and its arrival stamp) and the session's timers by at most the sum.
READ_LEASE_S = 0.05
READER_CHECK_S = 0.2


class LinkIO:
    """The I/O thread and the reader lease (see the module docstring)."""

    def __init__(self, pump: SessionPump, intake: StateIntake) -> None:
        self._pump = pump
        self._intake = intake
        self._cond = pump.cond
        self._spin_s = pump.eff.spin_s
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._reader: threading.Thread | None = None  # real time: the thread reading in next_state()
        self._lease_until = 0.0  # ... and until when the I/O thread stays off the link after it

    @property
    def running(self) -> bool:
        return self._thread is not None

    # ---- connect and close --------------------------------------------------------------------------

    def connect(self, timeout: float) -> None:
        """Open the link, start the I/O thread and wait for the handshake (its error raised)."""
        if self._thread is not None:
            raise PatrolbotError("already connected (call close() first)")
        self._stop.clear()
        self._pump.waker.open()
        try:
            self._pump.open()
            self._thread = threading.Thread(target=self._run, name="patrolbot-io", daemon=True)
            self._thread.start()
            self._pump.wait_connected(timeout)
        except BaseException:
            # Interrupted (SIGINT/SIGTERM) or timed out mid-handshake: the server may already be
            # open (OPEN sent), so close it cleanly like close() does before releasing the link.
            self.close(waiting_in=(LinkState.CONNECTED, LinkState.CONNECTING))
            raise

    def call_locked(self, fn: Callable[[], object]) -> None:
        """fn() with the lock that the states are handled under (nothing is handled meanwhile)."""
        with self._cond:
            fn()

    def close(self, waiting_in: tuple[LinkState, ...] = (LinkState.CONNECTED,)) -> None:
        """Start the session's clean close, wait (bounded) while the link is in one of `waiting_in`
        for the I/O thread to send the CLOSE that follows close_gap_s, then tear down; the
        teardown happens even if a second signal interrupts the wait."""
        pump = self._pump
        try:
            with self._cond:
                pump.begin_close(time.monotonic())
                self._lease_until = 0.0  # the I/O thread runs the close from here
            pump.waker.wake()  # a parked I/O thread (lockstep) takes the link back to finish the close
            deadline = time.monotonic() + pump.eff.timing.close_gap_s + 0.5
            while self._thread is not None and self._thread.is_alive():
                with self._cond:
                    left = deadline - time.monotonic()
                    if (left <= 0 or pump.session is None or pump.session.closed
                            or pump.link.state not in waiting_in):
                        break
                    self._cond.wait(min(left, POLL_S))
        finally:
            self._teardown()

    def _teardown(self) -> None:
        pump = self._pump
        self._stop.set()
        pump.waker.wake()
        with self._cond:
            t, self._thread = self._thread, None
        if t is not None and t is not threading.current_thread():
            t.join(timeout=2.0)
        with self._cond:
            pump.close_transport()
            pump.link.closed()
            self._cond.notify_all()
        pump.endpoint.close()
        if t is None or not t.is_alive():
            pump.waker.close()

    # ---- the caller's side ------------------------------------------------------------------------

    def _may_read(self) -> bool:
        return self._pump.may_read() and not self._stop.is_set()

    def next_state(self, timeout: float) -> RobotState:
        """The next state, exactly once per SIP (see Robot.next_state)."""
        pump, queue = self._pump, self._intake.queue
        deadline = time.monotonic() + timeout
        with self._cond:
            if queue:
                return queue.popleft()
            pump.raise_if_down()
            sess = pump.session
            if (pump.link.state == LinkState.CONNECTED and sess is not None and sess.connected
                    and sess.lockstep and sess.steps_outstanding <= 0):
                sess.step(time.monotonic(), 1)
            pump.flush_quiet()  # lockstep: this cycle's commands and its SIM_STEP, in one write
        me = threading.current_thread()
        try:
            while True:
                with self._cond:
                    if queue:
                        return queue.popleft()
                    pump.raise_if_down()
                    now = time.monotonic()
                    left = deadline - now
                    if left <= 0:
                        raise LinkTimeout(
                            f"no SIP from {pump.robot} within {timeout:g} s ({pump.link.state})")
                    lockstep = pump.caller_pumps()
                    if not lockstep:
                        if self._reader is me and not self._may_read():
                            self._reader = None  # closing or lost: the I/O thread takes the link
                            pump.waker.wake()
                        if self._reader is None and self._may_read():
                            self._reader = me  # real time: read the link here (see READ_LEASE_S)
                        if self._reader is not me:
                            self._cond.wait(min(left, 0.5))  # the I/O thread delivers (and notifies)
                            continue
                    tr = pump.transport
                    assert tr is not None
                    wait = min(left, pump.timeout(now))  # session timers, a SIP waiting for companions
                    spin = self._spin_s if lockstep else 0.0  # polling: lockstep only
                ready = _readable(tr, wait, spin)  # outside the lock: commands from other threads go on
                with self._cond:
                    if pump.transport is tr and (pump.caller_pumps()
                                                 or (self._reader is me and self._may_read())):
                        pump.round(tr, ready, time.monotonic())
        finally:
            if self._reader is me:
                with self._cond:
                    self._reader = None
                    self._lease_until = time.monotonic() + READ_LEASE_S
                    self._cond.notify_all()  # another thread waiting in next_state() may read now

    def step_ahead(self) -> bool:
        """Lockstep: send the next SIM_STEP (and the commands held for it) now (see Robot.step_ahead)."""
        pump = self._pump
        with self._cond:
            sess = pump.session
            if sess is None or not pump.caller_pumps() or sess.steps_outstanding > 0:
                return False
            sess.step(time.monotonic(), 1)
            pump.flush_quiet()
            return True

    # ---- the I/O thread ---------------------------------------------------------------------------

    def _parked(self, now: float) -> float | None:
        """None if the I/O thread runs the link now, else how long it may sleep (lock held)."""
        if self._pump.caller_pumps():
            return MAX_WAIT_S
        if self._reader is not None:
            return READER_CHECK_S
        if now < self._lease_until and self._may_read():
            return self._lease_until - now
        return None

    def _run(self) -> None:
        pump = self._pump
        sel = selectors.DefaultSelector()
        wake = pump.waker.fileobj
        if wake is not None:
            sel.register(wake, selectors.EVENT_READ, None)
        registered: Transport | None = None
        idle_spins = 0
        try:
            while not self._stop.is_set():
                tr = pump.transport
                if tr is None:
                    if not pump.link.reconnect(lambda: pump.start_session(first=False), self._stop.wait,
                                               pump.robot):
                        break
                    continue
                with self._cond:
                    now = time.monotonic()
                    park = self._parked(now)
                    parked = park is not None
                    timeout = park if park is not None else pump.timeout(now)
                want = None if parked else tr
                if registered is not want:
                    for key in list(sel.get_map().values()):
                        if key.data is not None:
                            sel.unregister(key.fileobj)
                    registered = None
                    if want is not None:
                        try:
                            sel.register(want.fileno(), selectors.EVENT_READ, "link")
                        except (LinkError, ValueError, OSError) as exc:
                            pump.lost(f"cannot wait on the link ({exc})")
                            continue
                        registered = want
                # A timer already due is run at once; twice in a row without progress, wait 1 ms.
                idle_spins = idle_spins + 1 if timeout <= 0 else 0
                ready = False
                for key, _ in sel.select(0.001 if idle_spins > 1 else timeout):
                    if key.data is None:
                        drain(key.fileobj)  # type: ignore[arg-type]
                    else:
                        ready = True
                with self._cond:
                    if (pump.transport is not tr or pump.session is None
                            or self._parked(time.monotonic()) is not None):
                        continue
                    if pump.round(tr, ready, time.monotonic()):
                        break
        finally:
            sel.close()


def _readable(tr: Transport, timeout: float, spin_s: float = 0.0) -> bool:
    """Wait up to `timeout` s for the link to have bytes (or EOF) to read; the first `spin_s` of
    it polling without sleeping (lockstep: the answer is due within microseconds)."""
    try:
        poller = select.poll()
        poller.register(tr.fileno(), select.POLLIN)
        if spin_s > 0.0:
            poll, mono, yield_ = poller.poll, time.monotonic, os.sched_yield
            start = mono()
            end = start + min(spin_s, timeout)
            while True:
                if poll(0):
                    return True
                if mono() >= end:
                    break
                yield_()  # a runnable thread or process on this CPU goes first
            timeout = max(0.0, start + timeout - mono())
        return bool(poller.poll(timeout * 1000.0))
    except (LinkError, ValueError, OSError):
        return True  # closed under us: the read reports it
