"""``bt-grasp perf``: benchmarks that print their figures beside a baseline measured in the same run.

Each section is a function ``(quick) -> dict`` of figures, registered with
:func:`section`; ``bt-grasp perf`` runs them all (or ``--only NAME``) and
prints them as text, or as one JSON object with ``--json``.  Timings are the
best of a few repetitions, alternating the measured code and its baseline, so
that a busy machine disturbs both alike.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

Section = Callable[[bool], dict[str, Any]]
SECTIONS: dict[str, Section] = {}


def section(name: str) -> Callable[[Section], Section]:
    """Register a benchmark section under ``name``."""

    def register(fn: Section) -> Section:
        SECTIONS[name] = fn
        return fn

    return register


def best_of(repeats: int, *fns: Callable[[], None]) -> list[float]:
    """Best wall time in seconds of each function over ``repeats`` alternating rounds."""
    best = [float("inf")] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            start = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - start)
    return best


# --------------------------------------------------------------- executive
BRANCHES, LEAVES_PER_BRANCH = 7, 6  # 1 + 7 * (1 + 6) = 50 nodes


def executive_tree_yaml() -> str:
    """A 50-node tree that never finishes: a parallel of 7 reactive sequences, 5 quick successes and 1 long run each."""
    lines = ["name: perf50", "root:", "  parallel: root", "  policy: all", "  children:"]
    for b in range(BRANCHES):
        lines += [f"    - sequence: branch{b}", "      memory: false", "      children:"]
        for leaf in range(LEAVES_PER_BRANCH):
            ticks = 10**9 if leaf == LEAVES_PER_BRANCH - 1 else 0
            lines.append(f"        - {{behaviour: SucceedAfter, name: leaf{leaf}, params: {{ticks: {ticks}}}}}")
    return "\n".join(lines) + "\n"


def bare_py_trees_tree() -> Any:
    """The same 50-node shape built from py_trees' own composites and leaves."""
    import py_trees

    branches = []
    for b in range(BRANCHES):
        leaves: list[py_trees.behaviour.Behaviour] = [py_trees.behaviours.Success(f"leaf{i}") for i in range(LEAVES_PER_BRANCH - 1)]
        leaves.append(py_trees.behaviours.Running(f"leaf{LEAVES_PER_BRANCH - 1}"))
        branches.append(py_trees.composites.Sequence(f"branch{b}", memory=False, children=leaves))
    policy = py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=True)
    return py_trees.composites.Parallel("root", policy=policy, children=branches)


@section("executive")
def executive(quick: bool) -> dict[str, Any]:
    """Ticks per second of a 50-node tree through the executive (run log on, text off) and through bare py_trees.

    Two baselines: the very nodes the loader built, ticked by bare
    ``tick_once()`` (the executive's own overhead: runner, statistics, change
    scan, run log), and the same shape built from py_trees' stock leaves.
    """
    from behaviours import default_registry
    from bt_grasp.tree import RunLog, Runner, load_tree

    ticks = 500 if quick else 5000
    registry = default_registry()
    with tempfile.TemporaryDirectory() as tmp:
        tree_file = Path(tmp) / "perf50.yaml"
        tree_file.write_text(executive_tree_yaml())
        n_nodes = len(load_tree(tree_file, registry).nodes)

        def through_executive() -> None:
            tree = load_tree(tree_file, registry)
            with RunLog(Path(tmp) / "run.jsonl") as log:
                Runner(tree, max_ticks=ticks, listeners=[log.event]).run()

        def same_nodes_bare() -> None:
            root = load_tree(tree_file, registry).root
            for _ in range(ticks):
                root.tick_once()

        def py_trees_leaves_bare() -> None:
            root = bare_py_trees_tree()
            for _ in range(ticks):
                root.tick_once()

        t_exec, t_same, t_bare = best_of(3, through_executive, same_nodes_bare, py_trees_leaves_bare)
    return {
        "nodes": n_nodes,
        "ticks": ticks,
        "executive_ticks_per_s": round(ticks / t_exec, 1),
        "bare_same_nodes_ticks_per_s": round(ticks / t_same, 1),
        "bare_py_trees_leaves_ticks_per_s": round(ticks / t_bare, 1),
        "cost_ratio_vs_same_nodes": round(t_exec / t_same, 3),
        "cost_ratio_vs_py_trees_leaves": round(t_exec / t_bare, 3),
        "target_cost_ratio": 1.5,
    }


def run_all(quick: bool = False, only: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """Run the sections (all, or those named in ``only``) and return their figures by section."""
    unknown = [name for name in (only or []) if name not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown perf section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}")
    return {name: fn(quick) for name, fn in SECTIONS.items() if not only or name in only}


def format_figures(figures: dict[str, dict[str, Any]]) -> str:
    """The figures as aligned text, one section after another."""
    lines = []
    for name, values in figures.items():
        lines.append(f"[{name}]")
        width = max((len(k) for k in values), default=0)
        lines += [f"  {k:<{width}}  {v}" for k, v in values.items()]
    return "\n".join(lines)
