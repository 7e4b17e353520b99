"""The node kinds a tree file may use, and the attributes of composites and decorators."""

from __future__ import annotations

from bt_grasp.tree.decorators import GUARD_OPS
from bt_grasp.tree.errors import ErrorCode
from bt_grasp.tree.spec import REQUIRED, Param

#: Sequences and selectors keep their place between ticks unless a node says ``memory: false``.
DEFAULT_MEMORY = True
#: Upper bound on the nodes of one tree, subtrees included.
MAX_TREE_NODES = 10_000

COMPOSITE_ATTRS: dict[str, tuple[Param, ...]] = {
    "sequence": (Param("memory", bool, DEFAULT_MEMORY, "resume at the running child (true) or restart each tick (false)"),),
    "selector": (Param("memory", bool, DEFAULT_MEMORY, "resume at the running child (true) or re-check higher priorities each tick (false)"),),
    "parallel": (
        Param("policy", str, "all", "succeed when all, one, or the selected children succeed", choices=("all", "one", "selected")),
        Param("synchronise", bool, True, "stop ticking children that already succeeded (policies all and selected)"),
        Param("selected", list, [], "names of the children that must succeed (policy selected)"),
    ),
}
DECORATOR_ATTRS: dict[str, tuple[Param, ...]] = {
    "retry": (
        Param("attempts", int, REQUIRED, "tries of the child before failing", minimum=1),
        Param("give_up_on", list, [ErrorCode.PROTECTIVE_STOP.value], "error codes that end the retries at once (a protective stop is never retried unless [] says so)",
              choices=tuple(c.value for c in ErrorCode)),
    ),
    "timeout": (Param("seconds", float, REQUIRED, "time limit in seconds of the run's clock", minimum=0.001),),
    "repeat": (Param("count", int, REQUIRED, "successes of the child needed", minimum=1),),
    "inverter": (),
    "force_success": (),
    "force_failure": (),
    "guard": (
        Param("key", str, REQUIRED, "blackboard key compared"),
        Param("op", str, "==", "comparison operator", choices=tuple(GUARD_OPS)),
        Param("value", object, None, "reference value"),
    ),
    "oneshot": (Param("policy", str, "on_completion", "run once to completion, or until it succeeds", choices=("on_completion", "on_success")),),
    "repeat_until": (
        Param("key", str, REQUIRED, "blackboard key of the condition that ends the loop"),
        Param("op", str, "==", "comparison operator", choices=tuple(GUARD_OPS)),
        Param("value", object, None, "reference value"),
        Param("max_failures", int, 2, "failed runs of the child in a row that end the loop (VGN's clutter protocol: 2)", minimum=1),
        Param("give_up_on", list, [ErrorCode.PROTECTIVE_STOP.value], "error codes that end the loop at once",
              choices=tuple(c.value for c in ErrorCode)),
    ),
}
#: Decorators that compare a blackboard key with a value (``key``, ``op``, ``value``), as a guard does.
CONDITION_KINDS = ("guard", "repeat_until")
LEAF_KINDS = ("behaviour", "subtree")
ALL_KINDS = (*COMPOSITE_ATTRS, *DECORATOR_ATTRS, *LEAF_KINDS)
