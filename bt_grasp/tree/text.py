"""Tick-by-tick text of a run, rendered from its events.

The live run and ``bt-grasp replay`` feed the same events (see
:mod:`bt_grasp.tree.runlog`) to the same :class:`TickPrinter`, so their
text is identical.  Nothing in it reads the wall clock: times are those of the
run's clock, which in simulation is simulated time.

Example::

    tick 3  t=0.200 s
      RUNNING  demo (sequence)
      SUCCESS    set_target (WriteBlackboard)
      RUNNING    retry_flaky (retry) -- attempt failed [status: 1 failure from 3]
      FAILURE      flaky (FailThenSucceed) -- failure 1 of 2
      -          wait (SucceedAfter)
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, TextIO

from bt_grasp.tree.loader import NodeInfo

def printable(text: Any) -> str:
    """``text`` for a terminal, one line: control characters (a newline, a carriage return, an ANSI escape) and other
    unprintable ones written as escapes (``\\n``, ``\\x1b``), so that a name, a feedback message or a log cannot
    forge lines of the tick text or drive the terminal."""
    text = text if isinstance(text, str) else str(text)
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


_COLOURS = {"SUCCESS": "\033[32m", "FAILURE": "\033[31m", "RUNNING": "\033[33m", "INVALID": "\033[2m"}
_RESET = "\033[0m"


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
        word = "-" if status == "INVALID" else status
        word = f"{word:<8}"
        if colour:
            word = f"{_COLOURS.get(status, '')}{word}{_RESET}"
        tail = f" -- {printable(feedback)}" if feedback else ""
        lines.append(f"  {word} {'  ' * n.depth}{label}{tail}")
    return "\n".join(lines)


def describe_result(result: dict[str, Any]) -> str:
    """One line for the end of a run, from the ``end`` event."""
    where = f" at {printable(result['node'])}" if result.get("node") else ""
    code = f" [{printable(result['error'])}]" if result.get("error", "none") != "none" else ""
    message = f": {printable(result['message'])}" if result.get("message") else ""
    return f"result: {printable(result['status'])}{code}{where}{message} ({result['ticks']} ticks, t={result['time']:.3f} s)"


class TickPrinter:
    """Prints the tree on every tick where a status or feedback changed (or every tick).

    Args:
        stream: where to write.
        every_tick: print unchanged ticks too.
        quiet: print only the result line.
        colour: ANSI colours (use only on a terminal).
    """

    def __init__(self, stream: TextIO, every_tick: bool = False, quiet: bool = False, colour: bool = False):
        self.stream = stream
        self.every_tick = every_tick
        self.quiet = quiet
        self.colour = colour
        self.nodes: list[NodeInfo] = []
        self.states: dict[str, tuple[str, str]] = {}

    def __call__(self, event: dict[str, Any]) -> None:
        kind = event["event"]
        if kind == "start":
            self.nodes = [NodeInfo.from_dict(d) for d in event["nodes"]]
            self.states = {}
        elif kind == "tick":
            for path, status, feedback in event["status"]:
                self.states[path] = (status, feedback)
            if not self.quiet and (event["status"] or self.every_tick):
                self.stream.write(f"tick {event['tick']}  t={event['time']:.3f} s\n")
                self.stream.write(render_tree(self.nodes, self.states, self.colour) + "\n")
        elif kind == "fault":
            if not self.quiet:
                self.stream.write(f"fault injected: {printable(event['device'])} {printable(event['kind'])} at t={event['time']:.3f} s "
                                  f"{printable(event.get('detail', ''))}".rstrip() + "\n")
        elif kind == "end":
            self.stream.write(describe_result(event["result"]) + "\n")
        self.stream.flush()
