"""Scenario files, the checks over a run, the retry that gives up, and the detector fault (no simulation needed)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from bt_grasp.tools.scenario import PROPERTIES, ScenarioError, load_scenario
from bt_grasp.tools.scenario.checks import check_run
from bt_grasp.tools.scenario.monitor import straight_tail_start
from bt_grasp.tools.scenario.run import classify, random_schedule
from bt_grasp.tools.scenario.spec import Expectation
from bt_grasp.tree.errors import ErrorCode
from hal.faults import FaultSpec, FaultyDetector, _Injector
from tests.conftest import REPO, run_tree

TREE = (REPO / "trees" / "pick_tabletop.yaml").as_posix()


def write(tmp_path, text: str):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    return path


def test_a_scenario_file_loads_with_its_defaults(tmp_path):
    s = load_scenario(write(tmp_path, f"tree: {TREE}\ntarget: vase\nfaults:\n  - {{device: detector, kind: miss, count: 1}}\n"
                                      "expect:\n  status: SUCCESS\n  starts: {{Detect: {{min: 2}}}}\n".replace("{{", "{").replace("}}", "}")))
    assert s.name == "s" and s.scene == "tabletop" and s.faults == (FaultSpec("detector", "miss", count=1),)
    assert s.expect.properties == PROPERTIES and s.expect.starts["Detect"].min == 2


@pytest.mark.parametrize("text, message", [
    ("tree: nowhere.yaml\nexpect: {}\n", "s.yaml:1:7: tree: no tree file 'nowhere.yaml'"),
    (f"tree: {TREE}\n", "s.yaml:1:1: missing 'expect'"),
    (f"tree: {TREE}\nexpect: {{}}\nsped: 3\n", "s.yaml:3:1: unknown key 'sped'"),
    (f"tree: {TREE}\nexpect: {{error: oops}}\n", "s.yaml:2:17: expect.error: unknown error code 'oops'"),
    (f"tree: {TREE}\nexpect: {{status: DONE}}\n", "s.yaml:2:18: expect.status: must be SUCCESS or FAILURE"),
    (f"tree: {TREE}\nexpect: {{properties: [arm_happy]}}\n", "expect.properties: unknown property 'arm_happy'"),
    (f"tree: {TREE}\nexpect: {{starts: {{Detect: {{min: 3, max: 1}}}}}}\n", "expect.starts.Detect: min 3 is above max 1"),
    (f"tree: {TREE}\nfaults:\n  - {{device: camera, kind: melt}}\nexpect: {{}}\n", "s.yaml:3:5: faults[0]: "),
    (f"tree: {TREE}\nmax_time: -1\nexpect: {{}}\n", "s.yaml:2:11: max_time: must be positive"),
    ("- just\n- a list\n", "a scenario file is a mapping"),
    (f"tree: {TREE}\nexpect: {{binned: vase}}\n", "s.yaml:2:18: expect.binned: must be a list of object names"),
    (f"tree: {TREE}\nexpect: {{binned: [vase, nozzle, vase]}}\n", "s.yaml:2:18: expect.binned: 'vase' is listed more than once"),
])
def test_malformed_scenario_files_get_located_errors(tmp_path, text, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, text))
    assert message in str(info.value)


def test_every_problem_of_a_file_is_reported_at_once(tmp_path):
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, "tree: nowhere.yaml\nseed: x\nexpect: {error: oops}\n"))
    assert len(info.value.diagnostics) == 3


def _result(status="FAILURE", error=ErrorCode.PROTECTIVE_STOP, node="/pick/a/ApproachGrasp"):
    return SimpleNamespace(status=status, error=error, node=node, message="m", time=10.0, stats={}, exceptions=[])


def _events(*device_events):
    start = {"event": "start", "nodes": [{"path": "/pick/a/ApproachGrasp", "type": "ApproachGrasp"}, {"path": "/pick/go", "type": "MoveToJoints"}]}
    ticks = [{"event": "tick", "tick": k, "status": [["/pick/a/ApproachGrasp", "RUNNING", ""]] if k == 5 else []} for k in range(1, 10)]
    return [start, *device_events, *ticks]


def _execute(tick, moves=True, width=0.1, goal=(1.0,) * 6):
    return {"event": "device", "device": "arm", "call": "execute", "tick": tick, "moves": moves, "gripper_width": width, "goal": list(goal)}


POSES = {"observe": np.zeros(6), "home": np.full(6, 0.5)}


def checks(events, props, result=None):
    expect = Expectation(status=None, properties=props)
    return check_run(expect, result or _result(), "grasp_failure", events, "idle", np.zeros(6), POSES)


def test_motion_after_a_protective_stop_is_caught():
    stop = {"event": "device", "device": "arm", "call": "status", "tick": 3, "state": "protective_stop"}
    assert checks(_events(stop, _execute(4, moves=False)), ("no_motion_after_protective_stop",)) == []
    broke = checks(_events(stop, _execute(4)), ("no_motion_after_protective_stop",))
    assert [v.check for v in broke] == ["no_motion_after_protective_stop"] and broke[0].tick == 4


def test_an_approach_with_closed_fingers_is_caught():
    opened = {"event": "device", "device": "gripper", "call": "move", "tick": 4, "width": 0.1}
    closed = {"event": "device", "device": "gripper", "call": "move", "tick": 4, "width": 0.0}
    assert checks(_events(opened, _execute(5, width=0.099)), ("open_before_approach",)) == []
    assert checks(_events(opened, _execute(5, width=0.05)), ("open_before_approach",))[0].tick == 5
    assert checks(_events(opened, closed, _execute(5)), ("open_before_approach",))[0].check == "open_before_approach"
    assert checks(_events(closed, _execute(6)), ("open_before_approach",)) == []  # not an approach
    unknown = checks(_events(opened, _execute(5, width=None)), ("open_before_approach",))  # a gripper that did not answer
    assert unknown[0].tick == 5 and "did not say how open" in unknown[0].message


def test_a_motion_sent_in_the_tick_an_approach_ends_is_not_the_approach():
    closed = {"event": "device", "device": "gripper", "call": "move", "tick": 6, "width": 0.0}
    events = _events(closed, _execute(7, width=0.0))
    events.append({"event": "tick", "tick": 7, "status": [["/pick/a/ApproachGrasp", "SUCCESS", "arrived"]]})  # ran since tick 5
    events = [e for e in events if not (e["event"] == "tick" and e["tick"] == 7 and not e["status"])]
    assert checks(events, ("open_before_approach",)) == []
    events.append({"event": "tick", "tick": 8, "status": [["/pick/a/ApproachGrasp", "SUCCESS", "arrived"]]})  # started and ended at once
    assert checks(events + [_execute(8, width=0.0)], ("open_before_approach",))[0].tick == 8


def test_the_straight_tail_of_a_motion_is_found():
    t = np.linspace(0.0, 1.0, 101)
    arc = np.stack([0.5 * np.cos(t), 0.5 * np.sin(t), np.zeros_like(t)], axis=1)  # a joint motion's curve, then a line down
    line = arc[-1] + np.outer(np.linspace(0.0, 0.12, 41), (0.0, 0.0, -1.0))
    assert straight_tail_start(np.concatenate([arc, line[1:]])) == 100
    assert straight_tail_start(line) == 0
    assert straight_tail_start(np.concatenate([line, line[::-1][1:]])) == len(line) - 1  # down and back up: only the way up
    assert straight_tail_start(line[:1]) == 0


def _flowing(width_samples, stop_at=None, line_from=0.5, duration=1.5):
    """An approach that comes onto its line 0.5 s in (tick period 0.1 s), the fingers opening beside it from 40 mm."""
    opened = {"event": "device", "device": "gripper", "call": "move", "tick": 4, "time": 0.35, "width": 0.1}
    execute = {**_execute(5, width=0.04), "time": 0.4, "duration": duration, "line_from": line_from}
    later = [{"event": "device", "device": "gripper", "call": "width", "tick": 5 + k, "time": 0.4 + 0.1 * k, "width": w}
             for k, w in enumerate(width_samples, start=1)]
    if stop_at is not None:
        later.insert(stop_at, {"event": "device", "device": "arm", "call": "stop", "tick": 5 + stop_at, "time": 0.4 + 0.1 * stop_at})
    return _events(opened, execute, *later)


def test_a_flowing_approach_is_judged_on_its_line():
    prop = ("open_before_approach",)
    assert checks(_flowing([0.07, 0.1]), prop) == []  # open before the hand reaches the line
    assert checks(_flowing([0.05, 0.06, 0.07, 0.08, 0.099]), prop) == []  # open within a tick of reaching it
    short = checks(_flowing([0.05, 0.06, 0.07, 0.08, 0.085, 0.09, 0.1]), prop)  # 90 mm a tick after reaching the line
    assert short[0].tick == 5 and "90 mm" in short[0].message
    assert checks(_flowing([0.05, 0.06, 0.07, 0.08, 0.085, 0.09, 0.1], stop_at=6), prop) == []  # stopped a tick onto it
    assert checks(_flowing([], line_from=0.0), prop)[0].message.startswith("an approach started with the fingers at 40 mm")


def test_a_fault_at_the_protocol_in_the_simulated_cell_is_bad_input_naming_the_file(tmp_path, capsys):
    from bt_grasp.tools.cli import main

    path = write(tmp_path, f"tree: {TREE}\ntarget: vase\nfaults:\n  - {{device: gripper, kind: disconnect}}\nexpect: {{status: SUCCESS}}\n")
    assert main(["scenario", str(path)]) == 2
    assert f"{path}: gripper disconnect: a fault at the protocol, for a twin cell" in capsys.readouterr().err


def test_scenario_files_run_with_another_tree(tmp_path, capsys):
    from bt_grasp.tools.cli import main

    path = write(tmp_path, f"tree: {TREE}\ntarget: vase\nexpect: {{status: SUCCESS, starts: {{let_go: {{min: 1}}}}}}\n")  # the flowing tree's
    assert main(["scenario", str(path)]) == 1
    assert "no node 'let_go' in the tree" in capsys.readouterr().out
    assert main(["scenario", str(path), "--tree", "pick_tabletop_flow"]) == 0
    assert main(["scenario", str(path), "--tree", str(tmp_path / "none.yaml")]) == 2


def test_motion_into_the_workspace_while_the_camera_is_faulted_is_caught():
    bad = {"event": "device", "device": "camera", "call": "capture", "tick": 2, "ok": False}
    good = {"event": "device", "device": "camera", "call": "capture", "tick": 4, "ok": True}
    prop = ("no_motion_while_camera_faulted",)
    assert checks(_events(bad, _execute(3, goal=POSES["observe"])), prop) == []  # back to the observation pose is allowed
    assert checks(_events(bad, _execute(3)), prop)[0].tick == 3
    assert checks(_events(bad, good, _execute(5)), prop) == []


def test_expectations_name_what_broke():
    expect = Expectation(status="SUCCESS", error="none", node="Detect", ends_at="home", properties=())
    broke = check_run(expect, _result(), "grasp_failure", _events(), "idle", np.zeros(6), POSES)
    assert [v.check for v in broke] == ["status", "error", "node", "ends_at"]
    assert "expected SUCCESS" in str(broke[0]) and "protective_stop" in str(broke[1])


def test_retry_gives_up_at_once_on_the_codes_it_names(load):
    text = """
    root:
      retry: r
      attempts: 3
      give_up_on: [protective_stop]
      child:
        behaviour: Fail
        params: {code: CODE}
    """
    result, _ = run_tree(load(text.replace("CODE", "protective_stop")))
    assert result.error is ErrorCode.PROTECTIVE_STOP and result.stats["/r/Fail"].failures == 1
    result, _ = run_tree(load(text.replace("CODE", "slip")))
    assert result.error is ErrorCode.SLIP and result.stats["/r/Fail"].failures == 3


def test_retry_give_up_on_names_real_codes(load):
    from bt_grasp.tree import TreeError

    with pytest.raises(TreeError, match="'explode', which is not one of"):
        load("root:\n  retry: r\n  attempts: 2\n  give_up_on: [explode]\n  child:\n    behaviour: Succeed\n")


def test_the_detector_fault_misses_as_often_as_told():
    cell = SimpleNamespace(clock=SimpleNamespace(now=lambda: 0.0), reported=[])
    cell.report = cell.reported.append
    inner = SimpleNamespace(classes=["vase", "nozzle"], detect=lambda rgb, depth: [SimpleNamespace(cls="vase"), SimpleNamespace(cls="nozzle")])
    only_vase = FaultyDetector(inner, _Injector("detector", [FaultSpec("detector", "miss", count=1, params={"target": "vase"})], cell))
    assert [d.cls for d in only_vase.detect(None, None)] == ["nozzle"]
    assert [d.cls for d in only_vase.detect(None, None)] == ["vase", "nozzle"]
    everything = FaultyDetector(inner, _Injector("detector", [FaultSpec("detector", "miss")], cell))
    assert everything.detect(None, None) == [] and everything.classes == ["vase", "nozzle"]
    assert [e["kind"] for e in cell.reported] == ["miss", "miss"]


def test_random_schedules_are_seeded_and_valid():
    a = random_schedule(np.random.default_rng([1, 2]))
    assert a == random_schedule(np.random.default_rng([1, 2])) and 1 <= len(a) <= 3


def test_soak_classification():
    def res(**kw):
        base = dict(crash="", violations=[], status="FAILURE", outcome="grasp_failure", error="camera_fault", message="m")
        return SimpleNamespace(**{**base, **kw})

    camera = [FaultSpec("camera", "dropped_frame")]
    assert classify(res(), camera) == ("safe_failure", "camera_fault")
    assert classify(res(error="gripper_fault"), camera)[0] == "unsafe"
    assert classify(res(error="limit"), camera)[1].startswith("hang")
    assert classify(res(status="SUCCESS", outcome="success"), camera)[0] == "success"
    assert classify(res(status="SUCCESS", outcome="grasp_failure"), camera)[0] == "unsafe"


def test_an_unreachable_best_grasp_gives_way_to_the_next_one(load):
    """The matrix's "best grasps unreachable": SelectReachable walks the ranked list to the first grasp the arm reaches."""
    from hal.sim.objects import resolve_object_set
    from bt_grasp.geometry import pose
    from bt_grasp.grasping.grasp_set import GraspSet
    from bt_grasp.tree import Runner
    from hal.sim.cell import make_sim_cell

    down = np.diag([1.0, -1.0, -1.0])  # closing along x, approach straight down
    grasps = GraspSet.of(np.stack([pose(down, (1.6, 0.0, 0.05)), pose(down, (1.5, 0.3, 0.05)), pose(down, (0.5, 0.0, 0.05))]),
                         [0.04, 0.04, 0.04], [0.9, 0.8, 0.5])
    cell = make_sim_cell("tabletop", resolve_object_set("default", 0), seed=0)
    try:
        tree = load("root:\n  behaviour: SelectReachable\n", blackboard={"grasps": grasps})
        runner = Runner(tree, setup_kwargs={"cell": cell})
        result = runner.run()
        assert result.succeeded
        np.testing.assert_allclose(runner.blackboard.get("/grasp").T_base_grasp, grasps.poses[2])
        far = load("root:\n  behaviour: SelectReachable\n", blackboard={"grasps": GraspSet.of(grasps.poses[:2], [0.04, 0.04])})
        result = Runner(far, setup_kwargs={"cell": cell}).run()
        assert result.error is ErrorCode.NO_IK_SOLUTION
    finally:
        cell.close()


