"""Where a behaviour's computation runs: off the tick on the wall clock, in the tick on the simulated clock.

A leaf never computes in ``update``: it hands a zero-argument callable to the
run's :class:`Work` (:meth:`Work.submit`), keeps the :class:`Job`, and polls
:meth:`Job.done` on later ticks (see :class:`~bt_grasp.tree.leaf.ComputeLeaf`).
The runner chooses the kind of work for its clock:

* :class:`ThreadWork` (the wall clock, a real cell): jobs run on a worker
  thread while the tree keeps ticking at its rate, so a protective stop or a
  slip that arrives while a grasp is being planned is acted on at the next
  tick.
* :class:`InlineWork` (the simulated clock): a job runs at once, inside the
  tick that submits it, so that a run is a pure function of its seed however
  long the computation takes on this machine; the benches still count the
  wall time it took (the leaf's ``busy_s``).  ``latency`` models a slow
  planner deterministically: a job's result is released that many seconds of
  the run's clock after it was submitted (the scenarios use it to put a fault
  in the middle of planning).

A job's callable must not touch the blackboard: it gets, by value, what the
leaf read on the tick.  One that reads a device (a camera frame) or the
simulator is submitted ``on_main``: it runs on the runner's thread between
ticks.  Cancelling a job (the leaf was halted) drops its result; a job that
has not started yet never runs.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping
from typing import Any, Protocol

from bt_grasp.clock import Clock


class Job:
    """One submitted computation.

    Attributes:
        stage: the pipeline stage it counts towards (the submitting leaf's ``stage``).
        seconds: wall time the callable ran, once done (0 before).
        off_tick: whether it ran outside the tick (a worker thread): its time is then
            not part of the tick's own time and the leaf adds it to its ``busy_s``.
    """

    def __init__(self, stage: str = "", off_tick: bool = False):
        self.stage = stage
        self.seconds = 0.0
        self.off_tick = off_tick
        self._cancelled = threading.Event()
        self._done = threading.Event()
        self._value: Any = None
        self._error: BaseException | None = None

    def _run(self, fn: Callable[[], Any]) -> None:
        if self._cancelled.is_set():
            self._done.set()
            return
        start = time.perf_counter()
        try:
            self._value = fn()
        except BaseException as exc:  # handed to the polling leaf, which contains it
            self._error = exc
        self.seconds = time.perf_counter() - start
        self._done.set()

    def done(self) -> bool:
        """Whether the result (or the error) is ready."""
        return self._done.is_set()

    def result(self) -> Any:
        """The callable's return value; re-raises what it raised.

        Raises:
            RuntimeError: the job is not done yet, or was cancelled.
        """
        if self._cancelled.is_set():
            raise RuntimeError("the job was cancelled")
        if not self._done.is_set():
            raise RuntimeError("the job is not done yet: poll done() first")
        if self._error is not None:
            raise self._error
        return self._value

    def cancel(self) -> None:
        """Drop the result; a job that has not started never runs."""
        self._cancelled.set()

    @property
    def cancelled(self) -> bool:
        return self._cancelled.is_set()


class Work(Protocol):
    """Runs the jobs of one run's behaviours."""

    def submit(self, fn: Callable[[], Any], stage: str = "", on_main: bool = False) -> Job:
        """Start ``fn`` (no arguments); poll the returned job.  ``on_main``: ``fn`` reads a device or the simulator, so it
        runs on the runner's thread, between ticks, never on a worker."""
        ...

    def idle(self) -> None:
        """Run the jobs that must run on the runner's thread (the runner calls this between ticks)."""
        ...

    def close(self) -> None:
        """Cancel what has not started and release the workers."""
        ...


class InlineWork:
    """Jobs run inside the submitting tick (deterministic; the simulated clock's default).

    Args:
        clock: the run's clock, needed when ``latency`` is given.
        latency: stage -> seconds of the run's clock before a job's result is
            released (``"*"`` for every stage); default none.
    """

    def __init__(self, clock: Clock | None = None, latency: Mapping[str, float] | None = None):
        self.latency = {str(k): float(v) for k, v in (latency or {}).items()}
        for stage, seconds in self.latency.items():
            if not seconds >= 0.0:
                raise ValueError(f"latency of stage '{stage}' must be at least 0 seconds, got {seconds}")
        if self.latency and clock is None:
            raise ValueError("InlineWork with a latency needs the run's clock")
        self.clock = clock

    def submit(self, fn: Callable[[], Any], stage: str = "", on_main: bool = False) -> Job:
        delay = self.latency.get(stage, self.latency.get("*", 0.0))
        if delay > 0.0:
            assert self.clock is not None
            return _DelayedJob(fn, stage, self.clock, self.clock.now() + delay)
        job = Job(stage)
        job._run(fn)
        return job

    def idle(self) -> None:
        pass

    def close(self) -> None:
        pass


class _DelayedJob(Job):
    """An inline job whose result is released at a time of the run's clock."""

    def __init__(self, fn: Callable[[], Any], stage: str, clock: Clock, release_at: float):
        super().__init__(stage)
        self._run(fn)
        self._clock, self._release_at = clock, release_at

    def done(self) -> bool:
        return self._clock.now() >= self._release_at - 1e-9 and super().done()

    def result(self) -> Any:
        if not self.done() and not self.cancelled:
            raise RuntimeError("the job is not done yet: poll done() first")
        return super().result()


class ThreadWork:
    """Jobs run on a worker thread while the tree ticks (the wall clock's default); a device's jobs run on the runner's
    thread between ticks (:meth:`idle`), since neither a driver nor pybullet may be called from two threads.

    numpy, numba's compiled kernels and torch release the interpreter lock in
    their heavy loops, so the tick thread gets it back within the
    interpreter's switch interval (set to 1 ms while jobs run).  The worker is
    a daemon thread: a job still running when the run ends (it was cancelled,
    or the process was interrupted) never holds the process up.
    """

    #: The interpreter's thread switch interval while jobs run, seconds.
    SWITCH_INTERVAL = 0.001

    def __init__(self) -> None:
        import queue

        self._queue: queue.SimpleQueue[tuple[Job, Callable[[], Any]] | None] = queue.SimpleQueue()
        self._main: list[tuple[Job, Callable[[], Any]]] = []
        self._thread: threading.Thread | None = None
        self._switch: _SwitchInterval | None = None

    def submit(self, fn: Callable[[], Any], stage: str = "", on_main: bool = False) -> Job:
        job = Job(stage, off_tick=True)
        if on_main:
            self._main.append((job, fn))
            return job
        if self._thread is None:
            self._switch = _SwitchInterval(self.SWITCH_INTERVAL)
            self._thread = threading.Thread(target=self._serve, name="bt-grasp-work", daemon=True)
            self._thread.start()
        self._queue.put((job, fn))
        return job

    def _serve(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            job, fn = item
            job._run(fn)  # a cancelled job that had not started returns at once

    def idle(self) -> None:
        pending, self._main = self._main, []
        for job, fn in pending:
            job._run(fn)

    def close(self) -> None:
        for job, _ in self._main:
            job.cancel()
        self._main = []
        if self._thread is not None:
            self._queue.put(None)
        if self._switch is not None:
            self._switch.restore()
            self._switch = None


class _SwitchInterval:
    """Sets the interpreter's thread switch interval, and puts the old one back."""

    def __init__(self, seconds: float):
        import sys

        self._sys, self._old = sys, sys.getswitchinterval()
        sys.setswitchinterval(min(self._old, seconds))

    def restore(self) -> None:
        self._sys.setswitchinterval(self._old)


def work_for(clock: Clock) -> Work:
    """The work a run on ``clock`` uses by default: threads on a real-time clock, inline otherwise."""
    return ThreadWork() if getattr(clock, "realtime", False) else InlineWork(clock)
