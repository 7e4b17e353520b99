"""The executive's own decorators: a clock-driven timeout, a data-driven guard, and a retry that knows when to give up.

py_trees' ``Timeout`` reads the wall clock and its ``EternalGuard`` takes a
Python callable; bt-grasp needs the run's clock (simulated time in
simulation) and a comparison written as data in the tree file.  Both record a
typed :class:`~bt_grasp.tree.errors.NodeFailure` when they fail.  py_trees'
``Retry`` retries every failure; :class:`Retry` fails at once on the error
codes a tree names (a protective stop is not something to retry into).
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Iterator
from typing import Any

import py_trees
from py_trees.common import Status

from bt_grasp.tree.blackboard import Blackboard
from bt_grasp.clock import Clock
from bt_grasp.tree.errors import ErrorCode, NodeFailure


class ClockTimeout(py_trees.decorators.Decorator):
    """Fail, and stop the child, when it is still RUNNING after ``seconds`` of the run's clock.

    Args:
        name: the decorator's name.
        child: the decorated subtree.
        seconds: the time limit, in seconds of the clock given to ``setup``.

    The deadline is set when the decorator starts; the child is ticked, then
    the deadline checked: at a tick at or after the deadline a child still
    RUNNING is stopped (INVALID) and the decorator fails with ``TIMEOUT``.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, seconds: float):
        super().__init__(name=name, child=child)
        self.seconds = float(seconds)
        self.deadline = 0.0
        self.clock: Clock | None = None
        self.failure: NodeFailure | None = None
        self.path = "/" + name

    def setup(self, **kwargs: Any) -> None:
        self.clock = kwargs.get("clock", self.clock)

    def _now(self) -> float:
        if self.clock is None:
            raise RuntimeError(f"timeout '{self.path}' has no clock: setup() was not called")
        return self.clock.now()

    def initialise(self) -> None:
        self.deadline = self._now() + self.seconds
        self.failure = None
        self.feedback_message = ""

    def update(self) -> Status:
        remaining = self.deadline - self._now()
        if self.decorated.status == Status.RUNNING and remaining <= 1e-9:
            self.decorated.stop(Status.INVALID)
            self.failure = NodeFailure(ErrorCode.TIMEOUT, f"timed out after {self.seconds:g} s", self.path)
            self.feedback_message = self.failure.message
            return Status.FAILURE
        if self.decorated.status == Status.RUNNING:
            self.feedback_message = f"{remaining:.3f} s left"
        else:
            self.feedback_message = f"child finished with {remaining:.3f} s to spare"
        return self.decorated.status


def _is_set(present: bool, _value: Any, _ref: Any) -> bool:
    return present


def _is_unset(present: bool, _value: Any, _ref: Any) -> bool:
    return not present


def _binary(fn: Callable[[Any, Any], bool]) -> Callable[[bool, Any, Any], bool]:
    def check(present: bool, value: Any, ref: Any) -> bool:
        return present and bool(fn(value, ref))

    return check


#: Comparison operators a guard may use, by their name in the tree file.
GUARD_OPS: dict[str, Callable[[bool, Any, Any], bool]] = {
    "==": _binary(operator.eq),
    "!=": lambda present, value, ref: not present or value != ref,
    "<": _binary(operator.lt),
    "<=": _binary(operator.le),
    ">": _binary(operator.gt),
    ">=": _binary(operator.ge),
    "in": _binary(lambda value, ref: value in ref),
    "not_in": lambda present, value, ref: not present or value not in ref,
    "is_set": _is_set,
    "is_unset": _is_unset,
}


