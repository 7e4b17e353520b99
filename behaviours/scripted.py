"""Scripted behaviours for tests, examples and trying trees out without a robot.

Each does one predictable thing (succeed after N ticks, fail K times, write or
check a blackboard value, wait on the clock, raise), so that a tree's control
flow can be exercised and its tick-by-tick text compared exactly.
"""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from bt_grasp.tree.decorators import GUARD_OPS
from bt_grasp.tree.errors import ErrorCode
from bt_grasp.tree.leaf import Leaf
from bt_grasp.tree.spec import REQUIRED, Param, Port


class SucceedAfter(Leaf):
    """Stay RUNNING for a number of ticks, then succeed."""

    params = (Param("ticks", int, 1, "ticks of RUNNING before SUCCESS", minimum=0),)

    def initialise(self) -> None:
        self.count = 0

    def update(self) -> Status:
        if self.count >= self.param["ticks"]:
            self.feedback_message = "done"
            return Status.SUCCESS
        self.count += 1
        self.feedback_message = f"tick {self.count} of {self.param['ticks']}"
        return Status.RUNNING


_STATUS_NAMES = ("RUNNING", "SUCCESS", "FAILURE")


class StatusScript(Leaf):
    """Return a scripted list of statuses, one per tick, then a final status (or cycle).

    The counterpart of py_trees' ``StatusQueue``: the script does not restart
    when the behaviour is re-initialised.
    """

    params = (
        Param("statuses", list, REQUIRED, "statuses, one per tick: RUNNING, SUCCESS or FAILURE"),
        Param("then", str, "cycle", "status once the script is spent, or 'cycle' to start it again",
              choices=(*_STATUS_NAMES, "cycle")),
    )

    def __init__(self, name: str, params: dict[str, Any] | None = None, keys: dict[str, str] | None = None):
        super().__init__(name, params, keys)
        script = self.param["statuses"]
        bad = [s for s in script if s not in _STATUS_NAMES]
        if not script or bad:
            raise ValueError(f"'statuses' must be a non-empty list of {', '.join(_STATUS_NAMES)} (bad: {bad})")
        self.script = [Status[s] for s in script]
        self.pending = list(self.script)

    def update(self) -> Status:
        if not self.pending:
            if self.param["then"] != "cycle":
                return Status[self.param["then"]]
            self.pending = list(self.script)
        return self.pending.pop(0)


class FailThenSucceed(Leaf):
    """Fail the first K activations, succeed on every later one."""

    params = (Param("failures", int, 1, "activations that fail before the first success", minimum=0),)

    def __init__(self, name: str, params: dict[str, Any] | None = None, keys: dict[str, str] | None = None):
        super().__init__(name, params, keys)
        self.activations = 0

    def initialise(self) -> None:
        self.activations += 1

    def update(self) -> Status:
        k = self.param["failures"]
        if self.activations <= k:
            return self.fail(ErrorCode.FAILED, f"failure {self.activations} of {k}")
        self.feedback_message = f"succeeded after {k} failures"
        return Status.SUCCESS


class Fail(Leaf):
    """Fail at once with a chosen error code (to test how a tree handles each failure)."""

    params = (
        Param("code", str, "failed", "the error code to report", choices=tuple(c.value for c in ErrorCode if c not in (ErrorCode.NONE, ErrorCode.INTERRUPTED, ErrorCode.LIMIT))),
        Param("message", str, "scripted failure", "the failure's message"),
    )

    def update(self) -> Status:
        return self.fail(ErrorCode(self.param["code"]), self.param["message"])


class Wait(Leaf):
    """Stay RUNNING until a number of seconds of the run's clock have passed, then succeed."""

    params = (Param("seconds", float, REQUIRED, "how long to wait, in seconds of the run's clock", minimum=0.0),)

    def initialise(self) -> None:
        self.until = self.now() + self.param["seconds"]

    def update(self) -> Status:
        left = self.until - self.now()
        if left <= 1e-9:
            self.feedback_message = "waited"
            return Status.SUCCESS
        self.feedback_message = f"{left:.3f} s to go"
        return Status.RUNNING


class WriteBlackboard(Leaf):
    """Write a constant value under a blackboard key, then succeed."""

    params = (Param("value", object, REQUIRED, "the value to write (any YAML value)"),)
    writes = (Port("key", None, "the key written"),)

    def update(self) -> Status:
        self.write("key", self.param["value"])
        self.feedback_message = f"{self.key('key')} = {self.param['value']!r}"
        return Status.SUCCESS


class CopyBlackboard(Leaf):
    """Copy the value under one key to another; fail when the source is not set."""

    reads = (Port("source", None, "the key read"),)
    writes = (Port("target", None, "the key written"),)

    def update(self) -> Status:
        if not self.has("source"):
            return self.fail(ErrorCode.FAILED, f"{self.key('source')} is not set")
        self.write("target", self.read("source"))
        self.feedback_message = f"{self.key('source')} -> {self.key('target')}"
        return Status.SUCCESS


class CheckBlackboard(Leaf):
    """Succeed when ``blackboard[key] <op> value`` holds, else fail (an unset key compares false)."""

    params = (
        Param("op", str, "==", "comparison operator", choices=tuple(GUARD_OPS)),
        Param("value", object, None, "the reference value"),
    )
    reads = (Port("key", None, "the key compared", optional=True),)

    def update(self) -> Status:
        key, op, ref = self.key("key"), self.param["op"], self.param["value"]
        present = self.has("key")
        value = self.read("key", None)
        try:
            holds = GUARD_OPS[op](present, value, ref)
        except TypeError as exc:
            return self.fail(ErrorCode.FAILED, f"cannot compare {value!r} {op} {ref!r}: {exc}")
        if holds:
            self.feedback_message = f"{key} {op} {ref!r}"
            return Status.SUCCESS
        return self.fail(ErrorCode.FAILED, f"not {key} {op} {ref!r} (value {value!r})")


class Raise(Leaf):
    """Raise an exception in one lifecycle method (to test that the tree survives it)."""

    params = (
        Param("during", str, "update", "where to raise", choices=("initialise", "update", "terminate")),
        Param("message", str, "scripted exception", "the exception's text"),
    )

    def _maybe_raise(self, where: str) -> None:
        if self.param["during"] == where:
            raise RuntimeError(self.param["message"])

    def initialise(self) -> None:
        self._maybe_raise("initialise")

    def update(self) -> Status:
        self._maybe_raise("update")
        return Status.SUCCESS

    def terminate(self, new_status: Status) -> None:
        self._maybe_raise("terminate")


SCRIPTED = (StatusScript, SucceedAfter, FailThenSucceed, Fail, Wait, WriteBlackboard, CopyBlackboard, CheckBlackboard, Raise)
