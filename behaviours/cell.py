"""Behaviours that drive the cell's devices: observe, move, grip.

They follow py_trees' lifecycle strictly: ``initialise`` hands the planning
to the run's work (it never runs in the tick on the wall clock), ``update``
polls it, starts the action once it is planned, then polls the device and
reports RUNNING while the cell's clock advances, and ``terminate`` stops the
arm when the behaviour is interrupted.  Device and planning errors become
typed failures:

* camera faults and unusable frames: ``camera_fault``;
* planning failures, envelope refusals, a refused start: ``motion_aborted``; a protective stop: ``protective_stop``;
* a gripper that reports a fault: ``gripper_fault``; closing on nothing or
  losing the object: ``slip``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from py_trees.common import Status

from bt_grasp.collision import ArmCheckers, HeldObject
from bt_grasp.grasping import GraspSet
from bt_grasp.motion import (EnvelopeViolation, JointTrajectory, PlanningError, cartesian_joint_path, plan_blended_motion, plan_cartesian_path,
                             plan_joint_motion, plan_joints_into_line, plan_line_into_blended, quickest_turn)
from bt_grasp.planning import ReachChoice, ReachSelector, above_bin
from bt_grasp.specs import ROBOTIQ_2F140, UR5
from bt_grasp.tree.errors import ErrorCode, PlanningFailed
from bt_grasp.tree.leaf import ComputeLeaf, Leaf
from bt_grasp.tree.spec import Param, Port
from bt_grasp.tree.work import Job
from hal.interfaces import Bin, DeviceFault, GripperStatus, MotionStatus

#: Gripper speed (m/s) and force (N) when the tree does not say.
DEFAULT_SPEED, DEFAULT_FORCE = 0.1, 40.0
#: Least fraction of valid depth pixels of a usable frame (Observe's default).
MIN_VALID_DEPTH = 0.05


class CellLeaf(Leaf):
    """A behaviour that needs the cell (``setup(cell=...)``)."""

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.cell = kwargs.get("cell")
        if self.cell is None:
            raise RuntimeError(f"behaviour '{self.path}' ({type(self).__name__}) needs a cell: run the tree with a simulated or real cell")


class CellComputeLeaf(ComputeLeaf, CellLeaf):
    """A behaviour that needs the cell and computes off the tick (see :class:`~bt_grasp.tree.leaf.ComputeLeaf`)."""


class PictureLeaf(CellComputeLeaf):
    """A leaf that draws a picture of the decision, for people, into the run's own folder (``run_folder``), and links it
    from the run log (a ``picture`` event); a run without a folder draws nothing, and the leaf succeeds all the same.

    Subclasses name the file (:attr:`picture`, formatted with the frame's index) and return the drawing job of a path
    (:meth:`drawing`).
    """

    params = (Param("out", str, "", "sub-folder of the run's folder for the pictures (default: the run's folder itself; an absolute "
                                    "path: that folder)"),)
    #: The picture's file name, with ``{frame}`` for the frame's index.
    picture: ClassVar[str] = "picture_{frame:05d}.png"

    def drawing(self, path: Path) -> Callable[[], Path]:
        """The job that draws this tick's picture into ``path`` (reading the blackboard now, by value) and returns it."""
        raise NotImplementedError

    def request(self) -> Callable[[], Path | None]:
        if self.run_folder is None:
            return lambda: None
        return self.drawing(self.run_folder.file(self.picture.format(frame=self.read("frame").index), self.param["out"]))

    def finish(self, path: Path | None) -> Status:
        if path is None or self.run_folder is None:
            self.feedback_message = "not drawn: the run has no folder for its files"
            return Status.SUCCESS
        self.run_folder.saved(self.path, path)
        self.feedback_message = f"wrote {path}"
        return Status.SUCCESS


class Observe(CellComputeLeaf):
    """Take the camera's latest aligned RGB-D frame, between ticks (a camera may wait up to a frame period, and the
    simulated one renders it).

    With ``mask_held``, a look taken with an object in the hand (``held_object``, from ``VerifyHold``) leaves it out:
    the pixels of the object's box and of the fingers become invalid depth
    (:func:`bt_grasp.collision.held.without_held_object`), so that no cloud or detection placed from the frame holds them.
    """

    params = (Param("min_valid", float, MIN_VALID_DEPTH, "least fraction of valid depth pixels for a usable frame", minimum=0.0, maximum=1.0),
              Param("mask_held", bool, False, "leave the object in the hand (held_object) and the fingers out of the frame's depth "
                                              "(false: the frame as the camera gave it)"))
    reads = (Port("held", "held_object", "the object in the hand (HeldObject), for mask_held", optional=True),)
    writes = (Port("frame", "frame", "the RGB-D frame (colour, depth in metres, intrinsics, T_base_cam)"),)
    stage = "observe"
    on_main = True  # a device read: between ticks, on the runner's thread

    def request(self) -> Callable[[], Any]:
        held = self.read("held", None) if self.param["mask_held"] else None
        return self._capture if held is None else partial(self._capture_without, held)

    def _capture(self) -> Any:
        try:
            return self.cell.camera.capture()
        except DeviceFault as exc:
            raise PlanningFailed(ErrorCode.CAMERA_FAULT, str(exc)) from None

    def _capture_without(self, held: HeldObject) -> tuple[Any, int]:
        from bt_grasp.collision.held import without_held_object

        return without_held_object(self._capture(), held)

    def finish(self, frame: Any) -> Status:
        frame, masked = frame if isinstance(frame, tuple) else (frame, None)
        valid = float((frame.depth > 0).mean())
        if valid < self.param["min_valid"]:
            return self.fail(ErrorCode.CAMERA_FAULT, f"frame {frame.index}: only {valid:.1%} of depth pixels valid")
        self.write("frame", frame)
        self.feedback_message = f"frame {frame.index} ({valid:.0%} depth valid)" + (
            f"; the held object and the fingers masked out ({masked} pixels)" if masked is not None else "")
        return Status.SUCCESS


#: Every motion checks the object in the hand, when a verified hold put one there.
HELD = Port("held", "held_object", "the object in the hand (HeldObject), carried in the collision checks", optional=True)


class MotionLeaf(CellLeaf):
    """Base of behaviours that move the arm: the trajectory is planned off the tick, then executed, then the arm is polled.

    ``initialise`` reads the arm's joints and hands :meth:`motion`'s planner to
    the run's work; once it is done, the trajectory is checked against the
    cell's known obstacles (arm links and the gripper as open as it stands,
    every few samples, also off the tick), sent to the arm, and ``update``
    reports RUNNING while the arm moves.  A motion may start in contact with a
    known obstacle if it leaves it within :attr:`start_escape` seconds, with no
    other contact meanwhile and not ending in it (the padded finger model on a
    bin's wall after a close beside it).  Nothing is sent to an arm in a
    protective stop, before planning or after it.
    """

    stage = "motion"
    #: Samples between collision checks of a trajectory (at 125 Hz: 40 ms).
    collision_stride = 5
    #: Seconds into a motion that contacts of the arm's model with known obstacles at its start may take to end (the
    #: padded finger model touching a bin's wall the real finger closed beside); any other contact is refused.
    start_escape = 0.2
    reads: tuple[Port, ...] = (HELD,)

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self._checkers = ArmCheckers(getattr(self.cell, "obstacles", []), self.cell.kinematics)

    def motion(self, q: np.ndarray) -> Callable[[], JointTrajectory | tuple[JointTrajectory, str]]:
        """Read what the motion needs now (the blackboard, the cell's figures), and return the planner that makes the
        trajectory from the joints ``q`` (6,) radians, off the tick (or the trajectory and a note for the feedback).

        Raises:
            PlanningError: nothing to plan (a missing bin, an empty mask).
        """
        raise NotImplementedError

    def opening(self, width: float) -> float:
        """The widest the fingers may be during the motion, metres, from their opening ``width`` now: the width the
        trajectory is checked with (a gripper started without waiting may still be opening)."""
        return width

    def _planned(self, plan: Callable[[], Any], opening: float, held: HeldObject | None) -> tuple[JointTrajectory, str]:
        """Plan, and check the trajectory for collisions.  A planner may return (trajectory, note, rising): the first
        ``rising`` samples lift the object straight up from where it rested, checked without its box (as a separate
        lift before the hold is verified always was: the box of a tilted grasp's points reaches below them)."""
        planned = plan()
        trajectory, note, rising = planned if isinstance(planned, tuple) and len(planned) == 3 else (
            *(planned if isinstance(planned, tuple) else (planned, "")), 0)
        q = trajectory.positions
        checks = [(0, q, held)] if not rising else [(0, q[: rising + 1], None), (rising, q[rising:], held)]
        for start, part, carried in checks:
            checker = self._checkers.at(opening, carried)
            if checker is None:
                continue
            hit = checker.first_collision(part, self.collision_stride, escape=0 if start else round(self.start_escape / trajectory.dt))
            if hit is not None:
                too_large = " (the part is too large for the cell's clearances on this path)" if hit[1] == "held object" else ""
                raise PlanningError(f"the {hit[1]} would hit {hit[2]} {(start + hit[0]) * trajectory.dt:.2f} s into the motion{too_large}")
        return trajectory, note

    def initialise(self) -> None:
        self._error: str | None = None
        self._moving = False
        if self.cell.arm.status() is MotionStatus.PROTECTIVE_STOP:  # never command an arm that stopped itself, whatever the tree
            self._error = "the arm is in a protective stop: it must be unlocked (reset) before it moves again"
            return
        try:
            q = self.cell.arm.joint_positions()
            opening = self.opening(self.cell.gripper.width())
            held = self.read("held", None) if "held" in self._keys else None
            self.job = self.work.submit(partial(self._planned, self.motion(q), opening, held), self.stage)
        except (PlanningError, PlanningFailed, DeviceFault) as exc:
            self._error = f"{type(exc).__name__}: {exc}"

    def update(self) -> Status:
        if self._error is None and self.job is not None:
            if not self.job.done():
                self.feedback_message = "planning"
                return Status.RUNNING
            self._start(self.job)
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

    def _start(self, job: Job) -> None:
        """Send the planned trajectory to the arm (or record why not)."""
        try:
            trajectory, note = self.collect(job)
            if self.cell.arm.status() is MotionStatus.PROTECTIVE_STOP:  # it stopped itself while the motion was planned
                self._error = "the arm went into a protective stop while the motion was planned"
                return
            self.cell.arm.execute(trajectory)
            self._moving = True
            self._due_at = self.now() + trajectory.duration
            self.feedback_message = f"moving ({trajectory.duration:.2f} s)" + (f"; {note}" if note else "")
        except (PlanningError, PlanningFailed, EnvelopeViolation, DeviceFault) as exc:
            self._error = f"{type(exc).__name__}: {exc}"

    def terminate(self, new_status: Status) -> None:
        # interrupted while its own motion runs: stop the arm.  A motion leaf that already finished (a selector's
        # failed first child, reset when a later child runs) must not stop the motion a sibling started.
        if (new_status is Status.INVALID and self.status is Status.RUNNING and getattr(self, "_moving", False) and self.cell is not None
                and self.cell.arm.status() is MotionStatus.MOVING):
            self.cell.arm.stop()

    def lift_top(self, q: np.ndarray, lift: float) -> np.ndarray | None:
        """``T_base_tcp`` (4, 4) at the top of a straight rise of the TCP from the joints ``q`` (6,) until it is ``lift``
        metres above the chosen grasp (``grasp`` on the blackboard), its orientation kept; None when the TCP is that high
        already.

        Raises:
            PlanningError: no chosen grasp to count the height from.
        """
        grasp = self.read("grasp", None)
        if grasp is None:
            raise PlanningError("a lift needs the chosen grasp ('grasp' on the blackboard) to count its height from")
        T_lift = self.cell.kinematics.fk(q)
        rise = float(grasp.T_base_grasp[2, 3]) + lift - T_lift[2, 3]
        if rise < 1e-3:
            return None
        T_lift[2, 3] += rise
        return T_lift

    def lifted(self, line: np.ndarray, waypoints: np.ndarray, rests: Sequence[int] = ()) -> tuple[JointTrajectory, int]:
        """The straight lift ``line`` (P, 6) joints flowing into a blended joint motion through ``waypoints`` (W, 6)
        (:func:`bt_grasp.motion.plan_line_into_blended`), and the sample at the lift's top (the held object's box is left
        out of the checks up to there, see :meth:`_planned`)."""
        trajectory = plan_line_into_blended(line, waypoints, self.cell.limits, rests=rests)
        return trajectory, int(np.argmin(np.abs(trajectory.positions - line[-1]).max(axis=1)))

    def line_to(self, q: np.ndarray, T_goal: np.ndarray, tight: bool = False) -> Callable[[], JointTrajectory]:
        """The planner of a straight TCP line from ``q`` to ``T_goal`` (4, 4); ``tight``: timed up to the joints' limits."""
        return partial(plan_cartesian_path, self.cell.kinematics, q, T_goal, limits=self.cell.limits, tight=tight)

    def joints_to(self, q: np.ndarray, q_goal: np.ndarray) -> Callable[[], JointTrajectory]:
        """The planner of the quickest jerk-limited joint motion from ``q`` to ``q_goal`` (6,)."""
        return partial(plan_joint_motion, np.stack([q, np.asarray(q_goal, dtype=np.float64)]), self.cell.limits)


#: The parameter of a straight-line motion that times it up to the joints' limits.
TIGHT = Param("tight", bool, False, "time the line up to the joints' limits (false: the conservative timing of today's trees)")


class MoveToJoints(MotionLeaf):
    """Move to a named joint configuration of the cell (``observe`` or ``home``).

    With ``lift``, the motion starts with a straight rise of the TCP from the grasp and leaves it at speed into the joint
    motion (as :class:`MoveToBin`'s ``lift``): an object just taken goes up out of its neighbours and on to the named
    joints without a stop between (the flowing clearing tree looks at the table from there, the object in the hand).
    """

    params = (Param("pose", str, "observe", "the cell's named joints", choices=("observe", "home")),
              Param("lift", float, 0.0, "first a straight rise of the TCP until it is this far above the chosen grasp, flowing into "
                    "the joint motion without stopping (a TCP already that high does not rise), metres (0: none)", minimum=0.0))
    reads = (HELD, Port("grasp", "grasp", "the grasp that took the object (the lift's height is counted from it)", optional=True))

    def motion(self, q: np.ndarray) -> Callable[[], JointTrajectory | tuple[JointTrajectory, str, int]]:
        q_goal = np.asarray(self.cell.observe_joints if self.param["pose"] == "observe" else self.cell.home, dtype=np.float64)
        T_lift = self.lift_top(q, self.param["lift"]) if self.param["lift"] > 0 else None
        if T_lift is None:
            return self.joints_to(q, q_goal)
        return partial(self._lifted_to, q, T_lift, q_goal)

    def _lifted_to(self, q: np.ndarray, T_lift: np.ndarray, q_goal: np.ndarray) -> tuple[JointTrajectory, str, int]:
        trajectory, rising = self.lifted(cartesian_joint_path(self.cell.kinematics, q, T_lift), q_goal[None])
        rise = T_lift[2, 3] - self.cell.kinematics.fk(q)[2, 3]
        return trajectory, f"a straight lift of {rise * 100:.0f} cm flowing to the {self.param['pose']} joints", rising


class MoveToPregrasp(MotionLeaf):
    """Move in joint space to the chosen grasp's pre-grasp joints."""

    reads = (Port("grasp", "grasp", "the chosen grasp (PlannedGrasp)"), HELD)

    def motion(self, q: np.ndarray) -> Callable[[], JointTrajectory]:
        return self.joints_to(q, self.read("grasp").q_pregrasp)

    def opening(self, width: float) -> float:
        # the fingers may still be opening for the grasp (a Grip not waited for): checked as wide as they will be
        return max(width, float(self.read("grasp").opening))


#: How much narrower than the grasp's approach opening the fingers may stand as the hand comes onto the approach, metres.
ENTRY_TOLERANCE = 0.002
#: How long before the hand is due at the pre-grasp the fingers must be sure to open in time, seconds: the UR5 stopping
#: from an approach's speed (about 0.1 s at its acceleration limit), with margin, so that a stop lands before the line.
STOP_LEAD = 0.2


class ApproachGrasp(MotionLeaf):
    """Move the TCP on a straight line from the pre-grasp to the chosen grasp.

    With ``via_pregrasp``, from wherever the arm is: a joint motion comes into the pre-grasp at speed and goes on along
    the straight approach without stopping there (:func:`bt_grasp.motion.plan_joints_into_line`), checked with the
    fingers as wide as the grasp's opening (they may still be opening, a ``Grip`` not waited for).  The fingers must
    stand at that opening (within :data:`ENTRY_TOLERANCE`) when the hand reaches the pre-grasp: at each tick before,
    once the hand is due there within :data:`STOP_LEAD` and a tick, their width and the rate at which it grew since
    the last tick must bring them there in time; at the first tick past the pre-grasp they must be there.  Otherwise
    (still opening too slowly, stalled, a gripper that ignored the command or does not answer) the arm is stopped:
    FAILURE ``motion_aborted`` (not checked any more once the hand is on the line: a close started ``ahead`` beside it
    narrows them).
    """

    params = (TIGHT, Param("via_pregrasp", bool, False, "start from where the arm is: a joint motion into the pre-grasp that flows "
                                                        "into the straight approach without stopping there (false: the arm is at "
                                                        "the pre-grasp already)"))
    reads = (Port("grasp", "grasp", "the chosen grasp (PlannedGrasp)"), HELD)
    writes = (Port("arrival", "arrival", "when the arm is due at the grasp, seconds on the run's clock (None until its motion "
                                         "starts): a close beside it (Grip at_arrival) times itself by it"),)

    def initialise(self) -> None:
        self.write("arrival", None)  # no arrival from an earlier approach: this one is not moving yet
        super().initialise()

    def _start(self, job: Job) -> None:
        super()._start(job)
        if self._moving:
            self.write("arrival", self._due_at)

    def motion(self, q: np.ndarray) -> Callable[[], JointTrajectory]:
        grasp = self.read("grasp")
        if not self.param["via_pregrasp"]:
            return self.line_to(q, grasp.T_base_grasp, self.param["tight"])
        kinematics, limits = self.cell.kinematics, self.cell.limits
        self._entered, self._last = False, None  # (time, width) of the fingers at the tick before

        def plan() -> JointTrajectory:
            trajectory = plan_joints_into_line(q, cartesian_joint_path(kinematics, grasp.q_pregrasp, grasp.T_base_grasp), limits)
            self._path, self._along = trajectory, 0  # the motion, and the sample the arm has reached on it
            self._at_pregrasp = int(np.argmin(np.abs(trajectory.positions - grasp.q_pregrasp).max(axis=1)))
            return trajectory

        return plan

    def opening(self, width: float) -> float:
        return max(width, float(self.read("grasp").opening)) if self.param["via_pregrasp"] else width

    def _time_to_pregrasp(self) -> float:
        """Seconds until the arm reaches the pre-grasp along its trajectory, from the sample nearest its measured joints
        (searched forward from the last one, a second of samples at a time: a path that comes back near itself, from
        inside the approach up to the pre-grasp and down again, is not mistaken; a motion that starts late is not
        counted as under way)."""
        path = self._path.positions
        window = path[self._along:self._along + int(round(1.0 / self._path.dt)) + 1]
        self._along += int(np.argmin(np.abs(window - self.cell.arm.joint_positions()).max(axis=1)))
        return (self._at_pregrasp - self._along) * self._path.dt

    def update(self) -> Status:
        status = super().update()
        if status is Status.RUNNING and self.param["via_pregrasp"] and self._moving and not self._entered:
            grasp, now = self.read("grasp"), self.now()
            left = self._time_to_pregrasp()
            self._entered = left <= 0.0
            fingers, width = read_gripper(self.cell)
            last, self._last = self._last, (now, width)
            tick = now - last[0] if last is not None else 0.0
            rate = max((width - last[1]) / tick, 0.0) if last is not None and tick > 0 else 0.0
            due = left <= STOP_LEAD + tick
            if due and (fingers is GripperStatus.FAULT or not width + rate * max(left, 0.0) >= grasp.opening - ENTRY_TOLERANCE):
                self.cell.arm.stop()
                state = "did not answer" if fingers is GripperStatus.FAULT else f"stood at {width * 1000:.0f} mm"
                where = "as the hand went past the pre-grasp" if self._entered else f"{left:.2f} s before the hand was due at the pre-grasp"
                return self.fail(ErrorCode.MOTION_ABORTED, f"the fingers {state}, not opening in time to the {grasp.opening * 1000:.0f} mm "
                                                           f"the approach was checked with, {where}: stopped")
        return status


#: ``Retreat``'s ``min_x`` when the tree sets none: no bound.
NO_BOUND = -10.0


class Retreat(MotionLeaf):
    """Move the TCP on a straight line by an offset in the base frame (or the TCP's own), keeping its orientation.

    ``min_x`` bounds a move back along x: the TCP stops at that x (a TCP
    already behind it does not move along x), so that backing out of an
    enclosure goes as far as its front and no further, wherever the grasp was.
    With ``frame: tcp`` the offset is along the TCP's axes (z the approach:
    ``dz: -0.1`` backs the hand 10 cm out the way a grasp came in).
    """

    params = (
        Param("dx", float, 0.0, "offset along the frame's x axis, metres"),
        Param("dy", float, 0.0, "offset along the frame's y axis, metres"),
        Param("dz", float, 0.15, "offset along the frame's z axis (the base's: up; the TCP's: the approach, 0 or less), metres"),
        Param("frame", str, "base", "the offset's frame: base, or tcp (the TCP's own axes, where it stands)", choices=("base", "tcp")),
        Param("min_x", float, NO_BOUND, "the TCP's x after the move is at least this (or stays where it is if already less), metres"),
        TIGHT,
    )

    def __init__(self, name: str, params: Any = None, keys: Any = None):
        super().__init__(name, params, keys)
        if self.param["frame"] == "tcp" and self.param["dz"] > 0:
            raise ValueError(f"a retreat in the TCP's frame backs out along the approach: dz must be 0 or less (-0.1: 10 cm back), "
                             f"got {self.param['dz']}")

    def motion(self, q: np.ndarray) -> Callable[[], JointTrajectory]:
        T = self.cell.kinematics.fk(q)
        x = T[0, 3]
        offset = np.array([self.param["dx"], self.param["dy"], self.param["dz"]])
        T[:3, 3] += T[:3, :3] @ offset if self.param["frame"] == "tcp" else offset
        T[0, 3] = max(T[0, 3], min(x, self.param["min_x"]))
        return self.line_to(q, T, self.param["tight"])


def drop_bin(cell: Any, cls: str, nearest_to: np.ndarray | None = None) -> Bin:
    """The bin ``cls`` is dropped in (``cell.bins.bin_for``); for a class no bin takes (an object the detector did not
    know), the bin whose drop point is nearest ``nearest_to`` (3,), base frame, when given.

    Raises:
        PlanningError: no bin takes it (and no ``nearest_to``, or the cell has no bin).
    """
    bins = cell.bins
    drop_in = bins.bin_for(cls)
    if drop_in is None and nearest_to is not None and len(bins):
        drop_in = min(bins, key=lambda b: float(np.linalg.norm(b.T_base_drop[:2, 3] - np.asarray(nearest_to)[:2])))
    if drop_in is None:
        raise PlanningError(f"no bin takes class '{cls}' (bins: {bins.describe()}){'; ' + bins.note if bins.note else ''}")
    return drop_in


class MoveToBin(MotionLeaf):
    """Move above the bin the cell's bin assignment gives the target's class (``cell.bins.bin_for``: its own bin, or an
    ``any`` bin), keeping the tool's orientation.

    A joint path may pass a point on the way (``via``: an offset of the TCP from where the motion starts, such as
    sideways past a post) without stopping there, and with ``then: observe`` it goes on from above the bin: one
    blended joint motion (:func:`bt_grasp.motion.plan_blended_motion`) comes to rest for an instant at the point above
    the bin, passes the point ``rise`` metres straight above it, and ends at the cell's observation joints, while a
    :class:`ReleaseOverBin` beside it lets go as the hand comes over the bin.  With ``lift``, the motion starts with a
    straight rise of the TCP from the grasp and leaves it at speed into the joint path
    (:func:`bt_grasp.motion.plan_line_into_blended`): no stop between the lift and the carry.  The whole motion is
    checked for collisions as any other (the held object's box included).  With ``turn``, the tool's yaw over the bin
    is the one that makes the way there and on quickest (:func:`bt_grasp.motion.quickest_turn`).
    """

    params = (
        Param("height", float, 0.05, "height above the bin's drop pose, metres", minimum=0.0),
        Param("path", str, "joint", "joint: the quickest joint motion; line: the TCP on a straight line", choices=("joint", "line")),
        Param("via", list, [], "a point the joint path passes first, without stopping: [dx, dy, dz], the TCP's offset from where the "
              "motion starts, base frame, metres (empty: none)"),
        Param("then", str, "stop", "stop: at rest above the bin; observe: still there for an instant only, then on by a point 'rise' "
              "above it to the observation joints in the same motion (joint path only)", choices=("stop", "observe")),
        Param("rise", float, 0.1, "with then: observe, how far above the bin's point the motion passes next, metres", minimum=0.0),
        Param("turn", bool, False, "over the bin, the tool turned about the vertical as makes the way there and on quickest (the "
              "drop's yaw is free: the wrist need not undo on the way back what it kept on the way there); false: the tool's "
              "orientation kept (joint path only)"),
        Param("lift", float, 0.0, "first a straight rise of the TCP until it is this far above the chosen grasp, flowing into the "
              "joint path without stopping (a TCP already that high does not rise), metres (0: none; joint path only)", minimum=0.0),
        Param("unbinned", str, "refuse", "an object of a class no bin takes (one the detector did not know: 'unknown'): refuse, or "
              "drop it in the bin nearest the hand (clearing a table, where what counts is that it left the table)",
              choices=("refuse", "nearest")),
    )
    reads = (Port("target", "target", "the requested class"), HELD,
             Port("grasp", "grasp", "the grasp that took the object (the lift's height is counted from it)", optional=True))

    def __init__(self, name: str, params: Any = None, keys: Any = None):
        super().__init__(name, params, keys)
        via = self.param["via"]
        if via and (len(via) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in via)):
            raise ValueError(f"via must be empty or three finite offsets [dx, dy, dz] in metres, got {via!r}")
        if (self.param["then"] != "stop" or via or self.param["lift"] > 0 or self.param["turn"]) and self.param["path"] != "joint":
            raise ValueError("via, lift, turn and then: observe blend joint motions: they need path: joint")

    def motion(self, q: np.ndarray) -> Callable[[], JointTrajectory | tuple[JointTrajectory, str]]:
        cls = self.read("target")
        nearest_to = self.cell.kinematics.fk(q)[:3, 3] if self.param["unbinned"] == "nearest" else None
        T = above_bin(self.cell.kinematics, q, drop_bin(self.cell, cls, nearest_to).T_base_drop, self.param["height"])
        if self.param["path"] == "line":
            return self.line_to(q, T)
        T_lift = self.lift_top(q, self.param["lift"]) if self.param["lift"] > 0 else None
        return partial(self._joint_path, q, T, cls, self.cell.observe_joints if self.param["then"] == "observe" else None, T_lift)

    def _joint_path(self, q: np.ndarray, T: np.ndarray, cls: str, q_observe: np.ndarray | None,
                    T_lift: np.ndarray | None = None) -> tuple[JointTrajectory, str] | tuple[JointTrajectory, str, int]:
        """The joint motion from ``q`` over the bin (``T``), by the via point, and on to ``q_observe`` (None: stop over the
        bin); with ``T_lift`` (4, 4), the TCP's pose at the top of a straight lift first, flowing into it (and the
        sample at its top: the held object's box is left out of the checks up to there, see ``MotionLeaf._planned``)."""
        kinematics = self.cell.kinematics
        line = cartesian_joint_path(kinematics, q, T_lift) if T_lift is not None else None
        waypoints = [q if line is None else line[-1]]
        if self.param["via"]:
            T_via = kinematics.fk(q)
            T_via[:3, 3] += self.param["via"]
            via = kinematics.ik(T_via, q_ref=q)
            if not via.reachable[0]:
                raise PlanningError(f"the via point {np.round(T_via[:3, 3], 3).tolist()} m is out of reach")
            waypoints.append(via.best()[0])
        if self.param["turn"]:
            over_bin, turn = quickest_turn(kinematics, waypoints[-1], T, q_observe, self.cell.limits)
            T = kinematics.fk(over_bin)
        else:
            solutions = kinematics.ik(T, q_ref=waypoints[-1])
            if not solutions.reachable[0]:
                raise PlanningError(f"the bin of '{cls}' is out of reach")
            over_bin, turn = solutions.best()[0], 0.0
        waypoints.append(over_bin)
        rests = [len(waypoints) - 1] if q_observe is not None else []  # still for an instant over the bin: the release
        if q_observe is not None:
            T_rise = T.copy()
            T_rise[2, 3] += self.param["rise"]
            rise = kinematics.ik(T_rise, q_ref=waypoints[-1])
            if rise.reachable[0] and self.param["rise"] > 0:
                waypoints.append(rise.best()[0])
            waypoints.append(q_observe)
        end = "to observe" if q_observe is not None else "to the bin"
        note = (f"{end}, {len(waypoints) - 2} waypoints passed without stopping" + (", still for an instant over the bin" if rests else "")
                + (f", the tool turned {np.degrees(turn):.0f} deg about the vertical over it" if turn else ""))
        if line is not None:
            trajectory, rising = self.lifted(line, np.stack(waypoints[1:]), rests=[k - 1 for k in rests])
            return trajectory, f"a straight lift of {(T_lift[2, 3] - kinematics.fk(q)[2, 3]) * 100:.0f} cm flowing {note}", rising
        if len(waypoints) == 2:
            return plan_joint_motion(np.stack(waypoints), self.cell.limits), ""
        return plan_blended_motion(np.stack(waypoints), self.cell.limits, rests=rests), note


