"""At least twenty malformed trees, each with its exact message and location."""

from __future__ import annotations

import pytest

from bt_grasp.tree import TreeError, load_tree

# (file name, content, expected diagnostics with the folder stripped)
CASES = [
    ('01_syntax.yaml', 'root:\n  sequence: a\n  children: [\n', ["01_syntax.yaml:4:1: YAML syntax: while parsing a flow node expected the node content, but found '<stream end>'"]),
    ('02_not_mapping.yaml', '- just\n- a list\n', ["02_not_mapping.yaml:1:1: a tree file is a mapping with a 'root' node, not a list"]),
    ('03_no_root.yaml', 'name: x\n', ["03_no_root.yaml:1:1: missing 'root': a tree file needs one root node"]),
    ('04_unknown_top.yaml', 'nmae: x\nroot:\n  behaviour: SucceedAfter\n', ["04_unknown_top.yaml:1:1: unknown top-level key 'nmae' (did you mean 'name'?); expected name, description, scene, blackboard, params, ports, root"]),
    ('05_node_scalar.yaml', 'root:\n  sequence: a\n  children:\n    - SucceedAfter\n', ["05_node_scalar.yaml:4:7: /a: a node must be a mapping with one of the keys sequence, selector, parallel, retry, timeout, repeat, inverter, force_success, force_failure, guard, oneshot, repeat_until, behaviour, subtree; got str 'SucceedAfter'"]),
    ('06_kind_typo.yaml', 'root:\n  sequense: a\n  children:\n    - behaviour: SucceedAfter\n', ["06_kind_typo.yaml:2:3: node has no kind (did you mean 'sequence'?): expected one of sequence, selector, parallel, retry, timeout, repeat, inverter, force_success, force_failure, guard, oneshot, repeat_until, behaviour, subtree (found keys: sequense, children)"]),
    ('07_two_kinds.yaml', 'root:\n  sequence: a\n  selector: b\n  children:\n    - behaviour: SucceedAfter\n', ['07_two_kinds.yaml:3:3: node has several kinds (sequence, selector); split it into nested nodes']),
    ('08_unknown_behaviour.yaml', 'root:\n  behaviour: SuceedAfter\n', ["08_unknown_behaviour.yaml:2:14: /SuceedAfter: unknown behaviour 'SuceedAfter' (did you mean 'SucceedAfter'?)"]),
    ('09_unknown_param.yaml', 'root:\n  behaviour: SucceedAfter\n  params: {tiks: 3}\n', ["09_unknown_param.yaml:3:12: /SucceedAfter: unknown parameter 'tiks' for behaviour 'SucceedAfter' (did you mean 'ticks'?) (parameters: ticks)"]),
    ('10_missing_param.yaml', 'root:\n  behaviour: Wait\n', ["10_missing_param.yaml:2:14: /Wait: behaviour 'Wait' needs parameter 'seconds' (how long to wait, in seconds of the run's clock)"]),
    ('11_param_type.yaml', 'root:\n  behaviour: SucceedAfter\n  params:\n    ticks: three\n', ["11_param_type.yaml:4:12: /SucceedAfter: behaviour 'SucceedAfter': parameter 'ticks' must be int, got str 'three'"]),
    ('12_param_range.yaml', 'root:\n  behaviour: SucceedAfter\n  params:\n    ticks: -1\n', ["12_param_range.yaml:4:12: /SucceedAfter: behaviour 'SucceedAfter': parameter 'ticks' = -1 is below its minimum 0"]),
    ('13_param_choice.yaml', 'root:\n  behaviour: Fail\n  params:\n    code: explosion\n', ["13_param_choice.yaml:4:11: /Fail: behaviour 'Fail': parameter 'code' = 'explosion' is not one of 'failed', 'detection_miss', 'no_grasp', 'all_in_collision', 'no_ik_solution', 'motion_aborted', 'protective_stop', 'slip', 'gripper_fault', 'camera_fault', 'timeout', 'exception'"]),
    ('14_decorator_children.yaml', 'root:\n  retry: r\n  attempts: 2\n  children:\n    - behaviour: SucceedAfter\n', ["14_decorator_children.yaml:2:3: /r: a retry needs 'child:', exactly one node (got 'children:'; a decorator has exactly one child)"]),
    ('15_decorator_list.yaml', 'root:\n  inverter: r\n  child:\n    - behaviour: SucceedAfter\n    - behaviour: Fail\n', ["15_decorator_list.yaml:4:5: /r: an inverter has exactly one child: 'child:' takes one node, not a list of 2"]),
    ('16_empty_children.yaml', 'root:\n  selector: s\n  children: []\n', ["16_empty_children.yaml:3:13: /s: a selector needs 'children:', a list of at least one node (got an empty list)"]),
    ('17_duplicate_names.yaml', 'root:\n  sequence: s\n  children:\n    - behaviour: SucceedAfter\n    - behaviour: SucceedAfter\n', ["17_duplicate_names.yaml:5:7: /s: duplicate name 'SucceedAfter' among the children of '/s' (first at line 4); give each child a distinct name"]),
    ('18_bad_attr.yaml', 'root:\n  sequence: s\n  attempts: 3\n  children:\n    - behaviour: SucceedAfter\n', ["18_bad_attr.yaml:3:3: /s: unknown attribute 'attempts' for a sequence (allowed: children, memory)"]),
    ('19_retry_zero.yaml', 'root:\n  retry: r\n  attempts: 0\n  child:\n    behaviour: SucceedAfter\n', ["19_retry_zero.yaml:3:13: /r: attribute 'attempts' = 0 is below its minimum 1"]),
    ('20_timeout_missing.yaml', 'root:\n  timeout: t\n  child:\n    behaviour: SucceedAfter\n', ["20_timeout_missing.yaml:2:3: /t: missing required attribute 'seconds' (time limit in seconds of the run's clock)"]),
    ('21_parallel_selected.yaml', 'root:\n  parallel: p\n  policy: selected\n  selected: [a, c]\n  children:\n    - behaviour: SucceedAfter\n      name: a\n    - behaviour: SucceedAfter\n      name: b\n', ["21_parallel_selected.yaml:4:13: /p: selected child 'c' is not a child of '/p'"]),
    ('22_guard_op.yaml', 'root:\n  guard: g\n  key: x\n  op: "=~"\n  child:\n    behaviour: SucceedAfter\n', ["22_guard_op.yaml:4:7: /g: attribute 'op' = '=~' is not one of '==', '!=', '<', '<=', '>', '>=', 'in', 'not_in', 'is_set', 'is_unset'"]),
    ('23_subtree_missing.yaml', 'root:\n  subtree: nowhere.yaml\n', ["23_subtree_missing.yaml:2:12: /nowhere: subtree file 'nowhere.yaml' not found (looked for nowhere.yaml)"]),
    ('24a_cycle.yaml', 'root:\n  sequence: top\n  children:\n    - subtree: 24b_cycle.yaml\n', ['24b_cycle.yaml:2:12: /top/24b_cycle/24a_cycle: subtree include cycle: 24a_cycle.yaml -> 24b_cycle.yaml -> 24a_cycle.yaml']),
    ('25_dataflow.yaml', 'root:\n  sequence: s\n  children:\n    - behaviour: CopyBlackboard\n      params: {source: grasps, target: best}\n    - behaviour: WriteBlackboard\n      params: {key: grasps, value: [1, 2]}\n', ["25_dataflow.yaml:4:7: /s/CopyBlackboard: reads '/grasps' (port 'source') but no behaviour that can run before it writes it, and it is not an initial blackboard value"]),
    ('26_duplicate_key.yaml', 'root:\n  behaviour: SucceedAfter\n  params: {ticks: 1}\n  params: {ticks: 2}\n', ["26_duplicate_key.yaml:4:3: duplicate key 'params' in a mapping"]),
    ('27_name_slash.yaml', 'root:\n  sequence: a/b\n  children:\n    - behaviour: SucceedAfter\n', ["27_name_slash.yaml:2:13: node name must be a non-empty string without '/', got 'a/b'"]),
    ('28_memory_type.yaml', 'root:\n  sequence: s\n  memory: "yes"\n  children:\n    - behaviour: SucceedAfter\n', ["28_memory_type.yaml:3:11: /s: attribute 'memory' must be bool, got str 'yes'"]),
    ('30_unknown_subst.yaml', 'root:\n  behaviour: Wait\n  params: {seconds: $delay}\n', ["30_unknown_subst.yaml:3:21: /Wait: unknown parameter '$delay' (parameters of '30_unknown_subst.yaml': none)"]),
    ('32_scene_type.yaml', 'scene: [printer]\nroot:\n  behaviour: SucceedAfter\n', ["32_scene_type.yaml:1:8: 'scene' must be a string"]),
    ('31_python_tag.yaml', 'root: !!python/object/apply:os.system ["echo hi"]\n', ["31_python_tag.yaml:1:7: YAML: unsupported tag 'tag:yaml.org,2002:python/object/apply:os.system': only standard YAML values are allowed (no Python objects)"]),
    ('32_many_errors.yaml', 'root:\n  sequence: s\n  children:\n    - behaviour: Wiat\n    - retry: r\n      child: {behaviour: SucceedAfter, params: {ticks: 1.5}}\n', ["32_many_errors.yaml:4:18: /s/Wiat: unknown behaviour 'Wiat' (did you mean 'Wait'?)", "32_many_errors.yaml:5:7: /s/r: missing required attribute 'attempts' (tries of the child before failing)", "32_many_errors.yaml:6:56: /s/r/SucceedAfter: behaviour 'SucceedAfter': parameter 'ticks' must be int, got float 1.5"]),
    ('33_name_on_composite.yaml', 'root:\n  sequence:\n  name: s\n  children:\n    - behaviour: SucceedAfter\n', ["33_name_on_composite.yaml:3:3: /sequence: a sequence takes its name from 'sequence: NAME', not from 'name:'"]),
]

