"""Clean shutdown: SIGINT or SIGTERM to a driver (bench, data sets, the soak, training) stops its workers, local or on Ray, leaves
its journal resumable (only whole records, files written whole), and exits 130 or 143 with one line on stderr and no traceback.

The drivers run as subprocesses in their own session, so that every process they start (workers, the multiprocessing resource
tracker) shares their process group, and the group is checked to be empty after they exit."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from bt_grasp.tools.executor import (
    Journal, LocalExecutor, Terminated, handling_interrupts, interrupted_by, interrupts_deferred,
)
from conftest import REPO, ray_workers_running_a_task

ORACLE = str(REPO / "trees" / "oracle_tabletop.yaml")


def group(pgid: int) -> list[str]:
    """The live processes (zombies aside) of a process group, as ``ps`` shows them."""
    ps = subprocess.run(["ps", "-ww", "-eo", "pid=,pgid=,stat=,args="], capture_output=True, text=True, check=True).stdout
    rows = [line.split(None, 3) for line in ps.splitlines()]
    return [" ".join(r) for r in rows if len(r) == 4 and int(r[1]) == pgid and not r[2].startswith("Z")]


def left_after(pgid: int, wait_s: float = 30.0) -> list[str]:
    """The processes of the group still there after at most ``wait_s`` seconds."""
    deadline = time.monotonic() + wait_s
    while (alive := group(pgid)) and time.monotonic() < deadline:
        time.sleep(0.1)
    return alive


class Driver:
    """``bt-grasp ARGS`` in a new session, its stderr collected line by line as it comes."""

    def __init__(self, *args: str):
        self.proc = subprocess.Popen([sys.executable, "-m", "bt_grasp.tools.cli", *args], cwd=REPO, start_new_session=True,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                     env={**os.environ, "PYTHONUNBUFFERED": "1"})
        self.lines: list[str] = []
        self._reader = threading.Thread(target=lambda: self.lines.extend(self.proc.stderr), daemon=True)
        self._reader.start()

    def wait_for(self, ready, what: str, timeout: float = 120.0) -> None:
        deadline = time.monotonic() + timeout
        while not ready():
            assert self.proc.poll() is None, f"the driver ended (exit {self.proc.returncode}) before {what}:\n{''.join(self.lines)}"
            assert time.monotonic() < deadline, f"no {what} after {timeout:g} s"
            time.sleep(0.05)

    def kill(self) -> None:
        """Whatever of the driver's group is still running, killed (a test that failed leaves nothing behind)."""
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=30)

    def stop(self, signum: int) -> tuple[int, str]:
        """Send ``signum``; the exit code and the stderr once it ended."""
        os.kill(self.proc.pid, signum)
        code = self.proc.wait(timeout=60)
        self._reader.join(10)
        return code, "".join(self.lines)


@pytest.fixture
def driver():
    """driver(*args) -> a :class:`Driver` of ``bt-grasp ARGS``, its process group killed at the end of the test."""
    started: list[Driver] = []

    def start(*args: str) -> Driver:
        started.append(Driver(*args))
        return started[-1]

    yield start
    for each in started:
        each.kill()


def journal_lines(path: Path) -> list[dict]:
    """Every line of a journal, each of which must be a whole record."""
    return [json.loads(line) for line in path.read_text().splitlines()] if path.is_file() else []


def assert_stopped_cleanly(run: Driver, code: int, err: str, signum: int) -> None:
    assert code == 128 + signum, err
    assert "Traceback" not in err and "leaked" not in err and "resource_tracker" not in err, err
    said = [line for line in err.splitlines() if line.startswith("bt-grasp:")]
    word = "interrupted (SIGINT)" if signum == signal.SIGINT else "terminated (SIGTERM)"
    assert len(said) == 1 and word in said[0] and err.rstrip().endswith(said[0]), err
    assert left_after(run.proc.pid) == [], "processes of the driver still running"


def no_temporary_files(out: Path) -> list[Path]:
    return [p for p in out.rglob(".*") if ".tmp-" in p.name]


