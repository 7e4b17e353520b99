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

from dataclasses import dataclass

import numpy as np

from bt_grasp.geometry import check_points, invert, pose

#: How far above the object's lowest point the held box starts, metres: contact with what it rests on is not a collision.
SUPPORT_CLEARANCE = 0.006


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
