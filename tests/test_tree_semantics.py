"""Every node kind behaves as py_trees' own node of that kind, tick by tick.

Each case is a small tree spec built twice: as a YAML file through the loader
(leaves are ``StatusScript``) and directly from py_trees classes (leaves are
``py_trees.behaviours.StatusQueue``).  Both are ticked and the status of every
node is compared at every tick.  A hypothesis test does the same for random
trees.
"""

from __future__ import annotations

from typing import Any

import py_trees
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from py_trees.common import OneShotPolicy, ParallelPolicy, Status

from bt_grasp.tree import load_tree

S, F, R = "SUCCESS", "FAILURE", "RUNNING"


def leaf(*statuses: str, then: str = "cycle") -> tuple:
    return ("leaf", list(statuses), then)


def to_yaml(spec: tuple, name: str) -> dict[str, Any]:
    kind = spec[0]
    if kind == "leaf":
        return {"behaviour": "StatusScript", "name": name, "params": {"statuses": spec[1], "then": spec[2]}}
    if kind in ("sequence", "selector"):
        return {kind: name, "memory": spec[1], "children": [to_yaml(c, f"{name}_{i}") for i, c in enumerate(spec[2])]}
    if kind == "parallel":
        _, policy, sync, children = spec
        node = {kind: name, "policy": policy, "synchronise": sync, "children": [to_yaml(c, f"{name}_{i}") for i, c in enumerate(children)]}
        if policy == "selected":
            node["selected"] = [f"{name}_0"]
        return node
    arg_names = {"retry": "attempts", "repeat": "count", "oneshot": "policy"}
    node = {kind: name, "child": to_yaml(spec[-1], f"{name}_c")}
    if kind in arg_names:
        node[arg_names[kind]] = spec[1]
    return node


def to_py_trees(spec: tuple, name: str) -> py_trees.behaviour.Behaviour:
    kind = spec[0]
    if kind == "leaf":
        eventually = None if spec[2] == "cycle" else Status[spec[2]]
        return py_trees.behaviours.StatusQueue(name, [Status[s] for s in spec[1]], eventually)
    if kind in ("sequence", "selector"):
        cls = py_trees.composites.Sequence if kind == "sequence" else py_trees.composites.Selector
        return cls(name, memory=spec[1], children=[to_py_trees(c, f"{name}_{i}") for i, c in enumerate(spec[2])])
    if kind == "parallel":
        _, policy, sync, specs = spec
        children = [to_py_trees(c, f"{name}_{i}") for i, c in enumerate(specs)]
        if policy == "all":
            p: ParallelPolicy.Base = ParallelPolicy.SuccessOnAll(synchronise=sync)
        elif policy == "one":
            p = ParallelPolicy.SuccessOnOne()
        else:
            p = ParallelPolicy.SuccessOnSelected(children=[children[0]], synchronise=sync)
        return py_trees.composites.Parallel(name, policy=p, children=children)
    child = to_py_trees(spec[-1], f"{name}_c")
    if kind == "retry":
        return py_trees.decorators.Retry(name, child, num_failures=spec[1])
    if kind == "repeat":
        return py_trees.decorators.Repeat(name, child, num_success=spec[1])
    if kind == "inverter":
        return py_trees.decorators.Inverter(name, child)
    if kind == "force_success":
        return py_trees.decorators.FailureIsSuccess(name, child)
    if kind == "force_failure":
        return py_trees.decorators.SuccessIsFailure(name, child)
    if kind == "oneshot":
        policy = OneShotPolicy.ON_COMPLETION if spec[1] == "on_completion" else OneShotPolicy.ON_SUCCESSFUL_COMPLETION
        return py_trees.decorators.OneShot(name, child, policy=policy)
    raise AssertionError(kind)


