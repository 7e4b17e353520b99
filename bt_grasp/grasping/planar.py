"""Planar (4-DoF) grasps from depth images: GG-CNN's pre- and post-processing, and grasps in the base frame.

Image conventions: pixel ``(row, col)`` = ``(v, u)``, u to the right, v down,
as the camera's x and y.  A planar grasp in the image has a centre, an angle
``theta`` in (-pi/2, pi/2] of its closing direction ``(cos theta, -sin theta)``
in (u, v) (counter-clockwise as the image is displayed), and a width in
pixels.  GG-CNN's maps are the grasp quality, ``cos 2 theta``, ``sin 2
theta`` (the gripper is symmetric) and the width divided by
:data:`WIDTH_SCALE_PX`.

Pre-processing (as the thesis describes it): a ``WINDOW`` x ``WINDOW`` crop,
invalid depth filled from the nearest valid pixel, the mean subtracted and
the result clipped to [-1, 1]; the network sees the crop at half resolution
(:func:`network_input`, :func:`grasp_maps`).  Post-processing: Gaussian smoothing of the
quality map (and lighter smoothing of angle and width), then the top k
local maxima, each turned into a top-down grasp in the base frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from bt_grasp.grasping.grasp_set import GraspSet
from bt_grasp.specs import ROBOTIQ_2F140

#: GG-CNN's input size, pixels.
WINDOW = 300
#: Width maps are stored as width / WIDTH_SCALE_PX (the published range is 0-150 px).
WIDTH_SCALE_PX = 150.0
#: A top-down grasp's TCP stays this high above the surface under the object, so that the fingertips clear it, metres.
MIN_TCP_HEIGHT = ROBOTIQ_2F140.pad_length / 2 + 0.003


@dataclass(frozen=True)
class CropWindow:
    """A square region of a full image: rows ``top`` to ``top + size``, columns ``left`` to ``left + size``."""

    top: int
    left: int
    size: int = WINDOW

    def contains(self, row: float, col: float, margin: int = 0) -> bool:
        return self.top + margin <= row < self.top + self.size - margin and self.left + margin <= col < self.left + self.size - margin

    def crop(self, image: np.ndarray) -> np.ndarray:
        return image[self.top:self.top + self.size, self.left:self.left + self.size]


def crop_window(shape: tuple[int, ...], centre_row: float, centre_col: float, size: int = WINDOW) -> CropWindow:
    """The ``size`` window centred as near (row, col) as the image (H, W, ...) allows.

    Raises:
        ValueError: the image is smaller than the window.
    """
    h, w = shape[:2]
    if h < size or w < size:
        raise ValueError(f"image of {h}x{w} pixels is smaller than the {size}x{size} window")
    top = int(round(min(max(centre_row - size / 2, 0), h - size)))
    left = int(round(min(max(centre_col - size / 2, 0), w - size)))
    return CropWindow(top, left, size)


def mask_extent(mask: np.ndarray) -> tuple[float, float, tuple[int, int, int, int]]:
    """The centroid ``(row, col)`` of an (H, W) bool mask and its box ``(top, left, bottom, right)`` (inclusive), pixels.

    The pixels are listed inside the box only (the box from the rows and
    columns that hold any): a tenth of the time of listing the whole image's.

    Raises:
        ValueError: the mask is empty.
    """
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        raise ValueError("the mask is empty")
    top, bottom, left, right = int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])
    r, c = np.nonzero(mask[top:bottom + 1, left:right + 1])
    return float(r.mean()) + top, float(c.mean()) + left, (top, left, bottom, right)


def window_on_mask(mask: np.ndarray, size: int = WINDOW) -> CropWindow:
    """The ``size`` window centred as near the mask's centroid as the image allows (see :func:`mask_extent`)."""
    row, col, _ = mask_extent(mask)
    return crop_window(mask.shape, row, col, size)


#: Pixels around the holes that :func:`inpaint_depth` looks at before it falls back to the whole image.
INPAINT_MARGIN = 12


def inpaint_depth(depth: np.ndarray) -> np.ndarray:
    """Depth (H, W) with every invalid pixel (0 or non-finite) set to the nearest valid pixel's depth.

    Raises:
        ValueError: no pixel is valid (a depth image full of holes).
    """
    depth = np.asarray(depth, dtype=np.float32)
    invalid = ~np.isfinite(depth) | (depth <= 0)
    if invalid.all():
        raise ValueError(f"depth image of {depth.shape[0]}x{depth.shape[1]} pixels has no valid pixel")
    if not invalid.any():
        return depth.copy()
    out = depth.copy()
    # the transform on the invalid pixels' bounding box and a margin: where every hole has a valid pixel nearer than the
    # margin (the usual case), that is the whole image's answer; otherwise the whole image
    r, c = np.nonzero(invalid)
    m = INPAINT_MARGIN
    r0, r1, c0, c1 = max(r.min() - m, 0), min(r.max() + m + 1, depth.shape[0]), max(c.min() - m, 0), min(c.max() + m + 1, depth.shape[1])
    sub = invalid[r0:r1, c0:c1]
    if not sub.all():
        dist, (rows, cols) = ndimage.distance_transform_edt(sub, return_indices=True)
        if dist.max() < m:
            out[r0:r1, c0:c1] = depth[r0:r1, c0:c1][rows, cols]
            return out
    _, (rows, cols) = ndimage.distance_transform_edt(invalid, return_indices=True)
    return depth[rows, cols]