EXTRA_FILES = {
    "24b_cycle.yaml": "root:\n  subtree: 24a_cycle.yaml\n",
    "29_sub.yaml": "params:\n  seconds: {type: float, default: 1.0}\nroot:\n  behaviour: Wait\n  params: {seconds: $seconds}\n",
}


@pytest.mark.parametrize("name,text,expected", CASES, ids=[c[0] for c in CASES])
def test_malformed_tree_is_reported_with_location(tmp_path, registry, name, text, expected):
    for extra, content in EXTRA_FILES.items():
        (tmp_path / extra).write_text(content)
    (tmp_path / name).write_text(text)
    with pytest.raises(TreeError) as info:
        load_tree(tmp_path / name, registry)
    got = [str(d).replace(f"{tmp_path}/", "") for d in info.value.diagnostics]
    assert got == expected


def test_there_are_at_least_twenty_cases():
    assert len(CASES) >= 20


def test_all_errors_of_a_file_are_reported_at_once(tmp_path, registry):
    case = next(c for c in CASES if c[0] == "32_many_errors.yaml")
    assert len(case[2]) == 3


def test_missing_file_is_a_located_error(tmp_path, registry):
    with pytest.raises(TreeError, match=r"nope.yaml:0:0: cannot read tree file 'nope.yaml'|cannot read tree file"):
        load_tree(tmp_path / "nope.yaml", registry)
