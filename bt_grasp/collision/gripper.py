"""Collision model of the Robotiq 2F-140 with its wrist camera, as data.

The model is a set of boxes, axis-aligned in the *grasp frame*: origin at
the TCP (the centre between the pads), z the approach direction, x the
closing direction (the finger baseline), y = z x x.  Boxes are simplified
geometry, as in the thesis, but complete: the housing from the flange to the
finger roots, the two fingers with their pads at the commanded opening, the
D435 and its bracket.  The space between the pads is *not* in the model: an
object there is what the gripper closes on.

The camera is tilted (see :class:`~bt_grasp.specs.D435Spec`); its box is the
axis-aligned box that encloses the tilted housing, so the model stays
conservative there.
"""

from __future__ import annotations

import math
from functools import lru_cache
from dataclasses import dataclass

import numpy as np

from bt_grasp.geometry import pose
from bt_grasp.specs import D435, ROBOTIQ_2F140, D435Spec, Robotiq2F140Spec


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in the grasp frame.

    Attributes:
        name: the part it stands for (``palm``, ``finger_left`` ...).
        lo, hi: the minimum and maximum corners, metres.
    """

    name: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    @property
    def center(self) -> np.ndarray:
        return (np.array(self.lo) + np.array(self.hi)) / 2.0

    @property
    def size(self) -> np.ndarray:
        return np.array(self.hi) - np.array(self.lo)


@dataclass(frozen=True)
class GripperModel:
    """Boxes of a gripper at one opening, in the grasp frame.

    Attributes:
        boxes: the parts.
        opening: the distance between the pads' inner faces, metres.
    """

    boxes: tuple[Box, ...]
    opening: float

    @property
    def lo(self) -> np.ndarray:
        """(B, 3) minimum corners."""
        return np.array([b.lo for b in self.boxes], dtype=np.float64)

    @property
    def hi(self) -> np.ndarray:
        """(B, 3) maximum corners."""
        return np.array([b.hi for b in self.boxes], dtype=np.float64)

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre (3,) and radius of a sphere around every box (the centre of the overall AABB)."""
        lo, hi = self.lo.min(axis=0), self.hi.max(axis=0)
        centre = (lo + hi) / 2.0
        far_corner = np.maximum(np.abs(self.lo - centre), np.abs(self.hi - centre))  # (B, 3)
        return centre, float(np.linalg.norm(far_corner, axis=1).max())

    def contains(self, points_grasp: np.ndarray) -> np.ndarray:
        """(M,) whether each point (grasp frame, metres) lies inside (or on) any box."""
        p = np.asarray(points_grasp, dtype=np.float64).reshape(-1, 1, 3)
        return np.any(np.all((p >= self.lo[None]) & (p <= self.hi[None]), axis=2), axis=1)

    def inflated(self, margin: float) -> "GripperModel":
        """The same model with every box grown by ``margin`` metres on every side."""
        grown = tuple(Box(b.name, tuple(np.array(b.lo) - margin), tuple(np.array(b.hi) + margin)) for b in self.boxes)
        return GripperModel(grown, self.opening)

    def to_trimesh(self):  # type: ignore[no-untyped-def]
        """The boxes as one trimesh mesh (for exact reference checks and the signed-distance baseline)."""
        import trimesh

        meshes = [trimesh.creation.box(extents=b.size, transform=pose(t=b.center)) for b in self.boxes]
        return trimesh.util.concatenate(meshes)


#: Openings are checked in bins this wide, metres: one model covers every opening of its bin.
OPENING_BIN = 0.01


def model_opening(opening: float | np.ndarray, spec: Robotiq2F140Spec = ROBOTIQ_2F140) -> float | np.ndarray:
    """The top of the bin of openings a real opening falls in, metres (rounded up to :data:`OPENING_BIN`, at most the
    stroke): the key of the model that covers it, :func:`covering_model`."""
    return np.minimum(np.ceil(np.round(np.asarray(opening, dtype=np.float64) / OPENING_BIN, 6)) * OPENING_BIN, spec.stroke)