def compare(blackboard: Blackboard, key: str, op: str, value: Any) -> tuple[bool, str]:
    """Whether ``blackboard[key] <op> value`` holds (:data:`GUARD_OPS`), and the comparison as text for the feedback.

    A key that is not set compares false, except for ``!=``, ``not_in`` and ``is_unset``; values that cannot be
    compared (a string against a number) compare false, and the text says why."""
    present = key in blackboard
    current = blackboard.get(key)
    text = f"{key} {op} {value!r}" if op not in ("is_set", "is_unset") else f"{key} {op}"
    try:
        return GUARD_OPS[op](present, current, value), text
    except TypeError as exc:
        return False, f"{text}: cannot compare {current!r} ({exc})"


class Guard(py_trees.decorators.Decorator):
    """Tick the child only while ``blackboard[key] <op> value`` holds; otherwise fail.

    The comparison is checked before every tick of the child (an "eternal"
    guard, as py_trees' ``EternalGuard``): when it stops holding, a running
    child is stopped and the guard fails.  A key that is not set compares
    false, except for ``!=``, ``not_in`` and ``is_unset``.

    Args:
        name: the decorator's name.
        child: the guarded subtree.
        key: the absolute blackboard key.
        op: one of :data:`GUARD_OPS`.
        value: the reference value (ignored by ``is_set`` and ``is_unset``).
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, key: str, op: str, value: Any):
        if op not in GUARD_OPS:
            raise ValueError(f"guard '{name}': unknown operator {op!r} (one of {', '.join(GUARD_OPS)})")
        super().__init__(name=name, child=child)
        self.key, self.op, self.value = key, op, value
        self.blackboard = Blackboard()
        self.failure: NodeFailure | None = None
        self.path = "/" + name

    def setup(self, **kwargs: Any) -> None:
        self.blackboard = kwargs.get("blackboard", self.blackboard)

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        holds, text = compare(self.blackboard, self.key, self.op, self.value)
        if not holds:
            self.failure = NodeFailure(ErrorCode.FAILED, f"guard false: {text}", self.path)
            self.feedback_message = self.failure.message
            self.stop(Status.FAILURE)
            yield self
            return
        self.failure = None
        self.feedback_message = f"guard holds: {text}"
        yield from super().tick()

    def update(self) -> Status:
        return self.decorated.status


def failure_below(node: py_trees.behaviour.Behaviour) -> NodeFailure | None:
    """The typed failure of the deepest failed node under ``node`` (itself included), following the failed path.

    Sequences and selectors keep the child that failed (py_trees'
    ``current_child``), decorators have one child, and a parallel's failed
    child is the one whose status is FAILURE.
    """
    found: NodeFailure | None = None
    while node is not None and node.status == Status.FAILURE:
        found = getattr(node, "failure", None) or found
        below = getattr(node, "decorated", None) or getattr(node, "current_child", None)
        if below is None or below.status != Status.FAILURE:  # a parallel: the child that failed
            below = next((c for c in getattr(node, "children", ()) if c.status == Status.FAILURE), None)
        node = below
    return found


class Retry(py_trees.decorators.Retry):
    """py_trees' retry (up to ``attempts`` tries of the child), failing at once when the child fails with a code in ``give_up_on``.

    Args:
        name: the decorator's name.
        child: the retried subtree.
        attempts: tries of the child before failing.
        give_up_on: error codes that end the retries at once.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, attempts: int, give_up_on: tuple[ErrorCode, ...] = ()):
        super().__init__(name=name, child=child, num_failures=attempts)
        self.give_up_on = frozenset(give_up_on)

    def update(self) -> Status:
        if self.give_up_on and self.decorated.status == Status.FAILURE:
            failure = failure_below(self.decorated)
            if failure is not None and failure.code in self.give_up_on:
                self.feedback_message = f"giving up: {failure.code.value} is not retried"
                return Status.FAILURE
        return super().update()