def rerun(*args: str) -> subprocess.CompletedProcess:
    done = subprocess.run([sys.executable, "-m", "bt_grasp.tools.cli", *args], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return done


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_an_interrupted_detection_set_stops_its_workers_and_a_rerun_completes_it(tmp_path, driver, signum):
    images = 8
    args = ("dataset", "detection", "--images", str(images), "--workers", "2", "--out", str(tmp_path))
    journal = tmp_path / "samples.jsonl"
    run = driver(*args)
    run.wait_for(lambda: journal.is_file() and journal.read_text().count("\n") >= 1, "sample in the journal")
    code, err = run.stop(signum)
    assert_stopped_cleanly(run, code, err, signum)
    before = journal_lines(journal)
    assert 1 <= len(before) < images and not no_temporary_files(tmp_path)
    for row in before:  # a record's files are all there
        assert all((tmp_path / row[k]).is_file() for k in ("file_name", "depth_file", "label_file"))
    rerun(*args)
    indices = [r["index"] for r in journal_lines(journal)]
    assert sorted(indices) == list(range(images)), "every sample once"
    assert indices[: len(before)] == [r["index"] for r in before]  # kept, not made again
    assert len(json.loads((tmp_path / "annotations.json").read_text())["images"]) == images
    assert len(list((tmp_path / "images").glob("*.png"))) == images and not no_temporary_files(tmp_path)


def test_an_interrupted_bench_stops_its_workers_and_a_rerun_completes_it(tmp_path, driver):
    args = ("bench", "--tree", ORACLE, "--scene", "tabletop", "--classes", "vase,part_3", "--trials-per-object", "2", "--workers", "2",
            "--out", str(tmp_path))
    journal = tmp_path / "results.jsonl"
    run = driver(*args)
    run.wait_for(lambda: journal.is_file() and journal.read_text().count("\n") >= 1, "attempt in the journal")
    code, err = run.stop(signal.SIGTERM)
    assert_stopped_cleanly(run, code, err, signal.SIGTERM)
    before = journal_lines(journal)
    assert 1 <= len(before) < 4 and not (tmp_path / "report.md").exists()
    rerun(*args)
    keys = [(r["object"], r["index"]) for r in journal_lines(journal)]
    assert sorted(keys) == [(o, i) for o in ("part_3", "vase") for i in range(2)], "every attempt once"
    assert json.loads((tmp_path / "report.json").read_text())["trees"]["oracle_tabletop"]["attempts"] == 4


def test_an_interrupted_soak_stops_its_workers(driver):
    run = driver("scenario", "--random", "20", "--seed", "0", "--workers", "2")
    run.wait_for(lambda: sum("spawn_main" in p for p in group(run.proc.pid)) == 2, "two workers")
    time.sleep(1.0)  # well into the first runs
    code, err = run.stop(signal.SIGTERM)
    assert_stopped_cleanly(run, code, err, signal.SIGTERM)


def test_interrupted_training_leaves_the_previous_weights(tmp_path, driver):
    pytest.importorskip("torch")
    rng = np.random.default_rng(0)
    n = 64  # one batch an epoch: a report every few tenths of a second
    np.savez_compressed(tmp_path / "trials.npz", points=rng.normal(0.0, 0.01, (n, 256, 3)).astype(np.float16), widths=np.full(n, 0.04),
                        labels=rng.random(n) < 0.5, scores=np.zeros(n), objects=np.array(["blob"] * n), poses=np.tile(np.eye(4), (n, 1, 1)),
                        object_poses=np.tile(np.eye(4), (n, 1, 1)))
    weights = tmp_path / "evaluator.pt"
    weights.write_bytes(b"the previous weights")
    run = driver("train", "evaluator", "--data", str(tmp_path), "--out", str(weights), "--epochs", "40")
    run.wait_for(lambda: any(re.match(r"train evaluator: [1-9]\d*/40 epochs", line) for line in run.lines), "epoch reported")
    code, err = run.stop(signal.SIGINT)
    assert_stopped_cleanly(run, code, err, signal.SIGINT)
    assert weights.read_bytes() == b"the previous weights" and not no_temporary_files(tmp_path)
    assert not (tmp_path / "evaluator.pt.md").exists()


# ----------------------------------------------------------------------------- in this process


def _signal_soon(signum: int, when, timeout: float = 60.0) -> threading.Thread:
    """Send ``signum`` to this process once ``when()`` holds (from a thread; the main thread handles it)."""

    def send() -> None:
        deadline = time.monotonic() + timeout
        while not when() and time.monotonic() < deadline:
            time.sleep(0.02)
        os.kill(os.getpid(), signum)

    thread = threading.Thread(target=send, daemon=True)
    thread.start()
    return thread


def test_a_signal_in_a_deferred_section_is_raised_when_it_ends():
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with handling_interrupts():
        reached = []
        with pytest.raises(Terminated):
            with interrupts_deferred():
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.05)  # the handler has run: held back
                reached.append("end of the section")
        assert reached == ["end of the section"] and interrupted_by() == signal.SIGTERM
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
    assert {s: signal.getsignal(s) for s in before} == before  # put back as they were


def test_an_interrupted_journal_holds_whole_records_and_a_pool_stops_at_once(tmp_path):
    journal = Journal(tmp_path / "results.jsonl", lambda r: r["x"])
    executor = LocalExecutor(2)
    slow = [0.01, 0.01] + [30.0] * 4

    def record(x: float, result: None) -> dict:
        return {"x": x}

    start = time.monotonic()
    with handling_interrupts(), pytest.raises(Terminated):
        _signal_soon(signal.SIGTERM, lambda: len(journal.records) == 2)
        journal.run(slow, lambda x: x, time.sleep, executor, record)
    assert time.monotonic() - start < 20, "the workers were waited for, not stopped"
    assert [r["x"] for r in journal_lines(tmp_path / "results.jsonl")] == [0.01, 0.01]
    import multiprocessing

    assert multiprocessing.active_children() == []


@pytest.mark.parametrize("connected", [True, False], ids=["its own connection", "the caller's connection"])
def test_an_interrupted_map_on_ray_ends_its_tasks(connected):
    """An executor that connected to Ray disconnects (the job's tasks end with it); on the caller's connection it cancels its tasks."""
    ray = pytest.importorskip("ray")
    from bt_grasp.tools.executor import RayExecutor

    if not connected:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False)
    with handling_interrupts():
        executor = RayExecutor("auto", workers=2)
        try:
            _signal_soon(signal.SIGTERM, lambda: len(ray_workers_running_a_task()) == 2)
            with pytest.raises(Terminated):  # not ray.init's SystemExit, nor Ray's own KeyboardInterrupt
                list(executor.map(time.sleep, [30.0] * 3))
            assert ray.is_initialized() != connected
            deadline = time.monotonic() + 10
            while ray_workers_running_a_task() and time.monotonic() < deadline:
                time.sleep(0.1)
            assert ray_workers_running_a_task() == [], "tasks still running on the cluster"
        finally:
            executor.close()
            ray.shutdown()
