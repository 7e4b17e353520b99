"""Depth image repair (float32 metres, 0 where the sensor gave nothing)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage


def fill_depth_holes(depth: np.ndarray, block: int = 4) -> np.ndarray:
    """The depth image with its holes (0 or non-finite) filled from a valid pixel nearby: the nearest valid one of the
    pixels on a ``block``-pixel grid (every ``block``-th pixel of every ``block``-th row).  Valid pixels are left as
    they are, and an image without holes comes back unchanged (not copied).

    Coarse but cheap (about a millisecond for 640 x 480): the repair a detector needs before it judges shapes, not the
    exact nearest-pixel inpainting of a grasp window (:func:`bt_grasp.grasping.planar.inpaint_depth`).

    Raises:
        ValueError: not a 2-D image, ``block`` < 1, or no valid pixel on the grid.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2 or block < 1:
        raise ValueError(f"need an (H, W) depth image and a block of at least 1 pixel, got shape {depth.shape} and block {block}")
    index = np.flatnonzero(~(depth > 0))  # NaN compares false: a hole too (flat indices: 3x faster than 2-D ones)
    if len(index) == 0:
        return depth
    r, c = np.divmod(index, depth.shape[1])
    grid = depth[::block, ::block]
    empty = ~(grid > 0)
    if empty.all():
        raise ValueError("the depth image has no valid pixel to fill its holes from")
    _, (rows, cols) = ndimage.distance_transform_edt(empty, return_indices=True)
    out = depth.copy()
    out[r, c] = grid[rows, cols][r // block, c // block]
    return out
