"""Load a YAML task tree into a py_trees tree, validating everything first.

The file format is documented in ``docs/trees.md``.  Loading has two phases:

1. *Parse and validate* the file and every subtree it includes into plain
   node definitions, collecting every problem as a located
   :class:`~bt_grasp.tree.errors.Diagnostic`: YAML syntax, unknown keys and
   node kinds, arity, parameter types and ranges, unknown behaviours (with a
   did-you-mean), duplicate sibling names, subtree include cycles, and the
   static data flow of blackboard keys.
2. If nothing is wrong, *build* the py_trees nodes.  Otherwise raise one
   :class:`~bt_grasp.tree.errors.TreeError` listing all problems.

No key of a tree file imports a module or evaluates an expression: behaviours
come from the :class:`~bt_grasp.tree.registry.Registry` the caller passes,
guards compare data, and subtree parameters are substituted as values
(a string ``$name`` is replaced by the parameter ``name``; ``$$`` escapes).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import OneShotPolicy, ParallelPolicy

from bt_grasp.tree.decorators import GUARD_OPS, ClockTimeout, Guard, Retry
from bt_grasp.tree.errors import Diagnostic, ErrorCode, TreeError
from bt_grasp.tree.registry import Registry, suggest
from bt_grasp.tree.spec import REQUIRED, BehaviourSpec, Param
from bt_grasp.yamlsrc import FileErrors, Mark, YList, YMap, load_yaml

#: Sequences and selectors keep their place between ticks unless a node says ``memory: false``.
DEFAULT_MEMORY = True
#: Upper bound on the nodes of one tree, subtrees included.
MAX_TREE_NODES = 10_000

COMPOSITE_ATTRS: dict[str, tuple[Param, ...]] = {
    "sequence": (Param("memory", bool, DEFAULT_MEMORY, "resume at the running child (true) or restart each tick (false)"),),
    "selector": (Param("memory", bool, DEFAULT_MEMORY, "resume at the running child (true) or re-check higher priorities each tick (false)"),),
    "parallel": (
        Param("policy", str, "all", "succeed when all, one, or the selected children succeed", choices=("all", "one", "selected")),
        Param("synchronise", bool, True, "stop ticking children that already succeeded (policies all and selected)"),
        Param("selected", list, [], "names of the children that must succeed (policy selected)"),
    ),
}
DECORATOR_ATTRS: dict[str, tuple[Param, ...]] = {
    "retry": (
        Param("attempts", int, REQUIRED, "tries of the child before failing", minimum=1),
        Param("give_up_on", list, [ErrorCode.PROTECTIVE_STOP.value], "error codes that end the retries at once (a protective stop is never retried unless [] says so)",
              choices=tuple(c.value for c in ErrorCode)),
    ),
    "timeout": (Param("seconds", float, REQUIRED, "time limit in seconds of the run's clock", minimum=0.001),),
    "repeat": (Param("count", int, REQUIRED, "successes of the child needed", minimum=1),),
    "inverter": (),
    "force_success": (),
    "force_failure": (),
    "guard": (
        Param("key", str, REQUIRED, "blackboard key compared"),
        Param("op", str, "==", "comparison operator", choices=tuple(GUARD_OPS)),
        Param("value", object, None, "reference value"),
    ),
    "oneshot": (Param("policy", str, "on_completion", "run once to completion, or until it succeeds", choices=("on_completion", "on_success")),),
}
LEAF_KINDS = ("behaviour", "subtree")
ALL_KINDS = (*COMPOSITE_ATTRS, *DECORATOR_ATTRS, *LEAF_KINDS)
FILE_KEYS = ("name", "description", "scene", "blackboard", "params", "root")
_PARAM_TYPES = {"int": int, "float": float, "bool": bool, "str": str, "list": list, "dict": dict, "any": object}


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
        return {"path": self.path, "name": self.name, "kind": self.kind, "type": self.type, "depth": self.depth}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "NodeInfo":
        return cls(d["path"], d["name"], d["kind"], d["type"], int(d["depth"]), "", 0)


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
class _Def:
    kind: str
    name: str
    path: str
    mark: Mark
    type: str
    attrs: dict[str, Any] = field(default_factory=dict)
    children: list["_Def"] = field(default_factory=list)
    spec: BehaviourSpec | None = None
    params: dict[str, Any] = field(default_factory=dict)
    keys: dict[str, str] = field(default_factory=dict)
    reads: list[tuple[str, str, bool]] = field(default_factory=list)  # (key, port, optional)
    writes: list[str] = field(default_factory=list)


@dataclass
class _Scope:
    """Where a file's definitions live: its directory, parameters and key namespace."""

    file: str
    dir: Path
    params: dict[str, Any]
    remap: dict[str, str]
    prefix: str
    stack: tuple[Path, ...]

    def resolve(self, key: str) -> str:
        if key.startswith("/"):
            return key
        if key in self.remap:
            return self.remap[key]
        return f"{self.prefix}/{key}"


