"""Choosing what the arm can do: the reachable grasp, the view over a target, the pose above a bin.

Each is a planner of the one shape: what the tree knows in (grasps, the arm's
joints, a target point), its answer out, :class:`~bt_grasp.errors.PlanningFailed`
with a typed code when there is none.  They run off the tick like the grasp
generators.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from bt_grasp.collision import ArmCheckers
from bt_grasp.geometry import invert, look_at, pose
from bt_grasp.grasping import GraspSet, PlannedGrasp
from bt_grasp.kinematics import UR5Kinematics
from bt_grasp.errors import ErrorCode, PlanningFailed


@dataclass(frozen=True)
class ReachChoice:
    """What :class:`ReachSelector` chose: the grasp, its rank among the candidates (0: the best), and how many were reachable."""

    grasp: PlannedGrasp
    rank: int
    reachable: int


@dataclass(frozen=True)
class ReachSelector:
    """The best grasp whose grasp and pre-grasp the arm reaches, and whose straight approach clears the cell's obstacles.

    The approach is checked at the grasp and ``approach_checks`` poses back
    to the pre-grasp: the arm's links and the gripper, open as wide as the
    grasp set's ``openings`` (the opening its checks cleared and the motion
    takes), against the known static geometry.

    Attributes:
        kinematics: the arm's kinematics with the gripper's TCP.
        checkers: the arm and gripper against the cell's obstacles.
        pregrasp_distance: how far the pre-grasp backs off along the approach, metres.
        approach_checks: poses checked along the approach (0: none).
    """

    kinematics: UR5Kinematics
    checkers: ArmCheckers
    pregrasp_distance: float = 0.12
    approach_checks: int = 4

    def __call__(self, grasps: GraspSet, q_current: np.ndarray) -> ReachChoice:
        """The chosen grasp, from the arm's joints ``q_current`` (6,) radians; grasps best first."""
        if len(grasps) == 0:
            raise PlanningFailed(ErrorCode.NO_GRASP, "no grasp to choose from")
        d, n = self.pregrasp_distance, len(grasps)
        both = self.kinematics.ik(np.concatenate([grasps.poses, grasps.poses @ pose(t=(0.0, 0.0, -d))]), q_ref=q_current)  # one batch
        reachable = both.reachable[:n] & both.reachable[n:]
        if not reachable.any():
            raise PlanningFailed(ErrorCode.NO_IK_SOLUTION, f"none of {n} grasps is reachable")
        best = both.best()
        q_grasp, q_pregrasp = best[:n], best[n:]
        blocked: dict[str, int] = {}
        for i in np.flatnonzero(reachable):
            opening = float(grasps.openings[i])
            why = self.checkers.approach_blocked(grasps.poses[i], opening, q_grasp[i], d, self.approach_checks)
            if why is None:
                chosen = PlannedGrasp(grasps.poses[i], float(grasps.widths[i]), q_pregrasp[i], q_grasp[i], d, opening, grasps.object_points)
                return ReachChoice(chosen, int(i), int(reachable.sum()))
            blocked[why] = blocked.get(why, 0) + 1
        reasons = ", ".join(f"{why} ({count})" for why, count in sorted(blocked.items(), key=lambda kv: -kv[1]))
        raise PlanningFailed(ErrorCode.ALL_IN_COLLISION,
                             f"every reachable grasp ({int(reachable.sum())} of {n}) hits the cell on its approach: {reasons}")


@dataclass(frozen=True)
class ViewPlanner:
    """The arm's joints for a view of a target point: the observation's line of sight, re-centred on the target.

    When that view is out of reach, nearer views along the same line of sight
    are tried (``scales`` of the observation's distance).

    Attributes:
        kinematics: the arm's kinematics with the gripper's TCP.
        view_offset: (3,) the observation's eye minus its target, base frame, metres.
        T_tcp_cam: (4, 4) the camera's pose in the TCP frame.
        scales: camera distances tried, as fractions of the observation's.
    """

    kinematics: UR5Kinematics
    view_offset: np.ndarray
    T_tcp_cam: np.ndarray
    scales: Sequence[float] = (1.0, 0.85, 0.7)

    def __call__(self, target: np.ndarray, q_current: np.ndarray) -> tuple[np.ndarray, float]:
        """Joints (6,) of the first view in reach of ``target`` (3,) base frame, and its scale."""
        T_cam_tcp = invert(self.T_tcp_cam)
        for scale in self.scales:  # the observation's view first, then nearer ones, which the arm reaches further out
            T_tcp = look_at(target + scale * np.asarray(self.view_offset), target) @ T_cam_tcp
            solutions = self.kinematics.ik(T_tcp, q_ref=q_current)
            if solutions.reachable[0]:
                return solutions.best()[0], scale
        raise PlanningFailed(ErrorCode.MOTION_ABORTED,
                             f"no view over the target at {', '.join(f'{s:.0%}' for s in self.scales)} of the observation distance is in reach")


def above_bin(kinematics: UR5Kinematics, q_current: np.ndarray, T_base_bin: np.ndarray, height: float) -> np.ndarray:
    """``T_base_tcp`` (4, 4) ``height`` metres above a bin's drop pose, the tool's orientation kept from ``q_current``."""
    T = kinematics.fk(q_current)
    T[:3, 3] = np.asarray(T_base_bin)[:3, 3] + [0.0, 0.0, height]
    return T

