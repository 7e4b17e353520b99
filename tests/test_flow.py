"""Picks that flow: the gripper acts while the arm moves, the release over the bin, the grasp in its nearer turn."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from behaviours import default_registry
from behaviours.cell import nearer_turn
from bt_grasp.geometry import pose
from bt_grasp.grasping import GraspSet
from bt_grasp.motion import plan_joint_motion
from bt_grasp.tree import Runner, load_tree
from bt_grasp.tree.errors import TreeError
from hal.interfaces import GripperStatus, MotionStatus
from hal.sim.cell import make_sim_cell
from hal.sim.scripted import reference_grasp
from hal.sim.world import TIME_STEP

TREES = Path(__file__).resolve().parent.parent / "trees"


@pytest.fixture
def cell():
    c = make_sim_cell("tabletop", seed=3, target="vase")
    yield c
    c.close()


def _tree(tmp_path: Path, body: str, name: str = "t.yaml") -> Path:
    path = tmp_path / name
    path.write_text(body)
    return path


def test_the_simulated_cell_moves_the_arm_and_the_fingers_at_once(cell):
    q0 = cell.arm.joint_positions()
    cell.arm.execute(plan_joint_motion(np.stack([q0, q0 + [0.4, 0.0, 0.0, 0.0, 0.0, 0.4]])))
    cell.gripper.move(0.03, 0.05, 40.0)  # 110 mm at 50 mm/s: about 2.2 s, longer than the motion
    start, widths, both = cell.clock.now(), [cell.gripper.width()], 0
    while cell.arm.status() is MotionStatus.MOVING:
        cell.clock.advance_to(cell.clock.now() + 0.05)
        widths.append(cell.gripper.width())
        both += cell.gripper.status() is GripperStatus.MOVING
    arm_done = cell.clock.now() - start
    assert both >= 5 and widths[-1] < widths[0] - 0.02  # the fingers closed a good way while the arm moved
    while cell.gripper.status() is GripperStatus.MOVING:
        cell.clock.advance_to(cell.clock.now() + 0.05)
    assert cell.gripper.status() is GripperStatus.ARRIVED and abs(cell.gripper.width() - 0.03) < 0.002
    assert cell.clock.now() - start < arm_done + 2.3  # together, not one after the other
    assert cell.arm.status() is MotionStatus.SUCCEEDED


def test_a_grip_not_waited_for_succeeds_at_once_and_await_gripper_waits_for_the_fingers(tmp_path, cell):
    path = _tree(tmp_path, """
root:
  sequence: s
  children:
    - behaviour: Grip
      name: start_closing
      params: {action: open, width: 0.04, speed: 0.05, wait: false}
    - behaviour: MoveToJoints
      params: {pose: home}
    - behaviour: AwaitGripper
""")
    ticks = []
    tree = load_tree(path, default_registry())
    result = Runner(tree, cell.clock, tick_rate=25, max_time=10, seed=0, setup_kwargs={"cell": cell},
                    listeners=[lambda e: ticks.append(e) if e["event"] == "tick" else None]).run()
    assert result.status == "SUCCESS", result.message
    first = {node: status for node, status, _ in ticks[0]["status"]}
    assert first["/s/start_closing"] == "SUCCESS" and first["/s/MoveToJoints"] == "RUNNING"  # the arm starts in the same tick
    waited = [e["time"] for e in ticks for node, status, _ in e["status"] if node == "/s/AwaitGripper" and status == "RUNNING"]
    assert waited  # the 100 mm at 50 mm/s outlast the move home
    assert abs(cell.gripper.width() - 0.04) < 0.0035 and cell.gripper.status() is GripperStatus.ARRIVED


def test_a_close_must_be_waited_for_and_then_observe_needs_a_joint_path(tmp_path):
    bad = _tree(tmp_path, """
blackboard:
  target: vase
root:
  sequence: s
  children:
    - behaviour: Grip
      params: {action: close, wait: false}
    - behaviour: MoveToBin
      params: {path: line, then: observe}
    - behaviour: MoveToBin
      name: bad_via
      params: {via: [0.1, 0.2]}
    - behaviour: MoveToBin
      name: line_lift
      params: {path: line, lift: 0.2}
    - behaviour: Grip
      name: open_at_arrival
      params: {action: open, at_arrival: true}
    - behaviour: Grip
      name: ahead_alone
      params: {action: close, ahead: 0.1}