def _type_name(value: Any) -> str:
    return "mapping" if isinstance(value, dict) else "list" if isinstance(value, list) else type(value).__name__


def _a(word: str) -> str:
    """``a sequence``, ``an inverter``."""
    return f"an {word}" if word[0] in "aeiou" else f"a {word}"


class _Bad:
    """Marks a value that already produced a diagnostic."""


_BAD = _Bad()


class _Loader:
    def __init__(self, registry: Registry):
        self.registry = registry
        self.diags: list[Diagnostic] = []
        self.initial: dict[str, Any] = {}
        self.count = 0
        self.files: list[str] = []

    # ------------------------------------------------------------ reporting
    def error(self, mark: Mark, node: str, message: str) -> None:
        self.diags.append(Diagnostic(mark.file, mark.line, mark.column, node, message))

    @staticmethod
    def _mark_of(data: Any, default: Mark) -> Mark:
        return getattr(data, "mark", default)

    @staticmethod
    def _value_mark(m: YMap, key: Any) -> Mark:
        return m.value_marks.get(key, m.mark)

    @staticmethod
    def _key_mark(m: YMap, key: Any) -> Mark:
        return m.key_marks.get(key, m.mark)

    # ----------------------------------------------------------------- files
    def read_file(self, path: Path, display: str, at: Mark | None, node: str) -> YMap | None:
        try:
            text = path.read_text(encoding="utf-8")
            self.files.append(str(path.resolve()))
        except (OSError, UnicodeDecodeError) as exc:
            where = at or Mark(display, 0, 0)
            self.error(where, node, f"cannot read tree file '{display}': {exc.__class__.__name__}: {exc}")
            return None
        try:
            data = load_yaml(text, display)
        except FileErrors as exc:
            self.diags.extend(exc.diagnostics)
            return None
        top = Mark(display, 1, 1)
        if data is None:
            self.error(top, "", "empty file: a tree file is a mapping with a 'root' node")
            return None
        if not isinstance(data, YMap):
            self.error(self._mark_of(data, top), "", f"a tree file is a mapping with a 'root' node, not a {_type_name(data)}")
            return None
        for key in data:
            if key not in FILE_KEYS:
                self.error(self._key_mark(data, key), "", f"unknown top-level key {key!r}{suggest(str(key), FILE_KEYS)}; expected {', '.join(FILE_KEYS)}")
        for key in ("name", "description", "scene"):
            if key in data and not isinstance(data[key], str):
                self.error(self._value_mark(data, key), "", f"'{key}' must be a string")
        if "root" not in data:
            self.error(data.mark, "", "missing 'root': a tree file needs one root node")
        return data

    def declared_params(self, data: YMap, file: str) -> dict[str, Param]:
        decl = data.get("params")
        if decl is None:
            return {}
        if not isinstance(decl, YMap):
            self.error(self._value_mark(data, "params"), "", "'params' must be a mapping of parameter name to declaration")
            return {}
        out: dict[str, Param] = {}
        for name, spec in decl.items():
            mark = self._key_mark(decl, name)
            if not isinstance(name, str) or not name.isidentifier():
                self.error(mark, "", f"parameter name {name!r} must be an identifier")
                continue
            if isinstance(spec, YMap):
                unknown = [k for k in spec if k not in ("type", "default", "doc", "minimum", "maximum", "choices")]
                for k in unknown:
                    self.error(self._key_mark(spec, k), "", f"unknown key {k!r} in the declaration of parameter '{name}'")
                tname = spec.get("type", "any")
                if tname not in _PARAM_TYPES:
                    self.error(self._value_mark(spec, "type"), "", f"parameter '{name}': unknown type {tname!r}{suggest(str(tname), _PARAM_TYPES)}")
                    continue
                choices = spec.get("choices")
                param = Param(name, _PARAM_TYPES[tname], spec.get("default", REQUIRED), str(spec.get("doc", "")),
                              spec.get("minimum"), spec.get("maximum"), tuple(choices) if isinstance(choices, list) else None)
                if not param.required:
                    _, msg = param.check(param.default)
                    if msg:
                        self.error(self._value_mark(spec, "default"), "", f"default of {msg}")
                        continue
            else:
                param = Param(name, type(spec) if isinstance(spec, (int, float, bool, str)) else object, spec)
            out[name] = param
        return out

    def bind_params(self, declared: dict[str, Param], given: dict[str, Any], marks: YMap, mark: Mark, node: str, file: str) -> dict[str, Any]:
        """Check the values given for a file's declared parameters; fill in defaults."""
        values: dict[str, Any] = {}
        for name, value in given.items():
            vmark = marks.value_marks.get(name, mark)
            if name not in declared:
                self.error(vmark, node, f"'{file}' has no parameter {name!r}{suggest(str(name), declared)} (declared: {', '.join(declared) or 'none'})")
                continue
            value, msg = declared[name].check(value)
            if msg:
                self.error(vmark, node, msg)
                continue
            values[name] = value
        for name, p in declared.items():
            if name not in values and name not in marks and name not in given:
                if p.required:
                    self.error(mark, node, f"missing required parameter '{name}' of '{file}'")
                else:
                    values[name] = p.default
        return values

    def blackboard_values(self, data: YMap, scope: _Scope) -> None:
        bb = data.get("blackboard")
        if bb is None:
            return
        if not isinstance(bb, YMap):
            self.error(self._value_mark(data, "blackboard"), "", "'blackboard' must be a mapping of key to initial value")
            return
        for key, value in bb.items():
            if not isinstance(key, str) or not key:
                self.error(self._key_mark(bb, key), "", f"blackboard key {key!r} must be a non-empty string")
                continue
            self.initial[scope.resolve(key)] = self.subst(value, self._value_mark(bb, key), "", scope)

    # ----------------------------------------------------------------- nodes
    def subst(self, value: Any, mark: Mark, node: str, scope: _Scope) -> Any:
        if not (isinstance(value, str) and value.startswith("$")):
            return value
        if value.startswith("$$"):
            return value[1:]
        name = value[1:]
        if name in scope.params:
            return scope.params[name]
        self.error(mark, node, f"unknown parameter '{value}'{suggest(name, scope.params)} (parameters of '{scope.file}': {', '.join(scope.params) or 'none'})")
        return _BAD

    def check_attrs(self, data: YMap, specs: tuple[Param, ...], path: str, scope: _Scope) -> dict[str, Any]:
        attrs: dict[str, Any] = {}
        for p in specs:
            if p.name not in data:
                if p.required:
                    self.error(data.mark, path, f"missing required attribute '{p.name}' ({p.doc})")
                else:
                    attrs[p.name] = p.default
                continue
            mark = self._value_mark(data, p.name)
            value = self.subst(data[p.name], mark, path, scope)
            if value is _BAD:
                continue
            value, msg = p.check(value)
            if msg:
                self.error(mark, path, msg.replace("parameter", "attribute", 1))
            else:
                attrs[p.name] = value
        return attrs

    def node(self, data: Any, mark: Mark, parent: str, depth: int, scope: _Scope) -> _Def | None:
        if not isinstance(data, YMap):
            self.error(self._mark_of(data, mark), parent, f"a node must be a mapping with one of the keys {', '.join(ALL_KINDS)}; got {_type_name(data)} {data!r:.40}")
            return None
        kinds = [k for k in data if k in ALL_KINDS]
        if not kinds:
            keys = [str(k) for k in data]
            hint = next((suggest(k, ALL_KINDS) for k in keys if suggest(k, ALL_KINDS)), "")
            self.error(data.mark, parent, f"node has no kind{hint}: expected one of {', '.join(ALL_KINDS)} (found keys: {', '.join(keys) or 'none'})")
            return None
        if len(kinds) > 1:
            self.error(self._key_mark(data, kinds[1]), parent, f"node has several kinds ({', '.join(kinds)}); split it into nested nodes")
            return None
        self.count += 1
        if self.count > MAX_TREE_NODES:
            if self.count == MAX_TREE_NODES + 1:
                self.error(data.mark, parent, f"tree has more than {MAX_TREE_NODES} nodes")
            return None
        kind = kinds[0]
        head = data[kind]
        head_mark = self._value_mark(data, kind)

        # the node's name and type
        if kind in ("behaviour", "subtree"):
            if not isinstance(head, str) or not head:
                what = "a registered behaviour name" if kind == "behaviour" else "the path of a tree file"
                self.error(head_mark, parent, f"'{kind}:' must be {what}, got {head!r}")
                return None
            default_name = head if kind == "behaviour" else Path(head).stem
            name = data.get("name", default_name)
            name_mark = self._value_mark(data, "name") if "name" in data else head_mark
        else:
            name = kind if head is None else head
            name_mark = head_mark
        if not isinstance(name, str) or not name or "/" in name:
            self.error(name_mark, parent, f"node name must be a non-empty string without '/', got {name!r}")
            return None
        path = f"{parent}/{name}"

        # unknown keys
        structural = {"children"} if kind in COMPOSITE_ATTRS else {"child"} if kind in DECORATOR_ATTRS else {"name", "params"} | ({"remap"} if kind == "subtree" else set())
        attr_specs = COMPOSITE_ATTRS.get(kind) or DECORATOR_ATTRS.get(kind) or ()
        allowed = {kind} | structural | {p.name for p in attr_specs}
        for key in data:
            if key in allowed or (key in ("child", "children") and kind not in LEAF_KINDS):
                continue  # a misplaced child/children is reported by the arity check
            km = self._key_mark(data, key)
            if key == "name":
                self.error(km, path, f"{_a(kind)} takes its name from '{kind}: NAME', not from 'name:'")
            elif kind == "behaviour" and key not in ALL_KINDS:
                self.error(km, path, f"unknown key {key!r} on a behaviour node{suggest(str(key), allowed)}; behaviour parameters go under 'params:'")
            else:
                self.error(km, path, f"unknown attribute {key!r} for {_a(kind)}{suggest(str(key), allowed)} (allowed: {', '.join(sorted(allowed - {kind}))})")

        d = _Def(kind, name, path, data.mark, head if kind == "behaviour" else kind)
        d.attrs = self.check_attrs(data, attr_specs, path, scope)

        if kind in COMPOSITE_ATTRS:
            self.composite(d, data, depth, scope)
        elif kind in DECORATOR_ATTRS:
            self.decorator(d, data, depth, scope)
        elif kind == "behaviour":
            self.behaviour(d, data, head, head_mark, scope)
        else:
            self.subtree(d, data, head, head_mark, depth, scope)
        return d

    def composite(self, d: _Def, data: YMap, depth: int, scope: _Scope) -> None:
        children = data.get("children")
        if not isinstance(children, YList) or not children:
            if "child" in data and children is None:
                got = "'child:'; a composite takes 'children:'"
            elif children is None:
                got = "none"
            else:
                got = "an empty list" if isinstance(children, list) else f"{_type_name(children)} {children!r:.40}"
            self.error(self._value_mark(data, "children") if "children" in data else data.mark, d.path,
                       f"{_a(d.kind)} needs 'children:', a list of at least one node (got {got})")
            return
        seen: dict[str, Mark] = {}
        for item, mark in zip(children, children.item_marks):
            child = self.node(item, mark, d.path, depth + 1, scope)
            if child is None:
                continue
            if child.name in seen:
                self.error(mark, d.path, f"duplicate name '{child.name}' among the children of '{d.path}' (first at line {seen[child.name].line}); give each child a distinct name")
                continue
            seen[child.name] = mark
            d.children.append(child)
        if d.kind == "parallel":
            selected = d.attrs.get("selected", [])
            mark = self._value_mark(data, "selected") if "selected" in data else data.mark
            if d.attrs.get("policy") == "selected":
                if not selected:
                    self.error(mark, d.path, "policy 'selected' needs 'selected:', the names of the children that must succeed")
                for s in selected:
                    if s not in seen:
                        self.error(mark, d.path, f"selected child {s!r} is not a child of '{d.path}'{suggest(str(s), seen)}")
            elif selected:
                self.error(mark, d.path, f"'selected' is only used with policy 'selected' (policy is {d.attrs.get('policy')!r})")

    def decorator(self, d: _Def, data: YMap, depth: int, scope: _Scope) -> None:
        child = data.get("child")
        if "child" not in data:
            hint = " (got 'children:'; a decorator has exactly one child)" if "children" in data else ""
            self.error(data.mark, d.path, f"{_a(d.kind)} needs 'child:', exactly one node{hint}")
            return
        mark = self._value_mark(data, "child")
        if isinstance(child, list):
            self.error(mark, d.path, f"{_a(d.kind)} has exactly one child: 'child:' takes one node, not a list of {len(child)}")
            return
        c = self.node(child, mark, d.path, depth + 1, scope)
        if c is not None:
            d.children.append(c)
        if d.kind == "guard" and "key" in d.attrs:
            d.attrs["key"] = scope.resolve(d.attrs["key"])

    def behaviour(self, d: _Def, data: YMap, type_name: str, mark: Mark, scope: _Scope) -> None:
        try:
            spec = self.registry.get(type_name)
        except KeyError as exc:
            self.error(mark, d.path, str(exc.args[0]))
            return
        d.spec = spec
        given = data.get("params") or YMap()
        if not isinstance(given, YMap):
            self.error(self._value_mark(data, "params"), d.path, f"'params' must be a mapping of parameter name to value, got {type(given).__name__}")
            return
        table = spec.all_params
        for name, raw in given.items():
            vmark = self._value_mark(given, name)
            if name not in table:
                known = ", ".join(table) or "none"
                self.error(self._key_mark(given, name), d.path,
                           f"unknown parameter {name!r} for behaviour '{spec.name}'{suggest(str(name), table)} (parameters: {known})")
                continue
            value = self.subst(raw, vmark, d.path, scope)
            if value is _BAD:
                continue
            value, msg = table[name].check(value)
            if msg:
                self.error(vmark, d.path, f"behaviour '{spec.name}': {msg}")
                continue
            d.params[name] = value
        for name, p in table.items():
            if name not in d.params and name not in given:
                if p.required:
                    self.error(mark, d.path, f"behaviour '{spec.name}' needs parameter '{name}' ({p.doc or p.type_name})")
                else:
                    d.params[name] = p.default
        for port in (*spec.reads, *spec.writes):
            key = d.params.pop(port.name, None)
            if key is None:
                continue
            if not key or any(c.isspace() for c in key):
                self.error(mark, d.path, f"port '{port.name}' must name a blackboard key without spaces, got {key!r}")
                continue
            d.keys[port.name] = scope.resolve(key)
        d.reads = [(d.keys[p.name], p.name, p.optional) for p in spec.reads if p.name in d.keys]
        d.writes = [d.keys[p.name] for p in spec.writes if p.name in d.keys]

    def subtree(self, d: _Def, data: YMap, file: str, mark: Mark, depth: int, scope: _Scope) -> None:
        path = (scope.dir / file).resolve()
        display = str(Path(scope.file).parent / file) if not Path(file).is_absolute() else file
        if path in scope.stack:
            chain = " -> ".join(p.name for p in (*scope.stack, path))
            self.error(mark, d.path, f"subtree include cycle: {chain}")
            return
        if not path.is_file():
            self.error(mark, d.path, f"subtree file '{file}' not found (looked for {path})")
            return
        sub = self.read_file(path, display, mark, d.path)
        if sub is None:
            return
        declared = self.declared_params(sub, display)
        given = data.get("params") or YMap()
        if not isinstance(given, YMap):
            self.error(self._value_mark(data, "params"), d.path, "'params' of a subtree must be a mapping")
            given = YMap()
        values = {k: self.subst(v, self._value_mark(given, k), d.path, scope) for k, v in given.items()}
        params = self.bind_params(declared, {k: v for k, v in values.items() if v is not _BAD}, given, mark, d.path, display)
        remap_data = data.get("remap", YMap()) or YMap()
        remap: dict[str, str] = {}
        if not isinstance(remap_data, dict):
            self.error(self._value_mark(data, "remap"), d.path, "'remap' must be a mapping of the subtree's key to this tree's key")
        else:
            for inner, outer in remap_data.items():
                if not isinstance(inner, str) or not isinstance(outer, str) or not inner or not outer:
                    rm = self._key_mark(remap_data, inner) if isinstance(remap_data, YMap) else mark
                    self.error(rm, d.path, f"remap entries are key: key strings, got {inner!r}: {outer!r}")
                    continue
                remap[inner] = scope.resolve(outer)
        inner_scope = _Scope(display, path.parent, params, remap, d.path, (*scope.stack, path))
        self.blackboard_values(sub, inner_scope)
        d.attrs = {"file": file, **({"params": params} if params else {}), **({"remap": dict(remap_data)} if remap else {})}
        if "root" in sub:
            child = self.node(sub["root"], self._value_mark(sub, "root"), d.path, depth + 1, inner_scope)
            if child is not None:
                d.children.append(child)

    # ------------------------------------------------------------- data flow
    def data_flow(self, root: _Def) -> None:
        written = set(self.initial)

        def subtree_writes(d: _Def) -> set[str]:
            out = set(d.writes)
            for c in d.children:
                out |= subtree_writes(c)
            return out

        def walk(d: _Def) -> None:
            if d.kind == "parallel":
                written.update(subtree_writes(d))
            for key, port, optional in d.reads:
                if key not in written and not optional:
                    self.error(d.mark, d.path, f"reads '{key}' (port '{port}') but no behaviour that can run before it writes it, and it is not an initial blackboard value")
            written.update(d.writes)
            for c in d.children:
                walk(c)

        walk(root)

    # ----------------------------------------------------------------- build
    def build(self, d: _Def, depth: int, nodes: list[NodeInfo], objects: list[py_trees.behaviour.Behaviour]) -> py_trees.behaviour.Behaviour | None:
        index = len(nodes)
        attrs = dict(d.attrs) if d.kind != "behaviour" else dict(d.params)
        nodes.append(NodeInfo(d.path, d.name, d.kind, d.type, depth, d.mark.file, d.mark.line, attrs,
                              tuple(k for k, _, _ in d.reads), tuple(d.writes)))
        objects.append(None)  # type: ignore[arg-type]  # placed after the children are built
        children = [self.build(c, depth + 1, nodes, objects) for c in d.children]
        if any(c is None for c in children):
            return None
        a = d.attrs
        node: py_trees.behaviour.Behaviour
        if d.kind == "behaviour":
            assert d.spec is not None
            try:
                node = d.spec.cls(name=d.name, params=d.params, keys=d.keys)
            except Exception as exc:  # the class rejected a combination of parameters
                self.error(d.mark, d.path, f"behaviour '{d.spec.name}' rejected its parameters: {exc}")
                return None
        elif d.kind == "sequence":
            node = py_trees.composites.Sequence(d.name, memory=a["memory"], children=children)
        elif d.kind == "selector":
            node = py_trees.composites.Selector(d.name, memory=a["memory"], children=children)
        elif d.kind == "parallel":
            if a["policy"] == "all":
                policy: ParallelPolicy.Base = ParallelPolicy.SuccessOnAll(synchronise=a["synchronise"])
            elif a["policy"] == "one":
                policy = ParallelPolicy.SuccessOnOne()
            else:
                chosen = [c for c in children if c.name in a["selected"]]
                policy = ParallelPolicy.SuccessOnSelected(children=chosen, synchronise=a["synchronise"])
            node = py_trees.composites.Parallel(d.name, policy=policy, children=children)
        elif d.kind == "subtree":
            node = py_trees.decorators.PassThrough(d.name, child=children[0])
        else:
            node = self.build_decorator(d, children[0])
        node.path = d.path  # type: ignore[attr-defined]
        objects[index] = node
        return node

    @staticmethod
    def build_decorator(d: _Def, child: py_trees.behaviour.Behaviour) -> py_trees.behaviour.Behaviour:
        a = d.attrs
        if d.kind == "retry":
            return Retry(d.name, child, attempts=a["attempts"], give_up_on=tuple(ErrorCode(c) for c in a["give_up_on"]))
        if d.kind == "timeout":
            return ClockTimeout(d.name, child, seconds=a["seconds"])
        if d.kind == "repeat":
            return py_trees.decorators.Repeat(d.name, child, num_success=a["count"])
        if d.kind == "inverter":
            return py_trees.decorators.Inverter(d.name, child)
        if d.kind == "force_success":
            return py_trees.decorators.FailureIsSuccess(d.name, child)
        if d.kind == "force_failure":
            return py_trees.decorators.SuccessIsFailure(d.name, child)
        if d.kind == "guard":
            return Guard(d.name, child, key=a["key"], op=a["op"], value=a["value"])
        if d.kind == "oneshot":
            policy = OneShotPolicy.ON_COMPLETION if a["policy"] == "on_completion" else OneShotPolicy.ON_SUCCESSFUL_COMPLETION
            return py_trees.decorators.OneShot(d.name, child, policy=policy)
        raise AssertionError(f"unhandled decorator kind {d.kind}")


