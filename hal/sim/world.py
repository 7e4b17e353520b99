"""The pybullet world of a simulated cell: furniture, bins, the robot, the objects, and simulated time.

Each :class:`SimWorld` owns its own pybullet client (DIRECT by default), so
worlds run side by side in one process or many.  Time is simulated: the
world advances in fixed physics steps of :data:`TIME_STEP` seconds, and
devices register controllers that run before every step.  Everything random
(placement, yaw, colours, sensor noise) comes from generators seeded from the
world's seed, so the same seed gives the same scene, images and outcome.

:class:`GroundTruth` gives tests and benchmarks what the pipeline must never
see: object poses, which object is where, the segmentation of a frame, and what
the scene's placement put down (:meth:`GroundTruth.placement`: for a pile or a
packed set, the objects that stayed in the workspace once all came to rest).
"""

from __future__ import annotations

import dataclasses
import math
import tempfile
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from bt_grasp.collision import Obstacle
from bt_grasp.geometry import invert, matrix_from_quat_xyzw, pose, quat_xyzw_from_matrix, rot_z
from bt_grasp.specs import D435, D435Spec
from hal.sim.objects import ObjectSpec
from hal.interfaces import Bin, Bins
from hal.sim.bins import BIN_WALL, assign_bins
from hal.sim.scene import PACKED_REGION, PILE_DROP_REGION, STACK_DROP_GAP, SceneSpec
from hal.sim.urdf import ARM_JOINTS, FINGER_JOINTS, robot_urdf

#: Physics step, seconds.
TIME_STEP = 1.0 / 240.0
#: Friction of furniture and bins.
SURFACE_FRICTION = 0.6
#: An object is at rest when its linear speed is below this (m/s, of its centre of mass) ...
REST_LINEAR_SPEED = 0.002
#: ... and its angular speed below this (rad/s: 1 mm/s at the end of a 10 cm object) ...
REST_ANGULAR_SPEED = 0.02
#: ... at every physics step for this long (simulated seconds): a bounce's top is not rest.
REST_HOLD = 0.1
#: Simulated seconds a placement is given to come to rest after its last object is down.
SETTLE_TIMEOUT = 4.0
#: Simulated seconds each object of a pile is given to come to rest before the next is dropped (VGN's).
DROP_SETTLE = 1.0
#: Draws of a clutter placement (the seed's, then the next offsets) before a placement that never comes to rest is an error.
PLACEMENT_DRAWS = 3
#: Gap a packed object keeps from the others when it is set down, metres: no initial contact.
PACKED_GAP = 0.001
#: Wall thickness of a pile's box, metres.
PILE_BOX_WALL = 0.01


@dataclass
class SpawnedObject:
    """An object in the world: its instance name (``vase``, ``vase_2``), class, body id and spec."""

    name: str
    cls: str
    body: int
    spec: ObjectSpec
    rgba: tuple[float, float, float, float]
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Centre of mass in the object frame: pybullet reports the base pose at it."""
    inertial: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    """Orientation of the principal axes of inertia in the object frame (quaternion x, y, z, w): pybullet reports
    the base's orientation as theirs."""


@dataclass(frozen=True)
class PlacementReport:
    """What the scene's placement put in the cell when it was built (ground truth: the clutter bench's "objects placed").

    Attributes:
        kind: ``spread``, ``pile`` or ``packed`` (:data:`hal.sim.scene.PLACEMENT_KINDS`).
        requested: the classes drawn (or given) to place, in order.
        placed: instance names of the objects that were in the workspace, at rest, when the cell was handed over.
        removed: classes that left the workspace while settling (a pile's objects rolling off) and were taken away.
        unplaced: classes of a packed set for which no place clear of the others was found in ``placement.attempts`` tries.
        draw: which draw came to rest: 0 for the seed's own; k for the k-th re-draw (seeded ``[seed, 4, k]``).
        settle_time: simulated seconds the objects took to come to rest after the last was down (and a pile's box removed).
    """

    kind: str
    requested: tuple[str, ...]
    placed: tuple[str, ...]
    removed: tuple[str, ...] = ()
    unplaced: tuple[str, ...] = ()
    draw: int = 0
    settle_time: float = 0.0

    @property
    def placed_count(self) -> int:
        """How many objects were placed: the protocol's denominator of the declutter rate."""
        return len(self.placed)


