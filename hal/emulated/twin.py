"""The twin cell: the real backends of :mod:`hal.real`, pointed at emulators backed by one simulated cell in real time.

:class:`Twin` builds a simulated cell (:func:`hal.sim.cell.make_sim_cell`:
the cell file's ``twin.scene`` and ``twin.seed``, the run's target placed
first), steps it on the wall clock (:class:`~hal.emulated.realtime.RealTimeWorld`)
and starts the emulators of its devices on one free loopback address:

* the 2F-140's URCap socket (:class:`~hal.emulated.robotiq.EmulatedRobotiq`,
  port 63352) driving the simulated fingers;
* the D435 (:class:`~hal.emulated.realsense.EmulatedD435`), a librealsense
  software device streaming the simulated camera's frames.

:func:`connect_twin` then opens the cell as :func:`hal.real.cell.connect_cell`
opens a real one: :class:`~hal.real.robotiq.Robotiq2F140` over the URCap
socket (activated), :class:`~hal.real.realsense.RealSenseD435` on the
software device, on a :class:`~bt_grasp.clock.WallClock`, with the scene's
geometry (home and observation joints, bins, obstacles, the simulated cell's
workspace) in place of a real file's.

The arm: the emulated UR controller (:mod:`hal.emulated`, RTDE, dashboard
and script ports) is not part of the twin yet; until it is, the twin's arm
is the simulated arm itself (:class:`TwinArm`, the world's lock held around
each call), so a twin run exercises the real gripper and camera paths and
the simulated arm's.

What only the simulator knows (the objects' poses: did the target reach its
bin) is :attr:`TwinCell.twin`'s, for the judge of a run (``bt-grasp run``'s
last line, the scenario runner); nothing a tree's leaves use reads it.

Faults at the protocol (:mod:`hal.emulated.protocol_faults`): ``connect_twin(...,
faults=schedule)`` has the emulators carry out a fault schedule on the cell's
clock (``bt-grasp scenario ... --cell hal/real/twin_cell.yaml``).  The
emulators a schedule may name are :meth:`Twin.emulator`'s.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_grasp.clock import WallClock
from bt_grasp.motion import JointTrajectory, MotionLimits, SafetyEnvelope
from hal.emulated.realsense import CellCopy, EmulatedD435
from hal.emulated.protocol_faults import ProtocolFaults
from hal.emulated.realtime import RealTimeWorld
from hal.emulated.robotiq import EmulatedRobotiq
from hal.emulated.ur_server import bind_free_loopback
from hal.faults import FaultSpec
from hal.interfaces import Arm, DeviceFault, MotionStatus
from hal.real.cell import CellConfig, RealCell, assemble_cell
from hal.real.realsense import RealSenseD435
from hal.real.robotiq import URCAP_PORT, Robotiq2F140, URCapConnection
from hal.sim.cell import SimCell, make_sim_cell
from hal.sim.objects import default_objects


class Twin:
    """One simulated cell in real time and the emulators of its devices (see the module's description).

    Args:
        config: a twin cell file (its ``twin`` settings, the camera's serial and rate, the gripper's calibration).
        target: the class the scene places first.
        classes: the classes on the table (default: the scene's choice).

    Raises:
        DeviceFault: an emulator cannot start (no free loopback address, the renderer process).
    """

    def __init__(self, config: CellConfig, target: str | None = None, classes: list[str] | None = None):
        settings = config.twin
        if settings is None:
            raise ValueError(f"'{config.file}' is not a twin cell file (no 'twin' key)")
        self.settings = settings
        self.sim: SimCell = make_sim_cell(settings.scene, default_objects(), classes=classes, target=target, seed=settings.seed)
        """The simulated cell: its ground truth is the judge's, never the tree's."""
        world = self.sim.world
        assert world is not None
        self.realtime = RealTimeWorld(world, settings.speed)
        self.gripper: EmulatedRobotiq | None = None
        self.camera: EmulatedD435 | None = None
        self.controller: Any = None
        """The emulated UR controller the arm's backend talks to (None while the arm is :class:`TwinArm`)."""
        self.faults: ProtocolFaults | None = None
        """The fault schedule the emulators carry out (:func:`connect_twin`'s ``faults``)."""
        try:
            self.host, sockets = bind_free_loopback((URCAP_PORT,))
            self.gripper = EmulatedRobotiq(self.sim.gripper, self.realtime.lock, lambda: world.time, self.host,  # type: ignore[arg-type]
                                           calibration=config.gripper.calibration, sock=sockets[0])
            camera = config.camera.settings
            copy = CellCopy(settings.scene, "default", tuple(o.cls for o in world.objects), settings.seed)
            self.camera = EmulatedD435(world, self.realtime.lock, copy, camera.serial or "000000000000", camera.fps)
        except (OSError, RuntimeError) as exc:
            self.close()
            raise DeviceFault("camera" if self.gripper is not None else "gripper", f"the twin's emulator did not start: {exc}") from None
        self.realtime.start()

    def emulator(self, name: str) -> Any:
        """The emulator a protocol fault names (``gripper``, ``camera``, ``controller``), or None where the twin has none."""
        return {"gripper": self.gripper, "camera": self.camera, "controller": self.controller}.get(name)

    def close(self) -> None:
        """Stop the fault schedule, the emulators and the world (idempotent)."""
        if self.faults is not None:
            self.faults.close()
        for emulator in (self.camera, self.gripper):
            if emulator is not None:
                emulator.close()
        self.camera = self.gripper = None
        self.realtime.stop()
        self.sim.close()


class TwinArm(Arm):
    """The simulated arm, each call made with the real-time world's lock held (the twin's arm until its UR controller
    is emulated)."""

    def __init__(self, twin: Twin):
        self.twin, self.inner = twin, twin.sim.arm
        self.envelope: SafetyEnvelope = self.inner.envelope

    def _locked(self, name: str, *args: Any) -> Any:
        with self.twin.realtime.lock:
            return getattr(self.inner, name)(*args)

    def joint_positions(self) -> np.ndarray:
        return self._locked("joint_positions")

    def tool0_pose(self) -> np.ndarray:
        return self._locked("tool0_pose")

    def execute(self, trajectory: JointTrajectory) -> None:
        self._locked("execute", trajectory)

    def status(self) -> MotionStatus:
        return self._locked("status")

    def stop(self) -> None:
        self._locked("stop")

    def reset(self) -> None:
        self._locked("reset")

    def close(self) -> None:
        """Stop any motion."""
        self.stop()


class LockedProxy:
    """An object of the simulated cell (its ground truth) whose methods are called with the real-time world's lock held,
    for a judge that reads it while the twin runs."""

    def __init__(self, inner: Any, lock: Any):
        self._inner, self._lock = inner, lock

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._inner, name)
        if not callable(value):
            return value

        def locked(*args: Any, **kwargs: Any) -> Any:
            with self._lock:
                return value(*args, **kwargs)

        return locked


@dataclass
class TwinCell(RealCell):
    """A real cell whose devices are emulated (:func:`connect_twin`); closing it stops the twin too."""

    twin: Twin | None = None
    """The simulated cell and the emulators: for the judge of a run and for protocol faults, never the tree."""

    def close(self) -> None:
        try:
            super().close()
        finally:
            if self.twin is not None:
                self.twin.close()


def twin_config(config: CellConfig, twin: Twin) -> CellConfig:
    """The cell file with the twin's geometry: the simulated cell's workspace, home and observation joints, bins and obstacles."""
    sim, envelope = twin.sim, SafetyEnvelope()
    return dataclasses.replace(config, workspace_lo=envelope.workspace_lo, workspace_hi=envelope.workspace_hi, home=sim.home.copy(),
                               observe=np.asarray(sim.observe_joints).copy(), bins=sim.bins, obstacles=list(sim.obstacles))


def twin_of(cell_file: str, scene: str, seed: int, target: str | None = None, classes: list[str] | None = None,
            faults: Sequence[FaultSpec] = ()) -> TwinCell:
    """The twin of a twin cell file on another scene and seed (a scenario's, a bench attempt's), at the file's speed and
    speed scaling (:func:`connect_twin`'s ``target``, ``classes`` and ``faults``).

    Raises:
        CellFileError: the file is missing or malformed.
        ValueError: it is not a twin cell file, or a fault the twin cannot carry out.
        DeviceFault: an emulator or a device cannot be opened.
    """
    from hal.real.cell import TwinSettings, load_cell_config

    config = load_cell_config(cell_file)
    if config.twin is None:
        raise ValueError(f"'{cell_file}' is not a twin cell file (no 'twin' key)")
    config = dataclasses.replace(config, twin=TwinSettings(scene, seed, config.twin.speed))
    return connect_twin(config, MotionLimits(speed_scaling=config.speed_scaling), target, classes, faults)


def connect_twin(config: CellConfig, limits: MotionLimits, target: str | None = None, classes: list[str] | None = None,
                 faults: Sequence[FaultSpec] = ()) -> TwinCell:
    """Start the twin of a twin cell file and open its devices through the real backends (see the module's description).

    Args:
        config: a twin cell file.
        limits: the planning limits.
        target: the class the scene places first.
        classes: the classes on the table (default: the scene's choice).
        faults: faults the emulators carry out on the cell's clock (:data:`~hal.emulated.protocol_faults.PROTOCOL_FAULTS`'
            kinds; the clock starts once the gripper is activated, before the camera opens).

    Raises:
        DeviceFault: an emulator or a device cannot be opened; whatever was started is stopped again.
        ValueError: a fault the twin cannot carry out (:func:`~hal.emulated.protocol_faults.check_schedule`); the twin is stopped again.
    """
    twin = Twin(config, target, classes)
    opened: list[Any] = []
    try:
        config = twin_config(config, twin)
        arm = TwinArm(twin)
        opened.append(arm)
        g = config.gripper
        gripper = Robotiq2F140(URCapConnection(twin.host, URCAP_PORT, g.timeout), calibration=g.calibration)
        opened.append(gripper)
        gripper.activate()
        clock = WallClock()
        if faults:
            twin.faults = ProtocolFaults(faults, twin.emulator, clock)
        assert twin.camera is not None
        camera = RealSenseD435.open(config.camera.settings, arm, config.camera.T_tool0_cam, clock, device=twin.camera.device)
    except BaseException:
        for device in reversed(opened):
            device.close()
        twin.close()
        raise
    cell = assemble_cell(config, arm, gripper, camera, clock, limits)  # type: ignore[arg-type]
    twin_cell = TwinCell(**{f.name: getattr(cell, f.name) for f in dataclasses.fields(cell)}, twin=twin)
    return twin_cell if twin.faults is None else twin.faults.attach(twin_cell)  # type: ignore[return-value]
