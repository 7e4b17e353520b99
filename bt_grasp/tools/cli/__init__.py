"""The ``bt-grasp`` command: :func:`main`, and the parser assembled from one module per command.

Each command module (``run``, ``calibrate``, ``replay``, ``validate``, ``show``,
``behaviours``, ``sim``, ``bench``, ``scenario``, ``dataset``, ``train``,
``perf``) adds its own subparser (``add_parser``) and holds its handler;
:mod:`bt_grasp.tools.cli.common` holds what they share.

Exit codes: 0 success; 1 the tree ran and failed (or hit a limit); 2 bad
input (a malformed tree, a missing file, a bad option); 130 interrupted
(Ctrl-C, after the running behaviours were terminated).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from bt_grasp.tools.cli import (
    behaviours, bench, calibrate, dataset, perf, replay, run, scenario, show, sim, train, validate,
)
from bt_grasp.tools.cli.common import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, SIM_TICK_RATE, BadInput
from bt_grasp.tools.cli.show import to_dot

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "SIM_TICK_RATE", "BadInput", "build_parser", "main", "to_dot"]

#: The commands, in the order ``bt-grasp --help`` lists them.
COMMANDS = (run, calibrate, replay, validate, show, behaviours, sim, bench, scenario, dataset, train, perf)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bt-grasp", description="Behaviour-tree task executive for selective robotic grasping.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    import signal

    from bt_grasp.tree import TreeError

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:  # started as a background job of a shell: Ctrl-C must still stop the arm
        signal.signal(signal.SIGINT, signal.default_int_handler)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except TreeError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except BadInput as exc:
        print(f"bt-grasp: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("bt-grasp: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED

