"""Grasps: the grasp type and frame, generators, filters."""

from bt_grasp.grasping.grasp_set import GraspSet, PlannedGrasp, Rejection
from bt_grasp.grasping.observation import GraspObservation, GraspPlanner

__all__ = ["GraspObservation", "GraspPlanner", "GraspSet", "PlannedGrasp", "Rejection"]
