"""Scripted motions against a cell for tests: wait on devices, and a pick from a ground-truth grasp."""

from __future__ import annotations

import numpy as np

from bt_grasp.motion import plan_cartesian_path, plan_joint_motion
from hal.interfaces import Cell, GripperStatus, MotionStatus

STEP = 0.008


def wait(cell: Cell, device, busy, timeout: float = 20.0):
    """Advance the cell's clock while ``device.status()`` is ``busy``; return the final status."""
    t0 = cell.clock.now()
    while device.status() is busy and cell.clock.now() - t0 < timeout:
        cell.clock.advance_to(cell.clock.now() + STEP)
    return device.status()


def move_joints(cell: Cell, q_goal: np.ndarray) -> MotionStatus:
    cell.arm.execute(plan_joint_motion(np.stack([cell.arm.joint_positions(), q_goal])))
    return wait(cell, cell.arm, MotionStatus.MOVING)


def move_line(cell, T_goal: np.ndarray) -> MotionStatus:
    cell.arm.execute(plan_cartesian_path(cell.kinematics, cell.arm.joint_positions(), T_goal))
    return wait(cell, cell.arm, MotionStatus.MOVING)


def grip(cell: Cell, width: float, force: float = 40.0) -> GripperStatus:
    cell.gripper.move(width, 0.1, force)
    return wait(cell, cell.gripper, GripperStatus.MOVING)


def pick(cell, T_base_grasp: np.ndarray, width: float, approach: np.ndarray | None = None, lift: np.ndarray | None = None) -> GripperStatus:
    """Open, go to a pre-grasp 15 cm back along the approach, move in on a line, close, and move out by ``lift``.

    ``approach`` is the pre-grasp offset in the base frame (default 0.15 m up);
    ``lift`` the offset after closing (default 0.2 m up).
    """
    approach = np.array([0.0, 0.0, 0.15]) if approach is None else approach
    lift = np.array([0.0, 0.0, 0.2]) if lift is None else lift
    T_pre = T_base_grasp.copy()
    T_pre[:3, 3] += approach
    grip(cell, min(width + 0.04, 0.14))
    q_pre = cell.kinematics.ik(T_pre, q_ref=cell.arm.joint_positions()).best()[0]
    assert move_joints(cell, q_pre) is MotionStatus.SUCCEEDED
    assert move_line(cell, T_base_grasp) is MotionStatus.SUCCEEDED
    status = grip(cell, 0.0)
    T_out = T_base_grasp.copy()
    T_out[:3, 3] += lift
    move_line(cell, T_out)
    return status


def reference_grasp(cell, name: str) -> tuple[np.ndarray, float]:
    """``T_base_grasp`` and width of an object's first reference grasp, from the ground truth."""
    spec = next(o.spec for o in cell.world.objects if o.name == name)
    grasp = spec.grasps[0]
    return cell.ground_truth.object_pose(name) @ grasp.T_obj_grasp, grasp.width
