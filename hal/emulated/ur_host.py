"""The twin's host: a simulated cell with its emulated UR controller and 2F-140, in a child process of its own.

ur_rtde's bindings hold the GIL while they wait for the controller, so the
controller must not be served by threads of their process
(:mod:`hal.emulated.ur_controller`).  :class:`TwinHost` builds a simulated
cell (:func:`hal.sim.cell.make_sim_cell`) in a spawned child, steps it on the
wall clock (:class:`~hal.emulated.realtime.RealTimeWorld`), serves
:class:`~hal.emulated.ur_controller.EmulatedURController` on a free loopback
address and, when asked (``urcap``), the 2F-140's URCap socket
(:class:`~hal.emulated.robotiq.EmulatedRobotiq`, port 63352) on the same
address, and answers requests over a pipe::

    with TwinHost(scene="tabletop", seed=0, urcap=RobotiqCalibration()) as host:
        arm = URArm.connect(host.host, envelope, payload_mass, payload_cog)
        gripper = Robotiq2F140(URCapConnection(host.host, URCAP_PORT, 1.0))
        host.protective_stop("a test"); host.drop_connections(30004); host.freeze(); host.thaw()
        host.call("gripper.inject", "stall")             # the URCap emulator's faults
        state = host.call("world_state")                 # what the D435 emulator renders (hal.emulated.realsense)
        host.call("ground_truth.object_pose", "vase_0")  # the judge's ground truth (hal.sim.world.GroundTruth)
        m = host.measurements()                          # servo receipts, tracking errors, safety events, refusals, pacing
        host.call("still")                               # the world stops stepping (it stands still while judged)

The twin (:mod:`hal.emulated.twin`) is this host plus the D435's software
device, which must live in the process that reads it.  The child ends with
:meth:`TwinHost.stop` (or when this process ends: it is a daemon).
"""

from __future__ import annotations

import multiprocessing
import threading
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from bt_grasp.collision import Obstacle
from hal.emulated.realtime import Overruns
from hal.emulated.ur_controller import SafetyEvent
from hal.interfaces import Bins
from hal.real.robotiq import RobotiqCalibration

#: Seconds the child may take to build its cell and bind its ports.
START_TIMEOUT = 120.0
#: Seconds one request to the child may take.
CALL_TIMEOUT = 30.0
#: The controller's methods a request may call (``controller.NAME`` or the plain name): its faults.
CONTROLLER_REQUESTS = ("protective_stop", "emergency_stop", "release_emergency_stop", "drop_connections", "freeze", "thaw")
#: The URCap emulator's methods a request may call (``gripper.NAME``): its faults, and one request line answered.
GRIPPER_REQUESTS = ("inject", "clear", "drop_connections", "answer")
#: What else the child answers (``ground_truth.NAME``: any public method of :class:`hal.sim.world.GroundTruth`).
REQUESTS = ("measurements", "arm_joints", "world_state", "still", "stop")


@dataclass(frozen=True)
class TwinHostConfig:
    """What the child builds.

    Attributes:
        scene: a packaged scene name or a scene file (:func:`hal.sim.scene.load_scene`).
        seed: the scene's seed.
        target: a class that must be placed (or None).
        classes: the classes on the table (None: the scene's choice).
        speed: simulated seconds per wall second.
        version: ``"CB3"`` or ``"e-Series"``.
        force_limit: contact force (N) beyond which the controller stops the arm.
        unlock_delay: simulated seconds after a protective stop before the dashboard may unlock it.
        host: the loopback address to bind, or None for a free one.
        urcap: the 2F-140's calibration, to serve its URCap socket (port 63352) on the controller's address; None: no gripper.
    """

    scene: str = "tabletop"
    seed: int = 0
    target: str | None = None
    classes: tuple[str, ...] | None = None
    speed: float = 1.0
    version: str = "CB3"
    force_limit: float = 150.0
    unlock_delay: float = 5.0
    host: str | None = None
    urcap: RobotiqCalibration | None = None


@dataclass(frozen=True)
class TwinLayout:
    """What the child built, as the bt-grasp process needs it (the geometry a real cell's file would give).

    Attributes:
        host: the loopback address the emulators listen on.
        home: the home joints, rad.
        observe: the observation joints, rad.
        bins: the bins (drop points in the base frame, m).
        obstacles: the fixed obstacles (base frame, m).
        scene: the scene's spec (the judge reads its success rule).
        classes: the classes of the world's objects, in the world's order (a copy of the cell is built from them).
    """

    host: str
    home: np.ndarray
    observe: np.ndarray
    bins: Bins
    obstacles: list[Obstacle]
    scene: Any
    classes: tuple[str, ...]


