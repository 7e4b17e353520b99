"""The executive: YAML task trees, their registry, loader, runner, text and run log.

Typical use::

    from behaviours import default_registry
    from bt_grasp.tree import Runner, load_tree

    tree = load_tree("trees/example.yaml", default_registry())
    result = Runner(tree, tick_rate=10.0).run()
"""

from bt_grasp.tree.blackboard import Blackboard
from bt_grasp.clock import Clock, SimulatedClock, WallClock
from bt_grasp.tree.errors import Diagnostic, ErrorCode, NodeFailure, TreeError
from bt_grasp.tree.leaf import Leaf
from bt_grasp.tree.loader import LoadedTree, NodeInfo, load_tree
from bt_grasp.tree.registry import Registry
from bt_grasp.tree.runlog import RunLog, RunLogError, RunReader, read_events, summarise
from bt_grasp.tree.runner import NodeStats, Runner, RunResult
from bt_grasp.tree.spec import REQUIRED, Param, Port
from bt_grasp.tree.text import TickPrinter, render_tree

__all__ = [
    "Blackboard", "Clock", "Diagnostic", "ErrorCode", "Leaf", "LoadedTree", "NodeFailure", "NodeInfo",
    "NodeStats", "Param", "Port", "REQUIRED", "Registry", "RunLog", "RunResult", "Runner", "SimulatedClock",
    "TickPrinter", "TreeError", "WallClock", "load_tree", "read_events", "RunLogError", "RunReader", "render_tree", "summarise",
]
