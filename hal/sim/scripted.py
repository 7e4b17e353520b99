"""Scripted motions against a cell: wait on devices, move, grip, and pick from a given grasp.

These drive the devices directly, blocking while the clock advances; they are
tools for tests, benchmarks of the simulator and calibration scripts, not the
task executive (whose behaviours never block).  :func:`reference_grasp`
reads the simulator's ground truth, so a pick from it measures the cell, not
perception.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bt_grasp.grasping.grasp_set import DEFAULT_OPENING_MARGIN, approach_openings
from bt_grasp.motion import plan_cartesian_path, plan_joint_motion
from hal.interfaces import Cell, GripperStatus, MotionStatus

STEP = 0.008


def wait(cell: Cell, device: Any, busy: Any, timeout: float = 20.0) -> Any:
    """Advance the cell's clock while ``device.status()`` is ``busy`` (at most ``timeout`` s); return the final status."""
    t0 = cell.clock.now()
    while device.status() is busy and cell.clock.now() - t0 < timeout:
        cell.clock.advance_to(cell.clock.now() + STEP)
    return device.status()


def move_joints(cell: Cell, q_goal: np.ndarray) -> MotionStatus:
    """A jerk-limited joint motion to ``q_goal`` (6,), radians; the final status."""
    cell.arm.execute(plan_joint_motion(np.stack([cell.arm.joint_positions(), q_goal]), cell.limits))
    return wait(cell, cell.arm, MotionStatus.MOVING)


def move_line(cell: Any, T_goal: np.ndarray) -> MotionStatus:
    """A straight TCP line to ``T_goal`` (base frame); the final status (needs ``cell.kinematics``)."""
    cell.arm.execute(plan_cartesian_path(cell.kinematics, cell.arm.joint_positions(), T_goal, limits=cell.limits))
    return wait(cell, cell.arm, MotionStatus.MOVING)


def grip(cell: Cell, width: float, force: float = 40.0) -> GripperStatus:
    """Move the fingers to ``width`` metres at 0.1 m/s with ``force`` newtons; the final status."""
    cell.gripper.move(width, 0.1, force)
    return wait(cell, cell.gripper, GripperStatus.MOVING)


def pick(cell: Any, T_base_grasp: np.ndarray, width: float, approach: np.ndarray | None = None, lift: np.ndarray | None = None) -> GripperStatus:
    """Open, go to a pre-grasp 15 cm back along the approach, move in on a line, close, and move out by ``lift``.

    ``approach`` is the pre-grasp offset in the base frame (default 0.15 m up);
    ``lift`` the offset after closing (default 0.2 m up).
    """
    approach = np.array([0.0, 0.0, 0.15]) if approach is None else approach
    lift = np.array([0.0, 0.0, 0.2]) if lift is None else lift
    T_pre = T_base_grasp.copy()
    T_pre[:3, 3] += approach
    grip(cell, float(approach_openings(width, DEFAULT_OPENING_MARGIN)))
    q_pre = cell.kinematics.ik(T_pre, q_ref=cell.arm.joint_positions()).best()[0]
    for status in (move_joints(cell, q_pre), move_line(cell, T_base_grasp)):
        if status is not MotionStatus.SUCCEEDED:
            raise RuntimeError(f"scripted pick: the approach ended {status.value}")
    status = grip(cell, 0.0)
    T_out = T_base_grasp.copy()
    T_out[:3, 3] += lift
    move_line(cell, T_out)
    return status


def reference_grasp(cell: Any, name: str) -> tuple[np.ndarray, float]:
    """``T_base_grasp`` and width of an object's first reference grasp, from the ground truth."""
    spec = next(o.spec for o in cell.world.objects if o.name == name)
    grasp = spec.grasps[0]
    return cell.ground_truth.object_pose(name) @ grasp.T_obj_grasp, grasp.width
