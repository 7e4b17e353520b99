"""An emulated UR controller (CB3, PolyScope 3.15.7) backed by the simulated arm, spoken to over UR's own protocols.

Public API (the twin cell and the tests use only this)::

    rt = RealTimeWorld(cell.world)                      # hal.emulated.realtime: steps the world on the wall clock
    ur = EmulatedURController(cell.arm, rt)             # host=None: a free loopback address 127.0.x.y is chosen
    ur.start(); rt.start()
    arm = URArm.connect(ur.host, envelope, mass, cog)   # hal.real.ur5 over ur_rtde, unchanged
    ...
    ur.stop(); rt.stop()

**Run it in another process than ur_rtde's clients.**  ur_rtde 1.6.5's Python bindings hold the GIL in their
constructors and in every command that waits for the controller (``setTcp``, ``servoStop``...), so a
controller served by threads of the client's own process never answers them: a deadlock.
:class:`hal.emulated.ur_host.TwinHost` runs a simulated cell with this controller in a child
process and forwards the faults and measurements below to it.

* ``EmulatedURController(arm, realtime, host=None, version=CB3, force_limit=150.0, unlock_delay=UR5.protective_stop_unlock,
  tracking_limit=PROTECTIVE_STOP_ERROR, powered=True)``: ``arm`` is the cell's
  :class:`~hal.sim.devices.SimArm`; ``realtime`` the :class:`~hal.emulated.realtime.RealTimeWorld`
  stepping its world (the caller starts and stops it; its ``lock`` is the controller's lock).
  ``host``: a loopback address to bind (its ports must be free), or None to pick one.
  ``version``: :data:`CB3` (125 Hz, our backend's target) or :data:`E_SERIES` (500 Hz, PolyScope 5.11).
* ``start()`` binds RTDE (30004), the dashboard (29999) and the script interfaces (30001-30003) on ``host``
  and starts serving; ``stop()`` closes them (idempotent).  ``host`` and ``ports`` say where it listens.
* Faults: ``drop_connections(port=None)`` closes every client connection on that port (all ports: None) and
  returns how many; clients must reconnect (ur_rtde does).  ``freeze()`` / ``thaw()``: the controller stops
  answering (no data packages, no replies, inputs lost; connections stay open; the arm holds its last target).
  ``protective_stop(reason)``: a protective stop as contact would cause; ``emergency_stop()`` /
  ``release_emergency_stop()``.  Contact causes protective stops by itself (below).
* Measurements: ``servo_receipts`` (wall ``time.monotonic()`` of each servoJ package as received),
  ``tracking_errors`` (per controller cycle while servoing: max |commanded - measured| joint, rad),
  ``safety_events`` (each protective or emergency stop: :class:`SafetyEvent`), ``refusals`` (what the emulator
  refused: URScript it does not execute, commands it does not implement), ``dashboard_log``.

What it models: the controller's robot mode (power off, idle, running: the dashboard's power on, brake
release), safety mode (normal, protective stop, robot emergency stop) and the runtime state of the one
program it runs, ur_rtde's control script (:mod:`hal.emulated.ur_script`).  ``servoJ`` moves the commanded
joints linearly from the previous target to the new one over the command's time, which the arm's joint
motors track (:meth:`~hal.sim.devices.SimArm.track`); the look-ahead time and the gain are accepted and
not modelled.

**The emulator's lag is never the robot's.**  The controller's clock is the simulated one, and on a busy
machine it falls behind the wall clock the client streams on (the physics re-anchors, a controller cycle
comes late, the RTDE thread reads several packages at once).  So every servoJ *package* received is one
target (:meth:`take_servo_packages`: none is lost when several arrive within one of the emulator's
cycles, none is repeated when a cycle has none), every target is played out in order at its own pace in
simulated time (targets that arrive while the simulation is behind wait in the queue, with no bound:
skipping them made the commanded joints jump and read as a protective stop), and the client's
``servoStop``/``stopJ`` takes effect after the targets sent before it (:meth:`stop_streamed`).  What the
client's stream itself does still counts as on a real controller: a target that jumps from the one before
(a client that fell behind and samples its path on the clock) is commanded over its 8 ms, the arm cannot
follow, and the tracking error stops it; a client that is merely late leaves the arm holding its last
target until the next arrives.  A protective stop is caused by the simulated
arm: a commanded-to-measured joint error beyond ``tracking_limit`` (the arm is blocked), or contact of a
robot link with anything but the arm itself beyond ``force_limit`` newtons (summed normal force per link
and body; the fingers' contacts with objects are the grasp and never count).  A stop ends the program, holds
the arm where it stands, and is cleared by the dashboard's ``unlock protective stop`` no earlier than
``unlock_delay`` simulated seconds after it (5 s, as the controller).  RTDE's outputs report the measured
joints and the TCP pose from the controller's kinematics (:class:`~bt_grasp.kinematics.UR5Kinematics` of
the measured joints and the TCP set by ``setTcp``), the contact wrench at the TCP, gravity in the flange
frame as the tool accelerometer; electrical and thermal quantities (voltages 48 V, temperatures 35 C,
currents 0 A) are nominal constants: the simulation has no motor electrics.  See docs/emulator.md.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p
from scipy.spatial.transform import Rotation

from bt_grasp.kinematics import UR5Kinematics
from bt_grasp.specs import UR5
from hal.emulated import ur_dashboard, ur_rtde_server, ur_script
from hal.emulated.realtime import RealTimeWorld
from hal.emulated.server import Connection, Listener, bind_free_loopback, bind_ports
from hal.real.ur5 import pose_from_vector, vector_from_pose
from hal.sim.devices import PROTECTIVE_STOP_ERROR, SimArm

log = logging.getLogger(__name__)

#: RTDE robot modes (the guide's), by number.
ROBOT_MODES = {-1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING", 3: "POWER_OFF", 4: "POWER_ON",
               5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING", 8: "UPDATING_FIRMWARE"}
POWER_OFF, IDLE, RUNNING = 3, 5, 7
#: RTDE safety modes, by number.
SAFETY_MODES = {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY", 5: "SAFEGUARD_STOP",
                6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP", 8: "VIOLATION", 9: "FAULT"}
NORMAL, PROTECTIVE_STOP, ROBOT_EMERGENCY_STOP = 1, 3, 7
#: RTDE runtime states.
STOPPED, PLAYING, PAUSED = 1, 2, 4
#: safety_status_bits of each safety mode (bit 10: stopped due to safety).
SAFETY_STATUS_BITS = {1: 1 << 0, 2: 1 << 1, 3: (1 << 2) | (1 << 10), 4: 1 << 3, 5: (1 << 4) | (1 << 10),
                      6: (1 << 5) | (1 << 7) | (1 << 10), 7: (1 << 6) | (1 << 7) | (1 << 10), 8: (1 << 8) | (1 << 10),
                      9: (1 << 9) | (1 << 10)}
#: Joint modes reported for each robot mode (running, idle, power off).
JOINT_MODES = {RUNNING: 253, IDLE: 255, POWER_OFF: 239}
#: The deceleration with which the arm stops when its program ends (rad/s^2, per joint).
PROGRAM_END_DECELERATION = 4.0
#: Gravity, m/s^2 (the tool accelerometer reads it in the flange frame).
GRAVITY = 9.81


@dataclass(frozen=True)
class ControllerVersion:
    """What a controller says of itself: RTDE's (major, minor, bugfix, build), the dashboard's version line, its cycle rate (Hz)."""

    name: str
    rtde: tuple[int, int, int, int]
    polyscope: str
    rate: float

    @property
    def major(self) -> int:
        return self.rtde[0]


#: A CB3 controller at PolyScope 3.15.7: 125 Hz (what hal/real/ur5.py targets).
CB3 = ControllerVersion("CB3", (3, 15, 7, 106331), "URSoftware 3.15.7.106331 (Sep 24 2021)", 125.0)
#: An e-Series controller at PolyScope 5.11.1: 500 Hz (remote control is always on: not modelled).
E_SERIES = ControllerVersion("e-Series", (5, 11, 1, 108318), "URSoftware 5.11.1.108318 (Nov 12 2021)", 500.0)


@dataclass(frozen=True)
class SafetyEvent:
    """A protective or emergency stop: the safety mode it entered, why, the simulated and the wall (monotonic) time."""

    mode: int
    reason: str
    sim_time: float
    wall_time: float


class EmulatedURController:
    """An emulated UR controller over a simulated arm (see the module's description for the API and the model).

    Raises:
        ValueError: a limit or delay that is not a positive number.
    """

    def __init__(self, arm: SimArm, realtime: RealTimeWorld, host: str | None = None, version: ControllerVersion = CB3,
                 force_limit: float = 150.0, unlock_delay: float = UR5.protective_stop_unlock, tracking_limit: float = PROTECTIVE_STOP_ERROR,
                 powered: bool = True):
        for name, value in (("force_limit", force_limit), ("tracking_limit", tracking_limit)):
            if not value > 0.0:
                raise ValueError(f"{name} must be positive; got {value}")
        if not unlock_delay >= 0.0:
            raise ValueError(f"unlock_delay must be a number of seconds >= 0; got {unlock_delay}")
        if realtime.world is not arm.world:
            raise ValueError("the real-time world must step the arm's own world")
        self.arm, self.realtime, self.world = arm, realtime, arm.world
        self.version = version
        self.force_limit, self.unlock_delay, self.tracking_limit = float(force_limit), float(unlock_delay), float(tracking_limit)
        self.requested_host = host
        self.host: str | None = None
        """The loopback address the controller listens on (after :meth:`start`)."""
        self.ports: dict[str, int] = {}
        self.lock = realtime.lock
        self.frozen = threading.Event()
        """Set while the controller does not answer (:meth:`freeze`)."""
        self.kinematics = UR5Kinematics()
        # controller state (under self.lock)
        self.robot_mode = RUNNING if powered else POWER_OFF
        self.safety_mode = NORMAL
        self.runtime_state = STOPPED
        self.program_name: str | None = None
        self.script: ur_script.ControlScript | None = None
        self.teach_mode = False
        self.tcp = [0.0] * 6
        self.payload_mass, self.payload_cog = 0.0, [0.0, 0.0, 0.0]
        self.speed_fraction = 1.0
        self.digital_outputs = 0
        self._inputs: dict[str, Any] = {}
        self._claims: dict[str, Connection] = {}
        self._out_int: dict[int, int] = {}
        self._out_double: dict[int, float] = {}
        self._stopped_at = -math.inf
        q = arm.joint_positions()
        self._target = q.copy()            # the commanded joints now, rad
        self._target_velocity = np.zeros(6)
        self._servo: tuple[np.ndarray, np.ndarray, float, float] | None = None    # from, to, start (sim s), duration
        self._servo_queue: deque[tuple[np.ndarray | None, float]] = deque()        # targets not yet started, their times; None: a stop
        self._servo_packages: deque[dict[str, Any]] = deque()                      # servoJ packages the script has not taken
        self._stopping: tuple[np.ndarray, np.ndarray, float, float] | None = None  # from, velocity, deceleration, start
        self._servoing = False
        self._previous_tcp: tuple[float, np.ndarray] | None = None
        # measurements
        self.servo_receipts: list[float] = []
        self.tracking_errors: list[float] = []
        self.safety_events: list[SafetyEvent] = []
        self.refusals: list[str] = []
        self.dashboard_log: list[str] = []
        self.cycles = 0
        # servers
        self._listeners: list[Listener] = []
        self._rtde: Listener | None = None
        self._cycle_thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._robot_links = {index: name for name, index in self.world.link_index.items()}
        self._finger_links = set(self.world.finger_joints)
        self._tool_links = {self.world.link_index[n] for n in ("tool0", "gripper_base", "camera_link") if n in self.world.link_index} | self._finger_links

    # ================================================================ serving
    def start(self) -> None:
        """Bind the five ports on ``host`` (or a free loopback address) and serve them.

        Raises:
            OSError: ``host``'s ports are taken (or, with no host, no loopback address has them free).
            RuntimeError: already started.
        """
        if self._listeners:
            raise RuntimeError(f"the emulated UR controller already listens on {self.host}")
        ports = (ur_rtde_server.PORT, ur_dashboard.PORT, *ur_script.PORTS)
        if self.requested_host is None:
            self.host, socks = bind_free_loopback(ports, first=(threading.get_native_id() * 7) % 1000)
        else:
            bound = bind_ports(self.requested_host, ports)
            if bound is None:
                raise OSError(f"the UR controller's ports {', '.join(map(str, ports))} are not all free on {self.requested_host}")
            self.host, socks = self.requested_host, bound
        rtde_sock, dashboard_sock, *script_socks = socks
        self._rtde = Listener("RTDE", rtde_sock, lambda s, peer: ur_rtde_server.RTDEConnection(s, peer, self), self.frozen)
        self._listeners = [self._rtde, Listener("dashboard", dashboard_sock, lambda s, peer: ur_dashboard.DashboardConnection(s, peer, self),
                                                self.frozen)]
        for port, sock in zip(ur_script.PORTS, script_socks):
            self._listeners.append(Listener(f"script-{port}", sock,
                                            lambda s, peer, port=port: ur_script.ScriptConnection(s, peer, self, port), self.frozen))
        self.ports = {listener.name: listener.port for listener in self._listeners}
        with self.lock:
            self.world.controllers.append(self._physics)
        self._stop.clear()
        for listener in self._listeners:
            listener.start()
        self._cycle_thread = threading.Thread(target=self._cycles, name="ur-controller-cycle", daemon=True)
        self._cycle_thread.start()
        log.info("emulated UR %s controller listening on %s", self.version.name, self.host)

    def stop(self) -> None:
        """Stop serving: close every port and connection, stop the controller's cycle (idempotent)."""
        self._stop.set()
        if self._cycle_thread is not None:
            self._cycle_thread.join(2.0)
            self._cycle_thread = None
        for listener in self._listeners:
            listener.stop()
        self._listeners, self._rtde = [], None
        with self.lock:
            if self._physics in self.world.controllers:
                self.world.controllers.remove(self._physics)

    def __enter__(self) -> "EmulatedURController":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ================================================================ faults
    def drop_connections(self, port: int | None = None) -> int:
        """Close every client connection on ``port`` (every port: None); how many were closed.

        Raises:
            ValueError: the controller does not listen on ``port``.
        """
        chosen = [listener for listener in self._listeners if port is None or listener.port == port]
        if port is not None and not chosen:
            raise ValueError(f"the emulated UR controller listens on {sorted(self.ports.values())}, not on {port}")
        return sum(listener.drop() for listener in chosen)

    def freeze(self) -> None:
        """The controller stops answering: no data packages, no dashboard replies, inputs and scripts are lost."""
        self.frozen.set()

    def thaw(self) -> None:
        """The controller answers again."""
        self.frozen.clear()

    def protective_stop(self, reason: str) -> None:
        """Enter a protective stop (as contact would): the program ends, the arm holds where it stands."""
        with self.lock:
            if self.safety_mode == NORMAL:
                self._safety_stop(PROTECTIVE_STOP, reason)

    def emergency_stop(self) -> None:
        """A robot emergency stop (the pendant's button): the program ends, the arm powers off."""
        with self.lock:
            self._safety_stop(ROBOT_EMERGENCY_STOP, "robot emergency stop")
            self.robot_mode = POWER_OFF

    def release_emergency_stop(self) -> None:
        """Release the emergency stop button: safety is normal again; the arm stays powered off until ``power on``."""
        with self.lock:
            if self.safety_mode == ROBOT_EMERGENCY_STOP:
                self.safety_mode = NORMAL

    # ================================================================ RTDE's side
    def claim_input(self, name: str, owner: Connection) -> bool:
        """Reserve an input variable for one RTDE client (False: another live client writes it: ``IN_USE``)."""
        with self.lock:
            holder = self._claims.get(name)
            if holder is not None and holder is not owner and not holder.closed.is_set():
                return False
            self._claims[name] = owner
            return True

    def release_inputs(self, owner: Connection) -> None:
        """A client went away: its input variables are free."""
        with self.lock:
            self._claims = {n: o for n, o in self._claims.items() if o is not owner}

    def apply_inputs(self, values: dict[str, Any]) -> None:
        """A data package's inputs, applied as received."""
        received = time.monotonic()
        with self.lock:
            offset = self.script.offset if self.script is not None else 0
            self._inputs.update(values)
            if values.get(f"input_int_register_{offset}") == 11:
                self.servo_receipts.append(received)
                if self.runtime_state == PLAYING:
                    self._servo_packages.append(dict(self._inputs))
            if int(values.get("speed_slider_mask", 0)) & 1:
                self.speed_fraction = min(max(float(values.get("speed_slider_new_fraction", 1.0)), 0.0), 1.0)
            mask = int(values.get("standard_digital_output_mask", 0))
            if mask:
                self.digital_outputs = (self.digital_outputs & ~mask) | (int(values.get("standard_digital_output", 0)) & mask)

    def input_value(self, name: str) -> Any:
        """An input variable's last value (0 if never written)."""
        return self._inputs.get(name, 0)

    def take_servo_packages(self) -> list[dict[str, Any]]:
        """The servoJ packages received since the last call, in order, each the input registers as that package left them.

        The script takes every one (:meth:`servo_joints` for each), however many arrived in one controller cycle: a
        controller cycle of the emulator that came late (a loaded machine) loses no target the client sent.
        """
        packages = list(self._servo_packages)
        self._servo_packages.clear()
        return packages

    def write_output_int(self, register: int, value: int) -> None:
        self._out_int[register] = int(value)

    def write_output_double(self, register: int, value: float) -> None:
        self._out_double[register] = float(value)

    # ================================================================ the script ports
    def receive_program(self, program: ur_script.Program) -> None:
        """A program arrived on a script port: ur_rtde's control script starts; anything else is refused."""
        if not program.is_rtde_control:
            self.refuse_script(f"program '{program.name}' on port {program.port}: the emulator executes no URScript but "
                               "ur_rtde's control script")
            return
        with self.lock:
            if self.robot_mode != RUNNING or self.safety_mode != NORMAL:
                self.refuse_script(f"cannot start '{program.name}': robot mode {self.robot_mode_name()}, safety mode {self.safety_mode_name()}")
                return
            self._end_program()
            self.script = ur_script.ControlScript(self, program.register_offset())
            self.program_name, self.runtime_state = program.name, PLAYING
        log.info("ur_rtde's control script started (register offset %d)", program.register_offset())

    def refuse_script(self, what: str) -> None:
        """Record (and log) something the emulator refused."""
        log.warning("emulated UR controller: refused %s", what)
        self.refusals.append(what)

    # ================================================================ the control script's commands
    def servo_joints(self, q: list[float], duration: float, lookahead_time: float, gain: float) -> None:
        """servoJ: the commanded joints move to ``q`` (rad) over ``duration`` seconds once they reached the targets before.

        Every target the client sent is played out, in order, at its own pace, in simulated time: none is skipped
        when the simulation has fallen behind the wall clock (the targets that arrived meanwhile wait in the queue),
        so the emulator's own lag never makes the commanded joints jump.  A target that arrives after the one before
        has ended starts from where that one ended (the arm held there: the client was late).  The look-ahead time
        and the gain are accepted and not modelled.
        """
        if not self._motion_enabled():
            return
        now = self.world.time
        if self._servo is None:
            self._servo = (self._commanded(now)[0], self._commanded(now)[0], now, 0.0)
        self._servo_queue.append((np.asarray(q, dtype=np.float64), max(float(duration), 1.0 / self.version.rate)))
        self._stopping, self._servoing = None, True

    def stop_streamed(self, deceleration: float) -> None:
        """The client's servoStop / stopJ: it takes effect after the targets the client sent before it.

        While those are still being played out (always for a moment; for longer when the simulation has fallen behind
        the wall clock), the stop waits behind them in the queue, and the arm rests where the last of them ends, as
        a controller that kept up with the client would have it; with none left, :meth:`stop_motion` at once.
        """
        if self._servo is not None and (self._servo_queue or self.world.time < self._servo[2] + self._servo[3]):
            self._servo_queue.append((None, 0.0))
        else:
            self.stop_motion(deceleration)

    def stop_motion(self, deceleration: float) -> None:
        """Decelerate every joint at ``deceleration`` rad/s^2 from the commanded motion to rest, now (the program's end, a
        pause; the client's stops: :meth:`stop_streamed`)."""
        now = self.world.time
        q, v = self._commanded(now)
        self._stopping = (q, v, max(float(deceleration), 1e-3), now)
        self._servo, self._servoing = None, False
        self._servo_queue.clear()

    def set_payload(self, mass: float, cog: list[float]) -> bool:
        """set_payload: False (the script stops with a runtime error) for a mass beyond the arm's payload."""
        if not 0.0 <= mass <= UR5.payload:
            self.refuse_script(f"set_payload({mass} kg): beyond the UR5's {UR5.payload} kg payload (a runtime error of the script)")
            return False
        self.payload_mass = float(mass)
        if any(cog):
            self.payload_cog = [float(c) for c in cog]
        return True

    def set_tcp(self, tcp: list[float]) -> None:
        """set_tcp: the TCP in the flange frame, a pose vector [x, y, z, rx, ry, rz] (m, rad)."""
        self.tcp = [float(c) for c in tcp]

    def set_teach_mode(self, on: bool) -> None:
        """teach_mode / end_teach_mode (recorded; nobody pushes a simulated arm by hand: it holds where it is)."""
        self.teach_mode = bool(on)

    # ================================================================ the dashboard's commands
    def log_dashboard(self, command: str) -> None:
        self.dashboard_log.append(command)

    def power_on(self) -> bool:
        with self.lock:
            if self.safety_mode in (ROBOT_EMERGENCY_STOP, 6):
                return False
            if self.robot_mode == POWER_OFF:
                self.robot_mode = IDLE
            return True

    def power_off(self) -> None:
        with self.lock:
            self._end_program()
            self._hold_here()
            self.robot_mode = POWER_OFF

    def brake_release(self) -> bool:
        with self.lock:
            if self.robot_mode == IDLE:
                self._hold_here()
                self.robot_mode = RUNNING
            return self.robot_mode == RUNNING

    def unlock_protective_stop(self) -> str:
        """The dashboard's answer to ``unlock protective stop`` (and its effect)."""
        with self.lock:
            if self.safety_mode == PROTECTIVE_STOP:
                if self.world.time - self._stopped_at < self.unlock_delay:
                    return ("Cannot unlock protective stop until 5s after occurrence. Always inspect cause of protective "
                            "stop before unlocking")
                self._hold_here()
                self.safety_mode = NORMAL
            return "Protective stop releasing"

    def restart_safety(self) -> None:
        """``restart safety``: clears a violation or fault (not a pressed emergency stop); the arm powers off."""
        with self.lock:
            if self.safety_mode in (8, 9):
                self.safety_mode = NORMAL
            self.power_off()

    def stop_program(self) -> bool:
        with self.lock:
            if self.robot_mode not in (IDLE, RUNNING):
                return False
            self._end_program()
            return True

    def pause_program(self) -> bool:
        with self.lock:
            if self.runtime_state != PLAYING:
                return False
            self.runtime_state = PAUSED
            self.stop_motion(PROGRAM_END_DECELERATION)
            return True

    def resume_program(self) -> bool:
        with self.lock:
            if self.runtime_state != PAUSED or self.safety_mode != NORMAL or self.robot_mode != RUNNING:
                return False
            self.runtime_state = PLAYING
            return True

    @property
    def program_running(self) -> bool:
        return self.runtime_state == PLAYING

    def robot_mode_name(self) -> str:
        return ROBOT_MODES.get(self.robot_mode, str(self.robot_mode))

    def safety_mode_name(self) -> str:
        return SAFETY_MODES.get(self.safety_mode, str(self.safety_mode))

    def program_state_name(self) -> str:
        return {PLAYING: "PLAYING", PAUSED: "PAUSED"}.get(self.runtime_state, "STOPPED")

    # ================================================================ internals
    def _motion_enabled(self) -> bool:
        return self.robot_mode == RUNNING and self.safety_mode == NORMAL and self.runtime_state == PLAYING

    def _end_program(self) -> None:
        """The program ends (stopScript, a stop, a runtime error): the arm decelerates to rest."""
        if self.runtime_state != STOPPED or self.script is not None:
            self.stop_motion(PROGRAM_END_DECELERATION)
        self.script, self.runtime_state, self.program_name = None, STOPPED, None
        self._out_int.clear()
        self._servo_packages.clear()

    def _hold_here(self) -> None:
        """Command the joints where they are measured (after a stop: nothing pushes on)."""
        q = self.arm.joint_positions()
        self._target, self._target_velocity = q, np.zeros(6)
        self._servo, self._stopping, self._servoing = None, None, False
        self._servo_queue.clear()
        self._servo_packages.clear()
        self.arm.track(q, np.zeros(6))

    def _safety_stop(self, mode: int, reason: str) -> None:
        self.safety_mode, self._stopped_at = mode, self.world.time
        self.safety_events.append(SafetyEvent(mode, reason, self.world.time, time.monotonic()))
        self._end_program()
        self._hold_here()
        log.info("emulated UR controller: %s (%s) at t = %.3f s", SAFETY_MODES[mode], reason, self.world.time)

    def _commanded(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The commanded joints and velocities at simulated time ``t``."""
        if self._stopping is not None:
            q0, v0, a, t0 = self._stopping
            dt = np.minimum(t - t0, np.abs(v0) / a)
            return q0 + v0 * dt - 0.5 * a * np.sign(v0) * dt**2, v0 - a * np.sign(v0) * dt
        if self._servo is not None:
            start, end, t0, duration = self._servo
            while t >= t0 + duration and self._servo_queue:  # the next target: from where this one ended
                q, d = self._servo_queue.popleft()
                if q is None:  # the client's stop, after the targets before it: the arm rests where they ended
                    start, t0, duration = end, t0 + duration, 0.0
                    self._servoing = bool(self._servo_queue)
                    continue
                start, end, t0, duration = end, q, (t0 + duration if t0 + duration >= t - d else t), d
            self._servo = (start, end, t0, duration)
            s = min(max((t - t0) / duration, 0.0), 1.0) if duration > 0.0 else 1.0
            return start + s * (end - start), (end - start) / duration if s < 1.0 else np.zeros(6)
        return self._target, np.zeros(6)

    def _physics(self, t: float) -> None:
        """Every physics step (a world controller, after the arm's): drive the motors, watch for a protective stop."""
        with self.lock:
            if self.safety_mode != NORMAL or self.robot_mode != RUNNING:
                return
            if self._servo is not None or self._stopping is not None:
                q, v = self._commanded(t)
                self._target, self._target_velocity = q, v
                self.arm.track(q, v)
                error = float(np.abs(self.arm.joint_positions() - q).max())
                if error > self.tracking_limit:
                    touching = self._strongest_contact()
                    self._safety_stop(PROTECTIVE_STOP, f"tracking error {error:.3f} rad beyond {self.tracking_limit:.3f} rad: the arm is "
                                                       f"blocked{f' (contact: {touching[0]})' if touching else ''}")
                    return
            contact = self._contact()
            if contact is not None:
                self._safety_stop(PROTECTIVE_STOP, contact)

    def _body_name(self, body: int) -> str:
        w = self.world
        for name, b in w.furniture.items():
            if b == body:
                return name
        for obj in w.objects:
            if obj.body == body:
                return obj.name
        return p.getBodyInfo(body, physicsClientId=w.client)[1].decode() or f"body {body}"

    def _strongest_contact(self) -> tuple[str, float] | None:
        """The robot link pressing hardest on something (a description and its summed normal force, N), or None.

        The arm's own links and the fingers' contacts with objects (the grasp) do not count."""
        w = self.world
        objects = {o.body for o in w.objects}
        forces: dict[tuple[int, int], float] = {}
        for c in p.getContactPoints(bodyA=w.robot, physicsClientId=w.client):
            other, link = c[2], c[3]
            if other == w.robot or (link in self._finger_links and other in objects):
                continue
            forces[(link, other)] = forces.get((link, other), 0.0) + c[9]
        if not forces:
            return None
        (link, other), force = max(forces.items(), key=lambda kv: kv[1])
        return f"{self._robot_links.get(link, f'link {link}')} against {self._body_name(other)} with {force:.0f} N", force

    def _contact(self) -> str | None:
        """Why contact stops the arm now (a robot link pressing on something beyond the force limit), or None."""
        strongest = self._strongest_contact()
        if strongest is None or strongest[1] <= self.force_limit:
            return None
        return f"contact: {strongest[0]} (limit {self.force_limit:.0f} N)"

    # ---------------------------------------------------------------- the controller's cycle
    def _cycles(self) -> None:
        period = 1.0 / self.version.rate
        anchor, k = time.monotonic(), 0
        while not self._stop.is_set():
            deadline = anchor + k * period
            now = time.monotonic()
            if now < deadline:
                time.sleep(deadline - now)
            elif now - deadline > 0.1:  # fell far behind (a loaded machine): start the schedule again
                anchor, k = now, 0
            k += 1
            if self.frozen.is_set():
                continue
            started = time.perf_counter()
            with self.lock:
                self._run_script()
                values = self._sample()
            values["actual_execution_time"] = 1e3 * (time.perf_counter() - started)
            self.cycles += 1
            if self._rtde is not None:
                for connection in self._rtde.live():
                    assert isinstance(connection, ur_rtde_server.RTDEConnection)
                    connection.publish(self.cycles, self._value_of(values))

    def _run_script(self) -> None:
        if self.script is None or self.runtime_state != PLAYING:
            return
        if not self.script.cycle():
            self._end_program()

    def _value_of(self, values: dict[str, Any]) -> Callable[[str], Any]:
        """``value(name)``: an output's value in this cycle (``values``, then the registers, copied now)."""
        out_int, out_double, inputs = dict(self._out_int), dict(self._out_double), dict(self._inputs)

        def value(name: str) -> Any:
            if name in values:
                return values[name]
            if name.startswith("output_int_register_"):
                return out_int.get(int(name.rsplit("_", 1)[1]), 0)
            if name.startswith("output_double_register_"):
                return out_double.get(int(name.rsplit("_", 1)[1]), 0.0)
            if name.startswith(("input_int_register_", "input_double_register_")):
                return inputs.get(name, 0)
            return 0  # the bit registers: neither the script nor the emulator uses them

        return value

    def _sample(self) -> dict[str, Any]:
        """The controller's outputs now (under the lock)."""
        w = self.world
        states = p.getJointStates(w.robot, w.arm_joints, physicsClientId=w.client)
        q = np.array([s[0] for s in states])
        qd = np.array([s[1] for s in states])
        torque = [float(s[3]) for s in states]
        T_tool0_tcp = pose_from_vector(self.tcp)
        T_base_tool0 = self.kinematics.fk_tool0(q)
        T_base_tcp = T_base_tool0 @ T_tool0_tcp
        now = w.time
        tcp_speed = [0.0] * 6
        if self._previous_tcp is not None and now > self._previous_tcp[0]:
            dt, T_prev = now - self._previous_tcp[0], self._previous_tcp[1]
            linear = (T_base_tcp[:3, 3] - T_prev[:3, 3]) / dt
            angular = Rotation.from_matrix(T_base_tcp[:3, :3] @ T_prev[:3, :3].T).as_rotvec() / dt
            tcp_speed = [*map(float, linear), *map(float, angular)]
        self._previous_tcp = (now, T_base_tcp)
        force = self._tcp_wrench(T_base_tcp[:3, 3])
        target_q, target_qd = self._commanded(now) if self._motion_enabled() else (self._target, np.zeros(6))
        elbow = p.getLinkState(w.robot, w.link_index["link_3"], computeLinkVelocity=1, physicsClientId=w.client)
        if self._servoing:
            self.tracking_errors.append(float(np.abs(np.asarray(target_q) - q).max()))
        program_bit = 2 if self.runtime_state == PLAYING else 0
        power_bit = 1 if self.robot_mode in (4, IDLE, 6, RUNNING) else 0
        return {
            "timestamp": now, "target_q": [*map(float, target_q)], "target_qd": [*map(float, target_qd)], "target_qdd": [0.0] * 6,
            "target_current": [0.0] * 6, "target_moment": torque, "actual_q": [*map(float, q)], "actual_qd": [*map(float, qd)],
            "actual_current": [0.0] * 6, "joint_control_output": [0.0] * 6, "actual_TCP_pose": vector_from_pose(T_base_tcp),
            "actual_TCP_speed": tcp_speed, "actual_TCP_force": force,
            "target_TCP_pose": vector_from_pose(self.kinematics.fk_tool0(np.asarray(target_q)) @ T_tool0_tcp),
            "target_TCP_speed": tcp_speed, "actual_digital_input_bits": 0, "joint_temperatures": [35.0] * 6,
            "robot_mode": self.robot_mode, "joint_mode": [JOINT_MODES.get(self.robot_mode, 239)] * 6,
            "safety_mode": self.safety_mode, "safety_status": self.safety_mode,
            "actual_tool_accelerometer": [*map(float, T_base_tool0[:3, :3].T @ np.array([0.0, 0.0, GRAVITY]))],
            "speed_scaling": self.speed_fraction if self.runtime_state == PLAYING else 0.0,
            "target_speed_fraction": self.speed_fraction, "actual_momentum": 0.0, "actual_main_voltage": 48.0,
            "actual_robot_voltage": 48.0 if power_bit else 0.0, "actual_robot_current": 0.0, "actual_joint_voltage": [48.0 * power_bit] * 6,
            "actual_digital_output_bits": self.digital_outputs, "runtime_state": self.runtime_state,
            "elbow_position": [*map(float, elbow[4])], "elbow_velocity": [*map(float, elbow[6])],
            "robot_status_bits": power_bit | program_bit, "safety_status_bits": SAFETY_STATUS_BITS.get(self.safety_mode, 0),
            "analog_io_types": 0, "standard_analog_input0": 0.0, "standard_analog_input1": 0.0, "standard_analog_output0": 0.0,
            "standard_analog_output1": 0.0, "io_current": 0.0, "tool_mode": 0, "tool_analog_input_types": 0,
            "tool_analog_input0": 0.0, "tool_analog_input1": 0.0, "tool_output_voltage": 24, "tool_output_current": 0.0,
            "tool_temperature": 35.0, "tcp_force_scalar": float(np.linalg.norm(force[:3])), "payload": self.payload_mass,
            "payload_cog": list(self.payload_cog), "payload_inertia": [0.0] * 6, "script_control_line": 0, "ft_raw_wrench": force,
        }

    def _tcp_wrench(self, p_tcp: np.ndarray) -> list[float]:
        """The contact force on the tool (N) and its moment about the TCP (N m), in the base frame."""
        w = self.world
        total, moment = np.zeros(3), np.zeros(3)
        for c in p.getContactPoints(bodyA=w.robot, physicsClientId=w.client):
            if c[3] in self._tool_links and c[2] != w.robot:
                f = np.array(c[7]) * c[9]  # the normal on B points towards A: the force on the tool
                total += f
                moment += np.cross(np.array(c[5]) - p_tcp, f)
        return [*map(float, total), *map(float, moment)]
