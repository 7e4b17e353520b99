"""``bt-grasp view``: the web view of a run log, as one self-contained HTML file (no server, nothing fetched)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bt_grasp.tools.cli.common import EXIT_FAILED, EXIT_OK, BadInput, output_file, write_output


def add_parser(sub: Any) -> None:
    p = sub.add_parser("view", help="write the web view of a run log: one HTML file to open in a browser")
    p.add_argument("log", help="the JSONL run log (bt-grasp run --log)")
    p.add_argument("-o", "--out", required=True, metavar="FILE", help="the HTML file to write")
    p.set_defaults(func=cmd_view)


def cmd_view(args: argparse.Namespace) -> int:
    """Read the whole log as a run (a malformed one is refused at its line), put its pictures in, write the page."""
    from bt_grasp.tools.view import embedded, render_page
    from bt_grasp.tree import RunLogError, RunReader
    from bt_grasp.tree.loading.model import NodeInfo

    output_file(args.out, "--out", inputs=[args.log])
    base = Path(args.log).parent
    events: list[dict[str, Any]] = []
    try:
        for event in (reader := RunReader(args.log)):
            events.append(embedded(event, base) if event["event"] == "picture" else event)
    except RunLogError as exc:
        raise BadInput(f"cannot view: {exc}") from None
    start = events[0]
    nodes = [NodeInfo.from_dict(d) for d in start["nodes"]]
    missing = [e for e in events if e["event"] == "picture" and "missing" in e]
    page = render_page(nodes, events, title=f"{start['tree']} — {args.log}", cut_short=reader.cut_short)
    write_output(args.out, page, "--out")
    ticks = sum(1 for e in events if e["event"] == "tick")
    pictures = sum(1 for e in events if e["event"] == "picture")
    print(f"view: {args.out} ({ticks} ticks, {pictures} decision picture{'s' if pictures != 1 else ''}"
          f"{f', {len(missing)} missing' if missing else ''}; open it in a browser)", file=sys.stderr)
    for event in missing[:5]:
        print(f"view: picture {event.get('file', '')!r} of tick {event.get('tick', '?')}: {event['missing']}", file=sys.stderr)
    if reader.cut_short is not None:
        print(f"view: '{args.log}' was {reader.cut_short}: the page shows the run up to there", file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def serve_option(p: argparse.ArgumentParser) -> None:
    """``--serve [PORT]`` of ``bt-grasp run``."""
    from bt_grasp.tools.cli.common import number
    from bt_grasp.tools.view.server import DEFAULT_PORT

    p.add_argument("--serve", nargs="?", const=DEFAULT_PORT, default=None, type=number(int, min=0, max=65535), metavar="PORT",
                   help=f"serve the run's web view on 127.0.0.1 while it runs (default port {DEFAULT_PORT}; 0: any free port), "
                        "and after its end until Ctrl-C")


def live_view(args: argparse.Namespace, tree: Any, listeners: list[Any]) -> Any:
    """With ``--serve``: the run's :class:`~bt_grasp.tools.view.server.LiveView`, serving, among ``listeners``; else None.
    Pictures named relative to the run log's folder are found there (the working folder without ``--log``)."""
    import errno

    if args.serve is None:
        return None
    from bt_grasp.tools.view.server import HOST, LiveView

    base = Path(args.log).parent if args.log else Path.cwd()
    try:
        view = LiveView(tree.nodes, title=f"{tree.name} — live ({args.tree})", base=base, port=args.serve)
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            raise BadInput(f"--serve {args.serve}: port {args.serve} of {HOST} is in use (give another, or 0 for any free port)") from None
        raise BadInput(f"--serve {args.serve}: cannot serve on {HOST}:{args.serve} ({exc.strerror or exc})") from None
    listeners.append(view)
    print(f"bt-grasp: the run's web view: {view.start()} (live; after the run's end it stays until Ctrl-C)", file=sys.stderr)
    return view


def after_run(view: Any, result: Any) -> None:
    """Serve the finished run's view until Ctrl-C (or SIGTERM), then stop the server."""
    try:
        print(f"bt-grasp: the run has ended ({result.status}); its web view stays at {view.url} until Ctrl-C", file=sys.stderr)
        view.serve_until_interrupted()
    finally:
        view.close()