""")
    with pytest.raises(TreeError) as info:
        load_tree(bad, default_registry())
    text = str(info.value)
    assert "t.yaml:7:" in text and "a close must be waited for" in text
    assert "t.yaml:9:" in text and "they need path: joint" in text
    assert "t.yaml:11:" in text and "three finite offsets" in text
    assert "t.yaml:14:" in text and "via, lift, turn and then: observe blend joint motions" in text
    assert "t.yaml:17:" in text and "at_arrival is for a close" in text
    assert "t.yaml:20:" in text and "ahead times a close at_arrival" in text


def test_a_lift_without_a_chosen_grasp_is_a_motion_aborted_naming_it(tmp_path, cell):
    path = _tree(tmp_path, """
blackboard:
  target: vase
root:
  behaviour: MoveToBin
  params: {lift: 0.2}
""")
    result = Runner(load_tree(path, default_registry()), cell.clock, tick_rate=25, max_time=5, seed=0, setup_kwargs={"cell": cell}).run()
    assert result.error.value == "motion_aborted" and "a lift needs the chosen grasp" in result.message


def test_the_nearer_turn_is_the_same_grasp_reached_with_at_most_a_quarter_turn_of_the_wrist():
    rng = np.random.default_rng(4)
    angles = rng.uniform(-np.pi, np.pi, 50)
    down = np.diag([1.0, -1.0, -1.0])  # approach straight down
    poses = np.stack([pose(down @ np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]), (0.5, 0.0, 0.05))
                      for a in angles])
    grasps = GraspSet(poses, np.full(50, 0.05), np.linspace(1, 0, 50), "test")
    T_tcp = pose(down, (0.5, 0.0, 0.3))
    turned = nearer_turn(grasps, T_tcp)
    np.testing.assert_allclose(turned.poses[:, :3, 2], poses[:, :3, 2])  # the same approach, at the same point
    np.testing.assert_allclose(turned.poses[:, :3, 3], poses[:, :3, 3])
    same_line = np.abs(np.einsum("ni,ni->n", turned.poses[:, :3, 0], poses[:, :3, 0]))
    np.testing.assert_allclose(same_line, 1.0)  # the closing direction on the same line
    assert np.all(turned.poses[:, :3, 0] @ T_tcp[:3, 0] >= 0.0)  # never more than a quarter turn from the hand's
    assert np.array_equal(turned.widths, grasps.widths) and np.array_equal(turned.scores, grasps.scores)
    for T in turned.poses:
        assert np.linalg.det(T[:3, :3]) == pytest.approx(1.0)


def test_release_over_the_bin_lets_go_on_the_way_and_the_object_lands_in_its_bin(tmp_path, cell):
    T, width = reference_grasp(cell, "vase")
    path = _tree(tmp_path, """
blackboard:
  target: vase
root:
  sequence: s
  children:
    - behaviour: ApproachGrasp
      params: {tight: true}
    - behaviour: Grip
      name: close
      params: {action: close, speed: 0.25}
    - behaviour: Retreat
      name: lift
      params: {dz: 0.2, tight: true}
    - parallel: carry
      children:
        - behaviour: MoveToBin
          params: {then: observe}
        - behaviour: ReleaseOverBin
    - behaviour: AwaitGripper
""")
    from bt_grasp.grasping import PlannedGrasp
    from hal.sim.scripted import move_joints

    q_grasp = cell.kinematics.ik(T, q_ref=cell.arm.joint_positions()).best()[0]
    q_pre = cell.kinematics.ik(T @ pose(t=(0.0, 0.0, -0.1)), q_ref=q_grasp).best()[0]
    cell.gripper.move(min(width + 0.04, 0.14), 0.25, 40.0)
    assert move_joints(cell, q_pre) is MotionStatus.SUCCEEDED
    ticks = []
    tree = load_tree(path, default_registry(), blackboard={"grasp": PlannedGrasp(T, width, q_pre, q_grasp, 0.1, min(width + 0.04, 0.14))})
    result = Runner(tree, cell.clock, tick_rate=25, max_time=20, seed=0, setup_kwargs={"cell": cell},
                    listeners=[lambda e: ticks.append(e) if e["event"] == "tick" else None]).run()
    assert result.status == "SUCCESS", result.message
    let_go = next(e for e in ticks for node, status, _ in e["status"] if node == "/s/carry/ReleaseOverBin" and status == "SUCCESS")
    arrived = next(e for e in ticks for node, status, _ in e["status"] if node == "/s/carry/MoveToBin" and status == "SUCCESS")
    assert let_go["time"] < arrived["time"] - 0.3  # the fingers opened while the arm was on its way back to observe
    feedback = next(fb for node, status, fb in let_go["status"] if node == "/s/carry/ReleaseOverBin")
    assert float(feedback.split(" at ")[1].split(" m/s")[0]) <= 0.1  # only a slow hand lets go
    assert cell.ground_truth.in_bin("vase", "vase")
    np.testing.assert_allclose(cell.arm.joint_positions(), cell.observe_joints, atol=2e-3)  # no stop left to make: it is back to look


def test_a_via_point_is_passed_on_the_way_to_the_bin_without_stopping(tmp_path, cell):
    path = _tree(tmp_path, """
