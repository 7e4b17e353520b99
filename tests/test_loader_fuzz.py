"""Random YAML documents and random trees: the loader gives a tree or located errors, never a crash."""

from __future__ import annotations

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bt_grasp.tree import LoadedTree, TreeError, load_tree
from bt_grasp.tree.loader import ALL_KINDS

KEYS = [*ALL_KINDS, "children", "child", "name", "params", "memory", "attempts", "seconds", "count", "policy",
        "key", "op", "value", "selected", "synchronise", "remap", "root", "blackboard", "description",
        "SucceedAfter", "Wait", "ticks", "source", "target", "statuses"]
scalars = st.one_of(st.none(), st.booleans(), st.integers(-5, 5), st.floats(allow_nan=True), st.text(max_size=6),
                    st.sampled_from(KEYS), st.sampled_from(["$x", "$$y", "../x.yaml", "sub.yaml", "=="]))
documents = st.recursive(
    scalars,
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(KEYS) | st.text(max_size=4), inner, max_size=5)),
    max_leaves=25,
)


def check(tmp_path, registry, text: str) -> None:
    path = tmp_path / "fuzz.yaml"
    path.write_text(text)
    try:
        tree = load_tree(path, registry)
    except TreeError as exc:
        assert exc.diagnostics
        for d in exc.diagnostics:
            assert d.file and d.message and d.line >= 0 and d.column >= 0
    else:
        assert isinstance(tree, LoadedTree) and tree.nodes


SETTINGS = settings(max_examples=250, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@SETTINGS
@given(doc=documents)
def test_random_documents(tmp_path, registry, doc):
    check(tmp_path, registry, yaml.safe_dump(doc))


@SETTINGS
@given(doc=documents)
def test_random_documents_under_root(tmp_path, registry, doc):
    check(tmp_path, registry, yaml.safe_dump({"root": doc}))


@SETTINGS
@given(text=st.text(alphabet=st.sampled_from(list("abc:- \n[]{}&*!|>'\"#%@`,?$1.")), max_size=60))
def test_random_text(tmp_path, registry, text):
    check(tmp_path, registry, text)


leaf_nodes = st.builds(
    lambda kind, params: {"behaviour": kind, "params": params},
    st.sampled_from(["SucceedAfter", "Wait", "Fail", "CopyBlackboard", "WriteBlackboard", "Nope"]),
    st.dictionaries(st.sampled_from(["ticks", "seconds", "code", "source", "target", "key", "value"]), scalars, max_size=3),
)


def _node(children):
    many = st.lists(children, min_size=0, max_size=3)
    return st.one_of(
        st.builds(lambda k, c, m: {k: None, "children": c, "memory": m}, st.sampled_from(["sequence", "selector", "parallel"]), many, scalars),
        st.builds(lambda k, c, a: {k: None, "child": c, "attempts": a}, st.sampled_from(["retry", "inverter", "oneshot"]), children, scalars),
        st.builds(lambda c, s: {"timeout": None, "child": c, "seconds": s}, children, scalars),
    )


@SETTINGS
@given(tree=st.recursive(leaf_nodes, _node, max_leaves=10))
def test_random_trees(tmp_path, registry, tree):
    check(tmp_path, registry, yaml.safe_dump({"root": tree}))


def test_alias_bomb_is_refused(tmp_path, registry):
    lines = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 9):
        lines.append(f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]")
    lines.append("root: *a8")
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(lines) + "\n")
    try:
        load_tree(path, registry)
    except TreeError as exc:
        assert "document too large" in str(exc)
    else:  # pragma: no cover
        raise AssertionError("alias bomb loaded")
