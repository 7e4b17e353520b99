"""``bt-grasp export --btcpp`` and ``bt-grasp import``: tree files as BehaviorTree.CPP 4 XML (for Groot2) and back.

What maps to what is in :mod:`bt_grasp.tree.btcpp` and ``docs/trees.md``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from bt_grasp.tools.cli.common import EXIT_OK, BadInput, assignments, output_file, output_folder, registry, tree_file, write_output


@dataclass(frozen=True)
class Command:
    """One command of this module, as :data:`bt_grasp.tools.cli.COMMANDS` lists them (an object with ``add_parser``)."""

    add_parser: Callable[[Any], None]


def add_export(sub: Any) -> None:
    p = sub.add_parser("export", help="write a tree as BehaviorTree.CPP 4 XML (Groot2 opens it)")
    p.add_argument("tree", help="the YAML tree file, or a shipped tree's name (pick_tabletop)")
    p.add_argument("--btcpp", action="store_true", required=True, help="BehaviorTree.CPP 4 XML, with its subtrees and a TreeNodesModel (the one format)")
    p.add_argument("-o", "--out", metavar="FILE", default=None, help="write the XML into FILE (default: print it)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="a value of one of the file's declared parameters")
    p.set_defaults(func=cmd_export)


def add_import(sub: Any) -> None:
    p = sub.add_parser("import", help="make tree files of BehaviorTree.CPP 4 XML whose nodes the registry knows")
    p.add_argument("xml", help="the XML file")
    p.add_argument("-o", "--out", metavar="TREE.yaml", default=None,
                   help="write the main tree into TREE.yaml and its subtrees into TREE_subtrees/ beside it (default: print the main "
                        "tree, when it has no subtrees)")
    p.set_defaults(func=cmd_import)


EXPORT = Command(add_export)
IMPORT = Command(add_import)


def cmd_export(args: argparse.Namespace) -> int:
    from bt_grasp.tree.btcpp import export_xml
    from bt_grasp.tree.loader import load_tree

    path = tree_file(args.tree)
    params = assignments(args.param, "--param")
    if args.out is not None:
        output_file(args.out, "--out", inputs=load_tree(path, registry(), params=params).files)
    text = export_xml(path, registry(), params=params)
    if args.out is None:
        sys.stdout.write(text)
    else:
        write_output(args.out, text, "--out")
    return EXIT_OK


def cmd_import(args: argparse.Namespace) -> int:
    from bt_grasp.tree import Diagnostic, TreeError, load_tree
    from bt_grasp.tree.btcpp import import_xml

    out = Path(args.out) if args.out is not None else None
    folder = f"{out.stem if out else 'tree'}_subtrees"
    if out is not None:
        output_file(args.out, "--out", inputs=[args.xml])
        output_folder(str(out.parent / folder), "--out (its subtrees' folder)")
    imported = import_xml(args.xml, registry(), folder)
    if out is None and len(imported.files) > 1:
        raise BadInput(f"{args.xml}: the tree includes {len(imported.files) - 1} subtree(s), which are written as files of their own: "
                       "give --out TREE.yaml")
    target = out or Path(f"{imported.main}.yaml")
    texts = imported.paths(target)
    with tempfile.TemporaryDirectory(prefix="bt-grasp-import-") as scratch:  # the files must load before any is written
        staged = Path(scratch) / target.name
        for path, text in imported.paths(staged).items():
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text, encoding="utf-8")
        try:
            load_tree(staged, registry())
        except TreeError as exc:
            raise TreeError([Diagnostic(d.file.replace(str(Path(scratch)), str(target.parent)), d.line, d.column, d.node,
                                        f"{d.message} (in the tree made of {args.xml})") for d in exc.diagnostics]) from None
    if out is None:
        sys.stdout.write(texts[target])
        return EXIT_OK
    for path, text in texts.items():
        write_output(path, text, "--out")
        print(f"wrote {path}")
    return EXIT_OK
