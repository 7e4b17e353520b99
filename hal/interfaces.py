"""Device interfaces of the cell: the arm, the gripper and the camera, and the cell that holds them.

Everything above the HAL talks to these classes only, in SI units and the
frames of DESIGN.md: joint angles in radians, widths in metres, forces in
newtons, poses as 4x4 matrices named ``T_<to>_<from>``.  Commands never
block: they start an action, and the caller polls its status while the
cell's clock advances (in simulation, ``clock.advance_to`` steps the
physics; on hardware, time passes).  The shapes fit the real drivers:
ur_rtde (``servoJ`` streaming, protective-stop state), the Robotiq URCap
socket (``GTO``/``POS``/``SPE``/``FOR``, ``OBJ`` status) and pyrealsense2
(aligned frames, intrinsics from the stream profile).
"""

from __future__ import annotations

import enum
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from bt_grasp.collision import Obstacle, camera_pose_in_grasp_frame
from bt_grasp.kinematics import UR5Kinematics
from bt_grasp.motion import JointTrajectory, MotionLimits, SafetyEnvelope


class DeviceFault(RuntimeError):
    """A device refused a command or failed; ``device`` names it (``arm``, ``gripper``, ``camera``)."""

    def __init__(self, device: str, message: str):
        super().__init__(f"{device}: {message}")
        self.device = device


class MotionStatus(enum.Enum):
    """State of the arm's current or last motion."""

    IDLE = "idle"
    """No motion has been commanded since the last one ended and was read."""
    MOVING = "moving"
    """A trajectory is being executed."""
    SUCCEEDED = "succeeded"
    """The last trajectory was executed to its end."""
    STOPPED = "stopped"
    """The last trajectory was stopped on request, with a bounded deceleration."""
    PROTECTIVE_STOP = "protective_stop"
    """The arm stopped itself (a collision or a fault); it moves again only after ``reset``."""


class GripperStatus(enum.Enum):
    """State of the gripper's last command, as the 2F-140 reports it (its OBJ register)."""

    MOVING = "moving"
    """The fingers are moving towards the requested width."""
    ARRIVED = "arrived"
    """The fingers reached the requested width: nothing was caught."""
    OBJECT_DETECTED = "object_detected"
    """The fingers stopped on an object before the requested width."""
    FAULT = "fault"
    """The gripper reports a fault or does not answer."""


class Arm(ABC):
    """A 6-axis arm that executes joint trajectories."""

    envelope: SafetyEnvelope

    @abstractmethod
    def joint_positions(self) -> np.ndarray:
        """(6,) measured joint angles, radians."""

    @abstractmethod
    def tool0_pose(self) -> np.ndarray:
        """``T_base_tool0`` (4, 4), measured."""

    @abstractmethod
    def execute(self, trajectory: JointTrajectory) -> None:
        """Start executing ``trajectory`` (it must start at the current joints).

        Raises:
            bt_grasp.motion.EnvelopeViolation: the safety envelope refused it; nothing moved.
            DeviceFault: the arm is in a protective stop or refuses to start.
        """

    @abstractmethod
    def status(self) -> MotionStatus:
        """The state of the current or last motion."""

    @abstractmethod
    def stop(self) -> None:
        """Stop the current motion with a bounded deceleration (status becomes STOPPED)."""

    @abstractmethod
    def reset(self) -> None:
        """Clear a protective stop (status becomes IDLE)."""


