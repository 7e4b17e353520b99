"""Behaviours that drive the cell's devices: observe, move, grip.

They follow py_trees' lifecycle strictly: ``initialise`` plans and starts the
action (planning is computation and takes milliseconds), ``update`` only
polls the device and reports RUNNING while the cell's clock advances, and
``terminate`` stops the arm when the behaviour is interrupted.  Device and
planning errors become typed failures:

* camera faults and unusable frames: ``camera_fault``;
* planning failures, envelope refusals, a refused start: ``motion_aborted``; a protective stop: ``protective_stop``;
* a gripper that reports a fault: ``gripper_fault``; closing on nothing or
  losing the object: ``slip``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from py_trees.common import Status

from bt_grasp.collision import ArmCheckers
from bt_grasp.geometry import pose
from bt_grasp.grasping import PlannedGrasp
from bt_grasp.motion import EnvelopeViolation, JointTrajectory, PlanningError, plan_cartesian_path, plan_joint_motion
from bt_grasp.tree.errors import ErrorCode
from bt_grasp.tree.leaf import Leaf
from bt_grasp.tree.spec import Param, Port
from hal.interfaces import DeviceFault, GripperStatus, MotionStatus

#: Gripper speed (m/s) and force (N) when the tree does not say.
DEFAULT_SPEED, DEFAULT_FORCE = 0.1, 40.0
#: Least fraction of valid depth pixels of a usable frame (Observe's default).
MIN_VALID_DEPTH = 0.05
#: Extra opening before a grasp, beyond the object's width, metres.
OPENING_MARGIN = 0.04


class CellLeaf(Leaf):
    """A behaviour that needs the cell (``setup(cell=...)``)."""

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.cell = kwargs.get("cell")
        if self.cell is None:
            raise RuntimeError(f"behaviour '{self.path}' ({type(self).__name__}) needs a cell: run the tree with a simulated or real cell")


class Observe(CellLeaf):
    """Take the camera's latest aligned RGB-D frame."""

    params = (Param("min_valid", float, MIN_VALID_DEPTH, "least fraction of valid depth pixels for a usable frame", minimum=0.0, maximum=1.0),)
    writes = (Port("frame", "frame", "the RGB-D frame (colour, depth in metres, intrinsics, T_base_cam)"),)
    stage = "observe"

    def update(self) -> Status:
        try:
            frame = self.cell.camera.capture()
        except DeviceFault as exc:
            return self.fail(ErrorCode.CAMERA_FAULT, str(exc))
        valid = float((frame.depth > 0).mean())
        if valid < self.param["min_valid"]:
            return self.fail(ErrorCode.CAMERA_FAULT, f"frame {frame.index}: only {valid:.1%} of depth pixels valid")
        self.write("frame", frame)
        self.feedback_message = f"frame {frame.index} ({valid:.0%} depth valid)"
        return Status.SUCCESS


