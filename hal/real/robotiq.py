"""The Robotiq 2F-140 through its URCap's ASCII socket (TCP port 63352 on the robot's controller).

The URCap answers one line per request: ``SET VAR value [VAR value ...]``
is acknowledged with ``ack``; ``GET VAR`` is answered ``VAR value``.  The
variables this backend uses:

====  =====================================================================
ACT   activation request (1: activate)
GTO   go to the requested position (1: move)
POS   requested position to ``SET``, measured position to ``GET`` (0 open, 255 closed)
SPE   speed, 0 to 255
FOR   force, 0 to 255
STA   activation status (3: activated)
OBJ   object status: 0 moving, 1 stopped on an object while opening,
      2 stopped on an object while closing, 3 arrived at the requested position
FLT   fault code (0: none)
====  =====================================================================

Metres, metres per second and newtons map linearly onto 0-255 with the
2F-140's figures (:data:`~bt_grasp.specs.ROBOTIQ_2F140`): position 0 is the
full stroke open and :attr:`RobotiqCalibration.closed_position` the fingers
touching (the URCap's auto-calibration gives the real ends; pass them in).
A reply that does not come within the timeout, a reply that is not the
protocol's, and a dropped connection are a
:class:`~hal.interfaces.DeviceFault` of the ``gripper``; the connection is
then closed and opened again on the next request.

Nothing here is verified on a physical gripper: the tests speak the
protocol with a loopback server (``tests/test_robotiq.py``).
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from dataclasses import dataclass

from bt_grasp.specs import ROBOTIQ_2F140, Robotiq2F140Spec
from hal.interfaces import DeviceFault, Gripper, GripperStatus

#: The URCap's port on the robot's controller.
URCAP_PORT = 63352
#: Activation status once the gripper is activated.
ACTIVATED = 3
#: Seconds :meth:`Robotiq2F140.activate` waits for the activation, and between its status reads.
ACTIVATION_TIMEOUT, ACTIVATION_POLL = 10.0, 0.02
#: The object status (OBJ) values, by what the 2F-140 reports.
OBJ_MOVING, OBJ_STOPPED_OPENING, OBJ_STOPPED_CLOSING, OBJ_ARRIVED = 0, 1, 2, 3
_OBJECT_STATUS = {OBJ_MOVING: GripperStatus.MOVING, OBJ_STOPPED_OPENING: GripperStatus.OBJECT_DETECTED,
                  OBJ_STOPPED_CLOSING: GripperStatus.OBJECT_DETECTED, OBJ_ARRIVED: GripperStatus.ARRIVED}


@dataclass(frozen=True)
class RobotiqCalibration:
    """Register values at the ends of the stroke: ``open_position`` (full stroke) and ``closed_position`` (pads touching)."""

    open_position: int = 0
    closed_position: int = 255

    def __post_init__(self) -> None:
        if not 0 <= self.open_position < self.closed_position <= 255:
            raise ValueError(f"calibration needs 0 <= open < closed <= 255, got {self.open_position} and {self.closed_position}")

    def position_of(self, width: float, stroke: float = ROBOTIQ_2F140.stroke) -> int:
        """The position register for an opening in metres (0 ... ``stroke``)."""
        return int(round(self.closed_position - (self.closed_position - self.open_position) * width / stroke))

    def width_of(self, position: int, stroke: float = ROBOTIQ_2F140.stroke) -> float:
        """The opening in metres of a position register value (clamped to the stroke)."""
        fraction = (self.closed_position - position) / (self.closed_position - self.open_position)
        return stroke * min(max(fraction, 0.0), 1.0)


def register_of(value: float, lo: float, hi: float) -> int:
    """The 0-255 register of a speed (m/s) or force (N) in the gripper's range ``[lo, hi]``."""
    return int(round(255 * (value - lo) / (hi - lo)))


def value_of(register: int, lo: float, hi: float) -> float:
    """The speed (m/s) or force (N) a 0-255 register stands for in the range ``[lo, hi]`` (clamped to it)."""
    return lo + (hi - lo) * min(max(register, 0), 255) / 255