class RepeatUntil(py_trees.decorators.Decorator):
    """Run the child again and again until ``blackboard[key] <op> value`` holds; ``max_failures`` failures in a row end it.

    This is the loop of a clearing round (VGN's clutter-removal protocol,
    Breyer et al. 2020: grasp until the table is clear, or until two grasps
    in a row have failed).  The condition is checked before each run of the
    child (before the first one too: a table already clear succeeds at once)
    and as soon as a run succeeds; while it does not hold:

    * a run that succeeds resets the count of failures in a row, and the next
      run starts at the next tick (as a retry's does);
    * a run that fails adds one; at ``max_failures`` in a row the decorator
      fails, the child's failure (its error code and path) being the run's;
    * a run that fails with a code in ``give_up_on`` fails the decorator at once.

    Args:
        name: the decorator's name.
        child: one run (a pick).
        key: the absolute blackboard key of the condition.
        op: one of :data:`GUARD_OPS` (as a guard's).
        value: the reference value (ignored by ``is_set`` and ``is_unset``).
        max_failures: failed runs in a row that end the loop (>= 1).
        give_up_on: error codes that end the loop at once.

    Attributes:
        runs, successes, failures_in_a_row: the counts of the present loop.
        history: each finished run of the present loop: ``success``, or the failed run's error code (``failed`` when it
            has none), in order (what a bench reads as the round's picks).
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, key: str, op: str, value: Any, max_failures: int = 2,
                 give_up_on: tuple[ErrorCode, ...] = ()):
        if op not in GUARD_OPS:
            raise ValueError(f"repeat_until '{name}': unknown operator {op!r} (one of {', '.join(GUARD_OPS)})")
        if max_failures < 1:
            raise ValueError(f"repeat_until '{name}': max_failures must be at least 1, got {max_failures}")
        super().__init__(name=name, child=child)
        self.key, self.op, self.value = key, op, value
        self.max_failures = int(max_failures)
        self.give_up_on = frozenset(give_up_on)
        self.blackboard = Blackboard()
        self.runs = self.successes = self.failures_in_a_row = 0
        self.history: list[str] = []
        self.failure: NodeFailure | None = None
        self.path = "/" + name

    def setup(self, **kwargs: Any) -> None:
        self.blackboard = kwargs.get("blackboard", self.blackboard)

    def initialise(self) -> None:
        self.runs = self.successes = self.failures_in_a_row = 0
        self.history = []
        self.failure = None

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.decorated.status != Status.RUNNING:  # between runs: done already?
            holds, text = compare(self.blackboard, self.key, self.op, self.value)
            if holds:
                if self.status != Status.RUNNING:
                    self.initialise()
                self.feedback_message = f"done before run {self.runs + 1}: {text}"
                self.stop(Status.SUCCESS)
                yield self
                return
        yield from super().tick()

    def update(self) -> Status:
        child = self.decorated.status
        if child == Status.RUNNING:
            self.feedback_message = f"run {self.runs + 1} ({self.successes} succeeded, {self.failures_in_a_row} failed in a row)"
            return Status.RUNNING
        self.runs += 1
        if child == Status.SUCCESS:
            self.successes += 1
            self.failures_in_a_row = 0
            self.history.append("success")
            holds, text = compare(self.blackboard, self.key, self.op, self.value)
            if holds:
                self.feedback_message = f"done after {self.runs} run(s), {self.successes} succeeded: {text}"
                return Status.SUCCESS
            self.feedback_message = f"run {self.runs} succeeded; again until {text}"
            return Status.RUNNING
        self.failures_in_a_row += 1
        failure = failure_below(self.decorated)
        self.history.append(failure.code.value if failure is not None else ErrorCode.FAILED.value)
        if failure is not None and failure.code in self.give_up_on:
            self.feedback_message = f"giving up after run {self.runs}: {failure.code.value} ends the loop"
            return Status.FAILURE
        if self.failures_in_a_row >= self.max_failures:
            self.feedback_message = f"{self.failures_in_a_row} failures in a row: the loop ends after {self.runs} run(s), {self.successes} succeeded"
            return Status.FAILURE
        self.feedback_message = f"run {self.runs} failed ({self.failures_in_a_row} in a row of {self.max_failures}); again"
        return Status.RUNNING
