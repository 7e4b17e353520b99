"""The run's event stream: one JSON object per line, written live and read back for replay.

A run emits three kinds of event, each a JSON-ready dict:

``start``
    ``tree``, ``file``, ``seed``, ``tick_rate`` (Hz), ``nodes`` (the static
    tree, depth-first), ``blackboard`` (initial values, summarised).
``tick``
    ``tick`` (1-based), ``time`` (seconds of the run's clock), ``status``: the
    nodes whose status or feedback changed, as ``[path, STATUS, feedback]``,
    and ``writes``: the blackboard writes of the tick, as ``[key, summary]``.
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


class RunLog:
    """Writes a run's events to a JSONL file.

    Every event that carries a change (a status, a blackboard write, a fault,
    the start and the end) is flushed at once, so a crash loses nothing but
    the times of idle ticks; idle ticks are buffered.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh: IO[str] | None = self.path.open("w", encoding="utf-8")

    def event(self, event: dict[str, Any]) -> None:
        if self._fh is None:
            raise ValueError(f"run log {self.path} is closed")
        self._fh.write(json.dumps(event, separators=(",", ":"), allow_nan=False) + "\n")
        if event["event"] != "tick" or event["status"] or event["writes"]:
            self._fh.flush()

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> "RunLog":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_events(path: str | Path) -> Iterator[dict[str, Any]]:
    """The events of a run log, in order.

    Raises:
        ValueError: a line is not a JSON object, naming the file and line.
    """
    with Path(path).open(encoding="utf-8") as fh:
        for number, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            try:
                event = json.loads(line)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path}:{number}: not a JSON line: {exc.msg}") from None
            if not isinstance(event, dict) or "event" not in event:
                raise ValueError(f"{path}:{number}: not a run-log event (no 'event' field)")
            yield event