blackboard:
  target: vase
root:
  behaviour: MoveToBin
  params: {via: [0.0, 0.1, 0.1]}
""")
    q0 = cell.arm.joint_positions()
    samples = []
    cell.world.controllers.append(lambda t: samples.append(cell.arm.joint_positions()))
    result = Runner(load_tree(path, default_registry()), cell.clock, tick_rate=25, max_time=10, seed=0, setup_kwargs={"cell": cell}).run()
    assert result.status == "SUCCESS", result.message
    via = cell.kinematics.fk(q0)[:3, 3] + [0.0, 0.1, 0.1]
    tcp = cell.kinematics.fk(np.array(samples))[:, :3, 3]
    nearest = int(np.argmin(np.linalg.norm(tcp - via, axis=1)))
    assert np.linalg.norm(tcp[nearest] - via) < 0.005  # it passes the via point (as the simulated arm tracks it)
    speed = np.linalg.norm(np.diff(tcp, axis=0), axis=1) / TIME_STEP  # one sample per physics step
    assert speed[nearest - 1] > 0.1  # moving, not at rest there
    drop = cell.bins.bin_for("vase").T_base_drop[:3, 3] + [0.0, 0.0, 0.05]
    assert np.linalg.norm(tcp[-1] - drop) < 0.003


def test_the_move_to_the_pregrasp_is_checked_with_the_fingers_as_wide_as_they_are_opening_to(tmp_path, cell):
    from bt_grasp.grasping import PlannedGrasp
    from bt_grasp.tree import Blackboard

    path = _tree(tmp_path, """
root:
  behaviour: MoveToPregrasp
""")
    tree = load_tree(path, default_registry(), blackboard={"grasp": None})
    leaf = next(node for node in tree.objects if type(node).__name__ == "MoveToPregrasp")
    q = cell.arm.joint_positions()
    blackboard = Blackboard()
    blackboard.set("/grasp", PlannedGrasp(np.eye(4), 0.05, q, q, 0.1, 0.12))
    leaf.setup(blackboard=blackboard, cell=cell)
    assert leaf.opening(0.06) == 0.12 and leaf.opening(0.14) == 0.14  # opening still, or already wider


@pytest.mark.parametrize("release_speed, dropped_at_rest", [(0.1, False), (0.0, True)])
def test_the_flowing_execution_drops_the_object_in_its_bin_and_ends_at_observe(tmp_path, cell, release_speed, dropped_at_rest):
    from bt_grasp.grasping import PlannedGrasp

    T, width = reference_grasp(cell, "vase")
    q_grasp = cell.kinematics.ik(T, q_ref=cell.arm.joint_positions()).best()[0]
    q_pre = cell.kinematics.ik(T @ pose(t=(0.0, 0.0, -0.1)), q_ref=q_grasp).best()[0]
    path = _tree(tmp_path, f"""
blackboard:
  target: vase
root:
  subtree: {TREES / "subtrees" / "grasp_and_bin_flow.yaml"}
  name: take
  params: {{release_speed: {release_speed}}}
""")
    tree = load_tree(path, default_registry(), blackboard={"grasp": PlannedGrasp(T, width, q_pre, q_grasp, 0.1, min(width + 0.04, 0.14))})
    done = set()

    def succeeded(event: dict) -> None:
        if event["event"] == "tick":
            done.update(node for node, status, _ in event["status"] if status == "SUCCESS")

    result = Runner(tree, cell.clock, tick_rate=25, max_time=30, seed=0, setup_kwargs={"cell": cell}, listeners=[succeeded]).run()
    assert result.status == "SUCCESS", result.message
    assert cell.ground_truth.in_bin("vase", "vase")
    np.testing.assert_allclose(cell.arm.joint_positions(), cell.observe_joints, atol=2e-3)
    # a hand never slow enough over the bin: to it, stop, open, back
    assert ("/take/grasp_and_carry/carry/drop_at_rest/transport/to_bin" in done) == dropped_at_rest


@pytest.mark.parametrize("speed, aborted", [(0.03, True), (0.25, False)])
def test_a_flowing_approach_stops_where_the_fingers_are_not_yet_open_as_it_comes_onto_the_line(tmp_path, cell, speed, aborted):
    from bt_grasp.grasping import PlannedGrasp
    from hal.sim.scripted import move_joints

    T, width = reference_grasp(cell, "vase")
    q_grasp = cell.kinematics.ik(T, q_ref=cell.arm.joint_positions()).best()[0]
    q_pre = cell.kinematics.ik(T @ pose(t=(0.0, 0.0, -0.1)), q_ref=q_grasp).best()[0]
    cell.gripper.move(0.0, 0.25, 40.0)  # closed, as after a pick
    assert move_joints(cell, cell.arm.joint_positions()) is MotionStatus.SUCCEEDED
    while cell.gripper.status() is GripperStatus.MOVING:
        cell.clock.advance_to(cell.clock.now() + 0.05)
    path = _tree(tmp_path, f"""