def load_tree(
    path: str | Path,
    registry: Registry,
    *,
    params: dict[str, Any] | None = None,
    blackboard: dict[str, Any] | None = None,
) -> LoadedTree:
    """Load, validate and build the tree in ``path``.

    Args:
        path: the YAML tree file.
        registry: the behaviours the file may name.
        params: values for the parameters the file declares under ``params:``.
        blackboard: initial blackboard values that override the file's, by key
            (relative keys are taken at the root, ``target`` is ``/target``).

    Returns:
        The built tree.

    Raises:
        TreeError: with every problem found in the file and its subtrees.
    """
    path = Path(path)
    display = str(path)
    loader = _Loader(registry)
    data = loader.read_file(path, display, None, "")
    if data is None or "root" not in data:
        raise TreeError(loader.diags)
    declared = loader.declared_params(data, display)
    bound = loader.bind_params(declared, params or {}, YMap(), Mark(display, 1, 1), "", display)
    scope = _Scope(display, path.resolve().parent, bound, {}, "", (path.resolve(),))
    loader.blackboard_values(data, scope)
    for key, value in (blackboard or {}).items():
        loader.initial[scope.resolve(key)] = value
    root = loader.node(data["root"], loader._value_mark(data, "root"), "", 0, scope)
    if root is not None and not loader.diags:
        loader.data_flow(root)
    if loader.diags or root is None:
        raise TreeError(loader.diags or [Diagnostic(display, 1, 1, "", "no root node")])
    nodes: list[NodeInfo] = []
    objects: list[py_trees.behaviour.Behaviour] = []
    built = loader.build(root, 0, nodes, objects)
    if built is None or loader.diags:
        raise TreeError(loader.diags)
    name = data.get("name", path.stem)
    return LoadedTree(name, data.get("description", ""), display, built, nodes, objects, loader.initial, data.get("scene"),
                      tuple(dict.fromkeys(loader.files)))
