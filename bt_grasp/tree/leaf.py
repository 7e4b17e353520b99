"""The base class of every registered behaviour (a py_trees leaf).

Lifecycle, as in py_trees:

* ``__init__(name, params, keys)`` stores configuration only.  ``params`` are
  the validated values of the class' declared :class:`~bt_grasp.tree.spec.Param`
  s, ``keys`` maps each declared :class:`~bt_grasp.tree.spec.Port` to its
  absolute blackboard key.  A subclass that checks combinations of parameters
  raises ``ValueError``; the loader reports it at the node's line.
* ``setup(**kwargs)`` connects to the infrastructure: the runner passes
  ``blackboard``, ``clock``, ``seed``, ``work`` (where computations run,
  see :mod:`bt_grasp.tree.work`) and ``run_folder`` (where the run's own
  files go, :class:`~bt_grasp.tree.runlog.RunFolder`, or None), and a cell
  passes its devices.
* ``initialise()`` starts work; ``update()`` polls it, is almost instantaneous
  and never blocks; ``terminate(new_status)`` cancels what was started.

A leaf that computes (detection, grasp planning, checks, IK, motion planning)
is a :class:`ComputeLeaf`: on the tick it reads the blackboard and hands a
callable of the engine to the run's work; later ticks poll it and write the
result back.  ``docs/leaves.md`` shows how one is written.

What the base adds: an exception raised by ``initialise``, ``update`` or
``terminate`` never escapes into the tree.  The node becomes FAILURE with a
:class:`~bt_grasp.tree.errors.NodeFailure` of code ``EXCEPTION`` naming its
path, and the run goes on (a fallback may recover).  ``fail(code, message)``
records a typed failure; ``read``/``write`` go through the declared ports.
"""

from __future__ import annotations

import time
import zlib
from collections.abc import Callable, Iterator, Mapping
from typing import Any, ClassVar

import numpy as np
import py_trees
from py_trees.common import Status

from bt_grasp.tree.blackboard import Blackboard
from bt_grasp.clock import Clock
from bt_grasp.tree.errors import ErrorCode, NodeFailure, PlanningFailed
from bt_grasp.tree.runlog import RunFolder
from bt_grasp.tree.spec import Param, Port
from bt_grasp.tree.work import InlineWork, Job, Work


