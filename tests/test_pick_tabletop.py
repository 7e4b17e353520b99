"""End to end: the selective planar pipeline picks the requested object in the simulated cell, with the shipped weights."""

from __future__ import annotations

import io

from behaviours import default_registry
from bt_grasp.tree import Runner, TickPrinter, load_tree
from conftest import REPO
from hal.sim.cell import make_sim_cell


def test_pick_tabletop_puts_the_vase_in_its_bin():
    tree = load_tree(REPO / "trees" / "pick_tabletop.yaml", default_registry(),
                     params={"detector": str(REPO / "weights" / "detector.pt"), "ggcnn": str(REPO / "weights" / "ggcnn.pt")},
                     blackboard={"target": "vase"})
    cell = make_sim_cell("tabletop", target="vase", seed=3)
    text = io.StringIO()
    result = Runner(tree, cell.clock, tick_rate=25, max_time=120, setup_kwargs={"cell": cell}, listeners=[TickPrinter(text)]).run()
    assert result.succeeded, text.getvalue()[-3000:]
    assert cell.ground_truth.in_bin("vase", "vase")
    others = [n for n in cell.ground_truth.object_names() if n != "vase"]
    assert not any(cell.ground_truth.in_bin(n, c) for n in others for c in cell.bins)
    cell.close()