root:
  sequence: s
  children:
    - behaviour: Grip
      params: {{action: pre_grasp, speed: {speed}, wait: false}}
    - behaviour: ApproachGrasp
      params: {{tight: true, via_pregrasp: true}}
""")
    opening = min(width + 0.04, 0.14)
    tree = load_tree(path, default_registry(), blackboard={"grasp": PlannedGrasp(T, width, q_pre, q_grasp, 0.1, opening)})
    result = Runner(tree, cell.clock, tick_rate=25, max_time=20, seed=0, setup_kwargs={"cell": cell}).run()
    if aborted:  # 30 mm/s: the fingers are a good way short of the opening when the hand reaches the pre-grasp
        assert result.error.value == "motion_aborted" and "not opening in time" in result.message and "before the hand was due" in result.message
        assert cell.arm.status() is not MotionStatus.MOVING
        assert np.linalg.norm(cell.kinematics.fk(cell.arm.joint_positions())[:3, 3] - T[:3, 3]) > 0.07  # stopped near the pre-grasp
    else:
        assert result.status == "SUCCESS", result.message
        assert cell.gripper.width() >= opening - 0.002


def test_release_over_the_bin_reports_a_lost_object_as_a_slip(tmp_path, cell):
    path = _tree(tmp_path, """
blackboard:
  target: vase
root:
  behaviour: ReleaseOverBin
""")
    result = Runner(load_tree(path, default_registry()), cell.clock, tick_rate=25, max_time=5, seed=0, setup_kwargs={"cell": cell}).run()
    assert result.error.value == "slip" and "gone before the bin" in result.message


def test_the_flow_trees_load_and_use_the_flowing_leaves():
    registry = default_registry()
    for name in ("pick_tabletop_flow.yaml", "pick_tabletop_6dof_flow.yaml", "pick_printer_flow.yaml"):
        tree = load_tree(TREES / name, registry)
        kinds = {n.type for n in tree.nodes if n.kind == "behaviour"}
        assert {"AwaitGripper", "ReleaseOverBin"} <= kinds


def test_the_lift_is_checked_without_the_held_box_and_the_rest_of_the_carry_with_it(tmp_path, cell):
    from bt_grasp.collision import HeldObject
    from bt_grasp.motion import PlanningError, cartesian_joint_path, plan_line_into_blended

    path = _tree(tmp_path, """
blackboard:
  target: vase
root:
  behaviour: MoveToBin
""")
    leaf = next(node for node in load_tree(path, default_registry()).objects if type(node).__name__ == "MoveToBin")
    leaf.setup(cell=cell)
    q = cell.arm.joint_positions()
    T_low = cell.kinematics.fk(q)
    T_low[2, 3] = 0.06  # a grasp low over the table, the TCP facing down
    q_low = cell.kinematics.ik(T_low, q_ref=q).best()[0]
    T_top = T_low.copy()
    T_top[2, 3] += 0.2
    line = cartesian_joint_path(cell.kinematics, q_low, T_top)
    trajectory = plan_line_into_blended(line, q[None])
    rising = int(np.argmin(np.abs(trajectory.positions - line[-1]).max(axis=1)))
    held = HeldObject((0.05, 0.05, 0.2), pose(t=(0.0, 0.0, 0.05)), 100)  # 15 cm below the fingertips at the grasp: in the table
    leaf._planned(lambda: (trajectory, "", rising), 0.14, held)  # rising from where it rested: its box left out until the top
    with pytest.raises(PlanningError, match=r"held object would hit table 0\.2\d s"):  # still in it after the start's escape
        leaf._planned(lambda: (trajectory, ""), 0.14, held)
