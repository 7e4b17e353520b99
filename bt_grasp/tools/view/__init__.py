"""The web view of a run: one self-contained HTML page, written from a run log (``bt-grasp view``) or served live from
a running tree (``bt-grasp run --serve``, :mod:`bt_grasp.tools.view.server`).

The page is the template of this package (``page.html``, ``view.css``,
``view.js``) with three things put in: the tree's picture
(:func:`bt_grasp.tree.picture.to_svg`, a line left in each box for the node's
feedback), the run's events as the run log holds them (see
:mod:`bt_grasp.tree.runlog`), and whether the page is live.  The script reads
the events, groups them by tick (a tick event carries only the changes, so it
accumulates the statuses, feedback and blackboard values up to the selected
tick), and draws the selected tick.  Nothing is fetched from a network: the
styles and the script are inline, and the decision pictures of ``picture``
events are put in as ``data:`` URIs (live, the server hands them out).
"""

from __future__ import annotations

import base64
import json
import re
from collections.abc import Iterable, Sequence
from importlib import resources
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

from bt_grasp.tree.loading.model import NodeInfo

#: A decision picture larger than this is not put into a page (said as missing, with its size).
MAX_PICTURE_BYTES = 32 * 1024 * 1024
#: The image formats a page shows, by their first bytes.
PICTURE_TYPES = {b"\x89PNG\r\n\x1a\n": "image/png", b"\xff\xd8\xff": "image/jpeg"}
#: How often a live page asks the server for new events, milliseconds.
POLL_MS = 250

_SLOTS = re.compile(r"<!--(TITLE|STYLE|TREE|DATA|SCRIPT)-->")


def _template(name: str) -> str:
    return resources.files(__name__).joinpath(name).read_text(encoding="utf-8")


def script_json(value: Any) -> str:
    """``value`` as JSON that is safe inside an HTML ``<script>`` element: ``<``, ``>`` and ``&`` written as ``\\u`` escapes,
    so that no text of a run (a node's name, a feedback message) can close the element or open a comment."""
    text = json.dumps(value, ensure_ascii=False, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026").replace("\u2028", "\\u2028").replace("\u2029", "\\u2029")


def picture_file(event: dict[str, Any], base: Path) -> Path:
    """The file of a ``picture`` event: its ``file``, relative to ``base`` (the run log's folder) unless absolute."""
    return base / str(event.get("file", ""))


def read_picture(path: Path) -> tuple[bytes, str] | str:
    """A decision picture's bytes and media type, or why it cannot be shown (a phrase: "no such file", "not a PNG or
    JPEG image")."""
    from bt_grasp.files import unreadable

    problem = unreadable(path, MAX_PICTURE_BYTES, "picture")
    if problem is not None:
        return problem
    try:
        data = path.read_bytes()
    except OSError as exc:
        return f"cannot read it ({exc.strerror or type(exc).__name__})"
    for magic, media in PICTURE_TYPES.items():
        if data.startswith(magic):
            return data, media
    return "not a PNG or JPEG image"


def embedded(event: dict[str, Any], base: Path) -> dict[str, Any]:
    """A ``picture`` event with its image put in as a ``data:`` URI (``src``), or ``missing`` saying why it is not."""
    if not isinstance(event.get("file"), str) or not event["file"]:
        return {**event, "missing": "the event names no file"}
    found = read_picture(picture_file(event, base))
    if isinstance(found, str):
        return {**event, "missing": found}
    data, media = found
    return {**event, "src": f"data:{media};base64,{base64.b64encode(data).decode('ascii')}"}


def tree_svg(nodes: Sequence[NodeInfo]) -> str:
    """The tree's picture for the page: its layout with a feedback line in each box, without the XML prolog."""
    from bt_grasp.tree.picture import layout_tree, to_svg

    return to_svg(layout_tree(nodes, feedback_line=True))


def render_page(nodes: Sequence[NodeInfo], events: Iterable[dict[str, Any]], *, title: str, live: bool = False,
                cut_short: str | None = None) -> str:
    """The page (HTML text) of a run.

    Args:
        nodes: the tree's nodes (from the start event, or the loaded tree when live).
        events: the run's events so far, as the run log holds them (pictures already :func:`embedded`, or, live, with a
            ``src`` the server answers).
        title: the page's title (the tree's name and where the run comes from).
        live: the page polls its server (``events?since=N``) for the events that follow.
        cut_short: why the log stops before the run's end, shown on the page.
    """
    data = {"live": live, "poll_ms": POLL_MS, "cut_short": cut_short, "events": list(events)}
    parts = {
        "TITLE": escape(title),
        "STYLE": _template("view.css"),
        "TREE": tree_svg(nodes),
        "DATA": script_json(data),
        "SCRIPT": _template("view.js"),
    }
    return _SLOTS.sub(lambda m: parts[m.group(1)], _template("page.html"))
