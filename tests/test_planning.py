"""The planner protocol and its registry, the engine's planners, and where a leaf's work runs."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from bt_grasp.clock import SimulatedClock, WallClock
from bt_grasp.collision import ArmCheckers, Obstacle
from bt_grasp.collision.gripper import camera_pose_in_grasp_frame, tcp_in_flange_frame
from bt_grasp.errors import ErrorCode, PlanningFailed
from bt_grasp.geometry import look_at, pose, rot_x
from bt_grasp.grasping import GraspObservation, GraspSet
from bt_grasp.kinematics import UR5Kinematics
from bt_grasp.planning import PLANNERS, PlannerSpec, ReachSelector, ViewPlanner
from bt_grasp.tree.errors import TreeError
from bt_grasp.tree.spec import Param
from bt_grasp.tree.work import InlineWork, ThreadWork

KIN = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())


class Centroid:
    """A user's planner: one top grasp over the cloud's centroid."""

    def __init__(self, *, width: float):
        self.width = width

    def __call__(self, observation: GraspObservation) -> GraspSet:
        observation.require("centroid", "cloud")
        centre = observation.cloud.mean(axis=0)
        return GraspSet.of(pose(rot_x(np.pi), centre)[None], [self.width], source="centroid")


@pytest.fixture(scope="module", autouse=True)
def centroid_planner():
    PLANNERS.register(PlannerSpec("centroid", Centroid, "one top grasp at the cloud's centroid",
                                  params=(Param("width", float, 0.05, "opening, metres", minimum=0.0),), needs=("cloud",)))


def test_a_users_planner_registers_and_a_tree_names_it(load):
    from bt_grasp.tree import Runner

    cloud = np.array([[0.5, 0.0, 0.02], [0.52, 0.02, 0.04], [0.48, -0.02, 0.03]])
    tree = load("root:\n  behaviour: GenerateGrasps\n  params: {planner: centroid, options: {width: 0.03}}\n",
                blackboard={"object_cloud": cloud})
    runner = Runner(tree, setup_kwargs={"cell": object()})
    assert runner.run().succeeded
    grasps = runner.blackboard.get("/grasps")
    assert grasps.source == "centroid" and grasps.widths.tolist() == [0.03]
    assert np.allclose(grasps.poses[0, :3, 3], cloud.mean(axis=0))


def test_a_missing_input_of_the_planner_is_a_typed_failure(load):
    from bt_grasp.tree import Runner

    result = Runner(load("root:\n  behaviour: GenerateGrasps\n  params: {planner: centroid}\n"), setup_kwargs={"cell": object()}).run()
    assert result.error is ErrorCode.DETECTION_MISS and "needs the observation's cloud" in result.message


@pytest.mark.parametrize("params, message", [
    ("{planner: centriod}", "unknown planner 'centriod' (did you mean 'centroid'?)"),
    ("{planner: centroid, options: {widht: 0.03}}", "planner 'centroid' has no option 'widht' (did you mean 'width'?)"),
    ("{planner: centroid, options: {width: -1.0}}", "below its minimum"),
])
def test_an_unknown_planner_or_option_is_the_tree_files_error_at_its_line(load, params, message):
    with pytest.raises(TreeError) as info:
        load(f"root:\n  behaviour: GenerateGrasps\n  params: {params}\n")
    assert message in str(info.value) and ":2:" in str(info.value)


def test_scale_multiplies_the_planners_budget_option(load):
    tree = load("root:\n  behaviour: GenerateGrasps\n  params: {planner: geometric, options: {samples: 150}, scale: 2.0}\n",
                blackboard={"frame": None, "object_cloud": None, "object_normals": None})
    assert tree.objects[0].options["samples"] == 300


def test_the_reach_selector_passes_over_grasps_it_cannot_reach_or_approach():
    wall = Obstacle("wall", (0.02, 0.6, 0.6), pose(t=(0.45, 0.3, 0.2)))
    selector = ReachSelector(KIN, ArmCheckers([wall], KIN), pregrasp_distance=0.1)
    q = KIN.ik(pose(rot_x(np.pi), (0.4, -0.2, 0.3))).best()[0]
    far, blocked, good = pose(rot_x(np.pi), (1.5, 0.0, 0.1)), pose(rot_x(np.pi), (0.45, 0.3, 0.1)), pose(rot_x(np.pi), (0.4, -0.25, 0.1))
    choice = selector(GraspSet.of(np.stack([far, blocked, good]), [0.04, 0.04, 0.04]), q)
    assert choice.rank == 2 and choice.reachable == 2
    assert np.allclose(KIN.fk(choice.grasp.q_grasp), good, atol=1e-6)
    assert np.allclose(KIN.fk(choice.grasp.q_pregrasp)[:3, 3], good[:3, 3] + [0.0, 0.0, 0.1], atol=1e-6)
    assert choice.grasp.opening == pytest.approx(0.08)  # the set's default opening: width + 4 cm
    with pytest.raises(PlanningFailed) as none:
        selector(GraspSet.of(far[None], [0.04]), q)
    assert none.value.code is ErrorCode.NO_IK_SOLUTION


def test_the_view_planner_keeps_the_line_of_sight_and_comes_nearer_when_out_of_reach():
    T_tcp_cam = camera_pose_in_grasp_frame()
    offset = np.array([-0.25, 0.0, 0.45])
    planner = ViewPlanner(KIN, offset, T_tcp_cam)
    target = np.array([0.55, 0.1, 0.0])
    q, scale = planner(target, KIN.ik(look_at(target + offset, target) @ np.linalg.inv(T_tcp_cam)).best()[0])
    T_cam = KIN.fk(q) @ T_tcp_cam
    assert scale == 1.0 and np.allclose(T_cam[:3, 3], target + offset, atol=1e-6)
    assert np.allclose(T_cam[:3, 2], -offset / np.linalg.norm(offset), atol=1e-6)  # looking at the target
    def reachable(point, scale):
        return bool(KIN.ik(look_at(point + scale * offset, point) @ np.linalg.inv(T_tcp_cam)).reachable[0])

    far = next(p for p in (np.array([x, 0.1, 0.0]) for x in np.arange(0.3, 1.4, 0.01)) if not reachable(p, 1.0) and reachable(p, 0.7))
    q, scale = planner(far, q)  # the full distance is out of reach there: a nearer view on the same line
    assert scale < 1.0 and np.allclose((KIN.fk(q) @ T_tcp_cam)[:3, 3], far + scale * offset, atol=1e-6)
    with pytest.raises(PlanningFailed):
        planner(np.array([3.0, 0.0, 0.0]), q)


def test_inline_work_runs_in_the_tick_and_releases_a_slow_stage_on_the_runs_clock():
    clock = SimulatedClock()
    work = InlineWork(clock, latency={"generate": 0.5})
    quick = work.submit(lambda: threading.current_thread() is threading.main_thread(), "detect")
    assert quick.done() and quick.result() is True and not quick.off_tick
    slow = work.submit(lambda: 42, "generate")
    assert not slow.done()
    clock.advance_to(0.49)
    assert not slow.done()
    clock.advance_to(0.5)
    assert slow.done() and slow.result() == 42


def test_thread_work_runs_off_the_tick_and_a_cancelled_job_is_dropped():
    work = ThreadWork()
    try:
        release = threading.Event()
        job = work.submit(lambda: (release.wait(5), threading.current_thread() is not threading.main_thread())[1], "generate")
        assert not job.done() and job.off_tick
        release.set()
        deadline = time.monotonic() + 5
        while not job.done() and time.monotonic() < deadline:
            time.sleep(0.005)
        assert job.result() is True and job.seconds > 0
        blocker, started, ran = threading.Event(), threading.Event(), threading.Event()
        first = work.submit(lambda: (started.set(), blocker.wait(5)), "a")
        queued = work.submit(ran.set, "b")
        after = work.submit(lambda: "after", "c")
        started.wait(5)
        queued.cancel()
        blocker.set()
        while not after.done():
            time.sleep(0.005)
        assert first.done() and after.result() == "after"
        assert not ran.is_set()  # a cancelled job that had not started never ran
        with pytest.raises(RuntimeError, match="cancelled"):
            queued.result()
        device = work.submit(lambda: threading.current_thread() is threading.main_thread(), "observe", on_main=True)
        assert not device.done()
        work.idle()  # the runner's thread, between ticks
        assert device.result() is True
    finally:
        work.close()


def test_on_the_wall_clock_the_tree_keeps_ticking_while_a_leaf_computes(write_tree):
    """A ComputeLeaf whose job takes 0.3 s: the tree ticks at its rate meanwhile, every tick short, and the leaf succeeds."""
    from bt_grasp.tree import Runner
    from bt_grasp.tree.leaf import ComputeLeaf
    from bt_grasp.tree.registry import Registry
    from bt_grasp.tree.loader import load_tree
    from py_trees.common import Status

    class SlowPlan(ComputeLeaf):
        """Sleep 0.3 s off the tick."""

        def request(self):
            return lambda: time.sleep(0.3) or "planned"

        def finish(self, result):
            self.feedback_message = result
            return Status.SUCCESS

    durations: list[float] = []
    tree = load_tree(write_tree("root:\n  behaviour: SlowPlan\n"), Registry([SlowPlan]))
    result = Runner(tree, WallClock(), tick_rate=50.0, on_tick=durations.append).run()
    assert result.succeeded and result.ticks >= 10  # about 15 ticks at 50 Hz while it computed
    assert max(durations) < 0.1
