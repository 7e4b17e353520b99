"""``bt-grasp show``: a tree's structure, as text, Graphviz dot, or a picture (SVG, PNG) drawn without system tools."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from typing import Any

from bt_grasp.tools.cli.common import EXIT_OK, BadInput, load, output_file, write_output


def add_parser(sub: Any) -> None:
    p = sub.add_parser("show", help="print a tree's structure, or draw it")
    p.add_argument("tree", help="the YAML tree file, or a shipped tree's name (pick_tabletop)")
    p.add_argument("--dot", action="store_true", help="Graphviz dot instead of text")
    p.add_argument("--svg", metavar="FILE", default=None, help="draw the tree as SVG into FILE (parameters and ports show on hover)")
    p.add_argument("--png", metavar="FILE", default=None, help="draw the tree as PNG into FILE")
    p.set_defaults(func=cmd_show)


def cmd_show(args: argparse.Namespace) -> int:
    from bt_grasp.tree.text import render_tree

    pictures = [(option, path) for option, path in (("--svg", args.svg), ("--png", args.png)) if path is not None]
    for option, path in pictures:
        output_file(path, option, inputs=[args.tree])
    if args.dot and pictures:
        raise BadInput(f"--dot prints the tree; {pictures[0][0]} draws it into a file: give one")
    tree = load(args.tree)
    for option, path in pictures:
        output_file(path, option, inputs=tree.files)
    if not pictures:
        print(to_dot(tree.nodes) if args.dot else render_tree(tree.nodes))
        return EXIT_OK
    from bt_grasp.tree.picture import layout_tree, to_png, to_svg

    layout = layout_tree(tree.nodes)
    for option, path in pictures:
        data = to_svg(layout, title=f"{tree.name} ({args.tree})").encode("utf-8") if option == "--svg" else to_png(layout)
        write_output(path, data, option)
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
