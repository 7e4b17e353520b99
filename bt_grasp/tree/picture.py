"""Pictures of a tree: a tidy top-down layout of the static tree, drawn as SVG or PNG without system tools.

:func:`layout_tree` places each node of a loaded tree's depth-first node list
(:class:`~bt_grasp.tree.loader.NodeInfo`) in a box: parents above their
children, centred over them, each subtree a rigid block pushed as close to
its left sibling as their outlines allow, level by level (the contour method
of Reingold and Tilford).  Coordinates are pixels of the picture, x to the
right and y down from its top-left corner.

:func:`to_svg` draws the layout as SVG: composites as boxes with their symbol
(sequence ``→``, selector ``?``, parallel ``⇉``), decorators as pills, leaves
as white boxes, subtrees as boxes with a folder tab.  Every node is a ``<g
class="node ...">`` whose ``id`` comes from its path (:func:`node_id`), with
``data-index`` (its place in the node list), ``data-path`` (its path made
:func:`~bt_grasp.tree.text.printable`) and a ``<title>`` (its path, type, parameters and
ports) that a browser shows on hover; the web view (``bt-grasp view``) colours
the same elements by status.  :func:`to_png` draws the same layout with
Pillow.  Text is measured with the DejaVu Sans font that matplotlib ships, so
the boxes fit their text in both.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import PurePath
from typing import Any
from xml.sax.saxutils import escape, quoteattr

from bt_grasp.tree.loading.kinds import COMPOSITE_ATTRS, DECORATOR_ATTRS
from bt_grasp.tree.loading.model import NodeInfo
from bt_grasp.tree.text import printable

#: Font size of the text in a box, pixels.
FONT_PX = 12
#: Height of one line of text, pixels.
LINE_PX = 16
#: Space between a box's edge and its text, pixels (left and right, top and bottom).
PAD_X, PAD_Y = 9, 6
#: A box is at least, and at most, this wide (longer text is cut with an ellipsis), pixels.
MIN_BOX_PX, MAX_BOX_PX = 70, 230
#: Horizontal space between neighbouring subtrees, vertical space between levels, margin around the picture, pixels.
GAP_X, GAP_Y, MARGIN = 12, 34, 16

#: The symbols of the composites (BehaviorTree.CPP's and py_trees' conventions).
SYMBOLS = {"sequence": "→", "selector": "?", "parallel": "⇉"}

#: Fill and outline of each category of node (the web view recolours them by status).
COLOURS = {
    "composite": ("#e6eefb", "#3b5b92"),
    "decorator": ("#f1e9fa", "#7a4fa0"),
    "behaviour": ("#ffffff", "#4a4a4a"),
    "subtree": ("#e8f5e9", "#2f7d32"),
}
TEXT_COLOUR, CAPTION_COLOUR, EDGE_COLOUR = "#1a1a1a", "#555555", "#8a8a8a"


def category(node: NodeInfo) -> str:
    """``composite``, ``decorator``, ``behaviour`` or ``subtree``."""
    if node.kind in COMPOSITE_ATTRS:
        return "composite"
    if node.kind in DECORATOR_ATTRS:
        return "decorator"
    return "subtree" if node.kind == "subtree" else "behaviour"


@dataclass(frozen=True)
class Box:
    """Where one node is drawn: its box's top-left corner (``x``, ``y``) and size, pixels; ``lines`` the text in it."""

    node: NodeInfo
    x: float
    y: float
    width: float
    height: float
    lines: tuple[str, ...]

    @property
    def centre_x(self) -> float:
        return self.x + self.width / 2


@dataclass(frozen=True)
class Layout:
    """A tree laid out: one :class:`Box` per node (in the nodes' order), the ``(parent, child)`` edges as indices into
    ``boxes``, and the picture's size in pixels."""

    boxes: tuple[Box, ...]
    edges: tuple[tuple[int, int], ...]
    width: float
    height: float
    feedback_line: bool


