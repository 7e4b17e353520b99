"""Which detected object covers the target: the first step of target-driven picking in clutter.

In a pile the requested object is often partly under another one. From the
frame's detections (their masks), its depth image and the camera's pose, a
neighbour *covers* the target when

* its mask borders the target's, or overlaps it: at least ``min_contact_px``
  of its pixels lie within ``border_px`` pixels of the target's mask; and
* its surface stands higher than the target's there: the median height, in
  the base frame (z up), of those pixels of the neighbour exceeds the median
  height of the target's pixels along the same edge by ``min_rise`` metres
  or more.

An object lying on the target, or leaning on it, hides part of it from a
camera above and stands higher along the edge they share; so does a taller
neighbour pressed against its side, whose flank a gripper closing on the
target would meet. Either way, it is the object to take away first. A lower
neighbour that only touches the target does not cover it (the target's own
grasps go over it, and the collision check rejects those that would not).

Everything here is plain numpy over what a real cell gives too: the
detector's masks, the aligned depth (float32 metres, 0 invalid), the
camera matrix and ``T_base_cam``. Nothing of the simulator is read.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

#: Pixels around the target's mask in which a neighbour's pixels count as bordering it (about 1 mm each at 0.58 m).
BORDER_PX = 4
#: Fewest bordering pixels of a neighbour that covers the target.
MIN_CONTACT_PX = 25
#: Least rise of the neighbour's surface over the target's along their shared edge, metres.
MIN_RISE = 0.01
#: A detection whose mask overlaps the target's by this intersection over union is the target itself.
SAME_OBJECT_IOU = 0.5


@dataclass(frozen=True)
class Cover:
    """A detected object that covers the target.

    Attributes:
        index: its index in the detections given.
        cls: its class.
        contact_px: its pixels within the border of the target's mask (or on it).
        rise: the median height of those pixels over the target's along the same edge, metres (base frame, z up).
    """

    index: int
    cls: str
    contact_px: int
    rise: float


def pixel_heights(depth: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray, window: tuple[slice, slice] | None = None) -> np.ndarray:
    """(H, W) float64 height of each pixel's surface point in the base frame (its z, metres); NaN where depth is invalid.

    Args:
        depth: (H, W) depth along the optical axis, metres; 0 (or non-finite) invalid.
        K: (3, 3) camera matrix.
        T_base_cam: (4, 4) the camera's pose in the base frame.
        window: (rows, columns) slices of the image, each with a start and a stop: the heights of those pixels only
            (the same values as the whole image's there).
    """
    depth = np.asarray(depth, dtype=np.float64)
    if depth.ndim != 2:
        raise ValueError(f"depth must be an (H, W) image, got shape {depth.shape}")
    rows, cols = window or (slice(0, depth.shape[0]), slice(0, depth.shape[1]))
    depth = depth[rows, cols]
    v, u = np.mgrid[rows.start:rows.start + depth.shape[0], cols.start:cols.start + depth.shape[1]]
    x = (u - K[0, 2]) / K[0, 0]
    y = (v - K[1, 2]) / K[1, 1]
    R, t = np.asarray(T_base_cam, dtype=np.float64)[:3, :3], np.asarray(T_base_cam, dtype=np.float64)[2, 3]
    z = depth * (R[2, 0] * x + R[2, 1] * y + R[2, 2]) + t  # the base z of the point (x z, y z, z) in the camera frame
    return np.where(np.isfinite(depth) & (depth > 0), z, np.nan)


def _within(mask: np.ndarray, px: int) -> np.ndarray:
    """The pixels at most ``px`` pixels (chessboard distance) from ``mask``, the mask included."""
    return ndimage.binary_dilation(mask, structure=np.ones((3, 3), dtype=bool), iterations=px) if px > 0 else mask


def covering(detections: Sequence[Any], target_mask: np.ndarray, depth: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray,
             border_px: int = BORDER_PX, min_contact_px: int = MIN_CONTACT_PX, min_rise: float = MIN_RISE,
             same_object_iou: float = SAME_OBJECT_IOU) -> list[Cover]:
    """The detected objects that cover the target (see the module's description), the one most in the way first.

    Args:
        detections: the frame's detections, each with ``cls`` and ``mask`` ((H, W) bool); the target's own (its mask
            overlapping ``target_mask`` by ``same_object_iou`` or more) is left out.
        target_mask: (H, W) bool pixels of the target.
        depth: (H, W) aligned depth, metres (0 invalid).
        K: (3, 3) camera matrix.
        T_base_cam: (4, 4) the camera's pose in the base frame.
        border_px: how near the target's mask a neighbour's pixel borders it, pixels.
        min_contact_px: fewest bordering pixels of a cover.
        min_rise: least rise of a cover over the target along their edge, metres.
        same_object_iou: overlap with the target's mask from which a detection is the target itself.

    Returns:
        The covers, by rise times contact (the object highest over the longest edge first); empty when the target is free.

    Raises:
        ValueError: masks whose shape differs from the depth image's, or an empty target mask.
    """
    target = np.asarray(target_mask, dtype=bool)
    if target.shape != np.shape(depth):
        raise ValueError(f"the target's mask is {target.shape}, the depth image {np.shape(depth)}")
    if not target.any():
        raise ValueError("the target's mask is empty")
    # Everything that follows lies within border_px of the target's pixels, and depends on pixels within border_px of
    # those: it is computed on the target's box grown by twice that (the same values as on the whole image, a fraction of the time).
    rows, cols = (np.flatnonzero(target.any(axis=a)) for a in (1, 0))
    grow = 2 * border_px
    window = (slice(max(rows[0] - grow, 0), rows[-1] + grow + 1), slice(max(cols[0] - grow, 0), cols[-1] + grow + 1))
    heights = pixel_heights(depth, K, T_base_cam, window)
    target_count, target = np.count_nonzero(target), target[window]
    near_target = _within(target, border_px)
    covers = []
    for i, d in enumerate(detections):
        mask = np.asarray(d.mask, dtype=bool)
        if mask.shape != np.shape(depth):
            raise ValueError(f"detection {i} ({d.cls}): its mask is {mask.shape}, the depth image {np.shape(depth)}")
        mask_count, mask = np.count_nonzero(mask), mask[window]
        overlap = np.count_nonzero(mask & target)
        union = mask_count + target_count - overlap
        if union and overlap / union >= same_object_iou:
            continue  # the target itself
        contact = mask & near_target
        contact_heights = heights[contact]
        contact_heights = contact_heights[np.isfinite(contact_heights)]
        if len(contact_heights) < min_contact_px:
            continue
        edge = target & ~mask & _within(mask, border_px)  # the target's side of the shared edge
        edge_heights = heights[edge]
        edge_heights = edge_heights[np.isfinite(edge_heights)]
        if len(edge_heights) == 0:
            continue  # the neighbour's mask holds the target's whole edge there: nothing of the target to compare with
        rise = float(np.median(contact_heights) - np.median(edge_heights))
        if rise >= min_rise:
            covers.append(Cover(i, str(d.cls), int(len(contact_heights)), rise))
    return sorted(covers, key=lambda c: (-c.rise * c.contact_px, c.index))
