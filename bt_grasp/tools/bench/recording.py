"""What a bench attempt's arm and gripper did, recorded through the HAL's own interfaces.

:class:`MotionRecorder` stands in for a cell's arm and gripper
(:meth:`MotionRecorder.install`): every call goes to the real device, and the
recorder keeps the trajectories the arm was sent (cut where the arm reported
the motion over: arrived, stopped on request, or stopped itself) and the
gripper's commands with the opening each started and ended at.  It reads
only what :class:`~hal.interfaces.Arm` and :class:`~hal.interfaces.Gripper`
give, so a real cell could be recorded the same way; the limit of the attempt
(:func:`~bt_grasp.tools.bench.limit.attempt_limit`) is computed from it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from bt_grasp.motion import JointTrajectory
from bt_grasp.tools.bench.limit import ArmMotion, AttemptLimit, GripperAction, attempt_limit
from hal.interfaces import Arm, DeviceFault, Gripper, GripperStatus, MotionStatus


class MotionRecorder:
    """The record of one attempt's arm and gripper, on the cell's clock.

    Args:
        clock: the cell's clock (``now()``, seconds); the record's times are seconds from when the recorder was made
            (make it just before the run, and they are the run's own).

    Attributes:
        motions: the arm's trajectories, as far as each ran.
        gripper: the gripper's commands.
    """

    def __init__(self, clock: Any):
        self.clock = clock
        self.origin = clock.now()
        self.motions: list[ArmMotion] = []
        self.gripper: list[GripperAction] = []
        self._trajectory: JointTrajectory | None = None

    def now(self) -> float:
        """Seconds since the recorder was made, on the cell's clock."""
        return float(self.clock.now()) - self.origin

    def install(self, cell: Any) -> None:
        """Put recording stand-ins for ``cell.arm`` and ``cell.gripper`` into the cell (before the tree's setup)."""
        cell.arm = RecordingArm(cell.arm, self)
        cell.gripper = RecordingGripper(cell.gripper, self)

    def arm_started(self, trajectory: JointTrajectory) -> None:
        """The arm accepted ``trajectory`` now."""
        self.arm_over()
        self._trajectory = trajectory
        self.motions.append(ArmMotion(self.now(), trajectory.positions, math.inf))

    def arm_over(self) -> None:
        """The current motion, if any, is over now: keep the samples it reached by now."""
        if self._trajectory is None:
            return
        motion, trajectory = self.motions[-1], self._trajectory
        motion.end = self.now()
        reached = int(math.floor((motion.end - motion.start) / trajectory.dt + 1e-9)) + 1
        motion.positions = trajectory.positions[: max(min(reached, len(trajectory.positions)), 1)]
        self._trajectory = None

    def gripper_started(self, opening: float) -> None:
        """The gripper accepted a command now, its fingers ``opening`` metres apart."""
        self.gripper_over(opening)
        self.gripper.append(GripperAction(self.now(), math.inf, opening, opening))

    def gripper_over(self, opening: float) -> None:
        """The current gripper command, if any, is over now, the fingers ``opening`` metres apart."""
        if self.gripper and self.gripper[-1].end == math.inf:
            self.gripper[-1].end = self.now()
            self.gripper[-1].opening_end = opening

    def finish(self, opening: float) -> None:
        """The attempt is over: what still runs ends now (``opening``: the gripper's last measured opening, metres)."""
        self.arm_over()
        self.gripper_over(opening)

    def limit(self, frames: Sequence[float] = ()) -> AttemptLimit:
        """:func:`~bt_grasp.tools.bench.limit.attempt_limit` of the record (``frames``: when the camera took the frames the
        attempt used, on the record's clock)."""
        return attempt_limit(self.motions, self.gripper, frames)


def _opening(gripper: Gripper) -> float:
    try:
        return float(gripper.width())
    except DeviceFault:
        return math.nan


class RecordingArm(Arm):
    """An arm that tells a :class:`MotionRecorder` what it was sent and when each motion was over; the rest is the arm's."""

    def __init__(self, arm: Arm, recorder: MotionRecorder):
        self.inner = arm
        self.recorder = recorder
        self.envelope = arm.envelope

    def __getattr__(self, name: str) -> Any:  # what a backend adds beyond the interface (a simulated arm's set_joints)
        return getattr(self.inner, name)

    def joint_positions(self) -> np.ndarray:
        return self.inner.joint_positions()

    def tool0_pose(self) -> np.ndarray:
        return self.inner.tool0_pose()

    def execute(self, trajectory: JointTrajectory) -> None:
        self.inner.execute(trajectory)  # refused (the envelope, a fault): nothing moved, nothing recorded
        self.recorder.arm_started(trajectory)

    def status(self) -> MotionStatus:
        status = self.inner.status()
        if status is not MotionStatus.MOVING:
            self.recorder.arm_over()
        return status

    def stop(self) -> None:
        self.recorder.arm_over()
        self.inner.stop()

    def reset(self) -> None:
        self.inner.reset()


class RecordingGripper(Gripper):
    """A gripper that tells a :class:`MotionRecorder` each command, and when it was over; the rest is the gripper's."""

    def __init__(self, gripper: Gripper, recorder: MotionRecorder):
        self.inner = gripper
        self.recorder = recorder

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def move(self, width: float, speed: float, force: float) -> None:
        opening = _opening(self.inner)
        self.inner.move(width, speed, force)
        self.recorder.gripper_started(opening)

    def width(self) -> float:
        return self.inner.width()

    def status(self) -> GripperStatus:
        status = self.inner.status()
        if status is not GripperStatus.MOVING:
            self.recorder.gripper_over(_opening(self.inner))
        return status
