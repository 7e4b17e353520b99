"""The executors: retries of dead workers and timed-out tasks, the journal's resumption, the bundle of files for remote workers, and
a bench through a local Ray cluster that loses a worker part-way."""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import signal
import threading
import time
from pathlib import Path

import pytest

from bt_grasp.tools.bench import AttemptSpec, BenchSettings, read_results, run_bench
from bt_grasp.tools.bench.attempt import warm_up
from bt_grasp.tools.executor import Bundle, Journal, LocalExecutor, TaskFailure
from conftest import REPO, ray_workers_running_a_task

ORACLE = str(REPO / "trees" / "oracle_tabletop.yaml")
DETERMINISTIC = ("tree", "object", "index", "seed", "outcome", "error", "node", "message", "ticks", "sim_time", "frames", "sensing_s", "motion_s")


def small() -> BenchSettings:
    return BenchSettings((ORACLE,), "tabletop", "default", ("vase", "part_3"), 2, 7)


def deterministic(out: Path) -> dict:
    return {(r["object"], r["index"]): {k: r[k] for k in DETERMINISTIC} for r in read_results(out / "results.jsonl")}


SAME = ("attempts", "successes", "success_rate", "success_ci95", "per_object")


def same_report(report: dict) -> dict:
    r = report["trees"]["oracle_tabletop"]
    return {**{k: r[k] for k in SAME}, **{k: round(r["attempt_time_s"][k], 9) for k in ("sensing", "motion")}}


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> tuple[dict, dict]:
    """The bench on a pool of two processes that lose nothing: its records and its report."""
    out = tmp_path_factory.mktemp("reference")
    report = run_bench(small(), out, workers=2)
    return deterministic(out), same_report(report)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_task_past_its_time_limit_is_tried_again_then_reported(workers):
    executor = LocalExecutor(workers, time_limit=0.5, retries=1)
    results = dict(executor.map(time.sleep, [0.01, 30.0, 0.02]))
    assert results[0] is None and results[2] is None
    assert results[1] == TaskFailure("time_limit", "the task ran past its time limit", 2)
    assert executor.stats.retried == 1 and executor.stats.failed == 1


def test_a_task_that_raises_is_reported_at_once():
    executor = LocalExecutor(1, retries=3)
    results = dict(executor.map(math.sqrt, [4.0, -1.0]))
    assert results[0] == 2.0 and results[1] == TaskFailure("ValueError", "math domain error", 1)
    assert executor.stats.retried == 0


def test_the_journal_runs_only_what_is_missing_and_lists_failures(tmp_path):
    journal = Journal(tmp_path / "results.jsonl", lambda r: r["x"])
    failures = journal.run([4.0, -1.0, 9.0], lambda x: x, math.sqrt, LocalExecutor(1), lambda x, y: {"x": x, "root": y})
    assert [f["key"] for f in failures] == [-1.0] and json.loads((tmp_path / "failures.jsonl").read_text())["reason"] == "ValueError"
    with (tmp_path / "results.jsonl").open("a") as fh:
        fh.write('{"x": 16')  # torn by a kill
    again = Journal(tmp_path / "results.jsonl", lambda r: r["x"])
    seen = []
    again.run([4.0, 9.0, 16.0], lambda x: x, lambda x: seen.append(x) or math.sqrt(x), LocalExecutor(1), lambda x, y: {"x": x, "root": y})
    assert seen == [16.0] and sorted(r["root"] for r in again.records) == [2.0, 3.0, 4.0]
    assert (tmp_path / "failures.jsonl").read_text() == ""


def _kill_when_started(out: Path, find_pid, done: threading.Event) -> list[int]:
    """Once the bench has a record, kill one worker that is running an attempt; the pids killed."""
    killed: list[int] = []
    deadline = time.monotonic() + 300
    while not done.is_set() and time.monotonic() < deadline and not killed:
        if read_results(out / "results.jsonl"):
            pid = find_pid()
            if pid is not None:
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
        time.sleep(0.05)
    return killed


