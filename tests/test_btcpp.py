"""BehaviorTree.CPP 4 XML: the export of the shipped trees is what BT.CPP and Groot2 expect, py_trees 2.6's XML parser reads
it into the same structure, and ``bt-grasp import`` brings it back to tree files that load into the same tree."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import py_trees
import pytest
from py_trees.parsers.behaviour_tree_xml import parse_behaviour_tree_xml
from py_trees.ports import PortInformation, PortsMixin

from behaviours import default_registry
from bt_grasp.tools.cli import main
from bt_grasp.tree import Param, TreeError, load_tree
from bt_grasp.tree.btcpp import decode, encode, export_xml, import_xml

TREES = Path(__file__).resolve().parent.parent / "trees"
SHIPPED = ["example", "pick_tabletop", "pick_printer", "pick_tabletop_6dof", "oracle_tabletop", "oracle_printer"]
#: BT.CPP 4's built-in node IDs (every other ID of an export must be declared in its TreeNodesModel), written out here
#: rather than taken from the module under test.
BTCPP_BUILTINS = {"Sequence", "ReactiveSequence", "Fallback", "ReactiveFallback", "Parallel", "RetryUntilSuccessful", "Timeout",
                  "Repeat", "Inverter", "ForceSuccess", "ForceFailure", "SubTree"}


@pytest.fixture(scope="module")
def registry() -> Any:
    return default_registry()


def export(registry: Any, name: str, tmp_path: Path) -> Path:
    out = tmp_path / f"{name}.xml"
    out.write_text(export_xml(TREES / f"{name}.yaml", registry), encoding="utf-8")
    return out


def structure(nodes: Any) -> list[tuple[str, str, str, Any, tuple[str, ...], tuple[str, ...]]]:
    """Each node's path, kind, type, attributes (a subtree's name its file, which an import renames), reads and writes."""
    return [(n.path, n.kind, n.type, None if n.kind == "subtree" else n.attrs, n.reads, n.writes) for n in nodes]


@pytest.mark.parametrize("name", ["example", "pick_tabletop", "pick_printer"])
def test_export_is_btcpp4_xml_whose_every_node_is_built_in_or_declared(registry: Any, name: str, tmp_path: Path) -> None:
    root = ET.parse(export(registry, name, tmp_path)).getroot()
    assert root.tag == "root" and root.get("BTCPP_format") == "4"
    trees = {t.get("ID"): t for t in root.findall("BehaviorTree")}
    assert root.get("main_tree_to_execute") == name and name in trees
    declared = {m.get("ID"): m for m in root.find("TreeNodesModel") if m.tag != "SubTree"}
    for tree in trees.values():
        assert len(tree) == 1
        for node in tree.iter():
            if node is tree:
                continue
            assert node.tag in BTCPP_BUILTINS or node.tag in declared, node.tag
            if node.tag == "SubTree":
                assert node.get("ID") in trees and len(node) == 0
            elif node.tag in declared:  # every attribute is a declared port of the node
                assert set(node.attrib) - {"name"} <= {p.get("name") for p in declared[node.tag]}
    loaded = load_tree(TREES / f"{name}.yaml", registry)
    included = {n.attrs["file"] for n in loaded.nodes if n.kind == "subtree"}
    assert {Path(f).stem for f in included} <= set(trees)


def test_subtree_ports_and_initial_values_are_in_the_model(registry: Any, tmp_path: Path) -> None:
    root = ET.parse(export(registry, "example", tmp_path)).getroot()
    models = {m.get("ID"): m for m in root.find("TreeNodesModel") if m.tag == "SubTree"}
    done = models["settle"].find("output_port")
    assert (done.get("name"), done.get("type"), done.text) == ("done", "bool", "true once the wait is over")
    target = models["example"].find("input_port")
    assert (target.get("name"), target.get("default"), target.get("type")) == ("target", "vase", None)
    include = root.find(".//SubTree[@name='settle']")
    assert include.get("done") == "{settled}"


def test_ours_become_bt_cpp_built_ins_where_they_mean_the_same(registry: Any, tmp_path: Path) -> None:
    tree = tmp_path / "t.yaml"
    tree.write_text("""
