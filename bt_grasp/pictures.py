"""Pictures of decisions, for people: clouds and grasps projected into the camera's view and seen from above, as PNG.

Colours: the workspace cloud grey, the object's cloud blue; grasps kept green
(the chosen one thick and bright), rejected by the filter orange, by the
collision check red, passed over by IK or the arm's approach check magenta.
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


def grasp_picture(path: str | Path, frame: Any, object_cloud: np.ndarray, workspace_cloud: np.ndarray, grasps: GraspSet,
                  chosen: Any | None = None) -> Path:
    """Write a PNG: left, the clouds and grasps in the camera's view; right, the same seen from above (base x up, y left).

    Args:
        frame: the RGB-D frame (its intrinsics and ``T_base_cam``).
        object_cloud, workspace_cloud: (M, 3) and (K, 3) base-frame points, metres.
        grasps: the grasp set as it reached the grasp choice (with its rejections).
        chosen: the chosen grasp (a PlannedGrasp), if any.
    """
    from PIL import Image, ImageDraw

    h, w = frame.depth.shape
    K, T = frame.intrinsics.matrix, frame.T_base_cam
    items = grasp_fates(grasps, chosen)
    centre = np.median(object_cloud, axis=0)
    span = 0.5  # metres across the top view
    scale = h / span

    def top(points: np.ndarray) -> np.ndarray:  # base x up the image, base y to the left
        p = np.asarray(points).reshape(-1, 3)
        return np.column_stack([w + h / 2 - (p[:, 1] - centre[1]) * scale, h / 2 - (p[:, 0] - centre[0]) * scale])

    image = Image.new("RGB", (w + h, h), (255, 255, 255))
    draw = ImageDraw.Draw(image)
    for view in (lambda p: project_points(p, K, T), top):
        heights = workspace_cloud[:, 2]
        shade = (180 - 120 * (heights - heights.min()) / max(np.ptp(heights), 1e-6)).astype(int)  # higher is darker
        for (u, v), g in zip(view(workspace_cloud), shade):
            if np.isfinite(u):
                draw.point((u, v), fill=(g, g, g))
        for u, v in view(object_cloud):
            if np.isfinite(u):
                draw.point((u, v), fill=(40, 90, 255))
        for kind, pose_, width in items:
            line = view(gripper_outline(pose_, width))
            if np.isfinite(line).all():
                draw.line([tuple(p) for p in line], fill=COLOURS[kind], width=3 if kind == "chosen" else 1)
    draw.line([(w, 0), (w, h)], fill=(0, 0, 0))
    draw.text((4, 4), f"{len(object_cloud)} object points, {len(workspace_cloud)} workspace points", fill=(0, 0, 0))
    draw.text((w + 4, 4), "from above (base x up)", fill=(0, 0, 0))
    x = 4
    for kind, colour in (("object", (40, 90, 255)), *COLOURS.items()):
        draw.text((x, h - 14), kind, fill=colour)
        x += 8 * len(kind) + 12
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    image.save(out)
    return out


def decision_picture(path: str | Path, frame: Any, detections: list[Any], mask: np.ndarray | None, grasps: GraspSet | None,
                     chosen: Any | None) -> Path:
    """Write the planar decision over the frame's colour image: detections (yellow, with class and score), the GG-CNN
    window over the mask (blue), the candidate grasps (red) and the chosen one (green, thick); the path written."""
    from PIL import Image, ImageDraw

    from bt_grasp.grasping.planar import window_on_mask

    image = Image.fromarray(frame.rgb)
    draw = ImageDraw.Draw(image)
    for d in detections:
        draw.rectangle(d.box, outline=(255, 255, 0), width=2)
        draw.text((d.box[0] + 2, max(d.box[1] - 12, 0)), f"{d.cls} {d.score:.2f}", fill=(255, 255, 0))
    if mask is not None and mask.any():
        w = window_on_mask(mask)
        draw.rectangle((w.left, w.top, w.left + w.size, w.top + w.size), outline=(0, 160, 255), width=1)
    items = [] if grasps is None else [(T, w, (255, 80, 80)) for T, w in zip(grasps.poses, grasps.widths)]
    if chosen is not None:
        items.append((chosen.T_base_grasp, chosen.width, (0, 255, 0)))
    for T, width, colour in items:
        ends = project_points(np.stack([T[:3, 3] - T[:3, 0] * width / 2, T[:3, 3] + T[:3, 0] * width / 2]), frame.intrinsics.matrix,
                              frame.T_base_cam)
        draw.line([tuple(e) for e in ends], fill=colour, width=3 if colour == (0, 255, 0) else 1)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path)
    return path
