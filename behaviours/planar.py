"""GG-CNN grasp generation as a behaviour: from the latest frame to a ranked GraspSet in the base frame."""

from __future__ import annotations

from typing import Any

import numpy as np
from py_trees.common import Status
from scipy import ndimage

from behaviours.cell import CellLeaf, CloudCollisions, MotionLeaf, approach_check_params
from bt_grasp.grasping.planar import (
    crop_window,
    grasp_maps,
    inpaint_depth,
    local_maxima,
    mask_extent,
    network_input,
    planar_grasps,
    plane_depth,
    selective_depth,
    window_on_mask,
)
from bt_grasp.collision import own_gripper_depth
from bt_grasp.detection.detector import not_own_gripper
from bt_grasp.geometry import project_points
from bt_grasp.motion import JointTrajectory, PlanningError
from bt_grasp.perception import fill_depth_holes
from bt_grasp.tree.errors import ErrorCode
from bt_grasp.tree.spec import Param, Port


class PlanarGrasps(CellLeaf):
    """Top-down grasps from GG-CNN on a 300x300 depth window, the k best local maxima of its quality map.

    With a ``mask`` (the requested object's pixels, from detection), the
    depth GG-CNN sees is the live depth on the mask and the empty table
    elsewhere (computed from the table's known height), and the window is
    centred on the mask, and grasp centres are kept on the mask (and
    ``mask_margin`` pixels around it): GG-CNN cannot propose a grasp on
    another object, nor on the table beside the target.
    """

    params = (
        Param("weights", str, "weights/ggcnn.pt", "GG-CNN weights file (from 'bt-grasp train ggcnn')"),
        Param("top_k", int, 10, "grasps returned, best first", minimum=1),
        Param("min_quality", float, 0.05, "least smoothed quality of a grasp", minimum=0.0),
        Param("depth_offset", float, 0.02, "how far below the grasped surface the TCP goes, metres", minimum=0.0),
        Param("table_z", float, 0.0, "height of the table top in the base frame, metres"),
        Param("mask_margin", int, 0, "pixels around the mask where a grasp centre may also lie", minimum=0),
    )
    reads = (
        Port("frame", "frame", "the RGB-D frame"),
        Port("mask", "target_mask", "(H, W) bool pixels of the requested object", optional=True),
    )
    writes = (Port("grasps", "grasps", "candidate grasps (GraspSet), best first"),)
    stage = "generate"

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        import torch

        from bt_grasp.grasping.ggcnn import InferenceGGCNN, load_ggcnn

        self.model = InferenceGGCNN(load_ggcnn(self.param["weights"])).to(memory_format=torch.channels_last)
        self._torch = torch

    def update(self) -> Status:
        frame = self.read("frame")
        K = frame.intrinsics.matrix
        depth = frame.depth
        mask = self.read("mask", None)
        if mask is not None:
            if not mask.any():
                return self.fail(ErrorCode.DETECTION_MISS, "the target's mask is empty")
            window = window_on_mask(mask)
            K_window = K.copy()
            K_window[:2, 2] -= (window.left, window.top)
            empty = plane_depth((window.size, window.size), K_window, frame.T_base_cam, self.param["table_z"])  # I_0 of the window only
            crop = selective_depth(window.crop(depth), empty, window.crop(mask))
        else:
            window = crop_window(depth.shape, depth.shape[0] / 2, depth.shape[1] / 2)
            crop = window.crop(depth)
        try:
            crop = inpaint_depth(crop)
        except ValueError as exc:
            return self.fail(ErrorCode.CAMERA_FAULT, f"no usable depth in the GG-CNN window: {exc}")
        x = self._torch.from_numpy(network_input(crop)[None, None]).contiguous(memory_format=self._torch.channels_last)
        with self._torch.inference_mode():
            raw = self.model(x)[0].contiguous().numpy()
        quality, angle, width_px = grasp_maps(raw, window.size)
        if mask is not None:  # grasps on the object only: GG-CNN may still see a weak grasp in the flat table around it
            keep, margin = window.crop(mask), self.param["mask_margin"]
            quality = quality * (ndimage.binary_dilation(keep, iterations=margin) if margin else keep)  # (iterations=0 dilates without end)
        peaks = local_maxima(quality, self.param["top_k"], threshold=self.param["min_quality"])
        grasps = planar_grasps(peaks, quality, angle, width_px, crop, window, K, frame.T_base_cam, self.param["table_z"], self.param["depth_offset"])
        if len(grasps) == 0:
            return self.fail(ErrorCode.NO_GRASP, f"GG-CNN found no grasp above quality {self.param['min_quality']}")
        self.write("grasps", grasps)
        self.feedback_message = f"{len(grasps)} grasps, best quality {grasps.scores[0]:.2f}"
        return Status.SUCCESS


