"""Point clouds from depth images, voxel-grid downsampling and cropping (points (M, 3) in metres)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit, prange

from bt_grasp.geometry import check_points

#: Points sampled (every n-th) to size the grid of :func:`nearest_distances`, and the most cubes of its grid (more: a
#: k-d tree alone).
GRID_SAMPLE, GRID_CUBES = 256, 4_000_000
#: The most voxels of the points' bounding box for which :func:`voxel_downsample` counts into one bin per voxel (more: it
#: sorts the occupied ones).
VOXEL_BINS = 4_000_000


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point per occupied voxel of edge ``voxel`` metres: the centroid of the points in it.

    The grid is anchored at the origin of the points' frame, so the result does
    not depend on the order of the points (it is sorted by voxel).

    Raises:
        ValueError: ``voxel`` is not positive, or the points are malformed.
    """
    points = check_points(points)
    if not voxel > 0:
        raise ValueError(f"voxel size must be positive, got {voxel!r}")
    if len(points) == 0:
        return points.copy()
    keys = np.floor(points / voxel).astype(np.int64)
    keys -= keys.min(axis=0)
    extent = keys.max(axis=0) + 1
    # one integer per voxel, ordered as the voxels' (x, y, z) indices are: a 1-D unique instead of a row-wise one
    packed = (keys[:, 0] * extent[1] + keys[:, 1]) * extent[2] + keys[:, 2]
    if np.prod(extent.astype(np.float64)) <= VOXEL_BINS:  # a bin per voxel of the box, without sorting; the same sums
        counts = np.bincount(packed, minlength=int(np.prod(extent)))
        occupied = np.flatnonzero(counts)
        sums = np.stack([np.bincount(packed, weights=points[:, k], minlength=len(counts))[occupied] for k in range(3)], axis=1)
        return sums / counts[occupied, None]
    _, inverse, counts = np.unique(packed, return_inverse=True, return_counts=True)
    sums = np.stack([np.bincount(inverse, weights=points[:, k], minlength=len(counts)) for k in range(3)], axis=1)
    return sums / counts[:, None]