def covering_model(top: float, spec: Robotiq2F140Spec = ROBOTIQ_2F140, camera: D435Spec | None = D435) -> GripperModel:
    """The model whose fingers cover the real ones at every opening of the bin ``(top - OPENING_BIN, top]``: inner
    faces where the narrowest opening puts them, outer faces where the widest does."""
    return robotiq_2f140(max(top - OPENING_BIN, 0.0), spec, camera, up_to=top)


def robotiq_2f140(opening: float, spec: Robotiq2F140Spec = ROBOTIQ_2F140, camera: D435Spec | None = D435,
                  up_to: float | None = None) -> GripperModel:
    """The 2F-140 at ``opening`` (metres between the pads), with its wrist camera unless ``camera`` is None; with
    ``up_to``, the fingers are widened outwards to cover every opening from ``opening`` to ``up_to``.

    Raises:
        ValueError: the opening is outside 0 to the stroke, or ``up_to`` below it.
    """
    if not 0.0 <= opening <= spec.stroke + 1e-9:
        raise ValueError(f"opening {opening!r} m is outside the 2F-140's stroke 0 to {spec.stroke} m")
    if up_to is not None and not opening <= up_to <= spec.stroke + 1e-9:
        raise ValueError(f"up_to {up_to!r} m must lie between the opening {opening} m and the stroke {spec.stroke} m")
    half = opening / 2.0
    reach = (opening if up_to is None else up_to) / 2.0 - half  # how far the widest opening moves a finger out
    tip = spec.pad_length / 2.0  # pads are centred on the TCP along the approach
    root = -(spec.tcp_offset - spec.body_length)  # finger roots, where the housing ends
    flange = -spec.tcp_offset
    py = spec.pad_width / 2.0
    t = spec.finger_thickness
    boxes = [
        Box("palm", (-spec.body_width / 2, -spec.body_depth / 2, flange), (spec.body_width / 2, spec.body_depth / 2, root)),
        Box("finger_left", (-half - reach - t, -py, root), (-half, py, tip)),
        Box("finger_right", (half, -py, root), (half + reach + t, py, tip)),
    ]
    if camera is not None:
        T = camera_pose_in_grasp_frame(spec, camera)
        centre = T[:3, 3]
        tilt = math.radians(camera.mount_tilt_deg)
        sx, sy, sz = camera.size
        extent_yz = sy * math.cos(tilt) + sz * math.sin(tilt), sy * math.sin(tilt) + sz * math.cos(tilt)
        half_cam = np.array([sx / 2, extent_yz[0] / 2, extent_yz[1] / 2])
        boxes.append(Box("camera", tuple(centre - half_cam), tuple(centre + half_cam)))
        # the bracket clamps on the last wrist link, behind the flange and behind the lens
        boxes.append(Box("camera_bracket", (-0.02, 0.045, flange - 0.05), (0.02, float(centre[1] - half_cam[1]), flange - 0.01)))
    return GripperModel(tuple(boxes), float(opening))


def camera_pose_in_grasp_frame(spec: Robotiq2F140Spec = ROBOTIQ_2F140, camera: D435Spec = D435) -> np.ndarray:
    """``T_tcp_cam``: the D435 colour optical frame (z forward, x right, y down) in the grasp frame.

    The camera sits ``mount_distance`` behind the TCP along the approach axis
    and ``mount_offset`` beside it on the +y side, its optical axis tilted
    ``mount_tilt_deg`` towards the gripper axis; its x axis is the closing
    direction, so the fingers appear at the bottom of the image.
    """
    tilt = math.radians(camera.mount_tilt_deg)
    z_cam = np.array([0.0, -math.sin(tilt), math.cos(tilt)])
    x_cam = np.array([-1.0, 0.0, 0.0])
    y_cam = np.cross(z_cam, x_cam)
    return pose(np.column_stack([x_cam, y_cam, z_cam]), (0.0, camera.mount_offset, -camera.mount_distance))


