"""``bt-grasp bench``: many seeded attempts in parallel (local processes or a Ray cluster), resumable, with a report.

Attempts are independent: each worker runs
:func:`~bt_grasp.tools.bench.attempt.run_attempt` on a spec and builds its own
cell with its own pybullet client, so nothing is shared between attempts;
an :class:`~bt_grasp.tools.executor.Executor` runs them (Ray workers get the
trees, weights, scene and meshes in a :class:`~bt_grasp.tools.executor.Bundle`).
Results are appended to ``OUT/results.jsonl`` as they finish; a rerun with
the same ``--out`` skips the attempts already there, so an interrupted bench
loses nothing.  ``OUT/bench.json`` records the settings, and a rerun with
other settings is refused.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from bt_grasp.files import write_text
from bt_grasp.progress import Progress
from bt_grasp.tools.bench.attempt import AttemptSpec, run_attempt, warm_up, worker_threads
from bt_grasp.tools.bench.report import build_report, sweep_markdown, to_markdown, write_plots, write_sweep_plots
from bt_grasp.tools.executor import Bundle, Executor, Journal, LocalExecutor, read_jsonl, report_failures


@dataclass(frozen=True)
class BenchSettings:
    """What a bench runs: trees x objects x attempts, in one scene, from one seed."""

    trees: tuple[str, ...]
    scene: str
    objects: str
    classes: tuple[str, ...]
    trials_per_object: int
    seed: int
    max_time: float = 120.0
    params: tuple[tuple[str, Any], ...] = ()
    """(name, value) of parameters the trees declare, the same for every tree."""
    cell: str = ""
    """A twin cell file: every attempt runs through the twin (:attr:`AttemptSpec.cell`); ``""``: the simulated cell."""

    def to_dict(self) -> dict[str, Any]:
        return {"trees": list(self.trees), "scene": self.scene, "objects": self.objects, "classes": list(self.classes),
                "trials_per_object": self.trials_per_object, "seed": self.seed, "max_time": self.max_time, "params": dict(self.params),
                **({"cell": self.cell} if self.cell else {})}

    def specs(self) -> list[AttemptSpec]:
        """Every attempt, interleaving objects so that a partial bench covers them all."""
        return [AttemptSpec(tree, self.scene, self.objects, cls, i, self.seed, self.max_time, params=self.params, cell=self.cell)
                for tree in self.trees for i in range(self.trials_per_object) for cls in self.classes]


def _key(tree: str, obj: str, index: int) -> tuple[str, str, int]:
    return (Path(tree).stem, obj, int(index))


def _record_key(record: dict[str, Any]) -> tuple[str, str, int]:
    return _key(record["tree"], record["object"], record["index"])


def _spec_key(spec: AttemptSpec) -> tuple[str, str, int]:
    return _key(spec.tree, spec.target, spec.index)


def attempt_folder(out: Path, spec: AttemptSpec) -> Path:
    """An attempt's own folder under the bench's ``out``, for its decision pictures: ``attempts/TREE/OBJECT-INDEX``."""
    tree, obj, index = _spec_key(spec)
    return out / "attempts" / tree / f"{obj}-{index:03d}"


def read_results(path: Path) -> list[dict[str, Any]]:
    """The records of ``results.jsonl`` (a torn last line from a killed run is ignored)."""
    return read_jsonl(Path(path))


def bench_files(settings: BenchSettings) -> list[Path]:
    """The files a bench's attempts read: tree files (subtrees included) and the files their nodes name (weights),
    the scene file and its meshes, the object directory."""
    from behaviours import default_registry
    from hal.sim.inputs import input_files
    from bt_grasp.tree import load_tree

    files = input_files(settings.scene, settings.objects)
    for tree in settings.trees:
        loaded = load_tree(tree, default_registry(), params=dict(settings.params))
        files += [Path(f) for f in loaded.files]
        files += [path for n in loaded.nodes for path in _named_files(n.attrs)]
    return files


def _named_files(value: object) -> list[Path]:
    """The files a node's attributes name, nested ones included (a planner's ``options: {weights: ...}``)."""
    if isinstance(value, str):
        return [Path(value)] if value and Path(value).is_file() else []
    if isinstance(value, dict):
        return [path for v in value.values() for path in _named_files(v)]
    if isinstance(value, (list, tuple)):
        return [path for v in value for path in _named_files(v)]
    return []


def claim_folder(out: str | Path, settings: dict[str, Any]) -> Path:
    """The bench folder ``out``, made if missing, its ``bench.json`` written with ``settings`` (a new bench) or equal to
    them (a bench to finish).

    Raises:
        ValueError: ``out`` holds a bench with other settings.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = out / "bench.json"
    if meta.is_file():
        if json.loads(meta.read_text()) != settings:
            raise ValueError(f"'{out}' holds a bench with other settings ({meta}); use another --out")
    else:
        write_text(meta, json.dumps(settings, indent=2))
    return out


