"""Shared helpers: write a tree file, load it, run it."""

from __future__ import annotations

import io
import textwrap
from pathlib import Path
from typing import Any

import pytest

from behaviours import default_registry
from bt_grasp.tree import LoadedTree, Registry, Runner, RunResult, TickPrinter, load_tree

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def registry() -> Registry:
    return default_registry()


@pytest.fixture
def write_tree(tmp_path: Path):
    """write_tree(text, name="tree.yaml") -> path of a dedented YAML file in a fresh folder."""

    def write(text: str, name: str = "tree.yaml") -> Path:
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text))
        return path

    return write


@pytest.fixture
def load(write_tree, registry):
    """load(text, **kwargs) -> LoadedTree from YAML text."""

    def do(text: str, **kwargs: Any) -> LoadedTree:
        return load_tree(write_tree(text), registry, **kwargs)

    return do


def run_tree(tree: LoadedTree, **kwargs: Any) -> tuple[RunResult, str]:
    """Run a tree on a simulated clock; return the result and its tick-by-tick text."""
    out = io.StringIO()
    result = Runner(tree, listeners=[TickPrinter(out)], **kwargs).run()
    return result, out.getvalue()


# ------------------------------------------------------------------ scenario files
SCENARIOS = REPO / "tests" / "scenarios"


class ScenarioFailed(Exception):
    """A scenario's expectations broke; the message is the scenario's report."""


def pytest_collect_file(parent: pytest.Collector, file_path: Path) -> pytest.Collector | None:
    """Each ``tests/scenarios/*.yaml`` file is one test (what ``bt-grasp scenario`` runs)."""
    if file_path.suffix == ".yaml" and file_path.parent == SCENARIOS:
        return ScenarioFile.from_parent(parent, path=file_path)
    return None


class ScenarioFile(pytest.File):
    def collect(self):  # type: ignore[no-untyped-def]
        yield ScenarioItem.from_parent(self, name=self.path.stem)


class ScenarioItem(pytest.Item):
    def runtest(self) -> None:
        from bt_grasp.tools.scenario import load_scenario, run_scenario

        result = run_scenario(load_scenario(self.path))
        if not result.passed:
            raise ScenarioFailed(result.report())

    def repr_failure(self, excinfo, style=None):  # type: ignore[no-untyped-def]
        if isinstance(excinfo.value, ScenarioFailed):
            return str(excinfo.value)
        return super().repr_failure(excinfo, style)

    def reportinfo(self):  # type: ignore[no-untyped-def]
        return self.path, 0, f"scenario {self.name}"


def ray_workers_running_a_task() -> list[int]:
    """The pids of this machine's Ray workers running one of the executor's tasks (by their process title)."""
    from bt_grasp.tools.executor import RAY_TASK

    found = []
    for proc in Path("/proc").iterdir():
        try:
            title = (proc / "cmdline").read_bytes().split(b"\0")[0]
        except OSError:
            continue
        if title.startswith(f"ray::{RAY_TASK}".encode()):
            found.append(int(proc.name))
    return found
