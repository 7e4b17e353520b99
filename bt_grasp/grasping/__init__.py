"""Grasps: the grasp type and frame, generators, filters."""

from bt_grasp.grasping.grasp_set import GraspSet, Rejection

__all__ = ["GraspSet", "Rejection"]
