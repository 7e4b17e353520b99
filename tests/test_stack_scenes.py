"""Scenes' ``stack``: an object laid on another once the placement rests (a covered target, chosen), and the located errors
found only when the world is built (an object not placed, one that does not stay on the other)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p

from tests.bad_inputs import Bad, check

REPO = Path(__file__).resolve().parents[1]
COVERED = REPO / "tests" / "scenarios" / "scenes" / "covered_gear_box.yaml"
TABLETOP = (REPO / "hal" / "sim" / "scenes" / "tabletop.yaml").read_text()


def test_the_vase_rests_on_the_gear_box_and_the_stacked_objects_are_placed_first():
    from hal.sim.cell import make_sim_cell

    positions = []
    for _ in range(2):
        cell = make_sim_cell(str(COVERED), seed=4)  # no target, no classes: the world draws them, the stack's first
        try:
            world, truth = cell.world, cell.ground_truth
            names = truth.object_names()
            assert names[:2] == ["gear_box", "vase"] and len(names) == 4
            assert cell.ground_truth.placement().placed == tuple(names)
            vase, box = truth.object_pose("vase"), truth.object_pose("gear_box")
            assert p.getContactPoints(truth.body_of("vase"), truth.body_of("gear_box"), physicsClientId=world.client)
            assert vase[2, 3] > 0.04  # standing on the 4.5 cm box, not on the table
            offset = box[:3, :3].T @ (vase[:3, 3] - box[:3, 3])  # 2 cm along the box's own x axis
            assert np.allclose(offset[:2], [0.02, 0.0], atol=0.005)
            assert world.at_rest()
            positions.append([truth.object_pose(n)[:3, 3] for n in names])
        finally:
            cell.close()
    assert np.array_equal(positions[0], positions[1])  # deterministic for a seed


def test_a_target_with_a_stack_places_the_stacked_objects_too():
    from hal.sim.cell import make_sim_cell

    cell = make_sim_cell(str(COVERED), target="nozzle", seed=1)
    try:
        assert cell.ground_truth.object_names()[:3] == ["nozzle", "gear_box", "vase"] and len(cell.ground_truth.object_names()) == 4
    finally:
        cell.close()


def _stacked(entry: str) -> str:
    return TABLETOP.replace("success: bin", f"success: bin\nstack:\n  - {entry}", 1)


S = r"{tmp}/s\.yaml"


def test_a_stacked_object_not_placed_is_a_located_error(tmp_path):
    check(Bad("scene", "stack-not-placed", ("sim", "snapshot", "--scene", "{tmp}/s.yaml", "--out", "{tmp}/o"),
              S + r":26:\d+: stack\[0\]\.object: no object 'part_9' among those placed \(",
              {"s.yaml": _stacked("{object: part_9, lies_on: vase}")}), tmp_path)


def test_an_object_that_slides_off_is_a_located_error(tmp_path):
    check(Bad("scene", "stack-slides-off", ("sim", "snapshot", "--scene", "{tmp}/s.yaml", "--out", "{tmp}/o", "--seed", "0"),
              S + r":26:5: stack\[0\]: 'bar_clamp' laid on 'nozzle' came to rest off it \(seed 0\): change the offset",
              {"s.yaml": _stacked("{object: bar_clamp, lies_on: nozzle, offset: [0.045, 0.0]}")}), tmp_path)
