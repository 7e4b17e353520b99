"""Build a simulated cell: world, devices, clock and ground truth, from a scene and an object set."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from bt_grasp.collision import camera_pose_in_grasp_frame, tcp_in_flange_frame
from bt_grasp.geometry import invert, look_at
from bt_grasp.kinematics import UR5Kinematics
from bt_grasp.motion import SafetyEnvelope
from bt_grasp.specs import D435, D435Spec
from hal.interfaces import Cell, ObservationView
from hal.sim.devices import SimArm, SimCamera, SimGripper
from hal.sim.objects import ObjectSpec, default_objects
from hal.sim.scene import SceneSpec, load_scene
from hal.sim.world import GroundTruth, SimClock, SimWorld

#: The arm's home joints in simulation: the arm over the table in front of the robot (+x).
SIM_HOME = np.array([np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])


@dataclass
class SimCell(Cell):
    """A :class:`~hal.interfaces.Cell` backed by a pybullet world.

    Attributes:
        world: the physics (tests and benchmarks only).
        ground_truth: object poses and segmentation (tests and benchmarks only, never the pipeline).
        scene: the scene's spec.
    """

    world: SimWorld | None = None
    ground_truth: GroundTruth | None = None
    scene: SceneSpec | None = None

    def close(self) -> None:
        if self.world is not None:
            self.world.close()

    def move_object(self, name: str | None, dx: float, dy: float) -> tuple[str, str]:
        """Shift an object (default: the first placed, usually the target) by (dx, dy) metres, as a part bumped where it
        lies: one that lies in a bin or is in the hand stays where it is.  Its name, and why it stayed ('' when moved)."""
        name, stays = self._lying(name)
        if not stays:
            self.world.shift_object(name, dx, dy)  # type: ignore[union-attr]
        return name, stays

    def fence_object(self, name: str | None, gap: float, height: float) -> tuple[str, list[int], str]:
        """Walls around an object (default: the first placed), ``gap`` metres from it, where it lies: none around one that
        lies in a bin or is in the hand.  Its name, the walls' handles, and why there are none ('' when built)."""
        name, stays = self._lying(name)
        return name, ([] if stays else self.world.fence_object(name, gap, height)), stays  # type: ignore[union-attr]

    def _lying(self, name: str | None) -> tuple[str, str]:
        """The object's name (default: the first placed), and why a world fault leaves it alone ('' where it lies in the
        workspace: a world fault acts on parts lying there, not on one in a bin or in the hand)."""
        assert self.world is not None and self.ground_truth is not None
        name = name or self.world.objects[0].name
        if self.ground_truth.bin_of(name) is not None:
            return name, "it lies in a bin"
        if self.ground_truth.touches_a_finger(name):
            return name, "it is in the hand"
        return name, ""

    def remove_fence(self, walls: list[int]) -> None:
        """Take a fence of :meth:`fence_object` away."""
        assert self.world is not None
        self.world.remove_bodies(walls)

    def set_light(self, level: float) -> None:
        """Change the scene's light level (0 to 1)."""
        assert self.world is not None
        self.world.light = float(level)


def observation_joints(kinematics: UR5Kinematics, scene: SceneSpec, q_ref: np.ndarray, camera: D435Spec = D435) -> np.ndarray:
    """Joints that put the wrist camera at the scene's ``observe`` eye, looking at its target.

    Raises:
        ValueError: the observation pose is out of the arm's reach.
    """
    T_base_cam = look_at(np.array(scene.observe_eye), np.array(scene.observe_target))
    T_base_tcp = T_base_cam @ invert(camera_pose_in_grasp_frame(camera=camera))
    solutions = kinematics.ik(T_base_tcp, q_ref=q_ref)
    if not solutions.reachable[0]:
        raise ValueError(f"scene '{scene.name}': the observation pose (eye {list(scene.observe_eye)}) is out of the arm's reach")
    return solutions.best()[0]


def make_sim_cell(
    scene: str | SceneSpec = "tabletop",
    objects: Mapping[str, ObjectSpec] | None = None,
    *,
    classes: Sequence[str] | None = None,
    target: str | None = None,
    seed: int = 0,
    light: float | None = None,
    random_colours: bool = True,
    camera: D435Spec = D435,
    gui: bool = False,
) -> SimCell:
    """A simulated cell with the arm at the scene's observation pose and the gripper open.

    Args:
        scene: a packaged scene name, a scene file, or a loaded spec.
        objects: object classes by name (default: the six default classes).
        classes: exactly which classes to place; default: ``target`` (if
            given), the objects the scene's ``stack`` names, and distractors drawn at random, ``placement.count`` in all.
        target: a class that must be among the placed objects (placed first).
        seed: seed of the scene (placement, colours) and of the sensor noise.
        light: light level 0 to 1 (default: the scene's).
        random_colours: random object colours (else grey).
        camera: the D435's figures and its mount on the wrist (distance, offset, tilt).
        gui: open pybullet's window.
    """
    spec = scene if isinstance(scene, SceneSpec) else load_scene(scene)
    objects = dict(objects or default_objects())
    if classes is None and target is not None:
        if target not in objects:
            raise KeyError(f"unknown target class '{target}'; known: {', '.join(objects)}")
        rng = np.random.default_rng([seed, 3])
        others = [c for c in objects if c != target]
        extra = rng.choice(len(others), size=min(spec.placement.count - 1, len(others)), replace=False) if others else []
        named = [n for s in spec.stack for n in (s.lies_on, s.object) if n in objects]  # a stack's objects are placed too
        classes = list(dict.fromkeys([target] + named + [others[i] for i in extra]))[:max(spec.placement.count, len(set(named) | {target}))]
    world = SimWorld(spec, objects, classes, seed=seed, random_colours=random_colours, camera=camera, gui=gui)
    kinematics = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())
    envelope = SafetyEnvelope(kinematics=kinematics)
    arm = SimArm(world, envelope)
    try:
        observe = observation_joints(kinematics, spec, SIM_HOME, camera)
    except ValueError as exc:
        world.close()
        raise spec.error("observe", str(exc)) from None
    arm.set_joints(observe)
    gripper = SimGripper(world)
    ground_truth = GroundTruth(world)
    if light is not None:
        world.light = float(light)
    return SimCell(
        arm=arm, gripper=gripper, camera=SimCamera(world, ground_truth, camera), clock=SimClock(world), bins=world.bins, home=SIM_HOME.copy(),
        obstacles=world.obstacles(),
        world=world, ground_truth=ground_truth, kinematics=kinematics, observe_joints=observe, scene=spec,
        observe_view=ObservationView(np.array(spec.observe_eye, dtype=np.float64), np.array(spec.observe_target, dtype=np.float64)),
        T_tcp_cam=camera_pose_in_grasp_frame(camera=camera),
    )
