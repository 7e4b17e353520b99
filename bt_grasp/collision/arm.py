"""The arm's links and gripper against scene geometry, with python-fcl.

The UR5's links are cylinders fixed to its DH frames (simplified, as the
gripper is: shoulder, upper arm, elbow, forearm and the three wrist
housings), and the gripper adds its boxes on the flange.  The scene is a set
of boxes in the base frame (a table, a printer's frame and walls, bins).
:class:`ArmCollisionChecker` answers which parts touch which obstacles at a
joint configuration, and where along a sampled trajectory the first contact
is.  The base link is left out: it is bolted to the table.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import fcl
import numpy as np

from bt_grasp.collision.gripper import GripperModel, tcp_in_flange_frame
from bt_grasp.collision.held import HeldObject
from bt_grasp.geometry import pose, rot_y
from bt_grasp.kinematics.ur5 import UR5Kinematics
from bt_grasp.specs import UR5, UR5Spec


@dataclass(frozen=True)
class LinkShape:
    """A collision shape fixed to one of the arm's frames.

    Attributes:
        name: the part (``upper_arm`` ...).
        frame: the DH frame it moves with, 0 (base) to 6 (tool0).
        kind: ``cylinder`` (axis along the shape's z) or ``box``.
        size: (radius, length) of a cylinder, or the (x, y, z) extents of a box, metres.
        T_frame_shape: (4, 4) pose of the shape's centre in its frame.
    """

    name: str
    frame: int
    kind: str
    size: tuple[float, ...]
    T_frame_shape: np.ndarray


@dataclass(frozen=True)
class Obstacle:
    """A box of the scene.

    Attributes:
        name: what it is (``table``, ``printer/left_wall`` ...).
        size: (x, y, z) extents, metres.
        T_base_box: (4, 4) pose of the box's centre in the base frame.
    """

    name: str
    size: tuple[float, float, float]
    T_base_box: np.ndarray


def _z_cylinder(name: str, frame: int, radius: float, z0: float, z1: float) -> LinkShape:
    return LinkShape(name, frame, "cylinder", (radius, z1 - z0), pose(t=(0.0, 0.0, (z0 + z1) / 2)))


def _x_cylinder(name: str, frame: int, radius: float, x0: float, x1: float, z: float) -> LinkShape:
    return LinkShape(name, frame, "cylinder", (radius, abs(x1 - x0)), pose(rot_y(np.pi / 2), ((x0 + x1) / 2, 0.0, z)))


def ur5_link_shapes(spec: UR5Spec = UR5) -> tuple[LinkShape, ...]:
    """Simplified UR5 links in its DH frames (frame 0 is the base, z up).

    The upper arm runs from the shoulder (frame 1's origin, at x = -a2 in
    frame 2) to the elbow, offset along the joint axes by the shoulder
    offset; the forearm is offset by the elbow offset; each wrist housing is
    a cylinder around its joint axis.
    """
    a2, a3 = -spec.a[1], -spec.a[2]
    d1, d4, d5, d6 = spec.d[0], spec.d[3], spec.d[4], spec.d[5]
    return (
        _z_cylinder("base", 0, 0.075, 0.0, d1),
        _z_cylinder("shoulder", 1, 0.060, -0.065, spec.shoulder_offset + 0.055),
        _x_cylinder("upper_arm", 2, 0.050, 0.0, a2, spec.shoulder_offset),
        _z_cylinder("elbow", 2, 0.050, spec.elbow_offset - 0.045, spec.shoulder_offset + 0.045),
        _x_cylinder("forearm", 3, 0.040, 0.0, a3, spec.elbow_offset),
        _z_cylinder("wrist_1", 3, 0.045, spec.elbow_offset - 0.04, d4 + 0.045),
        _z_cylinder("wrist_2", 4, 0.045, -0.045, d5),
        _z_cylinder("wrist_3", 5, 0.045, -0.045, d6 - 0.005),
    )


def _fcl_transform(T: np.ndarray) -> fcl.Transform:
    return fcl.Transform(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


class ArmCollisionChecker:
    """Which parts of the arm and gripper touch the scene's boxes.

    Args:
        obstacles: the scene.
        kinematics: the arm's kinematics (its link frames).
        gripper: the gripper's boxes in the grasp frame (None: no gripper).
        T_tool0_tcp: the grasp frame in the flange frame.
        links: the arm's link shapes; the ``base`` link is never checked.
        margin: grow every moving shape by this much, metres.
    """

    def __init__(
        self,
        obstacles: Sequence[Obstacle],
        kinematics: UR5Kinematics | None = None,
        gripper: GripperModel | None = None,
        T_tool0_tcp: np.ndarray | None = None,
        links: Sequence[LinkShape] | None = None,
        margin: float = 0.0,
    ):
        self.kinematics = kinematics or UR5Kinematics()
        self.obstacles = list(obstacles)
        T_tool0_tcp = tcp_in_flange_frame() if T_tool0_tcp is None else T_tool0_tcp
        shapes = [s for s in (links or ur5_link_shapes(self.kinematics.spec)) if s.name != "base"]
        if gripper is not None:
            for box in gripper.boxes:
                shapes.append(LinkShape(f"gripper/{box.name}", 6, "box", tuple(box.size), T_tool0_tcp @ pose(t=box.center)))
        self.shapes = shapes
        self._moving = [fcl.CollisionObject(self._geometry(s, margin), fcl.Transform()) for s in shapes]
        self._static = [fcl.CollisionObject(fcl.Box(*o.size), _fcl_transform(np.asarray(o.T_base_box, dtype=np.float64))) for o in self.obstacles]
        self._request = fcl.CollisionRequest()
        # A conservative prefilter: only a shape whose bounding sphere meets an obstacle's axis-aligned box goes to FCL.
        self._radii = np.array([self._bounding_radius(s, margin) for s in shapes])
        boxes = [(np.asarray(o.T_base_box, dtype=np.float64), np.asarray(o.size, dtype=np.float64) / 2) for o in self.obstacles]
        reach = np.array([np.abs(T[:3, :3]) @ half for T, half in boxes]).reshape(-1, 3)
        centres = np.array([T[:3, 3] for T, _ in boxes]).reshape(-1, 3)
        self._aabb_lo, self._aabb_hi = centres - reach, centres + reach

    @staticmethod
    def _geometry(shape: LinkShape, margin: float) -> fcl.CollisionGeometry:
        if shape.kind == "cylinder":
            radius, length = shape.size
            return fcl.Cylinder(radius + margin, length + 2 * margin)
        if shape.kind == "box":
            return fcl.Box(*(np.array(shape.size) + 2 * margin))
        raise ValueError(f"link shape '{shape.name}' has unknown kind {shape.kind!r}")

    @staticmethod
    def _bounding_radius(shape: LinkShape, margin: float) -> float:
        """Radius of the sphere around the shape's centre that holds the shape grown by ``margin``."""
        if shape.kind == "cylinder":
            radius, length = shape.size
            return float(np.hypot(radius + margin, length / 2 + margin))
        return float(np.linalg.norm(np.array(shape.size) + 2 * margin) / 2)

    def shape_poses(self, q: np.ndarray) -> np.ndarray:
        """(S, 4, 4) base-frame poses of the moving shapes at joints ``q`` (6,)."""
        frames = self.kinematics.link_frames(np.asarray(q, dtype=np.float64))
        return np.stack([frames[s.frame] @ s.T_frame_shape for s in self.shapes])

    def collisions(self, q: np.ndarray) -> list[tuple[str, str]]:
        """(part, obstacle) pairs in contact at joints ``q`` (6,), radians."""
        hits: list[tuple[str, str]] = []
        poses = self.shape_poses(q)
        centres = poses[:, None, :3, 3]  # (S, 1, 3)
        nearest = np.clip(centres, self._aabb_lo[None], self._aabb_hi[None])  # (S, O, 3)
        near = ((nearest - centres) ** 2).sum(axis=2) <= self._radii[:, None] ** 2
        for i in np.flatnonzero(near.any(axis=1)):
            obj = self._moving[i]
            obj.setTransform(_fcl_transform(poses[i]))
            for j in np.flatnonzero(near[i]):
                if fcl.collide(obj, self._static[j], self._request, fcl.CollisionResult()):
                    hits.append((self.shapes[i].name, self.obstacles[j].name))
        return hits

    def first_collision(self, positions: np.ndarray, stride: int = 1, escape: int = 0) -> tuple[int, str, str] | None:
        """The first sample (every ``stride``-th, and the last) of (K, 6) joint positions in contact, or None.

        With ``escape`` > 0 a motion may start in contact and leave it: the (part, obstacle) pairs touching at the
        first sample are let be while the motion moves off them, up to sample ``escape`` and with no other
        contact meanwhile (a hand that closed with a padded finger on a bin's wall lifts away from it).  A contact of
        the start still there after ``escape`` samples or at the last sample, or any other contact, is a hit, as is
        any contact once the motion has come clear.
        """
        positions = np.asarray(positions, dtype=np.float64)
        indices = list(range(0, len(positions), max(stride, 1)))
        if indices[-1] != len(positions) - 1:
            indices.append(len(positions) - 1)
        allowed = set(self.collisions(positions[0])) if escape > 0 else set()
        for k in indices:
            hits = self.collisions(positions[k])
            if allowed:
                if not hits:  # clear of the start's contacts: from here on, every contact counts
                    allowed = set()
                    continue
                if k <= escape and k != indices[-1] and set(hits) <= allowed:  # a motion never ends in its start's contact
                    continue
            if hits:
                return k, hits[0][0], hits[0][1]
        return None


class ArmCheckers:
    """The arm and the gripper, open to a given width, against known obstacles: one :class:`ArmCollisionChecker` per
    centimetre of opening, its fingers covering the real ones at every opening of that centimetre
    (:func:`~bt_grasp.collision.gripper.covering_model`), made when first asked for.

    Args:
        obstacles: the scene's boxes (none: every check passes).
        kinematics: the arm's kinematics, with the TCP.
    """

    def __init__(self, obstacles: Sequence[Obstacle], kinematics: UR5Kinematics):
        self.obstacles, self.kinematics = list(obstacles), kinematics
        self._by_opening: dict[tuple[float, tuple[float, ...] | None], ArmCollisionChecker] = {}

    def at(self, opening: float, held: HeldObject | None = None) -> ArmCollisionChecker | None:
        """The checker for fingers ``opening`` metres apart, carrying ``held`` (the object in the hand) if given (None
        when there are no obstacles)."""
        from bt_grasp.collision.gripper import covering_model, model_opening

        if not self.obstacles:
            return None
        key = (float(model_opening(opening)), held.key() if held is not None else None)
        if key not in self._by_opening:
            links = None
            if held is not None:
                T_tool0_tcp = self.kinematics.T_tool0_tcp
                links = [*ur5_link_shapes(self.kinematics.spec), LinkShape("held object", 6, "box", held.size, T_tool0_tcp @ held.T_tcp_box)]
            self._by_opening[key] = ArmCollisionChecker(self.obstacles, self.kinematics, covering_model(key[0]), links=links)
        return self._by_opening[key]

    def approach_blocked(self, T_base_grasp: np.ndarray, opening: float, q_grasp: np.ndarray, distance: float, checks: int = 4) -> str | None:
        """What stops the straight approach to a grasp from ``distance`` metres back ('wrist_3 on bin/vase/left', 'no IK on
        the way'), checked at the grasp and ``checks`` poses back along it with the fingers ``opening`` apart; None when clear."""
        checker = self.at(opening)
        if checker is None or checks == 0:
            return None
        along = np.stack([pose(t=(0.0, 0.0, -distance * s)) for s in np.linspace(0.0, 1.0, checks + 1)])
        for q in self.kinematics.ik(T_base_grasp @ along, q_ref=q_grasp).best():  # one batched IK for the whole approach
            if np.isnan(q).any():
                return "no IK on the way"
            hits = checker.collisions(q)
            if hits:
                return f"{hits[0][0]} on {hits[0][1]}"
        return None