#: Depth relative to the crop's mean is divided by this before clipping, metres (see :func:`normalise_depth`).
DEPTH_UNIT = 0.1


def normalise_depth(depth: np.ndarray) -> np.ndarray:
    """GG-CNN's input normalisation: the mean subtracted, in units of :data:`DEPTH_UNIT`, clipped to [-1, 1] (float32).

    The published recipe keeps metres; on a table seen from half a metre
    the objects then span a few hundredths, which the first layer's biases
    drown, and the network learns nothing but the mean.  Scaling by 10 cm
    gives inputs of order one and clips only what stands more than 10 cm
    above the mean.
    """
    return np.clip((depth - depth.mean()) / DEPTH_UNIT, -1.0, 1.0).astype(np.float32)


#: GG-CNN sees the window at 1 / NETWORK_STRIDE of the camera's resolution (150 x 150 for the 300 px window):
#: the objects span a larger share of its receptive field, and it trains and runs four times faster.
NETWORK_STRIDE = 2
#: GG-CNN's outputs line up with its input only for sides that are multiples of this (strides 3, 2, 2).
NETWORK_MULTIPLE = 12


def downsample(image: np.ndarray, stride: int = NETWORK_STRIDE) -> np.ndarray:
    """The mean of each ``stride`` x ``stride`` block of the last two axes (which must divide by ``stride``), float32."""
    image = np.asarray(image, dtype=np.float32)
    total = sum(image[..., i::stride, j::stride] for i in range(stride) for j in range(stride))  # 15x faster than a mean over reshaped axes
    return total * np.float32(1.0 / (stride * stride))


def network_input(crop_depth: np.ndarray) -> np.ndarray:
    """GG-CNN's input (S, S) from a window's inpainted depth: normalised, downsampled, edge-padded to a multiple of 12."""
    x = downsample(normalise_depth(crop_depth))
    pad = -x.shape[-1] % NETWORK_MULTIPLE
    return np.pad(x, ((0, pad), (0, pad)), mode="edge") if pad else x