class Gripper(ABC):
    """A parallel gripper."""

    @abstractmethod
    def move(self, width: float, speed: float, force: float) -> None:
        """Start moving the fingers to ``width`` metres at ``speed`` m/s with at most ``force`` newtons.

        Raises:
            ValueError: a value outside the gripper's ranges.
            DeviceFault: the gripper does not accept commands.
        """

    @abstractmethod
    def width(self) -> float:
        """Measured distance between the pads, metres.

        Raises:
            DeviceFault: the gripper cannot be read.
        """

    @abstractmethod
    def status(self) -> GripperStatus:
        """The state of the last command."""


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of an image, pixels.

    Attributes:
        width, height: image size.
        fx, fy: focal lengths.
        cx, cy: principal point (x right, y down, from the top-left pixel's centre).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class RGBDFrame:
    """An aligned colour and depth frame.

    Attributes:
        rgb: (H, W, 3) uint8.
        depth: (H, W) float32 metres along the optical axis, 0 where invalid.
        intrinsics: of both images (depth is aligned to colour).
        T_base_cam: (4, 4) pose of the colour optical frame (z forward, x right,
            y down) in the base frame at capture time.
        stamp: capture time, seconds of the cell's clock.
        index: frame counter of the camera.
    """

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    T_base_cam: np.ndarray
    stamp: float
    index: int


class Camera(ABC):
    """An RGB-D camera."""

    @abstractmethod
    def capture(self) -> RGBDFrame:
        """The latest frame.

        Raises:
            DeviceFault: no frame arrived.
        """


EventSink = Callable[[dict[str, Any]], None]


@dataclass(frozen=True)
class ObservationView:
    """Where the wrist camera looks from, and at, in the cell's observation pose.

    Attributes:
        eye: (3,) the colour optical frame's origin, base frame, metres.
        target: (3,) the point it looks at (on its optical axis), base frame, metres.
    """

    eye: np.ndarray
    target: np.ndarray

    @property
    def offset(self) -> np.ndarray:
        """(3,) the eye seen from the target, base frame, metres."""
        return np.asarray(self.eye, dtype=np.float64) - np.asarray(self.target, dtype=np.float64)


#: The class name of a bin that takes every class no other bin names.
ANY_CLASS = "any"


def read_bin_classes(r: Any, item: Any, where: str) -> tuple[str, ...]:
    """The classes a bin entry of a scene or cell file takes (``class: NAME``, ``classes: [...]``, or ``any``: ()), its
    problems reported to the file's reader ``r`` (a :class:`bt_grasp.yamlsrc.Reader`) at their lines."""
    if "class" in item and "classes" in item:
        r.error(item.mark, where, "give 'class' or 'classes', not both")
    if "classes" in item:
        value = item["classes"]
        if not isinstance(value, list) or not value or not all(isinstance(c, str) and c and c != ANY_CLASS for c in value):
            r.error(item.value_marks["classes"], f"{where}.classes", f"must be a non-empty list of class names, got {value!r}")
            value = []
        return tuple(str(c) for c in value)
    cls = r.get(item, "class", where, "str", ANY_CLASS) or ANY_CLASS
    return () if cls == ANY_CLASS else (cls,)


@dataclass(frozen=True)
class Footprint:
    """The inside of a bin seen from above: a rectangle centred at ``centre`` (x, y), ``extents`` (x, y) wide, base frame, metres."""

    centre: tuple[float, float]
    extents: tuple[float, float]

    @property
    def lo(self) -> tuple[float, float]:
        return (self.centre[0] - self.extents[0] / 2, self.centre[1] - self.extents[1] / 2)

    @property
    def hi(self) -> tuple[float, float]:
        return (self.centre[0] + self.extents[0] / 2, self.centre[1] + self.extents[1] / 2)

    def holds(self, x: float, y: float) -> bool:
        """Whether (x, y) lies strictly inside."""
        return abs(x - self.centre[0]) < self.extents[0] / 2 and abs(y - self.centre[1]) < self.extents[1] / 2


@dataclass(frozen=True, eq=False)
class Bin:
    """A bin of a cell: where objects of some classes are dropped.

    Attributes:
        name: unique among the cell's bins (``vase``, ``any``, ``any_2``, ``auto_1``).
        classes: the classes it takes; empty: every class that no bin names (a bin of class ``any``).
        T_base_drop: (4, 4) the drop pose above it, base frame.
        footprint: its inside seen from above; None where the cell knows only the drop point (a real
            cell's file without ``size``).
        rim: height (z) of its rim, metres (None with no footprint).
    """

    name: str
    classes: tuple[str, ...]
    T_base_drop: np.ndarray
    footprint: Footprint | None = None
    rim: float | None = None

    @property
    def takes_any(self) -> bool:
        """Whether it takes every class that no bin names."""
        return not self.classes

    def contains(self, point: np.ndarray, above_rim: float = 0.05) -> bool:
        """Whether a point (3,) lies inside the footprint, at most ``above_rim`` metres over the rim (False with no footprint)."""
        if self.footprint is None or self.rim is None:
            return False
        x, y, z = (float(v) for v in np.asarray(point)[:3])
        return self.footprint.holds(x, y) and z < self.rim + above_rim

    def describe(self) -> str:
        """``name (takes a, b)`` or ``name (takes any)``."""
        return f"{self.name} (takes {', '.join(self.classes) or ANY_CLASS})"


@dataclass(frozen=True)
class Bins:
    """A cell's bins and which class goes to which: the one assignment the tree's choice of bin and the
    bench's judge both read.

    A bin takes the classes it names; a bin that names none (``any``) takes every class no bin names.
    :meth:`taking` answers which bins take a class (any of them counts as the class' bin), :meth:`bin_for`
    which one a class is dropped in: the one ``assigned`` gives it (a simulated cell spreads the classes
    of its object set over several ``any`` bins), else the first that takes it.

    Attributes:
        bins: the bins, in the cell's order.
        assigned: (class, name of the bin it is dropped in) pairs; each bin must take its class.
        note: why some class has no bin, where the cell knows (for messages).
    """

    bins: tuple[Bin, ...] = ()
    assigned: tuple[tuple[str, str], ...] = ()
    note: str = ""

    def __post_init__(self) -> None:
        names = [b.name for b in self.bins]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"bin names must be unique, got {', '.join(twice)} more than once")
        for cls, name in self.assigned:
            if name not in names:
                raise ValueError(f"class '{cls}' is assigned to bin '{name}', which the cell does not have (bins: {', '.join(names)})")
            if self.get(name) not in self.taking(cls):
                raise ValueError(f"class '{cls}' is assigned to bin {self.get(name).describe()}, which does not take it")  # type: ignore[union-attr]

    def __iter__(self):  # type: ignore[no-untyped-def]
        return iter(self.bins)

    def __len__(self) -> int:
        return len(self.bins)

    def names(self) -> list[str]:
        return [b.name for b in self.bins]

    def get(self, name: str) -> Bin | None:
        """The bin of that name, or None."""
        return next((b for b in self.bins if b.name == name), None)

    def taking(self, cls: str) -> tuple[Bin, ...]:
        """The bins that take ``cls``: those that name it, else the ``any`` bins (empty: it has no bin)."""
        own = tuple(b for b in self.bins if cls in b.classes)
        return own or tuple(b for b in self.bins if b.takes_any)

    def bin_for(self, cls: str) -> Bin | None:
        """The bin ``cls`` is dropped in (always one of :meth:`taking`), or None where no bin takes it."""
        name = dict(self.assigned).get(cls)
        if name is not None:
            return self.get(name)
        taking = self.taking(cls)
        return taking[0] if taking else None

    def holding(self, point: np.ndarray) -> Bin | None:
        """The bin whose footprint holds a point (3,), below its rim (see :meth:`Bin.contains`), or None."""
        return next((b for b in self.bins if b.contains(point)), None)

    def describe(self) -> str:
        """The bins and what each takes, for messages."""
        return "; ".join(b.describe() for b in self.bins) or "none"