class SimWorld:
    """A simulated cell's physics.

    Args:
        scene: the scene to build.
        objects: object classes by name.
        classes: the classes to place, in order (the first is usually the target);
            default: ``scene.placement.count`` distinct classes drawn at random (a clutter placement
            whose count is more than the object set's classes is a :class:`hal.sim.scene.SceneError`).
        seed: seed of every random choice and of the sensor noise.
        random_colours: give each object a random colour (else mid grey).
        camera: the wrist camera's figures and mount.
        gui: open pybullet's window (needs a display).
    """

    def __init__(
        self,
        scene: SceneSpec,
        objects: Mapping[str, ObjectSpec],
        classes: Sequence[str] | None = None,
        seed: int = 0,
        random_colours: bool = True,
        camera: D435Spec = D435,
        gui: bool = False,
    ):
        self.scene = scene
        self.camera_spec = camera
        self.seed = int(seed)
        self.rng = np.random.default_rng([self.seed, 1])
        self.client: int | None = p.connect(p.GUI if gui else p.DIRECT)
        self._tmp = tempfile.TemporaryDirectory(prefix="bt_grasp_sim_")
        try:  # a world that cannot be built (a scene error, a mesh refused) leaves no client or temporary folder behind
            self._build(scene, objects, classes, random_colours, camera)
        except BaseException:
            self.close()
            raise

    def _build(self, scene: SceneSpec, objects: Mapping[str, ObjectSpec], classes: Sequence[str] | None, random_colours: bool,
               camera: D435Spec) -> None:
        self.steps = 0
        self.light = scene.light
        """Light level, 0 (dark) to 1: the camera darkens its colour image with it."""
        self.controllers: list[Callable[[float], None]] = []
        c = self.client
        p.resetSimulation(physicsClientId=c)
        p.setGravity(0, 0, -9.81, physicsClientId=c)
        p.setTimeStep(TIME_STEP, physicsClientId=c)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, numSolverIterations=50, physicsClientId=c)
        self.furniture: dict[str, int] = {}
        for part in scene.furniture:
            if part.mesh is None:
                self.furniture[part.name] = self._static_box(part.size, part.at, part.rgba)
            else:
                self.furniture[part.name] = self._static_mesh(part.mesh, part.scale, part.at, part.rgba)
        self.bins: Bins = assign_bins(scene, list(objects), self._furniture_boxes(), camera=camera)
        """The bins and which class goes to which: the cell's, read by MoveToBin and by :meth:`GroundTruth.in_bin`."""
        for b in self.bins:
            self._bin(b)
        urdf = Path(self._tmp.name) / "robot.urdf"
        urdf.write_text(robot_urdf(camera=camera))
        self.robot = p.loadURDF(str(urdf), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        info = [p.getJointInfo(self.robot, i, physicsClientId=c) for i in range(p.getNumJoints(self.robot, physicsClientId=c))]
        self.joint_index = {j[1].decode(): j[0] for j in info}
        self.link_index = {j[12].decode(): j[0] for j in info}
        self.arm_joints = [self.joint_index[n] for n in ARM_JOINTS]
        self.finger_joints = [self.joint_index[n] for n in FINGER_JOINTS]
        for j in self.finger_joints:
            p.changeDynamics(self.robot, j, lateralFriction=1.0, spinningFriction=0.005, rollingFriction=0.0001,
                             physicsClientId=c)
        for j in range(-1, p.getNumJoints(self.robot, physicsClientId=c)):
            p.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0, physicsClientId=c)
        self.objects: list[SpawnedObject] = []
        available = list(objects)
        pl = scene.placement
        if classes is None:
            if pl.clutter and pl.count > len(available):
                raise scene.error("placement.count", f"a {pl.kind} of {pl.count} objects draws {pl.count} distinct classes (one bin each), "
                                                     f"but the object set has {len(available)} ({', '.join(available)}): lower count, or "
                                                     "use a larger set (--objects random:N, a folder of meshes)")
            picks = self.rng.choice(len(available), size=min(pl.count, len(available)), replace=False)
            classes = [available[i] for i in picks]
            if scene.stack:  # the objects a stack names are placed first (then those drawn, up to count)
                named = list(dict.fromkeys(n for s in scene.stack for n in (s.lies_on, s.object) if n in objects))
                classes = (named + [cl for cl in classes if cl not in named])[:max(pl.count, len(named))]
        unknown = [cl for cl in classes if cl not in objects]
        if unknown:
            raise KeyError(f"unknown object class(es) {', '.join(unknown)}; known: {', '.join(available)}")
        if pl.clutter:
            self.placement = self._place_clutter(list(classes), objects, random_colours)
        else:
            self._place(list(classes), objects, random_colours)
            settle_time = self.wait_until_rest(SETTLE_TIMEOUT) if not self.at_rest() else 0.0
            if settle_time is None:
                raise scene.error("placement", f"the objects did not come to rest within {SETTLE_TIMEOUT:g} s of simulated time "
                                               f"(seed {self.seed}): {self._moving()}")
            self.placement = PlacementReport("spread", tuple(classes), tuple(o.name for o in self.objects), settle_time=settle_time)
        """What the placement put in the cell: :meth:`GroundTruth.placement`."""
        if scene.stack:
            self._stack()

    # ----------------------------------------------------------- building
    def _static_box(self, size: Sequence[float], at: Sequence[float], rgba: Sequence[float]) -> int:
        c = self.client
        half = [s / 2 for s in size]
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba), physicsClientId=c)
        body = p.createMultiBody(0.0, col, vis, basePosition=list(at), physicsClientId=c)
        p.changeDynamics(body, -1, lateralFriction=SURFACE_FRICTION, physicsClientId=c)
        return body

    def _static_mesh(self, path: str, scale: float, at: Sequence[float], rgba: Sequence[float]) -> int:
        """A static mesh (concave allowed: static bodies collide with its triangles)."""
        c = self.client
        mesh_file = self._as_obj(Path(path), f"furniture_{len(self.furniture)}")
        col = p.createCollisionShape(p.GEOM_MESH, fileName=mesh_file, meshScale=[scale] * 3, flags=p.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=c)
        vis = p.createVisualShape(p.GEOM_MESH, fileName=mesh_file, meshScale=[scale] * 3, rgbaColor=list(rgba), physicsClientId=c)
        body = p.createMultiBody(0.0, col, vis, basePosition=list(at), physicsClientId=c)
        p.changeDynamics(body, -1, lateralFriction=SURFACE_FRICTION, physicsClientId=c)
        return body

    def _furniture_boxes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The furniture built so far as axis-aligned boxes (lo, hi), base frame."""
        return [tuple(np.array(v) for v in p.getAABB(body, physicsClientId=self.client)) for body in self.furniture.values()]  # type: ignore[misc]

    def _bin(self, b: Bin) -> None:
        """The floor and four walls of a bin around its footprint, standing on the table."""
        assert b.footprint is not None and b.rim is not None
        (x, y), (sx, sy), h, wall = b.footprint.centre, b.footprint.extents, b.rim, BIN_WALL
        grey = (0.35, 0.5, 0.35, 1.0)
        self.furniture[f"bin/{b.name}/floor"] = self._static_box((sx, sy, wall), (x, y, wall / 2), grey)
        for name, size, centre in (
            ("front", (wall, sy, h), (x - sx / 2, y, h / 2)), ("back", (wall, sy, h), (x + sx / 2, y, h / 2)),
            ("left", (sx, wall, h), (x, y - sy / 2, h / 2)), ("right", (sx, wall, h), (x, y + sy / 2, h / 2)),
        ):
            self.furniture[f"bin/{b.name}/{name}"] = self._static_box(size, centre, grey)

    def _body(self, spec: ObjectSpec, position: Sequence[float], R: np.ndarray, rgba: tuple[float, ...]) -> tuple[int, list[float], list[float]]:
        """A pybullet body of an object with its frame at ``position`` turned by ``R`` (3, 3); its id, its centre of mass and
        the orientation of its principal axes in its frame."""
        c = self.client
        q = quat_xyzw_from_matrix(R).tolist()
        inertial = [0.0, 0.0, 0.0, 1.0]
        inertia_diagonal = None
        mass = spec.mass
        if spec.mesh_path is not None:
            from hal.sim.decompose import physical_mesh

            shape = physical_mesh(spec.mesh_path, spec.scale)  # convex parts for the contacts; the true surface for the camera
            col = p.createCollisionShape(p.GEOM_MESH, fileName=str(shape.collision), meshScale=[spec.scale] * 3, physicsClientId=c)
            vis = p.createVisualShape(p.GEOM_MESH, fileName=str(shape.visual), meshScale=[spec.scale] * 3, rgbaColor=list(rgba),
                                      physicsClientId=c)
            mass = spec.density * shape.volume if mass is None else mass
            com = shape.centre_of_mass.tolist()
            inertial = quat_xyzw_from_matrix(shape.inertia_axes if np.linalg.det(shape.inertia_axes) > 0 else -shape.inertia_axes).tolist()
            inertia_diagonal = (shape.inertia_principal * mass).tolist()
        else:
            types, radii, halves, lengths, positions, orientations = [], [], [], [], [], []
            for piece in spec.pieces:
                if piece.kind == "box":
                    types.append(p.GEOM_BOX)
                    halves.append([s / 2 for s in piece.size])
                    radii.append(0.0)
                    lengths.append(0.0)
                else:
                    types.append(p.GEOM_CYLINDER)
                    halves.append([0.0, 0.0, 0.0])
                    radii.append(piece.size[0])
                    lengths.append(piece.size[1])
                positions.append(piece.T_obj_piece[:3, 3].tolist())
                orientations.append(quat_xyzw_from_matrix(piece.T_obj_piece[:3, :3]).tolist())
            col = p.createCollisionShapeArray(types, radii=radii, halfExtents=halves, lengths=lengths,
                                              collisionFramePositions=positions, collisionFrameOrientations=orientations, physicsClientId=c)
            vis = p.createVisualShapeArray(types, radii=radii, halfExtents=halves, lengths=lengths,
                                           visualFramePositions=positions, visualFrameOrientations=orientations, physicsClientId=c)
            com = _centre_of_mass(spec).tolist()
        body = p.createMultiBody(mass, col, vis, basePosition=list(position), baseOrientation=q,
                                 baseInertialFramePosition=com, baseInertialFrameOrientation=inertial, physicsClientId=c)
        if inertia_diagonal is not None:  # Bullet's own estimate for a compound is its bounding box's
            p.changeDynamics(body, -1, localInertiaDiagonal=inertia_diagonal, physicsClientId=c)
        p.changeVisualShape(body, -1, rgbaColor=list(rgba), physicsClientId=c)
        p.changeDynamics(body, -1, lateralFriction=spec.friction, spinningFriction=0.002, rollingFriction=0.0001, physicsClientId=c)
        return body, com, inertial

    def _as_obj(self, path: Path, name: str) -> str:
        """A user mesh (OBJ or STL) as an OBJ pybullet reads."""
        import trimesh

        out = Path(self._tmp.name) / f"{name}.obj"
        trimesh.load(path, force="mesh").export(out)
        return str(out)

    def _place(self, classes: list[str], objects: Mapping[str, ObjectSpec], random_colours: bool) -> None:
        pl = self.scene.placement
        centres: list[np.ndarray] = []
        for cls in classes:
            for _ in range(2000):
                xy = self.rng.uniform(pl.lo, pl.hi)
                if all(np.linalg.norm(xy - c) >= pl.min_separation for c in centres):
                    break
            else:
                self.close()
                raise self.scene.error("placement", f"no room for {len(classes)} objects {pl.min_separation:g} m apart in the placement region "
                                                    f"{list(pl.lo)} to {list(pl.hi)} (found room for {len(centres)}): widen it, or lower "
                                                    "count or min_separation")
            centres.append(xy)
            rgba = (*self.rng.uniform(0.15, 0.95, 3), 1.0) if random_colours else (0.5, 0.5, 0.5, 1.0)
            yaw = float(self.rng.uniform(-math.pi, math.pi))
            self._spawn(cls, objects[cls], (xy[0], xy[1], pl.z + 0.002), rot_z(yaw), rgba)
        self.settle(0.4)

    def _spawn(self, cls: str, spec: ObjectSpec, position: Sequence[float], R: np.ndarray, rgba: Sequence[float]) -> SpawnedObject:
        """Add an object of class ``cls`` (its instance name: the class, then ``cls_2``, ... for more of it) to the world."""
        count = sum(o.cls == cls for o in self.objects)
        name = cls if count == 0 else f"{cls}_{count + 1}"
        body, com, inertial = self._body(spec, position, R, tuple(rgba))
        obj = SpawnedObject(name, cls, body, spec, tuple(float(v) for v in rgba), tuple(com), tuple(inertial))  # type: ignore[arg-type]
        self.objects.append(obj)
        return obj

    # ------------------------------------------------- clutter (VGN's pile and packed)
    def _place_clutter(self, classes: list[str], objects: Mapping[str, ObjectSpec], random_colours: bool) -> PlacementReport:
        """Place ``classes`` as the scene's pile or packed set, wait until they rest, take away those that left the workspace.

        A draw that does not come to rest within :data:`SETTLE_TIMEOUT` is taken away and drawn again with the next seed
        offset (``[seed, 4, k]``), up to :data:`PLACEMENT_DRAWS` draws; then it is a :class:`hal.sim.scene.SceneError`.
        """
        pl = self.scene.placement
        for draw in range(PLACEMENT_DRAWS):
            rng = np.random.default_rng([self.seed, 4, draw])
            colours = [(*rng.uniform(0.15, 0.95, 3), 1.0) if random_colours else (0.5, 0.5, 0.5, 1.0) for _ in classes]
            unplaced: list[str] = []
            removed: list[str] = []
            if pl.kind == "pile":
                self._pile(classes, objects, colours, rng, removed)
            else:
                unplaced = self._packed(classes, objects, colours, rng, removed)
            settle_time = self.wait_until_rest(SETTLE_TIMEOUT, removed)
            if settle_time is not None:
                return PlacementReport(pl.kind, tuple(classes), tuple(o.name for o in self.objects), tuple(removed), tuple(unplaced), draw,
                                       settle_time)
            moving = self._moving()
            self.remove_bodies([o.body for o in self.objects])
            self.objects.clear()
        raise self.scene.error("placement", f"the {pl.kind} of {len(classes)} objects did not come to rest within {SETTLE_TIMEOUT:g} s of "
                                            f"simulated time in {PLACEMENT_DRAWS} draws (seed {self.seed}; last: {moving})")

    def _pile(self, classes: list[str], objects: Mapping[str, ObjectSpec], colours: list[tuple[float, ...]], rng: np.random.Generator,
              removed: list[str]) -> None:
        """Drop the objects one by one into a box centred in the workspace, then take the box away (VGN's pile); the classes
        of those that leave the workspace are added to ``removed``."""
        pl = self.scene.placement
        (cx, cy), (sx, sy, h), t = pl.centre, pl.box, PILE_BOX_WALL
        grey = (0.75, 0.75, 0.78, 1.0)
        box = [self._static_box((t, sy + 2 * t, h), (cx + sign * (sx + t) / 2, cy, pl.z + h / 2), grey) for sign in (-1, 1)] + \
              [self._static_box((sx, t, h), (cx, cy + sign * (sy + t) / 2, pl.z + h / 2), grey) for sign in (-1, 1)]
        lo, hi = pl.subregion(PILE_DROP_REGION)
        for cls, rgba in zip(classes, colours):
            xy = rng.uniform(lo, hi)
            q = rng.normal(size=4)
            obj = self._spawn(cls, objects[cls], (xy[0], xy[1], pl.z + pl.drop_height), matrix_from_quat_xyzw(q / np.linalg.norm(q)), rgba)
            # the drop height is that of the object's centre; one that would start inside the pile below starts above it
            low, high = (np.array(v) for v in p.getAABB(obj.body, physicsClientId=self.client))
            top = max((p.getAABB(o.body, physicsClientId=self.client)[1][2] for o in self.objects[:-1]), default=pl.z)
            centre = (low[2] + high[2]) / 2
            self._lift(obj, max(pl.z + pl.drop_height - centre, top + 0.01 - low[2]))
            self.wait_until_rest(DROP_SETTLE, removed)
        self.remove_bodies(box)

    def _packed(self, classes: list[str], objects: Mapping[str, ObjectSpec], colours: list[tuple[float, ...]], rng: np.random.Generator,
                removed: list[str]) -> list[str]:
        """Stand the objects upright, one by one, at random over the workspace's middle, each clear of the others by
        :data:`PACKED_GAP` (else taken away, to be tried elsewhere after the others), in ``placement.attempts`` tries in
        all (VGN's packed); the classes left without a place (those that leave the workspace are added to ``removed``)."""
        pl = self.scene.placement
        lo, hi = pl.subregion(PACKED_REGION)
        queue = list(zip(classes, colours))
        for _ in range(pl.attempts):
            if not queue:
                break
            cls, rgba = queue[0]
            xy = rng.uniform(lo, hi)
            yaw = float(rng.uniform(-math.pi, math.pi))
            obj = self._spawn(cls, objects[cls], (xy[0], xy[1], pl.z + 0.1), rot_z(yaw), rgba)
            self._lift(obj, pl.z + 0.002 - p.getAABB(obj.body, physicsClientId=self.client)[0][2])  # its lowest point 2 mm above
            if any(p.getClosestPoints(obj.body, o.body, PACKED_GAP, physicsClientId=self.client) for o in self.objects[:-1]):
                self.remove_bodies([obj.body])
                self.objects.pop()
                queue.append(queue.pop(0))  # the others are tried before it again
                continue
            queue.pop(0)
            self.wait_until_rest(SETTLE_TIMEOUT, removed)  # VGN waits after each: the next is placed among objects that have settled
        return [cls for cls, _ in queue]

    # ------------------------------------------------- stacks (an object laid on another)
    def _stack(self) -> None:
        """Lay the scene's ``stack`` objects on the others, in order (see :mod:`hal.sim.scene`), wait until all rest again,
        and check that each still touches the one it was laid on; the placement's report is brought up to date.

        Raises:
            hal.sim.scene.SceneError: at ``stack[i]``: an object not placed, one that does not come to rest, or one that
                slid off the object below.
        """
        c, pl = self.client, self.scene.placement
        by_name = {o.name: o for o in self.objects}
        removed = list(self.placement.removed) if pl.clutter else None
        for i, entry in enumerate(self.scene.stack):
            for key, name in (("object", entry.object), ("lies_on", entry.lies_on)):
                if name not in by_name:
                    raise self.scene.error(f"stack[{i}].{key}", f"no object '{name}' among those placed ({', '.join(by_name) or 'none'}): "
                                                                f"place its class (the scene's classes, or a larger count)")
            top, below = by_name[entry.object], by_name[entry.lies_on]
            T_base_below = GroundTruth(self).object_pose(below.name)
            T_base_top = GroundTruth(self).object_pose(top.name)
            yaw_below = math.atan2(T_base_below[1, 0], T_base_below[0, 0])
            R = T_base_top[:3, :3] if entry.yaw is None else rot_z(yaw_below + entry.yaw - math.atan2(T_base_top[1, 0], T_base_top[0, 0])) @ T_base_top[:3, :3]
            xy = T_base_below[:2, 3] + T_base_below[:2, :2] @ np.asarray(entry.offset)
            self._set_pose(top, pose(R, (xy[0], xy[1], T_base_top[2, 3])))
            top_low = p.getAABB(top.body, physicsClientId=c)[0][2]
            below_high = p.getAABB(below.body, physicsClientId=c)[1][2]
            self._lift(top, below_high + STACK_DROP_GAP - top_low)
            if self.wait_until_rest(SETTLE_TIMEOUT, removed) is None:
                raise self.scene.error(f"stack[{i}]", f"'{top.name}' laid on '{below.name}' did not come to rest within {SETTLE_TIMEOUT:g} s "
                                                      f"(seed {self.seed}): {self._moving()}")
            if top not in self.objects or not p.getContactPoints(top.body, below.body, physicsClientId=c):
                where = "left the workspace" if top not in self.objects else "came to rest off it"
                raise self.scene.error(f"stack[{i}]", f"'{top.name}' laid on '{below.name}' {where} (seed {self.seed}): change the offset "
                                                      "or the yaw, or lay it on a flatter object")
        self.placement = dataclasses.replace(self.placement, placed=tuple(o.name for o in self.objects),
                                             removed=tuple(removed) if removed is not None else self.placement.removed)

    def _set_pose(self, obj: SpawnedObject, T_base_obj: np.ndarray) -> None:
        """Put an object's frame at ``T_base_obj`` (4, 4), at rest (pybullet places the inertial frame: it is converted)."""
        T_base_inertial = T_base_obj @ pose(matrix_from_quat_xyzw(np.array(obj.inertial)), obj.com)
        p.resetBasePositionAndOrientation(obj.body, T_base_inertial[:3, 3].tolist(), quat_xyzw_from_matrix(T_base_inertial[:3, :3]).tolist(),
                                          physicsClientId=self.client)
        p.resetBaseVelocity(obj.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def _lift(self, obj: SpawnedObject, dz: float) -> None:
        """Move an object up by ``dz`` metres (down if negative), at rest."""
        position, q = p.getBasePositionAndOrientation(obj.body, physicsClientId=self.client)
        p.resetBasePositionAndOrientation(obj.body, [position[0], position[1], position[2] + dz], q, physicsClientId=self.client)
        p.resetBaseVelocity(obj.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def _in_workspace(self, obj: SpawnedObject) -> bool:
        """Whether an object's centre of mass lies over the workspace and no lower than 2 cm below its surface (not fallen
        off the table).  VGN's workspace is a cube; objects dropped from above it are not taken away for being high."""
        pl = self.scene.placement
        x, y, z = p.getBasePositionAndOrientation(obj.body, physicsClientId=self.client)[0]
        return pl.lo[0] <= x <= pl.hi[0] and pl.lo[1] <= y <= pl.hi[1] and z >= pl.z - 0.02

    def at_rest(self) -> bool:
        """Whether every object moves slower than :data:`REST_LINEAR_SPEED` (m/s) and turns slower than
        :data:`REST_ANGULAR_SPEED` (rad/s) now."""
        for o in self.objects:
            linear, angular = p.getBaseVelocity(o.body, physicsClientId=self.client)
            if np.linalg.norm(linear) >= REST_LINEAR_SPEED or np.linalg.norm(angular) >= REST_ANGULAR_SPEED:
                return False
        return True

    def wait_until_rest(self, timeout: float, removed: list[str] | None = None) -> float | None:
        """Step the physics (not the cell's clock) until every object has been at rest (:meth:`at_rest`) at each step for
        :data:`REST_HOLD` simulated seconds; the seconds that took, or None when ``timeout`` seconds passed first.

        With ``removed`` (a clutter placement), an object whose centre leaves the workspace is taken away as it leaves and
        its class appended to ``removed`` (VGN's removal of the objects that fall outside): it no longer counts as moving.
        """
        hold, need = 0, int(round(REST_HOLD / TIME_STEP))
        for step in range(1, int(round(timeout / TIME_STEP)) + 1):
            p.stepSimulation(physicsClientId=self.client)
            if removed is not None:
                outside = [o for o in self.objects if not self._in_workspace(o)]
                if outside:
                    removed += [o.cls for o in outside]
                    self.remove_bodies([o.body for o in outside])
                    self.objects[:] = [o for o in self.objects if o not in outside]
            hold = hold + 1 if self.at_rest() else 0
            if hold >= need:
                return step * TIME_STEP
        return None

    def _moving(self) -> str:
        """The objects not at rest, with their speeds (for an error)."""
        out = []
        for o in self.objects:
            linear, angular = (float(np.linalg.norm(v)) for v in p.getBaseVelocity(o.body, physicsClientId=self.client))
            if linear >= REST_LINEAR_SPEED or angular >= REST_ANGULAR_SPEED:
                out.append(f"{o.name} at {linear:.3f} m/s, {angular:.2f} rad/s")
        return ", ".join(out) or "none moving"

    def obstacles(self) -> list[Obstacle]:
        """The static geometry (furniture and bins) as boxes in the base frame (meshes by their bounding box)."""
        out = []
        for name, body in self.furniture.items():
            lo, hi = (np.array(v) for v in p.getAABB(body, physicsClientId=self.client))
            out.append(Obstacle(name, tuple(hi - lo), pose(t=(lo + hi) / 2)))
        return out

    def shift_object(self, name: str, dx: float, dy: float) -> None:
        """Move an object by (dx, dy) metres at once, keeping its height and orientation, at rest."""
        obj = next((o for o in self.objects if o.name == name), None)
        if obj is None:
            raise KeyError(f"no object '{name}' in the scene")
        position, q = p.getBasePositionAndOrientation(obj.body, physicsClientId=self.client)
        p.resetBasePositionAndOrientation(obj.body, [position[0] + dx, position[1] + dy, position[2]], q, physicsClientId=self.client)
        p.resetBaseVelocity(obj.body, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def fence_object(self, name: str, gap: float = 0.02, height: float = 0.08, thickness: float = 0.01) -> list[int]:
        """Four static walls around an object's footprint, ``gap`` metres from it: no gripper finger fits beside it. Their bodies."""
        obj = next((o for o in self.objects if o.name == name), None)
        if obj is None:
            raise KeyError(f"no object '{name}' in the scene")
        lo, hi = (np.asarray(v) for v in p.getAABB(obj.body, physicsClientId=self.client))
        (cx, cy), (hx, hy) = (lo[:2] + hi[:2]) / 2, (hi[:2] - lo[:2]) / 2 + gap
        z, grey = self.scene.placement.z + height / 2, (0.6, 0.6, 0.6, 1.0)
        return [self._static_box((thickness, 2 * (hy + thickness), height), (cx + sx * (hx + thickness / 2), cy, z), grey) for sx in (-1, 1)] + \
               [self._static_box((2 * hx, thickness, height), (cx, cy + sy * (hy + thickness / 2), z), grey) for sy in (-1, 1)]

    def remove_bodies(self, bodies: Sequence[int]) -> None:
        """Take bodies (a fence) out of the world."""
        for body in bodies:
            p.removeBody(body, physicsClientId=self.client)

    # ---------------------------------------------------------- stepping
    @property
    def time(self) -> float:
        """Simulated seconds since the world was built (settling excluded)."""
        return self.steps * TIME_STEP

    def step(self) -> None:
        """Run the controllers, then one physics step."""
        t = self.time
        for control in self.controllers:
            control(t)
        p.stepSimulation(physicsClientId=self.client)
        self.steps += 1

    def settle(self, seconds: float) -> None:
        """Let the objects come to rest without advancing the cell's clock."""
        for _ in range(int(round(seconds / TIME_STEP))):
            p.stepSimulation(physicsClientId=self.client)

    def render_overview(self, width: int = 960, height: int = 720) -> np.ndarray:
        """(H, W, 3) uint8 view of the whole cell from above and to the side (for people, not the pipeline)."""
        view = p.computeViewMatrix(cameraEyePosition=[-0.45, -1.45, 1.3], cameraTargetPosition=[0.45, 0.0, 0.1], cameraUpVector=[0, 0, 1],
                                   physicsClientId=self.client)
        projection = p.computeProjectionMatrixFOV(45.0, width / height, 0.05, 6.0, physicsClientId=self.client)
        _, _, rgba, _, _ = p.getCameraImage(width, height, view, projection, renderer=p.ER_TINY_RENDERER,
                                            lightDirection=[0.4, -0.3, 1.0], shadow=1, physicsClientId=self.client)
        return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()

    def close(self) -> None:
        """Disconnect the world's pybullet client (once: its id may be reused by a later world)."""
        if self.client is not None:
            if p.isConnected(self.client):
                p.disconnect(self.client)
            self.client = None
        self._tmp.cleanup()

    def __del__(self) -> None:  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass


def _centre_of_mass(spec: ObjectSpec) -> np.ndarray:
    """Volume-weighted centre of the pieces (uniform density), in the object frame."""
    volumes, centres = [], []
    for piece in spec.pieces:
        v = float(np.prod(piece.size)) if piece.kind == "box" else math.pi * piece.size[0] ** 2 * piece.size[1]
        volumes.append(v)
        centres.append(piece.T_obj_piece[:3, 3])
    w = np.array(volumes)
    return (np.array(centres) * w[:, None]).sum(axis=0) / w.sum()


class SimClock:
    """The cell's clock: simulated seconds; advancing it steps the world's physics."""

    def __init__(self, world: SimWorld):
        self.world = world

    def now(self) -> float:
        return self.world.time

    def advance_to(self, t: float) -> None:
        while self.world.time < t - 1e-9:
            self.world.step()


class GroundTruth:
    """What only tests and benchmarks may see of a simulated cell (never the pipeline)."""

    def __init__(self, world: SimWorld):
        self.world = world
        self.segmentations: dict[int, np.ndarray] = {}

    def object_pose(self, name: str) -> np.ndarray:
        """``T_base_obj`` (4, 4) of an object by instance name."""
        obj = self._object(name)
        position, q = p.getBasePositionAndOrientation(obj.body, physicsClientId=self.world.client)
        T_base_inertial = pose(matrix_from_quat_xyzw(np.array(q)), position)  # pybullet reports the inertial frame
        return T_base_inertial @ invert(pose(matrix_from_quat_xyzw(np.array(obj.inertial)), obj.com))

    def object_names(self) -> list[str]:
        return [o.name for o in self.world.objects]

    def placement(self) -> PlacementReport:
        """What the scene's placement put in the cell when it was built: the classes asked for, the objects placed (at rest,
        in the workspace; ``placed_count`` is the declutter rate's denominator), those taken away as they left the
        workspace, and those a packed set found no room for.  It does not change as objects are picked."""
        return self.world.placement

    def object_class(self, name: str) -> str:
        return self._object(name).cls

    def _object(self, name: str) -> SpawnedObject:
        for o in self.world.objects:
            if o.name == name:
                return o
        raise KeyError(f"no object '{name}' in the scene (objects: {', '.join(self.object_names())})")

    def body_of(self, name: str) -> int:
        return self._object(name).body

    def in_contact_with_fingers(self, name: str) -> bool:
        """Whether both fingers touch the object."""
        return all(self._finger_contacts(name))

    def touches_a_finger(self, name: str) -> bool:
        """Whether either finger touches the object."""
        return any(self._finger_contacts(name))

    def _finger_contacts(self, name: str) -> list[bool]:
        w = self.world
        body = self._object(name).body
        return [bool(p.getContactPoints(w.robot, body, linkIndexA=j, physicsClientId=w.client)) for j in w.finger_joints]

    def bin_of(self, name: str) -> Bin | None:
        """The bin whose footprint holds the object's centre, below its rim (:meth:`hal.interfaces.Bin.contains`), or None."""
        return self.world.bins.holding(self.object_pose(name)[:3, 3])

    def in_bin(self, name: str, cls: str | None = None) -> bool:
        """Whether the object lies in a bin that takes ``cls`` (default: the object's own class), by the world's one bin
        assignment (``bins.taking``), the one the cell's MoveToBin reads."""
        held_in = self.bin_of(name)
        return held_in is not None and held_in in self.world.bins.taking(self.object_class(name) if cls is None else cls)

    def segmentation(self, frame_index: int) -> np.ndarray:
        """(H, W) int32 of a captured frame: the index in :meth:`object_names` of the object seen at each pixel, -1 elsewhere."""
        try:
            return self.segmentations[frame_index]
        except KeyError:
            raise KeyError(f"no segmentation kept for frame {frame_index} (kept: {sorted(self.segmentations)})") from None
