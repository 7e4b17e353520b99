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


@dataclass
class Cell:
    """The devices of a cell, its clock and what is known of its scene.

    Attributes:
        arm, gripper, camera: the devices.
        clock: the cell's clock (``now()``, ``advance_to(t)``); in simulation
            advancing it steps the physics.
        bins: class name -> ``T_base_bin`` (4, 4) drop pose above each bin.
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
    bins: dict[str, np.ndarray] = field(default_factory=dict)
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