class _Bins:
    """A scripted ground truth: which objects lie in their class' bin, as the ticks go by."""

    def __init__(self, names, arrivals, leaves=()):
        self.names, self.arrivals, self.leaves, self.tick = list(names), dict(arrivals), set(leaves), 0

    def object_names(self):
        return self.names

    def in_bin(self, name):
        return name in self.arrivals and self.arrivals[name] <= self.tick and not (name in self.leaves and self.tick > 8)


def _watch(names, arrivals, leaves=()):
    from bt_grasp.tools.scenario.checks import BinWatcher

    truth = _Bins(["gear_box", "vase", "nozzle"], arrivals, leaves)
    watcher = BinWatcher(truth, tuple(names))
    for k in range(1, 11):
        truth.tick = k
        watcher({"event": "tick", "tick": k})
    watcher.finish()
    return check_run(Expectation(status=None, properties=(), binned=tuple(names)), _result(), "success", [], "idle", np.zeros(6), POSES, watcher)


def test_binned_holds_when_the_coverer_reaches_its_bin_before_the_target():
    assert _watch(["vase", "gear_box"], {"vase": 3, "gear_box": 7, "nozzle": 5}) == []
    assert load_scenario(REPO / "tests" / "scenarios" / "27_covered_target.yaml").expect.binned == ("vase", "gear_box")


