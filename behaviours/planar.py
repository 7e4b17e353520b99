"""The planar pipeline's behaviours: detection, the GG-CNN window and realignment, the frame's collision check, a picture.

GG-CNN itself is a planner (``GenerateGrasps`` with ``planner: ggcnn``, :class:`bt_grasp.planning.generators.GGCNNPlanner`).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from py_trees.common import Status

from behaviours.cell import HELD, CellComputeLeaf, CellLeaf, CloudCollisions, MotionLeaf, PictureLeaf, approach_check_params
from bt_grasp.collision import own_gripper_depth
from bt_grasp.detection.detector import not_own_gripper
from bt_grasp.geometry import project_points
from bt_grasp.grasping import GraspSet
from bt_grasp.grasping.planar import crop_window, mask_extent
from bt_grasp.motion import JointTrajectory, PlanningError, plan_joint_motion
from bt_grasp.perception import fill_depth_holes
from bt_grasp.planning import TABLE_Z, ViewPlanner
from bt_grasp.tree.errors import ErrorCode, PlanningFailed
from bt_grasp.tree.spec import Param, Port


class Detect(CellComputeLeaf):
    """Find the requested class in the latest frame; its mask goes to the blackboard.

    The frame goes to the detector as its training images were, with the
    robot's own gripper in view (depth holes filled); detections that lie
    mostly on the gripper's own pixels are then dropped.
    """

    params = (
        Param("weights", str, "weights/detector.pt", "detector weights file (from 'bt-grasp train detector')", weights="detector"),
        Param("min_score", float, 0.5, "least score of a detection", minimum=0.0, maximum=1.0),
        Param("max_own_share", float, 0.5, "a detection more than this share of whose pixels are the robot's own gripper is dropped",
              minimum=0.0, maximum=1.0),
        Param("split_jump", float, 0.0, "depth step, metres, along which touching objects of one class are cut into separate "
              "detections (0: not cut; 0.01 cuts this cell's objects, and some objects' own steps too)", minimum=0.0),
        Param("max_no_depth", float, 1.0, "a detection more than this share of whose pixels have no depth is dropped (a look with an "
              "object in the hand, masked out of the depth: Observe mask_held); 1: none dropped", minimum=0.0, maximum=1.0),
    )
    reads = (Port("frame", "frame", "the RGB-D frame"), Port("target", "target", "the requested class"))
    writes = (
        Port("mask", "target_mask", "(H, W) bool pixels of the requested object (None after a miss)"),
        Port("detections", "detections", "every detection of the frame"),
    )
    stage = "detect"

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        from bt_grasp.detection import SegmentationDetector

        self.detector = self.cell.wrap_detector(SegmentationDetector(self.param["weights"], min_score=self.param["min_score"],
                                                                     split_jump=self.param["split_jump"]))
        intrinsics = getattr(self.cell.camera, "intrinsics", None)
        if intrinsics is not None:  # the gripper's image is computed once per camera: before the first frame, not in it
            own_gripper_depth(intrinsics.matrix, (intrinsics.height, intrinsics.width))

    def request(self) -> Callable[[], list[Any]]:
        frame, target = self.read("frame"), self.read("target")
        if target not in self.detector.classes:
            raise PlanningFailed(ErrorCode.DETECTION_MISS, f"the detector does not know '{target}' (classes: {', '.join(self.detector.classes)})")
        self._frame, self._target = frame, target
        return partial(self._detect, frame)

    def _detect(self, frame: Any) -> list[Any]:
        try:
            depth = fill_depth_holes(frame.depth)  # the detector was trained on whole depth: holes look like shapes to it
        except ValueError as exc:
            raise PlanningFailed(ErrorCode.CAMERA_FAULT, f"frame {frame.index}: {exc}") from None
        own = own_gripper_depth(frame.intrinsics.matrix, frame.depth.shape)  # the open fingers look like objects against a dark bed
        detections = not_own_gripper(self.detector.detect(frame.rgb, depth), frame.depth, own, self.param["max_own_share"])
        if self.param["max_no_depth"] < 1.0:
            from bt_grasp.collision.held import with_depth

            detections = with_depth(detections, frame.depth, self.param["max_no_depth"])
        return detections

    def finish(self, detections: list[Any]) -> Status:
        frame, target = self._frame, self._target
        self.write("detections", detections)
        mine = [d for d in detections if d.cls == target]
        if not mine:
            self.write("mask", None)  # an older mask belongs to another frame
            seen = ", ".join(sorted({d.cls for d in detections})) or "nothing"
            return self.fail(ErrorCode.DETECTION_MISS, f"no {target} in frame {frame.index} (saw {seen})")
        self.write("mask", mine[0].mask)
        self.feedback_message = f"{target} at {mine[0].box} ({mine[0].score:.2f})"
        return Status.SUCCESS


class InWindow(CellLeaf):
    """Succeed when the target's mask fits in one GG-CNN window with a margin; fail otherwise (so a fallback realigns)."""

    params = (Param("margin", int, 20, "pixels the mask must stay inside the window's and the image's edges", minimum=0),)
    reads = (Port("mask", "target_mask", "(H, W) bool pixels of the requested object"),)
    stage = "detect"

    def update(self) -> Status:
        mask = self.read("mask")
        if mask is None:
            return self.fail(ErrorCode.DETECTION_MISS, "the target was not detected in the latest frame")
        if not mask.any():
            return self.fail(ErrorCode.DETECTION_MISS, "the target's mask is empty")
        row, col, (top, left, bottom, right) = mask_extent(mask)
        m, (h, w) = self.param["margin"], mask.shape
        try:
            window = crop_window(mask.shape, row, col)
        except ValueError as exc:  # a camera whose image is smaller than GG-CNN's window
            return self.fail(ErrorCode.CAMERA_FAULT, str(exc))
        fits = window.contains(top, left, m) and window.contains(bottom, right, m)
        fits = fits and top >= m and left >= m and bottom < h - m and right < w - m
        if fits:
            self.feedback_message = "the target fits the window"
            return Status.SUCCESS
        return self.fail(ErrorCode.FAILED, "the target is not inside the GG-CNN window")


