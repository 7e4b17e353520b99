"""The clearing loop (repeat_until, VGN's end rule) and the choice of the next object (bt_grasp.planning.clutter)."""

from __future__ import annotations

import numpy as np
import pytest

from behaviours import default_registry
from bt_grasp.clock import SimulatedClock
from bt_grasp.errors import PlanningFailed
from bt_grasp.planning.clutter import SeenObject, choose_next, failed_before, on_bins, on_table
from bt_grasp.tree import Runner, TreeError, load_tree
from bt_grasp.tree.decorators import RepeatUntil


def loop_tree(tmp_path, statuses, extra=""):
    path = tmp_path / "loop.yaml"
    path.write_text(f"""
root:
  repeat_until: picks
  key: table_clear
  value: true
  {extra}
  child:
    behaviour: StatusScript
    name: pick
    params: {{statuses: {statuses}, then: FAILURE}}
""")
    return load_tree(str(path), default_registry())


def run(tree):
    result = Runner(tree, SimulatedClock(), tick_rate=10.0, max_time=60.0).run()
    loop = next(o for o in tree.objects if isinstance(o, RepeatUntil))
    return result, loop


def test_two_failures_in_a_row_end_the_round(tmp_path):
    result, loop = run(loop_tree(tmp_path, "[SUCCESS, FAILURE, SUCCESS, FAILURE, FAILURE, SUCCESS]"))
    assert result.status == "FAILURE"
    assert loop.history == ["success", "failed", "success", "failed", "failed"]  # the sixth run never starts
    assert (loop.runs, loop.successes, loop.failures_in_a_row) == (5, 2, 2)


def test_a_success_between_failures_resets_the_count_and_max_failures_is_a_parameter(tmp_path):
    result, loop = run(loop_tree(tmp_path, "[FAILURE, SUCCESS, FAILURE, FAILURE, SUCCESS, FAILURE, FAILURE, FAILURE]", "max_failures: 3"))
    assert result.status == "FAILURE"
    assert loop.history == ["failed", "success", "failed", "failed", "success", "failed", "failed", "failed"]


def test_the_condition_ends_the_loop_with_success_before_and_between_runs(tmp_path):
    tree = loop_tree(tmp_path, "[SUCCESS]")
    tree.blackboard["/table_clear"] = True
    result = Runner(tree, SimulatedClock(), tick_rate=10.0, max_time=5.0).run()
    loop = next(o for o in tree.objects if isinstance(o, RepeatUntil))
    assert result.status == "SUCCESS" and loop.history == []  # a clear table: no run at all

    path = tmp_path / "clear.yaml"  # the third run finds the table clear
    path.write_text("""
root:
  repeat_until: picks
  key: table_clear
  value: true
  child:
    sequence: pick
    children:
      - behaviour: StatusScript
        name: left
        params: {statuses: [SUCCESS, SUCCESS, FAILURE], then: FAILURE}
      - behaviour: WriteBlackboard
        params: {key: table_clear, value: true}
""")
    tree = load_tree(str(path), default_registry())
    result, loop = run(tree)
    assert result.status == "SUCCESS"
    assert loop.history == ["success"]


def test_a_give_up_code_ends_the_loop_at_once(tmp_path):
    path = tmp_path / "stop.yaml"
    path.write_text("""
root:
  repeat_until: picks
  key: table_clear
  value: true
  max_failures: 5
  give_up_on: [failed]
  child:
    behaviour: Fail
""")
    result, loop = run(load_tree(str(path), default_registry()))
    assert result.status == "FAILURE" and loop.history == ["failed"]


@pytest.mark.parametrize("attrs, message", [
    ("max_failures: 0", "max_failures"),
    ("op: is_set\n  value: 1", "takes no 'value'"),
    ("give_up_on: [no_such_code]", "give_up_on"),
])
def test_bad_loop_attributes_are_errors_at_their_line(tmp_path, attrs, message):
    path = tmp_path / "bad.yaml"
    path.write_text(f"root:\n  repeat_until: picks\n  key: table_clear\n  {attrs}\n  child:\n    behaviour: Fail\n")
    with pytest.raises(TreeError, match=message) as err:
        load_tree(str(path), default_registry())
    assert "bad.yaml:" in str(err.value)


