"""Grasps from the simulator's ground truth, for benchmarking the cell (never part of the pipeline)."""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from behaviours.cell import CellLeaf
from bt_grasp.grasping import GraspSet
from bt_grasp.tree.errors import ErrorCode
from bt_grasp.tree.spec import Param, Port


class OracleGrasps(CellLeaf):
    """Grasps of the target from the simulator's ground truth: its pose and shape (an oracle for benchmarks)."""

    params = (Param("style", str, "top", "top: approach from above; side: approach along the base x axis", choices=("top", "side")),)
    reads = (Port("target", "target", "the requested class"),)
    writes = (Port("grasps", "grasps", "candidate grasps (GraspSet), best first"),)
    stage = "generate"

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        if getattr(self.cell, "ground_truth", None) is None:
            raise RuntimeError(f"behaviour '{self.path}' (OracleGrasps) reads the simulator's ground truth: it needs the simulated cell")

    def update(self) -> Status:
        from hal.sim.oracle import oracle_grasps

        truth = self.cell.ground_truth
        target = self.read("target")
        names = [n for n in truth.object_names() if truth.object_class(n) == target]
        if not names:
            return self.fail(ErrorCode.DETECTION_MISS, f"no '{target}' in the scene")
        poses, widths = oracle_grasps(truth, names[0], self.param["style"])
        grasps = GraspSet.of(poses, widths, source="oracle")
        if len(grasps) == 0:
            return self.fail(ErrorCode.NO_GRASP, f"no {self.param['style']} grasp of '{names[0]}'")
        self.write("grasps", grasps)
        self.feedback_message = f"{len(grasps)} grasps of {names[0]}"
        return Status.SUCCESS