class MotionLeaf(CellLeaf):
    """Base of behaviours that plan a trajectory in ``initialise`` and wait for the arm in ``update``.

    Every planned trajectory is checked against the cell's known obstacles
    (arm links and the gripper as open as it stands, every few samples)
    before it is sent, and nothing is sent to an arm in a protective stop.
    """

    stage = "motion"
    #: Samples between collision checks of a trajectory (at 125 Hz: 40 ms).
    collision_stride = 5

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self._checkers = ArmCheckers(getattr(self.cell, "obstacles", []), self.cell.kinematics)

    def plan(self) -> JointTrajectory:
        """The trajectory to execute, from the arm's current joints."""
        raise NotImplementedError

    def initialise(self) -> None:
        self._error: str | None = None
        if self.cell.arm.status() is MotionStatus.PROTECTIVE_STOP:  # never command an arm that stopped itself, whatever the tree
            self._error = "the arm is in a protective stop: a person must reset it before it moves again"
            return
        try:
            trajectory = self.plan()
            checker = self._checkers.at(self.cell.gripper.width())  # a held object is not modelled (yet)
            if checker is not None:
                hit = checker.first_collision(trajectory.positions, self.collision_stride)
                if hit is not None:
                    raise PlanningError(f"the {hit[1]} would hit {hit[2]} {hit[0] * trajectory.dt:.2f} s into the motion")
            self.cell.arm.execute(trajectory)
            self.feedback_message = f"moving ({trajectory.duration:.2f} s)"
        except (PlanningError, EnvelopeViolation, DeviceFault) as exc:
            self._error = f"{type(exc).__name__}: {exc}"

    def update(self) -> Status:
        if self._error is not None:
            stopped = self.cell.arm.status() is MotionStatus.PROTECTIVE_STOP
            return self.fail(ErrorCode.PROTECTIVE_STOP if stopped else ErrorCode.MOTION_ABORTED, self._error)
        status = self.cell.arm.status()
        if status is MotionStatus.MOVING:
            return Status.RUNNING
        if status is MotionStatus.SUCCEEDED:
            self.feedback_message = "arrived"
            return Status.SUCCESS
        if status is MotionStatus.PROTECTIVE_STOP:
            return self.fail(ErrorCode.PROTECTIVE_STOP, "the arm reports a protective stop")
        return self.fail(ErrorCode.MOTION_ABORTED, f"the arm reports {status.value}")

    def terminate(self, new_status: Status) -> None:
        # interrupted while its own motion runs: stop the arm.  A motion leaf that already finished (a selector's
        # failed first child, reset when a later child runs) must not stop the motion a sibling started.
        if (new_status is Status.INVALID and self.status is Status.RUNNING and self.cell is not None
                and self.cell.arm.status() is MotionStatus.MOVING):
            self.cell.arm.stop()

    def joints(self) -> np.ndarray:
        return self.cell.arm.joint_positions()

    def line_to(self, T_goal: np.ndarray) -> JointTrajectory:
        return plan_cartesian_path(self.cell.kinematics, self.joints(), T_goal, limits=self.cell.limits)

    def joints_to(self, q_goal: np.ndarray) -> JointTrajectory:
        return plan_joint_motion(np.stack([self.joints(), np.asarray(q_goal, dtype=np.float64)]), self.cell.limits)


class MoveToJoints(MotionLeaf):
    """Move to a named joint configuration of the cell (``observe`` or ``home``)."""

    params = (Param("pose", str, "observe", "the cell's named joints", choices=("observe", "home")),)

    def plan(self) -> JointTrajectory:
        q = self.cell.observe_joints if self.param["pose"] == "observe" else self.cell.home
        return self.joints_to(q)


class MoveToPregrasp(MotionLeaf):
    """Move in joint space to the chosen grasp's pre-grasp joints."""

    reads = (Port("grasp", "grasp", "the chosen grasp (PlannedGrasp)"),)

    def plan(self) -> JointTrajectory:
        return self.joints_to(self.read("grasp").q_pregrasp)


class ApproachGrasp(MotionLeaf):
    """Move the TCP on a straight line from the pre-grasp to the chosen grasp."""

    reads = (Port("grasp", "grasp", "the chosen grasp (PlannedGrasp)"),)

    def plan(self) -> JointTrajectory:
        return self.line_to(self.read("grasp").T_base_grasp)


#: ``Retreat``'s ``min_x`` when the tree sets none: no bound.
NO_BOUND = -10.0


class Retreat(MotionLeaf):
    """Move the TCP on a straight line by an offset in the base frame, keeping its orientation.

    ``min_x`` bounds a move back along x: the TCP stops at that x (a TCP
    already behind it does not move along x), so that backing out of an
    enclosure goes as far as its front and no further, wherever the grasp was.
    """

    params = (
        Param("dx", float, 0.0, "offset along the base x axis, metres"),
        Param("dy", float, 0.0, "offset along the base y axis, metres"),
        Param("dz", float, 0.15, "offset along the base z axis (up), metres"),
        Param("min_x", float, NO_BOUND, "the TCP's x after the move is at least this (or stays where it is if already less), metres"),
    )

    def plan(self) -> JointTrajectory:
        T = self.cell.kinematics.fk(self.joints())
        x = T[0, 3]
        T[:3, 3] += [self.param["dx"], self.param["dy"], self.param["dz"]]
        T[0, 3] = max(T[0, 3], min(x, self.param["min_x"]))
        return self.line_to(T)


class MoveToBin(MotionLeaf):
    """Move above the bin of the target's class (or the bin of class ``any``), keeping the tool's orientation."""

    params = (
        Param("height", float, 0.05, "height above the bin's drop pose, metres", minimum=0.0),
        Param("path", str, "joint", "joint: the quickest joint motion; line: the TCP on a straight line", choices=("joint", "line")),
    )
    reads = (Port("target", "target", "the requested class"),)

    def plan(self) -> JointTrajectory:
        bins = self.cell.bins
        cls = self.read("target")
        T_bin = bins.get(cls, bins.get("any"))
        if T_bin is None:
            raise PlanningError(f"no bin for class '{cls}' (bins: {', '.join(bins) or 'none'})")
        q = self.joints()
        T = self.cell.kinematics.fk(q)
        T[:3, 3] = T_bin[:3, 3] + [0.0, 0.0, self.param["height"]]
        if self.param["path"] == "line":
            return self.line_to(T)
        solutions = self.cell.kinematics.ik(T, q_ref=q)
        if not solutions.reachable[0]:
            raise PlanningError(f"the bin of '{cls}' is out of reach")
        return self.joints_to(solutions.best()[0])


