"""``bt-grasp behaviours``: the registered behaviours with their parameters and keys."""

from __future__ import annotations

import argparse
from typing import Any

from bt_grasp.tools.cli.common import EXIT_OK, registry


def add_parser(sub: Any) -> None:
    p = sub.add_parser("behaviours", help="list the registered behaviours with their parameters and keys")
    p.set_defaults(func=cmd_behaviours)


def cmd_behaviours(args: argparse.Namespace) -> int:
    print(registry().describe())
    return EXIT_OK
