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
rest into the grasp frame and measures their distance to each box.  The
points are binned in a grid first (:func:`point_grid`), and each grasp visits
only the cubes its sphere overlaps: a few percent of a workspace cloud.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from bt_grasp.collision.gripper import GripperModel
from bt_grasp.geometry import check_points, check_poses
from bt_grasp.specs import ROBOTIQ_2F140

#: Points within this distance outside a box count as inside (float rounding).
RESOLUTION = 1e-9
#: How far beyond a bounding sphere the grid's cubes are visited, metres (far beyond float rounding of the sphere's test).
GRID_MARGIN = 1e-9
#: The most cubes of the grid the points are binned in (a larger cloud gets larger cubes).
GRID_CUBES = 2_000_000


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
def _check_kernel(R, t, points, starts, origin, dims, edge, model, lo, hi, box_lo, box_hi, centre, cull_radius, max_clearance, resolution,
                  collides, clearance):  # pragma: no cover - compiled
    """Grasp i is checked against model ``model[i]``: its boxes ``lo[model[i]]``, ``hi[model[i]]`` (B, 3), their bounding
    box ``box_lo[model[i]]``, ``box_hi[model[i]]`` (3,), its bounding sphere's ``centre[model[i]]`` and
    ``cull_radius[model[i]]``.  The points are binned in a grid of cubes of ``edge``
    metres from ``origin``, ``dims`` cubes along each axis, in the order of their cubes' keys (the points of cube ``key``
    from ``starts[key]`` on): only the cubes the sphere's bounding box overlaps are visited."""
    n = R.shape[0]
    nb = lo.shape[1]
    res2 = resolution * resolution
    for i in prange(n):
        g = model[i]
        cull2 = cull_radius[g] * cull_radius[g]
        # bounding-sphere centre in the base frame
        cx = R[i, 0, 0] * centre[g, 0] + R[i, 0, 1] * centre[g, 1] + R[i, 0, 2] * centre[g, 2] + t[i, 0]
        cy = R[i, 1, 0] * centre[g, 0] + R[i, 1, 1] * centre[g, 1] + R[i, 1, 2] * centre[g, 2] + t[i, 1]
        cz = R[i, 2, 0] * centre[g, 0] + R[i, 2, 1] * centre[g, 1] + R[i, 2, 2] * centre[g, 2] + t[i, 2]
        reach = cull_radius[g] + GRID_MARGIN  # every point that passes the sphere's test lies in this box (float rounding aside)
        span = np.empty((3, 2), dtype=np.int64)
        c = (cx, cy, cz)
        for a in range(3):
            span[a, 0] = max(np.int64(np.floor((c[a] - reach - origin[a]) / edge)), 0)
            span[a, 1] = min(np.int64(np.floor((c[a] + reach - origin[a]) / edge)), dims[a] - 1)
        best2 = max_clearance * max_clearance
        hit = False
        for ix in range(span[0, 0], span[0, 1] + 1):
            for iy in range(span[1, 0], span[1, 1] + 1):
                if hit or span[2, 0] > span[2, 1]:
                    break
                row = (ix * dims[1] + iy) * dims[2]  # the cubes along z are consecutive keys
                for j in range(starts[row + span[2, 0]], starts[row + span[2, 1] + 1]):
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
                    # the model's bounding box first: no box is nearer to the point than it (to the bit: rounding is monotone)
                    ex = max(box_lo[g, 0] - gx, gx - box_hi[g, 0], 0.0)
                    ey = max(box_lo[g, 1] - gy, gy - box_hi[g, 1], 0.0)
                    ez = max(box_lo[g, 2] - gz, gz - box_hi[g, 2], 0.0)
                    d2 = ex * ex + ey * ey + ez * ez
                    if d2 > res2 and d2 >= best2:
                        continue
                    for b in range(nb):
                        ex = max(lo[g, b, 0] - gx, gx - hi[g, b, 0], 0.0)
                        ey = max(lo[g, b, 1] - gy, gy - hi[g, b, 1], 0.0)
                        ez = max(lo[g, b, 2] - gz, gz - hi[g, b, 2], 0.0)
                        d2 = ex * ex + ey * ey + ez * ez
                        if d2 <= res2:
                            hit = True
                            break
                        if d2 < best2:
                            best2 = d2
                    if hit:
                        break
            if hit:
                break
        collides[i] = hit
        clearance[i] = 0.0 if hit else np.sqrt(best2)


