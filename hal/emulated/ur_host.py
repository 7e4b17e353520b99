"""A simulated cell with an emulated UR controller, in a child process of its own (ur_rtde's clients stay in this one).

ur_rtde's bindings hold the GIL while they wait for the controller, so the
controller must not be served by threads of their process
(:mod:`hal.emulated.ur_controller`).  :class:`URControllerProcess` builds a
simulated cell (:func:`hal.sim.cell.make_sim_cell`) in a spawned child,
steps it on the wall clock (:class:`~hal.emulated.realtime.RealTimeWorld`),
serves :class:`~hal.emulated.ur_controller.EmulatedURController` on a free
loopback address, and forwards the faults and measurements over a pipe::

    with URControllerProcess(scene="tabletop", seed=0) as ur:
        arm = URArm.connect(ur.host, envelope, payload_mass, payload_cog)
        ...
        ur.protective_stop("a test"); ur.drop_connections(30004); ur.freeze(); ur.thaw()
        m = ur.measurements()          # servo receipts, tracking errors, safety events, refusals, pacing

The child ends with :meth:`URControllerProcess.stop` (or when this process ends: it is a daemon).
"""

from __future__ import annotations

import multiprocessing
import threading
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from hal.emulated.realtime import Overruns
from hal.emulated.ur_controller import SafetyEvent

#: Seconds the child may take to build its cell and bind its ports.
START_TIMEOUT = 120.0
#: Seconds one request to the child may take.
CALL_TIMEOUT = 30.0


@dataclass(frozen=True)
class URHostConfig:
    """What the child builds.

    Attributes:
        scene: a packaged scene name or a scene file (:func:`hal.sim.scene.load_scene`).
        seed: the scene's seed.
        target: a class that must be placed (or None).
        speed: simulated seconds per wall second.
        version: ``"CB3"`` or ``"e-Series"``.
        force_limit: contact force (N) beyond which the controller stops the arm.
        unlock_delay: simulated seconds after a protective stop before the dashboard may unlock it.
        host: the loopback address to bind, or None for a free one.
    """

    scene: str = "tabletop"
    seed: int = 0
    target: str | None = None
    speed: float = 1.0
    version: str = "CB3"
    force_limit: float = 150.0
    unlock_delay: float = 5.0
    host: str | None = None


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


class URControllerProcess:
    """A simulated cell and its emulated UR controller in a child process (see the module's description).

    Args:
        config: what to build; keyword arguments override its fields (``URControllerProcess(seed=3)``).
    """

    def __init__(self, config: URHostConfig | None = None, **overrides: Any):
        self.config = URHostConfig(**{**(config or URHostConfig()).__dict__, **overrides})
        self.host: str | None = None
        self._process: Any = None
        self._pipe: Connection | None = None
        self._lock = threading.Lock()

    def start(self) -> str:
        """Start the child; the loopback address its controller listens on.

        Raises:
            RuntimeError: the child could not build its cell or bind its ports (its reason in the message).
        """
        context = multiprocessing.get_context("spawn")
        parent, child = context.Pipe()
        self._process = context.Process(target=_child, args=(child, self.config), name="ur-controller", daemon=True)
        self._process.start()
        child.close()
        self._pipe = parent
        if not parent.poll(START_TIMEOUT):
            self.stop()
            raise RuntimeError(f"the emulated UR controller's process did not start within {START_TIMEOUT:g} s")
        status, value = parent.recv()
        if status != "ok":
            self.stop()
            raise RuntimeError(f"the emulated UR controller's process failed to start: {value}")
        self.host = str(value)
        return self.host

    def call(self, name: str, *args: Any) -> Any:
        """One request to the child: a fault method of its controller (``protective_stop``, ``drop_connections``...) or
        ``measurements`` / ``arm_joints``; its result.

        Raises:
            RuntimeError: the child is not running, does not answer, or the call raised there.
        """
        with self._lock:
            if self._pipe is None:
                raise RuntimeError("the emulated UR controller's process is not running")
            self._pipe.send((name, args))
            if not self._pipe.poll(CALL_TIMEOUT):
                raise RuntimeError(f"the emulated UR controller's process did not answer {name} within {CALL_TIMEOUT:g} s")
            status, value = self._pipe.recv()
        if status != "ok":
            raise RuntimeError(f"{name} failed in the emulated UR controller's process: {value}")
        return value

    # the faults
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

    def __enter__(self) -> "URControllerProcess":
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


#: Requests the child answers besides the controller's own fault methods.
_REQUESTS = ("measurements", "arm_joints")
_FAULTS = ("protective_stop", "emergency_stop", "release_emergency_stop", "drop_connections", "freeze", "thaw")


def _child(pipe: Connection, config: URHostConfig) -> None:
    """The child process: build, serve, answer requests until ``stop``."""
    from hal.emulated.realtime import RealTimeWorld
    from hal.emulated.ur_controller import CB3, E_SERIES, EmulatedURController
    from hal.sim.cell import make_sim_cell

    try:
        version = {"CB3": CB3, "e-Series": E_SERIES}[config.version]
        cell = make_sim_cell(config.scene, seed=config.seed, target=config.target)
        assert cell.world is not None
        realtime = RealTimeWorld(cell.world, speed=config.speed)
        controller = EmulatedURController(cell.arm, realtime, host=config.host, version=version, force_limit=config.force_limit,  # type: ignore[arg-type]
                                          unlock_delay=config.unlock_delay)
        controller.start()
        realtime.start()
    except Exception as exc:  # said to the parent, which raises it
        pipe.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    pipe.send(("ok", controller.host))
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
                if name == "measurements":
                    with realtime.lock:
                        value: Any = URMeasurements(list(controller.servo_receipts), list(controller.tracking_errors),
                                                    list(controller.safety_events), list(controller.refusals), realtime.overruns,
                                                    realtime.time, controller.cycles)
                elif name == "arm_joints":
                    with realtime.lock:
                        value = cell.arm.joint_positions()
                elif name in _FAULTS:
                    value = getattr(controller, name)(*args)
                else:
                    raise ValueError(f"unknown request {name!r}; known: {', '.join(_REQUESTS + _FAULTS)}")
                pipe.send(("ok", value))
            except Exception as exc:
                pipe.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        controller.stop()
        realtime.stop()
        cell.close()