@lru_cache(maxsize=4)
def _font(bold: bool, size: int = FONT_PX) -> Any:
    """The DejaVu Sans font that matplotlib ships (it has the arrows), for measuring and drawing."""
    from pathlib import Path

    import matplotlib
    from PIL import ImageFont

    name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
    return ImageFont.truetype(str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / name), size)


def text_width(text: str, bold: bool = False) -> float:
    """Width of ``text`` in pixels at :data:`FONT_PX`."""
    return float(_font(bold).getlength(text))


def _fit(text: str, room: float, bold: bool) -> str:
    """``text`` cut with an ellipsis to fit ``room`` pixels."""
    if text_width(text, bold) <= room:
        return text
    while text and text_width(text + "…", bold) > room:
        text = text[:-1]
    return text + "…"


def _short(value: Any) -> str:
    return value if isinstance(value, str) else json.dumps(value, ensure_ascii=False, default=str)


def caption(node: NodeInfo) -> str:
    """The second line of a node's box: a leaf's behaviour type, a subtree's file, a composite's or decorator's kind
    with its main attribute (``retry 3``, ``timeout 40 s``, ``guard settled == true``)."""
    a = node.attrs
    if node.kind == "behaviour":
        return node.type
    if node.kind == "subtree":
        return f"subtree {PurePath(str(a['file'])).name}" if "file" in a else "subtree"
    if node.kind == "retry" and "attempts" in a:
        return f"retry ×{a['attempts']}"
    if node.kind == "repeat" and "count" in a:
        return f"repeat ×{a['count']}"
    if node.kind == "timeout" and "seconds" in a:
        return f"timeout {a['seconds']:g} s" if isinstance(a["seconds"], (int, float)) else "timeout"
    if node.kind == "guard" and "key" in a:
        return f"guard {a['key']} {a.get('op', '==')} {_short(a.get('value'))}"
    if node.kind == "repeat_until" and "key" in a:
        return f"until {a['key']} {a.get('op', '==')} {_short(a.get('value'))}"
    if node.kind == "parallel" and "policy" in a:
        return f"parallel ({a['policy']})"
    return node.kind


def describe(node: NodeInfo) -> str:
    """What a hover shows of a node: its path, type and kind, parameters (or attributes) and blackboard ports, one per line
    (each made :func:`~bt_grasp.tree.text.printable`, so that a name cannot add lines or characters XML cannot hold)."""
    lines = [node.path, node.type if node.type == node.kind else f"{node.type} ({node.kind})"]
    lines += [f"{key} = {_short(value)}" for key, value in node.attrs.items()]
    if node.reads:
        lines.append("reads: " + ", ".join(node.reads))
    if node.writes:
        lines.append("writes: " + ", ".join(node.writes))
    return "\n".join(printable(line) for line in lines)


def node_id(path: str) -> str:
    """An XML id for a node's path, one to one: ASCII letters, digits and ``_`` kept, ``/`` as ``.``, anything else as
    ``-HEX-`` (``/pick/try 2`` is ``n.pick.try-20-2``)."""
    out = ["n"]
    for c in path:
        if c.isascii() and (c.isalnum() or c == "_"):
            out.append(c)
        elif c == "/":
            out.append(".")
        else:
            out.append(f"-{ord(c):x}-")
    return "".join(out)


def _children(nodes: Sequence[NodeInfo]) -> list[list[int]]:
    """Each node's children, as indices, from the depth-first list."""
    children: list[list[int]] = [[] for _ in nodes]
    stack: list[int] = []
    for i, node in enumerate(nodes):
        while stack and nodes[stack[-1]].depth >= node.depth:
            stack.pop()
        if stack:
            children[stack[-1]].append(i)
        stack.append(i)
    return children