def grasp_maps(outputs: np.ndarray, size: int = WINDOW, sigma: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Post-processed quality, angle (radians) and width (window pixels) maps (each (size, size)) from GG-CNN's raw outputs.

    ``outputs`` are the network's (4, S, S) maps on :func:`network_input`.
    They are post-processed (:func:`postprocess`, ``sigma`` in window
    pixels) at the network's resolution, then each value covers its
    ``NETWORK_STRIDE`` x ``NETWORK_STRIDE`` window pixels (a peak is then a
    small plateau, which :func:`local_maxima` counts once).
    """
    n = size // NETWORK_STRIDE
    q, angle, width = postprocess(*outputs[:, :n, :n], sigma=sigma / NETWORK_STRIDE)
    return tuple(np.repeat(np.repeat(m, NETWORK_STRIDE, axis=0), NETWORK_STRIDE, axis=1) for m in (q, angle, width * NETWORK_STRIDE))  # type: ignore[return-value]


def selective_depth(depth: np.ndarray, empty_depth: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """The live depth inside ``keep`` (the requested object's mask or box), the empty workspace's (I_0) elsewhere.

    GG-CNN then sees only the requested object on an empty table, so it
    cannot propose a grasp on another object.  Pixels of I_0 that are
    invalid take the live depth (a hole in I_0 must not become a pit).
    """
    keep = np.asarray(keep, dtype=bool)
    if depth.shape != empty_depth.shape or keep.shape != depth.shape:
        raise ValueError(f"depth {depth.shape}, empty workspace {empty_depth.shape} and mask {keep.shape} must have one shape")
    out = np.where(keep, depth, empty_depth)
    holes = ~keep & (empty_depth <= 0)
    out[holes] = depth[holes]
    return out.astype(np.float32)


def plane_depth(shape: tuple[int, int], K: np.ndarray, T_base_cam: np.ndarray, z: float) -> np.ndarray:
    """(H, W) depth of the horizontal plane at height ``z`` (base frame) seen from ``T_base_cam``; 0 where it is not in view.

    This is the empty workspace's depth image (the thesis' I_0) for a table
    at a known height, computed rather than captured, so the robot needs no
    picture of the empty table and the camera may move.
    """
    h, w = shape
    R = T_base_cam[:3, :3]
    # the base-frame height change along the ray of pixel (u, v), whose camera z is 1: separable in u and v
    rays_z = (R[2, 1] * (np.arange(h) - K[1, 2]) / K[1, 1] + R[2, 2])[:, None] + (R[2, 0] * (np.arange(w) - K[0, 2]) / K[0, 0])[None, :]
    origin_z = T_base_cam[2, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (z - origin_z) / rays_z  # along the optical axis, since the rays have unit z in the camera
    depth[~np.isfinite(depth) | (depth <= 0)] = 0.0
    return depth.astype(np.float32)


def postprocess(quality: np.ndarray, cos2: np.ndarray, sin2: np.ndarray, width: np.ndarray, sigma: float = 2.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed quality, angle (radians) and width (pixels) maps from GG-CNN's raw outputs (each (S, S)).

    Quality is smoothed with a Gaussian of ``sigma`` pixels, angle and width
    with half of it.
    """
    q = ndimage.gaussian_filter(np.asarray(quality, dtype=np.float32), sigma)
    angle = ndimage.gaussian_filter(np.arctan2(sin2, cos2) / 2.0, sigma / 2)
    w = ndimage.gaussian_filter(np.asarray(width, dtype=np.float32) * WIDTH_SCALE_PX, sigma / 2)
    return q, angle, w


def local_maxima(quality: np.ndarray, k: int, min_distance: int = 8, threshold: float = 0.1) -> np.ndarray:
    """(n, 2) ``(row, col)`` of up to ``k`` local maxima of the quality map above ``threshold``, best first.

    A maximum is a pixel that no pixel within ``min_distance`` exceeds; of
    maxima closer than ``min_distance`` to a better one (a plateau), only
    the better (or, for equals, the first in row order) is kept.
    """
    peaks = (quality == ndimage.maximum_filter(quality, size=2 * min_distance + 1)) & (quality > threshold)
    rows, cols = np.nonzero(peaks)
    order = np.argsort(-quality[rows, cols], kind="stable")
    kept: list[tuple[int, int]] = []
    for r, c in zip(rows[order], cols[order]):
        if all(max(abs(r - kr), abs(c - kc)) > min_distance for kr, kc in kept):
            kept.append((int(r), int(c)))
            if len(kept) == k:
                break
    return np.array(kept, dtype=int).reshape(-1, 2)


def planar_grasps(
    peaks: np.ndarray,
    quality: np.ndarray,
    angle: np.ndarray,
    width_px: np.ndarray,
    crop_depth: np.ndarray,
    window: CropWindow,
    K: np.ndarray,
    T_base_cam: np.ndarray,
    surface_z: float,
    depth_offset: float = 0.02,
    min_tcp_height: float = MIN_TCP_HEIGHT,
) -> GraspSet:
    """Top-down grasps in the base frame from image peaks.

    Args:
        peaks: (n, 2) rows and columns in the crop.
        quality, angle, width_px: the post-processed maps of the crop.
        crop_depth: the crop's (inpainted) depth, metres.
        window: where the crop is in the full image.
        K: (3, 3) camera matrix of the full image.
        T_base_cam: (4, 4) camera pose at capture time.
        surface_z: height of the surface the objects stand on, base frame, metres.
        depth_offset: how far below the grasped surface point the TCP goes, metres.
        min_tcp_height: the least TCP height above the surface (fingertips clear it), metres.

    Returns:
        One grasp per peak (approach straight down, closing along the image
        angle projected onto the table), width in metres, score the quality.
    """
    peaks = np.asarray(peaks, dtype=int).reshape(-1, 2)
    rows, cols = peaks[:, 0], peaks[:, 1]
    z = crop_depth[rows, cols].astype(np.float64)
    u, v = cols + window.left, rows + window.top
    points_cam = np.column_stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z])
    points = points_cam @ T_base_cam[:3, :3].T + T_base_cam[:3, 3]
    theta = angle[rows, cols].astype(np.float64)
    closing = np.column_stack([np.cos(theta), -np.sin(theta), np.zeros_like(theta)]) @ T_base_cam[:3, :3].T
    closing[:, 2] = 0.0
    norm = np.linalg.norm(closing, axis=1)
    ok = norm >= 1e-6  # a closing direction along the optical axis has no horizontal part
    if not ok.any():
        return GraspSet.empty("ggcnn")
    closing = closing[ok] / norm[ok, None]
    approach = np.broadcast_to([0.0, 0.0, -1.0], closing.shape)
    poses = np.repeat(np.eye(4)[None], int(ok.sum()), axis=0)
    poses[:, :3, 0], poses[:, :3, 1], poses[:, :3, 2] = closing, np.cross(approach, closing), approach
    poses[:, :3, 3] = points[ok]
    poses[:, 2, 3] = np.maximum(points[ok, 2] - depth_offset, surface_z + min_tcp_height)
    widths = width_px[rows, cols][ok].astype(np.float64) * z[ok] / K[0, 0]
    return GraspSet.of(poses, widths, quality[rows, cols][ok].astype(np.float64), source="ggcnn")
