"""6-DoF grasps on an object's point cloud: a geometric sampler, and the thesis' score-and-orientation filter.

The sampler works as GPD does on a single view, where the far side of the
object is unseen: at sampled surface points it tries hand orientations
around the surface normal (approach into the surface, tilted, and closing
axes turned around the approach) and depths along the approach, and keeps
the hands whose closing region (the volume the pads sweep) holds enough of
the object's points and whose points fit between the open fingers.  Each
kept hand is centred on those points along its closing axis; its width is
their extent along that axis.

Its score, in [0, 1], is the contact quality the cloud can show: for the
points nearest each pad (within ``contact_band`` of the region's extent),
how squarely the best of their normals faces that pad, averaged over the
two pads; a pad on the side of the object that faces away from the camera
counts at least 0.5 (unknown, not bad: a single view rarely sees both
sides).  The hands are evaluated by a compiled kernel, in parallel over
the surface points.

All arrays are in the base frame, metres; grasp frames as in
:mod:`bt_grasp.grasping.grasp_set` (z approach, x closing).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from bt_grasp.geometry import check_points, rotation_angle
from bt_grasp.grasping.grasp_set import GraspSet
from bt_grasp.specs import ROBOTIQ_2F140


@dataclass(frozen=True)
class SamplerParams:
    """What the geometric sampler tries.

    Attributes:
        samples: surface points drawn (at most; fewer when the budget runs out).
        tilts: approach tilts from the inward normal, radians (each tried both ways about two tangent axes; 0 once).
        rolls: closing-axis angles about the approach, in [0, pi) (the gripper is symmetric under a half turn).
        depths: how far the TCP goes beyond the surface point along the approach, metres.
        max_width: widest object extent the open fingers take, metres (the stroke less a margin).
        min_points: fewest object points in the closing region.
        pad_width, pad_length: the closing region's size across and along the approach, metres.
        contact_band: points this near a pad's side of the closing region are its contacts, metres.
        budget: wall-clock seconds after which sampling stops and returns what it has (None: no limit).
        chunk: surface points evaluated per batch (the budget is checked between batches).
    """

    samples: int = 300
    tilts: tuple[float, ...] = (0.0, np.pi / 6)
    rolls: tuple[float, ...] = (0.0, np.pi / 4, np.pi / 2, 3 * np.pi / 4)
    depths: tuple[float, ...] = (0.0, 0.015, 0.03)
    max_width: float = ROBOTIQ_2F140.stroke - 0.02
    min_points: int = 15
    pad_width: float = ROBOTIQ_2F140.pad_width
    pad_length: float = ROBOTIQ_2F140.pad_length
    contact_band: float = 0.006
    budget: float | None = None
    chunk: int = 25

    def __post_init__(self) -> None:
        if self.samples < 1 or self.chunk < 1 or self.min_points < 1:
            raise ValueError(f"samples, chunk and min_points must be at least 1, got {self.samples}, {self.chunk}, {self.min_points}")
        if not 0 < self.max_width <= ROBOTIQ_2F140.stroke:
            raise ValueError(f"max_width must lie in (0, {ROBOTIQ_2F140.stroke}] m, got {self.max_width}")
        if self.budget is not None and self.budget <= 0:
            raise ValueError(f"budget must be positive seconds or None, got {self.budget}")


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of (..., 3) vectors, broadcast: the very operations of ``np.cross`` (equal to the bit), without its
    per-call overhead (a tenth of the time on the sampler's few thousand rows)."""
    out = np.empty(np.broadcast_shapes(np.shape(a), np.shape(b)))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit tangents (M, 3) each, perpendicular to the normals and to each other (the first one horizontal when it can be)."""
    up = np.where(np.abs(normals[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    t1 = cross(normals, up)
    t1 = _unit(t1)
    return t1, cross(normals, t1)


def hand_rotations(normals: np.ndarray, t1: np.ndarray, t2: np.ndarray, params: SamplerParams) -> np.ndarray:
    """(S, H, 3, 3) grasp rotations tried at S surface points: approaches into the surface (the inward normal, and tilted
    by each of ``params.tilts`` both ways about both tangents), each with its closing axis rolled by ``params.rolls``."""
    inward = -normals
    approaches = []
    for tilt in params.tilts:
        if tilt == 0.0:
            approaches.append(inward)
            continue
        for axis in (t1, t2):
            for sign in (1.0, -1.0):  # about an axis perpendicular to the vector: v cos + (k x v) sin
                approaches.append(inward * np.cos(tilt) + cross(axis, inward) * np.sin(sign * tilt))
    rotations = []
    for a in approaches:
        ref = np.where(np.abs(np.einsum("ij,ij->i", a, t1))[:, None] < 0.9, t1, t2)
        b0 = _unit(cross(ref, a))
        a_x_b0 = cross(a, b0)
        for roll in params.rolls:
            b = b0 * np.cos(roll) + a_x_b0 * np.sin(roll)
            rotations.append(np.stack([b, cross(a, b), a], axis=-1))  # columns: closing, y, approach
    return np.stack(rotations, axis=1)


@njit(parallel=True, cache=True)
def _hands_kernel(points, normals, centres, rotations, depths, viewpoint, half_w, half_l, half_max, band, min_points,
                  valid, mid, width, score):  # pragma: no cover - compiled
    """Per (sample, hand, depth): whether the hand fits, its centre offset along x, width and contact score."""
    n_samples, n_hands = rotations.shape[0], rotations.shape[1]
    m = points.shape[0]
    for s in prange(n_samples):
        c = centres[s]
        vx, vy, vz = np.empty(m), np.empty(m), np.empty(m)  # the points from the centre, one array per axis (vector loops)
        for k in range(m):
            vx[k], vy[k], vz[k] = points[k, 0] - c[0], points[k, 1] - c[1], points[k, 2] - c[2]
        ly = np.empty(m)
        inside = np.empty(m, dtype=np.int64)  # the closing region's points, and their x in the hand's frame
        xs = np.empty(m)
        slab = np.empty(m, dtype=np.int64)  # the points within the pads' width (|y| <= half_w), in order, with x and z
        slab_x, slab_z = np.empty(m), np.empty(m)
        for h in range(n_hands):
            R = rotations[s, h]
            r00, r10, r20, r01, r11, r21, r02, r12, r22 = R[0, 0], R[1, 0], R[2, 0], R[0, 1], R[1, 1], R[2, 1], R[0, 2], R[1, 2], R[2, 2]
            for k in range(m):  # y of every point (a loop without branches, which the compiler vectorises)
                ly[k] = vx[k] * r01 + vy[k] * r11 + vz[k] * r21
            n_slab = 0
            for k in range(m):  # the slab: each point written, kept by the count
                slab[n_slab] = k
                n_slab += abs(ly[k]) <= half_w
            for j in range(n_slab):  # the hand's frame of the slab's points, once for all depths (a depth only shifts z)
                k = slab[j]
                slab_x[j] = vx[k] * r00 + vy[k] * r10 + vz[k] * r20
                slab_z[j] = vx[k] * r02 + vy[k] * r12 + vz[k] * r22
            for d in range(depths.shape[0]):
                depth = depths[d]
                count, beyond = 0, 0
                for j in range(n_slab):  # the closing region's points counted, and those beyond the opening (vector loops)
                    in_band = abs(slab_z[j] - depth) <= half_l
                    beyond += in_band & (abs(slab_x[j]) > half_max)
                    count += in_band
                if beyond or count < min_points:
                    continue
                count = 0
                for j in range(n_slab):  # the closing region of a hand that fits: its points kept by the count
                    inside[count] = slab[j]
                    xs[count] = slab_x[j]
                    count += abs(slab_z[j] - depth) <= half_l
                x_lo, x_hi = xs[:count].min(), xs[:count].max()
                best_lo, best_hi = 0.0, 0.0
                for j in range(count):
                    k = inside[j]
                    nx = normals[k, 0] * R[0, 0] + normals[k, 1] * R[1, 0] + normals[k, 2] * R[2, 0]
                    if xs[j] <= x_lo + band:
                        best_lo = max(best_lo, -nx)
                    if xs[j] >= x_hi - band:
                        best_hi = max(best_hi, nx)
                # a pad whose side of the object faces away from the camera touches a surface the view cannot show: unknown
                view_x = (viewpoint[0] - c[0]) * R[0, 0] + (viewpoint[1] - c[1]) * R[1, 0] + (viewpoint[2] - c[2]) * R[2, 0]
                q_lo = best_lo if view_x < 0 else max(best_lo, 0.5)
                q_hi = best_hi if view_x > 0 else max(best_hi, 0.5)
                valid[s, h, d] = True
                mid[s, h, d] = (x_lo + x_hi) / 2
                width[s, h, d] = x_hi - x_lo
                score[s, h, d] = (q_lo + q_hi) / 2


def sample_grasps(points: np.ndarray, normals: np.ndarray, viewpoint: np.ndarray, rng: np.random.Generator,
                  params: SamplerParams = SamplerParams(), clock: Callable[[], float] = time.perf_counter) -> GraspSet:
    """Ranked 6-DoF grasps of an object from its cloud (see the module's description), best score first.

    Args:
        points: (M, 3) the object's points, base frame, metres (outliers removed).
        normals: (M, 3) their unit normals, facing the camera.
        viewpoint: (3,) the camera's position, base frame.
        rng: draws the surface points.
        params: what to try.
        clock: seconds, for the budget.

    Raises:
        ValueError: too few points, or normals of another shape.
    """
    points, normals = _cloud(points, normals)
    if len(points) < params.min_points:
        raise ValueError(f"the object's cloud has {len(points)} points, fewer than the {params.min_points} a grasp needs")
    start = clock()
    chosen = rng.choice(len(points), size=min(params.samples, len(points)), replace=False)
    t1, t2 = tangent_frames(normals[chosen])
    R_all = hand_rotations(normals[chosen], t1, t2, params)  # (S, H, 3, 3): row by row as a batch's would be, in one call
    depths = np.asarray(params.depths, dtype=np.float64)
    viewpoint = np.asarray(viewpoint, dtype=np.float64)
    poses, widths, scores = [], [], []
    for lo in range(0, len(chosen), params.chunk):
        if params.budget is not None and lo > 0 and clock() - start > params.budget:
            break
        batch = chosen[lo:lo + params.chunk]
        T, width, score = _hands(points, normals, viewpoint, points[batch], R_all[lo:lo + len(batch)], depths, params)
        poses.append(T)
        widths.append(width)
        scores.append(score)
    grasps = GraspSet.of(np.concatenate(poses), np.concatenate(widths), np.concatenate(scores), source="antipodal")
    return grasps.sorted_by(-grasps.scores)


def _cloud(points: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The object's points and their normals as float64 arrays, checked (ValueError when malformed or mismatched)."""
    points = check_points(points)
    normals = np.asarray(normals, dtype=np.float64)
    if normals.shape != points.shape:
        raise ValueError(f"normals {normals.shape} do not match points {points.shape}")
    return points, normals


def _hands(points: np.ndarray, normals: np.ndarray, viewpoint: np.ndarray, centres: np.ndarray, R: np.ndarray, depths: np.ndarray,
           params: SamplerParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The hands that fit, of rotations ``R`` (B, H, 3, 3) at ``centres`` (B, 3) pushed ``depths`` (D,) along their
    approach: their poses (K, 4, 4), centred on their points along the closing axis, widths (K,) and scores (K,)."""
    shape = (len(centres), R.shape[1], len(depths))
    valid, mid, width, score = np.zeros(shape, np.bool_), np.zeros(shape), np.zeros(shape), np.zeros(shape)
    _hands_kernel(points, normals, np.ascontiguousarray(centres, dtype=np.float64), np.ascontiguousarray(R, dtype=np.float64), depths,
                  viewpoint, params.pad_width / 2, params.pad_length / 2, params.max_width / 2, params.contact_band, params.min_points,
                  valid, mid, width, score)
    s, h, d = np.nonzero(valid)
    rot = R[s, h]
    T = np.tile(np.eye(4), (len(s), 1, 1))
    T[:, :3, :3] = rot
    T[:, :3, 3] = centres[s] + rot[:, :, 0] * mid[s, h, d][:, None] + rot[:, :, 2] * depths[d][:, None]
    return T, width[s, h, d], score[s, h, d]


def score_hands(points: np.ndarray, normals: np.ndarray, viewpoint: np.ndarray, T_base_grasp: np.ndarray,
                params: SamplerParams = SamplerParams(), source: str = "") -> GraspSet:
    """The geometric sampler's hand test and score for grasps proposed elsewhere (a learned sampler): those whose closing
    region holds at least ``min_points`` points and no point beyond the opening, centred on their points along the
    closing axis, with their width and contact score (in the order given; the others dropped).

    Raises:
        ValueError: malformed points, normals or poses.
    """
    points, normals = _cloud(points, normals)
    T = np.asarray(T_base_grasp, dtype=np.float64).reshape(-1, 4, 4)
    poses, widths, scores = _hands(points, normals, np.asarray(viewpoint, dtype=np.float64), T[:, :3, 3], T[:, None, :3, :3],
                                   np.zeros(1), params)
    return GraspSet.of(poses, widths, scores, source=source)


@njit(parallel=True, cache=True)
def _widening_kernel(points, R, t, half_widths, half_w, tip, probe, tolerance, out):  # pragma: no cover - compiled
    """Per grasp: how many points lie beyond its fingertips (along the approach, by at most ``probe``), between the pads'
    sides (|y| <= half_w), farther out along the closing axis than its contacts (|x| > half width + ``tolerance``)."""
    for g in prange(R.shape[0]):
        count = 0
        for k in range(points.shape[0]):
            dx, dy, dz = points[k, 0] - t[g, 0], points[k, 1] - t[g, 1], points[k, 2] - t[g, 2]
            y = dx * R[g, 0, 1] + dy * R[g, 1, 1] + dz * R[g, 2, 1]
            z = dx * R[g, 0, 2] + dy * R[g, 1, 2] + dz * R[g, 2, 2]
            if abs(y) > half_w or z <= tip or z > tip + probe:
                continue
            x = dx * R[g, 0, 0] + dy * R[g, 1, 0] + dz * R[g, 2, 0]
            count += abs(x) > half_widths[g] + tolerance
        out[g] = count


def widens_beyond_fingertips(grasps: GraspSet, points: np.ndarray, probe: float, tolerance: float = 0.002, min_points: int = 3,
                             pad_width: float = ROBOTIQ_2F140.pad_width, pad_length: float = ROBOTIQ_2F140.pad_length) -> np.ndarray:
    """(N,) bool: the grasps whose fingertips would close on a surface that still widens beyond them.

    Just past a grasp's fingertips (up to ``probe`` metres further along its approach, between the pads' sides), at
    least ``min_points`` of the object's points lie farther out along the closing axis than the grasp's contacts (its
    half width, from its centre, plus ``tolerance``).  The pads then meet the object above its widest part: on a
    cylinder lying on its side grasped from above, above its equator, where the surface slopes out under the pads and
    the squeeze pushes the object down and out of the hand as it lifts.  A pad that reaches past the widest part
    leaves no such point.  The grasps must be centred on their points along the closing axis (the geometric sampler's
    are; :func:`score_hands` centres others).

    Args:
        grasps: N grasps (``T_base_grasp`` (N, 4, 4), ``widths`` (N,) metres).
        points: (M, 3) the object's points, base frame, metres.
        probe: how far beyond the fingertips to look, metres (0: no grasp is flagged).
        tolerance: how much farther out than the contacts a point must lie, metres (depth noise, the cloud's voxels).
        min_points: fewest such points that flag a grasp (a stray point does not).
        pad_width, pad_length: the pads' size across and along the approach, metres (the fingertips lie half the pad
            length beyond the TCP).

    Raises:
        ValueError: malformed points, a negative probe or tolerance, or ``min_points`` below 1.
    """
    points = check_points(points)
    if probe < 0 or tolerance < 0 or min_points < 1:
        raise ValueError(f"probe and tolerance must be 0 or more metres and min_points at least 1, got {probe}, {tolerance}, {min_points}")
    if probe == 0 or len(grasps) == 0 or len(points) == 0:
        return np.zeros(len(grasps), dtype=bool)
    counts = np.zeros(len(grasps), dtype=np.int64)
    _widening_kernel(points, np.ascontiguousarray(grasps.poses[:, :3, :3]), np.ascontiguousarray(grasps.poses[:, :3, 3]),
                     np.ascontiguousarray(grasps.widths / 2, dtype=np.float64), pad_width / 2, pad_length / 2, float(probe),
                     float(tolerance), counts)
    return counts >= min_points


def orientation_distance(R_grasps: np.ndarray, R_current: np.ndarray) -> np.ndarray:
    """(N,) radians from the current gripper rotation to each grasp's, the nearer of the grasp and its half turn about
    the approach (the two-finger gripper is symmetric under it)."""
    half_turn = np.diag([-1.0, -1.0, 1.0])
    return np.minimum(rotation_angle(R_grasps, R_current), rotation_angle(R_grasps @ half_turn, R_current))


def weight_lever(T_base_grasp: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """(N,) the lever arm, metres, of an object's weight about each grasp's closing axis: ``|x . (r x down)|`` with ``x``
    the closing axis, ``r`` from the grasp's centre (the TCP) to ``centre`` (3,), the object's centre of mass (or its
    cloud's centroid), base frame, z up.  The pads hold a torque about their shared axis only by the friction of their
    faces turning on the object: a grasp far from the centre along the object lets it swing out as it lifts.
    """
    T = np.asarray(T_base_grasp, dtype=np.float64).reshape(-1, 4, 4)
    r = np.asarray(centre, dtype=np.float64)[None] - T[:, :3, 3]
    return np.abs(np.einsum("ij,ij->i", T[:, :3, 0], np.cross(r, [0.0, 0.0, -1.0])))


def filter_grasps(grasps: GraspSet, R_current: np.ndarray, min_score: float, max_angle: float, angle_weight: float = 0.5,
                  lever_weight: float = 0.0) -> GraspSet:
    """The thesis' filter (its equations 4.7 to 4.10): keep the grasps scoring at least ``min_score`` whose rotation is
    within ``max_angle`` radians of the gripper's current one (``R_current``, (3, 3) base frame), and rank them by
    ``score - angle_weight * angle / max_angle``, best first.  With ``lever_weight`` (per metre) the rank also loses
    that times :func:`weight_lever` about the centroid of the grasps' object points (the set must carry them)."""
    if not max_angle > 0:
        raise ValueError(f"max_angle must be positive radians, got {max_angle}")
    if lever_weight > 0 and (grasps.object_points is None or not len(grasps.object_points)):
        raise ValueError("lever_weight needs the grasps' object points (GraspSet.of_object)")
    angle = orientation_distance(grasps.poses[:, :3, :3], R_current)
    kept = grasps.keep(grasps.scores >= min_score, "filter", f"score below {min_score}")
    angle = angle[grasps.scores >= min_score]
    near = angle <= max_angle
    kept = kept.keep(near, "filter", f"more than {np.degrees(max_angle):.0f} degrees from the gripper's orientation")
    rank = kept.scores - angle_weight * angle[near] / max_angle
    if lever_weight > 0 and len(kept):
        rank = rank - lever_weight * weight_lever(kept.poses, grasps.object_points.mean(axis=0))
    return kept.sorted_by(-rank)
