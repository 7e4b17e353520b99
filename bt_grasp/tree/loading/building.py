"""Building the py_trees objects of validated node definitions."""

from __future__ import annotations

import py_trees
from py_trees.common import OneShotPolicy, ParallelPolicy

from bt_grasp.tree.decorators import ClockTimeout, Guard, RepeatUntil, Retry
from bt_grasp.tree.errors import ErrorCode
from bt_grasp.tree.loading.model import Context, Def, NodeInfo


def build(ctx: Context, d: Def, depth: int, nodes: list[NodeInfo], objects: list[py_trees.behaviour.Behaviour]) -> py_trees.behaviour.Behaviour | None:
    """The py_trees node of ``d`` (and its children), its :class:`NodeInfo` appended to ``nodes`` in tick order; None if a class refused its parameters."""
    index = len(nodes)
    attrs = dict(d.attrs) if d.kind != "behaviour" else dict(d.params)
    nodes.append(NodeInfo(d.path, d.name, d.kind, d.type, depth, d.mark.file, d.mark.line, attrs,
                          tuple(k for k, _, _ in d.reads), tuple(d.writes)))
    objects.append(None)  # type: ignore[arg-type]  # placed after the children are built
    children = [build(ctx, c, depth + 1, nodes, objects) for c in d.children]
    if any(c is None for c in children):
        return None
    a = d.attrs
    node: py_trees.behaviour.Behaviour
    if d.kind == "behaviour":
        assert d.spec is not None
        try:
            node = d.spec.cls(name=d.name, params=d.params, keys=d.keys)
        except Exception as exc:  # the class rejected a combination of parameters
            ctx.error(d.mark, d.path, f"behaviour '{d.spec.name}' rejected its parameters: {exc}")
            return None
    elif d.kind == "sequence":
        node = py_trees.composites.Sequence(d.name, memory=a["memory"], children=children)
    elif d.kind == "selector":
        node = py_trees.composites.Selector(d.name, memory=a["memory"], children=children)
    elif d.kind == "parallel":
        if a["policy"] == "all":
            policy: ParallelPolicy.Base = ParallelPolicy.SuccessOnAll(synchronise=a["synchronise"])
        elif a["policy"] == "one":
            policy = ParallelPolicy.SuccessOnOne()
        else:
            chosen = [c for c in children if c.name in a["selected"]]
            policy = ParallelPolicy.SuccessOnSelected(children=chosen, synchronise=a["synchronise"])
        node = py_trees.composites.Parallel(d.name, policy=policy, children=children)
    elif d.kind == "subtree":
        node = py_trees.decorators.PassThrough(d.name, child=children[0])
    else:
        node = build_decorator(d, children[0])
    node.path = d.path  # type: ignore[attr-defined]
    objects[index] = node
    return node

def build_decorator(d: Def, child: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
    a = d.attrs
    if d.kind == "retry":
        return Retry(d.name, child, attempts=a["attempts"], give_up_on=tuple(ErrorCode(c) for c in a["give_up_on"]))
    if d.kind == "timeout":
        return ClockTimeout(d.name, child, seconds=a["seconds"])
    if d.kind == "repeat":
        return py_trees.decorators.Repeat(d.name, child, num_success=a["count"])
    if d.kind == "inverter":
        return py_trees.decorators.Inverter(d.name, child)
    if d.kind == "force_success":
        return py_trees.decorators.FailureIsSuccess(d.name, child)
    if d.kind == "force_failure":
        return py_trees.decorators.SuccessIsFailure(d.name, child)
    if d.kind == "guard":
        return Guard(d.name, child, key=a["key"], op=a["op"], value=a["value"])
    if d.kind == "oneshot":
        policy = OneShotPolicy.ON_COMPLETION if a["policy"] == "on_completion" else OneShotPolicy.ON_SUCCESSFUL_COMPLETION
        return py_trees.decorators.OneShot(d.name, child, policy=policy)
    if d.kind == "repeat_until":
        return RepeatUntil(d.name, child, key=a["key"], op=a["op"], value=a["value"], max_failures=a["max_failures"],
                           give_up_on=tuple(ErrorCode(c) for c in a["give_up_on"]))
    raise AssertionError(f"unhandled decorator kind {d.kind}")
