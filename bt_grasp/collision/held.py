"""The object in the hand, as the arm's collision model carries it: a box fixed to the TCP.

Once a hold is verified, the object's points (its cloud from the camera, or
the points a generator knew it by) are taken into the TCP frame at the grasp,
and their bounding box, shrunk by a few millimetres so that the surface it
was lifted from does not count as a collision, moves with the gripper in every
later motion check (:class:`~bt_grasp.collision.arm.ArmCheckers`).  A motion
that would carry it into the cell's known geometry is refused at planning,
naming what it would hit, instead of being stopped by the arm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bt_grasp.geometry import check_points, invert, pose

#: How much the held box is shrunk on every side, metres: contact with what it rests on or leans against is not a collision.
HELD_SHRINK = 0.006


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
    def from_points(cls, points_base: np.ndarray, T_base_tcp: np.ndarray, shrink: float = HELD_SHRINK) -> "HeldObject | None":
        """The box of an object's points (M, 3), base frame, seen from the TCP at ``T_base_tcp`` (4, 4) when it was
        grasped; None when there are fewer than 4 points or the box shrinks to nothing."""
        points_base = check_points(points_base, "points_base")
        if len(points_base) < 4:
            return None
        T_tcp_base = invert(np.asarray(T_base_tcp, dtype=np.float64))
        local = points_base @ T_tcp_base[:3, :3].T + T_tcp_base[:3, 3]
        lo, hi = local.min(axis=0) + shrink, local.max(axis=0) - shrink
        if np.any(hi <= lo):
            return None
        return cls(tuple(float(v) for v in hi - lo), pose(t=(lo + hi) / 2), len(points_base))

    def key(self) -> tuple[float, ...]:
        """A hashable identity, to the millimetre (for caching checkers)."""
        return tuple(np.round([*self.size, *self.T_tcp_box[:3, 3]], 3).tolist())