def preorder(node: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    out = [node]
    for child in node.children:
        out += preorder(child)
    return out


def compare(spec: tuple, tmp_path, registry, ticks: int = 12) -> list[list[str]]:
    path = tmp_path / "t.yaml"
    path.write_text(yaml.safe_dump({"root": to_yaml(spec, "root")}))
    ours = load_tree(path, registry).root
    theirs = to_py_trees(spec, "root")
    history = []
    for tick in range(ticks):
        ours.tick_once()
        theirs.tick_once()
        a = [n.status.name for n in preorder(ours)]
        b = [n.status.name for n in preorder(theirs)]
        assert a == b, f"tick {tick + 1}: ours {a} != py_trees {b}"
        history.append(a)
    return history


CASES = {
    "sequence_memory": ("sequence", True, [leaf(S), leaf(R, R, S), leaf(F, S)]),
    "sequence_reactive": ("sequence", False, [leaf(S, F, S), leaf(R, S)]),
    "selector_memory": ("selector", True, [leaf(F), leaf(R, F), leaf(R, S)]),
    "selector_reactive": ("selector", False, [leaf(F, S, F), leaf(R, R, S)]),
    "parallel_all_sync": ("parallel", "all", True, [leaf(S, R), leaf(R, R, S), leaf(R, S)]),
    "parallel_all_nosync": ("parallel", "all", False, [leaf(S, R), leaf(R, R, S)]),
    "parallel_all_failure": ("parallel", "all", True, [leaf(R), leaf(R, F)]),
    "parallel_one": ("parallel", "one", False, [leaf(R, R, S), leaf(R, F)]),
    "parallel_selected": ("parallel", "selected", True, [leaf(R, S), leaf(R)]),
    "retry": ("retry", 3, leaf(F, F, S)),
    "retry_exhausted": ("retry", 2, leaf(F)),
    "repeat": ("repeat", 3, leaf(S, R, S)),
    "repeat_failure": ("repeat", 3, leaf(S, F)),
    "inverter": ("inverter", leaf(S, F, R)),
    "force_success": ("force_success", leaf(F, R, S)),
    "force_failure": ("force_failure", leaf(S, R, F)),
    "oneshot_completion": ("oneshot", "on_completion", leaf(R, F, S)),
    "oneshot_success": ("oneshot", "on_success", leaf(F, R, S)),
    "nested": ("selector", True, [("retry", 2, ("sequence", True, [leaf(S), leaf(F, S)])), leaf(S)]),
}


def test_every_kind_matches_py_trees(tmp_path, registry):
    for name, spec in CASES.items():
        history = compare(spec, tmp_path, registry)
        assert history, name


def test_sequence_memory_resumes_and_reactive_restarts(tmp_path, registry):
    memory = compare(("sequence", True, [leaf(S, F), leaf(R, S)]), tmp_path, registry, ticks=2)
    reactive = compare(("sequence", False, [leaf(S, F), leaf(R, S)]), tmp_path, registry, ticks=2)
    assert memory[1] == [S, S, S]  # the first child is not ticked again
    assert reactive[1] == [F, F, "INVALID"]  # it is, and fails this time


def test_retry_gives_attempts_tries(tmp_path, registry):
    history = compare(("retry", 3, leaf(F, F, F, S)), tmp_path, registry, ticks=3)
    assert [h[0] for h in history] == [R, R, F]


leaves = st.lists(st.sampled_from([S, F, R]), min_size=1, max_size=4).map(lambda s: leaf(*s))


def _extend(children: st.SearchStrategy) -> st.SearchStrategy:
    group = st.lists(children, min_size=1, max_size=3)
    return st.one_of(
        st.tuples(st.just("sequence"), st.booleans(), group),
        st.tuples(st.just("selector"), st.booleans(), group),
        st.tuples(st.just("parallel"), st.sampled_from(["all", "one", "selected"]), st.booleans(), group),
        st.tuples(st.just("retry"), st.integers(1, 3), children),
        st.tuples(st.just("repeat"), st.integers(1, 3), children),
        st.tuples(st.sampled_from(["inverter", "force_success", "force_failure"]), children),
        st.tuples(st.just("oneshot"), st.sampled_from(["on_completion", "on_success"]), children),
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(spec=st.recursive(leaves, _extend, max_leaves=8))
def test_random_trees_match_py_trees(tmp_path, registry, spec):
    if spec[0] == "leaf":
        spec = ("sequence", True, [spec])
    compare(spec, tmp_path, registry, ticks=10)