def run_bench(settings: BenchSettings, out: str | Path, workers: int = 1, stream: TextIO | None = None,
              limit: int | None = None, attempt: Callable[[AttemptSpec], Any] = run_attempt, executor: Executor | None = None) -> dict[str, Any]:
    """Run (or finish) a bench into ``out`` and write its report; return the report.

    Args:
        settings: what to run.
        out: the output folder (``results.jsonl``, ``bench.json``, ``report.md``, ``report.json``, plots; ``failures.jsonl``
            when attempts were lost; ``attempts/TREE/OBJECT-INDEX/``, each local attempt's decision pictures).
        workers: local worker processes (when no ``executor`` is given).
        stream: where the progress goes (a :class:`~bt_grasp.progress.Progress`) and the closing line of this run.
        limit: stop after this many new attempts (the rest stay to do: for tests of resuming).
        attempt: the function that runs one attempt (a test double in unit tests).
        executor: where attempts run (default: a :class:`~bt_grasp.tools.executor.LocalExecutor` of ``workers`` processes).

    Raises:
        ValueError: ``out`` holds a bench with other settings.
    """
    stream = sys.stderr if stream is None else stream  # the stderr of the call, not of the import
    out = claim_folder(out, settings.to_dict())
    journal = Journal(out / "results.jsonl", _record_key)
    todo = [s for s in settings.specs() if _spec_key(s) not in journal.done]
    if limit is not None:
        todo = todo[:limit]
    own = executor is None
    executor = executor or LocalExecutor(workers, initializer=warm_up, initargs=(worker_threads(workers),))
    if not executor.remote:  # a Ray worker, perhaps on another machine, draws none (it could not write under out)
        todo = [dataclasses.replace(spec, folder=str(attempt_folder(out, spec))) for spec in todo]
    successes = sum(r["outcome"] == "success" for r in journal.records)
    progress = Progress(len(settings.specs()), "bench", "attempt", stream, initial=len(journal.done), figures=f"{successes} succeeded")

    def count(row: dict[str, Any]) -> None:
        nonlocal successes
        successes += row["outcome"] == "success"
        progress.update(figures=f"{successes} succeeded")

    start = time.perf_counter()
    try:
        with progress:
            bundle = Bundle.of(bench_files(settings)) if executor.remote else None
            failures = journal.run(todo, _spec_key, attempt, executor, lambda spec, result: result.to_dict(), bundle, on_record=count)
    finally:
        if own:
            executor.close()
    report_failures(failures, journal, stream)
    if todo:
        seconds = time.perf_counter() - start
        stream.write(f"this run: {len(todo) - len(failures)} attempts in {seconds:.1f} s = {60 * (len(todo) - len(failures)) / seconds:.1f} per minute "
                     f"({type(executor).__name__}, {executor.workers} worker(s), {executor.stats.retried} tried again)\n")
    return write_report(journal.records, settings, out, lost=len(failures))


def write_report(records: Sequence[dict[str, Any]], settings: BenchSettings, out: Path, lost: int = 0) -> dict[str, Any]:
    """Write ``report.json``, ``report.md`` and the plots from the records; return the report.

    ``lost``: attempts that failed to run (their worker died or they timed out, every try): the report says so.
    """
    wanted = {_key(s.tree, s.target, s.index) for s in settings.specs()}
    records = sorted((r for r in records if _key(r["tree"], r["object"], r["index"]) in wanted),
                     key=lambda r: (r["tree"], r["object"], r["index"]))
    report = build_report(records, settings.to_dict())
    report["lost_attempts"] = lost
    write_text(out / "report.json", json.dumps(report, indent=2))
    write_text(out / "report.md", to_markdown(report))
    write_plots(records, report, out)
    return report


def run_sweep(settings: BenchSettings, name: str, values: Sequence[Any], out: str | Path, executor: Executor | None = None,
              stream: TextIO | None = None, attempt: Callable[[AttemptSpec], Any] = run_attempt) -> dict[str, Any]:
    """One bench per value of the trees' parameter ``name`` (each in ``OUT/NAME=VALUE``, resumable), and the curve of
    success against the generation time it bought: ``OUT/sweep.md``, ``sweep.json``, ``sweep_TREE.png``.

    The thesis' Figure 4.14 plots success against the grasp generator's time
    threshold; a parameter that sets the generator's work (the sampler's
    ``samples``) gives that curve deterministically, with the measured
    median generation time of each value on its time axis.  ``executor``,
    ``stream`` and ``attempt`` are :func:`run_bench`'s.

    Raises:
        ValueError: ``name`` is already set in ``settings.params``, or no values.
    """
    stream = sys.stderr if stream is None else stream  # the stderr of the call, not of the import
    if not values:
        raise ValueError("a sweep needs at least one value")
    if any(k == name for k, _ in settings.params):
        raise ValueError(f"parameter '{name}' is both swept and set")
    out = Path(out)
    rows: dict[str, list[dict[str, Any]]] = {}
    for value in values:
        swept = dataclasses.replace(settings, params=tuple(sorted((*settings.params, (name, value)))))
        stream.write(f"sweep: {name}={value}\n")
        report = run_bench(swept, out / f"{name}={value}", stream=stream, attempt=attempt, executor=executor)
        for tree, r in report["trees"].items():
            rows.setdefault(tree, []).append({
                "value": value, "attempts": r["attempts"], "successes": r["successes"], "success_rate": r["success_rate"],
                "success_ci95": r["success_ci95"], "mpph": r["mpph"], "median_decision_s": r["median_decision_s"],
                "median_generate_s": r["stages"].get("generate", {}).get("median_s", 0.0),
            })
    sweep = {"parameter": name, "values": list(values), "settings": settings.to_dict(), "trees": rows}
    write_text(out / "sweep.json", json.dumps(sweep, indent=2))
    write_text(out / "sweep.md", sweep_markdown(sweep))
    write_sweep_plots(sweep, out)
    return sweep