class Realign(MotionLeaf):
    """Move the camera over the target: the cell's observation view (its line of sight), re-centred on the target's
    pixels (:class:`bt_grasp.planning.ViewPlanner`).

    When that view is out of the arm's reach, nearer views along the same
    line of sight are tried (the planner's scales of the observation distance).
    """

    reads = (Port("frame", "frame", "the frame the mask is from"), Port("mask", "target_mask", "(H, W) bool pixels of the requested object"),
             HELD)

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        view = self.cell.observe_view
        if view is None:
            raise RuntimeError(f"behaviour '{self.path}' (Realign) needs the cell's observation view (Cell.observe_view)")
        self.planner = ViewPlanner(self.cell.kinematics, view.offset, self.cell.T_tcp_cam)

    def motion(self, q: np.ndarray) -> Callable[[], JointTrajectory]:
        return partial(self._view, self.read("frame"), self.read("mask"), q)

    def _view(self, frame: Any, mask: np.ndarray, q: np.ndarray) -> tuple[JointTrajectory, str]:
        from bt_grasp.perception import depth_to_points

        points = depth_to_points(frame.depth, frame.intrinsics.matrix, mask)
        if len(points) == 0:
            raise PlanningError("the target's mask has no valid depth")
        target = frame.T_base_cam[:3, :3] @ np.median(points, axis=0) + frame.T_base_cam[:3, 3]
        q_view, scale = self.planner(target, q)
        return plan_joint_motion(np.stack([q, q_view]), self.cell.limits), f"view at {scale:.0%} of the observation distance"


class FilterCollisions(CloudCollisions):
    """Drop the grasps whose open gripper, at the grasp or on its way in from the pre-grasp, would touch the scene seen
    in the frame (neighbours, bins, the object itself).

    The cloud is the frame's depth around the grasps (the region their
    gripper can reach, every ``stride``-th pixel), in the base frame, less the
    gripper's own fingers and the table itself: a planar grasp's height is
    clamped so that the fingertips clear the table (see
    :data:`~bt_grasp.grasping.planar.MIN_TCP_HEIGHT`), and the sensor's
    noise on the table would otherwise reject every low grasp.

    No object's points are taken out, the target's included (its mask plays
    no part here: the fingers open wider than it, so its own points lie
    between them): a neighbour that touches the target stays in the cloud,
    and a grasp whose open gripper would pass through it is rejected, not
    ranked (tests/test_clutter_perception.py).
    """

    params = (
        *approach_check_params(0.04),
        Param("stride", int, 2, "use every stride-th pixel of the depth image", minimum=1),
        Param("reach_px", int, 200, "pixels around the grasps' centres that the gripper can touch", minimum=10),
        TABLE_Z,
        Param("table_tolerance", float, 0.01, "points this close above the table are the table, metres", minimum=0.0),
    )
    reads = (Port("frame", "frame", "the RGB-D frame"), Port("grasps", "grasps", "candidate grasps (GraspSet)"))

    def cloud(self, grasps: GraspSet) -> Callable[[], np.ndarray]:
        return partial(self._frame_cloud, self.read("frame"), grasps)

    def _frame_cloud(self, frame: Any, grasps: GraspSet) -> np.ndarray:
        from bt_grasp.collision import without_own_gripper
        from bt_grasp.perception import frame_cloud

        uv = project_points(grasps.poses[:, :3, 3], frame.intrinsics.matrix, frame.T_base_cam)
        r = self.param["reach_px"]
        window = (np.nanmin(uv[:, 1]) - r, np.nanmax(uv[:, 1]) + r, np.nanmin(uv[:, 0]) - r, np.nanmax(uv[:, 0]) + r)
        cloud = frame_cloud(frame, stride=self.param["stride"], window=window)
        return without_own_gripper(cloud[cloud[:, 2] > self.param["table_z"] + self.param["table_tolerance"]], frame.T_base_cam)


class SaveDecision(PictureLeaf):
    """Draw an annotated image of the decision: detections, the GG-CNN window, kept and chosen grasps (for people), as
    ``decision_FRAME.png`` in the run's folder."""

    reads = (
        Port("frame", "frame", "the RGB-D frame"),
        Port("detections", "detections", "the detections of the frame", optional=True),
        Port("mask", "target_mask", "the target's pixels", optional=True),
        Port("grasps", "grasps", "candidate grasps", optional=True),
        Port("grasp", "grasp", "the chosen grasp", optional=True),
    )
    picture = "decision_{frame:05d}.png"

    def drawing(self, path: Path) -> Callable[[], Path]:
        from bt_grasp.pictures import decision_picture

        return partial(decision_picture, path, self.read("frame"), self.read("detections", None) or [], self.read("mask", None),
                       self.read("grasps", None), self.read("grasp", None))


PLANAR_BEHAVIOURS = (Detect, InWindow, Realign, FilterCollisions, SaveDecision)
