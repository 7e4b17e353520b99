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

from dataclasses import dataclass

from bt_grasp.errors import ErrorCode, PlanningFailed
from bt_grasp.yamlsrc import Diagnostic, FileErrors

__all__ = ["Diagnostic", "ErrorCode", "NodeFailure", "PlanningFailed", "TreeError"]


class TreeError(FileErrors):
    """A tree file (or one it includes) is malformed; every problem is listed."""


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
