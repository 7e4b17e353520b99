"""Data sets generated in the simulated cell: grasp labels for GG-CNN, detection images, 6-DoF grasp trials.

Every data set is a list of samples, each a pure function of the data set's
settings and its index, so :func:`run_samples` runs them on any
:class:`~bt_grasp.tools.executor.Executor` (local processes or a Ray cluster) and
journals each as it comes back (``OUT/samples.jsonl``, arrays in
``OUT/samples/NNNNN.npz``): a rerun with the same ``--out`` makes only the
samples that are missing, then writes the data set's files from all of them.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from bt_grasp.files import replacing, write_text


@lru_cache(maxsize=8)
def object_sets(objects: str, seed: int, extra: int = 0, extra_seed: int = 0) -> tuple[Any, Any]:
    """The named object set and ``extra`` of pybullet_data's random objects (chosen by ``extra_seed``; none when 0),
    built once per worker process."""
    from hal.sim.objects import random_objects, resolve_object_set

    return resolve_object_set(objects, seed), (random_objects(extra, extra_seed) if extra else {})


def save_arrays(out: Path, index: int, arrays: dict[str, np.ndarray]) -> None:
    """Write one sample's arrays to ``OUT/samples/NNNNN.npz``."""
    folder = out / "samples"
    folder.mkdir(parents=True, exist_ok=True)
    with replacing(folder / f"{index:05d}.npz") as temporary:
        np.savez_compressed(temporary, **arrays)


def load_arrays(out: Path, index: int) -> dict[str, np.ndarray]:
    """One sample's arrays, as :func:`save_arrays` wrote them."""
    with np.load(out / "samples" / f"{index:05d}.npz") as data:
        return {k: data[k] for k in data.files}


def run_samples(out: str | Path, settings: dict[str, Any], make: Callable[[Any], Any], jobs: Sequence[Any],
                record: Callable[[Any, Any], dict[str, Any]], files: Sequence[Path] = (), executor: Any = None,
                stream: TextIO | None = None, counts: Callable[[list[dict[str, Any]]], str] = lambda rows: "", desc: str = "dataset",
                unit: str = "sample") -> tuple[list[dict[str, Any]], float]:
    """Make the samples ``jobs`` describe (each job has an ``index``) that ``OUT`` lacks, journaling each; all records by index, and the seconds.

    Args:
        out: the data set's folder; ``OUT/settings.json`` holds ``settings``, and a rerun with others is refused.
        make: makes one sample from its job, in a worker (returns what ``record`` takes).
        record: in this process, writes a sample's files and returns its JSON record (with ``index``).
        files: user files the jobs read (shipped to remote workers).
        executor: where samples are made (default: this process).
        stream: where the progress goes (a :class:`~bt_grasp.progress.Progress`; None: nowhere).
        counts: a few words on the records so far, shown after the progress (``"120 objects"``).
        desc, unit: what the progress calls the data set and one sample (``dataset detection``, ``image``).

    Raises:
        ValueError: ``out`` holds a data set made with other settings, or samples failed (every try).
    """
    from bt_grasp.tools.executor import Bundle, Journal, LocalExecutor, report_failures
    from bt_grasp.progress import Progress

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = out / "settings.json"
    if meta.is_file() and json.loads(meta.read_text()) != settings:
        raise ValueError(f"'{out}' holds a data set made with other settings ({meta}); use another --out")
    write_text(meta, json.dumps(settings, indent=2))
    journal = Journal(out / "samples.jsonl", lambda r: r["index"])
    own = executor is None
    executor = executor or LocalExecutor(1)
    wanted = {job.index for job in jobs}
    done = [r for r in journal.records if r["index"] in wanted]
    progress = Progress(len(jobs), desc, unit, stream, initial=len(done), figures=counts(done))

    def count(row: dict[str, Any]) -> None:
        done.append(row)
        progress.update(figures=counts(done))

    start = time.perf_counter()
    try:
        with progress:
            bundle = Bundle.of(files) if executor.remote else None
            failures = journal.run(jobs, lambda job: job.index, make, executor, record, bundle, on_record=count)
    finally:
        if own:
            executor.close()
    if failures:
        if stream is not None:
            report_failures(failures, journal, stream)
        raise ValueError(f"{len(failures)} sample(s) of '{out}' failed: see {journal.failures_path}; a rerun with the same --out makes them again")
    return sorted((r for r in journal.records if r["index"] in wanted), key=lambda r: r["index"]), time.perf_counter() - start
