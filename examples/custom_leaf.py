"""A leaf of your own in a tree, run against the simulated cell: ``python examples/custom_leaf.py [--seed N]``.

The tree (``custom_leaf.yaml``, beside this file) moves the arm to the
observation pose, takes a frame, and hands it to ``NearestSurface``, the leaf
defined here: it finds the nearest surface under the camera, in metres along
the optical axis, in the centre of the image.  The leaf is thin, as every leaf
is (docs/leaves.md): it reads the frame on the tick and hands the computation,
a plain function, to the run's work; a later tick writes the result back.
"""

from __future__ import annotations

import argparse
from functools import partial
from pathlib import Path

import numpy as np
from py_trees.common import Status

from behaviours import default_registry
from behaviours.cell import CellComputeLeaf
from bt_grasp.errors import ErrorCode, PlanningFailed
from bt_grasp.tree import Runner, load_tree
from bt_grasp.tree.spec import Param, Port
from hal.sim.cell import make_sim_cell

TREE = Path(__file__).with_name("custom_leaf.yaml")


def nearest_depth(depth: np.ndarray, window: float) -> float:
    """The nearest valid depth, metres, in the centred window covering ``window`` of the image's width and height
    (``depth``: (H, W) metres along the camera's optical axis, 0 where the sensor has no value)."""
    h, w = depth.shape
    dh, dw = max(int(h * window / 2), 1), max(int(w * window / 2), 1)
    centre = depth[h // 2 - dh:h // 2 + dh, w // 2 - dw:w // 2 + dw]
    valid = centre[centre > 0]
    if valid.size == 0:
        raise PlanningFailed(ErrorCode.CAMERA_FAULT, "no valid depth in the centre of the image")
    return float(valid.min())


class NearestSurface(CellComputeLeaf):
    """The nearest surface under the camera: the least valid depth in the image's centre, metres along the optical axis."""

    params = (Param("window", float, 0.2, "share of the image's width and height, centred, that is searched", minimum=0.01, maximum=1.0),)
    reads = (Port("frame", "frame", "the RGB-D frame (depth in metres)"),)
    writes = (Port("distance", "nearest_surface", "the nearest depth in the window, metres along the camera's optical axis"),)
    stage = "filter"

    def request(self):
        frame = self.read("frame")
        return partial(nearest_depth, frame.depth, self.param["window"])  # by value: the job touches no blackboard

    def finish(self, distance: float) -> Status:
        self.write("distance", distance)
        self.feedback_message = f"nearest surface {distance * 1000:.0f} mm from the camera"
        return Status.SUCCESS


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=3, help="seed of the table's layout")
    args = parser.parse_args()

    registry = default_registry()
    registry.register(NearestSurface)  # now a tree file may name it: 'behaviour: NearestSurface'
    tree = load_tree(TREE, registry)
    cell = make_sim_cell(tree.scene or "tabletop", seed=args.seed)
    try:
        runner = Runner(tree, cell.clock, tick_rate=25.0, max_time=30.0, seed=args.seed, setup_kwargs={"cell": cell})
        result = runner.run()
    finally:
        cell.close()
    print(f"result: {result.status} after {result.ticks} ticks, t={result.time:.2f} s of the cell's clock")
    if result.status == "SUCCESS":
        print(f"nearest surface: {runner.blackboard['/nearest_surface']:.3f} m from the camera")
    else:
        print(f"failed at {result.node}: {result.error.value}: {result.message}")
    return 0 if result.status == "SUCCESS" else 1


if __name__ == "__main__":
    raise SystemExit(main())
