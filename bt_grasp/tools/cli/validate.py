"""``bt-grasp validate``: check tree files; errors on stderr as ``FILE:LINE:COL: node: message``."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from bt_grasp.tools.cli.common import EXIT_BAD_INPUT, EXIT_OK, load


def add_parser(sub: Any) -> None:
    p = sub.add_parser("validate", help="check tree files; errors on stderr as FILE:LINE:COL: node: message")
    p.add_argument("files", nargs="+", help="tree files, or shipped trees' names (pick_tabletop)")
    p.set_defaults(func=cmd_validate)


def cmd_validate(args: argparse.Namespace) -> int:
    from bt_grasp.tree import TreeError

    bad = 0
    for path in args.files:
        try:
            load(path)
        except TreeError as exc:
            bad += 1
            print(str(exc), file=sys.stderr)
        else:
            print(f"{path}: ok")
    return EXIT_BAD_INPUT if bad else EXIT_OK