def test_the_shipped_clearing_trees_load_with_each_order():
    for tree in ("trees/clear_table.yaml", "trees/clear_table_planar.yaml"):
        for params in ({}, {"order": "graspable"}, {"order": "listed", "classes": ["vase", "nozzle"]}):
            loaded = load_tree(tree, default_registry(), params=params)
            assert any(n.kind == "repeat_until" for n in loaded.nodes)
    with pytest.raises(TreeError, match="'listed' needs 'classes'"):
        load_tree("trees/clear_table.yaml", default_registry(), params={"order": "listed"})


def seen(index, cls, top, x=0.5, y=0.0, score=0.9):
    return SeenObject(index, cls, score, top, np.array([x, y, top / 2]), 100)


PILE = [seen(0, "vase", 0.10), seen(1, "nozzle", 0.16), seen(2, "part_1", 0.04), seen(3, "gear_box", 0.16, score=0.95)]


def test_topmost_takes_the_highest_point_first_ties_by_the_detectors_score():
    assert choose_next(PILE, "topmost").cls == "gear_box"
    assert choose_next(PILE[:3], "topmost").cls == "nozzle"


def test_graspable_takes_the_best_grasp_score_and_fails_when_none_has_a_grasp():
    assert choose_next(PILE, "graspable", grasp_scores=[0.2, 0.1, 0.7, -np.inf]).cls == "part_1"
    with pytest.raises(PlanningFailed) as err:
        choose_next(PILE, "graspable", grasp_scores=[-np.inf] * 4)
    assert err.value.code.value == "no_grasp"
    with pytest.raises(ValueError, match="one grasp score per object"):
        choose_next(PILE, "graspable", grasp_scores=[0.5])


def test_listed_takes_the_first_class_of_the_list_present():
    assert choose_next(PILE, "listed", classes=["bar_clamp", "part_1", "vase"]).cls == "part_1"
    with pytest.raises(PlanningFailed) as err:
        choose_next(PILE, "listed", classes=["bar_clamp"])
    assert err.value.code.value == "detection_miss"
    with pytest.raises(ValueError, match="needs the classes"):
        choose_next(PILE, "listed")


def test_what_is_on_the_table_leaves_out_the_bins_the_outside_and_other_classes():
    objects = [*PILE, seen(4, "vase", 0.05, y=-0.42), seen(5, "nozzle", 0.05, x=1.2)]
    in_a_bin = lambda p: p[1] < -0.3  # noqa: E731
    assert [o.index for o in on_table(objects, in_a_bin)] == [0, 1, 2, 3, 5]
    assert [o.index for o in on_table(objects, in_a_bin, workspace=(0.3, -0.2, 0.7, 0.2))] == [0, 1, 2, 3]
    assert [o.index for o in on_table(objects, in_a_bin, classes=("nozzle",))] == [1, 5]
    with pytest.raises(PlanningFailed):
        choose_next([], "topmost")


def test_a_detection_lying_on_the_bins_walls_is_not_on_the_table():
    from hal.interfaces import Bin, Footprint

    bins = [Bin("vase", ("vase",), np.eye(4), Footprint((0.4, -0.42), (0.17, 0.17)), 0.06)]
    # a row of bin walls seen as one object: the bin's near wall (y = -0.335 +- 0.01) and its top; one table point
    wall = np.array([[0.35, -0.332, 0.06], [0.45, -0.328, 0.03], [0.40, -0.342, 0.055], [0.40, -0.30, 0.0]])
    assert on_bins(wall, bins).tolist() == [True, True, True, False]
    assert not on_bins(wall, bins, margin=0.0)[:2].any()  # the wall's outer half lies outside the inside: the margin takes it in
    assert not on_bins(np.array([[0.4, -0.42, 0.2]]), bins).any()  # far above the rim: the arm carrying it, not the bin's
    objects = [seen(0, "vase", 0.10), SeenObject(1, "part_1", 0.9, 0.063, np.array([0.46, -0.334, 0.037]), 11000, bin_share=0.75)]
    assert [o.index for o in on_table(objects, lambda p: False)] == [0]