class URCapConnection:
    """One line-based session with the URCap (reconnecting after a failure).

    Args:
        host: the robot controller's address.
        port: the URCap's port.
        timeout: seconds to wait for a connection or a reply.
        connect: makes the socket (``socket.create_connection``; a seam for tests).
    """

    def __init__(self, host: str, port: int = URCAP_PORT, timeout: float = 1.0,
                 connect: Callable[..., socket.socket] = socket.create_connection):
        self.host, self.port, self.timeout, self._connect = host, port, float(timeout), connect
        self._sock: socket.socket | None = None
        self._buffer = b""

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
        self._sock, self._buffer = None, b""

    def request(self, line: str) -> str:
        """Send one request line and return the reply line (without its newline).

        Raises:
            DeviceFault: no connection, no reply within the timeout, or the connection dropped.
        """
        try:
            if self._sock is None:
                self._sock = self._connect((self.host, self.port), timeout=self.timeout)
                self._sock.settimeout(self.timeout)
            self._sock.sendall(line.encode("ascii") + b"\n")
            while b"\n" not in self._buffer:
                chunk = self._sock.recv(1024)
                if not chunk:
                    raise ConnectionError("the URCap closed the connection")
                self._buffer += chunk
                if len(self._buffer) > 4096:
                    raise ConnectionError("a reply longer than 4 KiB without a newline")
        except (OSError, ConnectionError) as exc:  # socket.timeout is an OSError
            self.close()
            raise DeviceFault("gripper", f"{self.host}:{self.port}: '{line}' got no reply ({type(exc).__name__}: {exc})") from None
        reply, _, self._buffer = self._buffer.partition(b"\n")
        return reply.decode("ascii", errors="replace").strip()

    def set(self, **values: int) -> None:
        """``SET VAR value ...``, expecting ``ack``."""
        line = "SET " + " ".join(f"{k} {int(v)}" for k, v in values.items())
        reply = self.request(line)
        if reply != "ack":
            self.close()
            raise DeviceFault("gripper", f"'{line}' was answered {reply!r}, not 'ack'")

    def get(self, var: str) -> int:
        """``GET VAR``, expecting ``VAR value``."""
        reply = self.request(f"GET {var}")
        name, _, value = reply.partition(" ")
        if name != var or not value.strip().lstrip("-").isdigit():
            self.close()
            raise DeviceFault("gripper", f"'GET {var}' was answered {reply!r}, not '{var} <integer>'")
        return int(value)


class Robotiq2F140(Gripper):
    """The HAL gripper over the URCap socket (see the module's description).

    Args:
        connection: the URCap session.
        spec: the gripper's figures (stroke, speed and force ranges).
        calibration: the register values at the ends of the stroke.
    """

    def __init__(self, connection: URCapConnection, spec: Robotiq2F140Spec = ROBOTIQ_2F140,
                 calibration: RobotiqCalibration = RobotiqCalibration()):
        self.connection, self.spec, self.calibration = connection, spec, calibration

    def close(self) -> None:
        """Close the URCap session (the fingers stay where they are)."""
        self.connection.close()

    def activate(self, timeout: float = ACTIVATION_TIMEOUT) -> None:
        """Activate the gripper (``SET ACT 1``) and wait until it reports activated (a 2F-140 opens and closes its
        fingers to find its ends first, which takes seconds).

        Raises:
            DeviceFault: it does not report activated within ``timeout`` seconds.
        """
        if self.connection.get("STA") == ACTIVATED:
            return
        self.connection.set(ACT=1)
        deadline = time.monotonic() + timeout
        while self.connection.get("STA") != ACTIVATED:
            if time.monotonic() > deadline:
                raise DeviceFault("gripper", f"not activated within {timeout:g} s of 'SET ACT 1'")
            time.sleep(ACTIVATION_POLL)

    # ---------------------------------------------------------------- units
    def position_of(self, width: float) -> int:
        """The position register for an opening in metres (0 ... stroke)."""
        return self.calibration.position_of(width, self.spec.stroke)

    def width_of(self, position: int) -> float:
        """The opening in metres of a position register value (clamped to the stroke)."""
        return self.calibration.width_of(position, self.spec.stroke)

    # ----------------------------------------------------------------- HAL
    def move(self, width: float, speed: float, force: float) -> None:
        s = self.spec
        s.check_command(width, speed, force)
        self.connection.set(POS=self.position_of(width), SPE=register_of(speed, s.speed_min, s.speed_max),
                            FOR=register_of(force, s.force_min, s.force_max), GTO=1)

    def width(self) -> float:
        return self.width_of(self.connection.get("POS"))

    def status(self) -> GripperStatus:
        try:
            if self.connection.get("FLT") != 0:
                return GripperStatus.FAULT
            return _OBJECT_STATUS.get(self.connection.get("OBJ"), GripperStatus.FAULT)
        except DeviceFault:
            return GripperStatus.FAULT
