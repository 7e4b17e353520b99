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


def flat_part_on_a_table(step: float = 0.004) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A part lying flat, 8 x 8 x 3 cm, at (0.5, 0) on the table (z = 0), as the camera above sees it: its top and its
    four sides (points and outward normals), and the table around it (base frame, metres)."""
    g = np.arange(-0.04, 0.04 + 1e-9, step)
    top = np.array([(0.5 + x, y, 0.03) for x in g for y in g])
    zs = np.arange(0.002, 0.03, step)
    sides, side_normals = [], []
    for axis, sign in ((0, 1), (0, -1), (1, 1), (1, -1)):
        for u in g:
            for z in zs:
                p = [0.5, 0.0, z]
                p[axis] += sign * 0.04
                p[1 - axis] += u
                sides.append(p)
                n = [0.0, 0.0, 0.0]
                n[axis] = sign
                side_normals.append(n)
    cloud = np.concatenate([top, np.array(sides)])
    normals = np.concatenate([np.tile([0.0, 0.0, 1.0], (len(top), 1)), np.array(side_normals)])
    t = np.arange(-0.2, 0.2 + 1e-9, 0.008)
    table = np.array([(0.5 + x, y, 0.0) for x in t for y in t if max(abs(x), abs(y)) > 0.045])
    return cloud, normals, table


def test_shallow_hands_grasp_a_part_lying_flat_whose_usual_hands_reach_into_the_table():
    from types import SimpleNamespace

    from bt_grasp.collision import clear_along_approach
    from bt_grasp.geometry import look_at
    from bt_grasp.grasping import GraspObservation
    from bt_grasp.planning import PLANNERS

    cloud, normals, table = flat_part_on_a_table()
    frame = SimpleNamespace(T_base_cam=look_at(np.array([0.5, 0.0, 0.8]), np.array([0.5, 0.0, 0.0])), index=0)
    spec = PLANNERS.get("geometric")
    with pytest.raises(ValueError, match="shallow"):
        spec.options({"shallow": 0.05})
    clear = {}
    for shallow in (0.0, 0.02):
        planner = spec.build(spec.options({"samples": 200, "shallow": shallow}))
        grasps = planner(GraspObservation(target="part", frame=frame, cloud=cloud, normals=normals, seed=(0, 0)))
        clear[shallow] = clear_along_approach(grasps.poses, grasps.widths, np.concatenate([cloud, table]), 0.02, 0.12, 4)
        if shallow:
            kept = grasps.poses[clear[shallow]]
            assert (kept[:, 2, 2] < -0.8).mean() > 0.5  # most from above, over the part
    assert clear[0.0].mean() < 0.01  # nearly every usual hand meets the table (or the part itself)
    assert clear[0.02].sum() > 20 * clear[0.0].sum()
