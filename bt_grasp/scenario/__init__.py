"""Scenario tests: a tree run in the simulated cell with injected faults, and what must happen (see :mod:`bt_grasp.scenario.spec`)."""

from bt_grasp.scenario.checks import Violation
from bt_grasp.scenario.run import ScenarioResult, SoakRun, run_scenario, soak
from bt_grasp.scenario.spec import PROPERTIES, Expectation, Scenario, ScenarioError, load_scenario, scenario_files

__all__ = ["PROPERTIES", "Expectation", "Scenario", "ScenarioError", "ScenarioResult", "SoakRun", "Violation", "load_scenario",
           "run_scenario", "scenario_files", "soak"]