class ArmReady(CellLeaf):
    """SUCCESS when the arm is not in a protective stop; FAILURE ``protective_stop`` when it is (the condition before a
    recovery: a ``selector`` of this and what unlocks the arm)."""

    def update(self) -> Status:
        if self.cell.arm.status() is MotionStatus.PROTECTIVE_STOP:
            return self.fail(ErrorCode.PROTECTIVE_STOP, "the arm is in a protective stop")
        self.feedback_message = "the arm is not stopped"
        return Status.SUCCESS


class UnlockStop(CellLeaf):
    """Unlock the arm's protective stop, as an operator would at the pendant: wait until the controller allows it
    (:attr:`~bt_grasp.specs.UR5Spec.protective_stop_unlock` seconds of the run's clock from this leaf's start, which is
    at or after the stop), then ``arm.reset()``.  SUCCESS once the arm reports it is no longer stopped (at once when it
    was not); FAILURE ``protective_stop`` when the controller refuses.

    Only a tree that chose to go on after a stop uses it (a clearing round: the pick that met something counts as
    failed, the arm backs out, the round goes on); every motion leaf still refuses to command a stopped arm.
    """

    def initialise(self) -> None:
        self._unlock_at = self.now() + UR5.protective_stop_unlock
        self.job = None

    def _unlock(self) -> None:
        """The reset, between ticks (a real arm's reconnects, unlocks and restarts its script, each waited for)."""
        try:
            self.cell.arm.reset()
        except DeviceFault as exc:
            raise PlanningFailed(ErrorCode.PROTECTIVE_STOP, f"the arm's protective stop could not be unlocked: {exc}") from None

    def update(self) -> Status:
        arm = self.cell.arm
        if self.job is None:
            if arm.status() is not MotionStatus.PROTECTIVE_STOP:
                self.feedback_message = "the arm is not stopped"
                return Status.SUCCESS
            wait = self._unlock_at - self.now()
            if wait > 1e-9:
                self.feedback_message = f"unlocking the protective stop in {wait:.1f} s"
                return Status.RUNNING
            self.job = self.work.submit(self._unlock, "motion", on_main=True)  # a device call: between ticks
        if not self.job.done():
            self.feedback_message = "unlocking the protective stop"
            return Status.RUNNING
        try:
            self.collect(self.job)
        except PlanningFailed as exc:
            return self.fail(exc.code, exc.message)
        if arm.status() is MotionStatus.PROTECTIVE_STOP:
            return self.fail(ErrorCode.PROTECTIVE_STOP, "the arm is still in a protective stop after the unlock")
        self.feedback_message = "protective stop unlocked"
        return Status.SUCCESS


