"""An emulated Robotiq 2F-140 behind its URCap's ASCII socket, driving the simulated fingers.

:class:`EmulatedRobotiq` listens on a loopback address (the URCap's port 63352
by default; 0 picks a free one) and answers the requests
:mod:`hal.real.robotiq` sends, one reply line per request line, from several
clients at once:

* ``SET VAR value [VAR value ...]`` is answered ``ack``; ``GET VAR`` is
  answered ``VAR value``; anything else ``?`` (as the URCap does).
* The registers: ``ACT`` (activation request), ``GTO`` (go to the requested
  position), ``POS`` (requested position to ``SET``, measured to ``GET``),
  ``PRE`` (the requested position echoed), ``SPE`` and ``FOR`` (0-255 over the
  2F-140's speed and force ranges of :data:`~bt_grasp.specs.ROBOTIQ_2F140`),
  ``STA`` (0 reset, 1 activating, 3 activated), ``OBJ`` (0 moving, 1 stopped
  on an object while opening, 2 while closing, 3 arrived) and ``FLT`` (fault
  code).
* A ``GTO 1`` with the gripper activated starts the simulated fingers
  (:class:`~hal.sim.devices.SimGripper`) towards the requested opening at the
  requested speed and force; ``OBJ`` is the fingers' own state: they stalled
  on something before the requested width, or arrived.  Before activation a
  ``GTO 1`` moves nothing and ``FLT`` reads 7 (the activation bit must be set
  first), as on a 2F-140.
* Activation completes :data:`ACTIVATION_TIME` simulated seconds after
  ``SET ACT 1`` (the fingers do not sweep their stroke meanwhile, as a real
  one does to find its ends).

Faults at the protocol (:meth:`EmulatedRobotiq.inject`): ``drop`` closes every
open connection at once (the client's next request reconnects);
``no_response`` reads the requests and answers none (a URCap that hangs);
``stall`` holds the fingers where they are, ignores further motion and
reports :data:`FAULT_OVERCURRENT` (an overcurrent: the motor stalled);
``fault`` reports a given fault code and, as a faulted 2F-140, carries out
no motion (:data:`FAULT_NO_COMMUNICATION`: the gripper beneath the URCap
does not answer it).  :meth:`EmulatedRobotiq.clear` ends one, or all.

Everything that touches the world's pybullet client holds the lock of the
:class:`~hal.emulated.realtime.RealTimeWorld` stepping it.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass

from bt_grasp.specs import ROBOTIQ_2F140, Robotiq2F140Spec
from hal.interfaces import GripperStatus
from hal.real.robotiq import (
    ACTIVATED, OBJ_ARRIVED, OBJ_MOVING, OBJ_STOPPED_CLOSING, OBJ_STOPPED_OPENING, URCAP_PORT, RobotiqCalibration, value_of,
)
from hal.emulated.server import Connection, Listener
from hal.sim.devices import SimGripper

#: Simulated seconds from ``SET ACT 1`` to ``STA 3``.
ACTIVATION_TIME = 0.5
#: The 2F-140's fault codes the emulator reports: the activation bit must be set before a motion; no communication with
#: the gripper for at least 1 s (the URCap answers, the gripper beneath it does not); an overcurrent.
FAULT_NOT_ACTIVATED, FAULT_NO_COMMUNICATION, FAULT_OVERCURRENT = 7, 9, 14
#: The protocol faults :meth:`EmulatedRobotiq.inject` takes.
FAULT_KINDS = ("drop", "no_response", "stall", "fault")
#: The registers a client may ``SET``.
SETTABLE = ("ACT", "GTO", "POS", "SPE", "FOR")
#: A request line longer than this without a newline closes the connection (bytes).
MAX_LINE = 4096


@dataclass
class _Registers:
    act: int = 0
    gto: int = 0
    pre: int = 0
    spe: int = 255
    force: int = 255
    activated_at: float | None = None
    fault: int = 0


class EmulatedRobotiq:
    """The URCap's socket server over a simulated 2F-140 (see the module's description).

    Args:
        gripper: the simulated fingers.
        lock: held while touching the world (the :class:`~hal.emulated.realtime.RealTimeWorld`'s ``lock``).
        now: the world's simulated time, seconds (for the activation's duration).
        host: the loopback address to listen on.
        port: the port (the URCap's by default; 0: a free one, see :attr:`port`).
        calibration: the register values at the ends of this gripper's stroke.
        spec: the gripper's figures.
        sock: a socket already bound (to ``host`` and ``port``) to listen on instead.

    Raises:
        OSError: the address and port cannot be bound.
    """

    def __init__(self, gripper: SimGripper, lock: AbstractContextManager, now: Callable[[], float], host: str = "127.0.0.1",
                 port: int = URCAP_PORT, calibration: RobotiqCalibration = RobotiqCalibration(), spec: Robotiq2F140Spec = ROBOTIQ_2F140,
                 sock: socket.socket | None = None):
        self.gripper, self.lock, self.now, self.calibration, self.spec = gripper, lock, now, calibration, spec
        self._registers = _Registers()
        self._closing_now = False
        self._faults: dict[str, int] = {}
        self._state = threading.Lock()
        self._silent = threading.Event()  # no_response: requests read and dropped, none answered
        if sock is None:
            sock = socket.create_server((host, port))
        self.host, self.port = host, int(sock.getsockname()[1])
        self._listener = Listener("URCap", sock, lambda s, peer: _URCapClient(s, peer, self), self._silent)
        self._listener.start()

    # ------------------------------------------------------------ faults
    def inject(self, kind: str, code: int = FAULT_OVERCURRENT) -> None:
        """Start a protocol fault (:data:`FAULT_KINDS`); ``code`` is the fault code ``fault`` reports.

        Raises:
            ValueError: an unknown kind or a code outside 1 to 255.
        """
        if kind not in FAULT_KINDS:
            raise ValueError(f"unknown gripper protocol fault {kind!r} (known: {', '.join(FAULT_KINDS)})")
        if kind == "drop":
            self.drop_connections()
            return
        if kind == "fault" and not 0 < code <= 255:
            raise ValueError(f"a fault code is 1 to 255, got {code}")
        if kind == "stall":
            with self.lock:
                width = self.gripper.width()
                self.gripper.move(min(max(width, 0.0), self.spec.stroke), self.spec.speed_min, self.spec.force_max)
            code = FAULT_OVERCURRENT
        with self._state:
            self._faults[kind] = code
        if kind == "no_response":
            self._silent.set()

    def clear(self, kind: str | None = None) -> None:
        """End one fault (``kind``), or every one (the fault register reads 0 again, the fingers take commands)."""
        with self._state:
            if kind is None:
                self._faults.clear()
            else:
                self._faults.pop(kind, None)
            if "no_response" not in self._faults:
                self._silent.clear()

    def drop_connections(self) -> None:
        """Close every open client connection (the server keeps listening)."""
        self._listener.drop()

    # ------------------------------------------------------------ registers
    def _obj(self) -> int:
        status = self.gripper.status()
        if status is GripperStatus.MOVING:
            return OBJ_MOVING
        if status is GripperStatus.OBJECT_DETECTED:
            return OBJ_STOPPED_CLOSING if self._closing_now else OBJ_STOPPED_OPENING
        return OBJ_ARRIVED

    def _status(self) -> int:
        r = self._registers
        if r.activated_at is None:
            return 0
        return ACTIVATED if self.now() >= r.activated_at + ACTIVATION_TIME else 1

    def _get(self, name: str) -> int | None:
        r = self._registers
        with self.lock:
            if name == "POS":
                return self.calibration.position_of(self.gripper.width(), self.spec.stroke)
            values = {"ACT": r.act, "GTO": r.gto, "PRE": r.pre, "SPE": r.spe, "FOR": r.force, "STA": self._status(),
                      "OBJ": self._obj(), "FLT": max(self._faults.get("stall", 0), self._faults.get("fault", 0), r.fault)}
        return values.get(name)

    def _set(self, values: dict[str, int]) -> None:
        r = self._registers
        with self.lock:
            if values.get("ACT") == 1 and r.activated_at is None:
                r.activated_at = self.now()
            elif values.get("ACT") == 0:
                r.activated_at, r.fault = None, 0
            r.act = values.get("ACT", r.act)
            r.pre = min(max(values.get("POS", r.pre), 0), 255)
            r.spe = min(max(values.get("SPE", r.spe), 0), 255)
            r.force = min(max(values.get("FOR", r.force), 0), 255)
            r.gto = values.get("GTO", r.gto)
            if r.gto != 1 or "stall" in self._faults or "fault" in self._faults:
                return
            if self._status() != ACTIVATED:
                r.fault = FAULT_NOT_ACTIVATED
                return
            r.fault = 0
            s = self.spec
            width = self.calibration.width_of(r.pre, s.stroke)
            self._closing_now = width < self.gripper.width()
            self.gripper.move(width, value_of(r.spe, s.speed_min, s.speed_max), value_of(r.force, s.force_min, s.force_max))

    def answer(self, line: str) -> str:
        """The reply to one request line (no fault applied)."""
        words = line.split()
        if len(words) >= 3 and words[0] == "SET" and len(words) % 2 == 1:
            pairs = list(zip(words[1::2], words[2::2]))
            if all(name in SETTABLE and value.lstrip("-").isdigit() for name, value in pairs):
                self._set({name: int(value) for name, value in pairs})
                return "ack"
        if len(words) == 2 and words[0] == "GET":
            value = self._get(words[1])
            if value is not None:
                return f"{words[1]} {value}"
        return "?"

    def close(self) -> None:
        """Stop listening and close every connection."""
        self._listener.stop()


class _URCapClient(Connection):
    """One client of the URCap socket: a request a line, each answered with one line (none while silent)."""

    def __init__(self, sock: socket.socket, peer: tuple[str, int], gripper: EmulatedRobotiq):
        super().__init__(sock, peer, gripper._silent)
        self.gripper = gripper

    def serve(self) -> None:
        for line in self.lines(max_line=MAX_LINE):
            self.send(self.gripper.answer(line.strip()).encode("ascii", errors="replace") + b"\n")
