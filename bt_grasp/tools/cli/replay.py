"""``bt-grasp replay``: a run log's text, as the live run printed it."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from bt_grasp.tools.cli.common import EXIT_FAILED, EXIT_OK, BadInput, text_options, text_printer


def add_parser(sub: Any) -> None:
    p = sub.add_parser("replay", help="print a run log's text (its transitions, or the tree), as the live run printed it")
    p.add_argument("log", help="the JSONL run log")
    text_options(p)
    p.set_defaults(func=cmd_replay)


def cmd_replay(args: argparse.Namespace) -> int:
    """Check the whole log first (nothing is printed of a log that is not a run), then print it as the run did."""
    from bt_grasp.tree import RunLogError, RunReader

    printer = text_printer(args, sys.stdout)
    try:
        for _ in (checked := RunReader(args.log)):
            pass
        for event in (reader := RunReader(args.log)):
            printer(event)
    except RunLogError as exc:
        raise BadInput(f"cannot replay: {exc}") from None
    if reader.cut_short is not None or reader.result is None:
        print(f"replay: '{args.log}' was {reader.cut_short or checked.cut_short or 'cut short'}: the run's result is unknown", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK if reader.result["status"] == "SUCCESS" else EXIT_FAILED
