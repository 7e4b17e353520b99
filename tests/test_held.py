"""The object in the hand is part of the arm's collision model once the hold is verified."""

from __future__ import annotations

import numpy as np
import pytest

from bt_grasp.collision import ArmCheckers, HeldObject, Obstacle
from bt_grasp.collision.gripper import tcp_in_flange_frame
from bt_grasp.geometry import pose, rot_x
from bt_grasp.kinematics import UR5Kinematics
from tests.conftest import REPO


def test_the_held_box_is_the_objects_points_in_the_tcp_frame_above_where_it_rested():
    T_base_tcp = pose(rot_x(np.pi), (0.5, 0.0, 0.3))  # pointing down: the TCP's z is the base's -z
    rng = np.random.default_rng(0)
    local = rng.uniform([-0.02, -0.05, -0.03], [0.02, 0.05, 0.09], (500, 3))  # extends 9 cm beyond the TCP along the approach
    local[:8] = [[x, y, z] for x in (-0.02, 0.02) for y in (-0.05, 0.05) for z in (-0.03, 0.09)]
    points = local @ T_base_tcp[:3, :3].T + T_base_tcp[:3, 3]
    held = HeldObject.from_points(points, T_base_tcp, support_clearance=0.005)
    assert held.size[:2] == pytest.approx((0.04, 0.10), abs=1e-3)  # its whole extent across the approach
    assert held.size[2] == pytest.approx(0.115, abs=2e-3)  # along it, less the 5 mm it rested on (its far end, 9 cm out)
    assert held.T_tcp_box[2, 3] == pytest.approx((-0.03 + 0.085) / 2, abs=2e-3)
    assert HeldObject.from_points(points[:3], T_base_tcp) is None  # too few points to say


def test_a_held_object_that_would_hit_the_table_is_found_and_the_empty_hand_is_clear():
    kin = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())
    table = Obstacle("table", (2.0, 2.0, 0.1), pose(t=(0.0, 0.0, -0.05)))
    T_tcp = pose(rot_x(np.pi), (0.5, 0.1, 0.10))  # the TCP 10 cm above the table, pointing down
    q = kin.ik(T_tcp).best()[0]
    long_part = HeldObject((0.04, 0.04, 0.20), pose(t=(0.0, 0.0, 0.05)), 100)  # reaches 15 cm past the TCP: into the table
    checkers = ArmCheckers([table], kin)
    assert checkers.at(0.05).collisions(q) == []
    assert ("held object", "table") in checkers.at(0.05, long_part).collisions(q)


def test_a_motion_carrying_a_part_too_large_for_the_cell_is_refused_at_planning(load):
    """Down towards the table with a 30 cm part in the hand: the motion is refused with the reason, nothing moves."""
    from bt_grasp.tools.bench.attempt import resolve_object_set
    from bt_grasp.tree import Runner
    from hal.sim.cell import make_sim_cell

    cell = make_sim_cell("tabletop", resolve_object_set("default", 0), target="vase", seed=0)
    try:
        q0 = cell.arm.joint_positions()
        T_tcp = cell.kinematics.fk(q0)
        big = HeldObject((0.05, 0.05, 0.60), pose(t=(0.0, 0.0, 0.25)), 100)
        tree = "root:\n  behaviour: Retreat\n  params: {dz: -0.05}\n"
        result = Runner(load(tree, blackboard={"held_object": big}), cell.clock, setup_kwargs={"cell": cell}).run()
        assert result.error.value == "motion_aborted" and "held object would hit" in result.message and "too large" in result.message
        assert np.allclose(cell.arm.joint_positions(), q0, atol=1e-4)
        result = Runner(load(tree, blackboard={"held_object": None}), cell.clock, setup_kwargs={"cell": cell}).run()
        assert result.succeeded and cell.kinematics.fk(cell.arm.joint_positions())[2, 3] == pytest.approx(T_tcp[2, 3] - 0.05, abs=2e-3)
    finally:
        cell.close()


def test_the_verified_hold_carries_the_grasped_objects_shape_and_opening_the_hand_drops_it(load):
    from bt_grasp.tree import Runner
    from hal.sim.cell import make_sim_cell
    from bt_grasp.tools.bench.attempt import resolve_object_set

    cell = make_sim_cell("tabletop", resolve_object_set("default", 0), target="vase", seed=3)
    try:
        from behaviours import default_registry
        from bt_grasp.tree import load_tree

        events = []
        tree = load_tree(REPO / "trees" / "oracle_tabletop.yaml", default_registry(), blackboard={"target": "vase"})
        result = Runner(tree, cell.clock, setup_kwargs={"cell": cell}, listeners=[events.append]).run()
        assert result.succeeded
        writes = [(e["tick"], k, v) for e in events if e["event"] == "tick" for k, v in e["writes"] if k == "/held_object"]
        carried = [w for w in writes if w[2] is not None]
        assert carried and carried[0][2]["type"] == "HeldObject"
        assert writes[-1][2] is None  # released over the bin
    finally:
        cell.close()

