"""``bt-grasp behaviours``: the registered behaviours with their parameters and keys, and the planners ``GenerateGrasps`` names."""

from __future__ import annotations

import argparse
from typing import Any

from bt_grasp.tools.cli.common import EXIT_OK, registry


def add_parser(sub: Any) -> None:
    p = sub.add_parser("behaviours", help="list the registered behaviours with their parameters and keys, and the grasp planners")
    p.set_defaults(func=cmd_behaviours)


def cmd_behaviours(args: argparse.Namespace) -> int:
    from bt_grasp.planning import PLANNERS

    print(registry().describe())  # (making the registry registers the oracle planner)
    print("\nplanners (GenerateGrasps' planner, with its options):")
    print(PLANNERS.describe())
    return EXIT_OK
