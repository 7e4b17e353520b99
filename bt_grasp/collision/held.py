"""The object in the hand, as the arm's collision model carries it: a box fixed to the TCP.

Once a hold is verified, the object's points (its cloud from the camera, or
the points a generator knew it by) are taken into the TCP frame at the grasp,
and their bounding box moves with the gripper in every later motion check
(:class:`~bt_grasp.collision.arm.ArmCheckers`).  Its underside stops a few
millimetres above the lowest point, so that the surface the object was
lifted from does not count as a collision; on every other side it is the
points' extent.  A motion that would carry it into the cell's known geometry
is refused at planning, naming what it would hit, instead of being stopped by
the arm.  (A single view misses the object's far side: the box is what was
seen.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from bt_grasp.collision.gripper import camera_pose_in_grasp_frame, own_gripper_depth
from bt_grasp.geometry import check_points, invert, pose
from bt_grasp.specs import D435, ROBOTIQ_2F140, D435Spec, Robotiq2F140Spec

#: How far above the object's lowest point the held box starts, metres: contact with what it rests on is not a collision.
SUPPORT_CLEARANCE = 0.006
#: How much the held box is grown for masking it out of a frame, metres: the box is what one view saw of the object,
#: and its unseen sides reach a little beyond it.
HELD_MASK_MARGIN = 0.03
#: Heights above the table at which the space the hand hides is taken as occupied, metres (a pile's objects stand up
#: to about 12 cm; three centimetres apart, no finger passes between them).
UNSEEN_HEIGHTS = (0.015, 0.045, 0.075, 0.105)


@dataclass(frozen=True)
class HeldObject:
    """A held object's box in the TCP (grasp) frame.

    Attributes:
        size: (3,) extents, metres.
        T_tcp_box: (4, 4) the box's centre and axes in the TCP frame.
        points: how many points it was made of.
    """

    size: tuple[float, float, float]
    T_tcp_box: np.ndarray
    points: int

    @classmethod
    def from_points(cls, points_base: np.ndarray, T_base_tcp: np.ndarray, support_clearance: float = SUPPORT_CLEARANCE) -> "HeldObject | None":
        """The box of an object's points (M, 3), base frame, seen from the TCP at ``T_base_tcp`` (4, 4) when it was
        grasped, less the band ``support_clearance`` metres above their lowest point (where it rested); None when fewer
        than 4 points are left."""
        points_base = check_points(points_base, "points_base")
        points_base = points_base[points_base[:, 2] > points_base[:, 2].min() + support_clearance] if len(points_base) else points_base
        if len(points_base) < 4:
            return None
        T_tcp_base = invert(np.asarray(T_base_tcp, dtype=np.float64))
        local = points_base @ T_tcp_base[:3, :3].T + T_tcp_base[:3, 3]
        lo, hi = local.min(axis=0), local.max(axis=0)
        return cls(tuple(float(v) for v in np.maximum(hi - lo, 1e-3)), pose(t=(lo + hi) / 2), len(points_base))

    def key(self) -> tuple[float, ...]:
        """A hashable identity, to the millimetre (for caching checkers)."""
        return tuple(np.round([*self.size, *self.T_tcp_box[:3, 3]], 3).tolist())


def hand_reach(held: HeldObject, K: np.ndarray, shape: tuple[int, int], margin: float = HELD_MASK_MARGIN,
               spec: Robotiq2F140Spec = ROBOTIQ_2F140, camera: D435Spec = D435) -> float:
    """How far from the wrist camera (intrinsics ``K`` (3, 3), image ``shape`` (H, W)) the hand reaches with the object in
    it, camera z, metres: the farthest of the fingers' far end in the image (at every opening,
    :func:`~bt_grasp.collision.gripper.own_gripper_depth`), the held object's box grown by ``margin`` metres (its
    farthest corner), and the sphere about the TCP that holds that box turned any way (an object may pivot between
    the fingers as it is lifted: a flat part taken by its edge swings down).  The box is fixed to the TCP and the camera
    to the flange, so this does not depend on where the arm is."""
    size = np.asarray(held.size)
    corners = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T * (size / 2.0 + margin)
    T_cam_tcp = invert(camera_pose_in_grasp_frame(spec, camera))
    T_cam_box = T_cam_tcp @ held.T_tcp_box
    box_far = float((corners @ T_cam_box[:3, :3].T + T_cam_box[:3, 3])[:, 2].max())
    turned = float(np.linalg.norm(held.T_tcp_box[:3, 3]) + np.linalg.norm(size) + margin)  # the box's far end, turned about the TCP
    return max(box_far, float(T_cam_tcp[2, 3]) + turned, float(own_gripper_depth(np.asarray(K, dtype=np.float64), shape).max()))


def held_object_pixels(held: HeldObject, K: np.ndarray, shape: tuple[int, int], margin: float = HELD_MASK_MARGIN,
                spec: Robotiq2F140Spec = ROBOTIQ_2F140, camera: D435Spec = D435) -> np.ndarray:
    """(H, W) bool: the wrist camera's pixels (intrinsics ``K`` (3, 3), image ``shape`` (H, W)) whose ray passes through
    the held object's box grown by ``margin`` metres.  What lies beyond it along them, the camera cannot see.  (The
    fingers hide some of the table in every frame, an empty hand's too; an observation pose is chosen so that they hide
    none of the workspace.)"""
    K = np.asarray(K, dtype=np.float64)
    h, w = int(shape[0]), int(shape[1])
    T_box_cam = invert(held.T_tcp_box) @ camera_pose_in_grasp_frame(spec, camera)
    half = np.asarray(held.size) / 2.0 + margin
    v, u = np.mgrid[0:h, 0:w]
    rays = np.stack(((u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((h, w))), axis=-1).reshape(-1, 3) @ T_box_cam[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        t1, t2 = (-half - T_box_cam[:3, 3]) / rays, (half - T_box_cam[:3, 3]) / rays  # each slab's entry and exit along each ray
    near, far = np.nanmax(np.minimum(t1, t2), axis=1), np.nanmin(np.maximum(t1, t2), axis=1)
    return (far >= np.maximum(near, 0.0)).reshape(h, w)


def unseen_behind_hand(frame: Any, held: HeldObject, floor_z: float, heights: tuple[float, ...] = UNSEEN_HEIGHTS, stride: int = 2,
                       margin: float = HELD_MASK_MARGIN) -> np.ndarray:
    """(N, 3) points, base frame, metres, standing for the space the hand hides from the wrist camera in ``frame`` (an
    RGB-D frame: ``intrinsics.matrix``, ``depth`` (H, W), ``T_base_cam`` (4, 4)): where the rays of every ``stride``-th
    pixel the held object covers (:func:`held_object_pixels`) cross the planes ``heights`` metres above the floor (``floor_z``, base
    frame: the table the scene stands on), beyond the hand.  Taken as occupied (added to the workspace cloud), they keep
    a grasp planned on the frame out of what an object the hand hid could fill."""
    K = np.asarray(frame.intrinsics.matrix, dtype=np.float64)
    hidden = held_object_pixels(held, K, frame.depth.shape, margin)[::stride, ::stride]
    v, u = np.nonzero(hidden)
    v, u = v * stride, u * stride
    T = np.asarray(frame.T_base_cam, dtype=np.float64)
    rays = np.stack(((u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(len(u))), axis=1) @ T[:3, :3].T  # camera z = 1: t is depth
    reach = hand_reach(held, K, frame.depth.shape, margin)
    points = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for height in heights:
            t = (floor_z + height - T[2, 3]) / rays[:, 2]
            keep = np.isfinite(t) & (t > reach)
            points.append(T[:3, 3] + t[keep, None] * rays[keep])
    return np.concatenate(points) if points else np.zeros((0, 3))


def without_held_object(frame: Any, held: HeldObject, margin: float = HELD_MASK_MARGIN) -> tuple[Any, int]:
    """The wrist camera's ``frame`` (an RGB-D frame: ``rgb`` (H, W, 3), ``depth`` (H, W) metres, 0 invalid;
    ``intrinsics.matrix``) with the hand and the object in it taken out: the near pixels, whose depth does not go beyond
    where the hand reaches (:func:`hand_reach`), get no depth (0, as a depth camera reports a pixel it has no depth for)
    and the colour of the scene behind them (the median colour of the other pixels: the table's, in a view of the
    table), so that neither a detector nor a cloud of the frame finds the object in the hand.

    A look with an object in the hand is taken well above the scene (the flowing clearing tree's, at the observation
    pose, sees the table 0.6 m away or more), where nothing but the hand is that near; the single view the box was
    made of misses the object's far side, and one depth for the whole image masks that side too, as far as
    ``margin``.  Returns the frame and how many pixels were taken out."""
    depth = np.asarray(frame.depth)
    near = (depth > 0) & (depth <= hand_reach(held, frame.intrinsics.matrix, depth.shape, margin))
    rgb = np.array(frame.rgb, copy=True)
    rest = rgb[(depth > 0) & ~near]
    if len(rest):
        rgb[near] = np.median(rest, axis=0).astype(rgb.dtype)
    masked = replace(frame, rgb=rgb, depth=np.where(near, np.float32(0.0), depth).astype(depth.dtype, copy=False))
    return masked, int(np.count_nonzero(near))


def with_depth(detections: list[Any], depth: np.ndarray, max_no_depth: float = 0.5) -> list[Any]:
    """The detections (``mask`` (H, W) bool, ``box`` (x0, y0, x1, y1) pixels) less those of which more than
    ``max_no_depth`` of the pixels have no depth (``depth`` (H, W) metres, 0 invalid): in a look with an object in the
    hand, masked out of the depth (:func:`without_held_object`), what the detector still finds there is the hand's, or
    an object the hand hides, which no cloud of the frame can place."""
    kept = []
    for d in detections:
        x0, y0, x1, y1 = d.box
        mask = d.mask[y0:y1, x0:x1]
        if np.count_nonzero(mask & (depth[y0:y1, x0:x1] <= 0)) <= max_no_depth * np.count_nonzero(mask):
            kept.append(d)
    return kept
