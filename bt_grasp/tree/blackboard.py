"""A per-run blackboard with a write log.

py_trees' own blackboard is process-global; bt-grasp gives every run its own
:class:`Blackboard`, so runs in one process share nothing and a test needs no
clean-up.  Keys are absolute strings (``/target``, ``/pick/grasps``); the
loader resolves each behaviour's ports, through subtree remaps, to absolute
keys before the run starts.  Every write is handed to the listeners (the run
log) with the key and value.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from typing import Any

WriteListener = Callable[[str, Any], None]


class Blackboard:
    """Key-value store shared by the behaviours of one run.

    Args:
        initial: the tree's initial values, by absolute key.
    """

    def __init__(self, initial: Mapping[str, Any] | None = None):
        self._data: dict[str, Any] = dict(initial or {})
        self._listeners: list[WriteListener] = []

    def add_listener(self, listener: WriteListener) -> None:
        """Call ``listener(key, value)`` after every write."""
        self._listeners.append(listener)

    def set(self, key: str, value: Any) -> None:
        self._data[key] = value
        for listener in self._listeners:
            listener(key, value)

    def get(self, key: str, default: Any = None) -> Any:
        return self._data.get(key, default)

    def __getitem__(self, key: str) -> Any:
        try:
            return self._data[key]
        except KeyError:
            raise KeyError(f"blackboard has no key '{key}' (keys: {', '.join(sorted(self._data)) or 'none'})") from None

    def __contains__(self, key: object) -> bool:
        return key in self._data

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def snapshot(self) -> dict[str, Any]:
        """A shallow copy of the current contents."""
        return dict(self._data)
