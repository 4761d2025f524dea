"""Endpoints for one emulated robot: a TCP listener or a pseudo-terminal, run by one thread.

The thread owns a selector over the endpoint's descriptors plus a wake-up socket, and a
timer for the SIP cadence (`RobotEmulator.next_deadline`). Every byte in and out passes
through a `Link` object, the hook for injected link faults (default: pass-through).
"""

from __future__ import annotations

import abc
import errno
import logging
import os
import select
import selectors
import socket
import threading
import time
import tty
from collections.abc import Callable

from .emulator import RobotEmulator

log = logging.getLogger(__name__)

RECV_SIZE = 65536
# ARIA gives up on a packet when no byte arrives for 100 ms (spec 1.5); we do the same, so a
# stray FA FB FF on a quiet line cannot hold back the next good packet.
INTER_BYTE_TIMEOUT_S = 0.1
MAX_SELECT_S = 0.05
# Lockstep, the emulator alone in its process: after answering a step, poll the socket without
# sleeping for up to this long before blocking in epoll. A client steps again within a few hundred
# microseconds; on a virtual machine whose idle CPUs halt (no guest halt-polling), a sleeping
# thread costs both sides a wake-up (an inter-processor interrupt) every cycle (docs/benchmarks.md).
LOCKSTEP_SPIN_S = 0.002
EPOLL_RES_S = 0.001  # the selector's timeout resolution
# Bytes we keep for a client that does not read: beyond this, the oldest are discarded (a
# serial line would have sent them into the void; the client resynchronises on FA FB).
MAX_OUT_TCP = 256 * 1024
MAX_OUT_PTY = 16 * 1024


class Link:
    """The byte path between an endpoint and its emulator. Subclass to inject faults.

    `inbound`/`outbound` may return fewer, other or no bytes; bytes held back (latency) are
    returned later by `due(now)`; `next_deadline()` tells the thread when to ask. `severed(now)`
    True makes the endpoint drop the connection. `down(now)` True is a crashed emulator: the
    endpoint closes its sockets and, once it turns False, listens again in the power-on state
    (sim_server/faults.py). `reset()` runs on every new connection.
    """

    def inbound(self, data: bytes, now: float) -> bytes:
        return data

    def outbound(self, data: bytes, now: float) -> bytes:
        return data

    def due(self, now: float) -> tuple[bytes, bytes]:
        """(inbound, outbound) bytes whose delay has elapsed."""
        return b"", b""

    def next_deadline(self) -> float | None:
        return None

    def severed(self, now: float) -> bool:
        return False

    def down(self, now: float) -> bool:
        return False

    def reset(self) -> None:
        pass


LinkFactory = Callable[[RobotEmulator], Link]


class Endpoint(abc.ABC):
    """Base: the descriptors, reading and writing of one robot's link (TCP or pty)."""

    kind = "?"

    def __init__(self, emu: RobotEmulator, link: Link) -> None:
        self.emu = emu
        self.link = link
        self.out = bytearray()
        self.max_out = MAX_OUT_TCP
        self.discarded_out = 0
        self.last_rx = 0.0  # real time of the last byte received
        self.last_packet_rx = 0.0  # real time of the last *valid* packet received

    @abc.abstractmethod
    def describe(self) -> dict:
        """Implemented by TcpEndpoint and PtyEndpoint."""

    @abc.abstractmethod
    def register(self, sel: selectors.BaseSelector) -> None:
        """Implemented by TcpEndpoint and PtyEndpoint."""

    @abc.abstractmethod
    def on_ready(self, sel: selectors.BaseSelector, key: selectors.SelectorKey, mask: int,
                 now: float) -> None:
        """Implemented by TcpEndpoint and PtyEndpoint."""

    def tick(self, sel: selectors.BaseSelector, now: float) -> None:  # noqa: B027 (optional hook)
        """Time-driven housekeeping (preemption, inter-byte timeout, fault hooks); none by default."""

    @abc.abstractmethod
    def flush(self, sel: selectors.BaseSelector) -> None:
        """Write what `out` holds, as far as the descriptor takes it. TcpEndpoint, PtyEndpoint."""

    @abc.abstractmethod
    def close(self) -> None:
        """Implemented by TcpEndpoint and PtyEndpoint."""

    # ---- shared helpers ------------------------------------------------------------------

    def _received(self, data: bytes, now: float) -> None:
        self.last_rx = now
        data = self.link.inbound(data, now)
        if data:
            self._deliver(data, now)

    def _deliver(self, data: bytes, now: float) -> None:
        before = self.emu.session.packets_received
        self.emu.feed(data, now)
        if self.emu.session.packets_received != before:
            self.last_packet_rx = now

    def _expire_partial(self, now: float) -> None:
        if self.emu.session.pending_bytes and now - self.last_rx >= INTER_BYTE_TIMEOUT_S:
            self.emu.expire_partial(now)

    def queue(self, data: bytes, now: float) -> None:
        data = self.link.outbound(data, now) if data else data
        if data:
            self.out += data
        if len(self.out) > self.max_out:
            cut = len(self.out) - self.max_out // 2
            del self.out[:cut]
            self.discarded_out += cut


