"""The twin cell: the real backends of :mod:`hal.real`, pointed at emulators backed by one simulated cell in real time.

:class:`Twin` starts the twin's host process (:class:`~hal.emulated.ur_host.TwinHost`):
the simulated cell of the cell file's ``twin.scene`` and ``twin.seed`` (the
run's target placed first), stepped on the wall clock, with the emulators of
the arm and the gripper on one free loopback address:

* the UR5's controller (:class:`~hal.emulated.ur_controller.EmulatedURController`:
  RTDE on 30004, the dashboard on 29999, the script ports 30001-30003);
* the 2F-140's URCap socket (:class:`~hal.emulated.robotiq.EmulatedRobotiq`, port 63352).

In this process it starts the D435 (:class:`~hal.emulated.realsense.EmulatedD435`),
a librealsense software device (it must live in the process that reads it),
whose frames are rendered from the world's state asked of the host.

:func:`connect_twin` then opens the cell as :func:`hal.real.cell.connect_cell`
opens a real one (:func:`hal.real.cell.open_cell`): :class:`~hal.real.ur5.URArm`
over ur_rtde, :class:`~hal.real.robotiq.Robotiq2F140` over the URCap socket
(activated), :class:`~hal.real.realsense.RealSenseD435` on the software device,
on a :class:`~bt_grasp.clock.WallClock`, with the scene's geometry (home and
observation joints, bins, obstacles, the default workspace) in place of a real
file's.  A protective stop caused by contact in the simulator reaches the
tree as on a real cell: RTDE's safety mode, read by ``URArm.status()``.

What only the simulator knows (the objects' poses: did the target reach its
bin) is :attr:`Twin.truth`'s, asked of the host, for the judge of a run
(``bt-grasp run``'s last line, the bench, the scenario runner); nothing a
tree's leaves use reads it.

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

from bt_grasp.motion import MotionLimits, SafetyEnvelope
from hal.emulated.protocol_faults import ProtocolFaults, check_schedule
from hal.emulated.realsense import CellCopy, EmulatedD435
from hal.emulated.ur_host import Remote, TwinHost, TwinHostConfig, TwinLayout
from hal.faults import FaultSpec
from hal.interfaces import Bins, DeviceFault
from hal.real.cell import CellConfig, RealCell, open_cell


@dataclass(frozen=True)
class TwinTruth:
    """What the judge reads of a twin (as of a simulated cell: :func:`bt_grasp.tools.bench.attempt.judge`).

    Attributes:
        ground_truth: the simulated cell's :class:`~hal.sim.world.GroundTruth`, each call asked of the host.
        scene: the scene's spec.
        bins: the cell's bins (base frame, m).
    """

    ground_truth: Any
    scene: Any
    bins: Bins


class Twin:
    """The twin's host process and its D435 (see the module's description).

    Args:
        config: a twin cell file (its ``twin`` settings, the camera's serial and rate, the gripper's calibration).
        target: the class the scene places first.
        classes: the classes on the table (default: the scene's choice).

    Raises:
        ValueError: ``config`` is not a twin cell file.
        DeviceFault: an emulator cannot start (no free loopback address, the host or the renderer process).
    """

    def __init__(self, config: CellConfig, target: str | None = None, classes: list[str] | None = None):
        settings = config.twin
        if settings is None:
            raise ValueError(f"'{config.file}' is not a twin cell file (no 'twin' key)")
        self.settings = settings
        self.camera: EmulatedD435 | None = None
        self.faults: ProtocolFaults | None = None
        """The fault schedule the emulators carry out (:func:`connect_twin`'s ``faults``)."""
        self.process = TwinHost(TwinHostConfig(scene=settings.scene, seed=settings.seed, target=target,
                                               classes=tuple(classes) if classes else None, speed=settings.speed,
                                               urcap=config.gripper.calibration))
        try:
            self.layout: TwinLayout = self.process.start()
        except RuntimeError as exc:
            raise DeviceFault("arm", f"the twin's emulators did not start: {exc}") from None
        self.host = self.layout.host
        """The loopback address the arm's and the gripper's emulators listen on."""
        self.controller = Remote(self.process, "controller")
        """The emulated UR controller (its faults), in the host."""
        self.gripper = Remote(self.process, "gripper")
        """The emulated 2F-140's URCap (its faults), in the host."""
        self.truth = TwinTruth(Remote(self.process, "ground_truth"), self.layout.scene, self.layout.bins)
        """The judge's view of the simulated cell; never the tree's."""
        try:
            camera = config.camera.settings
            copy = CellCopy(settings.scene, "default", self.layout.classes, settings.seed)
            self.camera = EmulatedD435(lambda: self.process.call("world_state"), copy, camera.serial or "000000000000", camera.fps)
        except (OSError, RuntimeError) as exc:
            self.close()
            raise DeviceFault("camera", f"the twin's emulator did not start: {exc}") from None

    def emulator(self, name: str) -> Any:
        """The emulator a protocol fault names (``gripper``, ``camera``, ``controller``), or None where the twin has none."""
        return {"gripper": self.gripper, "camera": self.camera, "controller": self.controller}.get(name)

    def still(self) -> None:
        """Stop the world stepping: it stands still while a run is judged (the emulators stay up)."""
        self.process.call("still")

    def close(self) -> None:
        """Stop the fault schedule, the D435 and the host (idempotent)."""
        if self.faults is not None:
            self.faults.close()
        if self.camera is not None:
            self.camera.close()
            self.camera = None
        self.process.stop()


@dataclass
class TwinCell(RealCell):
    """A real cell whose devices are emulated (:func:`connect_twin`); closing it stops the twin too."""

    twin: Twin | None = None
    """The host and the emulators: for the judge of a run and for protocol faults, never the tree."""

    def close(self) -> None:
        try:
            super().close()
        finally:
            if self.twin is not None:
                self.twin.close()


def twin_config(config: CellConfig, twin: Twin) -> CellConfig:
    """The cell file with the twin's emulators' address and its scene's geometry: the default workspace, home and
    observation joints, bins and obstacles."""
    layout, envelope = twin.layout, SafetyEnvelope()
    return dataclasses.replace(config, arm=dataclasses.replace(config.arm, host=layout.host),
                               gripper=dataclasses.replace(config.gripper, host=layout.host), workspace_lo=envelope.workspace_lo,
                               workspace_hi=envelope.workspace_hi, home=layout.home.copy(), observe=layout.observe.copy(),
                               bins=layout.bins, obstacles=list(layout.obstacles))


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
    try:
        check_schedule(faults, twin.emulator)

        def activated(clock: Any) -> None:
            if faults:
                twin.faults = ProtocolFaults(faults, twin.emulator, clock)

        assert twin.camera is not None
        cell = open_cell(twin_config(config, twin), limits, twin.camera.device, activated)
    except BaseException:
        twin.close()
        raise
    twin_cell = TwinCell(**{f.name: getattr(cell, f.name) for f in dataclasses.fields(cell)}, twin=twin)
    return twin_cell if twin.faults is None else twin.faults.attach(twin_cell)  # type: ignore[return-value]
