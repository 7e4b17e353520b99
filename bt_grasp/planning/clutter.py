"""Clearing a table of clutter: what is still on it, and which object to take next.

The clearing tree (``trees/clear_table.yaml``) looks, asks :func:`on_table`
what its detections leave on the table, and takes the object
:func:`choose_next` names; it stops when nothing is left.  Everything here
works from what a real cell gives too: an RGB-D frame (depth in metres, the
camera's pose ``T_base_cam``) and the detector's masks; no simulator truth.

Orders (:data:`ORDERS`):

* ``topmost``: the object whose highest point is highest first (the top of a
  pile, which nothing covers);
* ``graspable``: the object with the best grasp score first (a planner's
  best score on each object's mask: GG-CNN's quality);
* ``listed``: the first class of a given list that is on the table
  (selective clearing); a class not in the list is never taken.

Ties are broken by the detector's score, then by the detection's order, so a
choice is deterministic for a frame.  An object that an earlier pick of the
round failed on (:func:`failed_before`: still where that pick aimed) comes
after every other one, whatever the order: VGN's planner, which looks at the
whole scene, tries another object after a failure too, and two failures in a
row on one object would otherwise end the round while others are graspable.

What lies on a bin (inside it, on its walls or its rim) is not on the table:
the detector can take a row of bin walls for an object, and a pick that
closes on a wall leaves the fingers against it.

What the detector does not see is still on the table: :func:`unexplained`
finds what stands above the table in the depth image, off the bins, the
cell's known obstacles and the robot's own gripper, where no detection's mask
reaches, and the clearing trees take it as an object of class
:data:`UNKNOWN_CLASS` (a part the detector was never trained on, or one it
missed in a pile).

A look is taken of a still scene: :func:`depth_change` compares two looks a
moment apart (an object dropped by a failed pick may still roll).

:func:`on_table` and :func:`seen_objects` are the engine's description of a
pile; the target-driven trees may use them to find what lies on top of a
target (the highest object whose mask borders the target's).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_grasp.errors import ErrorCode, PlanningFailed

#: The orders :func:`choose_next` knows.
ORDERS = ("topmost", "graspable", "listed")
#: Percentile of an object's point heights taken as its top (robust to a few noisy depth pixels).
TOP_PERCENTILE = 98.0
#: A detection with more than this share of its points on a bin (:func:`on_bins`) is not on the table.
MAX_BIN_SHARE = 0.5
#: How near (metres, in x and y) an object's centre must be to the centre an earlier pick aimed at to be the object
#: that pick failed on.
SAME_OBJECT_DISTANCE = 0.03
#: Edge, pixels, of the square blocks over which :func:`depth_change` averages each depth image: the sensor's noise
#: (about 1.4 mm at 0.6 m on a D435) falls by the block's edge, a moving object's step of centimetres does not.
STILL_BLOCK = 4


@dataclass(frozen=True)
class SeenObject:
    """One detection, placed in the base frame.

    Attributes:
        index: its index in the frame's detections.
        cls: its class.
        score: the detector's confidence, 0 to 1.
        top: the height of its highest point (:data:`TOP_PERCENTILE` of its points' z), base frame, metres.
        centre: (3,) the median of its points, base frame, metres.
        points: how many valid depth pixels its mask has.
        bin_share: the share of those points that lie on a bin (:func:`on_bins`), 0 to 1.
    """

    index: int
    cls: str
    score: float
    top: float
    centre: np.ndarray
    points: int
    bin_share: float = 0.0


def on_bins(points: np.ndarray, bins: Sequence[Any], margin: float = 0.02, above_rim: float = 0.05) -> np.ndarray:
    """(N,) bool: which points (N, 3), base frame, metres, lie on a bin: over its footprint grown by ``margin`` metres
    (its walls and rim) and at most ``above_rim`` metres over its rim.  Bins without a footprint hold no point.

    Args:
        points: (N, 3) points, base frame, metres.
        bins: the cell's bins (:class:`hal.interfaces.Bin`: ``footprint``, ``rim``).
        margin: how far beyond a bin's inside its walls reach, metres.
        above_rim: how far above the rim a point still counts as the bin's (an object lying in it), metres.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    hit = np.zeros(len(points), dtype=bool)
    for b in bins:
        if b.footprint is None or b.rim is None:
            continue
        (cx, cy), (sx, sy) = b.footprint.centre, b.footprint.extents
        hit |= ((np.abs(points[:, 0] - cx) < sx / 2 + margin) & (np.abs(points[:, 1] - cy) < sy / 2 + margin)
                & (points[:, 2] < b.rim + above_rim))
    return hit


def seen_objects(frame: Any, detections: Sequence[Any], min_points: int = 20,
                 on_a_bin: Callable[[np.ndarray], np.ndarray] | None = None) -> list[SeenObject]:
    """Each detection with enough valid depth, placed in the base frame.

    Args:
        frame: an RGB-D frame (``depth`` (H, W) metres, ``intrinsics.matrix``, ``T_base_cam`` (4, 4)).
        detections: the frame's detections (``cls``, ``score``, ``mask`` (H, W) bool).
        min_points: fewest valid depth pixels of a mask to place it; a detection with fewer is left out.
        on_a_bin: which of (N, 3) points, base frame, lie on a bin ((N,) bool; :func:`on_bins`), for each object's
            ``bin_share``; None: no point does.
    """
    from bt_grasp.perception import frame_cloud

    out = []
    for i, d in enumerate(detections):
        points = frame_cloud(frame, mask=d.mask)
        points = points[np.isfinite(points).all(axis=1)]
        if len(points) < min_points:
            continue
        share = float(np.mean(on_a_bin(points))) if on_a_bin is not None else 0.0
        out.append(SeenObject(i, d.cls, float(d.score), float(np.percentile(points[:, 2], TOP_PERCENTILE)),
                              np.median(points, axis=0), len(points), share))
    return out


def on_table(objects: Sequence[SeenObject], in_a_bin: Callable[[np.ndarray], bool],
             workspace: tuple[float, float, float, float] | None = None, classes: Sequence[str] = ()) -> list[SeenObject]:
    """The objects still to clear: not in a bin nor on one, inside the workspace, and of ``classes`` when it names any.

    An object whose centre lies in a bin, or more than :data:`MAX_BIN_SHARE` of whose points lie on bins, is left out.

    Args:
        objects: the frame's objects (:func:`seen_objects`).
        in_a_bin: whether a point (3,), base frame, lies in one of the cell's bins (objects put away are seen there).
        workspace: (x_min, y_min, x_max, y_max) of the table's area to clear, base frame, metres; None: everywhere.
        classes: only these classes count (selective clearing); empty: every class.
    """
    kept = []
    for o in objects:
        x, y = float(o.centre[0]), float(o.centre[1])
        if in_a_bin(o.centre) or o.bin_share > MAX_BIN_SHARE:
            continue
        if workspace is not None and not (workspace[0] <= x <= workspace[2] and workspace[1] <= y <= workspace[3]):
            continue
        if classes and o.cls not in classes:
            continue
        kept.append(o)
    return kept


#: The class of what stands on the table where no detection is (:func:`unexplained`).
UNKNOWN_CLASS = "unknown"


def unexplained(frame: Any, masks: Sequence[np.ndarray], on_a_bin: Callable[[np.ndarray], np.ndarray],
                obstacles: Sequence[Any] = (), table_z: float = 0.0, height: float = 0.015, min_pixels: int = 150,
                grow_px: int = 4, obstacle_margin: float = 0.005) -> list[np.ndarray]:
    """Masks of what stands on the table that no detection explains: each (H, W) bool, largest first.

    A pixel counts when its depth was measured, its point (base frame) stands more than ``height`` metres above the
    table top at ``table_z``, it is not the robot's own gripper (:func:`~bt_grasp.collision.own_gripper_depth`), not on
    a bin (``on_a_bin``), not inside one of the cell's known ``obstacles`` (boxes with ``size`` and ``T_base_box``,
    grown by ``obstacle_margin`` metres: the depth of their own surfaces is noisy), and no detection's mask grown by
    ``grow_px`` pixels covers it.  (Whether a region lies in the area to clear is :func:`on_table`'s to say.)  Pixels that touch (8-neighbours) make one region; regions of fewer than ``min_pixels`` are noise.

    Args:
        frame: an RGB-D frame (``depth`` (H, W) metres, ``intrinsics.matrix``, ``T_base_cam``).
        masks: the frame's detections' masks, (H, W) bool each.
        on_a_bin: which of (N, 3) base-frame points lie on a bin ((N,) bool; :func:`on_bins`).
        obstacles: the cell's known static boxes (``Cell.obstacles``); the table's own top is left by ``height``.
        table_z: the table top's height, base frame, metres.
        height: how far above the table a point must be to be something on it, metres.
        min_pixels: fewest pixels of a region.
        grow_px: how far around a detection's mask its object may still show, pixels.
        obstacle_margin: how far around a known obstacle a point is still the obstacle's, metres.
    """
    from scipy import ndimage

    from bt_grasp.collision import own_gripper_depth
    from bt_grasp.perception import frame_cloud

    depth = np.asarray(frame.depth)
    valid = np.isfinite(depth) & (depth > 0)
    own = own_gripper_depth(frame.intrinsics.matrix, depth.shape)
    valid &= ~((own > 0) & (depth <= own))
    explained = np.zeros(depth.shape, dtype=bool)
    for mask in masks:
        explained |= np.asarray(mask, dtype=bool)
    if grow_px > 0 and explained.any():
        explained = ndimage.binary_dilation(explained, iterations=int(grow_px))
    valid &= ~explained
    points = frame_cloud(frame, mask=valid)  # row-major, as np.nonzero(valid)
    keep = points[:, 2] > table_z + height
    if len(points):
        keep &= ~np.asarray(on_a_bin(points), dtype=bool)
    for box in obstacles:
        local = (points - box.T_base_box[:3, 3]) @ box.T_base_box[:3, :3]
        keep &= ~(np.abs(local) <= np.asarray(box.size) / 2 + obstacle_margin).all(axis=1)
    standing = np.zeros(depth.shape, dtype=bool)
    v, u = np.nonzero(valid)
    standing[v[keep], u[keep]] = True
    labels, count = ndimage.label(standing, structure=np.ones((3, 3), dtype=bool))
    sizes = np.bincount(labels.ravel(), minlength=count + 1)
    regions = [k for k in range(1, count + 1) if sizes[k] >= min_pixels]
    return [labels == k for k in sorted(regions, key=lambda k: -sizes[k])]


def depth_change(before: np.ndarray, after: np.ndarray, step: float = 0.005, block: int = STILL_BLOCK, share: float = 0.5) -> int:
    """How many blocks of the view moved between two aligned depth images of one camera pose: the square blocks of
    ``block`` x ``block`` pixels in which at least ``share`` of the pixels have depth in both images that differs by
    more than ``step`` metres.

    A look taken while an object still rolls or slides (one dropped by a failed pick, a pile that shifted under a pick)
    shows it where it no longer is; two looks a moment apart that agree show a still scene.  The sensor's noise moves
    single pixels (rarely by ``step``), and the holes at depth edges come and go with it; a moving object changes every
    pixel it leaves or comes to, by its height.

    Args:
        before, after: (H, W) depth, metres along the optical axis, 0 (or non-finite) where invalid.
        step: least change of a pixel's depth that counts as motion, metres.
        block: the blocks' edge, pixels (the images are cropped to a whole number of blocks).
        share: least share of a block's pixels that changed for the block to count, 0 to 1.

    Raises:
        ValueError: images of different shapes or not 2-D, a step that is not positive, a block below 1 pixel.
    """
    before, after = np.asarray(before, dtype=np.float64), np.asarray(after, dtype=np.float64)
    if before.ndim != 2 or before.shape != after.shape:
        raise ValueError(f"two depth images of one shape are needed, got {before.shape} and {after.shape}")
    if not step > 0 or block < 1 or not 0 < share <= 1:
        raise ValueError(f"step must be positive metres, block at least 1 pixel, share in (0, 1]; got {step}, {block}, {share}")
    h, w = (before.shape[0] // block) * block, (before.shape[1] // block) * block
    d0, d1 = before[:h, :w], after[:h, :w]
    with np.errstate(invalid="ignore"):
        changed = (d0 > 0) & (d1 > 0) & (np.abs(d1 - d0) > step)  # NaN compares false: not valid
    counts = changed.reshape(h // block, block, w // block, block).sum(axis=(1, 3))
    return int(np.count_nonzero(counts >= share * block * block))


def failed_before(obj: SeenObject, aims: Sequence[np.ndarray], distance: float = SAME_OBJECT_DISTANCE) -> int:
    """How many earlier picks of the round aimed where ``obj`` still is: their chosen objects' centres (3,), base frame,
    within ``distance`` metres of its centre in x and y (a pick that took its object leaves no object there)."""
    return sum(1 for a in aims if float(np.hypot(*(np.asarray(a)[:2] - obj.centre[:2]))) <= distance)


def choose_next(objects: Sequence[SeenObject], order: str, classes: Sequence[str] = (),
                grasp_scores: Sequence[float] | None = None, aims: Sequence[np.ndarray] = ()) -> SeenObject:
    """The object to take next (see the module's orders); an object earlier picks failed on (:func:`failed_before`)
    comes after those they did not, the fewer failures first, and what no detection explains (class
    :data:`UNKNOWN_CLASS`) after every detected object.

    Args:
        objects: the objects still on the table (:func:`on_table`).
        order: one of :data:`ORDERS`.
        classes: for ``listed``, the classes in the order they are taken.
        grasp_scores: for ``graspable``, each object's best grasp score (the same length as ``objects``;
            a score of -inf for one with no grasp).
        aims: the centres (3,), base frame, metres, of the objects the round's earlier picks chose.

    Raises:
        ValueError: an unknown order, ``listed`` without classes, ``graspable`` without one score per object.
        PlanningFailed: ``detection_miss`` when nothing is left to take; ``no_grasp`` when, by ``graspable``, no
            object has a grasp.
    """
    if order not in ORDERS:
        raise ValueError(f"unknown order {order!r} (one of {', '.join(ORDERS)})")
    if order == "listed" and not classes:
        raise ValueError("order 'listed' needs the classes to take, in order")
    if order == "graspable" and (grasp_scores is None or len(grasp_scores) != len(objects)):
        raise ValueError(f"order 'graspable' needs one grasp score per object ({len(objects)} objects)")
    if not objects:
        raise PlanningFailed(ErrorCode.DETECTION_MISS, "nothing left on the table to take")
    ranked = list(range(len(objects)))
    failed = [failed_before(o, aims) for o in objects]
    unknown = [o.cls == UNKNOWN_CLASS for o in objects]  # what no detection explains comes after every detected object
    if order == "topmost":
        ranked.sort(key=lambda i: (unknown[i], failed[i], -objects[i].top, -objects[i].score, objects[i].index))
    elif order == "graspable":
        assert grasp_scores is not None
        if not np.isfinite(np.asarray(grasp_scores, dtype=np.float64)).any():
            raise PlanningFailed(ErrorCode.NO_GRASP, f"no grasp on any of the {len(objects)} objects on the table")
        ranked.sort(key=lambda i: (not np.isfinite(grasp_scores[i]), unknown[i], failed[i], -grasp_scores[i], -objects[i].score,
                                   objects[i].index))
    else:
        present = [i for i in ranked if objects[i].cls in classes]
        if not present:
            raise PlanningFailed(ErrorCode.DETECTION_MISS, f"none of {', '.join(classes)} is on the table")
        ranked = sorted(present, key=lambda i: (list(classes).index(objects[i].cls), failed[i], -objects[i].top, objects[i].index))
    return objects[ranked[0]]
