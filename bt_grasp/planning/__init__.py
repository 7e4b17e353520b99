"""Planners: the computations a tree hands off the tick, each a plain callable of one shape.

* Grasp generators (:class:`GraspPlanner`): a :class:`GraspObservation` in, a
  ranked :class:`~bt_grasp.grasping.GraspSet` out: ``ggcnn``, ``geometric``
  and ``learned`` here, ``oracle`` from the simulated cell, and any a user
  registers in :data:`PLANNERS`.
* The reach selector, the view planner and the pose above a bin
  (:mod:`bt_grasp.planning.reach`).

A planner that has no answer raises :class:`~bt_grasp.errors.PlanningFailed`
with a typed error code; the leaf that ran it fails with that code.
"""

from bt_grasp.grasping.sixdof import SamplerParams
from bt_grasp.errors import PlanningFailed
from bt_grasp.grasping import GraspObservation, GraspPlanner
from bt_grasp.planning.registry import PLANNERS, PlannerRegistry, PlannerSpec
from bt_grasp.planning.reach import ReachChoice, ReachSelector, ViewPlanner, above_bin
from bt_grasp.tree.spec import Param

#: The table top's height: the planners' and the leaves' one declaration of it.
TABLE_Z = Param("table_z", float, 0.0, "height of the table top in the base frame, metres")

_SAMPLER_OPTIONS = (
    Param("min_points", int, SamplerParams.min_points, "fewest object points between the pads", minimum=1),
    Param("shallow", float, 0.0, "hands also tried this far back along their approach, and half as far (short of the surface "
          "point the geometric sampler pushes them to; back from where the learned one decodes them), metres (0: none): on an "
          "object lying flat, the usual hands put the fingertips into the table", minimum=0.0, maximum=0.03),
)
PLANNERS.register(PlannerSpec(
    "ggcnn", "bt_grasp.planning.generators:GGCNNPlanner", "GG-CNN's top-down grasps on a 300x300 depth window over the target's mask",
    params=(
        Param("weights", str, "weights/ggcnn.pt", "GG-CNN weights file (from 'bt-grasp train ggcnn')", weights="ggcnn"),
        Param("top_k", int, 10, "grasps returned, best first", minimum=1),
        Param("min_quality", float, 0.05, "least smoothed quality of a grasp", minimum=0.0),
        Param("depth_offset", float, 0.02, "how far below the grasped surface the TCP goes, metres", minimum=0.0),
        TABLE_Z,
        Param("mask_margin", int, 0, "pixels around the mask where a grasp centre may also lie", minimum=0),
        Param("peak_distance", int, 8, "pixels of the 300x300 window between two grasp centres: a smaller distance gives more grasps "
              "on one object (alternatives where the best one meets a neighbour)", minimum=1),
    ),
    needs=("frame",), budget="top_k"))
PLANNERS.register(PlannerSpec(
    "geometric", "bt_grasp.planning.generators:GeometricSampler", "GPD-style 6-DoF hands around the object cloud's normals",
    params=(
        Param("samples", int, SamplerParams.samples, "surface points the sampler tries", minimum=1),
        *_SAMPLER_OPTIONS,
        Param("budget", float, 0.0, "seconds of sampling before it returns what it has (0: no limit; wall clock, so not deterministic)",
              minimum=0.0),
    ),
    needs=("frame", "cloud", "normals"), budget="samples"))
PLANNERS.register(PlannerSpec(
    "learned", "bt_grasp.planning.generators:LearnedSampler", "the conditional VAE's 6-DoF grasps through the geometric hand test",
    params=(
        Param("weights", str, "weights/grasp_vae.pt", "the learned sampler's weights (from 'bt-grasp train sampler')", weights="sampler"),
        Param("samples", int, 2000, "grasps decoded from the prior", minimum=1),
        *_SAMPLER_OPTIONS,
    ),
    needs=("frame", "cloud", "normals"), budget="samples"))

__all__ = ["PLANNERS", "TABLE_Z", "GraspObservation", "GraspPlanner", "Param", "PlannerRegistry", "PlannerSpec", "PlanningFailed", "ReachChoice",
           "ReachSelector", "ViewPlanner", "above_bin"]
