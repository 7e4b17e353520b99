"""``bt-grasp replay``: a run log's tick-by-tick text, as the live run printed it."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bt_grasp.tools.cli.common import EXIT_FAILED, EXIT_OK, BadInput, colour, text_options


def add_parser(sub: Any) -> None:
    p = sub.add_parser("replay", help="print a run log's tick-by-tick text, as the live run printed it")
    p.add_argument("log", help="the JSONL run log")
    text_options(p)
    p.set_defaults(func=cmd_replay)


def cmd_replay(args: argparse.Namespace) -> int:
    from bt_grasp.tree import TickPrinter, read_events

    printer = TickPrinter(sys.stdout, every_tick=args.every_tick, quiet=args.quiet, colour=colour(args.colour, sys.stdout))
    if not Path(args.log).is_file():
        raise BadInput(f"run log '{args.log}' not found")
    status = "INVALID"
    ended = False
    try:
        for event in read_events(args.log):
            printer(event)
            if event["event"] == "end":
                status, ended = event["result"]["status"], True
    except (ValueError, KeyError, TypeError) as exc:
        raise BadInput(f"cannot replay '{args.log}': {exc}") from None
    if not ended:
        print(f"replay: '{args.log}' has no end event (the run was cut short)", file=sys.stderr)
    return EXIT_OK if status == "SUCCESS" else EXIT_FAILED