def test_an_object_an_earlier_pick_failed_on_comes_after_the_others():
    moved = [seen(i, o.cls, o.top, x=0.3 + 0.1 * i, score=o.score) for i, o in enumerate(PILE)]  # 10 cm apart
    failed_at = moved[3].centre + [0.01, -0.01, 0.0]  # gear_box, the topmost, is still (about) where the last pick aimed
    assert failed_before(moved[3], [failed_at]) == 1 and failed_before(moved[2], [failed_at]) == 0
    assert choose_next(moved, "topmost").cls == "gear_box"
    assert choose_next(moved, "topmost", aims=[moved[3].centre]).cls == "nozzle"
    assert choose_next(moved, "topmost", aims=[moved[3].centre, moved[1].centre]).cls == "vase"
    assert choose_next(moved, "graspable", grasp_scores=[0.2, 0.1, 0.7, 0.9], aims=[moved[3].centre]).cls == "part_1"
    assert choose_next(moved, "graspable", grasp_scores=[-np.inf, 0.1, -np.inf, -np.inf], aims=[moved[1].centre]).cls == "nozzle"
    assert choose_next(moved, "listed", classes=["part_1", "vase"], aims=[moved[2].centre]).cls == "part_1"  # the list's order first
    assert choose_next(moved[3:], "topmost", aims=[moved[3].centre]).cls == "gear_box"  # nothing else left: tried again


def test_what_stands_on_the_table_where_no_detection_is_is_an_unknown_object_taken_after_the_detected_ones():
    from types import SimpleNamespace

    from bt_grasp.collision import Obstacle
    from bt_grasp.geometry import pose, rot_x
    from bt_grasp.perception import frame_cloud
    from bt_grasp.planning.clutter import UNKNOWN_CLASS, unexplained
    from hal.interfaces import Bin, Footprint

    K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
    depth = np.full((480, 640), 0.6, np.float32)  # the table top at z = 0, seen straight down from 60 cm
    frame = SimpleNamespace(depth=depth, intrinsics=SimpleNamespace(matrix=K), T_base_cam=pose(rot_x(np.pi), (0.5, 0.0, 0.6)))

    def block(rows, cols, z):  # something z metres tall seen in those pixels; its centre, base frame
        depth[rows, cols] = 0.6 - z
        mask = np.zeros(depth.shape, bool)
        mask[rows, cols] = True
        return mask, frame_cloud(frame, mask=mask).mean(axis=0)

    part, _ = block(slice(100, 140), slice(300, 340), 0.05)  # 40 x 40 px
    detected, _ = block(slice(300, 340), slice(100, 140), 0.04)
    block(slice(400, 404), slice(400, 404), 0.05)  # 16 px of something: noise
    _, in_bin = block(slice(200, 230), slice(500, 530), 0.03)  # an object put away
    post_top, at_post = block(slice(20, 50), slice(20, 50), 0.15)  # the top of a known obstacle
    covered = np.zeros(depth.shape, bool)
    covered[298:342, 98:142] = True  # the detection's mask, a little larger than what it saw
    bins = [Bin("vase", ("vase",), np.eye(4), Footprint(tuple(in_bin[:2]), (0.1, 0.1)), 0.06)]
    post = Obstacle("post", (0.1, 0.1, 0.32), pose(t=(at_post[0], at_post[1], 0.0)))  # up to 16 cm
    on_a_bin = lambda p: on_bins(p, bins)  # noqa: E731

    regions = unexplained(frame, [covered], on_a_bin, [post])
    assert len(regions) == 1 and (regions[0] == part).all()
    assert [int(r.sum()) for r in unexplained(frame, [covered], on_a_bin)] == [1600, 900]  # without the post, its top too
    assert unexplained(frame, [covered, part], on_a_bin, [post]) == []
    assert len(unexplained(frame, [covered], on_a_bin, [post], min_pixels=10)) == 2  # the speck, once regions may be that small
    assert unexplained(frame, [covered], on_a_bin, [post], height=0.06) == []  # nothing else is 6 cm tall
    assert len(unexplained(frame, [], on_a_bin, [post])) == 2  # the detected one too, without its mask
    # what no detection explains is taken after every detected object, whatever the order says
    objects = [SeenObject(0, UNKNOWN_CLASS, 0.0, 0.3, np.array([0.5, 0.0, 0.1]), 500), *PILE[:2]]
    assert choose_next(objects, "topmost").cls == "nozzle"
    assert choose_next(objects, "graspable", grasp_scores=[0.9, 0.1, 0.2]).cls == "nozzle"
    assert choose_next(objects[:1], "topmost").cls == UNKNOWN_CLASS


def test_a_retreat_in_the_tcp_frame_only_backs_out(tmp_path):
    path = tmp_path / "forward.yaml"
    path.write_text("root:\n  behaviour: Retreat\n  params: {frame: tcp, dz: 0.1}\n")
    with pytest.raises(TreeError, match="backs out along the approach: dz must be 0 or less"):
        load_tree(str(path), default_registry())
    path.write_text("root:\n  behaviour: Retreat\n  params: {frame: tcp, dz: -0.1}\n")
    assert load_tree(str(path), default_registry()).nodes
