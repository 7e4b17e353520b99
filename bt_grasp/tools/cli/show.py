"""``bt-grasp show``: a tree's structure, as text or Graphviz dot."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from bt_grasp.tools.cli.common import EXIT_OK, load


def add_parser(sub: Any) -> None:
    p = sub.add_parser("show", help="print a tree's structure")
    p.add_argument("tree")
    p.add_argument("--dot", action="store_true", help="Graphviz dot instead of text")
    p.set_defaults(func=cmd_show)


def cmd_show(args: argparse.Namespace) -> int:
    from bt_grasp.tree.text import render_tree

    tree = load(args.tree)
    print(to_dot(tree.nodes) if args.dot else render_tree(tree.nodes))
    return EXIT_OK


def dot_text(text: Any) -> str:
    """``text`` inside a double-quoted DOT string: quotes and backslashes escaped (a name cannot close the string and add
    attributes, nor use DOT's ``\\N``, ``\\G`` or ``\\l``), line breaks as DOT's ``\\n``, other control characters dropped."""
    text = text if isinstance(text, str) else str(text)
    out = []
    for c in text:
        if c == "\\" or c == '"':
            out.append("\\" + c)
        elif c in "\r\n":
            out.append("\\n")
        elif c.isprintable():
            out.append(c)
    return "".join(out)


def to_dot(nodes: Sequence[Any]) -> str:
    """The static tree in Graphviz dot: composites as boxes, decorators as ellipses, leaves as notes."""
    shapes = {"sequence": "box", "selector": "box", "parallel": "box", "behaviour": "note", "subtree": "folder"}
    symbols = {"sequence": "→ ", "selector": "? ", "parallel": "⇉ "}
    lines = ["digraph tree {", '  graph [rankdir=TB, fontname="Helvetica"];', '  node [fontname="Helvetica"];']
    ids = {n.path: f"n{i}" for i, n in enumerate(nodes)}
    stack: list[Any] = []
    for n in nodes:
        label = f"{symbols.get(n.kind, '')}{dot_text(n.name)}" + (f"\\n{dot_text(n.type)}" if n.type != n.kind else f"\\n[{dot_text(n.kind)}]")
        lines.append(f'  {ids[n.path]} [label="{label}", shape={shapes.get(n.kind, "ellipse")}];')
        while stack and stack[-1].depth >= n.depth:
            stack.pop()
        if stack:
            lines.append(f"  {ids[stack[-1].path]} -> {ids[n.path]};")
        stack.append(n)
    lines.append("}")
    return "\n".join(lines)