def read_gripper(cell: Any) -> tuple[GripperStatus, float]:
    """The gripper's status and opening (metres); a gripper that cannot be read reports ``FAULT`` (opening NaN)."""
    try:
        return cell.gripper.status(), cell.gripper.width()
    except DeviceFault:
        return GripperStatus.FAULT, float("nan")


class Grip(CellLeaf):
    """Open the gripper, open it for the chosen grasp, or close it on the object."""

    params = (
        Param("action", str, "close", "open: to 'width'; pre_grasp: the grasp's width plus a margin; close: until contact",
              choices=("open", "pre_grasp", "close")),
        Param("width", float, 0.14, "opening for 'open', metres", minimum=0.0, maximum=0.14),
        Param("speed", float, DEFAULT_SPEED, "finger speed, m/s", minimum=0.03, maximum=0.25),
        Param("force", float, DEFAULT_FORCE, "grip force, newtons", minimum=10.0, maximum=125.0),
    )
    reads = (Port("grasp", "grasp", "the chosen grasp, for 'pre_grasp'", optional=True),)
    stage = "gripper"

    def initialise(self) -> None:
        action = self.param["action"]
        if action == "close":
            width = 0.0
        elif action == "pre_grasp":
            width = min(float(self.read("grasp").width) + OPENING_MARGIN, 0.14)
        else:
            width = self.param["width"]
        self._error: str | None = None
        try:
            self.cell.gripper.move(width, self.param["speed"], self.param["force"])
        except DeviceFault as exc:
            self._error = str(exc)
        self.feedback_message = f"{action} to {width * 1000:.0f} mm"

    def update(self) -> Status:
        if self._error is not None:
            return self.fail(ErrorCode.GRIPPER_FAULT, self._error)
        status, width = read_gripper(self.cell)
        if status is GripperStatus.MOVING:
            return Status.RUNNING
        if status is GripperStatus.FAULT:
            return self.fail(ErrorCode.GRIPPER_FAULT, "the gripper reports a fault or does not answer")
        if self.param["action"] == "close":
            if status is GripperStatus.OBJECT_DETECTED:
                self.feedback_message = f"holding, {width * 1000:.0f} mm"
                return Status.SUCCESS
            return self.fail(ErrorCode.SLIP, f"closed on nothing ({width * 1000:.0f} mm)")
        self.feedback_message = f"open, {width * 1000:.0f} mm"
        return Status.SUCCESS


class VerifyHold(CellLeaf):
    """Succeed while the gripper still reports an object between its fingers; with ``watch``, keep RUNNING while it does.

    A watching ``VerifyHold`` beside a motion in a ``parallel`` fails the
    moment the object slips, which stops the motion.
    """

    params = (
        Param("min_width", float, 0.004, "least opening that counts as holding, metres", minimum=0.0),
        Param("watch", bool, False, "keep RUNNING while holding (fail when the object is lost) instead of succeeding"),
    )
    stage = "gripper"

    def update(self) -> Status:
        status, width = read_gripper(self.cell)
        if status is GripperStatus.OBJECT_DETECTED and width >= self.param["min_width"]:
            self.feedback_message = f"holding, {width * 1000:.0f} mm"
            return Status.RUNNING if self.param["watch"] else Status.SUCCESS
        if status is GripperStatus.FAULT:
            return self.fail(ErrorCode.GRIPPER_FAULT, "the gripper reports a fault or does not answer")
        return self.fail(ErrorCode.SLIP, f"the object is gone ({status.value}, {width * 1000:.0f} mm)")


def approach_check_params(opening_margin: float) -> tuple[Param, ...]:
    """The parameters of a check of grasps along their approach (:class:`CloudCollisions` and its kin)."""
    return (
        Param("opening_margin", float, opening_margin, "opening beyond the grasp's width, metres", minimum=0.0),
        Param("pregrasp_distance", float, 0.12, "length of the approach checked, metres", minimum=0.0),
        Param("path_checks", int, 4, "poses checked along the approach besides the grasp", minimum=0),
    )


