"""The run's event stream: one JSON object per line, written live and read back for replay.

A run emits four kinds of event, each a JSON-ready dict:

``start``
    ``tree``, ``file``, ``seed``, ``tick_rate`` (Hz), ``nodes`` (the static
    tree, depth-first), ``blackboard`` (initial values, summarised).
``tick``
    ``tick`` (1-based), ``time`` (seconds of the run's clock), ``status``: the
    nodes whose status or feedback changed, as ``[path, STATUS, feedback]``,
    and ``writes``: the blackboard writes of the tick, as ``[key, summary]``.
``picture``
    a file a leaf drew into the run's folder (:class:`RunFolder`): ``tick``
    and ``time`` (of the tick it was drawn in; the event follows that tick's),
    ``node`` (the leaf's path) and ``file``, relative to the run log's
    folder (absolute when the file lies elsewhere, or the run has no log).
``end``
    the :class:`~bt_grasp.tree.runner.RunResult` as a dict.

Other components add events of their own (``fault`` for injected faults)
through :meth:`RunLog.event`.  Large values are summarised by
:func:`summarise` (arrays by shape and dtype), so a log stays small.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np

#: Lists, tuples and dicts longer than this are summarised by their length.
MAX_INLINE_ITEMS = 16
#: Strings longer than this are cut.
MAX_INLINE_CHARS = 200


def summarise(value: Any, depth: int = 0) -> Any:
    """A small JSON-ready stand-in for ``value``.

    Scalars are kept; numpy arrays become ``{"array": shape, "dtype": ...}``;
    short containers are summarised element by element; long ones by length;
    dataclasses by their type and fields; anything else by its type name.
    """
    if value is None or isinstance(value, (bool, int, str)):
        if isinstance(value, str) and len(value) > MAX_INLINE_CHARS:
            return value[:MAX_INLINE_CHARS] + "..."
        return value
    if isinstance(value, float):
        return value if np.isfinite(value) else str(value)
    if isinstance(value, np.generic):
        return summarise(value.item(), depth)
    if isinstance(value, np.ndarray):
        if value.size <= 4 and value.ndim <= 1:
            return {"array": list(value.shape), "dtype": str(value.dtype), "values": [summarise(v) for v in value.tolist()]}
        return {"array": list(value.shape), "dtype": str(value.dtype)}
    if isinstance(value, enum.Enum):
        return str(value.name)
    if depth >= 3:
        return {"type": type(value).__name__}
    if isinstance(value, (list, tuple)):
        if len(value) > MAX_INLINE_ITEMS:
            return {"type": type(value).__name__, "len": len(value)}
        return [summarise(v, depth + 1) for v in value]
    if isinstance(value, dict):
        if len(value) > MAX_INLINE_ITEMS:
            return {"type": "dict", "len": len(value)}
        return {str(k): summarise(v, depth + 1) for k, v in value.items()}
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = {f.name: summarise(getattr(value, f.name), depth + 1) for f in dataclasses.fields(value)}
        return {"type": type(value).__name__, **fields}
    return {"type": type(value).__name__}


class RunFolder:
    """The folder of one run's own files (the decision pictures its leaves draw), and how its run log names them.

    The runner hands it to every node's ``setup`` (``run_folder``); a leaf asks it for a file's path (:meth:`file`), has
    the file written, and says so (:meth:`saved`); the runner then adds a ``picture`` event after the tick's.  Nothing is
    made until the first file: a run that draws nothing leaves no folder.

    Args:
        path: the folder; with ``numbered``, the stem of one: the first of ``PATH-1``, ``PATH-2``, ... that does not
            exist yet is claimed (made) at the first file, so that runs never share one.
        log_dir: the run log's folder, which a ``picture`` event's ``file`` is relative to (None: the run has no log,
            and the files are named by absolute paths).
        numbered: claim a fresh numbered folder (see ``path``).
    """

    def __init__(self, path: str | Path, log_dir: str | Path | None = None, *, numbered: bool = False):
        self.wanted = Path(path)
        self.log_dir = Path(log_dir) if log_dir is not None else None
        self.numbered = numbered
        self._made: Path | None = None
        self._saved: list[tuple[str, str]] = []

    @classmethod
    def beside(cls, log: str | Path) -> "RunFolder":
        """The folder of the run whose log is ``log``: beside it, named after it (``run.jsonl`` -> ``run_files/``)."""
        log = Path(log)
        return cls(log.with_name(f"{log.stem}_files"), log.parent)

    @property
    def path(self) -> Path:
        """The run's folder, made (claimed, when numbered) on first use."""
        if self._made is None:
            if not self.numbered:
                self.wanted.mkdir(parents=True, exist_ok=True)
                self._made = self.wanted
            else:
                self.wanted.parent.mkdir(parents=True, exist_ok=True)
                number = 1
                while True:
                    candidate = self.wanted.with_name(f"{self.wanted.name}-{number}")
                    try:
                        candidate.mkdir()
                    except FileExistsError:
                        number += 1
                        continue
                    self._made = candidate
                    break
        return self._made

    def file(self, name: str, folder: str = "") -> Path:
        """Where a file of the run goes: ``name`` in the run's folder, or in its sub-folder ``folder`` (an absolute
        ``folder`` is used as it is)."""
        return (self.path / folder if folder else self.path) / name

    def reference(self, file: str | Path) -> str:
        """How the run log names ``file``: relative to the log's folder when it lies under it, else its absolute path."""
        file = Path(file).absolute()
        if self.log_dir is not None and file.is_relative_to(self.log_dir.absolute()):
            return file.relative_to(self.log_dir.absolute()).as_posix()
        return str(file)

    def saved(self, node: str, file: str | Path) -> None:
        """The leaf at path ``node`` wrote ``file`` (in this tick): the runner announces it after the tick's event."""
        self._saved.append((node, self.reference(file)))

    def take_saved(self) -> list[tuple[str, str]]:
        """The files said saved since the last call, as (node, file as the log names it)."""
        saved, self._saved = self._saved, []
        return saved


