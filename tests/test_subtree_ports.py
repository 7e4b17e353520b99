"""Subtree interfaces: declared ports (implicit remap, validating a file alone, inputs at the include, outputs written)
and parameters that inherit their declaration from where they are substituted."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from bt_grasp.tree import TreeError, load_tree

REPO = Path(__file__).resolve().parents[1]

#: A subtree that takes 'source' and gives 'copied', with a private key of its own.
COPY = """\
params:
  ticks: {}
ports:
  source: {direction: in, type: str, doc: "what is copied"}
  copied: {direction: out, type: str, doc: "the copy"}
root:
  sequence: copy_steps
  children:
    - behaviour: CopyBlackboard
      params: {source: source, target: copied}
    - behaviour: WriteBlackboard
      params: {key: scratch, value: 1}
    - behaviour: SucceedAfter
      params: {ticks: $ticks}
"""


def write(folder: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        (folder / name).write_text(textwrap.dedent(text))


def errors(exc: pytest.ExceptionInfo, folder: Path) -> list[str]:
    return [str(d).replace(f"{folder}/", "") for d in exc.value.diagnostics]


def test_a_port_is_remapped_to_the_key_of_the_same_name_and_other_keys_stay_private(tmp_path, registry):
    write(tmp_path, {"copy.yaml": COPY, "main.yaml": """\
        blackboard: {source: vase}
        root:
          sequence: top
          children:
            - subtree: copy.yaml
              name: c
        """})
    tree = load_tree(tmp_path / "main.yaml", registry)
    keys = {n.path: (n.reads, n.writes) for n in tree.nodes if n.kind == "behaviour"}
    assert keys["/top/c/copy_steps/CopyBlackboard"] == (("/source",), ("/copied",))
    assert keys["/top/c/copy_steps/WriteBlackboard"] == ((), ("/top/c/scratch",))
    assert "remap" not in next(n for n in tree.nodes if n.path == "/top/c").attrs


def test_an_explicit_remap_overrides_the_implicit_one(tmp_path, registry):
    write(tmp_path, {"copy.yaml": COPY, "main.yaml": """\
        blackboard: {name: vase}
        root:
          subtree: copy.yaml
          name: c
          remap: {source: name, copied: /result}
        """})
    tree = load_tree(tmp_path / "main.yaml", registry)
    copy = next(n for n in tree.nodes if n.type == "CopyBlackboard")
    assert (copy.reads, copy.writes) == (("/name",), ("/result",))


def test_only_a_declared_port_can_be_remapped(tmp_path, registry):
    write(tmp_path, {"copy.yaml": COPY, "main.yaml": """\
        blackboard: {source: vase}
        root:
          subtree: copy.yaml
          remap: {scrach: mine}
        """})
    with pytest.raises(TreeError) as info:
        load_tree(tmp_path / "main.yaml", registry)
    assert errors(info, tmp_path) == [
        "main.yaml:4:11: /copy: 'scrach' is not a port of 'copy.yaml' (ports: source, copied); only a declared port can be remapped"]


def test_a_file_with_input_ports_validates_alone(tmp_path, registry):
    write(tmp_path, {"copy.yaml": COPY})
    tree = load_tree(tmp_path / "copy.yaml", registry)
    assert "/source" not in tree.blackboard  # counted as given for the check, not given a value


def test_a_missing_input_is_an_error_at_the_include(tmp_path, registry):
    write(tmp_path, {"copy.yaml": COPY, "main.yaml": """\
        root:
          sequence: top
          children:
            - behaviour: SucceedAfter
            - subtree: copy.yaml
              name: c
        """})
    with pytest.raises(TreeError) as info:
        load_tree(tmp_path / "main.yaml", registry)
    assert errors(info, tmp_path) == [
        "main.yaml:5:7: /top/c: subtree 'copy.yaml' takes '/source' (its input port 'source') but no behaviour that can run before it "
        "writes it, and it is not an initial blackboard value"]


def test_an_input_written_before_the_include_satisfies_it(tmp_path, registry):
    write(tmp_path, {"copy.yaml": COPY, "main.yaml": """\
        root:
          sequence: top
          children:
            - behaviour: WriteBlackboard
              params: {key: source, value: vase}
            - subtree: copy.yaml
        """})
    load_tree(tmp_path / "main.yaml", registry)


def test_an_output_port_must_be_written_inside(tmp_path, registry):
    write(tmp_path, {"bad.yaml": """\
        ports:
          grasp: {direction: out, type: PlannedGrasp, doc: "the chosen grasp"}
        root:
          behaviour: SucceedAfter
        """})
    with pytest.raises(TreeError) as info:
        load_tree(tmp_path / "bad.yaml", registry)
    assert errors(info, tmp_path) == ["bad.yaml:2:3: output port 'grasp' of 'bad.yaml' is written by none of its behaviours"]


@pytest.mark.parametrize("ports,message", [
    ("  frame: {type: Frame}\n", "bad.yaml:2:10: port 'frame' needs 'direction:', one of in, out, inout (it has none)"),
    ("  frame: {direction: sideways}\n", "bad.yaml:2:22: port 'frame' needs 'direction:', one of in, out, inout (got 'sideways')"),
    ("  frame: {direction: in, typ: Frame}\n",
     "bad.yaml:2:26: unknown key 'typ' in the declaration of port 'frame' (did you mean 'type'?) (keys: direction, type, doc)"),
    ("  frame: in\n", "bad.yaml:2:10: port 'frame' is declared as {direction: in|out|inout, type: TYPE, doc: TEXT}, got 'in'"),
    ("  /frame: {direction: in}\n", "bad.yaml:2:3: port name '/frame' must be a blackboard key of the file: not empty, no spaces, not absolute ('/...')"),
])
def test_malformed_port_declarations_are_located(tmp_path, registry, ports, message):
    (tmp_path / "bad.yaml").write_text("ports:\n" + ports + "root:\n  behaviour: SucceedAfter\n")
    with pytest.raises(TreeError) as info:
        load_tree(tmp_path / "bad.yaml", registry)
    assert errors(info, tmp_path) == [message]


def test_a_parameter_without_type_and_default_inherits_them_from_the_behaviour(tmp_path, registry):
    write(tmp_path, {"copy.yaml": COPY})
    tree = load_tree(tmp_path / "copy.yaml", registry)
    assert next(n for n in tree.nodes if n.type == "SucceedAfter").attrs["ticks"] == 1  # SucceedAfter's default
    with pytest.raises(TreeError) as info:
        load_tree(tmp_path / "copy.yaml", registry, params={"ticks": -1})  # and its minimum
    assert errors(info, tmp_path) == ["copy.yaml:1:1: parameter 'ticks' = -1 is below its minimum 0"]


def test_a_parameter_inherits_through_a_subtree_parameter_and_keeps_its_own_doc(tmp_path, registry):
    write(tmp_path, {"copy.yaml": COPY, "main.yaml": """\
        params:
          wait: {doc: "ticks the copy waits"}
        blackboard: {source: vase}
        root:
          subtree: copy.yaml
          params: {ticks: $wait}
        """})
    tree = load_tree(tmp_path / "main.yaml", registry)
    assert tree.nodes[0].attrs["params"] == {"ticks": 1}
    assert load_tree(tmp_path / "main.yaml", registry, params={"wait": 4}).nodes[0].attrs["params"] == {"ticks": 4}
    with pytest.raises(TreeError, match="parameter 'wait' must be int, got str 'x'"):
        load_tree(tmp_path / "main.yaml", registry, params={"wait": "x"})


def test_an_inherited_declaration_needs_one_place_to_come_from_and_places_that_agree(tmp_path, registry):
    write(tmp_path, {
        "nowhere.yaml": "params:\n  x: {}\nblackboard: {k: $x}\nroot:\n  behaviour: SucceedAfter\n",
        "differ.yaml": textwrap.dedent("""\
            params:
              x: {}
            root:
              sequence: s
              children:
                - behaviour: SucceedAfter
                  params: {ticks: $x}
                - behaviour: Wait
                  params: {seconds: $x}
            """),
    })
    with pytest.raises(TreeError) as info:
        load_tree(tmp_path / "nowhere.yaml", registry)
    assert errors(info, tmp_path)[0].startswith("nowhere.yaml:2:3: parameter 'x' declares neither 'type' nor 'default', and is substituted")
    with pytest.raises(TreeError) as info:
        load_tree(tmp_path / "differ.yaml", registry)
    assert errors(info, tmp_path) == [
        "differ.yaml:2:3: parameter 'x' declares neither 'type' nor 'default', and the parameters it is substituted into differ: "
        "parameter 'ticks' of behaviour SucceedAfter (int, default 1) and parameter 'seconds' of behaviour Wait (float, required); declare them"]


def test_every_file_in_trees_validates_alone():
    files = sorted(str(p.relative_to(REPO)) for p in (REPO / "trees").rglob("*.yaml"))
    proc = subprocess.run([sys.executable, "-m", "bt_grasp.tools.cli", "validate", *files], cwd=REPO, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [f"{f}: ok" for f in files]


def test_the_shipped_subtrees_declare_their_ports_and_the_trees_no_identity_remaps():
    import yaml

    for path in (REPO / "trees").rglob("*.yaml"):
        text = path.read_text()
        data = yaml.safe_load(text)
        if path.parent.name == "subtrees" and path.stem not in ("release", "recover_stop"):  # these two read only the devices
            assert data.get("ports"), f"{path.name} declares no ports"

        def includes(node):
            if isinstance(node, dict):
                if "subtree" in node:
                    yield node
                for v in node.values():
                    yield from includes(v)
            elif isinstance(node, list):
                for v in node:
                    yield from includes(v)

        for inc in includes(data.get("root")):
            identity = [k for k, v in (inc.get("remap") or {}).items() if k == v]
            assert not identity, f"{path.name}: identity remaps {identity} (a port of the same name is remapped implicitly)"