class WatchArm(CellLeaf):
    """RUNNING while the arm is not in a protective stop; FAILURE ``protective_stop`` in the first tick that sees one.

    Beside the attempt (a ``parallel``), it ends the attempt in that tick,
    whatever is being planned or moved; the halted leaves' computations are
    cancelled.
    """

    def update(self) -> Status:
        if self.cell.arm.status() is MotionStatus.PROTECTIVE_STOP:
            return self.fail(ErrorCode.PROTECTIVE_STOP, "the arm reports a protective stop")
        self.feedback_message = "the arm is not stopped"
        return Status.RUNNING


def read_gripper(cell: Any) -> tuple[GripperStatus, float]:
    """The gripper's status and opening (metres); a gripper that cannot be read reports ``FAULT`` (opening NaN)."""
    try:
        return cell.gripper.status(), cell.gripper.width()
    except DeviceFault:
        return GripperStatus.FAULT, float("nan")


class Grip(CellLeaf):
    """Open the gripper, open it for the chosen grasp, or close it on the object.

    A close ``at_arrival`` runs beside the approach (a ``parallel`` with :class:`ApproachGrasp`, which writes when the
    arm is due at the grasp: its trajectory's time, known once it starts) and starts as the arm arrives: ``ahead``
    seconds before it is due, and never so early that the fingers, at the close's speed, would be narrower than the
    grasp's width before then; at once when the arm stands at the grasp without an approach under way.
    """

    params = (
        Param("action", str, "close", "open: to 'width'; pre_grasp: the chosen grasp's approach opening (the one its checks cleared); "
              "close: until contact",
              choices=("open", "pre_grasp", "close")),
        Param("width", float, ROBOTIQ_2F140.stroke, "opening for 'open', metres", minimum=0.0, maximum=ROBOTIQ_2F140.stroke),
        Param("speed", float, DEFAULT_SPEED, "finger speed, m/s", minimum=ROBOTIQ_2F140.speed_min, maximum=ROBOTIQ_2F140.speed_max),
        Param("force", float, DEFAULT_FORCE, "grip force, newtons", minimum=ROBOTIQ_2F140.force_min, maximum=ROBOTIQ_2F140.force_max),
        Param("wait", bool, True, "false: start the fingers and succeed at once, so that the arm moves while they do (an "
              "AwaitGripper waits for them before it matters); a close is always waited for"),
        Param("at_arrival", bool, False, "close only, beside the approach (a parallel with ApproachGrasp): wait for the arm to "
              "arrive at the chosen grasp, and start closing 'ahead' of it"),
        Param("ahead", float, 0.0, "with at_arrival: start closing up to this long before the arm is due at the grasp, seconds "
              "(never so early that the fingers would be narrower than the grasp before it arrives; 0: as it arrives)",
              minimum=0.0, maximum=0.5),
    )
    reads = (Port("grasp", "grasp", "the chosen grasp, for 'pre_grasp' and a close 'at_arrival'", optional=True),
             Port("arrival", "arrival", "for a close 'at_arrival': when the approach is due at the grasp (ApproachGrasp)", optional=True))
    writes = (Port("held", "held_object", "cleared: until a hold is verified the hand carries nothing in the checks"),)
    stage = "gripper"

    def __init__(self, name: str, params: Any = None, keys: Any = None):
        super().__init__(name, params, keys)
        if self.param["action"] == "close" and not self.param["wait"]:
            raise ValueError("a close must be waited for (wait: true): its end is the hold the next steps rely on")
        if self.param["at_arrival"] and self.param["action"] != "close":
            raise ValueError(f"at_arrival is for a close, not '{self.param['action']}'")
        if self.param["ahead"] > 0 and not self.param["at_arrival"]:
            raise ValueError("ahead times a close at_arrival: set at_arrival: true beside the approach")

    def initialise(self) -> None:
        action = self.param["action"]
        if action == "close":
            width = 0.0
        elif action == "pre_grasp":
            width = float(self.read("grasp").opening)
        else:
            width = self.param["width"]
        self.write("held", None)  # an opening hand holds nothing, and a closing one nothing verified yet
        self._error: str | None = None
        self._grasp = self.read("grasp") if self.param["at_arrival"] else None  # the close waits for the arm to near it
        if self._grasp is None:
            self._send(width)
        else:
            self.feedback_message = "waiting for the arm to near the grasp"

    def _send(self, width: float) -> None:
        try:
            self.cell.gripper.move(width, self.param["speed"], self.param["force"])
        except DeviceFault as exc:
            self._error = str(exc)
        self.feedback_message = f"{self.param['action']} to {width * 1000:.0f} mm"

    def _due(self) -> bool:
        """Whether the close ``ahead`` is due now (see the class' docstring)."""
        arrival, now = self.read("arrival", None), self.now()
        if arrival is None or self.cell.arm.status() is not MotionStatus.MOVING:
            tcp = self.cell.kinematics.fk(self.cell.arm.joint_positions())[:3, 3]
            at_grasp = float(np.linalg.norm(tcp - self._grasp.T_base_grasp[:3, 3])) < 1e-3
            return at_grasp and self.cell.arm.status() is not MotionStatus.MOVING  # arrived (not yet started: wait for the approach)
        _, width = read_gripper(self.cell)
        lead = min(self.param["ahead"], max(width - float(self._grasp.width), 0.0) / self.param["speed"])
        self.feedback_message = f"waiting for the arm, due in {arrival - now:.2f} s; closing {lead:.2f} s ahead"
        return now >= arrival - lead - 1e-9

    def update(self) -> Status:
        if self._grasp is not None and self._error is None:
            if not self._due():
                return Status.RUNNING
            self._grasp = None
            self._send(0.0)
        if self._error is not None:
            return self.fail(ErrorCode.GRIPPER_FAULT, self._error)
        if not self.param["wait"]:
            self.feedback_message += " (started; not waited for)"
            return Status.SUCCESS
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