def bin_names(entries: list[tuple[str | None, tuple[str, ...]]]) -> list[str]:
    """Names for bins given as (name or None, classes): a bin without a name is called after its class (``any`` for
    none; joined with ``+`` for several), with ``_2``, ``_3`` after the first where that name repeats."""
    names: list[str] = []
    for name, classes in entries:
        if name is None:
            base = "+".join(classes) or ANY_CLASS
            name, k = base, 1
            while name in names or any(n == name for n, _ in entries):
                k += 1
                name = f"{base}_{k}"
        names.append(name)
    return names


@dataclass
class Cell:
    """The devices of a cell, its clock and what is known of its scene.

    Attributes:
        arm, gripper, camera: the devices.
        clock: the cell's clock (``now()``, ``advance_to(t)``); in simulation
            advancing it steps the physics.
        bins: the cell's bins and which class goes to which (:class:`Bins`): MoveToBin drops
            the target in ``bins.bin_for(cls)``, and a simulated bench counts it in any of ``bins.taking(cls)``.
        home: (6,) the arm's home joints, radians.
        observe_joints: (6,) joints that put the camera at the cell's observation pose, radians.
        observe_view: where the camera looks from and at in that pose (a view
            over another point keeps the same line of sight).
        T_tcp_cam: (4, 4) the camera's colour optical frame in the TCP frame
            (the calibrated mount on a real cell).
        kinematics: the arm's kinematics with the gripper's TCP (``T_tool0_tcp``).
        limits: the limits motions are planned with; their ``speed_scaling``
            slows every planned motion (a real cell starts at reduced speed).
        obstacles: the cell's known static geometry (table, printer frame,
            bins) as boxes in the base frame; objects to pick are not in it.
        events: callables given every event the cell reports (injected
            faults, for the run log).
        wrap_detector: applied to every detector a behaviour builds for
            this cell (identity; fault injection makes it miss on schedule).
    """

    arm: Arm
    gripper: Gripper
    camera: Camera
    clock: Any
    bins: Bins = field(default_factory=Bins)
    home: np.ndarray = field(default_factory=lambda: np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0]))
    observe_joints: np.ndarray = field(default_factory=lambda: np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0]))
    observe_view: ObservationView | None = None
    T_tcp_cam: np.ndarray = field(default_factory=camera_pose_in_grasp_frame)
    kinematics: UR5Kinematics = field(default_factory=UR5Kinematics)
    limits: MotionLimits = field(default_factory=MotionLimits)
    obstacles: list[Obstacle] = field(default_factory=list)
    events: list[EventSink] = field(default_factory=list)
    wrap_detector: Callable[[Any], Any] = field(default=lambda detector: detector)

    def report(self, event: dict[str, Any]) -> None:
        """Hand an event to every sink."""
        for sink in self.events:
            sink(event)