@dataclass(frozen=True)
class URMeasurements:
    """What the controller measured (wall times from ``time.monotonic()``, the same clock in every process).

    Attributes:
        servo_receipts: the wall time each servoJ data package was received.
        tracking_errors: per controller cycle while servoing, the largest |commanded - measured| joint, rad.
        safety_events: each protective or emergency stop.
        refusals: what the controller refused (URScript it does not run, commands it does not implement).
        overruns: how well the world kept to the wall clock.
        sim_time: the world's simulated time, s.
        cycles: controller cycles run.
    """

    servo_receipts: list[float] = field(default_factory=list)
    tracking_errors: list[float] = field(default_factory=list)
    safety_events: list[SafetyEvent] = field(default_factory=list)
    refusals: list[str] = field(default_factory=list)
    overruns: Overruns = Overruns()
    sim_time: float = 0.0
    cycles: int = 0


class TwinHost:
    """A simulated cell, its emulated UR controller and (``urcap``) 2F-140 in a child process (see the module's description).

    Args:
        config: what to build; keyword arguments override its fields (``TwinHost(seed=3)``).
    """

    def __init__(self, config: TwinHostConfig | None = None, **overrides: Any):
        self.config = TwinHostConfig(**{**(config or TwinHostConfig()).__dict__, **overrides})
        self.host: str | None = None
        self.layout: TwinLayout | None = None
        """What the child built (set by :meth:`start`)."""
        self._process: Any = None
        self._pipe: Connection | None = None
        self._lock = threading.Lock()

    def start(self) -> TwinLayout:
        """Start the child; what it built (its :attr:`TwinLayout.host` is also :attr:`host`).

        Raises:
            RuntimeError: the child could not build its cell or bind its ports (its reason in the message).
        """
        context = multiprocessing.get_context("spawn")
        parent, child = context.Pipe()
        self._process = context.Process(target=_child, args=(child, self.config), name="twin-host", daemon=True)
        self._process.start()
        child.close()
        self._pipe = parent
        if not parent.poll(START_TIMEOUT):
            self.stop()
            raise RuntimeError(f"the twin's host process did not start within {START_TIMEOUT:g} s")
        try:
            status, value = parent.recv()
        except EOFError:
            status, value = "error", "it exited"
        if status != "ok":
            self.stop()
            raise RuntimeError(f"the twin's host process failed to start: {value}")
        self.layout = value
        self.host = value.host
        return value

    def call(self, name: str, *args: Any) -> Any:
        """One request to the child (the module's description: ``controller.NAME`` or a fault's plain name,
        ``gripper.NAME``, ``ground_truth.NAME``, or one of :data:`REQUESTS`); its result.

        Raises:
            RuntimeError: the child is not running, does not answer, or the call raised there.
        """
        with self._lock:
            if self._pipe is None:
                raise RuntimeError("the twin's host process is not running")
            try:
                self._pipe.send((name, args))
                if not self._pipe.poll(CALL_TIMEOUT):
                    raise RuntimeError(f"the twin's host process did not answer {name} within {CALL_TIMEOUT:g} s")
                status, value = self._pipe.recv()
            except (EOFError, OSError) as exc:
                raise RuntimeError(f"the twin's host process is gone ({name}: {type(exc).__name__})") from None
        if status != "ok":
            raise RuntimeError(f"{name} failed in the twin's host process: {value}")
        return value

    # the controller's faults
    def protective_stop(self, reason: str) -> None:
        self.call("protective_stop", reason)

    def emergency_stop(self) -> None:
        self.call("emergency_stop")

    def release_emergency_stop(self) -> None:
        self.call("release_emergency_stop")

    def drop_connections(self, port: int | None = None) -> int:
        return int(self.call("drop_connections", port))

    def freeze(self) -> None:
        self.call("freeze")

    def thaw(self) -> None:
        self.call("thaw")

    # what the child knows
    def measurements(self) -> URMeasurements:
        return self.call("measurements")

    def arm_joints(self) -> np.ndarray:
        """The simulated arm's joints now, rad (ground truth, for tests and benches)."""
        return np.asarray(self.call("arm_joints"))

    def stop(self) -> None:
        """End the child (idempotent)."""
        with self._lock:
            pipe, self._pipe = self._pipe, None
        if pipe is not None:
            try:
                pipe.send(("stop", ()))
                pipe.poll(10.0)
            except (OSError, EOFError):
                pass
            pipe.close()
        if self._process is not None:
            self._process.join(10.0)
            if self._process.is_alive():
                self._process.terminate()
                self._process.join(5.0)
            self._process = None

    def __enter__(self) -> "TwinHost":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


