"""The JSON Schema of tree files generated from the registry: it accepts every shipped tree and subtree, refuses broken
ones, follows the loader's keys, and is what ``bt-grasp behaviours --schema`` writes."""

from __future__ import annotations

import json
import textwrap

import jsonschema
import pytest
import yaml

from behaviours import default_registry
from bt_grasp.tools.cli import main
from bt_grasp.tree.loading.kinds import ALL_KINDS
from bt_grasp.tree.loading.params import DECLARATION_KEYS
from bt_grasp.tree.loading.reading import FILE_KEYS
from bt_grasp.tree.schema import tree_schema
from conftest import REPO

SHIPPED = sorted({p.resolve() for folder in (REPO / "trees", REPO / "bt_grasp" / "shipped" / "trees") for p in folder.rglob("*.yaml")})


@pytest.fixture(scope="module")
def validator() -> jsonschema.Draft7Validator:
    schema = tree_schema(default_registry(), scenes=("tabletop", "printer"))
    jsonschema.Draft7Validator.check_schema(schema)
    return jsonschema.Draft7Validator(schema)


def problems(validator: jsonschema.Draft7Validator, text: str) -> list[str]:
    """Each error, where it is most specific (into the alternatives of a node that fits none), as ``path: message``."""
    found = []
    for error in validator.iter_errors(yaml.safe_load(textwrap.dedent(text))):
        error = jsonschema.exceptions.best_match([error])
        while error.context:
            error = jsonschema.exceptions.best_match(error.context)
        found.append(f"{'/'.join(map(str, error.absolute_path))}: {error.message}")
    return found


def test_the_shipped_trees_are_all_checked():
    names = {p.name for p in SHIPPED}
    assert {"pick_tabletop.yaml", "example.yaml", "oracle_printer.yaml", "release.yaml", "sixdof_grasp.yaml"} <= names and len(SHIPPED) >= 15


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: p.name)
def test_every_shipped_tree_and_subtree_fits_the_schema(validator, path):
    assert problems(validator, path.read_text(encoding="utf-8")) == []


@pytest.mark.parametrize("text, where", [
    ("root:\n  behaviour: Observ\n", "root/behaviour"),  # an unknown behaviour
    ("root:\n  behaviour: Observe\n  params: {min_vaild: 0.1}\n", "root/params"),  # an unknown parameter
    ("root:\n  behaviour: Observe\n  params: {min_valid: high}\n", "root/params/min_valid"),  # a parameter of the wrong type
    ("root:\n  behaviour: Observe\n  params: {min_valid: 1.5}\n", "root/params/min_valid"),  # above its maximum
    ("root:\n  behaviour: GenerateGrasps\n", "root"),  # a required parameter missing
    ("root:\n  behaviour: Observe\n  min_valid: 0.1\n", "root"),  # a parameter not under params
    ("root:\n  retry: r\n  child: {behaviour: SucceedAfter}\n", "root"),  # retry without attempts
    ("root:\n  retry: r\n  attempts: 2\n  children: [{behaviour: SucceedAfter}]\n", "root"),  # a decorator with children
    ("root:\n  sequence: s\n  children: []\n", "root/children"),  # a composite with no child
    ("root:\n  sequence: s\n  selector: t\n  children: [{behaviour: SucceedAfter}]\n", "root"),  # two kinds in one node
    ("root:\n  sequence: a/b\n  children: [{behaviour: SucceedAfter}]\n", "root/sequence"),  # a '/' in a name
    ("root:\n  parallel: p\n  policy: most\n  children: [{behaviour: SucceedAfter}]\n", "root/policy"),  # a choice that is not one
    ("root:\n  timeout: t\n  seconds: $1x\n  child: {behaviour: SucceedAfter}\n", "root/seconds"),  # not a parameter's name
    ("rot:\n  behaviour: SucceedAfter\n", ""),  # no root, an unknown top-level key
    ("params:\n  n: {type: integer}\nroot: {behaviour: SucceedAfter}\n", "params/n/type"),  # an unknown parameter type
    ("ports:\n  frame: {type: Frame}\nroot: {behaviour: SucceedAfter}\n", "ports/frame"),  # a port without direction
    ("root:\n  subtree: ''\n", "root/subtree"),  # a subtree without a path
])
def test_broken_trees_do_not_fit_the_schema(validator, text, where):
    found = problems(validator, text)
    assert where in [p.partition(": ")[0] for p in found], found  # said where the problem is


def test_substitutions_are_taken_wherever_a_value_is(validator):
    found = problems(validator, """
        params:
          attempts: {type: int, default: 2, minimum: 1}
          seconds: 3.0
          classes: {doc: "the classes"}
          samples: {}
        blackboard:
          target: $classes
        root:
          retry: r
          attempts: $attempts
          give_up_on: [$$literal_is_not_a_code]
          child:
            timeout: t
            seconds: $seconds
            child:
              sequence: null
              children:
                - behaviour: GenerateGrasps
                  params: {planner: geometric, options: {samples: $samples}, scale: 2}
                - behaviour: CheckBlackboard
                  params: {key: target, op: in, value: [$classes, mug]}
                - subtree: subtrees/settle.yaml
                  params: {seconds: $seconds}
                  remap: {done: settled}
    """)
    assert [p.partition(":")[0] for p in found] == ["root/give_up_on/0"], found  # '$$x' is the text '$x', not an error code


def test_a_plugins_behaviour_is_in_the_schema_of_a_registry_that_has_it():
    import sys

    sys.path.insert(0, str(REPO / "examples" / "plugin"))
    try:
        from bt_grasp_pick_policy import register
    finally:
        sys.path.remove(str(REPO / "examples" / "plugin"))
    registry = default_registry()
    register(registry)
    tree = yaml.safe_load((REPO / "examples" / "plugin" / "trees" / "policy_pick.yaml").read_text())
    assert list(jsonschema.Draft7Validator(tree_schema(registry)).iter_errors(tree)) == []
    assert list(jsonschema.Draft7Validator(tree_schema(default_registry())).iter_errors(tree)) != []
    tree["root"]["children"][0]["params"] = {"classes": "vase"}  # a list parameter given a string
    assert list(jsonschema.Draft7Validator(tree_schema(registry)).iter_errors(tree)) != []


def test_the_schema_follows_the_loaders_keys():
    schema = tree_schema(default_registry())
    assert set(schema["properties"]) == set(FILE_KEYS)
    declaration = next(s for s in schema["definitions"]["declaration"]["anyOf"] if s.get("type") == "object")
    assert set(declaration["properties"]) == set(DECLARATION_KEYS)
    assert [case["then"]["$ref"].rsplit("/", 1)[1] for case in schema["definitions"]["node"]["allOf"]] == list(ALL_KINDS)
    assert schema["definitions"]["behaviour"]["properties"]["behaviour"]["enum"] == default_registry().names()


def test_behaviours_schema_writes_the_schema(tmp_path, capsys):
    out = tmp_path / "tree.schema.json"
    assert main(["behaviours", "--schema", "-o", str(out)]) == 0
    from hal.sim.scene import PACKAGED

    assert json.loads(out.read_text()) == tree_schema(default_registry(), scenes=PACKAGED)
    assert main(["behaviours", "--schema"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(out.read_text())
