"""Scenario tests: a tree run in the simulated cell with injected faults, and what must happen (see :mod:`bt_grasp.tools.scenario.spec`)."""

from bt_grasp.tools.scenario.checks import Violation
from bt_grasp.tools.scenario.run import ScenarioResult, SoakRun, run_scenario, soak
from bt_grasp.tools.scenario.spec import PROPERTIES, Expectation, Scenario, ScenarioError, load_scenario, scenario_files

__all__ = ["PROPERTIES", "Expectation", "Scenario", "ScenarioError", "ScenarioResult", "SoakRun", "Violation", "load_scenario",
           "run_scenario", "scenario_files", "soak"]
