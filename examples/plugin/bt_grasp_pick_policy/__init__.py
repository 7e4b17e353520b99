"""An example plugin of bt-grasp: ``TargetAllowed``, a leaf that lets a pick go on only for the classes a policy allows.

bt-grasp calls :func:`register` with each registry it makes (the entry point
``pick_policy = "bt_grasp_pick_policy:register"`` of ``pyproject.toml``, or
``--plugin bt_grasp_pick_policy``).  A grasp planner would be registered here
too, with ``bt_grasp.planning.PLANNERS.register(PlannerSpec(...))``
(docs/leaves.md, "Planners").
"""

from __future__ import annotations

from py_trees.common import Status

from bt_grasp.errors import ErrorCode
from bt_grasp.tree.leaf import Leaf
from bt_grasp.tree.registry import Registry
from bt_grasp.tree.spec import REQUIRED, Param, Port


class TargetAllowed(Leaf):
    """Succeed when the requested class is one the policy allows; fail (``failed``) otherwise, saying which are."""

    params = (Param("classes", list, REQUIRED, "the classes that may be picked"),)
    reads = (Port("target", "target", "the requested class"),)

    def update(self) -> Status:
        target = self.read("target")
        if target not in self.param["classes"]:
            return self.fail(ErrorCode.FAILED, f"'{target}' may not be picked (allowed: {', '.join(map(str, self.param['classes']))})")
        self.feedback_message = f"'{target}' may be picked"
        return Status.SUCCESS


def register(registry: Registry) -> None:
    """Add this plugin's behaviours to ``registry``."""
    registry.register(TargetAllowed)
