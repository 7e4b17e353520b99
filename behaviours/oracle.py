"""The simulator's oracle as a grasp planner (``GenerateGrasps`` with ``planner: oracle``), for benchmarking the cell.

The planner itself lives with the simulated cell (:class:`hal.sim.oracle.OraclePlanner`), the only cell that has a
ground truth; it is registered here, by name, so that importing the behaviours loads no simulator.  On any other cell
it refuses to be built, with the reason.
"""

from bt_grasp.planning import PLANNERS, PlannerSpec
from bt_grasp.tree.spec import Param

ORACLE = PLANNERS.register(PlannerSpec(
    "oracle", "hal.sim.oracle:OraclePlanner", "grasps of the target from the simulator's ground truth: its pose and shape (benchmarks only)",
    params=(Param("style", str, "top", "top: approach from above; side: approach along the base x axis", choices=("top", "side")),),
    needs=("target",), wants_cell=True, on_main=True))
