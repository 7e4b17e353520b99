"""Bad input, trees and raw files: every way a tree file can be wrong is exit 2, no traceback, a message at its file and line.

The raw-file cases (bytes, sizes, folders, devices, pipes, links) hold for every data file, since every one is read
through :func:`bt_grasp.yamlsrc.read_source`; they are run here through ``bt-grasp validate``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from tests.bad_inputs import Bad, check, ids

REPO = Path(__file__).resolve().parents[1]
LEAF = "behaviour: SucceedAfter\n  params: {ticks: 1}\n"
GOOD = "root:\n  " + LEAF
T = r"{tmp}/t\.yaml"


def tree(name: str, text: str | bytes, message: str, files: dict | None = None, argv: tuple[str, ...] = ()) -> Bad:
    """A tree ``t.yaml`` (and more files) given to ``bt-grasp validate``, or to ``argv``."""
    return Bad("tree", name, argv or ("validate", "{tmp}/t.yaml"), message, {"t.yaml": text, **(files or {})})


def raw(name: str, content, message: str, file: str = "t.yaml") -> Bad:
    return Bad("file", name, ("validate", f"{{tmp}}/{file}"), message, {file: content} if content is not None else {})


def fifo(path: Path) -> None:
    os.mkfifo(path)


def loop(path: Path) -> None:
    os.symlink(path.name, path)


def big(path: Path) -> None:
    with open(path, "w") as f:
        f.write("root:\n  behaviour: SucceedAfter\n  params: {ticks: 1}\n")
        f.write("# padding\n" * 200_000)


def sparse(path: Path) -> None:
    with open(path, "wb") as f:
        f.truncate(5 << 20)


def chain(depth: int) -> str:
    text = "root:\n"
    for i in range(depth):
        text += "  " * (i + 1) + f"inverter: i{i}\n" + "  " * (i + 1) + "child:\n"
    return text + "  " * (depth + 1) + "behaviour: SucceedAfter\n" + "  " * (depth + 1) + "params: {ticks: 1}\n"


def guard(op: str, value: str | None) -> str:
    v = f"  value: {value}\n" if value is not None else ""
    return f"blackboard: {{x: 1}}\nroot:\n  guard: g\n  key: x\n  op: \"{op}\"\n{v}  child:\n    {LEAF.replace(chr(10) + '  ', chr(10) + '    ')}"


FILES = [
    raw("nul-byte", b"root:\n  behaviour: Succeed\x00After\n", T + r":2:\d+: .*U\+0000 \(NUL\)"),
    raw("bel-byte", b"root:\n  behaviour: SucceedAfter\x07\n", T + r":2:\d+: .*U\+0007 \(BEL\)"),
    raw("esc-byte", b"name: \x1b[31mred\nroot: {behaviour: SucceedAfter}\n", T + r":1:7: .*U\+001B \(ESC\)"),
    raw("del-byte", b"root:\n  behaviour: SucceedAfter\n  name: a\x7fb\n", T + r":3:10: .*U\+007F \(DEL\)"),
    raw("c1-control", "root:\n  behaviour: A\u0090\n".encode(), T + r":2:\d+: .*U\+0090"),
    raw("noncharacter", "root:\n  behaviour: \ufffe\n".encode(), T + r":2:\d+: .*U\+FFFE"),
    raw("latin-1", b"name: \xe9t\xe9\nroot: {behaviour: SucceedAfter}\n", T + r":1:7: .*not UTF-8"),
    raw("utf-16", GOOD.encode("utf-16"), T + r":1:1: .*not UTF-8"),
    raw("encoded-surrogate", b"name: \xed\xa0\x80\nroot: {behaviour: SucceedAfter}\n", T + r":1:7: .*not UTF-8"),
    raw("random-bytes", bytes(range(256)) * 4, T + r":\d+:\d+: .*(U\+0000|not UTF-8)"),
    raw("two-megabytes", big, T + r":0:0: .*bytes, more than the 1,048,576 .*refused before parsing"),
    raw("sparse-five-megabytes", sparse, T + r":0:0: .*5,242,880 bytes, more than"),
    Bad("file", "dev-zero", ("validate", "/dev/zero"), r"/dev/zero:0:0: .*a device, not a regular file"),
    Bad("file", "dev-urandom", ("validate", "/dev/urandom"), r"/dev/urandom:0:0: .*a device"),
    Bad("file", "a-folder", ("validate", "{tmp}/trees"), r"{tmp}/trees:0:0: .*is a folder, not a file", {"trees/a.yaml": GOOD}),
    Bad("file", "missing", ("validate", "{tmp}/nope.yaml"), r"{tmp}/nope\.yaml:0:0: cannot read tree file .*no such file"),
    Bad("file", "missing-folder", ("validate", "{tmp}/no/such/t.yaml"), r"{tmp}/no/such/t\.yaml:0:0: .*no such file \(nor the folder"),
    Bad("file", "through-a-file", ("validate", "{tmp}/t.yaml/inner.yaml"), r"{tmp}/t\.yaml/inner\.yaml:0:0: .*a part of the path is a file",
        {"t.yaml": GOOD}),
    raw("a-pipe", fifo, T + r":0:0: .*a pipe, not a regular file"),
    raw("a-link-loop", loop, T + r":0:0: cannot read tree file"),
    raw("empty", "", T + r":1:1: empty file"),
    raw("only-comments", "# nothing\n# here\n", T + r":1:1: empty file"),
    raw("a-list", "- root\n- x\n", T + r":1:1: .*not a list"),
    raw("a-scalar", "hello\n", T + r":1:1: .*not a str"),
    raw("two-documents", GOOD + "---\n" + GOOD, T + r":\d+:\d+: YAML syntax: .*(single document|expected)"),
    raw("tab-indent", "root:\n\tbehaviour: SucceedAfter\n", T + r":2:1: YAML syntax"),
    raw("unclosed-bracket", "root: {behaviour: SucceedAfter\n", T + r":\d+:\d+: YAML syntax"),
    raw("unclosed-quote", "root:\n  behaviour: \"SucceedAfter\n", T + r":\d+:\d+: YAML syntax"),
    raw("alias-bomb", "a: &a [x, x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
                      "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
                      "e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d, *d]\nroot: {behaviour: SucceedAfter}\n", T + r":1:1: document too large"),
    raw("300-deep-tree", chain(300), T + r":\d+:\d+: document nested more than 200 levels deep"),
    raw("300-deep-list", "root: " + "[" * 300 + "]" * 300 + "\n", T + r":1:\d+: .*nested more than 200 levels deep"),
    raw("python-tag", "root: !!python/object/apply:os.system ['echo hi']\n", T + r":1:7: YAML: unsupported tag .*no Python objects"),
    raw("unknown-tag", "root: !mytag {behaviour: SucceedAfter}\n", T + r":1:7: YAML: unsupported tag"),
    raw("duplicate-key", "root:\n  behaviour: SucceedAfter\nroot:\n  behaviour: Wait\n", T + r":3:1: duplicate key 'root'"),
    raw("unhashable-key", "? [a, b]\n: 1\nroot: {behaviour: SucceedAfter}\n", T + r":1:3: YAML: found an unhashable mapping key"),
]

TREES = [
    tree("unknown-top-key", "rooot:\n  " + LEAF, T + r":1:1: unknown top-level key 'rooot' \(did you mean 'root'\?\)"),
    tree("no-root", "name: x\n", T + r":1:1: missing 'root'"),
    tree("root-scalar", "root: 3\n", T + r":1:7: a node must be a mapping"),
    tree("name-not-string", "name: [1]\nroot:\n  " + LEAF, T + r":1:7: 'name' must be a string"),
    tree("unknown-behaviour", "root:\n  behaviour: SuceedAfter\n", T + r":2:14: /SuceedAfter: unknown behaviour 'SuceedAfter' \(did you mean"),
    tree("no-kind", "root:\n  sequnce: s\n  children: []\n", T + r":2:3: node has no kind \(did you mean 'sequence'\?\)"),
    tree("two-kinds", "root:\n  sequence: s\n  selector: t\n  children: [{" + "behaviour: SucceedAfter}]\n", T + r":3:3: node has several kinds"),
    tree("composite-no-children", "root:\n  sequence: s\n", T + r":2:3: /s: a sequence needs 'children:'"),
    tree("composite-empty-children", "root:\n  sequence: s\n  children: []\n", T + r":3:13: /s: a sequence needs 'children:'.*empty list"),
    tree("decorator-children-list", "root:\n  inverter: i\n  child: [{behaviour: SucceedAfter}, {behaviour: Wait}]\n", T + r":3:10: /i: an inverter has exactly one child"),
    tree("decorator-no-child", "root:\n  inverter: i\n", T + r":2:3: /i: an inverter needs 'child:'"),
    tree("duplicate-child-names", "root:\n  sequence: s\n  children:\n    - {behaviour: SucceedAfter, params: {ticks: 1}}\n"
                                  "    - {behaviour: SucceedAfter, params: {ticks: 1}}\n", T + r":5:7: /s: duplicate name 'SucceedAfter'"),
    tree("slash-in-name", "root:\n  sequence: a/b\n  children: [{behaviour: SucceedAfter, params: {ticks: 1}}]\n", T + r":2:13: node name must be"),
    tree("empty-name", "root:\n  sequence: ''\n  children: [{behaviour: SucceedAfter, params: {ticks: 1}}]\n", T + r":2:13: node name must be"),
    tree("unknown-attribute", "root:\n  retry: r\n  attempts: 2\n  atempts: 3\n  child: {behaviour: SucceedAfter, params: {ticks: 1}}\n",
         T + r":4:3: /r: unknown attribute 'atempts'"),
    tree("retry-zero", "root:\n  retry: r\n  attempts: 0\n  child: {behaviour: SucceedAfter, params: {ticks: 1}}\n", T + r":3:13: /r: attribute 'attempts' = 0 is below its minimum 1"),
    tree("retry-bool", "root:\n  retry: r\n  attempts: true\n  child: {behaviour: SucceedAfter, params: {ticks: 1}}\n", T + r":3:13: /r: attribute 'attempts' must be int"),
    tree("timeout-nan", "root:\n  timeout: t\n  seconds: .nan\n  child: {behaviour: SucceedAfter, params: {ticks: 1}}\n", T + r":3:12: /t: attribute 'seconds' must be finite"),
    tree("timeout-inf", "root:\n  timeout: t\n  seconds: .inf\n  child: {behaviour: SucceedAfter, params: {ticks: 1}}\n", T + r":3:12: /t: attribute 'seconds' must be finite"),
    tree("give-up-on-unknown", "root:\n  retry: r\n  attempts: 2\n  give_up_on: [exploded]\n  child: {behaviour: SucceedAfter, params: {ticks: 1}}\n",
         T + r":4:15: /r: attribute 'give_up_on' has 'exploded'"),
    tree("parallel-selected-unknown", "root:\n  parallel: p\n  policy: selected\n  selected: [nobody]\n  children: [{behaviour: SucceedAfter, params: {ticks: 1}}]\n",
         T + r":4:13: /p: selected child 'nobody' is not a child"),
    tree("param-unknown", "root:\n  behaviour: SucceedAfter\n  params: {ticks: 1, tick: 2}\n", T + r":3:22: /SucceedAfter: unknown parameter 'tick'"),
    tree("param-wrong-type", "root:\n  behaviour: SucceedAfter\n  params: {ticks: many}\n", T + r":3:19: /SucceedAfter: behaviour 'SucceedAfter': parameter 'ticks' must be int"),
    tree("params-not-mapping", "root:\n  behaviour: SucceedAfter\n  params: [1]\n", T + r":3:11: /SucceedAfter: 'params' must be a mapping"),
    tree("port-with-space", "root:\n  behaviour: CopyBlackboard\n  params: {source: 'a b', target: c}\n", T + r":2:14: .*port 'source' must name a blackboard key without spaces"),
    tree("declaration-unknown-type", "params:\n  n: {type: integer, default: 1}\nroot:\n  " + LEAF, T + r":2:13: parameter 'n': unknown type 'integer'"),
    tree("declaration-bad-default", "params:\n  n: {type: int, default: 0, minimum: 1}\nroot:\n  " + LEAF, T + r":2:\d+: default of parameter 'n' = 0 is below its minimum 1"),
    tree("declaration-not-identifier", "params:\n  2n: 1\nroot:\n  " + LEAF, T + r":2:3: parameter name '2n' must be an identifier"),
    tree("declaration-inherits-nothing", "params:\n  n: {}\nblackboard: {x: $n}\nroot:\n  " + LEAF, T + r":2:3: parameter 'n' declares neither"),
    tree("unknown-substitution", "root:\n  behaviour: SucceedAfter\n  params: {ticks: $tiks}\n", T + r":3:19: /SucceedAfter: unknown parameter '\$tiks'"),
    tree("param-abc-once", "params:\n  attempts: {type: int, default: 3, minimum: 1}\nroot:\n  retry: r\n  attempts: $attempts\n"
                           "  child: {behaviour: SucceedAfter, params: {ticks: 1}}\n",
         r"\A(?![\s\S]*unknown parameter)[\s\S]*" + T + r":1:1: parameter 'attempts' must be int, got str 'abc'",
         argv=("run", "{tmp}/t.yaml", "--param", "attempts=abc")),
    tree("param-not-declared", GOOD, T + r":1:1: .*has no parameter 'speed'", argv=("run", "{tmp}/t.yaml", "--param", "speed=3")),
    tree("param-below-minimum", "params:\n  n: {type: int, default: 3, minimum: 1}\nroot:\n  behaviour: SucceedAfter\n  params: {ticks: $n}\n",
         T + r":1:1: parameter 'n' = -4 is below its minimum 1", argv=("run", "{tmp}/t.yaml", "--param", "n=-4")),
    tree("blackboard-not-mapping", "blackboard: [1, 2]\nroot:\n  " + LEAF, T + r":1:13: 'blackboard' must be a mapping"),
    tree("guard-in-scalar", guard("in", "5"), T + r":6:10: /g: op 'in' needs 'value:' to be a list .*got int 5"),
    tree("guard-not-in-string", guard("not_in", "abc"), T + r":6:10: /g: op 'not_in' needs 'value:' to be a list"),
    tree("guard-in-mapping", guard("in", "{a: 1}"), T + r":6:10: /g: op 'in' needs 'value:' to be a list .*mapping"),
    tree("guard-order-list", guard("<", "[1, 2]"), T + r":6:10: /g: op '<' needs 'value:' to be a number"),
    tree("guard-order-null", guard(">=", "null"), T + r":6:10: /g: op '>=' needs 'value:' to be a number"),
    tree("guard-order-nan", guard(">", ".nan"), T + r":6:10: /g: op '>' needs a finite 'value:'"),
    tree("guard-is-set-with-value", guard("is_set", "3"), T + r":6:10: /g: op 'is_set' takes no 'value'"),
    tree("guard-equals-without-value", guard("==", None), T + r":5:7: /g: op '==' needs 'value:'"),
    tree("guard-unknown-op", guard("=~", "3"), T + r":5:7: /g: attribute 'op' = '=~' is not one of"),
    tree("remap-unused-key", "root:\n  subtree: sub.yaml\n  remap: {dnoe: settled}\n", T + r":3:11: /sub: remap of 'dnoe': no behaviour, guard or blackboard value",
         {"sub.yaml": "root:\n  behaviour: CopyBlackboard\n  params: {source: /x, target: done}\nblackboard: {/x: 1}\n"}),
    tree("remap-empty-target", "root:\n  subtree: sub.yaml\n  remap: {done: ''}\n", T + r":3:11: /sub: remap entries are key: key strings",
         {"sub.yaml": GOOD}),
    tree("remap-not-a-port", "root:\n  subtree: sub.yaml\n  remap: {other: x}\n", T + r":3:11: /sub: 'other' is not a port of",
         {"sub.yaml": "ports:\n  done: {direction: out}\nroot:\n  behaviour: CopyBlackboard\n  params: {source: /x, target: done}\nblackboard: {/x: 1}\n"}),
    tree("subtree-a-folder", "root:\n  subtree: subs\n", T + r":2:12: /subs: subtree 'subs' is a folder, not a tree file", {"subs/a.yaml": GOOD}),
    tree("subtree-missing", "root:\n  subtree: nowhere.yaml\n", T + r":2:12: /nowhere: subtree file 'nowhere.yaml' not found"),
    tree("subtree-a-device", "root:\n  subtree: /dev/zero\n", T + r":2:12: /zero: cannot read tree file '/dev/zero': it is a device"),
    tree("subtree-nul-byte", "root:\n  subtree: sub.yaml\n", r"{tmp}/sub\.yaml:2:\d+: .*U\+0000 \(NUL\)", {"sub.yaml": b"root:\n  behaviour: A\x00\n"}),
    tree("subtree-empty", "root:\n  subtree: sub.yaml\n", r"{tmp}/sub\.yaml:1:1: empty file", {"sub.yaml": ""}),
    tree("subtree-too-large", "root:\n  subtree: sub.yaml\n", T + r":2:12: /sub: tree file '{tmp}/sub\.yaml' is .* bytes, more than", {"sub.yaml": big}),
    tree("subtree-cycle", "root:\n  subtree: t.yaml\n", T + r":2:12: /t: subtree include cycle"),
    tree("subtree-params-list", "root:\n  subtree: sub.yaml\n  params: [1]\n", T + r":3:11: /sub: 'params' of a subtree must be a mapping", {"sub.yaml": GOOD}),
    tree("subtree-unknown-param", "root:\n  subtree: sub.yaml\n  params: {n: 1}\n", T + r":3:15: /sub: .*has no parameter 'n'", {"sub.yaml": GOOD}),
    tree("port-bad-direction", "ports:\n  x: {direction: sideways}\nroot:\n  " + LEAF, T + r":2:\d+: .*direction"),
    tree("scene-unknown", "scene: kitchen\nroot:\n  " + LEAF, T + r":1:8: unknown scene 'kitchen': a packaged scene"),
    tree("scene-typo", "scene: printr\nroot:\n  " + LEAF, T + r":1:8: unknown scene 'printr' \(did you mean 'printer'\?\)"),
    tree("scene-file-missing", "scene: scenes/mine.yaml\nroot:\n  " + LEAF, T + r":1:8: scene file 'scenes/mine\.yaml': .*no scene file"),
    tree("scene-file-bad", "scene: s.yaml\nroot:\n  " + LEAF, T + r":1:8: scene file 's\.yaml': .*s\.yaml:1:1: .*missing 'name'",
         {"s.yaml": "light: 1\n"}),
    tree("scene-a-folder", "scene: scenes/\nroot:\n  " + LEAF, T + r":1:8: scene file 'scenes/': .*is a folder", {"scenes/x.yaml": "a: 1\n"}),
    tree("scene-not-string", "scene: [tabletop]\nroot:\n  " + LEAF, T + r":1:8: 'scene' must be a string"),
]

CASES = FILES + TREES


@pytest.mark.parametrize("case", CASES, ids=ids(CASES))
def test_bad_tree_and_file(case, tmp_path):
    check(case, tmp_path)


def test_the_table_is_large_and_every_case_distinct():
    assert len(FILES) >= 30 and len(TREES) >= 50
    assert len(set(ids(CASES))) == len(CASES)


def test_the_shipped_trees_still_validate():
    from tests.bad_inputs import run_cli

    files = sorted(str(p) for p in (REPO / "trees").rglob("*.yaml"))
    code, _, err = run_cli(["validate", *files])
    assert code == 0, err
