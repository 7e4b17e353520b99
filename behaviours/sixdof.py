"""The 6-DoF pipeline's behaviours: object and workspace clouds, sampling, the thesis' filter, the cloud collision check, a picture.

The data between them, on the blackboard, all in the base frame: the
object's cloud N_f (``object_cloud``, with ``object_normals``), the
workspace cloud K_d (``workspace_cloud``), and one ``GraspSet`` that each
stage shrinks.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from py_trees.common import Status
from scipy import ndimage

from behaviours.cell import CellLeaf
from bt_grasp.tree.errors import ErrorCode
from bt_grasp.tree.spec import Param, Port


class ObjectCloud(CellLeaf):
    """The requested object's cloud: its mask (eroded off the edges, where depth belongs to what lies behind) back-projected
    into the base frame (N_r), statistical outliers removed (N_f), voxel-downsampled; and its normals, facing the camera."""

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

    def update(self) -> Status:
        from bt_grasp.perception import estimate_normals, frame_cloud, remove_outliers, voxel_downsample

        frame, mask = self.read("frame"), self.read("mask")
        if mask is None or not mask.any():
            return self.fail(ErrorCode.DETECTION_MISS, "the target was not detected in the latest frame")
        e = self.param["erode_px"]
        core = ndimage.binary_erosion(mask, iterations=e) if e else mask
        raw = frame_cloud(frame, core)
        if len(raw) < self.param["min_points"]:
            return self.fail(ErrorCode.CAMERA_FAULT, f"the target's mask holds {len(raw)} valid depth points (fewer than {self.param['min_points']})")
        cloud = raw[remove_outliers(raw, self.param["neighbours"], self.param["std_ratio"])]
        if self.param["voxel"] > 0:
            cloud = voxel_downsample(cloud, self.param["voxel"])
        if len(cloud) < self.param["min_points"]:
            return self.fail(ErrorCode.CAMERA_FAULT, f"{len(cloud)} of the target's points are left after filtering (fewer than {self.param['min_points']})")
        self.write("cloud", cloud)
        self.write("normals", estimate_normals(cloud, frame.T_base_cam[:3, 3]))
        self.feedback_message = f"{len(raw)} points, {len(cloud)} after outlier removal and downsampling"
        return Status.SUCCESS


class WorkspaceCloud(CellLeaf):
    """The workspace cloud K_d: the whole frame's depth (every ``stride``-th pixel, less the gripper's own fingers) in the
    base frame, voxel-downsampled."""

    params = (
        Param("stride", int, 2, "use every stride-th pixel of the depth image", minimum=1),
        Param("voxel", float, 0.008, "voxel edge of the downsampling, metres", minimum=0.0005),
    )
    reads = (Port("frame", "frame", "the RGB-D frame"),)
    writes = (Port("cloud", "workspace_cloud", "(K, 3) the workspace's points K_d, base frame, metres"),)
    stage = "collision"

    def update(self) -> Status:
        from bt_grasp.collision import without_own_gripper
        from bt_grasp.perception import frame_cloud, voxel_downsample

        frame = self.read("frame")
        raw = without_own_gripper(frame_cloud(frame, stride=self.param["stride"]), frame.T_base_cam)
        if len(raw) == 0:
            return self.fail(ErrorCode.CAMERA_FAULT, "the frame has no valid depth")
        cloud = voxel_downsample(raw, self.param["voxel"])
        self.write("cloud", cloud)
        self.feedback_message = f"{len(raw)} points, {len(cloud)} voxels"
        return Status.SUCCESS


class SampleGrasps(CellLeaf):
    """6-DoF grasps of the object from its cloud: the geometric sampler (:func:`bt_grasp.grasping.sixdof.sample_grasps`),
    or the learned one (:class:`bt_grasp.grasping.vae.GraspVAESampler`: ``proposals`` decoded grasps that pass the
    geometric sampler's hand test)."""

    params = (
        Param("generator", str, "geometric", "geometric: the antipodal sampler; learned: the VAE", choices=("geometric", "learned")),
        Param("weights", str, "weights/grasp_vae.pt", "the learned sampler's weights (from 'bt-grasp train sampler')"),
        Param("proposals", int, 2000, "grasps the learned sampler decodes", minimum=1),
        Param("samples", int, 300, "surface points the geometric sampler tries", minimum=1),
        Param("budget", float, 0.0, "seconds of sampling before it returns what it has (0: no limit; wall clock, so not deterministic)",
              minimum=0.0),
        Param("min_points", int, 15, "fewest object points between the pads", minimum=1),
        Param("seed", int, 0, "seed of the sampling (with the frame's index)"),
    )
    reads = (
        Port("frame", "frame", "the RGB-D frame the cloud is from (its camera position)"),
        Port("cloud", "object_cloud", "(M, 3) the object's points, base frame"),
        Port("normals", "object_normals", "(M, 3) their normals"),
    )
    writes = (Port("grasps", "grasps", "candidate grasps (GraspSet), best first"),)
    stage = "generate"

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.learned = None
        if self.param["generator"] == "learned":
            from bt_grasp.grasping.vae import GraspVAESampler

            self.learned = GraspVAESampler(self.param["weights"])

    def update(self) -> Status:
        from bt_grasp.grasping.sixdof import SamplerParams, sample_grasps

        frame = self.read("frame")
        rng = np.random.default_rng([self.param["seed"], frame.index])
        if self.learned is not None:
            grasps = self.learned.sample(self.read("cloud"), self.read("normals"), frame.T_base_cam[:3, 3], self.param["proposals"], rng,
                                         self.param["min_points"])
        else:
            params = SamplerParams(samples=self.param["samples"], min_points=self.param["min_points"], budget=self.param["budget"] or None)
            grasps = sample_grasps(self.read("cloud"), self.read("normals"), frame.T_base_cam[:3, 3], rng, params)
        if len(grasps) == 0:
            return self.fail(ErrorCode.NO_GRASP, "no hand fits the object's cloud")
        self.write("grasps", grasps)
        self.feedback_message = f"{len(grasps)} grasps, best score {grasps.scores[0]:.2f}"
        return Status.SUCCESS


class EvaluateGrasps(CellLeaf):
    """Score the sampled grasps with the learned evaluator (their success probability on the object's cloud), refine the
    best few on its gradient, best first.

    Only the ``top_k`` best by their present score are evaluated; the rest are dropped."""

    params = (
        Param("weights", str, "weights/evaluator.pt", "evaluator weights file (from 'bt-grasp train evaluator')"),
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

    def update(self) -> Status:
        from dataclasses import replace

        grasps = self.read("grasps")
        grasps = grasps.keep(np.arange(len(grasps)) < self.param["top_k"], "generate", f"beyond the best {self.param['top_k']} evaluated")
        cloud = self.read("cloud")
        scored = replace(grasps, scores=self.model.score(cloud, grasps.poses, grasps.widths), source=f"{grasps.source}+evaluator")
        scored = scored.sorted_by(-scored.scores)
        k = min(self.param["refine_top"], len(scored))
        if self.param["refine_steps"] and k:
            poses, scores = scored.poses.copy(), scored.scores.copy()
            poses[:k], scores[:k] = self.model.refine(cloud, poses[:k], scored.widths[:k], steps=self.param["refine_steps"])
            scored = replace(scored, poses=poses, scores=scores).sorted_by(-scores)
        self.write("scored", scored)
        self.feedback_message = f"{len(scored)} grasps evaluated, best {scored.scores[0]:.2f}" if len(scored) else "no grasp to evaluate"
        return Status.SUCCESS


class FilterGrasps(CellLeaf):
    """The thesis' filter: grasps scoring at least ``min_score`` within ``max_angle`` of the gripper's current orientation,
    ranked by score and orientation distance (:func:`bt_grasp.grasping.sixdof.filter_grasps`)."""

    params = (
        Param("min_score", float, 0.5, "least score", minimum=0.0),
        Param("max_angle", float, 60.0, "most rotation from the gripper's current orientation, degrees", minimum=1.0, maximum=180.0),
        Param("angle_weight", float, 0.5, "rank: score minus this times angle / max_angle", minimum=0.0),
        Param("top_k", int, 100, "grasps kept, best ranked first", minimum=1),
    )
    reads = (Port("grasps", "grasps", "candidate grasps (GraspSet)"),)
    writes = (Port("kept", "grasps", "the kept grasps, best first"),)
    stage = "filter"

    def update(self) -> Status:
        from bt_grasp.grasping.sixdof import filter_grasps

        grasps = self.read("grasps")
        R_now = self.cell.kinematics.fk(self.cell.arm.joint_positions())[:3, :3]
        kept = filter_grasps(grasps, R_now, self.param["min_score"], np.radians(self.param["max_angle"]), self.param["angle_weight"])
        kept = kept.keep(np.arange(len(kept)) < self.param["top_k"], "filter", f"ranked below the best {self.param['top_k']}")
        if len(kept) == 0:
            return self.fail(ErrorCode.NO_GRASP, f"none of {len(grasps)} grasps scores {self.param['min_score']} within {self.param['max_angle']:.0f} degrees")
        self.write("kept", kept)
        self.feedback_message = f"{len(kept)} of {len(grasps)} grasps kept"
        return Status.SUCCESS


class SaveGraspPicture(CellLeaf):
    """Write a picture of the decision: the object's and the workspace's clouds, and the grasps coloured by their fate
    (kept, rejected by the filter, by the collision check, passed over by IK), in the camera's view and from above."""

    params = (Param("out", str, "out/decisions", "folder for the images"),)
    reads = (
        Port("frame", "frame", "the RGB-D frame"),
        Port("cloud", "object_cloud", "the object's points"),
        Port("workspace", "workspace_cloud", "the workspace's points"),
        Port("grasps", "grasps", "the grasps that reached the choice"),
        Port("grasp", "grasp", "the chosen grasp", optional=True),
    )

    def update(self) -> Status:
        from pathlib import Path

        from bt_grasp.pictures import grasp_picture

        frame = self.read("frame")
        path = grasp_picture(Path(self.param["out"]) / f"grasps_{frame.index:05d}.png", frame, self.read("cloud"), self.read("workspace"),
                             self.read("grasps"), self.read("grasp", None))
        self.feedback_message = f"wrote {path}"
        return Status.SUCCESS


SIXDOF_BEHAVIOURS = (ObjectCloud, WorkspaceCloud, SampleGrasps, EvaluateGrasps, FilterGrasps, SaveGraspPicture)
