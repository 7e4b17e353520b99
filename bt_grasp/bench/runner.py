"""``bt-grasp bench``: many seeded attempts in parallel worker processes, resumable, with a report.

Attempts are independent: each worker process runs
:func:`~bt_grasp.bench.attempt.run_attempt` on a spec and builds its own
cell with its own pybullet client, so nothing is shared between attempts.
Results are appended to ``OUT/results.jsonl`` as they finish; a rerun with
the same ``--out`` skips the attempts already there, so an interrupted bench
loses nothing.  ``OUT/bench.json`` records the settings, and a rerun with
other settings is refused.
"""

from __future__ import annotations

import json
import multiprocessing
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from bt_grasp.bench.attempt import AttemptSpec, run_attempt, warm_up, worker_threads
from bt_grasp.bench.report import build_report, to_markdown, write_plots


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

    def to_dict(self) -> dict[str, Any]:
        return {"trees": list(self.trees), "scene": self.scene, "objects": self.objects, "classes": list(self.classes),
                "trials_per_object": self.trials_per_object, "seed": self.seed, "max_time": self.max_time, "params": dict(self.params)}

    def specs(self) -> list[AttemptSpec]:
        """Every attempt, interleaving objects so that a partial bench covers them all."""
        return [AttemptSpec(tree, self.scene, self.objects, cls, i, self.seed, self.max_time, params=self.params)
                for tree in self.trees for i in range(self.trials_per_object) for cls in self.classes]


def _key(tree: str, obj: str, index: int) -> tuple[str, str, int]:
    return (Path(tree).stem, obj, int(index))


def read_results(path: Path) -> list[dict[str, Any]]:
    """The records of ``results.jsonl`` (a torn last line from a killed run is ignored)."""
    if not path.is_file():
        return []
    records = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


class Progress:
    """One line of progress: attempts done, successes so far, time left."""

    def __init__(self, total: int, done: int, successes: int, stream: TextIO):
        self.total, self.done, self.successes, self.stream = total, done, successes, stream
        self.start = time.monotonic()
        self.started_at = done
        self.tty = bool(getattr(stream, "isatty", lambda: False)())

    def update(self, success: bool) -> None:
        self.done += 1
        self.successes += int(success)
        rate = (self.done - self.started_at) / max(time.monotonic() - self.start, 1e-6)
        left = (self.total - self.done) / rate if rate > 0 else 0.0
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        line = f"[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} attempts, {self.successes} successes, {left:.0f} s left"
        if self.tty:
            self.stream.write("\r" + line + ("\n" if self.done == self.total else ""))
        elif self.done == self.total or self.done % max(self.total // 10, 1) == 0:
            self.stream.write(line + "\n")
        self.stream.flush()


def run_bench(settings: BenchSettings, out: str | Path, workers: int = 1, stream: TextIO = sys.stderr,
              limit: int | None = None, attempt: Callable[[AttemptSpec], Any] = run_attempt) -> dict[str, Any]:
    """Run (or finish) a bench into ``out`` and write its report; return the report.

    Args:
        settings: what to run.
        out: the output folder (``results.jsonl``, ``bench.json``, ``report.md``, ``report.json``, plots).
        workers: worker processes.
        stream: where the progress line goes.
        limit: stop after this many new attempts (the rest stay to do: for tests of resuming).
        attempt: the function that runs one attempt (a test double in unit tests).

    Raises:
        ValueError: ``out`` holds a bench with other settings.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = out / "bench.json"
    if meta.is_file():
        previous = json.loads(meta.read_text())
        if previous != settings.to_dict():
            raise ValueError(f"'{out}' holds a bench with other settings ({meta}); use another --out")
    else:
        meta.write_text(json.dumps(settings.to_dict(), indent=2))
    results_path = out / "results.jsonl"
    records = read_results(results_path)
    done = {_key(r["tree"], r["object"], r["index"]) for r in records}
    todo = [s for s in settings.specs() if _key(s.tree, s.target, s.index) not in done]
    if limit is not None:
        todo = todo[:limit]
    progress = Progress(len(settings.specs()), len(done), sum(r["outcome"] == "success" for r in records), stream)
    torn = results_path.is_file() and results_path.stat().st_size > 0 and not results_path.read_bytes().endswith(b"\n")
    with results_path.open("a", encoding="utf-8") as sink:
        if torn:
            sink.write("\n")  # end the line a killed run was writing, so the next record starts cleanly

        def record(result: Any) -> None:
            row = result.to_dict()
            sink.write(json.dumps(row) + "\n")
            sink.flush()
            records.append(row)
            progress.update(row["outcome"] == "success")

        if workers <= 1:
            warm_up()
            for spec in todo:
                record(attempt(spec))
        else:
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=warm_up, initargs=(worker_threads(workers),)) as pool:
                pending: set[Future[Any]] = {pool.submit(attempt, spec) for spec in todo}
                try:
                    while pending:
                        finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                        for future in finished:
                            record(future.result())
                except KeyboardInterrupt:
                    for future in pending:
                        future.cancel()
                    raise
    return write_report(records, settings, out)


def write_report(records: Sequence[dict[str, Any]], settings: BenchSettings, out: Path) -> dict[str, Any]:
    """Write ``report.json``, ``report.md`` and the plots from the records; return the report."""
    wanted = {_key(s.tree, s.target, s.index) for s in settings.specs()}
    records = sorted((r for r in records if _key(r["tree"], r["object"], r["index"]) in wanted),
                     key=lambda r: (r["tree"], r["object"], r["index"]))
    report = build_report(records, settings.to_dict())
    (out / "report.json").write_text(json.dumps(report, indent=2))
    (out / "report.md").write_text(to_markdown(report))
    write_plots(records, report, out)
    return report
