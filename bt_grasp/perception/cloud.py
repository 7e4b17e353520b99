"""Point-cloud helpers: voxel-grid downsampling and cropping (points (M, 3) in metres, any frame)."""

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
