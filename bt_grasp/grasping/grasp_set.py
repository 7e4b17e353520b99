"""The one grasp type that flows from generation to execution.

Grasp frame (stated once, here): origin at the TCP, the centre between the
finger pads; z is the approach direction (from the palm towards the object);
x is the closing direction (the finger baseline); y = z x x, so that the
rotation is ``R = [b, a x b, a]`` with approach ``a`` and baseline ``b``, as
in Contact-GraspNet.  A planar grasp is a grasp whose approach is fixed
(straight down onto the table).

A :class:`GraspSet` holds N grasps as arrays (poses in the base frame,
widths, scores) and, for every stage that shrank it, how many grasps that
stage rejected and why.  Stages never invent their own format: they call
:meth:`GraspSet.keep` or :meth:`GraspSet.sorted_by`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from bt_grasp.geometry import check_poses
from bt_grasp.specs import ROBOTIQ_2F140

#: How much wider than a grasp the fingers open for its approach when no check has set the opening, metres.
DEFAULT_OPENING_MARGIN = 0.04


def approach_openings(widths: np.ndarray, margin: float | np.ndarray) -> np.ndarray:
    """(N,) the fingers' opening on the approach of grasps of ``widths``: each width plus ``margin`` (a scalar or (N,)),
    at most the stroke, metres."""
    return np.minimum(np.asarray(widths, dtype=np.float64) + np.asarray(margin, dtype=np.float64), ROBOTIQ_2F140.stroke)


@dataclass(frozen=True)
class Rejection:
    """What one stage removed from a grasp set: how many, why, and the grasps themselves (for pictures of the decision).

    Attributes:
        poses: (count, 4, 4) the rejected ``T_base_grasp``.
        widths: (count,) their widths, metres.
    """

    stage: str
    count: int
    reason: str
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 4)), repr=False, compare=False)
    widths: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False, compare=False)


@dataclass(frozen=True)
class GraspSet:
    """N grasps in the base frame.

    Attributes:
        poses: (N, 4, 4) ``T_base_grasp``.
        widths: (N,) object width between the pads, metres.
        scores: (N,) quality, higher is better.
        source: the generator that proposed them.
        rejections: each stage's rejections so far, in order.
        openings: (N,) how far the fingers open on each grasp's approach,
            metres: set by the check that cleared that opening
            (:meth:`with_openings`), so that the motion opens exactly as
            wide as was checked; until then each width plus
            :data:`DEFAULT_OPENING_MARGIN`.
        object_points: (M, 3) the object's points these grasps are of, base
            frame, metres, when the generator knew them (its cloud); once held,
            the object is carried in the arm's collision model from them.
    """

    poses: np.ndarray
    widths: np.ndarray
    scores: np.ndarray
    source: str = ""
    rejections: tuple[Rejection, ...] = field(default_factory=tuple)
    openings: np.ndarray | None = field(default=None, repr=False)
    object_points: np.ndarray | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.poses)
        if n:
            check_poses(self.poses, "GraspSet.poses")
        if self.poses.shape != (n, 4, 4) or self.widths.shape != (n,) or self.scores.shape != (n,):
            raise ValueError(f"GraspSet arrays disagree: poses {self.poses.shape}, widths {self.widths.shape}, scores {self.scores.shape}")
        if self.openings is None:
            object.__setattr__(self, "openings", approach_openings(self.widths, DEFAULT_OPENING_MARGIN))
        elif self.openings.shape != (n,):
            raise ValueError(f"GraspSet.openings of shape {self.openings.shape} for {n} grasps")

    def _derived(self, **changes: object) -> "GraspSet":
        """This set with ``changes`` to its fields, made from its own checked arrays (a subset, an order, other openings or
        object points): the poses are not checked again (a check of thousands of rotations per stage costs milliseconds)."""
        out = copy.copy(self)
        for name, value in changes.items():
            object.__setattr__(out, name, value)
        return out

    def with_openings(self, margin: float | np.ndarray) -> "GraspSet":
        """The same grasps, opening ``margin`` metres (one for all, or (N,) one each) wider than each width on the approach
        (at most the stroke)."""
        if np.ndim(margin) and np.shape(margin) != (len(self),):
            raise ValueError(f"opening margins of shape {np.shape(margin)} for {len(self)} grasps")
        return self._derived(openings=approach_openings(self.widths, margin))

    def of_object(self, points_base: np.ndarray | None) -> "GraspSet":
        """The same grasps, with the (M, 3) points of the object they are of, base frame."""
        return self._derived(object_points=None if points_base is None else np.asarray(points_base, dtype=np.float64).reshape(-1, 3))

    @classmethod
    def empty(cls, source: str = "") -> "GraspSet":
        return cls(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0), source)

    @classmethod
    def of(cls, poses: np.ndarray, widths: np.ndarray, scores: np.ndarray | None = None, source: str = "") -> "GraspSet":
        """A grasp set from array-likes (scores default to 1)."""
        poses = np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
        widths = np.asarray(widths, dtype=np.float64).reshape(-1)
        scores = np.ones(len(poses)) if scores is None else np.asarray(scores, dtype=np.float64).reshape(-1)
        return cls(poses, widths, scores, source)

    def __len__(self) -> int:
        return len(self.poses)

    def keep(self, mask: np.ndarray, stage: str, reason: str) -> "GraspSet":
        """The grasps where ``mask`` is true; the others are recorded as rejected by ``stage`` for ``reason``."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (len(self),):
            raise ValueError(f"stage '{stage}': mask of shape {mask.shape} for {len(self)} grasps")
        rejected = Rejection(stage, int((~mask).sum()), reason, self.poses[~mask], self.widths[~mask])
        return self._derived(poses=self.poses[mask], widths=self.widths[mask], scores=self.scores[mask], rejections=(*self.rejections, rejected),
                             openings=self.openings[mask])

    def sorted_by(self, key: np.ndarray) -> "GraspSet":
        """The grasps ordered by ascending ``key`` (N,)."""
        key = np.asarray(key)
        if key.shape != (len(self),):
            raise ValueError(f"sort key of shape {key.shape} for {len(self)} grasps")
        order = np.argsort(key, kind="stable")
        return self._derived(poses=self.poses[order], widths=self.widths[order], scores=self.scores[order], openings=self.openings[order])

    def summary(self) -> dict[str, object]:
        """A small description for logs: count, source, best score, and the rejections."""
        return {
            "count": len(self),
            "source": self.source,
            "best_score": float(self.scores.max()) if len(self) else None,
            "rejected": [{"stage": r.stage, "count": r.count, "reason": r.reason} for r in self.rejections],
        }


@dataclass(frozen=True)
class PlannedGrasp:
    """The grasp chosen for execution, with the joints that reach it.

    Attributes:
        T_base_grasp: (4, 4) the grasp pose.
        width: object width between the pads, metres.
        q_pregrasp: (6,) joints at the pre-grasp pose (backed off along the approach), radians.
        q_grasp: (6,) joints at the grasp pose, radians.
        pregrasp_distance: how far the pre-grasp is backed off, metres.
        opening: how far the fingers open for the approach, metres (the opening its checks cleared).
        object_points: (M, 3) the object's points, base frame, when known (see :attr:`GraspSet.object_points`).
    """

    T_base_grasp: np.ndarray
    width: float
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray
    pregrasp_distance: float
    opening: float
    object_points: np.ndarray | None = field(default=None, repr=False, compare=False)
