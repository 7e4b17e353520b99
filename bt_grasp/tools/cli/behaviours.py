"""``bt-grasp behaviours``: the registered behaviours with their parameters and keys, and the planners ``GenerateGrasps`` names;
as text, as JSON (``--json``), or as the JSON Schema of tree files (``--schema``) that an editor completes and checks them with."""

from __future__ import annotations

import argparse
import json
from typing import Any

from bt_grasp.tools.cli.common import EXIT_OK, BadInput, output_file, registry, write_output


def add_parser(sub: Any) -> None:
    p = sub.add_parser("behaviours", help="list the registered behaviours with their parameters and keys, and the grasp planners")
    shown = p.add_mutually_exclusive_group()
    shown.add_argument("--json", action="store_true", help="print them as one JSON object: behaviours (params, reads, writes, module, plugin) and planners")
    shown.add_argument("--schema", action="store_true",
                       help="the JSON Schema of tree files with these behaviours, for an editor (first line of a tree: "
                            "'# yaml-language-server: $schema=FILE')")
    p.add_argument("-o", "--out", default=None, metavar="FILE", help="write the JSON (--json or --schema) to FILE instead of printing it")
    p.set_defaults(func=cmd_behaviours)


def cmd_behaviours(args: argparse.Namespace) -> int:
    from bt_grasp.planning import PLANNERS
    from bt_grasp.tree.schema import registry_json, tree_schema
    from hal.sim.scene import PACKAGED

    if args.out is not None and not (args.json or args.schema):
        raise BadInput("--out writes the JSON of --json or --schema: give one of them")
    out = output_file(args.out, "--out") if args.out is not None else None
    known = registry()  # (making the registry registers the oracle planner)
    if args.json or args.schema:
        data = registry_json(known, PLANNERS) if args.json else tree_schema(known, scenes=tuple(PACKAGED))
        text = json.dumps(data, indent=2, ensure_ascii=False, default=str) + "\n"  # (a plugin's default that JSON has no type for: as text)
        if out is not None:
            write_output(out, text, "--out")
        else:
            print(text, end="")
        return EXIT_OK
    print(known.describe())
    print("\nplanners (GenerateGrasps' planner, with its options):")
    print(PLANNERS.describe())
    return EXIT_OK