root:
  parallel: both
  policy: one
  children:
    - retry: again
      attempts: 4
      give_up_on: []
      child: {behaviour: Wait, params: {seconds: 0.1}}
    - sequence: reactive
      memory: false
      children:
        - timeout: odd
          seconds: 0.0015
          child: {behaviour: Wait, name: short, params: {seconds: 0.001}}
""", encoding="utf-8")
    root = ET.fromstring(export_xml(tree, registry))
    tree_root = root.find("BehaviorTree")[0]
    assert (tree_root.tag, tree_root.get("success_count"), tree_root.get("failure_count")) == ("Parallel", "1", "1")
    assert root.find(".//RetryUntilSuccessful").get("num_attempts") == "4"
    assert root.find(".//ReactiveSequence") is not None
    assert root.find(".//BtGraspTimeout").get("seconds") == "0.0015"  # not a whole number of milliseconds: our own node
    assert {m.get("ID") for m in root.find("TreeNodesModel")} == {"BtGraspTimeout", "Wait"}


# ------------------------------------------------------------------ py_trees' parser

def py_trees_nodes(root: ET.Element) -> dict[str, Any]:
    """The node classes py_trees' XML parser needs for an export: BT.CPP's built-ins as py_trees' own composites and
    decorators (with BT.CPP's attributes), and for every node of the TreeNodesModel a class with its ports (the model's
    ports without a type are blackboard keys; the others are parameters, given to the constructor)."""
    def node_class(tag: str, base: type, build: Any, ports: ET.Element | None = None) -> type:
        inputs = {p.get("name"): PortInformation(object, required=False) for p in ports or () if p.tag == "input_port" and p.get("type") is None}
        outputs = {p.get("name"): PortInformation(object, required=False) for p in ports or () if p.tag == "output_port"}

        def init(self: Any, name: str, behaviour_class_name: str | None = None, **given: Any) -> None:
            PortsMixin.__init__(self, behaviour_class_name=behaviour_class_name, **build(name, given))
            self.given = given

        return type(tag, (PortsMixin, base), {"INPUT_PORTS": inputs, "OUTPUT_PORTS": outputs, "__init__": init,
                                              "update": lambda self: py_trees.common.Status.SUCCESS}, register=False)

    decorators = py_trees.decorators
    out = {
        "ReactiveSequence": node_class("ReactiveSequence", py_trees.composites.Sequence, lambda n, g: {"name": n, "memory": False, "children": g.pop("children")}),
        "ReactiveFallback": node_class("ReactiveFallback", py_trees.composites.Selector, lambda n, g: {"name": n, "memory": False, "children": g.pop("children")}),
        "RetryUntilSuccessful": node_class("RetryUntilSuccessful", decorators.Retry,
                                           lambda n, g: {"name": n, "child": g.pop("child"), "num_failures": int(g.pop("num_attempts"))}),
        "Timeout": node_class("Timeout", decorators.Timeout, lambda n, g: {"name": n, "child": g.pop("child"), "duration": int(g.pop("msec")) / 1000}),
        "Repeat": node_class("Repeat", decorators.Repeat, lambda n, g: {"name": n, "child": g.pop("child"), "num_success": int(g.pop("num_cycles"))}),
        "ForceSuccess": node_class("ForceSuccess", decorators.FailureIsSuccess, lambda n, g: {"name": n, "child": g.pop("child")}),
        "ForceFailure": node_class("ForceFailure", decorators.SuccessIsFailure, lambda n, g: {"name": n, "child": g.pop("child")}),
    }
    for model in root.find("TreeNodesModel"):
        if model.tag == "Action":
            out[model.get("ID")] = node_class(model.get("ID"), py_trees.behaviour.Behaviour, lambda n, g: {"name": n}, model)
        elif model.tag == "Decorator":
            out[model.get("ID")] = node_class(model.get("ID"), decorators.Decorator, lambda n, g: {"name": n, "child": g.pop("child")}, model)
        elif model.get("ID") == "BtGraspParallel":
            out["BtGraspParallel"] = node_class("BtGraspParallel", py_trees.composites.Parallel, parallel, model)
    return out


def parallel(name: str, given: dict[str, Any]) -> dict[str, Any]:
    """py_trees' parallel of a ``BtGraspParallel``'s attributes (the selected children by their names in the XML)."""
    children, policy = given.pop("children"), given.get("policy", "all")
    synchronise = given.get("synchronise", "true") == "true"
    if policy == "selected":
        chosen = [c for c in children if c.name.rsplit(".", 1)[-1] in given["selected"].split(";")]
        how: Any = py_trees.common.ParallelPolicy.SuccessOnSelected(chosen, synchronise=synchronise)
    else:
        how = py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=synchronise) if policy == "all" else py_trees.common.ParallelPolicy.SuccessOnOne()
    return {"name": name, "policy": how, "children": children}


#: py_trees' classes and the XML's IDs as our kinds.
PY_TREES_KINDS = {py_trees.composites.Sequence: "sequence", py_trees.composites.Selector: "selector", py_trees.composites.Parallel: "parallel",
                  py_trees.decorators.Inverter: "inverter"}
ID_KINDS = {"ReactiveSequence": "sequence", "ReactiveFallback": "selector", "RetryUntilSuccessful": "retry", "Timeout": "timeout",
            "Repeat": "repeat", "ForceSuccess": "force_success", "ForceFailure": "force_failure", "BtGraspRetry": "retry",
            "BtGraspParallel": "parallel", "BtGraspGuard": "guard", "BtGraspTimeout": "timeout", "BtGraspOneshot": "oneshot"}


def kind_and_type(node: Any) -> tuple[str, str]:
    if isinstance(node, PortsMixin):
        tag = node.behaviour_class_name
        return (ID_KINDS[tag], ID_KINDS[tag]) if tag in ID_KINDS else ("behaviour", tag)
    kind = PY_TREES_KINDS[type(node)]
    return kind, kind


def preorder(node: Any) -> list[Any]:
    return [node, *(n for c in node.children for n in preorder(c))]


@pytest.mark.parametrize("name", ["pick_tabletop", "pick_printer"])
def test_py_trees_xml_parser_reads_the_export_into_the_same_tree(registry: Any, name: str, tmp_path: Path) -> None:
    xml_file = export(registry, name, tmp_path)
    py_trees.blackboard.Blackboard.clear()
    try:
        parsed = parse_behaviour_tree_xml(str(xml_file), node_registry=py_trees_nodes(ET.parse(xml_file).getroot()))
        theirs = [(n.name, *kind_and_type(n)) for n in preorder(parsed)]
    finally:
        py_trees.blackboard.Blackboard.clear()
    # py_trees puts a subtree's nodes in place of the include (no node of its own) and names each node by its path, dotted
    ours = [(n.path[1:].replace("/", "."), n.kind, n.type) for n in load_tree(TREES / f"{name}.yaml", registry).nodes if n.kind != "subtree"]
    assert theirs == ours
    assert len(ours) > 30
    memory = {n.name: n.memory for n in preorder(parsed) if isinstance(n, (py_trees.composites.Sequence, py_trees.composites.Selector))}
    assert all(memory.values()) and memory  # our sequences and selectors keep their place: BT.CPP's Sequence and Fallback


# ------------------------------------------------------------------ import

@pytest.mark.parametrize("name", SHIPPED)
def test_round_trip_yaml_xml_yaml_loads_into_the_same_tree(registry: Any, name: str, tmp_path: Path) -> None:
    xml_file = export(registry, name, tmp_path)
    out = tmp_path / "back" / f"{name}.yaml"
    assert main(["import", str(xml_file), "-o", str(out)]) == 0
    original = load_tree(TREES / f"{name}.yaml", registry)
    again = load_tree(out, registry)
    assert structure(again.nodes) == structure(original.nodes)
    assert again.blackboard == original.blackboard
    subtrees = {Path(n.attrs["file"]).stem for n in original.nodes if n.kind == "subtree"}
    assert {p.stem for p in (out.parent / f"{name}_subtrees").glob("*.yaml")} == subtrees


def test_import_names_an_unknown_node_its_line_and_a_near_name(registry: Any, tmp_path: Path, capsys: Any) -> None:
    xml_file = export(registry, "example", tmp_path)
    lines = xml_file.read_text().splitlines()
    at = next(i for i, line in enumerate(lines) if "<FailThenSucceed" in line)
    lines[at] = lines[at].replace("<FailThenSucceed", "<FailThenSuceed")
    xml_file.write_text("\n".join(lines))
    assert main(["import", str(xml_file), "-o", str(tmp_path / "t.yaml")]) == 2
    err = capsys.readouterr().err
    assert f"{xml_file}:{at + 1}:" in err and "unknown node 'FailThenSuceed' (did you mean 'FailThenSucceed'?)" in err
    assert not (tmp_path / "t.yaml").exists()


def test_import_refuses_malformed_xml_at_its_line(tmp_path: Path, capsys: Any) -> None:
    bad = tmp_path / "bad.xml"
    bad.write_text('<root BTCPP_format="4">\n  <BehaviorTree ID="t">\n    <Sequence>\n  </BehaviorTree>\n</root>\n')
    assert main(["import", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"{bad}:4:") and "malformed XML" in err


def test_import_reports_every_bad_attribute_and_what_bt_grasp_cannot_express(registry: Any, tmp_path: Path) -> None:
    xml_file = tmp_path / "t.xml"
    xml_file.write_text("""<root BTCPP_format="4" main_tree_to_execute="t">
  <BehaviorTree ID="t">
    <Sequence name="s">
      <Wait name="w" second="1"/>
      <Parallel success_count="2" failure_count="1"><Wait/><Wait name="b"/><Wait name="c"/></Parallel>
      <RunOnce><Wait/></RunOnce>
      <CopyBlackboard source="chosen" target="{x}"/>
    </Sequence>
  </BehaviorTree>
