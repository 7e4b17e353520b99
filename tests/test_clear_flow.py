"""The flowing clearing tree (trees/clear_table_flow.yaml): the look at the lift with the object in the hand masked out,
the next pick decided while the arm carries the current one, the bin straight to the next pre-grasp; and the clutter
bench counting a computation beside a motion once."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from bt_grasp.collision.held import HeldObject, hand_reach, without_held_object
from bt_grasp.geometry import pose
from bt_grasp.tools.bench.clutter import RoundResult, clutter_report, round_time
from bt_grasp.tools.bench.timeline import AttemptClock

TREES = Path(__file__).resolve().parents[1] / "trees"


# ----------------------------------------------------------------------------- the held object out of the frame

@dataclasses.dataclass(frozen=True)
class Frame:
    """The fields of an RGB-D frame the masking reads."""

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: SimpleNamespace
    index: int


def frame_of(depth: np.ndarray) -> Frame:
    K = np.array([[380.0, 0.0, depth.shape[1] / 2], [0.0, 380.0, depth.shape[0] / 2], [0.0, 0.0, 1.0]])
    rgb = np.zeros((*depth.shape, 3), dtype=np.uint8)
    rgb[...] = (140, 107, 77)  # the table
    rgb[depth < 0.5] = (20, 200, 20)  # the object in the hand
    return Frame(rgb, depth, SimpleNamespace(matrix=K), 7)


def test_the_hand_and_the_held_object_are_masked_out_and_the_scene_beyond_kept():
    held = HeldObject((0.10, 0.08, 0.12), pose(t=(0.0, 0.0, 0.04)), 500)  # 12 cm long along the approach, past the pads
    depth = np.full((120, 160), 0.70, dtype=np.float32)  # the table, well beyond the hand
    depth[40:80, 60:100] = 0.31  # the held object, just beyond the fingers
    depth[0:10, 0:10] = 0.0  # no depth
    frame = frame_of(depth)
    masked, count = without_held_object(frame, held)
    assert count == 40 * 40 and masked.index == 7
    assert (masked.depth[40:80, 60:100] == 0).all()  # the object's pixels: no depth now
    assert (masked.rgb[40:80, 60:100] == (140, 107, 77)).all()  # and the colour of what lies behind
    assert (masked.depth[20:30, 20:30] == pytest.approx(0.70))  # the table: as the camera gave it
    assert (depth[40:80, 60:100] == np.float32(0.31)).all()  # the camera's frame itself unchanged
    reach = hand_reach(held, frame.intrinsics.matrix, depth.shape)
    assert 0.31 < reach < 0.5  # the box's far end (TCP 0.23 m out, the box reaching 0.1 m past it, and the margin)
    longer = HeldObject((0.10, 0.08, 0.30), pose(t=(0.0, 0.0, 0.13)), 500)
    assert hand_reach(longer, frame.intrinsics.matrix, depth.shape) > reach + 0.15  # a longer object reaches further


# ----------------------------------------------------------------------------- the bench counts an overlap once

def tick(t: float, status=(), writes=()) -> dict:
    return {"event": "tick", "time": t, "status": list(status), "writes": list(writes)}


def synthetic_round(plan_at: float) -> tuple[AttemptClock, SimpleNamespace, dict]:
    """A carry of 2 s started at t = 0 (its planning 0.01 s), and 0.5 s of grasp planning asked for at ``plan_at``."""
    carry, plan = SimpleNamespace(busy_s=0.0), SimpleNamespace(busy_s=0.0)
    stage_of = {"/carry": "motion", "/plan": "generate"}
    clock = AttemptClock(stage_of, [("/carry", carry), ("/plan", plan)])
    carry.busy_s = 0.01
    if plan_at == 0.0:
        plan.busy_s = 0.5
    clock(tick(0.0, [("/carry", "RUNNING", "moving")]))
    plan.busy_s = 0.5
    clock(tick(0.04, [("/plan", "SUCCESS", "grasp 1 of 9")]))
    clock(tick(2.0, [("/carry", "SUCCESS", "arrived")]))
    recorder = SimpleNamespace(motions=[SimpleNamespace(start=0.0, end=2.0)], gripper=[])
    return clock, recorder, {"/carry": carry, "/plan": plan}


def test_a_computation_beside_a_motion_is_counted_once_in_the_rounds_time():
    clock, recorder, stats = synthetic_round(plan_at=0.04)  # planned at the tick after the carry started: beside it
    spent = round_time(clock, recorder, stats, clock.stage_of)
    assert (spent.computation_s, spent.motion_s, spent.hidden_s) == (pytest.approx(0.51), pytest.approx(2.0), pytest.approx(0.5))
    assert spent.total_s == pytest.approx(2.01)  # the carry and its own planning; the grasp planning ran under it
    clock, recorder, stats = synthetic_round(plan_at=0.0)  # asked for in the carry's own tick: before the arm moved
    before = round_time(clock, recorder, stats, clock.stage_of)
    assert before.hidden_s == pytest.approx(0.0) and before.total_s == pytest.approx(2.51)

    def record(s) -> dict:
        return RoundResult(tree="t", round=0, seed=0, placed=1, attempts=1, successes=1, removed=1, in_own_bin=1, off_table=0, left=0,
                           runs=["success"], error="none", node="", message="", ticks=50, sim_time=2.0, sensing_s=s.sensing_s,
                           computation_s=s.computation_s, motion_s=s.motion_s, arm_s=s.arm_s, hidden_s=s.hidden_s).to_dict()

    report = clutter_report([record(spent)], {"tree": "t"})
    assert report["picks_per_hour"] == pytest.approx(3600.0 / 2.01)  # not 3600 / 2.51: the overlap once
    assert report["time_s"]["hidden"] == pytest.approx(0.5) and report["time_s"]["busy"] == pytest.approx(2.01)
    assert clutter_report([record(before)], {"tree": "t"})["picks_per_hour"] == pytest.approx(3600.0 / 2.51)


# ----------------------------------------------------------------------------- the tree, run

@pytest.fixture(scope="module")
def cleared():
    """The flowing clearing tree on a seeded pile of three objects, its events, its arm's motions and, at each look
    with an object in the hand, the frame as the camera gave it and as the tree took it."""
    from behaviours import default_registry
    from bt_grasp.tools.bench.clutter import judge_round
    from bt_grasp.tools.bench.recording import MotionRecorder
    from bt_grasp.tree import Runner, load_tree
    from hal.sim.cell import make_sim_cell
    from hal.sim.scene import load_scene

    tree = load_tree(str(TREES / "clear_table_flow.yaml"), default_registry())
    scene = load_scene("pile")
    scene = dataclasses.replace(scene, placement=dataclasses.replace(scene.placement, count=3))
    cell = make_sim_cell(scene, seed=9)
    events, raw, looks = [], [], []

    def listen(event: dict) -> None:
        events.append(event)
        if event["event"] != "tick":
            return
        for path, status, feedback in event["status"]:
            if path.endswith("/look") and status == "SUCCESS" and "masked out" in feedback:  # the arm still at the lift pose
                raw.append((cell.camera.capture(), board["/frame"], board["/held_object"], cell.arm.joint_positions()))
            if path.endswith("/decide_next/DetectObjects") and status == "SUCCESS" and len(raw) > len(looks):
                looks.append((*raw[-1], list(board["/detections"])))

    try:
        placed = list(cell.ground_truth.object_names())
        recorder = MotionRecorder(cell.clock)
        recorder.install(cell)
        runner = Runner(tree, cell.clock, tick_rate=25.0, max_time=120.0, seed=9, listeners=[listen], setup_kwargs={"cell": cell})
        board = runner.blackboard
        result = runner.run()
        recorder.finish(cell.gripper.width())
        judged = judge_round(cell, placed, 3)
        observe = np.array(cell.observe_joints, dtype=np.float64)
        kinematics, bins = cell.kinematics, cell.bins
    finally:
        cell.close()
    return SimpleNamespace(result=result, judged=judged, events=events, looks=looks, motions=recorder.motions, observe=observe,
                           kinematics=kinematics, bins=bins, tree=tree)


def transitions(events: list[dict], leaf: str) -> list[tuple[float, str, str]]:
    return [(e["time"], status, feedback) for e in events if e["event"] == "tick"
            for path, status, feedback in e["status"] if path.rsplit("/", 1)[-1] == leaf]


def test_the_flowing_tree_clears_a_small_pile(cleared):
    assert cleared.result.status == "SUCCESS"
    assert cleared.judged["left"] == 0 and cleared.judged["successes"] == cleared.judged["placed"] == 3


def test_the_camera_looks_at_the_lift_with_the_arm_still(cleared):
    looks = [(t, fb) for t, status, fb in transitions(cleared.events, "look") if status == "SUCCESS" and "masked out" in fb]
    assert len(looks) >= 2  # a look with the object in the hand after each pick but the last one it cleared
    for t, _ in looks:
        moving = [m for m in cleared.motions if m.start < t - 1e-9 and m.end > t + 1e-9]
        assert not moving, f"the arm was moving at the look at {t:.3f} s"
        lifted = [m for m in cleared.motions if abs(m.end - t) < 1e-6]
        assert lifted and np.abs(lifted[0].positions[-1] - cleared.observe).max() < 1e-3  # the lift ended at the look pose


def test_the_next_pick_is_decided_while_the_arm_carries_the_current_one(cleared):
    carries = [t for t, status, _ in transitions(cleared.events, "to_bin") if status == "RUNNING"]
    arrivals = [t for t, status, _ in transitions(cleared.events, "to_bin") if status == "SUCCESS"]
    decided = [t for t, status, _ in transitions(cleared.events, "decided") if status == "SUCCESS"]
    assert len(carries) == len(arrivals) == 3
    beside = [t for t in decided if any(start < t < end for start, end in zip(carries, arrivals))]
    assert len(beside) >= 2  # the last carry's decision saw the table clear (decided too)
    chose = [t for t, status, _ in transitions(cleared.events, "ChooseNext") if status == "SUCCESS"]
    assert sum(any(start < t < end for start, end in zip(carries, arrivals)) for t in chose) >= 2


def test_from_the_bin_straight_to_the_next_pre_grasp(cleared):
    approaches = [t for t, status, _ in transitions(cleared.events, "ApproachGrasp") if status == "RUNNING"]
    go_observe = [t for t, status, _ in transitions(cleared.events, "go_observe") if status == "RUNNING"]
    found_none = [t for t, status, _ in transitions(cleared.events, "look_again_empty") if status == "SUCCESS"]
    assert len(go_observe) == 1 + len(found_none)  # the first look, and after a decision beside the carry that found nothing
    straight = 0
    for t in approaches[1:]:
        last = max((m for m in cleared.motions if m.end <= t + 1e-9), key=lambda m: m.end)  # the arm's motion before the approach
        at_observe = np.abs(last.positions[-1] - cleared.observe).max() < 1e-3
        assert at_observe == any(last.start - 1e-9 <= g <= t for g in go_observe)  # at the observation pose only when sent there
        if not at_observe:
            tcp = cleared.kinematics.fk(last.positions[-1])[:3, 3]
            assert min(np.linalg.norm(b.T_base_drop[:2, 3] - tcp[:2]) for b in cleared.bins.bins) < 0.01  # from over a bin
            straight += 1
    assert straight >= 1


def test_the_held_object_is_not_a_table_object_in_the_lift_frame(cleared):
    from bt_grasp.perception import frame_cloud
    from bt_grasp.planning.clutter import seen_objects

    assert len(cleared.looks) >= 2
    for raw, taken, held, q, detections in cleared.looks:
        tcp = cleared.kinematics.fk(q)[:3, 3]
        masked, count = without_held_object(raw, held)
        assert count > 0 and np.array_equal(masked.depth, taken.depth)  # the tree's frame is the capture, masked
        by_hand = lambda points: np.linalg.norm(points - tcp, axis=1) < 0.15
        assert by_hand(frame_cloud(raw)).sum() > 100  # the camera sees the hand and the object in it
        assert not by_hand(frame_cloud(taken)).any()  # the tree's frame does not
        seen = seen_objects(taken, detections)
        assert seen and all(o.top < 0.25 and np.linalg.norm(o.centre - tcp) > 0.2 for o in seen)  # on the table, not in the hand
