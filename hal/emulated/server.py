"""The emulators' TCP servers (the UR controller's ports, the 2F-140's URCap socket): one listening socket per port,
one thread per connection, faults injected at the socket (connections dropped, a device that stops answering).

A :class:`Listener` owns a bound socket (bound by the caller, so that all of a
controller's ports are taken on one loopback address before any is served),
accepts connections and hands each to a :class:`Connection` subclass, which
reads the client's bytes in its own thread and answers through :meth:`Connection.send`.
"""

from __future__ import annotations

import logging
import socket
import struct
import threading
from collections.abc import Callable, Iterator

log = logging.getLogger(__name__)

#: Seconds a send may block on a client that does not read before its connection is dropped.
SEND_TIMEOUT = 1.0


class Connection:
    """One client of a :class:`Listener` (override :meth:`serve`: read with :meth:`recv`, answer with :meth:`send`).

    Args:
        sock: the accepted socket.
        peer: the client's (host, port).
        frozen: set while the controller does not answer: what a client sends is read and dropped, nothing is sent.
    """

    def __init__(self, sock: socket.socket, peer: tuple[str, int], frozen: threading.Event):
        self.sock, self.peer, self.frozen = sock, peer, frozen
        self.closed = threading.Event()
        self._send_lock = threading.Lock()
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        # a send blocks at most SEND_TIMEOUT (the kernel's timer: a Python timeout would bound the reader's recv too)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDTIMEO, struct.pack("ll", int(SEND_TIMEOUT), int(SEND_TIMEOUT % 1 * 1e6)))

    def serve(self) -> None:
        """Handle the client until it disconnects (run in the connection's thread)."""
        raise NotImplementedError

    def recv(self, size: int = 65536) -> bytes:
        """The client's next bytes; ``b""`` when it disconnected or the connection was dropped."""
        while not self.closed.is_set():
            try:
                data = self.sock.recv(size)
            except OSError:
                return b""
            if not data or not self.frozen.is_set():
                return data
            # frozen: the device reads nothing; what arrives meanwhile is lost
        return b""

    def lines(self, max_line: int | None = None) -> Iterator[str]:
        """The client's lines (without their newline, decoded, undecodable bytes replaced) until it disconnects, or
        until it has sent more than ``max_line`` bytes without a newline (a client that is not speaking the protocol)."""
        buffer = b""
        while data := self.recv():
            buffer += data
            if max_line is not None and b"\n" not in buffer and len(buffer) > max_line:
                return
            while b"\n" in buffer:
                line, buffer = buffer.split(b"\n", 1)
                yield line.decode(errors="replace")

    def send(self, data: bytes) -> bool:
        """Send to the client (nothing while frozen); False, and the connection dropped, when the client does not read."""
        if self.frozen.is_set() or self.closed.is_set():
            return False
        with self._send_lock:
            try:
                self.sock.sendall(data)
                return True
            except OSError as exc:
                log.warning("dropping client %s: a send failed (%s)", self.peer, exc)
                self.close()
                return False

    def close(self) -> None:
        """Drop the connection (the client sees it reset or closed); idempotent."""
        if self.closed.is_set():
            return
        self.closed.set()
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()


class Listener:
    """Accepts connections on a bound socket and serves each in a thread.

    Args:
        name: for logs and errors (``"RTDE"``, ``"dashboard"``...).
        sock: a bound, not yet listening, TCP socket.
        make: builds the connection handler of an accepted socket.
        frozen: the controller's "does not answer" flag, shared with every connection.
    """

    def __init__(self, name: str, sock: socket.socket, make: Callable[[socket.socket, tuple[str, int]], Connection],
                 frozen: threading.Event):
        self.name, self.sock, self.make, self.frozen = name, sock, make, frozen
        self.port = int(sock.getsockname()[1])
        self.connections: list[Connection] = []
        self.accepted = 0
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        self.sock.listen(8)
        self._thread = threading.Thread(target=self._accept, name=f"emulated-{self.name}-accept", daemon=True)
        self._thread.start()

    def live(self) -> list[Connection]:
        """The connections still open."""
        with self._lock:
            self.connections = [c for c in self.connections if not c.closed.is_set()]
            return list(self.connections)

    def drop(self) -> int:
        """Drop every open connection (a fault: the client must reconnect); how many were dropped."""
        dropped = self.live()
        for connection in dropped:
            connection.close()
        return len(dropped)

    def stop(self) -> None:
        """Stop accepting, drop every connection, join the threads."""
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()
        self.drop()
        if self._thread is not None:
            self._thread.join(2.0)

    def _accept(self) -> None:
        while True:
            try:
                sock, peer = self.sock.accept()
            except OSError:
                return  # the listening socket was closed: stop()
            connection = self.make(sock, peer)
            with self._lock:
                self.connections.append(connection)
                self.accepted += 1
            threading.Thread(target=self._serve, args=(connection,), name=f"emulated-{self.name}-{peer[1]}", daemon=True).start()

    def _serve(self, connection: Connection) -> None:
        try:
            connection.serve()
        except Exception:  # a handler's bug drops its client, never the controller
            log.exception("the emulated %s server failed serving %s", self.name, connection.peer)
        finally:
            connection.close()


def bind_ports(host: str, ports: tuple[int, ...]) -> list[socket.socket] | None:
    """Bind one TCP socket per port on ``host``; None (nothing left bound) if any port is taken."""
    bound: list[socket.socket] = []
    for port in ports:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # a port in TIME_WAIT from an earlier run is free
        try:
            sock.bind((host, port))
        except OSError:
            sock.close()
            for other in bound:
                other.close()
            return None
        bound.append(sock)
    return bound


def bind_free_loopback(ports: tuple[int, ...], first: int = 0) -> tuple[str, list[socket.socket]]:
    """A loopback address 127.0.x.y (all of 127.0.0.0/8 is loopback on Linux) on which every port is free, with the
    ports bound there; addresses are tried from the ``first``-th of the 127.0.100.1 ... 127.0.254.254 range on.

    Raises:
        OSError: no address in the range has all the ports free.
    """
    candidates = [f"127.0.{x}.{y}" for x in range(100, 255) for y in range(1, 255)]
    for k in range(len(candidates)):
        host = candidates[(first + k) % len(candidates)]
        bound = bind_ports(host, ports)
        if bound is not None:
            return host, bound
    raise OSError(f"no loopback address 127.0.100-254.x has the ports {', '.join(map(str, ports))} free")
