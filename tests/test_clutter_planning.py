"""Planning for clutter: GG-CNN's alternatives on one object (peak_distance), the release that leaves a far bin when the
straight rise is out of reach."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def test_a_smaller_peak_distance_gives_ggcnn_more_grasps_on_the_same_object():
    from bt_grasp.grasping import GraspObservation
    from bt_grasp.planning import PLANNERS
    from bt_grasp.tools.bench.attempt import resolve_object_set
    from hal.sim.cell import make_sim_cell

    spec = PLANNERS.get("ggcnn")
    with pytest.raises(ValueError, match="peak_distance"):
        spec.options({"peak_distance": 0})
    options = {"weights": str(REPO / "weights" / "ggcnn.pt"), "top_k": 24, "min_quality": 0.02}
    apart, close = (spec.build(spec.options({**options, "peak_distance": d})) for d in (8, 3))
    cell = make_sim_cell("tabletop", resolve_object_set("default", 0), target="gear_box", seed=4)
    try:
        frame = cell.camera.capture()
        names = [o.name for o in cell.world.objects]
        mask = cell.ground_truth.segmentation(frame.index) == names.index("gear_box")
        few, many = (planner(GraspObservation(target="gear_box", frame=frame, mask=mask)) for planner in (apart, close))
        assert len(many) > len(few) >= 1
        assert np.allclose(many.poses[0], few.poses[0])  # the best grasp is the same; the others are alternatives
        box = cell.ground_truth.object_pose("gear_box")[:2, 3]
        assert all(np.linalg.norm(c - box) < 0.08 for c in many.poses[:, :2, 3])  # all on the gear box
    finally:
        cell.close()


def test_the_release_goes_back_to_observe_where_the_rise_from_the_bin_is_out_of_reach():
    from behaviours import default_registry
    from bt_grasp.motion import PlanningError, plan_cartesian_path
    from bt_grasp.tools.bench.attempt import resolve_object_set
    from bt_grasp.tree import Runner, load_tree
    from hal.sim.cell import make_sim_cell

    cell = make_sim_cell("tabletop", resolve_object_set("default", 0), seed=0)
    try:
        kin = cell.kinematics
        far = max(cell.bins.bins, key=lambda b: np.linalg.norm(b.T_base_drop[:2, 3]))

        def over_bin(z: float) -> np.ndarray:  # the tool as at the observation, over the farthest bin, z metres high
            T = kin.fk(cell.observe_joints)
            T[:3, 3] = [*far.T_base_drop[:2, 3], z]
            return T

        z = max(z for z in np.arange(0.10, 0.80, 0.01) if kin.ik(over_bin(z), q_ref=cell.observe_joints).reachable[0])
        q = kin.ik(over_bin(z), q_ref=cell.observe_joints).best()[0]
        with pytest.raises(PlanningError):  # the straight rise of 0.1 m leaves the arm's reach
            plan_cartesian_path(kin, q, over_bin(z + 0.1), limits=cell.limits)
        cell.arm.set_joints(q)
        tree = load_tree(str(REPO / "trees" / "subtrees" / "release.yaml"), default_registry())
        result = Runner(tree, cell.clock, tick_rate=25.0, max_time=30.0, setup_kwargs={"cell": cell}).run()
        assert result.status == "SUCCESS", result.message
        assert np.allclose(cell.arm.joint_positions(), cell.observe_joints, atol=1e-2)
        assert cell.gripper.width() > 0.1  # opened: the object dropped
    finally:
        cell.close()
