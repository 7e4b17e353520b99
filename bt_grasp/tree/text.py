"""The text of a run, rendered from its events: one line per status change, or the tree at each tick where one changed.

The live run and ``bt-grasp replay`` feed the same events (see
:mod:`bt_grasp.tree.runlog`) to the same :class:`TickPrinter`, so their
text is identical.  Nothing in it reads the wall clock: times are seconds of
the run's clock, which in simulation is simulated time.

Two views (:data:`VIEWS`):

``transitions`` (the default), one line per status change, as
BehaviorTree.CPP's ``StdCoutLogger`` prints them: the time, the previous and
the new status, the node's path and its feedback; injected faults and device
events where they happen; the result at the end::

       0.000 s  INVALID -> RUNNING  /demo
       0.000 s  INVALID -> SUCCESS  /demo/choose_target -- /target -> /chosen
       0.000 s  INVALID -> RUNNING  /demo/retry_flaky -- attempt failed [status: 1 failure from 3]
       0.000 s  INVALID -> FAILURE  /demo/retry_flaky/flaky -- failure 1 of 2
       0.100 s  FAILURE -> FAILURE  /demo/retry_flaky/flaky -- failure 2 of 2
       0.200 s  RUNNING -> SUCCESS  /demo/retry_flaky -- succeeded [status: 2 failure from 3]
       ...
    result: SUCCESS (7 ticks, t=0.600 s)

A fault or a device event is a line at its time: ``   0.450 s  fault injected: arm protective_stop motion=1``.

``tree``, the whole tree with each node's status and feedback, at every tick
where a status changed (or every tick)::

    tick 3  t=0.200 s
      RUNNING  demo (sequence)
      SUCCESS    set_target (WriteBlackboard)
      RUNNING    retry_flaky (retry) -- attempt failed [status: 1 failure from 3]
      FAILURE      flaky (FailThenSucceed) -- failure 1 of 2
      -          wait (SucceedAfter)

A change of feedback alone (a timeout's countdown, a progress figure) is not
a change of the tree: it prints no line and no tree, and the tree view shows
the new feedback the next time it prints.  (A finished node reported again
with new feedback was ticked again and finished again, as a retried child
that fails once more: that is a change, ``FAILURE -> FAILURE``.)  The run log still records every
change of feedback (nothing of it is lost to a replay or the web view).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable
from typing import Any, TextIO

from bt_grasp.tree.loader import NodeInfo

#: The views of a run's text, the default first: one line per status change, or the tree at each tick where one changed.
VIEWS = ("transitions", "tree")
DEFAULT_VIEW = VIEWS[0]


def printable(text: Any) -> str:
    """``text`` for a terminal, one line: control characters (a newline, a carriage return, an ANSI escape) and other
    unprintable ones written as escapes (``\\n``, ``\\x1b``), so that a name, a feedback message or a log cannot
    forge lines of the tick text or drive the terminal."""
    text = text if isinstance(text, str) else str(text)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


#: The statuses of a node that has finished: reported again with new feedback, it was ticked again and finished again
#: (a retried child that failed once more), which is a change; new feedback of a RUNNING node is progress, which is not.
_FINISHED = ("SUCCESS", "FAILURE")

_COLOURS = {"SUCCESS": "\033[32m", "FAILURE": "\033[31m", "RUNNING": "\033[33m", "INVALID": "\033[2m"}
_RESET = "\033[0m"


def _paint(word: str, status: str, colour: bool) -> str:
    return f"{_COLOURS.get(status, '')}{word}{_RESET}" if colour else word


def render_tree(nodes: Iterable[NodeInfo], states: dict[str, tuple[str, str]] | None = None, colour: bool = False) -> str:
    """The tree as indented text, one node a line, with status and feedback when ``states`` is given.

    Args:
        nodes: the static tree, depth-first.
        states: ``path -> (STATUS, feedback)``; a missing path is not yet ticked.
        colour: ANSI colours for the status words.
    """
    lines = []
    for n in nodes:
        label = f"{printable(n.name)} ({printable(n.type)})"
        if states is None:
            attrs = " ".join(f"{printable(k)}={printable(repr(v))}" for k, v in n.attrs.items())
            lines.append(f"{'  ' * n.depth}{label}{'  ' + attrs if attrs else ''}")
            continue
        status, feedback = states.get(n.path, ("INVALID", ""))
        word = _paint(f"{'-' if status == 'INVALID' else status:<8}", status, colour)
        tail = f" -- {printable(feedback)}" if feedback else ""
        lines.append(f"  {word} {'  ' * n.depth}{label}{tail}")
    return "\n".join(lines)


def describe_result(result: dict[str, Any]) -> str:
    """One line for the end of a run, from the ``end`` event."""
    where = f" at {printable(result['node'])}" if result.get("node") else ""
    code = f" [{printable(result['error'])}]" if result.get("error", "none") != "none" else ""
    message = f": {printable(result['message'])}" if result.get("message") else ""
    return f"result: {printable(result['status'])}{code}{where}{message} ({result['ticks']} tick{'' if result['ticks'] == 1 else 's'}, t={result['time']:.3f} s)"


def describe_fault(event: dict[str, Any]) -> str:
    """``arm protective_stop motion=3`` for a ``fault`` event: the device, the kind of fault and its detail."""
    return f"{printable(event['device'])} {printable(event['kind'])} {printable(event.get('detail', ''))}".rstrip()


def describe_device(event: dict[str, Any]) -> str:
    """``gripper move width=0.085 force=40.0`` for a ``device`` event: the device, the call and what else it records (as
    JSON)."""
    detail = " ".join(f"{printable(key)}={printable(json.dumps(value, ensure_ascii=False, separators=(',', ':'), default=str))}"
                      for key, value in event.items() if key not in ("event", "device", "call", "tick", "time"))
    return f"{printable(event['device'])} {printable(event['call'])} {detail}".rstrip()


def _seconds(value: Any) -> float | None:
    """``value`` as seconds when it is a finite number (a device event need not carry a time), else None."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
        return float(value)
    return None


