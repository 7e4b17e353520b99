"""Grasps from the simulator's ground truth: an oracle that benchmarks the cell, not perception.

A pick tree that uses these measures the arm, gripper, motion and physics
with perfect knowledge of the target; the learned pipelines are measured
against it.  Grasps are computed from the object's pose and shape: its
reference grasps when it has them, else a horizontal section of its mesh.
"""

from __future__ import annotations

import numpy as np

from bt_grasp.geometry import pose
from bt_grasp.errors import ErrorCode, PlanningFailed
from bt_grasp.grasping import GraspObservation, GraspSet
from bt_grasp.grasping.grasp_set import DEFAULT_OPENING_MARGIN
from bt_grasp.grasping.planar import MIN_TCP_HEIGHT
from bt_grasp.specs import ROBOTIQ_2F140
from hal.sim.world import GroundTruth

#: Side grasps: the TCP stays this high, so the housing (which spans the pads' width and more) clears the surface, metres.
MIN_SIDE_HEIGHT = ROBOTIQ_2F140.body_depth / 2 + 0.006


def _world_mesh(ground_truth: GroundTruth, name: str):  # type: ignore[no-untyped-def]
    """The object's surface in the base frame, as it lies now (it may have tipped over)."""
    spec = next(o.spec for o in ground_truth.world.objects if o.name == name)
    mesh = spec.to_trimesh()
    mesh.apply_transform(ground_truth.object_pose(name))
    return mesh


def _section(mesh, z: float) -> np.ndarray:  # type: ignore[no-untyped-def]
    """(K, 3) points where the horizontal plane at height ``z`` (base frame) cuts the surface."""
    path = mesh.section(plane_origin=[0.0, 0.0, z], plane_normal=[0.0, 0.0, 1.0])
    return np.zeros((0, 3)) if path is None else np.asarray(path.vertices)


def oracle_grasps(ground_truth: GroundTruth, name: str, style: str = "top") -> tuple[np.ndarray, np.ndarray]:
    """``T_base_grasp`` (N, 4, 4) and widths (N,) for an object by instance name, best first.

    Args:
        ground_truth: the simulated cell's ground truth.
        name: the object's instance name.
        style: ``top`` (approach straight down) or ``side`` (approach along +x,
            the base frame's forward axis, as through a printer's open front).
    """
    spec = next(o.spec for o in ground_truth.world.objects if o.name == name)
    T_obj = ground_truth.object_pose(name)
    upright = T_obj[2, 2] > 0.99
    if style == "top" and spec.grasps and upright:
        return np.stack([T_obj @ g.T_obj_grasp for g in spec.grasps]), np.array([g.width for g in spec.grasps])
    mesh = _world_mesh(ground_truth, name)
    base, top = float(mesh.bounds[0][2]), float(mesh.bounds[1][2])
    height = top - base
    if style == "top" and not spec.grasps:
        return clear_top_grasps(mesh)
    z_grasp = float(spec.grasps[0].T_obj_grasp[2, 3]) if spec.grasps and upright else min(max(0.5 * height, MIN_TCP_HEIGHT), height - 0.005)
    if style == "side":
        z_grasp = max(z_grasp, MIN_SIDE_HEIGHT)
    points = _section(mesh, base + min(z_grasp, height - 0.002))
    if len(points) < 3:
        return np.zeros((0, 4, 4)), np.zeros(0)
    centre = points.mean(axis=0)
    poses, widths = [], []
    if style == "top":
        xy = points[:, :2] - centre[:2]
        _, _, vt = np.linalg.svd(xy, full_matrices=False)
        closing = np.array([*vt[1], 0.0])  # across the section's narrow side
        approach = np.array([0.0, 0.0, -1.0])
        candidates = [(closing, approach)]
    else:
        candidates = []
        for pitch in (0.0, 0.35):  # level, then tilted down so that the wrist rises behind the gripper
            for yaw in (0.0, 0.3, -0.3):
                approach = np.array([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)])
                closing = np.cross([0.0, 0.0, 1.0], approach)
                candidates.append((closing / np.linalg.norm(closing), approach))
    for closing, approach in candidates:
        R = np.column_stack([closing, np.cross(approach, closing), approach])
        along = (points - centre) @ closing
        width = float(along.max() - along.min())
        middle = centre + closing * (along.max() + along.min()) / 2
        middle[2] = max(middle[2], base + MIN_TCP_HEIGHT) if style == "top" else middle[2]
        poses.append(pose(R, middle))
        widths.append(width)
    return np.stack(poses), np.array(widths)