class TcpEndpoint(Endpoint):
    """One listening socket; one client at a time; CLOSE or EOF frees it for the next."""

    kind = "tcp"

    def __init__(
        self,
        emu: RobotEmulator,
        link: Link,
        host: str,
        port: int,
        *,
        preempt_idle_s: float = 2.0,
        stale_s: float = 60.0,
    ) -> None:
        super().__init__(emu, link)
        self.preempt_idle_s = preempt_idle_s
        self.stale_s = stale_s
        self.lsock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
        try:
            self.lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.lsock.bind((host, port))
            self.lsock.listen(8)
            self.lsock.setblocking(False)
        except OSError:
            self.lsock.close()
            raise
        self.host = host
        self.port = self.lsock.getsockname()[1]
        self.client: socket.socket | None = None
        self.clients_served = 0
        self._sel: selectors.BaseSelector | None = None

    def describe(self) -> dict:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return {"robot": self.emu.robot_id, "tcp": f"{host}:{self.port}"}

    def register(self, sel: selectors.BaseSelector) -> None:
        self._sel = sel
        sel.register(self.lsock, selectors.EVENT_READ, "listen")

    def on_ready(self, sel, key, mask, now) -> None:
        if key.data == "listen":
            self._accept(sel, now)
            return
        if mask & selectors.EVENT_READ and self.client is not None:
            try:
                data = self.client.recv(RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                data = None
            except OSError:
                self._drop(sel, now, "recv error")
                return
            if data == b"":
                self._drop(sel, now, "EOF")
                return
            if data:
                self._received(data, now)
        if mask & selectors.EVENT_WRITE:
            self.flush(sel)

    def _accept(self, sel, now: float) -> None:
        try:
            conn, addr = self.lsock.accept()
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:
            log.warning("%s: accept failed: %s", self.emu.robot_id, exc)
            return
        if self.client is not None:
            self._drop(sel, now, "replaced by a new client")
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.client = conn
        self.clients_served += 1
        self.out.clear()
        self.link.reset()
        self.emu.begin_session(now)
        self.last_rx = self.last_packet_rx = now
        # One client at a time: further connections wait in the backlog until this one ends.
        sel.unregister(self.lsock)
        sel.register(conn, selectors.EVENT_READ, "client")
        log.info("%s: client %s connected", self.emu.robot_id, addr)

    def _drop(self, sel, now: float, why: str) -> None:
        conn, self.client = self.client, None
        if conn is None:
            return
        log.info("%s: client gone (%s)", self.emu.robot_id, why)
        try:
            sel.unregister(conn)
        except (KeyError, ValueError):
            pass
        try:
            conn.close()
        except OSError:
            pass
        self.out.clear()
        self.emu.end_session(now)
        sel.register(self.lsock, selectors.EVENT_READ, "listen")

    def queue(self, data: bytes, now: float) -> None:
        if self.client is None:
            return  # nobody to send to (e.g. the last SIP after a drop)
        super().queue(data, now)

    def flush(self, sel) -> None:
        conn = self.client
        if conn is None:
            return
        while self.out:
            try:
                n = conn.send(self.out)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self._drop(sel, time.monotonic(), "send error")
                return
            del self.out[:n]
        want = selectors.EVENT_READ | (selectors.EVENT_WRITE if self.out else 0)
        try:
            if sel.get_key(conn).events != want:
                sel.modify(conn, want, "client")
        except (KeyError, ValueError):
            pass

    def tick(self, sel, now: float) -> None:
        if self.link.down(now):
            self._crash(sel, now)
            return
        if self.lsock is None and not self._restart(sel, now):
            return
        if self.client is None:
            return
        if self.link.severed(now):
            self._drop(sel, now, "link fault")
            return
        if self.emu.session_over:
            # CLOSE ends the session. A stock ARIA client never closes its socket (capture
            # notes), so we close ours after sending what is queued.
            self.flush(sel)
            self._drop(sel, now, "CLOSE")
            return
        self._expire_partial(now)
        idle = now - self.last_packet_rx
        # A lockstep client may legitimately think for a long time between steps.
        if idle >= self.stale_s and not self.emu.clock.lockstep:
            self._drop(sel, now, f"no packet for {idle:.0f} s")
        elif idle >= self.preempt_idle_s and self._connection_waiting():
            # A silent (half-open, vanished) client must not lock the robot out forever.
            self._drop(sel, now, "idle, and another client is waiting")

    def _crash(self, sel, now: float) -> None:
        """Fault injection: the emulator dies; connections are refused until it restarts."""
        if self.lsock is None:
            return
        if self.client is not None:
            self._drop(sel, now, "emulator crash (fault)")
        try:
            sel.unregister(self.lsock)
        except (KeyError, ValueError):
            pass
        self.lsock.close()
        self.lsock = None  # type: ignore[assignment]

    def _restart(self, sel, now: float) -> bool:
        """After a crash: listen on the same port again, the robot in its power-on state."""
        lsock = socket.socket(socket.AF_INET6 if ":" in self.host else socket.AF_INET, socket.SOCK_STREAM)
        try:
            lsock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            lsock.bind((self.host, self.port))
            lsock.listen(8)
            lsock.setblocking(False)
        except OSError as exc:
            lsock.close()
            log.warning("%s: restart on port %d failed (%s); retrying", self.emu.robot_id, self.port, exc)
            return False
        self.lsock = lsock
        self.emu.power_on(now)
        sel.register(lsock, selectors.EVENT_READ, "listen")
        log.info("%s: restarted on %s:%d", self.emu.robot_id, self.host, self.port)
        return True

    def _connection_waiting(self) -> bool:
        try:
            r, _, _ = select.select([self.lsock], [], [], 0)
        except (OSError, ValueError):
            return False
        return bool(r)

    def close(self) -> None:
        for s in (self.client, self.lsock):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
        self.client = None


class PtyEndpoint(Endpoint):
    """A pseudo-terminal in raw mode; clients open the slave path like a serial port."""

    kind = "pty"

    def __init__(self, emu: RobotEmulator, link: Link) -> None:
        super().__init__(emu, link)
        self.max_out = MAX_OUT_PTY
        self.master, self.slave = os.openpty()
        try:
            # We hold the slave open ourselves, so the master never sees a hang-up when a
            # client closes the port, and settings survive between clients.
            tty.setraw(self.slave)
            os.set_blocking(self.master, False)
            self.path = os.ttyname(self.slave)
        except OSError:
            self.close()
            raise
        emu.begin_session(time.monotonic())

    def describe(self) -> dict:
        return {"robot": self.emu.robot_id, "pty": self.path}

    def register(self, sel) -> None:
        sel.register(self.master, selectors.EVENT_READ, "pty")

    def on_ready(self, sel, key, mask, now) -> None:
        if mask & selectors.EVENT_READ:
            try:
                data = os.read(self.master, RECV_SIZE)
            except (BlockingIOError, InterruptedError):
                data = b""
            except OSError as exc:
                if exc.errno != errno.EIO:  # EIO: no slave open (cannot happen while we hold it)
                    log.warning("%s: pty read: %s", self.emu.robot_id, exc)
                data = b""
            if data:
                self._received(data, now)
        if mask & selectors.EVENT_WRITE:
            self.flush(sel)

    def flush(self, sel) -> None:
        while self.out:
            try:
                n = os.write(self.master, self.out)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.out.clear()  # nothing listening; a serial line just loses the bytes
                break
            del self.out[:n]
        want = selectors.EVENT_READ | (selectors.EVENT_WRITE if self.out else 0)
        try:
            if sel.get_key(self.master).events != want:
                sel.modify(self.master, want, "pty")
        except (KeyError, ValueError):
            pass

    def tick(self, sel, now: float) -> None:
        # A crashed emulator is silent on a serial line (the link drops every byte); it comes
        # back in the power-on state.
        if self.link.down(now):
            self._down = True
            return
        if getattr(self, "_down", False):
            self._down = False
            self.out.clear()
            self.emu.power_on(now)
            self.emu.begin_session(now)
        # After CLOSE the emulator put the session back in WAIT itself (serial_line=True).
        self._expire_partial(now)

    def close(self) -> None:
        for fd in (getattr(self, "master", None), getattr(self, "slave", None)):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = None  # type: ignore[assignment]


class RobotThread(threading.Thread):
    """Runs one endpoint + emulator: select on I/O, poll the emulator when its timer is due."""

    def __init__(self, endpoint: Endpoint, spin_s: float = 0.0) -> None:
        super().__init__(name=f"emu-{endpoint.emu.robot_id}", daemon=True)
        self.endpoint = endpoint
        # > 0: in lockstep, wait for the client's next step by polling this long before sleeping.
        # Only for a thread that has its process to itself (it holds the GIL while it polls).
        self.spin_s = spin_s
        self._answered = False  # the last round sent something (a step's answer): poll next
        self._halt = threading.Event()
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self.errors = 0

    def stop(self) -> None:
        self._halt.set()
        try:
            self._wake_w.send(b"x")
        except OSError:
            pass

    def run(self) -> None:
        ep, emu = self.endpoint, self.endpoint.emu
        sel = selectors.DefaultSelector()
        sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        ep.register(sel)
        try:
            while not self._halt.is_set():
                now = time.monotonic()
                timeout = MAX_SELECT_S
                for dl in (emu.next_deadline(now), ep.link.next_deadline()):
                    if dl is not None:
                        timeout = min(timeout, max(0.0, dl - now))
                # epoll rounds its timeout up to whole milliseconds, which made every SIP leave
                # 0-1 ms late (patrolbot bench loop): wake up to 1 ms early, then sleep the rest.
                if 0.0 < timeout < EPOLL_RES_S:
                    time.sleep(timeout)
                    timeout = 0.0
                elif timeout < MAX_SELECT_S:
                    timeout -= EPOLL_RES_S
                events = None
                if (self._answered and self.spin_s > 0.0 and timeout > 0.0 and emu.clock.lockstep
                        and not ep.out):
                    events = self._spin(sel, min(timeout, self.spin_s))
                self._answered = False
                if not events:
                    events = sel.select(timeout)
                for key, mask in events:
                    if key.data == "wake":
                        try:
                            self._wake_r.recv(64)
                        except OSError:
                            pass
                        continue
                    self._guarded(ep.on_ready, sel, key, mask, time.monotonic())
                self._guarded(self._service, sel, time.monotonic())
        finally:
            sel.close()
            ep.close()
            self._wake_r.close()
            self._wake_w.close()

    @staticmethod
    def _spin(sel: selectors.BaseSelector, spin_s: float) -> list:
        """Poll `sel` without sleeping until something is ready or `spin_s` has passed."""
        end = time.monotonic() + spin_s
        select_, mono, yield_ = sel.select, time.monotonic, os.sched_yield
        while True:
            events = select_(0)
            if events or mono() >= end:
                return events
            yield_()  # a runnable thread or process on this CPU goes first

    def _service(self, sel, now: float) -> None:
        ep = self.endpoint
        din, dout = ep.link.due(now)
        if din:
            ep._deliver(din, now)
        out = ep.emu.poll(now)
        if out:
            ep.queue(out, now)
            self._answered = True
        if dout:
            ep.out += dout
        if ep.out:
            ep.flush(sel)
        ep.tick(sel, now)

    def _guarded(self, fn, *args) -> None:
        # The emulator must survive anything a client sends: log, drop the client, go on.
        try:
            fn(*args)
        except Exception:  # noqa: BLE001
            self.errors += 1
            log.exception("%s: internal error; dropping the client", self.endpoint.emu.robot_id)
            ep = self.endpoint
            try:
                if isinstance(ep, TcpEndpoint) and ep.client is not None:
                    ep._drop(args[0], time.monotonic(), "internal error")
                else:
                    ep.emu.begin_session(time.monotonic())
            except Exception:  # noqa: BLE001
                log.exception("recovery failed")