def layout_tree(nodes: Sequence[NodeInfo], *, feedback_line: bool = False) -> Layout:
    """Lay out the tree of ``nodes`` (depth-first, the root first), parents above children.

    Args:
        nodes: the tree's nodes, as a loaded tree or a run log's start event lists them.
        feedback_line: leave a third, empty line in each box for the node's feedback (the web view fills it).

    Raises:
        ValueError: no nodes.
    """
    if not nodes:
        raise ValueError("a tree picture needs at least one node")
    lines: list[tuple[str, ...]] = []
    widths: list[float] = []
    room = MAX_BOX_PX - 2 * PAD_X
    for node in nodes:
        symbol = SYMBOLS.get(node.kind)
        name = printable(node.name)
        title = _fit(f"{symbol} {name}" if symbol else name, room, True)
        sub = _fit(printable(caption(node)), room, False)
        lines.append((title, sub))
        widths.append(min(MAX_BOX_PX, max(MIN_BOX_PX, max(text_width(title, True), text_width(sub)) + 2 * PAD_X)))
    height = 2 * PAD_Y + LINE_PX * (3 if feedback_line else 2)
    children = _children(nodes)
    offset = [0.0] * len(nodes)  # each node's centre relative to its parent's

    def place(i: int) -> list[tuple[float, float]]:
        """Lay out the subtree of node ``i``; its outline, per level from its own, as (left, right) about its centre."""
        half = widths[i] / 2
        if not children[i]:
            return [(-half, half)]
        outlines = [place(k) for k in children[i]]
        at = [0.0]
        merged = list(outlines[0])
        for outline in outlines[1:]:
            shift = max(merged[d][1] - outline[d][0] for d in range(min(len(merged), len(outline)))) + GAP_X
            at.append(shift)
            for d, (left, right) in enumerate(outline):
                if d < len(merged):
                    merged[d] = (merged[d][0], right + shift)
                else:
                    merged.append((left + shift, right + shift))
        centre = (at[0] + at[-1]) / 2
        for k, x in zip(children[i], at):
            offset[k] = x - centre
        return [(-half, half)] + [(left - centre, right - centre) for left, right in merged]

    outline = place(0)
    left = min(l for l, _ in outline)
    centres = [0.0] * len(nodes)
    centres[0] = MARGIN - left
    for i, kids in enumerate(children):
        for k in kids:
            centres[k] = centres[i] + offset[k]
    boxes = tuple(Box(node, centres[i] - widths[i] / 2, MARGIN + node.depth * (height + GAP_Y), widths[i], height,
                      lines[i] + (("",) if feedback_line else ())) for i, node in enumerate(nodes))
    edges = tuple((i, k) for i, kids in enumerate(children) for k in kids)
    right = max(b.x + b.width for b in boxes)
    bottom = max(b.y + b.height for b in boxes)
    return Layout(boxes, edges, right + MARGIN, bottom + MARGIN, feedback_line)


def _edge_path(parent: Box, child: Box) -> tuple[float, float, float, float, float]:
    """An elbow from the parent's bottom centre to the child's top centre: (x0, y0, y_mid, x1, y1)."""
    y0 = parent.y + parent.height
    return parent.centre_x, y0, y0 + GAP_Y / 2, child.centre_x, child.y


def _f(value: float) -> str:
    return f"{value:.1f}".rstrip("0").rstrip(".")


