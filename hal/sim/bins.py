"""The bins of a simulated cell: the scene's, given to the classes of the object set, and bins laid out for the rest.

:func:`assign_bins` is the one place where a class gets its bin.  Its result, a
:class:`~hal.interfaces.Bins`, is what the cell's ``MoveToBin`` drops the
target in (``bin_for``) and what the bench's judge and
:meth:`hal.sim.world.GroundTruth.in_bin` count the target in (``taking``), so
the two cannot disagree.

Every class of the set gets a bin, in this order:

1. the scene's bin that names it;
2. a scene bin named for classes the set does not have, in the file's order
   (a user's own set takes over the packaged scenes' bins, as it always has);
3. the scene's ``any`` bins, spread over the remaining classes in turn;
4. where the scene has no ``any`` bin, a bin laid out for it (``auto_1``,
   ``auto_2``, ...) by :func:`lay_out_bins`: on the table, beside the bins
   already there, where the arm reaches the drop pose.

A class that finds no room is left without a bin, and ``Bins.note`` says so
(``MoveToBin`` then fails with that reason).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from bt_grasp.geometry import look_at, pose, rot_z
from bt_grasp.kinematics import UR5Kinematics
from bt_grasp.specs import D435, D435Spec
from hal.interfaces import Bin, Bins, Footprint
from hal.sim.scene import SceneSpec

#: Wall thickness of a bin, metres.
BIN_WALL = 0.006
#: The drop pose is this high above a bin's rim, metres.
DROP_ABOVE_RIM = 0.12
#: Space between two bins' inner footprints, metres (the packaged tabletop's: bins of 17 cm, 20 cm apart).
BIN_GAP = 0.03
#: A laid-out bin keeps this far from the robot's base axis, metres (the arm cannot drop well over its own base).
BASE_CLEARANCE = 0.25
#: Heights above the drop pose the arm must reach, metres (MoveToBin comes down from 5 cm above by default).
REACH_HEIGHTS = (0.0, 0.10)
#: Tool yaws at which the drop pose must be reachable (the tool keeps the grasp's yaw), radians.
REACH_YAWS = tuple(k * math.pi / 4 for k in range(8))

Box3 = tuple[np.ndarray, np.ndarray]


def bin_at(name: str, classes: Sequence[str], at: Sequence[float], bin_size: Sequence[float]) -> Bin:
    """A bin of ``bin_size`` (inner extents, wall height) standing on the table (z = 0), centred at ``at`` (x, y)."""
    sx, sy, h = (float(v) for v in bin_size)
    x, y = float(at[0]), float(at[1])
    return Bin(name, tuple(classes), pose(t=(x, y, h + DROP_ABOVE_RIM)), Footprint((x, y), (sx, sy)), h)


def drop_reachable(kinematics: UR5Kinematics) -> Callable[[np.ndarray], bool]:
    """Whether the arm reaches a drop pose (4, 4) pointing down, at every yaw of :data:`REACH_YAWS` and each
    height of :data:`REACH_HEIGHTS` above it (a check by the arm's inverse kinematics)."""
    down = np.diag([1.0, -1.0, -1.0])

    def reachable(T_base_drop: np.ndarray) -> bool:
        p = np.asarray(T_base_drop)[:3, 3]
        poses = np.stack([pose(rot_z(yaw) @ down, p + [0.0, 0.0, dz]) for dz in REACH_HEIGHTS for yaw in REACH_YAWS])
        return bool(kinematics.ik(poses).reachable.all())

    return reachable


def camera_footprint(scene: SceneSpec, camera: D435Spec = D435, far: float = 5.0) -> np.ndarray:
    """(K, 2) the convex outline of what the wrist camera sees of the table (z = 0) at the scene's ``observe`` pose."""
    T = look_at(np.array(scene.observe_eye, dtype=np.float64), np.array(scene.observe_target, dtype=np.float64))
    half_v = math.radians(camera.color_fov_deg[1]) / 2
    half_u = math.atan(math.tan(half_v) * camera.width / camera.height)
    eye = T[:3, 3]
    points = []
    for su, sv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
        ray = T[:3, :3] @ np.array([su * math.tan(half_u), sv * math.tan(half_v), 1.0])
        if ray[2] < -1e-6:
            hit = eye + ray * (-eye[2] / ray[2])
            if np.linalg.norm(hit[:2] - eye[:2]) < far:
                points.append(hit[:2])
                continue
        flat = ray[:2] / max(np.linalg.norm(ray[:2]), 1e-9)  # a ray over the horizon: as far as it matters
        points.append(eye[:2] + flat * far)
    points.append(eye[:2])
    return _hull(np.array(points))


def working_area(scene: SceneSpec) -> np.ndarray:
    """(K, 2) the convex outline of the robot's base and the placement region (grown by half the objects' separation):
    where the arm works to pick, which a laid-out bin keeps clear of."""
    pl = scene.placement
    grow = max(pl.min_separation / 2, 0.05)
    r = BASE_CLEARANCE / math.cos(math.pi / 16)  # a 16-gon around the base's circle
    corners = [(r * math.cos(k * math.pi / 8), r * math.sin(k * math.pi / 8)) for k in range(16)]
    corners += [(x, y) for x in (pl.lo[0] - grow, pl.hi[0] + grow) for y in (pl.lo[1] - grow, pl.hi[1] + grow)]
    return _hull(np.array(corners, dtype=np.float64))


def lay_out_bins(
    count: int,
    scene: SceneSpec,
    taken: Sequence[Footprint],
    furniture: Sequence[Box3],
    reachable: Callable[[np.ndarray], bool],
    camera: D435Spec = D435,
) -> list[tuple[float, float]]:
    """Centres (x, y) of up to ``count`` new bins of the scene's ``bin_size`` (fewer where there is no more room).

    A bin goes on the table (a furniture box whose top is at z = 0), next to the bins already there (the
    ``taken`` inner footprints, continuing their rows at their spacing) or on a grid of that spacing around
    the placement region; clear of the other furniture, of :func:`working_area` and of
    :func:`camera_footprint`; where :func:`drop_reachable`-style ``reachable`` accepts its drop pose.  Of the
    places that qualify, the one nearest the placement region's centre (the shortest carry) is taken first.
    """
    sx, sy, h = (float(v) for v in scene.bin_size)
    pitch = (sx + BIN_GAP, sy + BIN_GAP)
    half = (sx / 2, sy / 2)  # inner; the walls stand outside it
    surfaces = [(lo, hi) for lo, hi in furniture if abs(hi[2]) < 2e-3]
    blockers = [(lo, hi) for lo, hi in furniture if hi[2] >= 2e-3 and lo[2] < h + DROP_ABOVE_RIM + 0.3]
    keep_out = [working_area(scene), camera_footprint(scene, camera)]
    bins = [(f.centre[0], f.centre[1], f.extents[0] / 2, f.extents[1] / 2) for f in taken]
    rejected: set[tuple[float, float]] = set()

    def fits(x: float, y: float) -> bool:
        if any(abs(x - bx) < half[0] + hx + BIN_GAP - 1e-9 and abs(y - by) < half[1] + hy + BIN_GAP - 1e-9 for bx, by, hx, hy in bins):
            return False
        lo, hi = (x - half[0] - BIN_WALL, y - half[1] - BIN_WALL), (x + half[0] + BIN_WALL, y + half[1] + BIN_WALL)  # outer
        if not any(s_lo[0] <= lo[0] and hi[0] <= s_hi[0] and s_lo[1] <= lo[1] and hi[1] <= s_hi[1] for s_lo, s_hi in surfaces):
            return False
        if any(lo[0] < b_hi[0] and b_lo[0] < hi[0] and lo[1] < b_hi[1] and b_lo[1] < hi[1] for b_lo, b_hi in blockers):
            return False
        rect = np.array([lo, (hi[0], lo[1]), hi, (lo[0], hi[1])])
        if any(_overlap(rect, polygon) for polygon in keep_out):
            return False
        return reachable(pose(t=(x, y, h + DROP_ABOVE_RIM)))

    def grid() -> list[tuple[float, float]]:
        return [(cx + i * pitch[0], cy + j * pitch[1]) for i in range(-8, 9) for j in range(-8, 9)]

    cx, cy = (scene.placement.lo[0] + scene.placement.hi[0]) / 2, (scene.placement.lo[1] + scene.placement.hi[1]) / 2
    out: list[tuple[float, float]] = []
    while len(out) < count:
        neighbours = [(bx + dx, by + dy) for bx, by, _, _ in bins for dx, dy in ((pitch[0], 0), (-pitch[0], 0), (0, pitch[1]), (0, -pitch[1]))]
        chosen = None
        ranked = sorted({(round(x, 6), round(y, 6)) for x, y in neighbours + grid()} - rejected,
                        key=lambda c: (round(math.hypot(c[0] - cx, c[1] - cy), 6), c[1], c[0]))
        for c in ranked:
            if fits(*c):
                chosen = c
                break
            rejected.add(c)  # what does not fit now never will: bins are only added
        if chosen is None:
            break
        out.append(chosen)
        bins.append((chosen[0], chosen[1], half[0], half[1]))
    return out


def assign_bins(
    scene: SceneSpec,
    classes: Sequence[str],
    furniture: Sequence[Box3] = (),
    reachable: Callable[[np.ndarray], bool] | None = None,
    camera: D435Spec = D435,
) -> Bins:
    """Every class of an object set given a bin (the module's rules): the scene's bins, then laid-out ones.

    Args:
        scene: the scene (its bins, bin size, placement, observation pose).
        classes: the object set's classes, in its order.
        furniture: the scene's furniture as axis-aligned boxes (lo, hi) (3,) each, base frame.
        reachable: whether the arm reaches a drop pose (default: :func:`drop_reachable` of the UR5 with the 2F-140).
        camera: the wrist camera, whose view at ``observe`` a laid-out bin keeps out of.
    """
    specs = list(scene.bins)
    takes = [list(b.classes) for b in specs]
    named = {c for b in specs for c in b.classes}
    free = [i for i, b in enumerate(specs) if b.classes and not any(c in classes for c in b.classes)]
    left = [c for c in dict.fromkeys(classes) if c not in named]
    while left and free:  # a bin named for classes the set lacks goes to the next class without a bin
        takes[free.pop(0)] = [left.pop(0)]
    bins = [bin_at(b.name, t, b.at, scene.bin_size) for b, t in zip(specs, takes)]
    assigned = {c: b.name for b in bins for c in b.classes}
    spread = [b for b in bins if b.takes_any]
    note = ""
    if left and spread:
        assigned.update({c: spread[k % len(spread)].name for k, c in enumerate(left)})
    elif left:
        if reachable is None:
            from bt_grasp.collision import tcp_in_flange_frame

            reachable = drop_reachable(UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame()))
        centres = lay_out_bins(len(left), scene, [b.footprint for b in bins if b.footprint is not None], furniture, reachable, camera)
        names = {b.name for b in bins}
        k = 0
        for cls, at in zip(left, centres):
            k += 1
            while f"auto_{k}" in names:
                k += 1
            bins.append(bin_at(f"auto_{k}", (cls,), at, scene.bin_size))
            assigned[cls] = f"auto_{k}"
        missing = left[len(centres):]
        if missing:
            note = (f"no room on the table within the arm's reach for a bin of {len(missing)} more class(es) "
                    f"({', '.join(missing)}); name them in the scene's bins, or give it an 'any' bin")
    return Bins(tuple(bins), tuple((c, assigned[c]) for c in dict.fromkeys(classes) if c in assigned), note)


def _hull(points: np.ndarray) -> np.ndarray:
    """(K, 2) the convex hull of 2-D points, counter-clockwise (Andrew's monotone chain)."""
    pts = sorted({(float(x), float(y)) for x, y in points})
    if len(pts) < 3:
        return np.array(pts)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    upper: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def _overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two convex polygons (K, 2) overlap (separating axis test; touching is not overlapping)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for ex, ey in edges:
            axis = np.array([-ey, ex])
            pa, pb = a @ axis, b @ axis
            if pa.max() <= pb.min() + 1e-12 or pb.max() <= pa.min() + 1e-12:
                return False
    return True