class AwaitGripper(CellLeaf):
    """RUNNING while the fingers still move towards the last command's width (one a ``Grip`` with ``wait: false``
    started); SUCCESS once they have stopped, FAILURE ``gripper_fault`` when the gripper reports a fault."""

    stage = "gripper"

    def update(self) -> Status:
        status, width = read_gripper(self.cell)
        if status is GripperStatus.MOVING:
            self.feedback_message = f"fingers at {width * 1000:.0f} mm"
            return Status.RUNNING
        if status is GripperStatus.FAULT:
            return self.fail(ErrorCode.GRIPPER_FAULT, "the gripper reports a fault or does not answer")
        self.feedback_message = f"fingers stopped at {width * 1000:.0f} mm ({status.value})"
        return Status.SUCCESS


class ReleaseOverBin(CellLeaf):
    """Beside the motion that carries the object over its class' bin (a ``parallel``): watch the hold on the way, and
    open the fingers as soon as the TCP is within ``radius`` of the release point (``height`` above the bin's drop
    pose) and slower than ``max_speed`` (a faster hand throws the object past the bin), while the arm may still move;
    then succeed at once, the fingers still opening (an ``AwaitGripper`` waits for them).  The TCP's speed is its
    displacement since the previous tick over the time between them.

    The fingers open ``clearance`` wider than they held the object, at the gripper's full speed: enough that the hand,
    moving off while a tall object still stands between the pads, does not drag it out of the bin (3 cm let the hand
    knock a 13 cm vase back onto the table in 2 of 40 soak runs; 6 cm in none), and no wider than that.  FAILURE
    ``slip`` when the object is lost before the bin, ``motion_aborted`` when the arm stops
    without having come within ``radius`` of the point, ``gripper_fault`` when the gripper does not answer.  The TCP's
    position comes from the arm's measured joints and the cell's kinematics.
    """

    params = (
        Param("height", float, 0.05, "height of the release point above the bin's drop pose, metres (MoveToBin's height)", minimum=0.0),
        Param("radius", float, 0.03, "how near the release point the TCP must be for the fingers to open, metres", minimum=0.001),
        Param("max_speed", float, 0.1, "how slow the TCP must be for the fingers to open, m/s", minimum=0.0),
        Param("clearance", float, 0.06, "how much wider than the held object the fingers open, metres", minimum=0.005,
              maximum=ROBOTIQ_2F140.stroke),
        Param("min_width", float, 0.004, "least opening that counts as holding, metres", minimum=0.0),
    )
    reads = (Port("target", "target", "the requested class (its bin)"),)
    writes = (Port("held", "held_object", "cleared once the fingers open: the hand carries nothing any more"),)

    def initialise(self) -> None:
        self._point: np.ndarray | None = None
        self._error = ""
        self._nearest = float("inf")
        self._last: tuple[float, np.ndarray] | None = None
        try:
            self._point = drop_bin(self.cell, self.read("target")).T_base_drop[:3, 3] + [0.0, 0.0, self.param["height"]]
        except PlanningError as exc:
            self._error = str(exc)

    def update(self) -> Status:
        if self._point is None:
            return self.fail(ErrorCode.MOTION_ABORTED, self._error)
        status, width = read_gripper(self.cell)
        if status is GripperStatus.FAULT:
            return self.fail(ErrorCode.GRIPPER_FAULT, "the gripper reports a fault or does not answer")
        if status is not GripperStatus.OBJECT_DETECTED or width < self.param["min_width"]:
            self.write("held", None)
            return self.fail(ErrorCode.SLIP, f"the object is gone before the bin ({status.value}, {width * 1000:.0f} mm)")
        tcp, now = self.cell.kinematics.fk(self.cell.arm.joint_positions())[:3, 3], self.now()
        moving = self.cell.arm.status() is MotionStatus.MOVING
        last, self._last = self._last, (now, tcp)
        speed = float(np.linalg.norm(tcp - last[1]) / (now - last[0])) if last is not None and now > last[0] else float("inf")
        speed = speed if moving else 0.0
        distance = float(np.linalg.norm(tcp - self._point))
        self._nearest = min(self._nearest, distance)
        if distance > self.param["radius"] or speed > self.param["max_speed"]:
            if not moving:
                return self.fail(ErrorCode.MOTION_ABORTED, f"the arm stopped {distance * 100:.1f} cm from the bin's release point "
                                                           f"(nearest {self._nearest * 100:.1f} cm)")
            pace = f" at {speed:.2f} m/s" if np.isfinite(speed) else ""
            self.feedback_message = f"holding, {width * 1000:.0f} mm; {distance * 100:.0f} cm to the bin{pace}"
            return Status.RUNNING
        opening = min(width + self.param["clearance"], ROBOTIQ_2F140.stroke)
        try:
            self.cell.gripper.move(opening, ROBOTIQ_2F140.speed_max, DEFAULT_FORCE)
        except DeviceFault as exc:
            return self.fail(ErrorCode.GRIPPER_FAULT, str(exc))
        self.write("held", None)
        self.feedback_message = (f"letting go {distance * 100:.1f} cm from the release point at {speed:.2f} m/s: "
                                 f"opening to {opening * 1000:.0f} mm")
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
    reads = (Port("grasp", "grasp", "the grasp that took the object (its points give the held object's shape)", optional=True),)
    writes = (Port("held", "held_object", "the object in the hand (HeldObject), once the hold is verified; None without its "
                                          "points, and None once it is lost"),)
    stage = "gripper"

    def update(self) -> Status:
        status, width = read_gripper(self.cell)
        if status is GripperStatus.OBJECT_DETECTED and width >= self.param["min_width"]:
            self.feedback_message = f"holding, {width * 1000:.0f} mm"
            if self.param["watch"]:
                return Status.RUNNING
            grasp = self.read("grasp", None)
            points = getattr(grasp, "object_points", None)
            held = HeldObject.from_points(points, grasp.T_base_grasp) if points is not None else None
            self.write("held", held)  # from here on the motions carry it in their checks
            if held is not None:
                self.feedback_message += f"; carrying a {' x '.join(f'{s * 100:.0f}' for s in held.size)} cm box"
            return Status.SUCCESS
        self.write("held", None)  # nothing verified in the hand any more
        if status is GripperStatus.FAULT:
            return self.fail(ErrorCode.GRIPPER_FAULT, "the gripper reports a fault or does not answer")
        return self.fail(ErrorCode.SLIP, f"the object is gone ({status.value}, {width * 1000:.0f} mm)")


