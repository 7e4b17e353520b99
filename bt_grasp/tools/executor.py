"""Where independent tasks run: this process, a pool of local processes, or a Ray cluster; results journaled as they finish.

``bt-grasp bench``, ``bt-grasp dataset ...`` (the simulated grasp trials
included) and the random fault soak are lists of tasks, each a pure function
of its argument (tree, scene, objects, seed, index ...).  An
:class:`Executor` runs a function over such a list and yields each result as
it finishes, in any order:

* :class:`LocalExecutor`: in this process with one worker, else a pool of
  spawned processes;
* :class:`RayExecutor`: tasks on a Ray cluster (``--ray auto`` starts or
  joins a local one, ``--ray ADDRESS`` joins a running one); Ray is the
  optional extra ``bt-grasp[ray]``.

Both keep at most one task per worker in flight, so that a task's time
counts from when it starts.  A task whose worker dies (a crash, a killed
process, a lost node) or that runs past ``time_limit`` seconds is tried
again, up to ``retries`` more times; then it is reported as a
:class:`TaskFailure`, never dropped.  A task that raises is reported at once
(it would raise again: tasks are deterministic).

:class:`Journal` is the resumable record of a run (``results.jsonl``): one
JSON line per finished task, appended and flushed as it arrives, so a rerun
after a lost worker or an interrupted driver runs only what is missing
(:func:`run_journaled`).  Failures go to ``failures.jsonl`` beside it and are
tried again by the next run.

A driver that is interrupted (:func:`handling_interrupts`: Ctrl-C raises
:class:`KeyboardInterrupt`, SIGTERM :class:`Terminated`, in its main thread)
stops its workers on the way out: a pool's processes are terminated and
joined (they ignore Ctrl-C themselves, which a terminal sends to all of
them, and leave it to the driver); on Ray the driver disconnects, which ends
its job's tasks (and a local cluster it started), or, on a connection its
caller made, cancels the tasks still pending.  A record is written with the signals held back (:func:`interrupts_deferred`),
so a journal line, and the files a record writes, are complete or absent.

Files a task reads (tree files, weights, scene files, user meshes) reach Ray
workers in a :class:`Bundle` put once into Ray's object store, not through a
shared file system: a worker unpacks it under its temporary directory,
mirroring the driver's absolute paths, and runs the task from the mirror of
the driver's working directory, so relative paths (``weights/detector.pt``)
and paths relative to a file (a tree's subtrees, a scene's meshes) resolve
as on the driver, and absolute paths in the task's argument are rewritten.
The project itself must be installed on every node (``pip install
'bt-grasp[ray]'``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import signal
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable, Hashable, Iterable, Iterator, Sequence
from contextlib import closing, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

#: Default wall-clock limit of one task, seconds, and how many times a task is tried again after its worker died or it timed out.
TIME_LIMIT, RETRIES = 900.0, 2
#: The name under which Ray runs the tasks (worker processes are titled ``ray::run_bundled`` while they run one).
RAY_TASK = "run_bundled"


class TaskTimeout(Exception):
    """A task ran past its time limit."""


@dataclass(frozen=True)
class TaskFailure:
    """A task that did not finish: why (``worker_died``, ``time_limit`` or the exception it raised) and how many times it was tried."""

    reason: str
    message: str
    tries: int


@dataclass
class ExecutorStats:
    """What an executor's runs cost beyond their results: tries again after a dead worker or a time-out, and tasks failed."""

    retried: int = 0
    failed: int = 0