class Leaf(py_trees.behaviour.Behaviour):
    """A registered behaviour: declared parameters and ports, typed failures, exceptions contained.

    Class attributes (the declared interface, read by the registry):
        params: the parameters a tree file may set.
        reads: the blackboard keys read, as ports.
        writes: the blackboard keys written, as ports.
        stage: the pipeline stage the behaviour's time counts towards in
            benchmarks (``observe``, ``detect``, ``generate``, ``filter``,
            ``collision``, ``ik``, ``motion``, ``gripper``), or ``""``.

    Attributes:
        path: the node's path in the tree, ``/root/.../name`` (set by the loader).
        param: the validated parameter values, by name.
        failure: the typed failure of the current or last activation, if any.
        busy_s: wall time spent in this node's own ``initialise``/``update``/``terminate``,
            and in the jobs it handed to worker threads.
        work: where the node's computations run (the runner's, from ``setup``).
        run_folder: where the run's own files (pictures) go, from ``setup``; None when the run has no folder.
    """

    params: ClassVar[tuple[Param, ...]] = ()
    reads: ClassVar[tuple[Port, ...]] = ()
    writes: ClassVar[tuple[Port, ...]] = ()
    stage: ClassVar[str] = ""

    def __init__(self, name: str, params: Mapping[str, Any] | None = None, keys: Mapping[str, str] | None = None):
        super().__init__(name)
        self.path = "/" + name
        self.param: dict[str, Any] = dict(params or {})
        self._keys: dict[str, str] = dict(keys or {})
        self.failure: NodeFailure | None = None
        self.busy_s = 0.0
        self.blackboard: Blackboard = Blackboard()
        self.clock: Clock | None = None
        self.work: Work = InlineWork()
        self.job: Job | None = None
        self.run_folder: RunFolder | None = None
        self.rng = np.random.default_rng(0)

    # ------------------------------------------------------------------ setup
    def setup(self, **kwargs: Any) -> None:
        """Receive the run's ``blackboard``, ``clock`` and ``seed`` (and a cell's devices).

        Subclasses that need more call ``super().setup(**kwargs)`` first.  The
        random generator ``self.rng`` is seeded from the run's seed and this
        node's path, so adding a node elsewhere does not change its stream.
        """
        if "blackboard" in kwargs:
            self.blackboard = kwargs["blackboard"]
        if "clock" in kwargs:
            self.clock = kwargs["clock"]
        if "work" in kwargs:
            self.work = kwargs["work"]
        if "run_folder" in kwargs:
            self.run_folder = kwargs["run_folder"]
        self.rng = np.random.default_rng([int(kwargs.get("seed", 0)), zlib.crc32(self.path.encode())])

    def now(self) -> float:
        """Time of the run's clock, in seconds."""
        if self.clock is None:
            raise RuntimeError(f"behaviour '{self.path}' has no clock: setup() was not called")
        return self.clock.now()

    # ------------------------------------------------------------ blackboard
    def key(self, port: str) -> str:
        """The absolute blackboard key behind a declared port."""
        try:
            return self._keys[port]
        except KeyError:
            declared = ", ".join(sorted(self._keys)) or "none"
            raise KeyError(f"behaviour '{self.path}' has no port '{port}' (declared: {declared})") from None

    def read(self, port: str, default: Any = ...) -> Any:
        """Value under the key of a ``reads`` port; ``default`` when absent, else KeyError."""
        key = self.key(port)
        if default is ...:
            return self.blackboard[key]
        return self.blackboard.get(key, default)

    def has(self, port: str) -> bool:
        """Whether the key behind a port holds a value."""
        return self.key(port) in self.blackboard

    def write(self, port: str, value: Any) -> None:
        """Set the key behind a ``writes`` port."""
        self.blackboard.set(self.key(port), value)

    # --------------------------------------------------------------- failure
    def fail(self, code: ErrorCode, message: str) -> Status:
        """Record a typed failure and return FAILURE: ``return self.fail(ErrorCode.X, "why")``."""
        self.failure = NodeFailure(code, message, self.path)
        self.feedback_message = message
        return Status.FAILURE

    def _contain(self, exc: Exception, where: str) -> None:
        self.failure = NodeFailure(ErrorCode.EXCEPTION, f"{type(exc).__name__} in {where}(): {exc}", self.path)
        self.feedback_message = self.failure.message

    # ------------------------------------------------------------- lifecycle
    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        """py_trees' leaf tick, with exceptions turned into a FAILURE of this node."""
        start = time.perf_counter()
        try:
            if self.status != Status.RUNNING:
                self.failure = None
                where = "initialise"
                self.initialise()
            where = "update"
            new_status = self.update()
            if not isinstance(new_status, Status):
                raise TypeError(f"update() returned {new_status!r}, not a py_trees Status")
        except Exception as exc:  # a behaviour's fault must not crash the tree
            self._contain(exc, where)
            new_status = Status.FAILURE
        if new_status != Status.RUNNING:
            self.stop(new_status)  # FAILURE instead, when terminate() raises
        else:
            self.status = new_status
        self.busy_s += time.perf_counter() - start
        yield self

    def collect(self, job: Job) -> Any:
        """A finished job's result (re-raising what it raised); its wall time counts as this node's when it ran off the tick."""
        self.job = None
        if job.off_tick:
            self.busy_s += job.seconds
        return job.result()

    def stop(self, new_status: Status) -> None:
        """py_trees' stop, with an exception in ``terminate`` recorded, not raised; a job still running is cancelled."""
        if self.job is not None:
            self.job.cancel()
            self.job = None
        try:
            self.terminate(new_status)
        except Exception as exc:
            self._contain(exc, "terminate")
            if new_status != Status.INVALID:
                new_status = Status.FAILURE
        self.status = new_status
        self.iterator = self.tick()


class ComputeLeaf(Leaf):
    """A leaf whose computation runs off the tick: ``request`` on the tick, the run's work does it, ``finish`` writes back.

    Subclasses implement:

    * ``request()``: read the blackboard (and the devices' state) now, and return a
      callable with no arguments that does the computation with what was read,
      by value, touching neither the blackboard nor a device (a leaf whose job
      must read a device sets ``on_main``).  Raise
      :class:`PlanningFailed` when there is nothing to compute (a missing mask).
    * ``finish(result)``: write the result back and return SUCCESS (or fail).

    The job is submitted in ``initialise`` and polled in ``update``; the leaf
    reports RUNNING until it is done.  A :class:`PlanningFailed` from the job
    becomes a typed failure; any other exception is contained as ``exception``
    as in every leaf.  Halting the leaf cancels its job.
    """

    #: The job reads a device or the simulator: it runs on the runner's thread, between ticks (see :mod:`bt_grasp.tree.work`).
    on_main: ClassVar[bool] = False

    def request(self) -> Callable[[], Any]:
        raise NotImplementedError

    def finish(self, result: Any) -> Status:
        raise NotImplementedError

    def initialise(self) -> None:
        self._refused: PlanningFailed | None = None
        try:
            self.job = self.work.submit(self.request(), self.stage, self.on_main)
        except PlanningFailed as exc:
            self._refused = exc

    def update(self) -> Status:
        if self._refused is not None:
            return self.fail(self._refused.code, self._refused.message)
        job = self.job
        if job is None:
            raise RuntimeError("update() before initialise()")
        if not job.done():
            self.feedback_message = "computing"
            return Status.RUNNING
        try:
            result = self.collect(job)
        except PlanningFailed as exc:
            return self.fail(exc.code, exc.message)
        return self.finish(result)