class RunLog:
    """Writes a run's events to a JSONL file.

    Every event that carries a change (a status, a blackboard write, a fault,
    the start and the end) is flushed at once, so a crash loses nothing but
    the times of idle ticks; idle ticks are buffered.  The file is created at
    the first event: a run refused before it starts (a bad scene) leaves an
    older log where it was.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._fh: IO[str] | None = None
        self._closed = False

    def event(self, event: dict[str, Any]) -> None:
        if self._closed:
            raise ValueError(f"run log {self.path} is closed")
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = self.path.open("w", encoding="utf-8")
        self._fh.write(json.dumps(event, separators=(",", ":"), allow_nan=False) + "\n")
        if event["event"] != "tick" or event["status"] or event["writes"]:
            self._fh.flush()

    def close(self) -> None:
        self._closed = True
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> "RunLog":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


#: A run log larger than this is refused before it is read (a day's run at 25 Hz is about 200 MB).
MAX_LOG_BYTES = 512 * 1024 * 1024
#: A single line (event) longer than this is refused (the start event of a 100,000-node tree is about 10 MB).
MAX_LINE_BYTES = 64 * 1024 * 1024
#: The statuses a tick may report, and those a run may end with.
STATUSES = ("SUCCESS", "FAILURE", "RUNNING", "INVALID")
END_STATUSES = ("SUCCESS", "FAILURE", "INVALID")
#: The event kinds a run log holds (``device``: a scenario's device calls).
EVENT_KINDS = ("start", "tick", "fault", "device", "picture", "end")


class RunLogError(ValueError):
    """A run log that cannot be read as one, as ``FILE:LINE: message`` (or ``FILE: message`` for the whole file)."""


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not JSON (a run log holds finite numbers only)")


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r}")
        out[key] = value
    return out


def _open_log(path: str | Path, max_bytes: int) -> IO[bytes]:
    """The log, opened for reading once it is known to be a regular file of at most ``max_bytes``."""
    from bt_grasp.files import unreadable

    problem = unreadable(path, max_bytes, "run log")
    if problem is not None:
        raise RunLogError(f"{path}: {problem}")
    try:
        return Path(path).open("rb")
    except OSError as exc:
        raise RunLogError(f"{path}: cannot read the run log ({exc.strerror or type(exc).__name__})") from None


def _records(path: str | Path, max_bytes: int) -> Iterator[tuple[int, dict[str, Any] | None, str]]:
    """``(line number, event, "")`` for each non-blank line; ``(number, None, why)`` for a last line cut off mid-way
    (no newline at its end, and not JSON).  Raises :class:`RunLogError` for anything else that is not an event."""
    read = 0
    with _open_log(path, max_bytes) as fh:
        number = 0
        while True:
            raw = fh.readline(MAX_LINE_BYTES + 1)
            if not raw:
                return
            number += 1
            read += len(raw)
            if len(raw) > MAX_LINE_BYTES:
                raise RunLogError(f"{path}:{number}: a line longer than {MAX_LINE_BYTES / 2**20:.0f} MiB")
            if read > max_bytes:
                raise RunLogError(f"{path}: more than the {max_bytes / 2**20:.0f} MiB a run log may be (it grew while read)")
            complete = raw.endswith(b"\n")
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                if not complete:
                    yield number, None, "its last line is cut off"
                    return
                raise RunLogError(f"{path}:{number}: not UTF-8 text (byte {exc.start + 1} of the line)") from None
            if not line.strip():
                continue
            try:
                event = json.loads(line, parse_constant=_no_constant, object_pairs_hook=_no_duplicates)
            except json.JSONDecodeError as exc:
                if not complete:
                    yield number, None, "its last line is cut off"
                    return
                raise RunLogError(f"{path}:{number}: not a JSON line: {exc.msg} (column {exc.colno})") from None
            except RecursionError:
                raise RunLogError(f"{path}:{number}: not a run-log event (JSON nested too deeply)") from None
            except ValueError as exc:  # NaN, a duplicate key, an integer of thousands of digits
                raise RunLogError(f"{path}:{number}: not a JSON line: {exc}") from None
            if not isinstance(event, dict) or "event" not in event:
                raise RunLogError(f"{path}:{number}: not a run-log event (no 'event' field)")
            yield number, event, ""


def read_events(path: str | Path, *, max_bytes: int = MAX_LOG_BYTES) -> Iterator[dict[str, Any]]:
    """The events of a run log, in order, each a JSON object with an ``event`` field (see :class:`RunReader` for a log
    checked as a run).

    Raises:
        RunLogError: (a ValueError) the file is not a regular file, is too large, or a line is not a JSON object, naming
            the file and line.
    """
    for number, event, why in _records(path, max_bytes):
        if event is None:
            raise RunLogError(f"{path}:{number}: not a JSON line: {why}")
        yield event


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


class RunReader:
    """A run log read as a run: every event checked against what a run writes, with its line number.

    Iterate it for the events, in order.  A run starts with one ``start`` event (a log without one is not a run), its
    ``tick`` events count up from 1 on a clock that does not go back, and name nodes of the start event's tree with a
    status of :data:`STATUSES`; nothing follows its ``end`` event, whose tick count is that of the last tick.  A log
    that stops before its end event, or in the middle of its last line, was cut short: the events up to there are
    given, and :attr:`cut_short` says where it stops.

    Attributes (once iterated):
        events: how many events were read.
        result: the ``end`` event's result (``None`` when the log was cut short).
        cut_short: why the log is incomplete (``None`` when it is complete).

    Raises:
        RunLogError: while iterating, at the first event that is not what a run writes (``FILE:LINE: message``), or
            when the log is empty.
    """

    def __init__(self, path: str | Path, *, max_bytes: int = MAX_LOG_BYTES):
        self.path = path
        self.max_bytes = max_bytes
        self.events = 0
        self.result: dict[str, Any] | None = None
        self.cut_short: str | None = None

    def __iter__(self) -> Iterator[dict[str, Any]]:
        self.events, self.result, self.cut_short = 0, None, None
        paths: set[str] = set()
        started, last_tick, last_time, last_line = False, 0, 0.0, 0
        for number, event, why in _records(self.path, self.max_bytes):
            where = f"{self.path}:{number}"
            if event is None:
                if not started:
                    raise RunLogError(f"{where}: not a JSON line ({why}), and no start event before it: not a run log")
                self.cut_short = f"cut short: {why} (line {number})"
                return
            kind = event["event"]
            if kind not in EVENT_KINDS:
                raise RunLogError(f"{where}: unknown event {_show(kind)} (a run log holds {', '.join(EVENT_KINDS)})")
            if self.result is not None:
                raise RunLogError(f"{where}: a {kind} event after the end event (line {last_line})")
            if not started and kind != "start":
                raise RunLogError(f"{where}: a {kind} event before any start event: not a run log (a run starts with its start event)")
            if kind == "start":
                if started:
                    raise RunLogError(f"{where}: a second start event (one run per log)")
                paths = self._start(event, where)
                started = True
            elif kind == "tick":
                last_tick, last_time = self._tick(event, where, paths, last_tick, last_time)
            elif kind == "fault":
                _field(event, "time", _is_number, "a finite number of seconds", where)
                _field(event, "device", _is_text, "text", where)
                _field(event, "kind", _is_text, "text", where)
                if "detail" in event:
                    _field(event, "detail", _is_text, "text", where)
            elif kind == "device":
                _field(event, "device", _is_text, "text", where)
                _field(event, "call", _is_text, "text", where)
            elif kind == "picture":
                _field(event, "tick", lambda v: _is_int(v) and 1 <= v <= last_tick, f"the number of a tick logged before it (1 to {last_tick})", where)
                _field(event, "time", _is_number, "a finite number of seconds", where)
                _field(event, "node", lambda v: isinstance(v, str) and v in paths, "the path of a node of the start event", where)
                _field(event, "file", lambda v: _is_text(v) and v != "", "the picture's file (text)", where)
            else:
                self.result = self._end(event, where, last_tick, last_time)
            last_line = number
            self.events += 1
            yield event
        if not started:
            raise RunLogError(f"{self.path}: empty: no events (not a run log)")
        if self.result is None:
            self.cut_short = f"cut short: no end event after line {last_line}"

    @staticmethod
    def _start(event: dict[str, Any], where: str) -> set[str]:
        for name in ("tree", "file"):
            _field(event, name, _is_text, "text", where)
        _field(event, "seed", _is_int, "a whole number", where)
        _field(event, "tick_rate", lambda v: _is_number(v) and v > 0, "a finite number above 0", where)
        _field(event, "blackboard", lambda v: isinstance(v, dict), "a mapping of keys to values", where)
        nodes = _field(event, "nodes", lambda v: isinstance(v, list) and len(v) > 0, "a list of the tree's nodes", where)
        paths: set[str] = set()
        depth = -1
        for i, node in enumerate(nodes):
            at = f"{where}: nodes[{i}]"
            if not isinstance(node, dict):
                raise RunLogError(f"{at}: a node is a mapping (path, name, kind, type, depth), got {_show(node)}")
            for name in ("path", "name", "kind", "type"):
                _field(node, name, _is_text, "text", at)
            d = _field(node, "depth", lambda v: _is_int(v) and v >= 0, "a whole number of at least 0", at)
            if (i == 0 and d != 0) or d > depth + 1:
                raise RunLogError(f"{at}: depth {d} after a node of depth {depth} (the nodes are the tree, depth-first from its root)")
            if i > 0 and d == 0:
                raise RunLogError(f"{at}: a second root (depth 0)")
            if not node["path"] or node["path"] in paths:
                raise RunLogError(f"{at}: path {_show(node['path'])} {'is empty' if not node['path'] else 'twice'}")
            paths.add(node["path"])
            depth = d
        return paths

    @staticmethod
    def _tick(event: dict[str, Any], where: str, paths: set[str], last_tick: int, last_time: float) -> tuple[int, float]:
        tick = _field(event, "tick", lambda v: _is_int(v) and v >= 1, "a whole number of at least 1", where)
        if tick <= last_tick:
            raise RunLogError(f"{where}: tick {tick} after tick {last_tick} (ticks count up)")
        time = _field(event, "time", lambda v: _is_number(v) and v >= 0, "a finite number of seconds of at least 0", where)
        if time < last_time - 1e-9:
            raise RunLogError(f"{where}: time {time:g} s before the previous tick's {last_time:g} s (the clock does not go back)")
        changes = _field(event, "status", lambda v: isinstance(v, list), "a list of [path, STATUS, feedback]", where)
        for i, change in enumerate(changes):
            if not (isinstance(change, list) and len(change) == 3 and all(isinstance(x, str) for x in change)):
                raise RunLogError(f"{where}: status[{i}] must be [path, STATUS, feedback] (three texts), got {_show(change)}")
            path, status, _ = change
            if path not in paths:
                raise RunLogError(f"{where}: status[{i}]: node {_show(path)} is not in the start event's tree")
            if status not in STATUSES:
                raise RunLogError(f"{where}: status[{i}]: {_show(status)} is not a status ({', '.join(STATUSES)})")
        writes = _field(event, "writes", lambda v: isinstance(v, list), "a list of [key, value]", where)
        for i, write in enumerate(writes):
            if not (isinstance(write, list) and len(write) == 2 and _is_text(write[0])):
                raise RunLogError(f"{where}: writes[{i}] must be [key, value], got {_show(write)}")
        return tick, time

    @staticmethod
    def _end(event: dict[str, Any], where: str, last_tick: int, last_time: float) -> dict[str, Any]:
        from bt_grasp.tree.errors import ErrorCode

        result = _field(event, "result", lambda v: isinstance(v, dict), "a mapping (status, error, node, message, ticks, time)", where)
        at = f"{where}: result"
        status = _field(result, "status", lambda v: v in END_STATUSES, f"one of {', '.join(END_STATUSES)}", at)
        codes = [c.value for c in ErrorCode]
        error = _field(result, "error", lambda v: v in codes, "an error code", at)
        for name in ("node", "message"):
            if name in result:
                _field(result, name, _is_text, "text", at)
        ticks = _field(result, "ticks", lambda v: _is_int(v) and v >= 0, "a whole number of at least 0", at)
        time = _field(result, "time", lambda v: _is_number(v) and v >= 0, "a finite number of seconds of at least 0", at)
        if "exceptions" in result:
            _field(result, "exceptions", lambda v: isinstance(v, list), "a list", at)
        if (status == "SUCCESS") != (error == "none"):
            raise RunLogError(f"{at}: status {status} with error {error!r} (a run succeeds with no error, and fails or stops with one)")
        if ticks != last_tick:
            raise RunLogError(f"{at}: {ticks} ticks, but the last tick event is tick {last_tick}")
        if time < last_time - 1e-9:
            raise RunLogError(f"{at}: time {time:g} s before the last tick's {last_time:g} s")
        return result


def _is_text(value: Any) -> bool:
    return isinstance(value, str)


def _show(value: Any) -> str:
    text = json.dumps(value, ensure_ascii=True)
    return text if len(text) <= 60 else text[:57] + "..."


def _field(event: dict[str, Any], name: str, ok: Any, wanted: str, where: str) -> Any:
    if name not in event:
        raise RunLogError(f"{where}: {event.get('event', 'the')} event has no {name!r} ({wanted})" if "event" in event
                          else f"{where}: no {name!r} ({wanted})")
    value = event[name]
    if not ok(value):
        raise RunLogError(f"{where}: {name!r} must be {wanted}, got {_show(value)}")
    return value