def tcp_in_flange_frame(spec: Robotiq2F140Spec = ROBOTIQ_2F140) -> np.ndarray:
    """``T_tool0_tcp``: the TCP lies ``tcp_offset`` along the flange's z; its x is the flange's x."""
    return pose(t=(0.0, 0.0, spec.tcp_offset))


def without_own_gripper(points_base: np.ndarray, T_base_cam: np.ndarray, margin: float = 0.01,
                        spec: Robotiq2F140Spec = ROBOTIQ_2F140, camera: D435Spec = D435) -> np.ndarray:
    """The points of a wrist-camera cloud that are not the gripper itself: the robot's self-filter.

    The gripper stood where the camera's pose ``T_base_cam`` puts it, at an opening the frame does not record, so the
    model covers every opening, closed to fully open (its fingers span the whole stroke), grown by ``margin`` metres;
    only the points within its bounding sphere are tested."""
    T_base_grasp = np.asarray(T_base_cam, dtype=np.float64) @ np.linalg.inv(camera_pose_in_grasp_frame(spec, camera))
    model = robotiq_2f140(0.0, spec, camera=None, up_to=spec.stroke).inflated(margin)
    centre, radius = model.bounding_sphere()
    points_base = np.asarray(points_base, dtype=np.float64)
    offset = points_base - (T_base_grasp[:3, :3] @ centre + T_base_grasp[:3, 3])
    near = np.flatnonzero(np.einsum("ij,ij->i", offset, offset) <= radius * radius)
    own = np.zeros(len(points_base), dtype=bool)
    own[near] = model.contains((points_base[near] - T_base_grasp[:3, 3]) @ T_base_grasp[:3, :3])
    return points_base[~own]


@lru_cache(maxsize=8)
def _own_gripper_depth(K: tuple[float, ...], shape: tuple[int, int], margin: float, spec: Robotiq2F140Spec, camera: D435Spec) -> np.ndarray:
    fx, _, cx, _, fy, cy = K[:6]
    h, w = shape
    T_tcp_cam = camera_pose_in_grasp_frame(spec, camera)
    model = robotiq_2f140(0.0, spec, camera=None, up_to=spec.stroke).inflated(margin)
    v, u = np.mgrid[0:h, 0:w]
    rays = np.stack(((u - cx) / fx, (v - cy) / fy, np.ones((h, w))), axis=-1).reshape(-1, 3) @ T_tcp_cam[:3, :3].T  # camera z = 1: t is depth
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (model.lo[:, None, :] - T_tcp_cam[:3, 3]) / rays[None]  # (B, P, 3) the slabs' entry and exit along each ray
        t2 = (model.hi[:, None, :] - T_tcp_cam[:3, 3]) / rays[None]
    near, far = np.nanmax(np.minimum(t1, t2), axis=2), np.nanmin(np.maximum(t1, t2), axis=2)
    hit = far >= np.maximum(near, 0.0)
    depth = np.where(hit, far, 0.0).max(axis=0).reshape(h, w).astype(np.float32)
    depth.setflags(write=False)
    return depth


def own_gripper_depth(K: np.ndarray, shape: tuple[int, int], margin: float = 0.01, spec: Robotiq2F140Spec = ROBOTIQ_2F140,
                      camera: D435Spec = D435) -> np.ndarray:
    """(H, W) float32, read-only: for each pixel of the wrist camera (intrinsics ``K``), the depth (camera z, metres) at
    which its ray leaves the gripper (at every opening, grown by ``margin``), 0 where the ray misses it.

    A pixel whose measured depth is positive and not beyond this is the robot's own gripper, whatever its opening:
    the image form of :func:`without_own_gripper`.  Computed once per camera (a ray against each box of the model).
    """
    K = np.asarray(K, dtype=np.float64)
    return _own_gripper_depth(tuple(K.ravel()), (int(shape[0]), int(shape[1])), float(margin), spec, camera)