def crop_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The points inside the axis-aligned box ``[lo, hi]`` (both (3,), same frame, metres)."""
    points = check_points(points)
    keep = np.all((points >= np.asarray(lo)) & (points <= np.asarray(hi)), axis=1)
    return points[keep]


def depth_to_points(depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Back-project a depth image into ``points_cam`` (M, 3), camera optical frame (z forward, x right, y down).

    Args:
        depth: (H, W) depth along the optical axis, metres; 0 (or non-finite) marks invalid pixels.
        K: (3, 3) camera matrix of the image (fx, fy, cx, cy, pixel centres at integer coordinates).
        mask: optional (H, W) bool: back-project only these pixels.

    Returns:
        The points of the valid (and masked) pixels, in row-major pixel order.

    Raises:
        ValueError: ``depth`` is not 2-D, or ``mask`` or ``K`` has the wrong shape.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise ValueError(f"depth must be an (H, W) image, got shape {depth.shape}")
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K must be a 3x3 camera matrix, got shape {K.shape}")
    valid = np.isfinite(depth) & (depth > 0)
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != depth.shape:
            raise ValueError(f"mask shape {mask.shape} differs from the depth image's {depth.shape}")
        valid &= mask
    v, u = np.nonzero(valid)
    z = depth[v, u].astype(np.float64)
    x = (u - K[0, 2]) * z / K[0, 0]
    y = (v - K[1, 2]) * z / K[1, 1]
    return np.column_stack([x, y, z])


def remove_outliers(points: np.ndarray, neighbours: int = 20, std_ratio: float = 2.0) -> np.ndarray:
    """Statistical outlier removal: (M,) bool, True for the points to keep.

    A point is an outlier when its mean distance to its ``neighbours``
    nearest points exceeds the mean of that figure over the cloud by more than
    ``std_ratio`` standard deviations (PCL's StatisticalOutlierRemoval).  A
    cloud with no more than ``neighbours`` points is kept whole.

    Raises:
        ValueError: malformed points, ``neighbours`` < 1 or a negative ``std_ratio``.
    """
    points = check_points(points)
    if neighbours < 1 or std_ratio < 0:
        raise ValueError(f"neighbours must be at least 1 and std_ratio not negative, got {neighbours} and {std_ratio}")
    if len(points) <= neighbours:
        return np.ones(len(points), dtype=bool)
    mean = nearest_distances(points, neighbours + 1)[:, 1:].mean(axis=1)  # the first neighbour is the point itself
    return mean <= mean.mean() + std_ratio * mean.std()


def nearest_distances(points: np.ndarray, k: int) -> np.ndarray:
    """(M, k) distances from each point to its ``k`` nearest points (itself first), ascending, metres: the distances of
    ``scipy.spatial.cKDTree(points).query(points, k)``, equal to the bit, in a tenth of its time on a depth camera's clouds.

    The points are binned in a grid of cubes as large as most points' k-th distance (from a sample of them), and each is
    compared with the points of the 27 cubes around its own: exact wherever its k-th distance is within the cube's edge
    (every point nearer lies in those cubes); the few others (an outlier, a sparse patch) are asked of a k-d tree.
    """
    from scipy.spatial import cKDTree

    points = check_points(points)
    if not 1 <= k <= len(points):
        raise ValueError(f"k must lie in [1, {len(points)}] (the number of points), got {k}")
    sample = points[:: max(len(points) // GRID_SAMPLE, 1)]
    tree = cKDTree(points)
    edge = float(np.percentile(tree.query(sample, k=k)[0].reshape(len(sample), k)[:, -1], 90))
    out = np.empty((len(points), k))
    exact = np.zeros(len(points), dtype=bool)
    if edge > 0:
        cells = np.floor((points - points.min(axis=0)) / edge).astype(np.int64)
        dims = cells.max(axis=0) + 1
        if np.prod(dims.astype(np.float64)) <= GRID_CUBES:
            keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
            order = np.argsort(keys, kind="stable")
            counts = np.bincount(keys, minlength=int(np.prod(dims)))
            starts = np.concatenate([[0], np.cumsum(counts)])
            _grid_nearest(points, cells, dims, starts, order, np.flatnonzero(counts), k, edge, out, exact)
    if not exact.all():
        out[~exact] = tree.query(points[~exact], k=k)[0].reshape(-1, k)
    return out


@njit(cache=True, parallel=True)
def _grid_nearest(points, cells, dims, starts, order, occupied, k, edge, out, exact):  # pragma: no cover - compiled
    """Per point: its k nearest distances among the points of the 27 grid cubes (of ``edge`` metres) around its own
    (``out``), and whether they are the k nearest of all (``exact``: the k-th within the edge, less a rounding margin).
    ``order``: the points' indices in the order of their cubes' keys, those of cube ``key`` from ``starts[key]`` on;
    ``occupied``: the keys of the cubes that hold points; cube ``c`` spans ``[c * edge, (c + 1) * edge)`` from the points'
    least coordinates.  Cube by cube: the points of the 27 cubes around it gathered once, then each of its points'
    squared distances to them in one vector loop, and the k least kept in order (only those within the edge: a point
    with fewer than k there is not exact, and is asked of the k-d tree)."""
    margin = edge * 1e-9  # rounding of the cubes' bounds
    reach = edge - 2 * margin
    reach2 = reach * reach
    for q in prange(occupied.shape[0]):
        own = occupied[q]
        first = order[starts[own]]
        x0, y0, z0 = cells[first, 0], cells[first, 1], cells[first, 2]
        n = 0
        for step in range(27):  # how many points the cubes around hold
            cx, cy, cz = x0 + step // 9 - 1, y0 + step // 3 % 3 - 1, z0 + step % 3 - 1
            if 0 <= cx < dims[0] and 0 <= cy < dims[1] and 0 <= cz < dims[2]:
                key = (cx * dims[1] + cy) * dims[2] + cz
                n += starts[key + 1] - starts[key]
        bx, by, bz = np.empty(n), np.empty(n), np.empty(n)
        n = 0
        for step in range(27):
            cx, cy, cz = x0 + step // 9 - 1, y0 + step // 3 % 3 - 1, z0 + step % 3 - 1
            if 0 <= cx < dims[0] and 0 <= cy < dims[1] and 0 <= cz < dims[2]:
                key = (cx * dims[1] + cy) * dims[2] + cz
                for j in range(starts[key], starts[key + 1]):
                    p = order[j]
                    bx[n], by[n], bz[n] = points[p, 0], points[p, 1], points[p, 2]
                    n += 1
        d2 = np.empty(n)
        best = np.empty(k)
        for j in range(starts[own], starts[own + 1]):
            i = order[j]
            px, py, pz = points[i, 0], points[i, 1], points[i, 2]
            near = 0
            for c in range(n):  # the squared distances within the edge, kept by the count (no branch)
                dx, dy, dz = px - bx[c], py - by[c], pz - bz[c]
                d2[near] = dx * dx + dy * dy + dz * dz
                near += d2[near] <= reach2
            best[:] = np.inf
            for c in range(near):
                v = d2[c]
                if v < best[k - 1]:  # insert in order
                    m = k - 1
                    while m > 0 and best[m - 1] > v:
                        best[m] = best[m - 1]
                        m -= 1
                    best[m] = v
            exact[i] = best[k - 1] <= reach2
            for m in range(k):
                out[i, m] = np.sqrt(best[m])


def estimate_normals(points: np.ndarray, viewpoint: np.ndarray, neighbours: int = 16) -> np.ndarray:
    """(M, 3) unit surface normals, each the least principal axis of the point's ``neighbours`` nearest points,
    turned towards ``viewpoint`` (the camera's position, same frame): a depth camera sees only surfaces that face it.

    Raises:
        ValueError: malformed points, or fewer than 3 points.
    """
    from scipy.spatial import cKDTree

    points = check_points(points)
    if len(points) < 3:
        raise ValueError(f"normals need at least 3 points, got {len(points)}")
    k = min(neighbours, len(points))
    _, index = cKDTree(points).query(points, k=k)
    local = points[index] - points[index].mean(axis=1, keepdims=True)  # (M, k, 3)
    _, vectors = np.linalg.eigh(local.transpose(0, 2, 1) @ local)  # eigenvalues ascending
    normals = vectors[:, :, 0]
    flip = np.einsum("ij,ij->i", normals, np.asarray(viewpoint, dtype=np.float64) - points) < 0
    normals[flip] *= -1.0
    return normals


def frame_cloud(frame: Any, mask: np.ndarray | None = None, stride: int = 1, window: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """(M, 3) points of an RGB-D frame's depth in the base frame, metres: its ``mask``-ed pixels (all valid ones by
    default), every ``stride``-th pixel of every ``stride``-th row, only those of the pixel ``window`` (top, bottom,
    left, right; bottom and right exclusive) when one is given.  ``frame`` has ``depth``, ``intrinsics.matrix`` and
    ``T_base_cam`` (an :class:`hal.interfaces.RGBDFrame`)."""
    K, depth = np.asarray(frame.intrinsics.matrix, dtype=np.float64), frame.depth
    if window is not None:
        top, bottom, left, right = (max(int(v), 0) for v in window)
        depth = depth[top:bottom, left:right]
        mask = None if mask is None else mask[top:bottom, left:right]
        K = K.copy()
        K[0, 2] -= left
        K[1, 2] -= top
    if stride > 1:
        depth = depth[::stride, ::stride]
        mask = None if mask is None else mask[::stride, ::stride]
        K = np.array([[K[0, 0] / stride, 0.0, K[0, 2] / stride], [0.0, K[1, 1] / stride, K[1, 2] / stride], [0.0, 0.0, 1.0]])
    T = np.asarray(frame.T_base_cam, dtype=np.float64)
    return depth_to_points(depth, K, mask) @ np.ascontiguousarray(T[:3, :3].T) + T[:3, 3]  # (a strided operand takes numpy's slow loop)


@dataclass(frozen=True)
class ObjectCloud:
    """An object's cloud from its mask: the points N_f and their normals (base frame, metres), and how many points the
    mask gave before filtering."""

    points: np.ndarray
    normals: np.ndarray
    raw_count: int


def object_cloud(frame: Any, mask: np.ndarray, erode_px: int = 2, neighbours: int = 20, std_ratio: float = 2.0, voxel: float = 0.003,
                 min_points: int = 30) -> ObjectCloud:
    """The object's cloud: its mask eroded by ``erode_px`` (off the edges, where depth belongs to what lies behind),
    back-projected into the base frame (N_r), statistical outliers removed (N_f), voxel-downsampled (``voxel`` metres,
    0: none); normals facing the camera.

    Raises:
        PlanningFailed: ``detection_miss`` when the detection is too small to plan on (its eroded mask holds fewer than
            ``min_points`` pixels, or fewer than ``min_points`` of its points are left after filtering: a fragment of a
            partly hidden object); ``camera_fault`` when the mask is large enough but fewer than ``min_points`` of its
            pixels have valid depth (the sensor did not measure it).
    """
    from scipy import ndimage

    from bt_grasp.errors import ErrorCode, PlanningFailed

    core = ndimage.binary_erosion(mask, iterations=erode_px) if erode_px else mask
    pixels = int(np.count_nonzero(core))
    if pixels < min_points:
        raise PlanningFailed(ErrorCode.DETECTION_MISS, f"the target's mask holds {pixels} pixels off its edge (fewer than {min_points}): "
                                                       "too small a detection to plan on")
    raw = frame_cloud(frame, core)
    if len(raw) < min_points:
        raise PlanningFailed(ErrorCode.CAMERA_FAULT, f"the target's mask holds {len(raw)} valid depth points of {pixels} pixels (fewer than {min_points})")
    cloud = raw[remove_outliers(raw, neighbours, std_ratio)]
    if voxel > 0:
        cloud = voxel_downsample(cloud, voxel)
    if len(cloud) < min_points:
        raise PlanningFailed(ErrorCode.DETECTION_MISS, f"{len(cloud)} of the target's points are left after filtering (fewer than {min_points}): "
                                                       "too small a detection to plan on")
    return ObjectCloud(cloud, estimate_normals(cloud, frame.T_base_cam[:3, 3]), len(raw))