# ----------------------------------------------------------------------------- interruption


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in a driver's main thread as Ctrl-C raises :class:`KeyboardInterrupt` (a subclass of it, so that whatever
    stops cleanly on Ctrl-C stops cleanly on SIGTERM too)."""

    def __init__(self, signum: int = signal.SIGTERM):
        super().__init__(f"received {signal.Signals(signum).name}")
        self.signum = signum


#: The signals :func:`handling_interrupts` turns into exceptions.
INTERRUPTS = (signal.SIGINT, signal.SIGTERM)
_deferred: dict[str, Any] = {"depth": 0, "pending": None, "received": None}


def _interrupt(signum: int) -> KeyboardInterrupt:
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def _on_interrupt(signum: int, frame: Any) -> None:
    _deferred["received"] = signum
    if _deferred["depth"]:
        _deferred["pending"] = _deferred["pending"] or signum  # the first one decides the exit code
        return
    raise _interrupt(signum)


@contextmanager
def handling_interrupts() -> Iterator[None]:
    """Within the block (in the main thread; elsewhere a no-op), SIGINT raises :class:`KeyboardInterrupt` and SIGTERM
    :class:`Terminated`, or after the :func:`interrupts_deferred` section that holds them back; the previous handlers afterwards."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.signal(s, _on_interrupt) for s in INTERRUPTS}
    _deferred["received"] = None
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)


def interrupted_by() -> int | None:
    """The last signal :func:`handling_interrupts` has caught in its current (or last) block, if any."""
    return _deferred["received"]


@contextmanager
def interrupts_deferred() -> Iterator[None]:
    """Hold back the interrupts of :func:`handling_interrupts` until the block ends (in the main thread), then raise the first."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _deferred["depth"] += 1
    try:
        yield
    finally:
        _deferred["depth"] -= 1
        if not _deferred["depth"] and _deferred["pending"] is not None:
            signum, _deferred["pending"] = _deferred["pending"], None
            raise _interrupt(signum)


def _reinstall_interrupts(previous: dict[int, Any]) -> None:
    """Put back :func:`handling_interrupts`' handlers where a library (``ray.init``) replaced them."""
    for s, handler in previous.items():
        if handler is _on_interrupt and signal.getsignal(s) is not _on_interrupt:
            signal.signal(s, _on_interrupt)


# ----------------------------------------------------------------------------- files for remote workers


@dataclass(frozen=True)
class Bundle:
    """Files tasks read, by the driver's absolute path, with the driver's working directory (see the module's description)."""

    files: tuple[tuple[str, bytes], ...]
    cwd: str
    digest: str

    @classmethod
    def of(cls, paths: Iterable[str | Path], cwd: str | Path | None = None) -> Bundle:
        """The files at ``paths`` (folders: every file below them); missing paths are skipped (the task reports them)."""
        found: dict[str, bytes] = {}
        for raw in paths:
            path = Path(raw).resolve()
            for file in sorted(p for p in path.rglob("*") if p.is_file()) if path.is_dir() else [path] if path.is_file() else []:
                found[file.as_posix()] = file.read_bytes()
        files = tuple(sorted(found.items()))
        digest = hashlib.sha256()
        for name, data in files:
            digest.update(name.encode() + b"\0" + hashlib.sha256(data).digest())
        return cls(files, Path(cwd or os.getcwd()).resolve().as_posix(), digest.hexdigest()[:16])

    @property
    def size(self) -> int:
        """Bytes of file content."""
        return sum(len(data) for _, data in self.files)

    def unpack(self, base: str | Path | None = None) -> Path:
        """Write the files under ``base`` (default: this machine's temporary folder) once per bundle; the root of the mirror."""
        root = Path(base or tempfile.gettempdir()) / "bt-grasp-bundles" / self.digest
        if not root.is_dir():
            root.parent.mkdir(parents=True, exist_ok=True)
            staging = Path(tempfile.mkdtemp(prefix=f"{self.digest}-", dir=root.parent))
            for name, data in self.files:
                target = staging / name.lstrip("/")
                target.parent.mkdir(parents=True, exist_ok=True)
                target.write_bytes(data)
            (staging / self.cwd.lstrip("/")).mkdir(parents=True, exist_ok=True)
            try:
                staging.rename(root)  # atomic: workers of one node unpacking at once keep one copy
            except OSError:
                import shutil

                shutil.rmtree(staging, ignore_errors=True)
        return root

    def relocate(self, value: Any, root: Path) -> Any:
        """``value`` with every absolute path of a bundled file or folder replaced by its mirror under ``root``
        (through dataclasses, tuples, lists and dicts)."""
        if isinstance(value, str):
            if os.path.isabs(value):
                name = Path(value).resolve().as_posix()
                if any(f == name or f.startswith(name.rstrip("/") + "/") for f, _ in self.files):
                    return str(root / name.lstrip("/"))
            return value
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return dataclasses.replace(value, **{f.name: self.relocate(getattr(value, f.name), root) for f in dataclasses.fields(value) if f.init})
        if isinstance(value, (tuple, list)):
            return type(value)(self.relocate(v, root) for v in value)
        if isinstance(value, dict):
            return {k: self.relocate(v, root) for k, v in value.items()}
        return value


