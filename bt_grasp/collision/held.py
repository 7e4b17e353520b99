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
    it, camera z, metres: the farther of the fingers' far end in the image (at every opening,
    :func:`~bt_grasp.collision.gripper.own_gripper_depth`) and the held object's box grown by ``margin`` metres (its
    farthest corner).  The box is fixed to the TCP and the camera to the flange, so this does not depend on where the
    arm is."""
    corners = (np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1], indexing="ij")).reshape(3, -1).T
               * (np.asarray(held.size) / 2.0 + margin))
    T_cam_box = invert(camera_pose_in_grasp_frame(spec, camera)) @ held.T_tcp_box
    box_far = float((corners @ T_cam_box[:3, :3].T + T_cam_box[:3, 3])[:, 2].max())
    return max(box_far, float(own_gripper_depth(np.asarray(K, dtype=np.float64), shape).max()))


def without_held_object(frame: Any, held: HeldObject, margin: float = HELD_MASK_MARGIN) -> tuple[Any, int]:
    """The wrist camera's ``frame`` (an RGB-D frame: ``depth`` (H, W) metres, 0 invalid; ``intrinsics.matrix``) with the
    hand and the object in it taken out of its depth: the near pixels, whose depth does not go beyond where the hand
    reaches (:func:`hand_reach`), become invalid (0), as a depth camera reports a pixel it has no depth for; the colour
    image is the camera's.  Every cloud, mask and detection placed from the frame then leaves them out.

    A look with an object in the hand is taken well above the scene (the flowing clearing tree's, at the observation
    pose, sees the table 0.6 m away or more), where nothing but the hand is that near; the single view the box was
    made of misses the object's far side, and one depth for the whole image masks that side too, as far as
    ``margin``.  Returns the frame and how many pixels were taken out."""
    depth = np.asarray(frame.depth)
    near = (depth > 0) & (depth <= hand_reach(held, frame.intrinsics.matrix, depth.shape, margin))
    return replace(frame, depth=np.where(near, np.float32(0.0), depth).astype(depth.dtype, copy=False)), int(np.count_nonzero(near))