class CloudCollisions(CellLeaf):
    """Drop the grasps whose open gripper, at the grasp or anywhere on its straight approach from the pre-grasp,
    contains a point of a cloud (the batched check of :mod:`bt_grasp.collision`).  Subclasses make their own cloud
    (:meth:`cloud`)."""

    params = approach_check_params(0.02)
    reads = (Port("grasps", "grasps", "candidate grasps (GraspSet)"), Port("cloud", "workspace_cloud", "(K, 3) workspace points, base frame"))
    writes = (Port("kept", "grasps", "the collision-free grasps (GraspSet)"),)
    stage = "collision"

    def cloud(self, grasps: Any) -> np.ndarray:
        """(K, 3) the points the grasps are checked against, base frame, metres."""
        return self.read("cloud")

    def update(self) -> Status:
        from bt_grasp.collision import clear_along_approach

        grasps = self.read("grasps")
        cloud = self.cloud(grasps)
        clear = clear_along_approach(grasps.poses, grasps.widths, cloud, self.param["opening_margin"], self.param["pregrasp_distance"],
                                     self.param["path_checks"])
        kept = grasps.keep(clear, "collision", "the open gripper meets the scene's points")
        if len(kept) == 0:
            return self.fail(ErrorCode.ALL_IN_COLLISION, f"all {len(grasps)} grasps meet the scene's points ({len(cloud)} points checked)")
        self.write("kept", kept)
        self.feedback_message = f"{len(kept)} of {len(grasps)} grasps clear"
        return Status.SUCCESS


class SelectReachable(CellLeaf):
    """Choose the best grasp whose grasp and pre-grasp the arm reaches, and whose approach clears the cell's obstacles.

    The approach is checked at the pre-grasp, the grasp and points between
    (the arm's links and the open gripper against the known static geometry).
    """

    params = (
        Param("pregrasp_distance", float, 0.12, "how far the pre-grasp backs off along the approach, metres", minimum=0.0),
        Param("approach_checks", int, 4, "poses checked along the approach for collisions (0: none)", minimum=0),
    )
    reads = (Port("grasps", "grasps", "candidate grasps (GraspSet), best first"),)
    writes = (Port("grasp", "grasp", "the chosen grasp (PlannedGrasp)"),)
    stage = "ik"

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self._checkers = ArmCheckers(getattr(self.cell, "obstacles", []), self.cell.kinematics)

    def update(self) -> Status:
        grasps = self.read("grasps")
        if len(grasps) == 0:
            return self.fail(ErrorCode.NO_GRASP, "no grasp to choose from")
        kin, q = self.cell.kinematics, self.cell.arm.joint_positions()
        d = self.param["pregrasp_distance"]
        n = len(grasps)
        both = kin.ik(np.concatenate([grasps.poses, grasps.poses @ pose(t=(0.0, 0.0, -d))]), q_ref=q)  # grasps, then pre-grasps: one batch
        reachable = both.reachable[:n] & both.reachable[n:]
        if not reachable.any():
            return self.fail(ErrorCode.NO_IK_SOLUTION, f"none of {len(grasps)} grasps is reachable")
        q_grasp, q_pregrasp = both.best()[:n], both.best()[n:]
        blocked: dict[str, int] = {}
        for i in np.flatnonzero(reachable):
            # the gripper as open as the approach opens it (the grasp's width and the margin of Grip pre_grasp)
            why = self._checkers.approach_blocked(grasps.poses[i], float(grasps.widths[i]) + OPENING_MARGIN, q_grasp[i], d,
                                                  self.param["approach_checks"])
            if why is None:
                self.write("grasp", PlannedGrasp(grasps.poses[i], float(grasps.widths[i]), q_pregrasp[i], q_grasp[i], d))
                self.feedback_message = f"grasp {i + 1} of {len(grasps)} ({int(reachable.sum())} reachable)"
                return Status.SUCCESS
            blocked[why] = blocked.get(why, 0) + 1
        reasons = ", ".join(f"{why} ({count})" for why, count in sorted(blocked.items(), key=lambda kv: -kv[1]))
        return self.fail(ErrorCode.ALL_IN_COLLISION, f"every reachable grasp ({int(reachable.sum())} of {len(grasps)}) hits the cell on its approach: {reasons}")


CELL_BEHAVIOURS = (Observe, MoveToJoints, MoveToPregrasp, ApproachGrasp, Retreat, MoveToBin, Grip, VerifyHold, SelectReachable, CloudCollisions)
