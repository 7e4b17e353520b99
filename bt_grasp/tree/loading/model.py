"""What the loading phases share (the load's context, node definitions, scopes) and what loading returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees

from bt_grasp.tree.errors import Diagnostic
from bt_grasp.tree.spec import BehaviourSpec
from bt_grasp.yamlsrc import Mark, YMap


@dataclass(frozen=True)
class NodeInfo:
    """Static description of one node of a loaded tree (for rendering, logs and ``show``).

    Attributes:
        path: ``/root/.../name``, unique in the tree.
        name: the node's name.
        kind: ``sequence``, ``retry``, ``behaviour``, ``subtree`` ...
        type: the behaviour's registered name for a leaf, else the kind.
        depth: 0 for the root.
        file, line: where the node is defined.
        attrs: the node's attributes or parameters, for display.
        reads, writes: absolute blackboard keys of a leaf's ports.
    """

    path: str
    name: str
    kind: str
    type: str
    depth: int
    file: str
    line: int
    attrs: dict[str, Any] = field(default_factory=dict)
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """The node as a run log's start event holds it (attributes summarised, as :func:`~bt_grasp.tree.runlog.summarise` does)."""
        from bt_grasp.tree.runlog import summarise

        return {"path": self.path, "name": self.name, "kind": self.kind, "type": self.type, "depth": self.depth,
                "attrs": summarise(self.attrs), "reads": list(self.reads), "writes": list(self.writes)}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "NodeInfo":
        """A node of a run log's start event (a log written before attributes and ports were logged has none)."""
        attrs = d.get("attrs")

        def keys(name: str) -> tuple[str, ...]:
            listed = d.get(name)
            return tuple(k for k in listed if isinstance(k, str)) if isinstance(listed, list) else ()

        return cls(d["path"], d["name"], d["kind"], d["type"], int(d["depth"]), "", 0, attrs if isinstance(attrs, dict) else {},
                   keys("reads"), keys("writes"))


@dataclass
class LoadedTree:
    """A validated tree, built and ready to be set up and ticked.

    Attributes:
        name, description: from the file.
        file: the path it was loaded from.
        root: the py_trees root node.
        nodes: static descriptions in depth-first (tick) order.
        objects: the py_trees nodes, in the same order.
        blackboard: initial blackboard values by absolute key.
        scene: the simulated scene the tree is written for (``bt-grasp run``'s default), if the file names one.
        files: every tree file read (this one and its subtrees), absolute.
    """

    name: str
    description: str
    file: str
    root: py_trees.behaviour.Behaviour
    nodes: list[NodeInfo]
    objects: list[py_trees.behaviour.Behaviour]
    blackboard: dict[str, Any]
    scene: str | None = None
    files: tuple[str, ...] = ()


@dataclass
class Def:
    """One node as the file defines it, validated, before it is built."""

    kind: str
    name: str
    path: str
    mark: Mark
    type: str
    attrs: dict[str, Any] = field(default_factory=dict)
    children: list["Def"] = field(default_factory=list)
    spec: BehaviourSpec | None = None
    params: dict[str, Any] = field(default_factory=dict)
    keys: dict[str, str] = field(default_factory=dict)
    reads: list[tuple[str, str, bool]] = field(default_factory=list)  # (key, port, optional)
    writes: list[str] = field(default_factory=list)
    inputs: list[tuple[str, str]] = field(default_factory=list)  # a subtree's input ports: (key in the includer, port)


@dataclass
class Scope:
    """Where a file's definitions live: its directory, parameters and key namespace."""

    file: str
    dir: Path
    params: dict[str, Any]
    remap: dict[str, str]
    prefix: str
    stack: tuple[Path, ...]
    bases: dict[str, Path] = field(default_factory=dict)
    """The folder each parameter's value is relative to, as a path (a weights file): that of the file that wrote the
    value, the working folder for the command line's, the shipped data's (:data:`bt_grasp.shipped.ROOT`) for a behaviour's default."""

    def base_of(self, raw: Any) -> Path:
        """The folder a path written as ``raw`` in this file is relative to (``$name``: where the parameter's value came from)."""
        if isinstance(raw, str) and raw.startswith("$") and not raw.startswith("$$"):
            return self.bases.get(raw[1:], self.dir)
        return self.dir

    def resolve(self, key: str) -> str:
        if key.startswith("/"):
            return key
        if key in self.remap:
            return self.remap[key]
        return f"{self.prefix}/{key}"


class Bad:
    """Marks a value that already produced a diagnostic."""


BAD = Bad()


def type_name(value: Any) -> str:
    return "mapping" if isinstance(value, dict) else "list" if isinstance(value, list) else type(value).__name__


def a(word: str) -> str:
    """``a sequence``, ``an inverter``."""
    return f"an {word}" if word[0] in "aeiou" else f"a {word}"


class Context:
    """The state of one load: the registry, the diagnostics so far, the files read, the initial blackboard values.

    Attributes:
        inputs: the keys the top-level file's input ports name (provided from
            outside: they count as written for the data-flow check).
        parsed: files parsed without reporting (for the declarations a
            parameter inherits), by absolute path.
    """

    def __init__(self, registry: Any, parsed: dict[Path, Any] | None = None):
        self.registry = registry
        self.diags: list[Diagnostic] = []
        self.initial: dict[str, Any] = {}
        self.inputs: set[str] = set()
        self.count = 0
        self.files: list[str] = []
        self.parsed: dict[Path, Any] = {} if parsed is None else parsed

    def error(self, mark: Mark, node: str, message: str) -> None:
        diag = Diagnostic(mark.file, mark.line, mark.column, node, message)
        if diag not in self.diags:  # a file included twice reports a problem of its own once
            self.diags.append(diag)

    def quiet(self) -> "Context":
        """A context of the same registry whose diagnostics are dropped (to look ahead into a file that the walk reads later)."""
        return Context(self.registry, self.parsed)


def mark_of(data: Any, default: Mark) -> Mark:
    return getattr(data, "mark", default)


def value_mark(m: YMap, key: Any) -> Mark:
    return m.value_marks.get(key, m.mark)


def key_mark(m: YMap, key: Any) -> Mark:
    return m.key_marks.get(key, m.mark)
