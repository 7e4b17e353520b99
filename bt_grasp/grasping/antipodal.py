"""Antipodal analysis of top-down planar grasps on an object's mesh (the labels GG-CNN learns from).

A top-down grasp closes along a horizontal line.  At the height where the
pads meet the object, the mesh's horizontal section is a set of segments;
the line's outermost crossings of the section are the two contacts.  The
grasp is antipodal when both contact normals lie within the friction cone
around the closing direction (``atan(friction)``), its width fits the
gripper, and the grasp is centred between the contacts.  The analysis is
pure geometry (numpy and trimesh's plane section), in the base frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PlanarGraspLabels:
    """Antipodal top-down grasps of one object.

    Attributes:
        centres: (N, 3) grasp centres on the section plane, base frame, metres.
        closing: (N, 3) unit horizontal closing directions.
        widths: (N,) distance between the contacts, metres.
    """

    centres: np.ndarray
    closing: np.ndarray
    widths: np.ndarray

    def __len__(self) -> int:
        return len(self.widths)


def section_segments(mesh, z: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(S, 2, 2) x-y segments of the mesh's horizontal section at height ``z`` (base frame)."""
    from trimesh.intersections import mesh_plane

    segments = mesh_plane(mesh, plane_normal=[0.0, 0.0, 1.0], plane_origin=[0.0, 0.0, z])
    return np.asarray(segments)[:, :, :2] if len(segments) else np.zeros((0, 2, 2))


def antipodal_grasps(
    mesh,  # type: ignore[no-untyped-def]
    z: float,
    friction: float = 0.5,
    max_width: float = 0.13,
    spacing: float = 0.004,
    n_angles: int = 16,
) -> PlanarGraspLabels:
    """Antipodal top-down grasps of a mesh (base frame) whose contacts lie at height ``z``.

    Args:
        mesh: the object's surface in the base frame (trimesh).
        z: height of the contact plane, metres.
        friction: Coulomb friction coefficient at the contacts.
        max_width: the widest object span the gripper closes on, metres.
        spacing: spacing of the candidate lines across the section, metres.
        n_angles: closing directions tried, over 180 degrees.
    """
    segments = section_segments(mesh, z)
    if len(segments) == 0:
        return PlanarGraspLabels(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    a, b = segments[:, 0], segments[:, 1]
    lo, hi = segments.reshape(-1, 2).min(axis=0), segments.reshape(-1, 2).max(axis=0)
    seg_dir = b - a
    seg_len = np.linalg.norm(seg_dir, axis=1)
    keep = seg_len > 1e-9
    a, b, seg_dir, seg_len = a[keep], b[keep], seg_dir[keep], seg_len[keep]
    normals = np.column_stack([seg_dir[:, 1], -seg_dir[:, 0]]) / seg_len[:, None]
    cos_cone = np.cos(np.arctan(friction))
    centres, closings, widths = [], [], []
    centre = (lo + hi) / 2
    reach = float(np.linalg.norm(hi - lo)) / 2 + spacing
    offsets = np.arange(-reach, reach + 1e-12, spacing)
    for angle in np.arange(n_angles) * np.pi / n_angles:
        d = np.array([np.cos(angle), np.sin(angle)])
        n_perp = np.array([-d[1], d[0]])
        origins = centre + offsets[:, None] * n_perp  # (L, 2) lines c + t d
        # intersect every line with every segment: c + t d = a + s (b - a)
        denom = seg_dir[:, 0] * d[1] - seg_dir[:, 1] * d[0]  # (S,)
        parallel = np.abs(denom) < 1e-12
        safe = np.where(parallel, 1.0, denom)
        diff = a[None, :, :] - origins[:, None, :]  # (L, S, 2)
        t = (diff[..., 0] * (-seg_dir[:, 1]) + diff[..., 1] * seg_dir[:, 0]) / -safe  # along the line
        s = (diff[..., 0] * (-d[1]) + diff[..., 1] * d[0]) / -safe  # along the segment
        hits = (~parallel)[None, :] & (s >= 0.0) & (s <= 1.0)
        for line, (row_hits, row_t) in enumerate(zip(hits, t)):
            if row_hits.sum() < 2:
                continue
            ts, idx = row_t[row_hits], np.flatnonzero(row_hits)
            i_min, i_max = idx[np.argmin(ts)], idx[np.argmax(ts)]
            t_min, t_max = ts.min(), ts.max()
            width = t_max - t_min
            if not 0.003 < width <= max_width:
                continue
            if abs(normals[i_min] @ d) < cos_cone or abs(normals[i_max] @ d) < cos_cone:
                continue
            mid = origins[line] + d * (t_min + t_max) / 2
            centres.append([mid[0], mid[1], z])
            closings.append([d[0], d[1], 0.0])
            widths.append(width)
    if not centres:
        return PlanarGraspLabels(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
    return PlanarGraspLabels(np.array(centres), np.array(closings), np.array(widths))
