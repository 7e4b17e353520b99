"""The ``bt-grasp`` command: :func:`main`, and the parser assembled from one module per command.

Each command module (``run``, ``calibrate``, ``replay``, ``validate``, ``show``,
``behaviours``, ``sim``, ``objects``, ``bench``, ``scenario``, ``dataset``, ``train``,
``perf``, ``twin``) adds its own subparser (``add_parser``) and holds its handler;
:mod:`bt_grasp.tools.cli.common` holds what they share.

Exit codes: 0 success; 1 the tree ran and failed (or hit a limit); 2 bad
input (a malformed tree, a missing file, a bad option); 130 interrupted
(Ctrl-C, after the running behaviours were terminated), 143 on SIGTERM (the
same, for a driver stopped by a job scheduler or ``kill``). Either way a
command's workers (local processes or Ray tasks) are stopped first, its
journal holds only whole records (a rerun with the same ``--out`` resumes),
and one line on stderr says so.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import bt_grasp
from bt_grasp.tools.cli import (
    behaviours, bench, calibrate, dataset, interop, objects, perf, replay, run, scenario, show, sim, train, twin, validate, view,
)
from bt_grasp.tools.cli.common import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_TERMINATED, SIM_TICK_RATE, BadInput, closed_output, internal_error
from bt_grasp.tools.cli.common import plugin_options, plugins_named, registry
from bt_grasp.tools.cli.show import to_dot

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_TERMINATED", "SIM_TICK_RATE", "BadInput", "build_parser", "main", "to_dot"]

#: The commands, in the order ``bt-grasp --help`` lists them.
COMMANDS = (run, calibrate, replay, view, validate, show, interop.EXPORT, interop.IMPORT, behaviours, sim, objects, bench, scenario, dataset, train, perf, twin)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bt-grasp", description="Behaviour-tree task executive for selective robotic grasping.")
    parser.add_argument("--version", action="version", version=f"%(prog)s {bt_grasp.__version__}", help="print the version and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    plugin_options(sub)
    return parser


def interrupted(args: argparse.Namespace, signum: int) -> str:
    """The line said on stderr when a command stops on a signal."""
    import signal

    line = f"bt-grasp: {'interrupted' if signum == signal.SIGINT else 'terminated'} ({signal.Signals(signum).name})"
    if hasattr(args, "workers"):  # the commands that run tasks on an executor
        line += "; workers stopped"
        if getattr(args, "out", None):
            line += f", finished results kept: a rerun with the same --out ({args.out}) resumes"
    return line


def main(argv: Sequence[str] | None = None) -> int:
    import signal

    from bt_grasp.tools.executor import Terminated, handling_interrupts, interrupted_by
    from bt_grasp.tree import TreeError

    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse: a bad option, said on stderr with the usage (2), or --help (0)
        return exc.code if isinstance(exc.code, int) else EXIT_BAD_INPUT
    # Ctrl-C and SIGTERM raise in this thread (even when a shell started us as a background job with SIGINT ignored: Ctrl-C must
    # still stop the arm), so that the running behaviours terminate and the workers stop before we exit.
    with handling_interrupts():
        try:
            with plugins_named(getattr(args, "plugin", ())):
                if hasattr(args, "plugin"):
                    registry()  # a plugin that cannot be loaded is said before any work
                code = int(args.func(args))
            sys.stdout.flush()  # a closed pipe says so here, not in the interpreter's exit
        except TreeError as exc:
            print(str(exc), file=sys.stderr)
            return EXIT_BAD_INPUT
        except BadInput as exc:
            print(f"bt-grasp: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt as exc:  # Terminated (SIGTERM) is one too
            signum = exc.signum if isinstance(exc, Terminated) else interrupted_by() or signal.SIGINT
            print(interrupted(args, signum), file=sys.stderr)
            return EXIT_TERMINATED if signum == signal.SIGTERM else EXIT_INTERRUPTED
        except BrokenPipeError as exc:  # the output's reader went away (``| head -1``)
            return closed_output(exc)
        except Exception as exc:  # the last resort: every bad input is BadInput or TreeError above (exit 2); this is a bug
            return internal_error(exc)
        # a command that stopped on the signal itself (``run`` terminates its behaviours and reports) exits as the signal says
        return EXIT_TERMINATED if code == EXIT_INTERRUPTED and interrupted_by() == signal.SIGTERM else code