class Detect(CellLeaf):
    """Find the requested class in the latest frame; its mask goes to the blackboard.

    The frame goes to the detector as its training images were, with the
    robot's own gripper in view (depth holes filled); detections that lie
    mostly on the gripper's own pixels are then dropped.
    """

    params = (
        Param("weights", str, "weights/detector.pt", "detector weights file (from 'bt-grasp train detector')"),
        Param("min_score", float, 0.5, "least score of a detection", minimum=0.0, maximum=1.0),
        Param("max_own_share", float, 0.5, "a detection more than this share of whose pixels are the robot's own gripper is dropped",
              minimum=0.0, maximum=1.0),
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

        self.detector = self.cell.wrap_detector(SegmentationDetector(self.param["weights"], min_score=self.param["min_score"]))
        intrinsics = getattr(self.cell.camera, "intrinsics", None)
        if intrinsics is not None:  # the gripper's image is computed once per camera: before the first frame, not in it
            own_gripper_depth(intrinsics.matrix, (intrinsics.height, intrinsics.width))

    def update(self) -> Status:
        frame, target = self.read("frame"), self.read("target")
        if target not in self.detector.classes:
            return self.fail(ErrorCode.DETECTION_MISS, f"the detector does not know '{target}' (classes: {', '.join(self.detector.classes)})")
        try:
            depth = fill_depth_holes(frame.depth)  # the detector was trained on whole depth: holes look like shapes to it
        except ValueError as exc:
            return self.fail(ErrorCode.CAMERA_FAULT, f"frame {frame.index}: {exc}")
        own = own_gripper_depth(frame.intrinsics.matrix, frame.depth.shape)  # the open fingers look like objects against a dark bed
        detections = not_own_gripper(self.detector.detect(frame.rgb, depth), frame.depth, own, self.param["max_own_share"])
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
        window = crop_window(mask.shape, row, col)
        fits = window.contains(top, left, m) and window.contains(bottom, right, m)
        fits = fits and top >= m and left >= m and bottom < h - m and right < w - m
        if fits:
            self.feedback_message = "the target fits the window"
            return Status.SUCCESS
        return self.fail(ErrorCode.FAILED, "the target is not inside the GG-CNN window")


class Realign(MotionLeaf):
    """Move the camera over the target: the observation pose's view, re-centred on the target's pixels.

    When that view is out of the arm's reach, nearer views along the same
    line of sight are tried (:attr:`VIEW_SCALES` of the observation distance).
    """

    #: Camera distances tried, as fractions of the observation pose's distance to its target.
    VIEW_SCALES = (1.0, 0.85, 0.7)

    reads = (Port("frame", "frame", "the frame the mask is from"), Port("mask", "target_mask", "(H, W) bool pixels of the requested object"))

    def plan(self) -> JointTrajectory:
        from bt_grasp.collision import camera_pose_in_grasp_frame
        from bt_grasp.geometry import invert, look_at
        from bt_grasp.perception import depth_to_points

        frame, mask = self.read("frame"), self.read("mask")
        points = depth_to_points(frame.depth, frame.intrinsics.matrix, mask)
        if len(points) == 0:
            raise PlanningError("the target's mask has no valid depth")
        target = frame.T_base_cam[:3, :3] @ np.median(points, axis=0) + frame.T_base_cam[:3, 3]
        scene = self.cell.scene
        offset = np.array(scene.observe_eye) - np.array(scene.observe_target)
        for scale in self.VIEW_SCALES:  # the observation's view first, then nearer ones, which the arm reaches further out
            T_tcp = look_at(target + scale * offset, target) @ invert(camera_pose_in_grasp_frame())
            solutions = self.cell.kinematics.ik(T_tcp, q_ref=self.joints())
            if solutions.reachable[0]:
                self.feedback_message = f"view at {scale:.0%} of the observation distance"
                return self.joints_to(solutions.best()[0])
        raise PlanningError(f"no view over the target at {', '.join(f'{s:.0%}' for s in self.VIEW_SCALES)} of the observation distance is in reach")


class FilterCollisions(CloudCollisions):
    """Drop the grasps whose open gripper, at the grasp or on its way in from the pre-grasp, would touch the scene seen
    in the frame (neighbours, bins, the object itself).

    The cloud is the frame's depth around the grasps (the region their
    gripper can reach, every ``stride``-th pixel), in the base frame, less the
    gripper's own fingers and the table itself: a planar grasp's height is
    clamped so that the fingertips clear the table (see
    :data:`~bt_grasp.grasping.planar.MIN_TCP_HEIGHT`), and the sensor's
    noise on the table would otherwise reject every low grasp.
    """

    params = (
        *approach_check_params(0.04),
        Param("stride", int, 2, "use every stride-th pixel of the depth image", minimum=1),
        Param("reach_px", int, 200, "pixels around the grasps' centres that the gripper can touch", minimum=10),
        Param("table_z", float, 0.0, "height of the table top in the base frame, metres"),
        Param("table_tolerance", float, 0.01, "points this close above the table are the table, metres", minimum=0.0),
    )
    reads = (Port("frame", "frame", "the RGB-D frame"), Port("grasps", "grasps", "candidate grasps (GraspSet)"))

    def cloud(self, grasps: Any) -> np.ndarray:
        from bt_grasp.collision import without_own_gripper
        from bt_grasp.perception import frame_cloud
        frame = self.read("frame")
        uv = project_points(grasps.poses[:, :3, 3], frame.intrinsics.matrix, frame.T_base_cam)
        r = self.param["reach_px"]
        window = (np.nanmin(uv[:, 1]) - r, np.nanmax(uv[:, 1]) + r, np.nanmin(uv[:, 0]) - r, np.nanmax(uv[:, 0]) + r)
        cloud = frame_cloud(frame, stride=self.param["stride"], window=window)
        return without_own_gripper(cloud[cloud[:, 2] > self.param["table_z"] + self.param["table_tolerance"]], frame.T_base_cam)


class SaveDecision(CellLeaf):
    """Write an annotated image of the decision: detections, the GG-CNN window, kept and chosen grasps (for people)."""

    params = (Param("out", str, "out/decisions", "folder for the images"),)
    reads = (
        Port("frame", "frame", "the RGB-D frame"),
        Port("detections", "detections", "the detections of the frame", optional=True),
        Port("mask", "target_mask", "the target's pixels", optional=True),
        Port("grasps", "grasps", "candidate grasps", optional=True),
        Port("grasp", "grasp", "the chosen grasp", optional=True),
    )

    def update(self) -> Status:
        from pathlib import Path

        from PIL import Image, ImageDraw

        frame = self.read("frame")
        image = Image.fromarray(frame.rgb)
        draw = ImageDraw.Draw(image)
        for d in self.read("detections", None) or []:
            draw.rectangle(d.box, outline=(255, 255, 0), width=2)
            draw.text((d.box[0] + 2, max(d.box[1] - 12, 0)), f"{d.cls} {d.score:.2f}", fill=(255, 255, 0))
        mask = self.read("mask", None)
        if mask is not None and mask.any():
            w = window_on_mask(mask)
            draw.rectangle((w.left, w.top, w.left + w.size, w.top + w.size), outline=(0, 160, 255), width=1)
        grasps = self.read("grasps", None)
        chosen = self.read("grasp", None)
        items = [] if grasps is None else [(T, w, (255, 80, 80)) for T, w in zip(grasps.poses, grasps.widths)]
        if chosen is not None:
            items.append((chosen.T_base_grasp, chosen.width, (0, 255, 0)))
        for T, width, colour in items:
            ends = project_points(np.stack([T[:3, 3] - T[:3, 0] * width / 2, T[:3, 3] + T[:3, 0] * width / 2]), frame.intrinsics.matrix,
                                  frame.T_base_cam)
            draw.line([tuple(e) for e in ends], fill=colour, width=3 if colour == (0, 255, 0) else 1)
        folder = Path(self.param["out"])
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"decision_{frame.index:05d}.png"
        image.save(path)
        self.feedback_message = f"wrote {path}"
        return Status.SUCCESS


PLANAR_BEHAVIOURS = (PlanarGrasps, Detect, InWindow, Realign, FilterCollisions, SaveDecision)
