"""Pictures of decisions, for people: clouds and grasps projected into the camera's view and seen from above, as PNG.

Colours: the workspace cloud grey, the object's cloud blue; grasps kept green
(the chosen one thick and bright), rejected by the filter orange, by the
collision check red, passed over by IK or the arm's approach check magenta.

Drawn with OpenCV on an RGB array: the clouds' points set at once, lines
antialiased at sub-pixel positions, text in its Hershey font; written
atomically (:mod:`bt_grasp.files`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bt_grasp.geometry import project_points
from bt_grasp.grasping.grasp_set import GraspSet
from bt_grasp.specs import ROBOTIQ_2F140

#: Colours by what became of a grasp.
COLOURS = {"kept": (60, 200, 60), "chosen": (0, 255, 0), "filter": (255, 160, 0), "collision": (230, 40, 40), "ik": (220, 0, 220)}
#: Most grasps drawn of each kind (the best ranked ones).
MOST_DRAWN = 40
#: Sub-pixel bits of the lines' coordinates (OpenCV's ``shift``).
SHIFT = 4
#: Text: font, scale and thickness.
FONT, TEXT_SCALE, TEXT_THICKNESS = 0, 0.38, 1  # cv2.FONT_HERSHEY_SIMPLEX


def gripper_outline(T_base_grasp: np.ndarray, width: float) -> np.ndarray:
    """(4, 3) base-frame polyline of an open two-finger gripper: fingertip, finger root, finger root, fingertip."""
    half, pad = width / 2, ROBOTIQ_2F140.pad_length / 2
    local = np.array([[-half, 0.0, pad], [-half, 0.0, -pad], [half, 0.0, -pad], [half, 0.0, pad]])
    return local @ T_base_grasp[:3, :3].T + T_base_grasp[:3, 3]


def grasp_fates(grasps: GraspSet, chosen: Any | None) -> list[tuple[str, np.ndarray, float]]:
    """(kind, pose, width) of the grasps to draw: the rejected ones by stage, those passed over before the chosen one, the rest."""
    items: list[tuple[str, np.ndarray, float]] = []
    for rejection in grasps.rejections:
        if rejection.stage in ("filter", "collision"):
            items += [(rejection.stage, T, float(w)) for T, w in zip(rejection.poses[:MOST_DRAWN], rejection.widths[:MOST_DRAWN])]
    index = len(grasps)
    if chosen is not None:
        matches = np.flatnonzero(np.all(np.isclose(grasps.poses, chosen.T_base_grasp), axis=(1, 2)))
        index = int(matches[0]) if len(matches) else len(grasps)
    items += [("ik", T, float(w)) for T, w in zip(grasps.poses[:index][:MOST_DRAWN], grasps.widths[:index][:MOST_DRAWN])]
    items += [("kept", T, float(w)) for T, w in zip(grasps.poses[index + 1:][:MOST_DRAWN], grasps.widths[index + 1:][:MOST_DRAWN])]
    if chosen is not None:
        items.append(("chosen", chosen.T_base_grasp, float(chosen.width)))
    return items


def _points(image: np.ndarray, uv: np.ndarray, colours: np.ndarray | tuple[int, int, int]) -> None:
    """Set the pixels nearest (M, 2) points (u right, v down) to their colours ((M, 3) or one); points off the image are skipped."""
    h, w = image.shape[:2]
    with np.errstate(invalid="ignore"):
        inside = np.isfinite(uv).all(axis=1) & (uv[:, 0] > -0.5) & (uv[:, 0] < w - 0.5) & (uv[:, 1] > -0.5) & (uv[:, 1] < h - 0.5)
    u, v = np.rint(uv[inside]).astype(int).T
    image[v, u] = colours if isinstance(colours, tuple) else np.asarray(colours)[inside]


def _polyline(image: np.ndarray, points: np.ndarray, colour: tuple[int, int, int], thickness: int = 1) -> None:
    """An antialiased polyline through (K, 2) pixel points (sub-pixel positions kept); nothing where a point is not finite or
    far off the image."""
    import cv2

    if np.isfinite(points).all() and np.abs(points).max() < 1e5:
        fixed = np.rint(np.asarray(points) * (1 << SHIFT)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(image, [fixed], False, colour, thickness, cv2.LINE_AA, SHIFT)


def _text(image: np.ndarray, text: str, left: int, top: int, colour: tuple[int, int, int],
          background: tuple[int, int, int] | None = None) -> int:
    """Text with its top-left corner at (left, top), pixels, on a filled box of ``background`` if given (to read over a
    photograph); the x just after it."""
    import cv2

    (width, height), below = cv2.getTextSize(text, FONT, TEXT_SCALE, TEXT_THICKNESS)
    if background is not None:
        cv2.rectangle(image, (left - 2, top - 2), (left + width + 1, top + height + below), background, cv2.FILLED)
    cv2.putText(image, text, (left, top + height), FONT, TEXT_SCALE, colour, TEXT_THICKNESS, cv2.LINE_AA)
    return left + width


def _write(path: str | Path, image: np.ndarray) -> Path:
    """Write an RGB image as PNG, atomically (folders made); the path."""
    import cv2

    from bt_grasp.files import replacing

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    with replacing(out) as temporary:
        if not cv2.imwrite(str(temporary), np.ascontiguousarray(image[..., ::-1])):
            raise OSError(f"cannot write the picture '{out}'")
    return out


def grasp_picture(path: str | Path, frame: Any, object_cloud: np.ndarray, workspace_cloud: np.ndarray, grasps: GraspSet,
                  chosen: Any | None = None) -> Path:
    """Write a PNG: left, the clouds and grasps in the camera's view; right, the same seen from above (base x up, y left).

    Args:
        frame: the RGB-D frame (its intrinsics and ``T_base_cam``).
        object_cloud, workspace_cloud: (M, 3) and (K, 3) base-frame points, metres.
        grasps: the grasp set as it reached the grasp choice (with its rejections).
        chosen: the chosen grasp (a PlannedGrasp), if any.
    """
    import cv2

    h, w = frame.depth.shape
    K, T = frame.intrinsics.matrix, frame.T_base_cam
    items = grasp_fates(grasps, chosen)
    centre = np.median(object_cloud, axis=0)
    span = 0.5  # metres across the top view
    scale = h / span

    def top(points: np.ndarray) -> np.ndarray:  # base x up the image, base y to the left
        p = np.asarray(points).reshape(-1, 3)
        return np.column_stack([w + h / 2 - (p[:, 1] - centre[1]) * scale, h / 2 - (p[:, 0] - centre[0]) * scale])

    image = np.full((h, w + h, 3), 255, dtype=np.uint8)
    heights = workspace_cloud[:, 2]
    shade = (180 - 120 * (heights - heights.min()) / max(np.ptp(heights), 1e-6)).astype(np.uint8)  # higher is darker
    for view in (lambda p: project_points(p, K, T), top):
        _points(image, view(workspace_cloud), np.repeat(shade[:, None], 3, axis=1))
        _points(image, view(object_cloud), (40, 90, 255))
        for kind, pose_, width in items:
            _polyline(image, view(gripper_outline(pose_, width)), COLOURS[kind], 3 if kind == "chosen" else 1)
    cv2.line(image, (w, 0), (w, h), (0, 0, 0), 1)
    _text(image, f"{len(object_cloud)} object points, {len(workspace_cloud)} workspace points", 4, 4, (0, 0, 0))
    _text(image, "from above (base x up)", w + 4, 4, (0, 0, 0))
    x = 4
    for kind, colour in (("object", (40, 90, 255)), *COLOURS.items()):
        x = _text(image, kind, x, h - 16, colour) + 14
    return _write(path, image)


def decision_picture(path: str | Path, frame: Any, detections: list[Any], mask: np.ndarray | None, grasps: GraspSet | None,
                     chosen: Any | None) -> Path:
    """Write the planar decision over the frame's colour image: detections (yellow, with class and score), the GG-CNN
    window over the mask (blue), the candidate grasps (red) and the chosen one (green, thick); the path written."""
    import cv2

    from bt_grasp.grasping.planar import window_on_mask

    image = np.array(frame.rgb, dtype=np.uint8)
    boxes = [tuple(int(v) for v in d.box) for d in detections]
    for x0, y0, x1, y1 in boxes:
        cv2.rectangle(image, (x0, y0), (x1, y1), (255, 255, 0), 2)
    if mask is not None and mask.any():
        win = window_on_mask(mask)
        cv2.rectangle(image, (win.left, win.top), (win.left + win.size, win.top + win.size), (0, 160, 255), 1)
    items = [] if grasps is None else [(T, width, (255, 80, 80)) for T, width in zip(grasps.poses, grasps.widths)]
    if chosen is not None:
        items.append((chosen.T_base_grasp, chosen.width, (0, 255, 0)))
    for T, width, colour in items:
        ends = project_points(np.stack([T[:3, 3] - T[:3, 0] * width / 2, T[:3, 3] + T[:3, 0] * width / 2]), frame.intrinsics.matrix,
                              frame.T_base_cam)
        _polyline(image, ends, colour, 3 if colour == (0, 255, 0) else 1)
    for d, (x0, y0, _, _) in zip(detections, boxes):  # the labels over everything
        _text(image, f"{d.cls} {d.score:.2f}", x0 + 2, max(y0 - 14, 0), (255, 255, 0), background=(0, 0, 0))
    return _write(path, image)
