"""The 6-DoF pipeline's behaviours: object and workspace clouds, sampling, the thesis' filter, the cloud collision check, a picture.

Grasp sampling is a planner (``GenerateGrasps`` with ``planner: geometric`` or ``learned``).  The data between them,
on the blackboard, all in the base frame: the
object's cloud N_f (``object_cloud``, with ``object_normals``), the
workspace cloud K_d (``workspace_cloud``), and one ``GraspSet`` that each
stage shrinks.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from py_trees.common import Status

from behaviours.cell import CellComputeLeaf, PictureLeaf
from bt_grasp.grasping import GraspSet
from bt_grasp.tree.errors import ErrorCode, PlanningFailed
from bt_grasp.tree.spec import Param, Port


class ObjectCloud(CellComputeLeaf):
    """The requested object's cloud: its mask (eroded off the edges, where depth belongs to what lies behind) back-projected
    into the base frame (N_r), statistical outliers removed (N_f), voxel-downsampled; and its normals, facing the camera
    (:func:`bt_grasp.perception.object_cloud`)."""

    params = (
        Param("erode_px", int, 2, "pixels taken off the mask's edge", minimum=0),
        Param("neighbours", int, 20, "neighbours of the statistical outlier removal", minimum=1),
        Param("std_ratio", float, 2.0, "outlier: mean neighbour distance beyond the cloud's mean by this many standard deviations", minimum=0.0),
        Param("voxel", float, 0.003, "voxel edge of the downsampling, metres (0: none)", minimum=0.0),
        Param("min_points", int, 30, "fewest points for a usable cloud", minimum=3),
    )
    reads = (Port("frame", "frame", "the RGB-D frame"), Port("mask", "target_mask", "(H, W) bool pixels of the requested object"))
    writes = (
        Port("cloud", "object_cloud", "(M, 3) the object's points N_f, base frame, metres"),
        Port("normals", "object_normals", "(M, 3) their unit normals, facing the camera"),
    )
    stage = "generate"

    def request(self) -> Callable[[], Any]:
        from bt_grasp.perception import object_cloud

        frame, mask = self.read("frame"), self.read("mask")
        if mask is None or not mask.any():
            raise PlanningFailed(ErrorCode.DETECTION_MISS, "the target was not detected in the latest frame")
        p = self.param
        return partial(object_cloud, frame, mask, p["erode_px"], p["neighbours"], p["std_ratio"], p["voxel"], p["min_points"])

    def finish(self, result: Any) -> Status:
        self.write("cloud", result.points)
        self.write("normals", result.normals)
        self.feedback_message = f"{result.raw_count} points, {len(result.points)} after outlier removal and downsampling"
        return Status.SUCCESS


class WorkspaceCloud(CellComputeLeaf):
    """The workspace cloud K_d: the whole frame's depth (every ``stride``-th pixel, less the gripper's own fingers) in the
    base frame, voxel-downsampled.  Every object's points stay in, the target's and a neighbour's touching it alike (the
    target's own cloud N_f comes from its mask, in ObjectCloud), so CloudCollisions rejects a grasp through a neighbour.

    With ``unseen_held``, a frame taken with an object in the hand (``held_object``) also gets points where the hand hid
    the table, up to a pile's height above its floor (:func:`bt_grasp.collision.held.unseen_behind_hand`): what the
    camera could not see is taken as occupied."""

    params = (
        Param("stride", int, 2, "use every stride-th pixel of the depth image", minimum=1),
        Param("voxel", float, 0.008, "voxel edge of the downsampling, metres", minimum=0.0005),
        Param("unseen_held", bool, False, "with an object in the hand (held_object), the space the hand hides from the camera counts "
              "as occupied (false: only what the frame shows)"),
    )
    reads = (Port("frame", "frame", "the RGB-D frame"),
             Port("held", "held_object", "the object in the hand when the frame was taken (HeldObject), for unseen_held", optional=True))
    writes = (Port("cloud", "workspace_cloud", "(K, 3) the workspace's points K_d, base frame, metres"),)
    stage = "collision"

    def request(self) -> Callable[[], tuple[np.ndarray, int]]:
        return partial(self._cloud, self.read("frame"), self.read("held", None) if self.param["unseen_held"] else None)

    def _cloud(self, frame: Any, held: Any = None) -> tuple[np.ndarray, int]:
        from bt_grasp.collision import without_own_gripper
        from bt_grasp.collision.held import unseen_behind_hand
        from bt_grasp.perception import frame_cloud, voxel_downsample

        raw = without_own_gripper(frame_cloud(frame, stride=self.param["stride"]), frame.T_base_cam)
        if len(raw) == 0:
            raise PlanningFailed(ErrorCode.CAMERA_FAULT, "the frame has no valid depth")
        if held is not None:  # the floor: the table, the lowest of what the frame shows
            raw = np.concatenate([raw, unseen_behind_hand(frame, held, float(np.percentile(raw[:, 2], 2)), stride=self.param["stride"])])
        return voxel_downsample(raw, self.param["voxel"]), len(raw)

    def finish(self, result: tuple[np.ndarray, int]) -> Status:
        cloud, raw = result
        self.write("cloud", cloud)
        self.feedback_message = f"{raw} points, {len(cloud)} voxels"
        return Status.SUCCESS


class EvaluateGrasps(CellComputeLeaf):
    """Score the sampled grasps with the learned evaluator (their success probability on the object's cloud), refine the
    best few on its gradient, best first (:meth:`bt_grasp.grasping.evaluator.GraspEvaluatorModel.evaluate`).

    Only the ``top_k`` best by their present score are evaluated; the rest are dropped."""

    params = (
        Param("weights", str, "weights/evaluator.pt", "evaluator weights file (from 'bt-grasp train evaluator')", weights="evaluator"),
        Param("top_k", int, 400, "grasps evaluated, the best by their present score", minimum=1),
        Param("refine_steps", int, 3, "gradient steps of refinement on the evaluator's score (0: none)", minimum=0),
        Param("refine_top", int, 30, "best grasps refined", minimum=1),
    )
    reads = (Port("grasps", "grasps", "candidate grasps (GraspSet)"), Port("cloud", "object_cloud", "(M, 3) the object's points, base frame"))
    writes = (Port("scored", "grasps", "the evaluated grasps, scores their success probability, best first"),)
    stage = "generate"

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        from bt_grasp.grasping.evaluator import GraspEvaluatorModel

        self.model = GraspEvaluatorModel(self.param["weights"])

    def request(self) -> Callable[[], GraspSet]:
        p = self.param
        return partial(self.model.evaluate, self.read("grasps"), self.read("cloud"), p["top_k"], p["refine_steps"], p["refine_top"])

    def finish(self, scored: GraspSet) -> Status:
        self.write("scored", scored)
        self.feedback_message = f"{len(scored)} grasps evaluated, best {scored.scores[0]:.2f}" if len(scored) else "no grasp to evaluate"
        return Status.SUCCESS


class FilterGrasps(CellComputeLeaf):
    """The thesis' filter: grasps scoring at least ``min_score`` within ``max_angle`` of the gripper's current orientation,
    ranked by score and orientation distance (:func:`bt_grasp.grasping.sixdof.filter_grasps`), and with ``lever_weight``
    by how far the object's weight acts from the closing axis (:func:`bt_grasp.grasping.sixdof.weight_lever`).

    With ``undercut`` above 0, a grasp whose fingertips would close where the object still widens beyond them (its
    points, up to ``undercut`` metres past the fingertips, lie farther out than its contacts:
    :func:`bt_grasp.grasping.sixdof.widens_beyond_fingertips`) is dropped first: the squeeze would push it out of the
    hand as it lifts (a cylinder lying on its side, grasped above its equator)."""

    params = (
        Param("min_score", float, 0.5, "least score", minimum=0.0),
        Param("max_angle", float, 60.0, "most rotation from the gripper's current orientation, degrees", minimum=1.0, maximum=180.0),
        Param("angle_weight", float, 0.5, "rank: score minus this times angle / max_angle", minimum=0.0),
        Param("top_k", int, 100, "grasps kept, best ranked first", minimum=1),
        Param("lever_weight", float, 0.0, "rank: also minus this times the lever arm of the object's weight about the closing axis, "
              "metres (its cloud's centroid for the centre of mass; 0: not ranked by it)", minimum=0.0),
        Param("undercut", float, 0.0, "drop the grasps where the object's points up to this far beyond the fingertips, metres, lie "
              "farther out than the contacts (the pads above its widest part; 0: none dropped)", minimum=0.0, maximum=0.05),
    )
    reads = (Port("grasps", "grasps", "candidate grasps (GraspSet)"),)
    writes = (Port("kept", "grasps", "the kept grasps, best first"),)
    stage = "filter"

    def request(self) -> Callable[[], tuple[GraspSet, int]]:
        R_now = self.cell.kinematics.fk(self.cell.arm.joint_positions())[:3, :3]
        return partial(self._filter, self.read("grasps"), R_now)

    def _filter(self, grasps: GraspSet, R_now: np.ndarray) -> tuple[GraspSet, int]:
        from bt_grasp.grasping.sixdof import filter_grasps, widens_beyond_fingertips

        p, total = self.param, len(grasps)
        if p["undercut"] > 0 and grasps.object_points is not None:
            widens = widens_beyond_fingertips(grasps, grasps.object_points, p["undercut"])
            grasps = grasps.keep(~widens, "filter", f"the object widens within {p['undercut'] * 100:.1f} cm beyond the fingertips")
        kept = filter_grasps(grasps, R_now, p["min_score"], np.radians(p["max_angle"]), p["angle_weight"],
                             p["lever_weight"] if grasps.object_points is not None else 0.0)
        kept = kept.keep(np.arange(len(kept)) < p["top_k"], "filter", f"ranked below the best {p['top_k']}")
        if len(kept) == 0:
            raise PlanningFailed(ErrorCode.NO_GRASP, f"none of {total} grasps scores {p['min_score']} within {p['max_angle']:.0f} degrees"
                                 + (" where the object does not widen beyond the fingertips" if p["undercut"] > 0 else ""))
        return kept, total

    def finish(self, result: tuple[GraspSet, int]) -> Status:
        kept, total = result
        self.write("kept", kept)
        self.feedback_message = f"{len(kept)} of {total} grasps kept"
        return Status.SUCCESS


class SaveGraspPicture(PictureLeaf):
    """Draw a picture of the decision: the object's and the workspace's clouds, and the grasps coloured by their fate
    (kept, rejected by the filter, by the collision check, passed over by IK), in the camera's view and from above, as
    ``grasps_FRAME.png`` in the run's folder."""

    reads = (
        Port("frame", "frame", "the RGB-D frame"),
        Port("cloud", "object_cloud", "the object's points"),
        Port("workspace", "workspace_cloud", "the workspace's points"),
        Port("grasps", "grasps", "the grasps that reached the choice"),
        Port("grasp", "grasp", "the chosen grasp", optional=True),
    )
    picture = "grasps_{frame:05d}.png"

    def drawing(self, path: Path) -> Callable[[], Path]:
        from bt_grasp.pictures import grasp_picture

        return partial(grasp_picture, path, self.read("frame"), self.read("cloud"), self.read("workspace"), self.read("grasps"),
                       self.read("grasp", None))


SIXDOF_BEHAVIOURS = (ObjectCloud, WorkspaceCloud, EvaluateGrasps, FilterGrasps, SaveGraspPicture)