def clock_column(time: Any) -> str:
    """The time column of the transitions view, ``"   1.250 s"`` (seconds of the run's clock), blank for no time."""
    seconds = _seconds(time)
    return " " * 10 if seconds is None else f"{seconds:8.3f} s"


class TickPrinter:
    """Prints a run's text from its events (give it each event, as a listener of the runner and the cell).

    Args:
        stream: where to write.
        view: one of :data:`VIEWS`: ``transitions`` prints one line per status change (faults and device events
            inline), ``tree`` the whole tree at each tick where a status changed.
        every_tick: with the tree view, print the tree at every tick, whatever changed.
        quiet: print only the result line.
        colour: ANSI colours for the status words (use only on a terminal).

    Raises:
        ValueError: an unknown view, or ``every_tick`` with a view other than the tree.
    """

    def __init__(self, stream: TextIO, view: str = DEFAULT_VIEW, every_tick: bool = False, quiet: bool = False, colour: bool = False):
        if view not in VIEWS:
            raise ValueError(f"unknown view {view!r} (one of {', '.join(VIEWS)})")
        if every_tick and view != "tree":
            raise ValueError(f"every_tick prints the tree at every tick: it is for the tree view, not {view!r}")
        self.stream = stream
        self.view = view
        self.every_tick = every_tick
        self.quiet = quiet
        self.colour = colour
        self.nodes: list[NodeInfo] = []
        self.states: dict[str, tuple[str, str]] = {}

    def __call__(self, event: dict[str, Any]) -> None:
        kind = event["event"]
        lines: list[str] = []
        if kind == "start":
            self.nodes = [NodeInfo.from_dict(d) for d in event["nodes"]]
            self.states = {}
        elif kind == "tick":
            lines = self._tick(event)
        elif kind == "fault":
            lines = [self._aside(event["time"], "fault injected", describe_fault(event))]
        elif kind == "device":
            lines = [self._aside(event.get("time"), "device", describe_device(event))]
        elif kind == "end":
            self.stream.write(describe_result(event["result"]) + "\n")
        if lines and not self.quiet:
            self.stream.write("".join(line + "\n" for line in lines))
        self.stream.flush()

    def _tick(self, event: dict[str, Any]) -> list[str]:
        """The lines of a tick event, once its changes are applied to :attr:`states`."""
        changes = []
        for path, status, feedback in event["status"]:
            before, said = self.states.get(path, ("INVALID", ""))
            self.states[path] = (status, feedback)
            if status != before or (status in _FINISHED and feedback != said):
                changes.append((path, before, status, feedback))
        if self.view == "transitions":
            time = clock_column(event["time"])
            return [f"{time}  {_paint(before, before, self.colour)} -> {_paint(status, status, self.colour)}  {printable(path)}"
                    f"{f' -- {printable(feedback)}' if feedback else ''}" for path, before, status, feedback in changes]
        if changes or self.every_tick:  # a change of feedback alone does not print the tree
            return [f"tick {event['tick']}  t={event['time']:.3f} s", render_tree(self.nodes, self.states, self.colour)]
        return []

    def _aside(self, time: Any, what: str, text: str) -> str:
        """The line of an event beside the ticks (a fault, a device's call), at its time."""
        if self.view == "transitions":
            return f"{clock_column(time)}  {what}: {text}"
        seconds = _seconds(time)
        return f"{what}: {text}" if seconds is None else f"{what} at t={seconds:.3f} s: {text}"