def approach_check_params(*opening_margins: float) -> tuple[Param, ...]:
    """The parameters of a check of grasps along their approach (:class:`CloudCollisions` and its kin)."""
    return (
        Param("opening_margins", list, list(opening_margins), "how much wider than the grasp the fingers may open for the approach, "
              "metres, widest first: each grasp keeps the widest that clears the scene, and the motion then opens exactly that wide "
              "(Grip pre_grasp)"),
        Param("pregrasp_distance", float, 0.12, "length of the approach checked, metres", minimum=0.0),
        Param("path_checks", int, 4, "poses checked along the approach besides the grasp", minimum=0),
    )


class CloudCollisions(CellComputeLeaf):
    """Drop the grasps whose open gripper, at the grasp or anywhere on its straight approach from the pre-grasp,
    contains a point of a cloud (the batched check of :mod:`bt_grasp.collision`).  Subclasses make their own cloud
    (:meth:`cloud`).

    Each grasp is checked with the fingers opened by the widest of ``opening_margins`` first, and by the
    narrower ones where that meets the scene; the kept grasps carry the opening that cleared (width plus that
    margin), which the approach's arm check and the gripper's ``pre_grasp`` opening then use."""

    params = approach_check_params(0.04, 0.02)
    reads = (Port("grasps", "grasps", "candidate grasps (GraspSet)"), Port("cloud", "workspace_cloud", "(K, 3) workspace points, base frame"))
    writes = (Port("kept", "grasps", "the collision-free grasps (GraspSet), with the openings checked"),)
    stage = "collision"

    def __init__(self, name: str, params: Any = None, keys: Any = None):
        super().__init__(name, params, keys)
        margins = self.param["opening_margins"]
        if not margins or not all(isinstance(m, (int, float)) and not isinstance(m, bool) and 0.0 <= m <= ROBOTIQ_2F140.stroke
                                  for m in margins):
            raise ValueError(f"opening_margins must be a non-empty list of margins from 0 to the stroke ({ROBOTIQ_2F140.stroke} m), "
                             f"got {margins!r}")
        self.margins = sorted((float(m) for m in margins), reverse=True)

    def cloud(self, grasps: GraspSet) -> Callable[[], np.ndarray]:
        """Read what the cloud is made of now; return what makes the (K, 3) points the grasps are checked against,
        base frame, metres (off the tick)."""
        cloud = self.read("cloud")
        return lambda: cloud

    def request(self) -> Callable[[], tuple[GraspSet, int]]:
        grasps = self.read("grasps")
        return partial(self._check, grasps, self.cloud(grasps))

    def _check(self, grasps: GraspSet, make_cloud: Callable[[], np.ndarray]) -> tuple[GraspSet, int]:
        from bt_grasp.collision import clear_along_approach

        cloud = make_cloud()
        margin = np.full(len(grasps), np.nan)
        left = np.arange(len(grasps))
        for m in self.margins:  # the widest opening first; the grasps it does not clear are tried narrower
            clear = clear_along_approach(grasps.poses[left], grasps.widths[left], cloud, m, self.param["pregrasp_distance"],
                                         self.param["path_checks"])
            margin[left[clear]] = m
            left = left[~clear]
            if len(left) == 0:
                break
        ok = np.isfinite(margin)
        kept = grasps.with_openings(np.where(ok, margin, 0.0)).keep(ok, "collision", "the open gripper meets the scene's points")
        if len(kept) == 0:
            raise PlanningFailed(ErrorCode.ALL_IN_COLLISION, f"all {len(grasps)} grasps meet the scene's points ({len(cloud)} points checked)")
        return kept, len(grasps)

    def finish(self, result: tuple[GraspSet, int]) -> Status:
        kept, checked = result
        self.write("kept", kept)
        self.feedback_message = f"{len(kept)} of {checked} grasps clear"
        return Status.SUCCESS


