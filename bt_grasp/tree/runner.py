"""Tick a loaded tree against a clock until it finishes, is interrupted, or hits a limit.

The :class:`Runner` owns one run: its blackboard, its clock, its event stream
(see :mod:`bt_grasp.tree.runlog`) and its result.  It never crashes on a
behaviour's fault: leaves contain their own exceptions (see
:class:`~bt_grasp.tree.leaf.Leaf`), and anything that still escapes a tick is
recorded as an ``EXCEPTION`` failure of the root, after the running
behaviours have been terminated.  Ctrl-C (``KeyboardInterrupt``) stops the
tree the same way, so every running behaviour's ``terminate`` is called
before the process exits.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from py_trees.common import Status

from bt_grasp.tree.blackboard import Blackboard
from bt_grasp.clock import Clock, SimulatedClock
from bt_grasp.tree.errors import ErrorCode, NodeFailure
from bt_grasp.tree.loader import LoadedTree
from bt_grasp.tree.runlog import RunFolder, summarise
from bt_grasp.tree.work import Work, work_for

Listener = Callable[[dict[str, Any]], None]


@dataclass
class NodeStats:
    """What one node did during a run.

    Attributes:
        ticks: ticks in which the node was ticked.
        successes: activations that ended in SUCCESS.
        failures: activations that ended in FAILURE.
        busy_s: wall time in seconds spent in the node's own code, its
            descendants' included.
    """

    ticks: int = 0
    successes: int = 0
    failures: int = 0
    busy_s: float = 0.0


@dataclass
class RunResult:
    """The outcome of a run.

    Attributes:
        status: ``SUCCESS`` or ``FAILURE``; ``INVALID`` when the run was
            interrupted or hit a limit (the tree was stopped).
        error: the typed reason of a failure (``NONE`` on success).
        node: path of the node that failed (``""`` on success).
        message: the failing node's explanation.
        ticks: ticks run.
        time: seconds of the run's clock from the first tick to the last.
        stats: per-node statistics by path.
        exceptions: every exception a behaviour raised during the run.
    """

    status: str
    error: ErrorCode = ErrorCode.NONE
    node: str = ""
    message: str = ""
    ticks: int = 0
    time: float = 0.0
    stats: dict[str, NodeStats] = field(default_factory=dict)
    exceptions: list[NodeFailure] = field(default_factory=list)

    @property
    def succeeded(self) -> bool:
        return self.status == "SUCCESS"

    @property
    def exit_code(self) -> int:
        """0 success, 1 the tree failed, 130 interrupted."""
        if self.succeeded:
            return 0
        return 130 if self.error is ErrorCode.INTERRUPTED else 1

    def to_dict(self, with_stats: bool = False) -> dict[str, Any]:
        """The deterministic part of the result (statistics' wall times only on request)."""
        out: dict[str, Any] = {
            "status": self.status,
            "error": self.error.value,
            "node": self.node,
            "message": self.message,
            "ticks": self.ticks,
            "time": round(self.time, 9),
            "exceptions": [{"path": e.path, "message": e.message} for e in self.exceptions],
        }
        if with_stats:
            out["stats"] = {path: asdict(s) for path, s in self.stats.items()}
        return out


class Runner:
    """Runs one tree.

    Args:
        tree: the loaded tree.
        clock: the time source (default: a :class:`SimulatedClock`).
        tick_rate: ticks per second of the clock.
        max_ticks: stop after this many ticks (``None``: no limit).
        max_time: stop when the clock has advanced this many seconds.
        seed: seed handed to every behaviour's ``setup`` (their random streams).
        setup_kwargs: more keyword arguments for every node's ``setup``
            (a cell passes its devices this way).
        folder: the run's own folder, where its leaves draw their pictures
            (given to every node's ``setup`` as ``run_folder``; each picture
            becomes a ``picture`` event after its tick's); None: the run has
            none, and such leaves draw nothing.
        listeners: callables given every event (a run log, a text printer).
        work: where the behaviours' computations run (default: worker threads on
            a real-time clock, such as the wall clock; inline, within the tick,
            on a simulated one, so that the run is deterministic).  The runner
            closes it when the run ends.
        on_tick: called with each tick's wall duration in seconds (the time
            the tree's tick itself took, for benchmarks).
    """

    def __init__(
        self,
        tree: LoadedTree,
        clock: Clock | None = None,
        *,
        tick_rate: float = 10.0,
        max_ticks: int | None = None,
        max_time: float | None = None,
        seed: int = 0,
        setup_kwargs: dict[str, Any] | None = None,
        listeners: list[Listener] | None = None,
        work: Work | None = None,
        on_tick: Callable[[float], None] | None = None,
        folder: RunFolder | None = None,
    ):
        if not (isinstance(tick_rate, (int, float)) and math.isfinite(tick_rate) and tick_rate > 0):
            raise ValueError(f"tick_rate must be a finite number above 0, got {tick_rate}")
        if max_ticks is not None and not (isinstance(max_ticks, int) and max_ticks >= 1):
            raise ValueError(f"max_ticks must be a whole number of at least 1, got {max_ticks}")
        if max_time is not None and not (isinstance(max_time, (int, float)) and math.isfinite(max_time) and max_time > 0):
            raise ValueError(f"max_time must be a finite number of seconds above 0, got {max_time}")
        self.tree = tree
        self.clock: Clock = clock if clock is not None else SimulatedClock()
        self.tick_rate = float(tick_rate)
        self.max_ticks = max_ticks
        self.max_time = max_time
        self.seed = seed
        self.setup_kwargs = dict(setup_kwargs or {})
        self.listeners = list(listeners or [])
        self.work: Work = work if work is not None else work_for(self.clock)
        self.on_tick = on_tick
        self.folder = folder
        self.blackboard = Blackboard(tree.blackboard)
        self._writes: list[list[Any]] = []
        self._listener_error: Exception | None = None
        self._depth = [n.depth for n in tree.nodes]
        self._paths = [n.path for n in tree.nodes]
        last_at_depth: dict[int, int] = {}
        self._parent = []
        for i, depth in enumerate(self._depth):
            self._parent.append(last_at_depth.get(depth - 1, -1))
            last_at_depth[depth] = i

    def _emit(self, event: dict[str, Any]) -> None:
        """Give ``event`` to every listener; one that raises (the text's stream closed, a full disk) is dropped and the run
        stops at the end of the tick, its running behaviours terminated, the others still given the end event; the first
        listener error is raised by :meth:`run` once the run has ended."""
        for listener in list(self.listeners):
            try:
                listener(event)
            except Exception as exc:
                self.listeners.remove(listener)
                if self._listener_error is None:
                    self._listener_error = exc

    def _start_event(self) -> dict[str, Any]:
        tree = self.tree
        return {
            "event": "start", "tree": tree.name, "file": tree.file, "seed": self.seed, "tick_rate": self.tick_rate,
            "nodes": [node.to_dict() for node in tree.nodes],
            "blackboard": {k: summarise(v) for k, v in sorted(tree.blackboard.items())},
        }

    def abandon(self, message: str = "interrupted before the first tick") -> RunResult:
        """The run stopped before it began (Ctrl-C while the cell was made): its start and end events, nothing set up or ticked."""
        n = len(self.tree.objects)
        self._emit(self._start_event())
        result = RunResult("INVALID", ErrorCode.INTERRUPTED, self._paths[0], message)
        self.work.close()
        self._finish(result, [0] * n, [0] * n, [0] * n)
        return result

    def _on_write(self, key: str, value: Any) -> None:
        self._writes.append([key, summarise(value)])

    def _setup(self) -> NodeFailure | None:
        kwargs = {"blackboard": self.blackboard, "clock": self.clock, "seed": self.seed, "work": self.work, "run_folder": self.folder,
                  **self.setup_kwargs}
        for path, node in zip(self._paths, self.tree.objects):
            try:
                node.setup(**kwargs)
            except Exception as exc:
                return NodeFailure(ErrorCode.EXCEPTION, f"{type(exc).__name__} in setup(): {exc}", path)
        return None

    def _pick_failure(self, candidates: list[int]) -> NodeFailure:
        """The failure to report: the deepest failed node with a typed failure, else the deepest."""
        objects = self.tree.objects
        typed = [i for i in candidates if getattr(objects[i], "failure", None) is not None]
        pool = typed or candidates
        best = max(pool, key=lambda i: (self._depth[i], -i))
        failure: NodeFailure | None = getattr(objects[best], "failure", None)
        if failure is not None:
            return NodeFailure(failure.code, failure.message, self._paths[best])
        return NodeFailure(ErrorCode.FAILED, objects[best].feedback_message or "failed", self._paths[best])

    def run(self) -> RunResult:
        """Set the tree up, tick it to the end, and return the result (also sent as the ``end`` event)."""
        tree, objects, paths = self.tree, self.tree.objects, self._paths
        n = len(objects)
        index = {id(obj): i for i, obj in enumerate(objects)}.__getitem__
        ticks, successes, failures = [0] * n, [0] * n, [0] * n
        prev_status = [Status.INVALID] * n
        prev_feedback = [""] * n
        exceptions: list[NodeFailure] = []
        seen_exc: set[int] = set()
        success, failure_status = Status.SUCCESS, Status.FAILURE
        self._emit(self._start_event())
        self.blackboard.add_listener(self._on_write)
        t0 = self.clock.now()
        tick = logged = 0
        try:
            failed_setup = self._setup()
        except KeyboardInterrupt:  # Ctrl-C in a slow setup (networks loading): nothing ticked, the end event still written
            self.work.close()
            result = RunResult("INVALID", ErrorCode.INTERRUPTED, paths[0], "interrupted in setup(), before the first tick")
            self._finish(result, ticks, successes, failures)
            return result
        if failed_setup is not None:
            result = RunResult("FAILURE", failed_setup.code, failed_setup.path, failed_setup.message, exceptions=[failed_setup])
            self.work.close()
            self._finish(result, ticks, successes, failures)
            self._raise_listener_error()
            return result
        root = tree.root
        period = 1.0 / self.tick_rate
        try:
            while True:
                now = self.clock.now()
                if self._listener_error is not None:
                    error = self._listener_error
                    result = self._stop(ErrorCode.EXCEPTION, f"{type(error).__name__} in an event listener: {error} (the run was stopped)",
                                        tick, now - t0)
                    break
                if self.max_ticks is not None and tick >= self.max_ticks:
                    result = self._stop(ErrorCode.LIMIT, f"tick limit of {self.max_ticks} reached", tick, now - t0)
                    break
                if self.max_time is not None and now - t0 > self.max_time + 1e-9:
                    result = self._stop(ErrorCode.LIMIT, f"time limit of {self.max_time:g} s reached", tick, now - t0)
                    break
                tick += 1
                escaped: Exception | None = None
                ticked: list[tuple[int, Status]] = []
                tick_start = time.perf_counter()
                try:
                    for node in root.tick():  # each node's status as its own tick left it (a parent may reset it later in the tick)
                        ticked.append((index(id(node)), node.status))
                except Exception as exc:  # a fault outside any leaf: stop everything safely
                    escaped = exc
                    root.stop(Status.INVALID)
                if self.on_tick is not None:
                    self.on_tick(time.perf_counter() - tick_start)
                # a ticked node whose tick left it terminal has completed an activation, even when a parent halted it
                # later in the same tick (a watch beside it that failed too)
                candidates: list[int] = []
                for i, status in ticked:
                    ticks[i] += 1
                    if status is success:
                        successes[i] += 1
                    elif status is failure_status:
                        failures[i] += 1
                        candidates.append(i)
                changes = []
                for i, obj in enumerate(objects):
                    status, feedback = obj.status, obj.feedback_message
                    if status is not prev_status[i] or feedback != prev_feedback[i]:
                        changes.append([paths[i], status.name, feedback])
                        prev_status[i], prev_feedback[i] = status, feedback
                for i in candidates:
                    failure = getattr(objects[i], "failure", None)
                    if failure is not None and failure.code is ErrorCode.EXCEPTION and id(failure) not in seen_exc:
                        seen_exc.add(id(failure))
                        exceptions.append(NodeFailure(failure.code, failure.message, paths[i]))
                writes, self._writes = self._writes, []
                self._emit({"event": "tick", "tick": tick, "time": round(now - t0, 9), "status": changes, "writes": writes})
                for node, file in self.folder.take_saved() if self.folder is not None else ():
                    self._emit({"event": "picture", "tick": tick, "time": round(now - t0, 9), "node": node, "file": file})
                logged = tick
                if escaped is not None:
                    message = f"{type(escaped).__name__} escaped the tree: {escaped}"
                    exceptions.append(NodeFailure(ErrorCode.EXCEPTION, message, paths[0]))
                    result = RunResult("FAILURE", ErrorCode.EXCEPTION, paths[0], message, tick, now - t0)
                    break
                if root.status is success:
                    result = RunResult("SUCCESS", ticks=tick, time=now - t0)
                    break
                if root.status is failure_status:
                    f = self._pick_failure(candidates or [0])
                    result = RunResult("FAILURE", f.code, f.path, f.message, tick, now - t0)
                    break
                self.work.idle()  # the device jobs the tick asked for (a camera frame), between ticks, on this thread
                self.clock.advance_to(t0 + tick * period)
        except KeyboardInterrupt:  # in the middle of a tick, its event not written: the result counts the ticks the log holds
            result = self._stop(ErrorCode.INTERRUPTED, "interrupted: running behaviours terminated", logged, self.clock.now() - t0)
        finally:
            self.work.close()
        result.exceptions = exceptions
        self._finish(result, ticks, successes, failures)
        self._raise_listener_error()
        return result

    def _raise_listener_error(self) -> None:
        if self._listener_error is not None:
            error, self._listener_error = self._listener_error, None
            raise error

    def _stop(self, code: ErrorCode, message: str, tick: int, elapsed: float) -> RunResult:
        """Stop the tree (every running behaviour terminates) and describe why."""
        self.tree.root.stop(Status.INVALID)
        return RunResult("INVALID", code, self._paths[0], message, tick, elapsed)

    def _finish(self, result: RunResult, ticks: list[int], successes: list[int], failures: list[int]) -> None:
        # inclusive busy time: a node's own plus its descendants' (children follow parents depth-first)
        total = [float(getattr(obj, "busy_s", 0.0)) for obj in self.tree.objects]
        for i in range(len(total) - 1, 0, -1):
            total[self._parent[i]] += total[i]
        result.stats = {p: NodeStats(*row) for p, row in zip(self._paths, zip(ticks, successes, failures, total))}
        self._emit({"event": "end", "result": result.to_dict()})
