"""What a grasp generator sees, and the one shape every generator has.

A grasp planner is a plain callable: a :class:`GraspObservation` in, a
:class:`~bt_grasp.grasping.GraspSet` out (best first), as VGN's planners are
(:mod:`bt_grasp.planning` registers them by name).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from bt_grasp.errors import ErrorCode, PlanningFailed
from bt_grasp.grasping.grasp_set import GraspSet

#: Observation fields a planner may need, and the error code when one is missing.
_MISSING = {"frame": ErrorCode.CAMERA_FAULT, "mask": ErrorCode.DETECTION_MISS, "cloud": ErrorCode.DETECTION_MISS,
            "normals": ErrorCode.DETECTION_MISS, "target": ErrorCode.DETECTION_MISS}


@dataclass(frozen=True)
class GraspObservation:
    """What a grasp planner sees, in the base frame and SI units.

    Attributes:
        target: the requested class ("" when the tree names none).
        frame: the RGB-D frame (``rgb``, ``depth`` in metres, ``intrinsics``,
            ``T_base_cam``, ``index``), or None.
        mask: (H, W) bool, the requested object's pixels in ``frame``, or None.
        cloud: (M, 3) the object's points, base frame, metres, or None.
        normals: (M, 3) their unit normals, facing the camera, or None.
        seed: the planner's random stream (:meth:`rng`): the tree's seed and the frame's index.
    """

    target: str = ""
    frame: Any = None
    mask: np.ndarray | None = None
    cloud: np.ndarray | None = None
    normals: np.ndarray | None = None
    seed: tuple[int, ...] = (0,)

    def rng(self) -> np.random.Generator:
        """A random generator seeded from :attr:`seed` (a new one on each call: planners stay pure)."""
        return np.random.default_rng(list(self.seed))

    def require(self, planner: str, *fields: str) -> None:
        """Raise :class:`PlanningFailed` naming the first of ``fields`` that is missing or empty."""
        for name in fields:
            value = getattr(self, name)
            empty = value is None or (isinstance(value, str) and not value) or (
                isinstance(value, np.ndarray) and (value.size == 0 or (value.dtype == bool and not value.any())))
            if empty:
                raise PlanningFailed(_MISSING.get(name, ErrorCode.FAILED), f"planner '{planner}' needs the observation's {name}, and it is missing or empty")


class GraspPlanner(Protocol):
    """A grasp generator: an observation in, grasps in the base frame out, best first.

    Raises:
        PlanningFailed: with a typed code when there is no answer for a reason
            the tree can act on (no usable depth: ``camera_fault``; nothing fits: ``no_grasp``).
    """

    def __call__(self, observation: GraspObservation) -> GraspSet: ...
