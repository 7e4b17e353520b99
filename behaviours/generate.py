"""Grasp generation as one behaviour: a registered planner, named by the tree, run off the tick."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import partial
from typing import Any

from py_trees.common import Status

from behaviours.cell import CellComputeLeaf
from bt_grasp.grasping import GraspObservation, GraspSet
from bt_grasp.planning import PLANNERS
from bt_grasp.tree.errors import ErrorCode
from bt_grasp.tree.spec import REQUIRED, Param, Port


class GenerateGrasps(CellComputeLeaf):
    """Grasps of the requested object from a registered planner (``bt-grasp behaviours`` lists them and their options):
    ``ggcnn`` (GG-CNN on the frame and the target's mask), ``geometric`` and ``learned`` (6-DoF, on the object's
    cloud), ``oracle`` (the simulator's ground truth), or a user's own.

    The observation is what the ports hold: the frame, the target's mask, the
    object's cloud and normals, the target's class; a planner that needs one
    that is missing fails with a typed code (a missing mask: ``detection_miss``).
    ``scale`` multiplies the planner's budget option (the geometric sampler's
    ``samples``, the learned one's ``samples``, GG-CNN's ``top_k``), so a wider
    search is written as ``scale: 2`` on the same options.
    """

    params = (
        Param("planner", str, REQUIRED, "the registered planner: ggcnn, geometric, learned, oracle, or a user's own"),
        Param("options", dict, {}, "the planner's options (bt-grasp behaviours lists each planner's)"),
        Param("scale", float, 1.0, "factor on the planner's budget option: 2 searches twice as hard", minimum=0.01),
        Param("seed", int, 0, "seed of the planner's random stream (with the frame's index)"),
    )
    reads = (
        Port("target", "target", "the requested class", optional=True),
        Port("frame", "frame", "the RGB-D frame", optional=True),
        Port("mask", "target_mask", "(H, W) bool pixels of the requested object", optional=True),
        Port("cloud", "object_cloud", "(M, 3) the object's points, base frame", optional=True),
        Port("normals", "object_normals", "(M, 3) their normals", optional=True),
    )
    writes = (Port("grasps", "grasps", "candidate grasps (GraspSet), best first"),)
    stage = "generate"

    @classmethod
    def nested_params(cls, params: Mapping[str, Any]) -> dict[str, tuple[Param, ...]]:
        """The declarations of the entries of ``options``: the planner's (so that the loader resolves and checks the weights
        files they name, at their line)."""
        return {"options": PLANNERS.get(params["planner"]).params}

    def __init__(self, name: str, params: Mapping[str, Any] | None = None, keys: Mapping[str, str] | None = None):
        super().__init__(name, params, keys)
        self.spec = PLANNERS.get(self.param["planner"])  # an unknown planner or a bad option is the tree file's error, at its line
        options = self.spec.options(self.param["options"])
        if self.param["scale"] != 1.0:
            if self.spec.budget is None:
                raise ValueError(f"planner '{self.spec.name}' has no budget option for 'scale' to multiply")
            budget = options[self.spec.budget]
            options = self.spec.options({**options, self.spec.budget: type(budget)(max(1, round(budget * self.param["scale"])))})
        self.options = options
        self.on_main = self.spec.on_main

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.planner = self.spec.build(self.options, self.cell)

    def request(self) -> Callable[[], GraspSet]:
        frame = self.read("frame", None)
        observation = GraspObservation(
            target=self.read("target", ""), frame=frame, mask=self.read("mask", None), cloud=self.read("cloud", None),
            normals=self.read("normals", None), seed=(self.param["seed"], frame.index if frame is not None else 0))
        observation.require(self.spec.name, *self.spec.needs)
        return partial(self.planner, observation)

    def finish(self, grasps: GraspSet) -> Status:
        if not isinstance(grasps, GraspSet):
            raise TypeError(f"planner '{self.spec.name}' returned {type(grasps).__name__}, not a GraspSet")
        if len(grasps) == 0:
            return self.fail(ErrorCode.NO_GRASP, f"planner '{self.spec.name}' found no grasp")
        self.write("grasps", grasps)
        self.feedback_message = f"{len(grasps)} grasps from {self.spec.name}, best score {grasps.scores[0]:.2f}"
        return Status.SUCCESS
