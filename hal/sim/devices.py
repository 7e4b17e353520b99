"""Simulated UR5, Robotiq 2F-140 and wrist D435 behind the HAL's interfaces.

* :class:`SimArm` tracks a joint trajectory with the joints' position motors
  as the world steps; a tracking error beyond :data:`PROTECTIVE_STOP_ERROR`
  (the arm is blocked) is a protective stop, as a UR's force monitoring would
  call it.  Every trajectory passes the safety envelope first.
* :class:`SimGripper` moves both fingers along the same ramp at the
  commanded speed with at most the commanded force per finger; fingers that
  stall before the requested width report an object, as the 2F-140's OBJ
  register does.  Nothing but contact and friction holds an object.
* :class:`SimCamera` renders colour, depth and segmentation with pybullet's
  CPU renderer from the camera link's pose, at most once per frame period
  (30 FPS), adds a depth noise model and darkens the colour image with the
  world's light level.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pybullet as p

from bt_grasp.geometry import matrix_from_quat_xyzw, pose
from bt_grasp.motion import JointTrajectory, SafetyEnvelope, plan_stop
from bt_grasp.specs import D435, ROBOTIQ_2F140, D435Spec, Robotiq2F140Spec
from hal.interfaces import Arm, Camera, CameraIntrinsics, DeviceFault, Gripper, GripperStatus, MotionStatus, RGBDFrame
from hal.sim.world import TIME_STEP, GroundTruth, SimWorld

#: Torque limits of the UR5's joints, N m (base, shoulder and elbow; the wrists).
JOINT_TORQUES = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
#: Tracking error, radians, beyond which the simulated arm stops itself.
PROTECTIVE_STOP_ERROR = 0.05
#: After a trajectory's last sample, how long the arm may take to settle, seconds.
SETTLE_TIME = 0.25
#: Physics steps over which fingers that move less than 0.5 mm count as stalled on an object (0.1 s).
STALL_WINDOW = 24


class SimArm(Arm):
    """The UR5 of a :class:`~hal.sim.world.SimWorld`.

    Args:
        world: the world.
        envelope: the safety envelope every trajectory must pass.
    """

    def __init__(self, world: SimWorld, envelope: SafetyEnvelope):
        self.world = world
        self.envelope = envelope
        self._trajectory: JointTrajectory | None = None
        self._velocities: np.ndarray | None = None
        self._t0 = 0.0
        self._status = MotionStatus.IDLE
        self._hold = self.joint_positions()
        world.controllers.append(self._control)

    def set_joints(self, q: np.ndarray) -> None:
        """Place the arm at ``q`` at once (scene set-up only, never during a task)."""
        for j, value in zip(self.world.arm_joints, q):
            p.resetJointState(self.world.robot, j, float(value), 0.0, physicsClientId=self.world.client)
        self._hold = np.asarray(q, dtype=np.float64).copy()
        self._trajectory = None
        self._status = MotionStatus.IDLE

    def joint_positions(self) -> np.ndarray:
        states = p.getJointStates(self.world.robot, self.world.arm_joints, physicsClientId=self.world.client)
        return np.array([s[0] for s in states])

    def joint_velocities(self) -> np.ndarray:
        states = p.getJointStates(self.world.robot, self.world.arm_joints, physicsClientId=self.world.client)
        return np.array([s[1] for s in states])

    def tool0_pose(self) -> np.ndarray:
        state = p.getLinkState(self.world.robot, self.world.link_index["tool0"], computeForwardKinematics=True, physicsClientId=self.world.client)
        return pose(matrix_from_quat_xyzw(np.array(state[5])), state[4])

    def execute(self, trajectory: JointTrajectory) -> None:
        if self._status is MotionStatus.PROTECTIVE_STOP:
            raise DeviceFault("arm", "in a protective stop: reset it before moving")
        if self._status is MotionStatus.MOVING:
            raise DeviceFault("arm", "already executing a trajectory: stop it first")
        self.envelope.check(trajectory, current=self.joint_positions())
        self._trajectory = trajectory
        self._velocities = trajectory.velocities()
        self._t0 = self.world.time
        self._status = MotionStatus.MOVING

    def status(self) -> MotionStatus:
        return self._status

    def stop(self) -> None:
        if self._status is not MotionStatus.MOVING:
            return
        stop = plan_stop(self.joint_positions(), self.joint_velocities(), self.envelope.limits, self.envelope.dt)
        self._trajectory, self._velocities, self._t0 = stop, stop.velocities(), self.world.time
        self._status = MotionStatus.STOPPED

    def reset(self) -> None:
        if self._status is MotionStatus.PROTECTIVE_STOP:
            self._hold = self.joint_positions()
            self._status = MotionStatus.IDLE

    def track(self, q: np.ndarray, v: np.ndarray) -> None:
        """Command the joint motors to ``q`` (rad) with feed-forward ``v`` (rad/s) for the coming physics step, as a
        controller streaming servo targets does (an emulated UR controller: hal/emulated); the arm holds ``q`` after.

        Call it from a world controller registered after the arm's own (that one commands the hold first; the last
        command before the physics step wins).  No envelope check: the backend streaming the targets checked them.
        """
        self._trajectory = None
        self._hold = np.asarray(q, dtype=np.float64).copy()
        self._command(self._hold, np.asarray(v, dtype=np.float64))

    def _command(self, q: np.ndarray, v: np.ndarray) -> None:
        p.setJointMotorControlArray(
            self.world.robot, self.world.arm_joints, p.POSITION_CONTROL, targetPositions=q.tolist(), targetVelocities=v.tolist(),
            forces=list(JOINT_TORQUES), positionGains=[0.6] * 6, velocityGains=[1.0] * 6, physicsClientId=self.world.client,
        )

    def _control(self, t: float) -> None:
        traj = self._trajectory
        if traj is None or self._velocities is None:
            self._command(self._hold, np.zeros(6))
            return
        elapsed = t - self._t0
        k = min(elapsed / traj.dt, len(traj.positions) - 1.0)
        i = min(int(k), len(traj.positions) - 1)
        target = traj.at_time(elapsed)
        velocity = self._velocities[i] if elapsed < traj.duration else np.zeros(6)
        self._command(target, velocity)
        error = np.abs(self.joint_positions() - target).max()
        if error > PROTECTIVE_STOP_ERROR:
            self._hold = self.joint_positions()
            self._trajectory = None
            self._status = MotionStatus.PROTECTIVE_STOP
            return
        if elapsed >= traj.duration and (error < 1e-3 or elapsed >= traj.duration + SETTLE_TIME):
            self._hold = traj.end.copy()
            self._trajectory = None
            if self._status is MotionStatus.MOVING:
                self._status = MotionStatus.SUCCEEDED


class SimGripper(Gripper):
    """The 2F-140 of a :class:`~hal.sim.world.SimWorld`."""

    def __init__(self, world: SimWorld, spec: Robotiq2F140Spec = ROBOTIQ_2F140, initial_width: float | None = None):
        self.world = world
        self.spec = spec
        half = (spec.stroke if initial_width is None else initial_width) / 2
        for j in world.finger_joints:
            p.resetJointState(world.robot, j, half, 0.0, physicsClientId=world.client)
        self._goal = half
        self._ramp = np.array([half, half])
        self._speed = spec.speed_max
        self._force = spec.force_max
        self._status = GripperStatus.ARRIVED
        self._recent = []
        world.controllers.append(self._control)

    def move(self, width: float, speed: float, force: float) -> None:
        self.spec.check_command(width, speed, force)
        self._goal, self._speed, self._force = width / 2, float(speed), float(force)
        # each finger's target ramps from where that finger is: an object held off-centre is not pushed on opening
        self._ramp = self._finger_positions()
        self._recent: list[np.ndarray] = []
        self._status = GripperStatus.MOVING

    def _finger_positions(self) -> np.ndarray:
        states = p.getJointStates(self.world.robot, self.world.finger_joints, physicsClientId=self.world.client)
        return np.array([st[0] for st in states])

    def width(self) -> float:
        states = p.getJointStates(self.world.robot, self.world.finger_joints, physicsClientId=self.world.client)
        return float(sum(st[0] for st in states))

    def status(self) -> GripperStatus:
        return self._status

    def _control(self, t: float) -> None:
        step = self._speed / 2 * TIME_STEP
        self._ramp = self._ramp + np.clip(self._goal - self._ramp, -step, step)
        w = self.world
        p.setJointMotorControlArray(w.robot, w.finger_joints, p.POSITION_CONTROL, targetPositions=list(self._ramp),
                                    forces=[self._force] * 2, positionGains=[0.3] * 2, velocityGains=[1.0] * 2, physicsClientId=w.client)
        if self._status is not GripperStatus.MOVING:
            return
        states = p.getJointStates(w.robot, w.finger_joints, physicsClientId=w.client)
        half = np.array([st[0] for st in states])
        if np.all(np.abs(half - self._goal) < 0.0015):
            self._status = GripperStatus.ARRIVED
            return
        # stalled: the fingers moved less than 0.5 mm over the last 0.1 s (contact jitter is not motion)
        self._recent.append(half)
        if len(self._recent) > STALL_WINDOW:
            self._recent.pop(0)
            if np.abs(self._recent[-1] - self._recent[0]).max() < 0.0005:
                self._status = GripperStatus.OBJECT_DETECTED


class SimCamera(Camera):
    """The wrist D435 of a :class:`~hal.sim.world.SimWorld`.

    Args:
        world: the world.
        ground_truth: where the segmentation of each frame is kept (for tests and benchmarks).
        spec: the sensor's figures (resolution, field of view, range).
        depth_noise: noise coefficient, metres per square metre: sigma(z) = depth_noise * z^2.
    """

    def __init__(self, world: SimWorld, ground_truth: GroundTruth, spec: D435Spec = D435, depth_noise: float = 0.004):
        self.world = world
        self.ground_truth = ground_truth
        self.spec = spec
        self.depth_noise = depth_noise
        self.near, self.far = 0.02, 4.0
        fov_v = math.radians(spec.color_fov_deg[1])
        f = (spec.height / 2) / math.tan(fov_v / 2)
        self.intrinsics = CameraIntrinsics(spec.width, spec.height, f, f, (spec.width - 1) / 2, (spec.height - 1) / 2)
        self._projection = p.computeProjectionMatrixFOV(math.degrees(fov_v), spec.width / spec.height, self.near, self.far)
        self._last: RGBDFrame | None = None
        self.renders = 0

    def camera_pose(self) -> np.ndarray:
        """``T_base_cam`` now (colour optical frame)."""
        state = p.getLinkState(self.world.robot, self.world.link_index["camera_link"], computeForwardKinematics=True, physicsClientId=self.world.client)
        return pose(matrix_from_quat_xyzw(np.array(state[5])), state[4])

    def capture(self) -> RGBDFrame:
        index = int(math.floor(self.world.time * self.spec.fps + 1e-9))
        if self._last is not None and self._last.index == index:
            return self._last
        self._last = self.render(index)
        return self._last

    def render(self, index: int) -> RGBDFrame:
        """Render the frame ``index`` (its stamp is ``index / fps``) from the current camera pose."""
        spec, w = self.spec, self.world
        T = self.camera_pose()
        rgba, zbuf, seg = self._image(T)
        self.renders += 1
        rng = np.random.default_rng([w.seed, 2, index])
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(spec.height, spec.width, 4)[..., :3].astype(np.float32)
        light = w.light  # darker images are noisier too, as a real sensor's gain rises
        rgb = rgb * light + rng.normal(0.0, 1.5 + 8.0 * (1.0 - light), rgb.shape)
        zbuf = np.asarray(zbuf, dtype=np.float64).reshape(spec.height, spec.width)
        depth = self.far * self.near / (self.far - (self.far - self.near) * zbuf)
        depth = self._noisy(depth, rng)
        labels = self._labels(seg)
        self.ground_truth.segmentations[index] = labels
        for old in [k for k in self.ground_truth.segmentations if k < index - 8]:
            del self.ground_truth.segmentations[old]
        return RGBDFrame(np.clip(rgb, 0, 255).astype(np.uint8), depth.astype(np.float32), self.intrinsics, T, index / spec.fps, index)

    def _image(self, T: np.ndarray) -> tuple[object, object, object]:
        """pybullet's raw colour, z-buffer and body segmentation seen from ``T_base_cam`` ``T`` (colour optical frame)."""
        T_gl = T @ np.diag([1.0, -1.0, -1.0, 1.0])  # OpenGL camera: y up, looking along -z
        view = np.linalg.inv(T_gl).T.reshape(-1).tolist()
        _, _, rgba, zbuf, seg = p.getCameraImage(self.spec.width, self.spec.height, view, self._projection, renderer=p.ER_TINY_RENDERER,
                                                 lightDirection=[0.4, -0.3, 1.0], shadow=0, physicsClientId=self.world.client)
        return rgba, zbuf, seg

    def _labels(self, seg: object) -> np.ndarray:
        """(H, W) int32: the index in the world's objects of the object seen at each pixel of a body segmentation, -1 elsewhere."""
        seg = np.asarray(seg, dtype=np.int64).reshape(self.spec.height, self.spec.width)
        labels = np.full(seg.shape, -1, dtype=np.int32)
        for i, obj in enumerate(self.world.objects):
            labels[seg == obj.body] = i
        return labels

    def objects_alone(self, which: Sequence[int] | None = None) -> np.ndarray:
        """(K, H, W) bool: the pixels of each object ``which`` names (indices in the world's objects, as the ground
        truth's segmentation numbers them; default: all) as the camera sees it now with every other object (labelled or
        clutter) out of the scene; the furniture, the bins and the robot stay.  Ground truth for occlusion labels (tests
        and data sets only): the others are moved 100 m below the table for each render (one per object) and put back
        at their exact poses and velocities, without a physics step, so the world is as it was."""
        w, T = self.world, self.camera_pose()
        bodies = [o.body for o in w.objects]
        which = range(len(bodies)) if which is None else which
        saved = [(p.getBasePositionAndOrientation(b, physicsClientId=w.client), p.getBaseVelocity(b, physicsClientId=w.client)) for b in bodies]
        out = np.zeros((len(which), self.spec.height, self.spec.width), dtype=bool)
        try:
            for k, i in enumerate(which):
                for j, other in enumerate(bodies):
                    position, q = saved[j][0] if j == i else ((0.0, 0.0, -100.0 - j), saved[j][0][1])
                    p.resetBasePositionAndOrientation(other, position, q, physicsClientId=w.client)
                out[k] = self._labels(self._image(T)[2]) == i
        finally:
            for body, ((position, q), (linear, angular)) in zip(bodies, saved):
                p.resetBasePositionAndOrientation(body, position, q, physicsClientId=w.client)
                p.resetBaseVelocity(body, linear, angular, physicsClientId=w.client)
        return out

    def _noisy(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Stereo-like depth: noise growing with z^2, 1 mm quantisation, holes at discontinuities and out of range."""
        noisy = depth + rng.normal(0.0, 1.0, depth.shape) * self.depth_noise * depth**2
        noisy = np.round(noisy * 1000.0) / 1000.0
        jump = np.zeros(depth.shape, dtype=bool)
        dx = np.abs(np.diff(depth, axis=1)) > 0.02 * depth[:, 1:]
        dy = np.abs(np.diff(depth, axis=0)) > 0.02 * depth[1:, :]
        jump[:, 1:] |= dx
        jump[1:, :] |= dy
        shadow = jump & (rng.random(depth.shape) < 0.6)
        invalid = shadow | (depth < self.spec.min_depth) | (depth > self.spec.max_depth)
        noisy[invalid] = 0.0
        return noisy
