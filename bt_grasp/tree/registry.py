"""The registry of behaviours a tree file may name.

A :class:`Registry` owns registration, as BehaviorTree.CPP's factory does: the
loader is given a registry and never imports behaviour classes itself, so no
tree file can reach code that was not registered.  Each entry is a
:class:`~bt_grasp.tree.spec.BehaviourSpec` derived from the class' declared
``params``, ``reads`` and ``writes``.
"""

from __future__ import annotations

import difflib
import inspect
import re
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

from bt_grasp.tree.leaf import Leaf
from bt_grasp.tree.spec import BehaviourSpec

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def suggest(word: str, candidates: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest candidate, or ``""``."""
    close = difflib.get_close_matches(str(word), list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


#: Checks a tree file's ``scene:``: its value and the tree file's folder in, the scene (a packaged name, or the absolute
#: path of a scene file) and the problems of its file out.
SceneCheck = Callable[[str, Path], "tuple[str, list[str]]"]


class Registry:
    """Behaviour classes by the name tree files use for them.

    Args:
        classes: the behaviours.
        scene_check: how a tree file's ``scene:`` is checked (the devices know their scenes, the engine does not); None:
            the value is taken as it is.
    """

    def __init__(self, classes: Iterable[type[Leaf]] = (), scene_check: SceneCheck | None = None):
        self.scene_check = scene_check
        self._specs: dict[str, BehaviourSpec] = {}
        for cls in classes:
            self.register(cls)

    def register(self, cls: type[Leaf], name: str | None = None) -> BehaviourSpec:
        """Register ``cls`` under ``name`` (default: the class name).

        Raises:
            TypeError: ``cls`` is not a :class:`~bt_grasp.tree.leaf.Leaf`.
            ValueError: the name is taken or malformed, or the class declares a
                parameter twice.
        """
        if not (inspect.isclass(cls) and issubclass(cls, Leaf)):
            raise TypeError(f"only subclasses of bt_grasp.tree.Leaf can be registered, not {cls!r}")
        name = name or cls.__name__
        if not _NAME.match(name):
            raise ValueError(f"behaviour name {name!r} must be an identifier")
        if name in self._specs:
            raise ValueError(f"behaviour '{name}' is already registered (by {self._specs[name].cls.__qualname__})")
        doc = inspect.getdoc(cls) or ""
        spec = BehaviourSpec(name, cls, doc.splitlines()[0] if doc else "", tuple(cls.params), tuple(cls.reads), tuple(cls.writes))
        self._specs[name] = spec
        return spec

    def get(self, name: str) -> BehaviourSpec:
        """The spec of ``name``; KeyError with a did-you-mean suggestion when unknown."""
        try:
            return self._specs[name]
        except KeyError:
            raise KeyError(f"unknown behaviour '{name}'{suggest(name, self._specs)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __iter__(self) -> Iterator[BehaviourSpec]:
        return iter(sorted(self._specs.values(), key=lambda s: s.name))

    def names(self) -> list[str]:
        return sorted(self._specs)

    def describe(self) -> str:
        """The whole registry as text: each behaviour, its parameters and keys."""
        lines: list[str] = []
        for spec in self:
            lines.append(f"{spec.name}: {spec.doc}")
            for p in spec.params:
                lines.append(f"    param  {p.describe()}")
            for r in spec.reads:
                opt = ", optional" if r.optional else ""
                lines.append(f"    reads  {r.name} (key, default {r.default!r}{opt})  -- {r.doc}")
            for w in spec.writes:
                lines.append(f"    writes {w.name} (key, default {w.default!r})  -- {w.doc}")
        return "\n".join(lines)
