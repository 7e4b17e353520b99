"""Point clouds from depth images, voxel-grid downsampling and cropping (points (M, 3) in metres)."""

from __future__ import annotations

import numpy as np

from bt_grasp.geometry import check_points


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
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, points)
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