</root>""")
    with pytest.raises(TreeError) as caught:
        import_xml(xml_file, registry, "t_subtrees")
    messages = [(d.line, d.message) for d in caught.value.diagnostics]
    assert any(line == 4 and "unknown attribute 'second'" in m and "did you mean 'seconds'" in m for line, m in messages)
    assert any(line == 5 and "success_count=2 of 3 children" in m for line, m in messages)
    assert any(line == 6 and "'RunOnce' has no bt-grasp equivalent" in m for line, m in messages)
    assert any(line == 7 and "port 'source' takes a blackboard key as {key}" in m for line, m in messages)


@pytest.mark.parametrize("value, param", [
    ("vase", Param("p", str)), (3, Param("p", int)), (0.25, Param("p", float)), (True, Param("p", bool)),
    (["protective_stop", "gripper_fault"], Param("p", list)), ([0.04, 0.0], Param("p", list)), ([], Param("p", list)),
    (["1", "a;b"], Param("p", list)), ([[1, 2]], Param("p", list)),
    ({"weights": "w.pt", "top_k": 24}, Param("p", dict)), ({}, Param("p", dict)),
    ("true", Param("p", object)), (True, Param("p", object)), ([1, "x"], Param("p", object)), (None, Param("p", object)),
])
def test_values_have_text_that_reads_back_as_the_same_value(value: Any, param: Param) -> None:
    text = encode(value, param)
    assert "{" not in text and "}" not in text
    back = decode(text, param)
    assert back == value and type(back) is type(value)


def test_a_value_that_would_read_as_a_blackboard_reference_is_refused() -> None:
    with pytest.raises(ValueError, match="blackboard reference"):
        encode("{key}", Param("p", str))
    with pytest.raises(ValueError, match="must be int"):
        decode("2.5", Param("p", int))


def test_import_writes_the_same_yaml_whatever_the_hash_seed(tmp_path: Path) -> None:
    """The imported file's text follows the XML's order, not a set's: the same on every run (diffs and version control)."""
    import os
    import subprocess
    import sys

    xml = tmp_path / "pick.xml"
    assert main(["export", "--btcpp", str(TREES / "pick_printer.yaml"), "-o", str(xml)]) == 0
    texts = []
    for seed in ("1", "2"):
        out = tmp_path / f"seed{seed}" / "pick.yaml"
        subprocess.run([sys.executable, "-m", "bt_grasp.tools.cli", "import", str(xml), "-o", str(out)], check=True,
                       env={**os.environ, "PYTHONHASHSEED": seed}, capture_output=True)
        texts.append(sorted((p.relative_to(out.parent).as_posix(), p.read_text()) for p in out.parent.rglob("*.yaml")))
    assert texts[0] == texts[1]