# ----------------------------------------------------------------------------- running one task

_INITIALISED: set[Any] = set()


def _initialise(initializer: Callable[..., None] | None, initargs: tuple[Any, ...]) -> None:
    """Run a worker's initializer once per process."""
    if initializer is not None and (initializer, initargs) not in _INITIALISED:
        initializer(*initargs)
        _INITIALISED.add((initializer, initargs))


def _pool_initialise(initializer: Callable[..., None] | None, initargs: tuple[Any, ...]) -> None:
    """A pool worker's start: Ctrl-C is the driver's to handle (it terminates the workers), then the initializer."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _initialise(initializer, initargs)


@contextmanager
def _ctrl_c_held() -> Iterator[None]:
    """Block SIGINT while a pool may start a worker: the worker inherits the blocked signal, so a Ctrl-C that a terminal sends
    to it before its initializer ignores the signal cannot raise in it; the driver gets its own as the block ends."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _stop_pool(pool: Any) -> None:
    """Terminate a pool's worker processes at once (their tasks are lost, never journaled), join them, shut the pool down."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(5.0)
        if process.is_alive():
            process.kill()
            process.join()
    pool.shutdown(wait=True, cancel_futures=True)


def _raise_timeout(signum: int, frame: Any) -> None:
    raise TaskTimeout("the task ran past its time limit")


def call_with_limit(fn: Callable[[Any], Any], arg: Any, time_limit: float | None) -> Any:
    """``fn(arg)``, interrupted by :class:`TaskTimeout` after ``time_limit`` seconds (in a process's main thread; elsewhere unlimited)."""
    if not time_limit or threading.current_thread() is not threading.main_thread():
        return fn(arg)
    previous = signal.signal(signal.SIGALRM, _raise_timeout)
    signal.setitimer(signal.ITIMER_REAL, time_limit)
    try:
        return fn(arg)
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def _pool_task(fn: Callable[[Any], Any], arg: Any, time_limit: float | None) -> Any:
    return call_with_limit(fn, arg, time_limit)


def run_bundled(fn: Callable[[Any], Any], arg: Any, bundle: Bundle | None, initializer: Callable[..., None] | None,
                initargs: tuple[Any, ...]) -> Any:
    """Run one task on a Ray worker: unpack the bundle, work from the mirror of the driver's folder, ``fn(arg)``."""
    if bundle is not None:
        root = bundle.unpack()
        os.chdir(root / bundle.cwd.lstrip("/"))
        arg = bundle.relocate(arg, root)
    _initialise(initializer, initargs)
    return fn(arg)


# ----------------------------------------------------------------------------- executors


class Executor:
    """Runs ``fn`` over tasks; see the module's description.

    Attributes:
        remote: whether workers may be on other machines (and need a :class:`Bundle` of the files tasks read).

    Args:
        time_limit: wall-clock seconds one task may run (None: no limit).
        retries: tries again after a dead worker or a time-out, per task.
        initializer, initargs: run once in each worker process before its first task (imports, thread counts).
    """

    def __init__(self, time_limit: float | None = TIME_LIMIT, retries: int = RETRIES, initializer: Callable[..., None] | None = None,
                 initargs: tuple[Any, ...] = ()):
        if retries < 0:
            raise ValueError(f"retries must be at least 0, got {retries}")
        self.time_limit, self.retries = time_limit, retries
        self.initializer, self.initargs = initializer, initargs
        self.stats = ExecutorStats()

    remote = False

    @property
    def workers(self) -> int:
        """Tasks run at once."""
        raise NotImplementedError

    def map(self, fn: Callable[[Any], Any], args: Sequence[Any], bundle: Bundle | None = None) -> Iterator[tuple[int, Any]]:
        """``(i, fn(args[i]))`` as each task finishes, or ``(i, TaskFailure)``; ``bundle``: files for workers off this machine."""
        raise NotImplementedError

    def _retry_or_fail(self, i: int, tries: dict[int, int], reason: str, message: str, queue: deque[int]) -> TaskFailure | None:
        """Count a try of task ``i`` that died or timed out: queue it again, or its failure when it has had all its tries."""
        tries[i] = tries.get(i, 0) + 1
        if tries[i] <= self.retries:
            self.stats.retried += 1
            queue.append(i)
            return None
        self.stats.failed += 1
        return TaskFailure(reason, message, tries[i])

    def _raised(self, exc: BaseException) -> TaskFailure:
        self.stats.failed += 1
        return TaskFailure(type(exc).__name__, str(exc), 1)

    def close(self) -> None:
        """Release the workers (a no-op where there are none)."""


class LocalExecutor(Executor):
    """This process with one worker; else a pool of ``workers`` spawned processes, rebuilt when one dies."""

    def __init__(self, workers: int = 1, **kwargs: Any):
        super().__init__(**kwargs)
        if workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self._workers = workers
        self._pools: list[Any] = []

    @property
    def workers(self) -> int:
        return self._workers

    def map(self, fn: Callable[[Any], Any], args: Sequence[Any], bundle: Bundle | None = None) -> Iterator[tuple[int, Any]]:
        if self._workers == 1:
            yield from self._in_process(fn, args)
        else:
            yield from self._pooled(fn, args)

    def _in_process(self, fn: Callable[[Any], Any], args: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        _initialise(self.initializer, self.initargs)
        queue, tries = deque(range(len(args))), {}
        while queue:
            i = queue.popleft()
            try:
                result = call_with_limit(fn, args[i], self.time_limit)
            except TaskTimeout as exc:
                failure = self._retry_or_fail(i, tries, "time_limit", str(exc), queue)
                if failure is not None:
                    yield i, failure
                continue
            except Exception as exc:  # noqa: BLE001  (reported, with its type and message)
                yield i, self._raised(exc)
                continue
            yield i, result

    def _pooled(self, fn: Callable[[Any], Any], args: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        import multiprocessing
        from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
        from concurrent.futures.process import BrokenProcessPool

        def new_pool() -> ProcessPoolExecutor:
            made = ProcessPoolExecutor(max_workers=self._workers, mp_context=multiprocessing.get_context("spawn"), initializer=_pool_initialise,
                                       initargs=(self.initializer, self.initargs))
            self._pools.append(made)
            return made

        queue, tries = deque(range(len(args))), {}
        running: dict[Future[Any], int] = {}
        pool = new_pool()
        try:
            while queue or running:
                while queue and len(running) < self._workers:
                    i = queue.popleft()
                    with _ctrl_c_held():
                        running[pool.submit(_pool_task, fn, args[i], self.time_limit)] = i
                finished, _ = wait(running, return_when=FIRST_COMPLETED)
                broken = False
                for future in finished:
                    i = running.pop(future)
                    try:
                        result = future.result()
                    except BrokenProcessPool as exc:
                        broken = True
                        failure = self._retry_or_fail(i, tries, "worker_died", str(exc) or "a worker process died", queue)
                    except TaskTimeout as exc:
                        failure = self._retry_or_fail(i, tries, "time_limit", str(exc), queue)
                    except Exception as exc:  # noqa: BLE001
                        failure = self._raised(exc)
                    else:
                        yield i, result
                        continue
                    if failure is not None:
                        yield i, failure
                if broken:  # every task in flight went down with the pool; a new pool runs them again
                    for future, i in list(running.items()):
                        failure = self._retry_or_fail(i, tries, "worker_died", "a worker process died", queue)
                        if failure is not None:
                            yield i, failure
                    running.clear()
                    pool.shutdown(wait=False, cancel_futures=True)
                    self._pools.remove(pool)
                    pool = new_pool()
        except BaseException:  # interrupted (or the consumer stopped early): the workers go now, not after their tasks
            with interrupts_deferred():
                _stop_pool(pool)
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
            if pool in self._pools:
                self._pools.remove(pool)

    def close(self) -> None:
        """Terminate the workers of a pool still open (a ``map`` left unfinished and not closed)."""
        while self._pools:
            with interrupts_deferred():
                _stop_pool(self._pools.pop())


class RayExecutor(Executor):
    """Tasks on a Ray cluster, one CPU each (see :class:`Executor` for the other arguments).

    Args:
        address: ``auto`` (join the cluster started on this machine or
            ``RAY_ADDRESS``, else start a local one) or a cluster's address.
        workers: most tasks in flight (default: the cluster's CPUs); when
            ``auto`` starts a local cluster, its CPUs.
    """

    remote = True

    def __init__(self, address: str = "auto", workers: int | None = None, **kwargs: Any):
        super().__init__(**kwargs)
        try:
            import ray
        except ImportError:
            raise RuntimeError("--ray needs Ray: pip install 'bt-grasp[ray]'") from None
        self._ray = ray
        self._started = False
        previous = {s: signal.getsignal(s) for s in INTERRUPTS} if threading.current_thread() is threading.main_thread() else {}
        if not ray.is_initialized():
            options: dict[str, Any] = {"address": None if address == "auto" else address, "include_dashboard": False, "log_to_driver": False,
                                       "configure_logging": False}
            try:  # num_cpus sizes the local cluster that 'auto' starts when none is running
                ray.init(**options, num_cpus=workers if address == "auto" else None)
            except ValueError:  # 'auto' joined a running cluster, which refuses num_cpus: it has its own CPUs
                ray.init(**options)
            self._started = True
            _reinstall_interrupts(previous)  # ray.init makes SIGTERM a sys.exit
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self._workers = max(min(workers or cpus, cpus), 1)

    @property
    def workers(self) -> int:
        return self._workers

    def map(self, fn: Callable[[Any], Any], args: Sequence[Any], bundle: Bundle | None = None) -> Iterator[tuple[int, Any]]:
        ray = self._ray
        from ray.exceptions import RayTaskError

        task = ray.remote(num_cpus=1, max_retries=0)(run_bundled)
        bundle_ref = ray.put(bundle)
        queue, tries = deque(range(len(args))), {}
        running: dict[Any, tuple[int, float]] = {}
        try:
            while queue or running:
                while queue and len(running) < self._workers:
                    i = queue.popleft()
                    running[task.remote(fn, args[i], bundle_ref, self.initializer, self.initargs)] = (i, time.monotonic())
                wait_s = None
                if self.time_limit:
                    wait_s = max(min(start + self.time_limit for _, start in running.values()) - time.monotonic(), 0.0)
                try:
                    ready, _ = ray.wait(list(running), num_returns=1, timeout=wait_s)
                except KeyboardInterrupt as exc:  # Ray raises its own for any signal that interrupts the wait: say which it was
                    if interrupted_by() == signal.SIGTERM and not isinstance(exc, Terminated):
                        raise Terminated() from None
                    raise
                for ref in ready:
                    i, _ = running.pop(ref)
                    try:
                        result = ray.get(ref)
                    except RayTaskError as exc:
                        failure: TaskFailure | None = self._raised(exc.cause if exc.cause is not None else exc)
                    except (ray.exceptions.RayError, OSError) as exc:  # the worker, its node or its object died
                        failure = self._retry_or_fail(i, tries, "worker_died", f"{type(exc).__name__}: {str(exc).splitlines()[0]}", queue)
                    else:
                        yield i, result
                        continue
                    if failure is not None:
                        yield i, failure
                if self.time_limit:
                    now = time.monotonic()
                    for ref, (i, start) in list(running.items()):
                        if now - start >= self.time_limit:
                            ray.cancel(ref, force=True)  # kills the worker running it
                            del running[ref]
                            failure = self._retry_or_fail(i, tries, "time_limit", f"the task ran past its time limit ({self.time_limit:g} s)", queue)
                            if failure is not None:
                                yield i, failure
        finally:  # done, or interrupted: what is still in flight is cancelled (force: its worker process is killed)
            if running:
                with interrupts_deferred():
                    self._cancel(list(running))

    def _cancel(self, refs: list[Any]) -> None:
        """End the tasks of ``refs`` that have not finished.  Where this executor connected to Ray, it disconnects (:meth:`close`),
        which ends the job's tasks with it (and a local cluster it started); cancelling a task just as it finishes can abort the
        driver (Ray's "it != submissible_tasks_.end()" check).  On the caller's connection, the tasks still pending are cancelled."""
        if self._started:
            self._ray.shutdown()
            self._started = False
            return
        _, pending = self._ray.wait(refs, num_returns=len(refs), timeout=0)
        for ref in pending:
            self._ray.cancel(ref, force=True)

    def close(self) -> None:
        if self._started:
            with interrupts_deferred():
                self._ray.shutdown()


def make_executor(workers: int | None = None, ray: str | None = None, **kwargs: Any) -> Executor:
    """A :class:`RayExecutor` at ``ray`` when it is given (``workers``: tasks at once, default the cluster's CPUs), else a
    :class:`LocalExecutor` of ``workers`` processes (default 1)."""
    if ray:
        return RayExecutor(ray, workers=workers, **kwargs)
    return LocalExecutor(workers or 1, **kwargs)


# ----------------------------------------------------------------------------- the journal


class Journal:
    """A resumable JSON-lines record of finished tasks (``results.jsonl``) and of the tasks that failed (``failures.jsonl`` beside it).

    Args:
        path: the results file.
        key: a record's identity (what a rerun compares to know a task is done).
    """

    def __init__(self, path: str | Path, key: Callable[[dict[str, Any]], Hashable]):
        self.path = Path(path)
        self.failures_path = self.path.with_name("failures.jsonl")
        self.key = key
        self.records = read_jsonl(self.path)
        self.done = {key(r) for r in self.records}

    def run(self, tasks: Sequence[Any], task_key: Callable[[Any], Hashable], fn: Callable[[Any], Any], executor: Executor,
            record: Callable[[Any, Any], dict[str, Any]], bundle: Bundle | None = None,
            on_record: Callable[[dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
        """Run the ``tasks`` not yet done (by ``task_key``) on ``executor``; append ``record(task, result)`` for each as it finishes.

        Returns:
            The failures of this run (also in ``failures.jsonl``: ``key``, ``reason``, ``message``, ``tries``).
        """
        todo = [t for t in tasks if task_key(t) not in self.done]
        failures = []
        torn = self.path.is_file() and self.path.stat().st_size > 0 and not self.path.read_bytes().endswith(b"\n")
        with self.path.open("a", encoding="utf-8") as sink:
            if torn:
                sink.write("\n")  # end the line a killed run was writing, so the next record starts cleanly
            with closing(executor.map(fn, todo, bundle)) as finished:  # closed at once when interrupted: its workers stop
                for i, result in finished:
                    if isinstance(result, TaskFailure):
                        key = task_key(todo[i])
                        failures.append({"key": list(key) if isinstance(key, tuple) else key, **dataclasses.asdict(result)})
                        continue
                    with interrupts_deferred():  # the record's files and its line, whole or not at all
                        row = record(todo[i], result)
                        sink.write(json.dumps(row) + "\n")
                        sink.flush()
                        self.records.append(row)
                        self.done.add(self.key(row))
                    if on_record is not None:
                        on_record(row)
        if failures or self.failures_path.is_file():
            from bt_grasp.files import write_text

            write_text(self.failures_path, "".join(json.dumps(f) + "\n" for f in failures))
        return failures


def read_jsonl(path: Path) -> list[dict[str, Any]]:
    """The records of a JSON-lines file (a torn last line from a killed run is ignored; no file: none)."""
    if not path.is_file():
        return []
    records = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return records


def report_failures(failures: Sequence[dict[str, Any]], journal: Journal, stream: TextIO) -> None:
    """Say on ``stream`` which tasks failed and where they are listed."""
    if failures:
        reasons = ", ".join(sorted({f["reason"] for f in failures}))
        stream.write(f"{len(failures)} task(s) failed ({reasons}): listed in {journal.failures_path}; a rerun with the same --out tries them again\n")
        stream.flush()