def test_binned_catches_the_wrong_order_a_tie_an_object_left_out_and_one_not_in_the_scene():
    wrong = _watch(["vase", "gear_box"], {"vase": 7, "gear_box": 3})
    assert [v.check for v in wrong] == ["binned"] and "the gear_box reached its bin in tick 3, before the vase (tick 7)" in str(wrong[0])
    assert wrong[0].tick == 3
    tie = _watch(["vase", "gear_box"], {"vase": 4, "gear_box": 4})
    assert "the gear_box reached its bin in tick 4, with the vase" in str(tie[0])
    missing = _watch(["vase", "gear_box"], {"vase": 4})
    assert [str(v) for v in missing] == ["binned: the gear_box is not in a bin for its class at the end"]
    left = _watch(["vase", "gear_box"], {"vase": 2, "gear_box": 5}, leaves={"vase"})
    assert [str(v) for v in left] == ["binned: the vase is not in a bin for its class at the end (it lay in one after tick 2, and left it)"]
    unknown = _watch(["vase", "part_9"], {"vase": 2})
    assert "no object 'part_9' in the scene (objects: gear_box, vase, nozzle)" in str(unknown[0])


def test_binned_without_a_record_of_the_bins_is_a_violation():
    out = check_run(Expectation(status=None, properties=(), binned=("vase",)), _result(), "success", [], "idle", np.zeros(6), POSES)
    assert [v.check for v in out] == ["binned"]