#: Heights of the sections a concave part is grasped at (fractions of its height), and closing directions tried, degrees.
SECTION_HEIGHTS = (0.5, 0.7, 0.35, 0.85, 0.2)
CLOSING_YAWS = tuple(range(0, 180, 15))


def clear_top_grasps(mesh, margin: float = DEFAULT_OPENING_MARGIN, samples: int = 4000,  # type: ignore[no-untyped-def]
                     pregrasp_distance: float = 0.12) -> tuple[np.ndarray, np.ndarray]:
    """Top-down grasps of a mesh (base frame) whose open gripper (``margin`` wider than each grasp, the opening the
    grasp set then carries and the motion takes), all the way down its approach (``pregrasp_distance`` metres), meets
    none of the mesh's own surface outside the pads' grip: sections at several heights, closed across each of several directions on
    the material under the pads' strip; best first (the stroke's middle widths, then the height order of
    :data:`SECTION_HEIGHTS`).  A concave part's overhangs and walls rule out the grasps a single section would choose.

    Returns:
        ``T_base_grasp`` (N, 4, 4) and widths (N,), metres.
    """
    import trimesh

    from bt_grasp.collision import clear_along_approach

    base, top = float(mesh.bounds[0][2]), float(mesh.bounds[1][2])
    height = top - base
    surface = np.asarray(trimesh.sample.sample_surface(mesh, samples, seed=0)[0])
    half_pad = ROBOTIQ_2F140.pad_width / 2
    poses, widths, keys = [], [], []
    for rank, fraction in enumerate(SECTION_HEIGHTS):
        z = base + min(max(fraction * height, MIN_TCP_HEIGHT), height - 0.003)
        points = _section(mesh, z)
        if len(points) < 3:
            continue
        for yaw in np.radians(CLOSING_YAWS):
            closing = np.array([np.cos(yaw), np.sin(yaw), 0.0])
            across = np.array([-closing[1], closing[0], 0.0])
            offsets = (points - points.mean(axis=0)) @ across
            for centre_offset in np.unique(np.round(np.quantile(offsets, [0.5, 0.2, 0.8]), 3)):  # pad strips through the section
                strip = points[np.abs(offsets - centre_offset) <= half_pad]
                if len(strip) < 2:
                    continue
                along = strip @ closing
                width = float(along.max() - along.min())
                if not 0.005 <= width <= ROBOTIQ_2F140.stroke - margin:
                    continue
                middle = strip.mean(axis=0) + closing * ((along.max() + along.min()) / 2 - strip.mean(axis=0) @ closing)
                middle[2] = max(z, base + MIN_TCP_HEIGHT)
                R = np.column_stack([closing, np.cross([0.0, 0.0, -1.0], closing), [0.0, 0.0, -1.0]])
                poses.append(pose(R, middle))
                widths.append(width)
                keys.append((abs(width - 0.06), rank))
    if not poses:
        return np.zeros((0, 4, 4)), np.zeros(0)
    T, w = np.stack(poses), np.array(widths)
    clear = clear_along_approach(T, w, surface, margin, pregrasp_distance, 4)
    order = [i for i in sorted(range(len(T)), key=lambda i: keys[i]) if clear[i]]
    return T[order], w[order]


class OraclePlanner:
    """The oracle as a grasp planner (``planner: oracle``): grasps of the observation's target class from the ground truth.

    Args:
        cell: the simulated cell (the only one with a ground truth).
        style: ``top`` or ``side`` (see :func:`oracle_grasps`).

    Raises:
        ValueError: the cell is not simulated.
    """

    def __init__(self, *, cell: object, style: str):
        truth = getattr(cell, "ground_truth", None)
        if not isinstance(truth, GroundTruth):
            raise ValueError("the oracle planner reads the simulator's ground truth: it needs the simulated cell")
        self.truth, self.style = truth, style

    def __call__(self, observation: GraspObservation) -> GraspSet:
        observation.require("oracle", "target")
        names = [n for n in self.truth.object_names() if self.truth.object_class(n) == observation.target]
        if not names:
            raise PlanningFailed(ErrorCode.DETECTION_MISS, f"no '{observation.target}' in the scene")
        poses, widths = oracle_grasps(self.truth, names[0], self.style)
        grasps = GraspSet.of(poses, widths, source="oracle").with_openings(DEFAULT_OPENING_MARGIN)  # as clear_top_grasps checked
        if len(grasps) == 0:
            raise PlanningFailed(ErrorCode.NO_GRASP, f"no {self.style} grasp of '{names[0]}'")
        return grasps.of_object(_world_mesh(self.truth, names[0]).vertices)  # the object as the oracle knows it