def nearer_turn(grasps: GraspSet, T_base_tcp: np.ndarray) -> GraspSet:
    """The grasps, each turned half a turn about its approach (z) where that brings its closing direction (x) nearer the
    TCP's at ``T_base_tcp`` (4, 4): the same grasps for symmetric fingers, reached with less turn of the wrist."""
    flip = grasps.poses[:, :3, 0] @ np.asarray(T_base_tcp)[:3, 0] < 0.0
    poses = grasps.poses.copy()
    poses[flip, :3, :2] *= -1.0  # x and y reversed: a half turn about z
    return replace(grasps, poses=poses)


class SelectReachable(CellComputeLeaf):
    """Choose the best grasp whose grasp and pre-grasp the arm reaches, and whose approach clears the cell's obstacles
    (:class:`bt_grasp.planning.ReachSelector`).

    The approach is checked at the pre-grasp, the grasp and points between
    (the arm's links and the gripper, open as the grasps' checked opening,
    against the known static geometry).
    """

    params = (
        Param("pregrasp_distance", float, 0.12, "how far the pre-grasp backs off along the approach, metres", minimum=0.0),
        Param("approach_checks", int, 4, "poses checked along the approach for collisions (0: none)", minimum=0),
        Param("nearer_turn", bool, False, "the 2F-140's fingers are symmetric, so a grasp turned half a turn about its approach is the "
              "same grasp: take each in the turn nearer the hand's present orientation (the wrist then turns at most a quarter "
              "turn to it; false: as the generator gave it)"),
    )
    reads = (Port("grasps", "grasps", "candidate grasps (GraspSet), best first"),)
    writes = (Port("grasp", "grasp", "the chosen grasp (PlannedGrasp)"),)
    stage = "ik"

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.selector = ReachSelector(self.cell.kinematics, ArmCheckers(getattr(self.cell, "obstacles", []), self.cell.kinematics),
                                      self.param["pregrasp_distance"], self.param["approach_checks"])

    def request(self) -> Callable[[], ReachChoice]:
        grasps = self.read("grasps")
        self._count = len(grasps)
        q = self.cell.arm.joint_positions()
        if self.param["nearer_turn"]:
            return lambda: self.selector(nearer_turn(grasps, self.cell.kinematics.fk(q)), q)
        return partial(self.selector, grasps, q)

    def finish(self, result: ReachChoice) -> Status:
        self.write("grasp", result.grasp)
        self.feedback_message = f"grasp {result.rank + 1} of {self._count} ({result.reachable} reachable)"
        return Status.SUCCESS


CELL_BEHAVIOURS = (Observe, MoveToJoints, MoveToPregrasp, ApproachGrasp, Retreat, MoveToBin, WatchArm, ArmReady, UnlockStop, Grip, AwaitGripper, ReleaseOverBin,
                   VerifyHold, SelectReachable, CloudCollisions)