def to_svg(layout: Layout, *, title: str = "") -> str:
    """The layout as a standalone SVG document (UTF-8 text); every text escaped for XML."""
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" class="bt-tree" width="{_f(layout.width)}" height="{_f(layout.height)}" '
           f'viewBox="0 0 {_f(layout.width)} {_f(layout.height)}" font-family="DejaVu Sans, Verdana, Arial, sans-serif" '
           f'font-size="{FONT_PX}">']
    if title:
        out.append(f"<title>{escape(printable(title))}</title>")
    out.append(f'<g class="edges" fill="none" stroke="{EDGE_COLOUR}" stroke-width="1.2">')
    for i, k in layout.edges:
        x0, y0, ym, x1, y1 = _edge_path(layout.boxes[i], layout.boxes[k])
        out.append(f'<path d="M{_f(x0)},{_f(y0)} V{_f(ym)} H{_f(x1)} V{_f(y1)}"/>')
    out.append("</g>")
    for index, box in enumerate(layout.boxes):
        node, kind = box.node, category(box.node)
        fill, stroke = COLOURS[kind]
        out.append(f'<g class="node {kind} kind-{node_id(node.kind)[1:]}" id="{node_id(node.path)}" data-index="{index}" '
                   f'data-path={quoteattr(printable(node.path))}>')
        out.append(f"<title>{escape(describe(node))}</title>")
        x, y, w, h = _f(box.x), _f(box.y), _f(box.width), _f(box.height)
        if kind == "subtree":
            out.append(f'<path class="tab" d="M{x},{_f(box.y + 4)} v-7 h{_f(min(40.0, box.width / 3))} v7 z" fill="{fill}" stroke="{stroke}" stroke-width="1.2"/>')
        radius = box.height / 2 if kind == "decorator" else 4
        out.append(f'<rect class="box" x="{x}" y="{y}" width="{w}" height="{h}" rx="{_f(radius)}" fill="{fill}" stroke="{stroke}" '
                   f'stroke-width="{1.6 if kind == "composite" else 1.2}"/>')
        for n, text in enumerate(box.lines):
            cls = ("name", "caption", "feedback")[n]
            weight = ' font-weight="bold"' if n == 0 else ""
            colour = TEXT_COLOUR if n == 0 else CAPTION_COLOUR
            baseline = box.y + PAD_Y + LINE_PX * n + FONT_PX
            out.append(f'<text class="{cls}" x="{_f(box.centre_x)}" y="{_f(baseline)}" text-anchor="middle" fill="{colour}"{weight}>'
                       f"{escape(text)}</text>")
        out.append("</g>")
    out.append("</svg>")
    return "\n".join(out) + "\n"


def to_png(layout: Layout, *, scale: float = 2.0) -> bytes:
    """The layout drawn with Pillow as PNG bytes, ``scale`` pixels per layout pixel (2: sharp on a high-density screen)."""
    import io

    from PIL import Image, ImageDraw

    def s(v: float) -> int:
        return round(v * scale)

    image = Image.new("RGB", (s(layout.width), s(layout.height)), "white")
    draw = ImageDraw.Draw(image)
    for i, k in layout.edges:
        x0, y0, ym, x1, y1 = _edge_path(layout.boxes[i], layout.boxes[k])
        draw.line([(s(x0), s(y0)), (s(x0), s(ym)), (s(x1), s(ym)), (s(x1), s(y1))], fill=EDGE_COLOUR, width=max(1, s(1.2)), joint="curve")
    fonts = (_font(True, s(FONT_PX)), _font(False, s(FONT_PX)), _font(False, s(FONT_PX)))
    for box in layout.boxes:
        kind = category(box.node)
        fill, stroke = COLOURS[kind]
        if kind == "subtree":
            draw.rectangle([s(box.x), s(box.y - 3), s(box.x + min(40.0, box.width / 3)), s(box.y + 4)], fill=fill, outline=stroke, width=max(1, s(1.2)))
        radius = box.height / 2 if kind == "decorator" else 4
        draw.rounded_rectangle([s(box.x), s(box.y), s(box.x + box.width), s(box.y + box.height)], radius=s(radius), fill=fill,
                               outline=stroke, width=max(1, s(1.6 if kind == "composite" else 1.2)))
        for n, text in enumerate(box.lines):
            baseline = box.y + PAD_Y + LINE_PX * n + FONT_PX
            draw.text((s(box.centre_x), s(baseline)), text, font=fonts[n], fill=TEXT_COLOUR if n == 0 else CAPTION_COLOUR, anchor="ms")
    buffer = io.BytesIO()
    image.save(buffer, format="PNG", optimize=True)
    return buffer.getvalue()