def _bench_losing_a_worker(out: Path, executor, find_pid) -> tuple[dict, list[int]]:
    done = threading.Event()
    box: dict = {}

    def bench() -> None:
        try:
            box["report"] = run_bench(small(), out, executor=executor)
        finally:
            done.set()

    thread = threading.Thread(target=bench)
    thread.start()
    killed = _kill_when_started(out, find_pid, done)
    thread.join()
    return box["report"], killed


def test_a_pool_that_loses_a_worker_gets_the_same_results(tmp_path, reference):
    executor = LocalExecutor(2, initializer=warm_up, initargs=(1,))

    def a_worker() -> int | None:
        children = multiprocessing.active_children()
        return children[0].pid if children else None

    report, killed = _bench_losing_a_worker(tmp_path, executor, a_worker)
    assert killed and executor.stats.retried >= 1 and report["lost_attempts"] == 0
    assert (deterministic(tmp_path), same_report(report)) == reference


def _ray_worker_running_a_task() -> int | None:
    found = ray_workers_running_a_task()
    return found[0] if found else None


def test_a_bench_on_a_local_ray_cluster_that_loses_a_worker_gets_the_same_report(tmp_path, reference):
    pytest.importorskip("ray")
    from bt_grasp.tools.executor import RayExecutor

    executor = RayExecutor("auto", workers=2, initializer=warm_up, initargs=(1,))
    try:
        report, killed = _bench_losing_a_worker(tmp_path, executor, _ray_worker_running_a_task)
    finally:
        executor.close()
    assert killed and executor.stats.retried >= 1 and report["lost_attempts"] == 0
    assert (deterministic(tmp_path), same_report(report)) == reference
    assert report["trees"]["oracle_tabletop"]["attempts"] == 4


def test_a_bundle_carries_a_tree_its_subtrees_weights_and_meshes_to_a_worker_without_them(tmp_path, monkeypatch):
    from bt_grasp.tools.bench.runner import bench_files

    driver = tmp_path / "driver"
    (driver / "trees" / "sub").mkdir(parents=True)
    (driver / "weights").mkdir()
    (driver / "meshes").mkdir()
    (driver / "trees" / "sub" / "wait.yaml").write_text("root: {behaviour: Wait, params: {seconds: 0.1}}\n")
    (driver / "trees" / "main.yaml").write_text("root:\n  sequence: main\n  children:\n    - {subtree: sub/wait.yaml}\n")
    (driver / "weights" / "w.pt").write_bytes(b"\x00weights")
    (driver / "meshes" / "cube.obj").write_text("v 0 0 0\n")
    monkeypatch.chdir(driver)
    settings = BenchSettings((str(driver / "trees" / "main.yaml"),), "tabletop", str(driver / "meshes"), ("cube",), 1, 0)
    bundle = Bundle.of(bench_files(settings) + [Path("weights/w.pt")])
    assert {Path(name).relative_to(driver.resolve()).as_posix() for name, _ in bundle.files} == {
        "trees/main.yaml", "trees/sub/wait.yaml", "weights/w.pt", "meshes/cube.obj"}

    worker = tmp_path / "worker"
    root = bundle.unpack(worker)
    assert bundle.unpack(worker) == root  # once per bundle
    import shutil

    shutil.rmtree(driver)  # the worker has only what the bundle carries
    spec = bundle.relocate(AttemptSpec(settings.trees[0], "tabletop", settings.objects, "cube", 0, 0, params=(("w", "weights/w.pt"),)), root)
    assert spec.tree.startswith(str(root)) and spec.objects.startswith(str(root)) and spec.params == (("w", "weights/w.pt"),)
    os.makedirs(root / str(driver.resolve()).lstrip("/"), exist_ok=True)
    monkeypatch.chdir(root / str(driver.resolve()).lstrip("/"))
    from behaviours import default_registry
    from bt_grasp.tree import load_tree

    tree = load_tree(spec.tree, default_registry())
    assert len(tree.files) == 2 and Path("weights/w.pt").read_bytes() == b"\x00weights"
    assert (Path(spec.objects) / "cube.obj").is_file()
