"""The typed runtime failures of bt-grasp, shared by the engine's planners and the tree.

:class:`ErrorCode` names why something failed at run time (the world
misbehaved: no object detected, no IK solution, a camera fault ...); the
tree's :class:`~bt_grasp.tree.errors.NodeFailure` carries it from the failing
node to the run's result.  :class:`PlanningFailed` is how a planner of the
engine says it has no answer, with the code the leaf that ran it fails with.
Neither depends on the tree engine, so the HAL's planners (the simulator's
oracle) use them too.
"""

from __future__ import annotations

import enum


class ErrorCode(enum.Enum):
    """Typed reason for a runtime failure, carried from the failing node to the run's result."""

    NONE = "none"
    """No failure: the run succeeded or is still running."""
    FAILED = "failed"
    """A node failed without a more specific reason (a scripted failure, an inverter)."""
    DETECTION_MISS = "detection_miss"
    """The requested object was not found in the image."""
    NO_GRASP = "no_grasp"
    """The generator produced no grasp, or the filters rejected them all."""
    ALL_IN_COLLISION = "all_in_collision"
    """Every remaining grasp collides with the scene."""
    NO_IK_SOLUTION = "no_ik_solution"
    """No remaining grasp is reachable by the arm."""
    MOTION_ABORTED = "motion_aborted"
    """A motion was refused (the safety envelope, a collision on the path, the arm would not start)."""
    PROTECTIVE_STOP = "protective_stop"
    """The arm stopped itself part-way (a collision or a fault): it must not be moved again before a person resets it."""
    SLIP = "slip"
    """The object was lost from the gripper after closing."""
    GRIPPER_FAULT = "gripper_fault"
    """The gripper did not respond or reported a fault."""
    CAMERA_FAULT = "camera_fault"
    """The camera gave no frame, a stale frame or unusable depth."""
    TIMEOUT = "timeout"
    """A ``timeout`` decorator expired (in the cell's clock) before its child finished."""
    EXCEPTION = "exception"
    """A behaviour raised an exception; the exception text is in the failure's message."""
    INTERRUPTED = "interrupted"
    """The run was interrupted (Ctrl-C) and its running behaviours were terminated."""
    LIMIT = "limit"
    """The runner's tick or time limit was reached before the root finished."""


class PlanningFailed(Exception):
    """A computation found no answer, for a reason a tree can act on: the leaf fails with ``code``.

    Raised by a :class:`~bt_grasp.tree.leaf.ComputeLeaf`'s ``request`` or by the engine callable it submits.
    """

    def __init__(self, code: ErrorCode, message: str):
        super().__init__(message)
        self.code = code
        self.message = message
