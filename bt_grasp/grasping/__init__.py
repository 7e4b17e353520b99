"""Grasps: the grasp type and frame, generators, filters."""

from bt_grasp.grasping.grasp_set import GraspSet, PlannedGrasp, Rejection

__all__ = ["GraspSet", "PlannedGrasp", "Rejection"]
