"""The live web view of a running tree (``bt-grasp run --serve [PORT]``), served on 127.0.0.1 by a stdlib HTTP server.

:class:`LiveView` is a listener of the run's events, like
:class:`~bt_grasp.tree.runlog.RunLog`: the runner's thread hands it each event
and it appends it to a list under a lock (nothing else: the tick never waits
for a browser).  The server's threads answer:

``GET /``
    the page (:func:`bt_grasp.tools.view.render_page`) with the events so far;
``GET /events?since=N``
    ``{"events": [...], "next": M, "done": bool}``: at most
    :data:`MAX_EVENTS_PER_ANSWER` events from the N-th on (the page asks again
    at once while there are more, every :data:`~bt_grasp.tools.view.POLL_MS`
    otherwise); ``done`` once the end event has been handed out;
``GET /picture/N``
    the image of the N-th event, a ``picture`` event (its file read when asked,
    relative to the run log's folder).

The server lives as long as the command: it serves while the run goes on and,
after the run's end, the finished run until the user stops it (Ctrl-C, see
:meth:`LiveView.serve_until_interrupted`); :meth:`LiveView.close` stops it.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Sequence
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from bt_grasp.tools.view import picture_file, read_picture, render_page
from bt_grasp.tree.loading.model import NodeInfo

#: The port ``--serve`` takes when given none.
DEFAULT_PORT = 8765
#: The address served: this machine only.
HOST = "127.0.0.1"
#: Events in one answer to ``/events`` (a page that joins a long run late catches up in several).
MAX_EVENTS_PER_ANSWER = 2000


class LiveView:
    """Serves the web view of one run while it runs.

    Args:
        nodes: the tree's nodes (the loaded tree's).
        title: the page's title.
        base: the folder that relative ``picture`` files are in (the run log's).
        port: the TCP port on 127.0.0.1 (0: any free one; :attr:`url` says which).

    Raises:
        OSError: the port cannot be bound (in use, or one this user may not take), from the constructor.
    """

    def __init__(self, nodes: Sequence[NodeInfo], *, title: str, base: Path, port: int = DEFAULT_PORT):
        self.nodes = list(nodes)
        self.title = title
        self.base = base
        self._events: list[dict[str, Any]] = []
        self._lock = threading.Lock()
        self._ended = False
        self._server = ThreadingHTTPServer((HOST, port), self._handler())
        self._server.daemon_threads = True
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self._server.server_address[1]}/"

    def start(self) -> str:
        """Serve on a thread of its own; the page's address."""
        self._thread = threading.Thread(target=self._server.serve_forever, name="bt-grasp view server", daemon=True)
        self._thread.start()
        return self.url

    def __call__(self, event: dict[str, Any]) -> None:
        """A run event (on the runner's thread): appended, nothing more."""
        with self._lock:
            self._events.append(event)
            if event["event"] == "end":
                self._ended = True

    def serve_until_interrupted(self) -> None:
        """Keep serving the finished run until Ctrl-C (or SIGTERM), which ends this call quietly."""
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            return

    def close(self) -> None:
        """Stop serving (an answer under way is finished) and release the port."""
        if self._thread is not None:
            self._server.shutdown()
            self._thread.join()
            self._thread = None
        self._server.server_close()

    # what the server's threads read

    def _since(self, start: int) -> tuple[list[dict[str, Any]], int, bool]:
        with self._lock:
            start = max(0, min(start, len(self._events)))
            chunk = self._events[start:start + MAX_EVENTS_PER_ANSWER]
            done = self._ended and start + len(chunk) == len(self._events)
        return [self._for_page(start + i, e) for i, e in enumerate(chunk)], start + len(chunk), done

    @staticmethod
    def _for_page(index: int, event: dict[str, Any]) -> dict[str, Any]:
        return {**event, "src": f"picture/{index}"} if event["event"] == "picture" else event

    def _picture(self, index: int) -> tuple[bytes, str] | str:
        with self._lock:
            event = self._events[index] if 0 <= index < len(self._events) else None
        if event is None or event["event"] != "picture":
            return "no such picture event"
        return read_picture(picture_file(event, self.base))

    def _page(self) -> str:
        events, _, _ = self._since(0)
        with self._lock:
            whole = len(events) == len(self._events)
        # a page of a long run starts with the first answer's worth of events and asks for the rest
        return render_page(self.nodes, events, title=self.title, live=not (whole and self._ended))

    def _handler(self) -> type[BaseHTTPRequestHandler]:
        view = self

        class Handler(BaseHTTPRequestHandler):
            server_version = "bt-grasp-view"

            def log_message(self, format: str, *args: Any) -> None:  # noqa: A002  (the stdlib's name)
                """Quiet: the run's text is on the terminal."""

            def _send(self, status: int, body: bytes, media: str) -> None:
                self.send_response(status)
                self.send_header("Content-Type", media)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:  # noqa: N802  (the stdlib's name)
                url = urlsplit(self.path)
                try:
                    if url.path in ("/", "/index.html"):
                        self._send(HTTPStatus.OK, view._page().encode("utf-8"), "text/html; charset=utf-8")
                    elif url.path == "/events":
                        since = parse_qs(url.query).get("since", ["0"])[0]
                        if not since.isascii() or not since.isdigit():
                            self._send(HTTPStatus.BAD_REQUEST, b"since: a whole number of events", "text/plain")
                            return
                        events, after, done = view._since(int(since))
                        body = json.dumps({"events": events, "next": after, "done": done}, separators=(",", ":"), allow_nan=False)
                        self._send(HTTPStatus.OK, body.encode("utf-8"), "application/json")
                    elif url.path.startswith("/picture/") and url.path[9:].isascii() and url.path[9:].isdigit():
                        found = view._picture(int(url.path[9:]))
                        if isinstance(found, str):
                            self._send(HTTPStatus.NOT_FOUND, found.encode("utf-8"), "text/plain; charset=utf-8")
                        else:
                            self._send(HTTPStatus.OK, *found)
                    else:
                        self._send(HTTPStatus.NOT_FOUND, b"not found", "text/plain")
                except (BrokenPipeError, ConnectionResetError):  # the browser went away mid-answer
                    pass

        return Handler