class Remote:
    """An object of the twin's host seen from this process: ``remote.NAME(*args)`` is the request ``PREFIX.NAME``
    (``Remote(host, "gripper").inject("stall")``)."""

    def __init__(self, host: TwinHost, prefix: str):
        self._host, self._prefix = host, prefix

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        return lambda *args: self._host.call(f"{self._prefix}.{name}", *args)


def _child(pipe: Connection, config: TwinHostConfig) -> None:
    """The child process: build, serve, answer requests until ``stop``."""
    from hal.emulated.realsense import world_state
    from hal.emulated.realtime import RealTimeWorld
    from hal.emulated.robotiq import EmulatedRobotiq
    from hal.emulated.ur_controller import CB3, E_SERIES, EmulatedURController
    from hal.real.robotiq import URCAP_PORT
    from hal.sim.cell import make_sim_cell

    controller = gripper = None
    try:
        version = {"CB3": CB3, "e-Series": E_SERIES}[config.version]
        cell = make_sim_cell(config.scene, classes=list(config.classes) if config.classes else None, target=config.target, seed=config.seed)
        world = cell.world
        assert world is not None and cell.ground_truth is not None
        realtime = RealTimeWorld(world, speed=config.speed)
        controller = EmulatedURController(cell.arm, realtime, host=config.host, version=version, force_limit=config.force_limit,  # type: ignore[arg-type]
                                          unlock_delay=config.unlock_delay)
        controller.start()
        assert controller.host is not None
        if config.urcap is not None:
            gripper = EmulatedRobotiq(cell.gripper, realtime.lock, lambda: world.time, controller.host, URCAP_PORT,  # type: ignore[arg-type]
                                      calibration=config.urcap)
        realtime.start()
        layout = TwinLayout(controller.host, cell.home.copy(), np.asarray(cell.observe_joints).copy(), cell.bins, list(cell.obstacles),
                            cell.scene, tuple(o.cls for o in world.objects))
    except Exception as exc:  # said to the parent, which raises it
        if gripper is not None:
            gripper.close()
        if controller is not None:
            controller.stop()
        pipe.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    pipe.send(("ok", layout))
    targets = {"controller": (controller, CONTROLLER_REQUESTS), "gripper": (gripper, GRIPPER_REQUESTS)}
    try:
        while True:
            try:
                name, args = pipe.recv()
            except EOFError:
                return  # the parent went away
            if name == "stop":
                pipe.send(("ok", None))
                return
            try:
                owner, _, method = name.rpartition(".")
                if name == "measurements":
                    with realtime.lock:
                        value: Any = URMeasurements(list(controller.servo_receipts), list(controller.tracking_errors),
                                                    list(controller.safety_events), list(controller.refusals), realtime.overruns,
                                                    realtime.time, controller.cycles)
                elif name == "arm_joints":
                    with realtime.lock:
                        value = cell.arm.joint_positions()
                elif name == "world_state":
                    with realtime.lock:
                        value = world_state(world)
                elif name == "still":
                    value = realtime.stop()
                elif owner == "ground_truth" and not method.startswith("_") and callable(getattr(cell.ground_truth, method, None)):
                    with realtime.lock:
                        value = getattr(cell.ground_truth, method)(*args)
                elif owner in targets and method in targets[owner][1] and targets[owner][0] is not None:
                    value = getattr(targets[owner][0], method)(*args)
                elif not owner and name in CONTROLLER_REQUESTS:
                    value = getattr(controller, name)(*args)
                else:
                    raise ValueError(f"unknown request {name!r}; known: {', '.join(REQUESTS + CONTROLLER_REQUESTS)}, "
                                     f"gripper.{{{', '.join(GRIPPER_REQUESTS)}}} (with urcap), ground_truth.METHOD")
                pipe.send(("ok", value))
            except Exception as exc:
                pipe.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        if gripper is not None:
            gripper.close()
        controller.stop()
        realtime.stop()
        cell.close()