def point_grid(points: np.ndarray, edge: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The points (M, 3) binned in a grid of cubes: the points in the order of their cubes' keys, where each cube's
    points start (``starts[key]``, with one more entry at the end), the grid's origin (the points' least coordinates),
    its cubes along each axis, and their edge: ``edge`` metres, or as much more as keeps the grid to about
    :data:`GRID_CUBES` cubes.

    Raises:
        ValueError: a point with a non-finite coordinate.
    """
    if not np.isfinite(points).all():
        raise ValueError("the cloud has non-finite coordinates")
    origin = points.min(axis=0)
    extent = points.max(axis=0) - origin
    edge = max(float(edge), float(np.cbrt(np.prod(extent + edge) / GRID_CUBES)))
    cells = np.floor((points - origin) / edge).astype(np.int64)
    dims = cells.max(axis=0) + 1
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    order = np.argsort(keys, kind="stable")
    starts = np.concatenate([[0], np.cumsum(np.bincount(keys, minlength=int(np.prod(dims))))])
    return np.ascontiguousarray(points[order]), starts, origin, dims, edge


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
    return _check_models(T, points_base, [model.inflated(inflate) if inflate > 0 else model], np.zeros(len(T), dtype=np.int64), max_clearance)


def _check_models(T: np.ndarray, points_base: np.ndarray, models: list[GripperModel], index: np.ndarray, max_clearance: float) -> GraspCollisions:
    """Grasp i against ``models[index[i]]`` (models of as many boxes each), in one call of the kernel."""
    n = T.shape[0]
    collides = np.zeros(n, dtype=np.bool_)
    clearance = np.full(n, float(max_clearance))
    if n == 0 or len(points_base) == 0:
        return GraspCollisions(collides, clearance)
    spheres = [m.bounding_sphere() for m in models]
    lo, hi = np.stack([m.lo for m in models]), np.stack([m.hi for m in models])
    centre = np.stack([c for c, _ in spheres])
    cull = np.array([r for _, r in spheres]) + max_clearance + RESOLUTION
    R = np.ascontiguousarray(T[:, :3, :3])
    t = np.ascontiguousarray(T[:, :3, 3])
    binned, starts, origin, dims, edge = point_grid(np.asarray(points_base, dtype=np.float64), float(cull.min()) / 16)
    _check_kernel(R, t, binned, starts, origin, dims, edge, np.ascontiguousarray(index, dtype=np.int64), lo, hi, lo.min(axis=1), hi.max(axis=1),
                  centre, cull, float(max_clearance), RESOLUTION, collides, clearance)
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
                     stroke: float = ROBOTIQ_2F140.stroke, camera: bool = True) -> np.ndarray:
    """(N,) whether each grasp, with its fingers opened to its width plus ``margin``, touches no point of the cloud.

    The opening is the one the gripper approaches with, so the pads clear the
    object itself; the openings are binned a centimetre wide, each bin with a
    model whose fingers cover the real ones at every opening of it
    (:func:`~bt_grasp.collision.gripper.covering_model`); one call of the
    kernel checks them all.
    """
    from bt_grasp.collision.gripper import covering_model, model_opening
    from bt_grasp.specs import D435

    T_base_grasp = np.asarray(T_base_grasp, dtype=np.float64).reshape(-1, 4, 4)
    openings, index = np.unique(np.minimum(model_opening(np.asarray(widths) + margin), stroke), return_inverse=True)
    models = [covering_model(float(opening), camera=D435 if camera else None) for opening in openings]
    return ~_check_models(T_base_grasp, points_base, models, index.reshape(-1), 0.0).collides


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
