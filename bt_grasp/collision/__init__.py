"""Collision: the gripper model, batched grasp-vs-cloud checks, and arm-vs-scene checks."""

from bt_grasp.collision.arm import ArmCheckers, ArmCollisionChecker, LinkShape, Obstacle, ur5_link_shapes
from bt_grasp.collision.held import HeldObject
from bt_grasp.collision.grasp_check import GraspCollisions, check_grasps, clear_along_approach, clear_at_opening, crop_to_grasps
from bt_grasp.collision.gripper import (
    Box, GripperModel, camera_pose_in_grasp_frame, covering_model, model_opening, own_gripper_depth, robotiq_2f140, tcp_in_flange_frame,
    without_own_gripper,
)

__all__ = [
    "ArmCheckers", "ArmCollisionChecker", "Box", "GraspCollisions", "GripperModel", "HeldObject", "LinkShape", "Obstacle", "camera_pose_in_grasp_frame",
    "check_grasps", "clear_along_approach", "clear_at_opening", "covering_model", "crop_to_grasps", "model_opening", "own_gripper_depth", "robotiq_2f140",
    "tcp_in_flange_frame", "ur5_link_shapes", "without_own_gripper",
]
