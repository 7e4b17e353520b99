"""Errors of the executive.

Two families, as in BehaviorTree.CPP:

* :class:`TreeError` is a *logic* error: the tree file is wrong and must be
  fixed.  It carries every :class:`Diagnostic` found in the file at once, each
  located as ``FILE:LINE:COL: path/of/node: message``.
* :class:`ErrorCode` names a *runtime* failure: the world misbehaved while the
  tree ran (no object detected, no IK solution, a camera fault ...).  A failing
  node records a :class:`NodeFailure` with its code, and the run's result
  reports the code and the path of the node that failed.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from bt_grasp.yamlsrc import Diagnostic, FileErrors

__all__ = ["Diagnostic", "ErrorCode", "NodeFailure", "TreeError"]


class TreeError(FileErrors):
    """A tree file (or one it includes) is malformed; every problem is listed."""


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


@dataclass(frozen=True)
class NodeFailure:
    """The typed failure a node recorded when it returned FAILURE.

    Attributes:
        code: the typed reason.
        message: a human-readable explanation (for an exception, its type and text).
        path: path of the node in the tree, ``/root/.../node``.
    """

    code: ErrorCode
    message: str
    path: str = ""
