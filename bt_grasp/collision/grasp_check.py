"""Batched check of N grasp poses against an M-point cloud.

For each grasp, a point collides when it lies inside (or on) any box of the
:class:`~bt_grasp.collision.gripper.GripperModel` placed at that grasp.  The
test is exact for the box model: the only approximation is float64
rounding, so its resolution is 1e-9 m (a point within 1e-9 m outside a face
may count as inside; none inside is missed).  ``inflate`` grows every box
by a safety margin.

Clearance is the distance from the model to the nearest point, exact up to
``max_clearance`` and reported as ``max_clearance`` beyond it (0 when the
grasp collides).

The kernel is compiled with numba and runs the grasps in parallel; per grasp
it first rejects points outside the model's bounding sphere (grown by
``max_clearance``) with a cheap test in the base frame, then transforms the
rest into the grasp frame and measures their distance to each box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from bt_grasp.collision.gripper import GripperModel
from bt_grasp.geometry import check_points, check_poses

#: Points within this distance outside a box count as inside (float rounding).
RESOLUTION = 1e-9


@dataclass(frozen=True)
class GraspCollisions:
    """Result of :func:`check_grasps` for N grasps.

    Attributes:
        collides: (N,) whether any point lies inside the gripper model.
        clearance: (N,) metres from the model to the nearest point, 0 when
            colliding, capped at the ``max_clearance`` of the call.
    """

    collides: np.ndarray
    clearance: np.ndarray

    @property
    def free(self) -> np.ndarray:
        return ~self.collides


@njit(parallel=True, cache=True)
def _check_kernel(R, t, points, lo, hi, centre, cull_radius, max_clearance, resolution, collides, clearance):  # pragma: no cover - compiled
    n = R.shape[0]
    m = points.shape[0]
    nb = lo.shape[0]
    cull2 = cull_radius * cull_radius
    res2 = resolution * resolution
    for i in prange(n):
        # bounding-sphere centre in the base frame
        cx = R[i, 0, 0] * centre[0] + R[i, 0, 1] * centre[1] + R[i, 0, 2] * centre[2] + t[i, 0]
        cy = R[i, 1, 0] * centre[0] + R[i, 1, 1] * centre[1] + R[i, 1, 2] * centre[2] + t[i, 1]
        cz = R[i, 2, 0] * centre[0] + R[i, 2, 1] * centre[1] + R[i, 2, 2] * centre[2] + t[i, 2]
        best2 = max_clearance * max_clearance
        hit = False
        for j in range(m):
            dx = points[j, 0] - cx
            dy = points[j, 1] - cy
            dz = points[j, 2] - cz
            if dx * dx + dy * dy + dz * dz > cull2:
                continue
            px = points[j, 0] - t[i, 0]
            py = points[j, 1] - t[i, 1]
            pz = points[j, 2] - t[i, 2]
            gx = R[i, 0, 0] * px + R[i, 1, 0] * py + R[i, 2, 0] * pz
            gy = R[i, 0, 1] * px + R[i, 1, 1] * py + R[i, 2, 1] * pz
            gz = R[i, 0, 2] * px + R[i, 1, 2] * py + R[i, 2, 2] * pz
            for b in range(nb):
                ex = max(lo[b, 0] - gx, gx - hi[b, 0], 0.0)
                ey = max(lo[b, 1] - gy, gy - hi[b, 1], 0.0)
                ez = max(lo[b, 2] - gz, gz - hi[b, 2], 0.0)
                d2 = ex * ex + ey * ey + ez * ez
                if d2 <= res2:
                    hit = True
                    break
                if d2 < best2:
                    best2 = d2
            if hit:
                break
        collides[i] = hit
        clearance[i] = 0.0 if hit else np.sqrt(best2)


def check_grasps(
    T_base_grasp: np.ndarray,
    points_base: np.ndarray,
    model: GripperModel,
    *,
    inflate: float = 0.0,
    max_clearance: float = 0.02,
    validate: bool = True,
) -> GraspCollisions:
    """Which grasps put a point of the cloud inside the gripper, and their clearance.

    Args:
        T_base_grasp: (N, 4, 4) grasp poses in the base frame (grasp frame:
            origin at the TCP, z approach, x closing).
        points_base: (M, 3) cloud in the base frame, metres (M may be 0).
        model: the gripper's boxes in the grasp frame.
        inflate: safety margin added to every box on every side, metres.
        max_clearance: clearance is exact up to this distance, metres.
        validate: check the poses and points first (skip in hot loops).

    Returns:
        Per grasp, whether it collides and its clearance.
    """
    if validate:
        T_base_grasp = check_poses(T_base_grasp, "T_base_grasp")
        points_base = check_points(points_base, "points_base")
        if inflate < 0 or max_clearance < 0:
            raise ValueError(f"inflate ({inflate}) and max_clearance ({max_clearance}) must not be negative")
    T = np.asarray(T_base_grasp, dtype=np.float64).reshape(-1, 4, 4)
    n = T.shape[0]
    collides = np.zeros(n, dtype=np.bool_)
    clearance = np.full(n, float(max_clearance))
    if n == 0 or len(points_base) == 0:
        return GraspCollisions(collides, clearance)
    if inflate > 0:
        model = model.inflated(inflate)
    lo, hi = model.lo, model.hi
    centre, radius = model.bounding_sphere()
    R = np.ascontiguousarray(T[:, :3, :3])
    t = np.ascontiguousarray(T[:, :3, 3])
    pts = np.ascontiguousarray(points_base, dtype=np.float64)
    _check_kernel(R, t, pts, lo, hi, centre, radius + max_clearance + RESOLUTION, float(max_clearance), RESOLUTION, collides, clearance)
    return GraspCollisions(collides, clearance)



def crop_to_grasps(points_base: np.ndarray, T_base_grasp: np.ndarray, model: GripperModel, margin: float = 0.02) -> np.ndarray:
    """The points the gripper can touch at any of the grasps (within ``margin`` metres of its bounding sphere).

    Checking the cropped cloud gives the same collisions, and the same
    clearances up to ``margin``, as checking the whole cloud.
    """
    from scipy.spatial import cKDTree

    points_base = check_points(points_base, "points_base")
    T = check_poses(T_base_grasp, "T_base_grasp").reshape(-1, 4, 4)
    if len(points_base) == 0 or len(T) == 0:
        return points_base[:0]
    centre, radius = model.bounding_sphere()
    centres = T[:, :3, :3] @ centre + T[:, :3, 3]
    near = cKDTree(centres).query(points_base, distance_upper_bound=radius + margin)[0]
    return points_base[np.isfinite(near)]


def clear_at_opening(T_base_grasp: np.ndarray, widths: np.ndarray, points_base: np.ndarray, margin: float = 0.04,
                     stroke: float = 0.14, camera: bool = True) -> np.ndarray:
    """(N,) whether each grasp, with its fingers opened to its width plus ``margin``, touches no point of the cloud.

    The opening is the one the gripper approaches with, so the pads clear the
    object itself; grasps are checked in groups of openings a centimetre
    apart, each with a model whose fingers cover the real ones at every
    opening of its group (:func:`~bt_grasp.collision.gripper.covering_model`).
    """
    from bt_grasp.collision.gripper import covering_model, model_opening
    from bt_grasp.specs import D435

    T_base_grasp = np.asarray(T_base_grasp, dtype=np.float64).reshape(-1, 4, 4)
    openings = np.minimum(model_opening(np.asarray(widths) + margin), stroke)
    clear = np.ones(len(T_base_grasp), dtype=bool)
    for opening in np.unique(openings):
        group = openings == opening
        model = covering_model(float(opening), camera=D435 if camera else None)
        clear[group] = ~check_grasps(T_base_grasp[group], points_base, model, validate=False).collides
    return clear


def clear_along_approach(T_base_grasp: np.ndarray, widths: np.ndarray, points_base: np.ndarray, margin: float = 0.04,
                         distance: float = 0.12, checks: int = 4) -> np.ndarray:
    """(N,) whether each grasp's open gripper (see :func:`clear_at_opening`) touches no point at the grasp nor at
    ``checks`` poses backed off along its approach, up to ``distance`` metres (the straight way in from the pre-grasp)."""
    from bt_grasp.geometry import pose

    T = np.asarray(T_base_grasp, dtype=np.float64).reshape(-1, 4, 4)
    steps = np.linspace(0.0, distance, checks + 1)
    path = np.stack([pose(t=(0.0, 0.0, -d)) for d in steps])  # in the grasp frame: back along the approach
    poses = (T[:, None] @ path[None]).reshape(-1, 4, 4)
    clear = clear_at_opening(poses, np.repeat(np.asarray(widths, dtype=np.float64), len(steps)), points_base, margin)
    return clear.reshape(len(T), len(steps)).all(axis=1)
