"""A small RFC 2217 server for the tests: one TCP client bridged to a serial port (here the
emulator's pty) through pyserial's own `serial.rfc2217.PortManager`, on 127.0.0.1."""

from __future__ import annotations

import socket
import threading

import serial
import serial.rfc2217


class PtyPort(serial.Serial):
    """A pty has no modem lines: report them as fixed instead of failing the ioctl."""

    cts = dsr = ri = cd = property(lambda self: False)  # type: ignore[assignment]

    def _update_rts_state(self) -> None:
        pass

    def _update_dtr_state(self) -> None:
        pass


class Rfc2217Server:
    """Accepts one connection; the baud the client sets (SET-BAUDRATE) is applied to the pty."""

    def __init__(self, device: str) -> None:
        self.device = device
        self.lsock = socket.socket()
        self.lsock.bind(("127.0.0.1", 0))
        self.lsock.listen(1)
        self.port = self.lsock.getsockname()[1]
        self.bauds: list[int] = []  # every baud the client asked for
        self._stop = threading.Event()
        self._conn: socket.socket | None = None
        self._thread = threading.Thread(target=self._serve, name="rfc2217-server", daemon=True)
        self._thread.start()

    @property
    def url(self) -> str:
        return f"rfc2217://127.0.0.1:{self.port}"

    def _serve(self) -> None:
        self.lsock.settimeout(10)
        try:
            conn, _ = self.lsock.accept()
        except OSError:
            return
        self._conn = conn
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        ser = PtyPort(self.device, timeout=0.02)
        server = self

        class Out:
            def write(self, data: bytes) -> None:
                conn.sendall(data)

        class Recorder(serial.rfc2217.PortManager):
            def _telnet_process_subnegotiation(self, suboption: bytes) -> None:
                super()._telnet_process_subnegotiation(suboption)
                if suboption[:2] == serial.rfc2217.COM_PORT_OPTION + serial.rfc2217.SET_BAUDRATE:
                    server.bauds.append(ser.baudrate)

        pm = Recorder(ser, Out())

        def to_client() -> None:
            while not self._stop.is_set():
                try:
                    data = ser.read(ser.in_waiting or 1)
                    if data:
                        conn.sendall(b"".join(pm.escape(data)))
                except OSError:
                    return

        pump = threading.Thread(target=to_client, name="rfc2217-to-client", daemon=True)
        pump.start()
        conn.settimeout(0.1)
        try:
            while not self._stop.is_set():
                try:
                    data = conn.recv(4096)
                except TimeoutError:
                    continue
                except OSError:
                    break
                if not data:
                    break
                ser.write(b"".join(pm.filter(data)))
        finally:
            self._stop.set()
            pump.join(1.0)  # it reads with a 20 ms timeout: the port is closed after it stopped
            conn.close()
            ser.close()

    def drop(self) -> None:
        """End the client's connection (the network went away)."""
        conn = self._conn
        if conn is not None:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def close(self) -> None:
        self._stop.set()
        self.drop()
        self._thread.join(2)
        self.lsock.close()
