"""BehaviorTree.CPP 4 XML: a tree file exported for Groot2 and BT.CPP, and such a file imported back into tree files.

**Export** (:func:`export_xml`) loads and validates a tree file, then writes
``<root BTCPP_format="4" main_tree_to_execute=ID>`` with one
``<BehaviorTree ID>`` for the file and one for each subtree file it includes,
``<SubTree>`` nodes remapping every port of the included file (``grasp="{grasp}"``),
and a ``<TreeNodesModel>`` declaring every node the export uses that is not one
of BT.CPP's built-ins, with its ports, their defaults and descriptions from the
registry, and each exported tree's ports (as Groot2 declares subtree ports).

* Composites and decorators become BT.CPP's built-ins where the semantics are
  ours (:data:`KIND_OF_BUILTIN`); where ours carry more (a retry's ``give_up_on``, a
  parallel's ``selected`` policy, a guard, a oneshot, a timeout that is not a
  whole number of milliseconds) they become ``BtGrasp<Kind>`` nodes, declared in
  the model with the kind's attributes as ports.
* A behaviour's parameters are input ports with literal values (only those
  that differ from the default are written); its blackboard ports are
  ``{key}`` references: a key of the file as written there, ``{@key}`` for an
  absolute key (BT.CPP's root blackboard).
* BT.CPP subtrees have ports but no parameters: parameters are substituted at
  export, and an include whose substituted tree differs from another include of
  the same file gets its own ID (``settle_2``).  A file's initial
  ``blackboard:`` values are the ``default`` of its ports in the model (an
  initial value of a key that is not a declared port is a port without a type).
* Values are text: ``true``/``false``, numbers as Python writes them, a list as
  BT.CPP writes vectors (``a;b;c``) or in YAML's flow style (``[a, [b]]``) when
  ``;`` would be ambiguous, a mapping as a YAML flow mapping without its braces
  (``weights: w.pt, top_k: 24``), anything else as YAML; text that would read
  as a blackboard reference (``{...}``) is refused.  A weights file is written
  as the absolute path the loader resolved.

**Import** (:func:`import_xml`) goes the other way where every node is known:
BT.CPP's built-ins back to our composites and decorators, ``BtGrasp<Kind>``
nodes back to their kind, other IDs to registered behaviours, ``{key}``
references back to keys.  Each ``<BehaviorTree>`` reached from the main tree
becomes a tree file of its own (:class:`Imported`), so that subtrees stay
subtrees.  Every problem is reported at once, at its line of the XML.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
import xml.sax
import xml.sax.handler
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from bt_grasp.tree.errors import Diagnostic, TreeError
from bt_grasp.tree.loading.kinds import ALL_KINDS, COMPOSITE_ATTRS, CONDITION_KINDS, DECORATOR_ATTRS
from bt_grasp.tree.loading.model import Context, Scope
from bt_grasp.tree.loading.ports import declared_ports
from bt_grasp.tree.registry import Registry, suggest
from bt_grasp.tree.spec import BehaviourSpec, Param
from bt_grasp.yamlsrc import FileErrors, YMap, load_file, load_yaml, read_source

__all__ = ["KIND_OF_BUILTIN", "CUSTOM_PREFIX", "Imported", "decode", "encode", "export_xml", "import_xml"]

#: BT.CPP's built-in IDs that an import maps to our kinds (an export chooses among them by the attributes, :func:`_builtin`).
KIND_OF_BUILTIN = {"Sequence": "sequence", "ReactiveSequence": "sequence", "Fallback": "selector", "ReactiveFallback": "selector",
                   "Parallel": "parallel", "RetryUntilSuccessful": "retry", "Timeout": "timeout", "Repeat": "repeat",
                   "Inverter": "inverter", "ForceSuccess": "force_success", "ForceFailure": "force_failure", "SubTree": "subtree"}
#: The ID of our own node for a kind that BT.CPP has no built-in for: ``BtGraspRetry``, ``BtGraspGuard`` ...
CUSTOM_PREFIX = "BtGrasp"
#: Attributes of our kinds that name a blackboard key: a port (``{key}``) in BT.CPP.
KEY_ATTRS = {("guard", "key"), ("repeat_until", "key")}
#: BT.CPP 4's built-in nodes that have no bt-grasp equivalent (an import names them as such).
OTHER_BUILTINS = (
    "SequenceWithMemory", "ParallelAll", "IfThenElse", "WhileDoElse", "Switch2", "Switch3", "Switch4", "Switch5", "Switch6",
    "KeepRunningUntilFailure", "Delay", "RunOnce", "Precondition", "LoopInt", "LoopDouble", "LoopString", "LoopBool",
    "AlwaysSuccess", "AlwaysFailure", "SetBlackboard", "UnsetBlackboard", "Sleep", "Script", "ScriptCondition",
    "WasEntryUpdated", "SkipUnlessUpdated", "WaitValueUpdate", "EntryUpdated", "ManualSelector",
)
_CATEGORY = {**{k: "Control" for k in COMPOSITE_ATTRS}, **{k: "Decorator" for k in DECORATOR_ATTRS}}
_PORT_TAGS = {"in": "input_port", "out": "output_port", "inout": "inout_port"}
_DIRECTIONS = {v: k for k, v in _PORT_TAGS.items()}


def _custom_id(kind: str) -> str:
    return CUSTOM_PREFIX + "".join(part.capitalize() for part in kind.split("_"))


_KIND_OF_CUSTOM = {_custom_id(k): k for k in (*COMPOSITE_ATTRS, *DECORATOR_ATTRS)}


# ------------------------------------------------------------------ values as text

def _flow(value: Any) -> str:
    """``value`` in YAML's flow style, on one line."""
    text = yaml.safe_dump(value, default_flow_style=True, width=math.inf, allow_unicode=True, sort_keys=False).rstrip("\n")
    return text[: -len("\n...")] if text.endswith("\n...") else text


def _scalar(text: str, file: str = "<attribute>") -> Any:
    return _plain(load_yaml(text, file)) if text.strip() else text


def _plain(value: Any) -> Any:
    """YAML data without the marks (plain ``dict`` and ``list``, for writing)."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def _same(a: Any, b: Any) -> bool:
    """Equal and of the same types throughout (``1`` is not ``True``, nor ``"1"``)."""
    if type(a) is not type(b) and not (isinstance(a, dict) and isinstance(b, dict)) and not (isinstance(a, list) and isinstance(b, list)):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    return bool(a == b)


def encode(value: Any, param: Param) -> str:
    """``value`` of ``param`` as the text of an XML attribute, such that :func:`decode` gives it back.

    Raises:
        ValueError: the value has no such text (it would read as a blackboard reference ``{...}``).
    """
    t = param.type
    if t is bool:
        text = "true" if value else "false"
    elif t in (int, float, str):
        text = repr(float(value)) if t is float else str(value)
    elif t is list:
        text = ";".join("true" if v is True else "false" if v is False else str(v) for v in value)
        if not all(isinstance(v, (str, int, float)) for v in value) or not _same(_try_decode(text, param), value):
            text = _flow(value)
    elif t is dict:
        text = _flow(value)[1:-1] if value else ""
    else:
        text = _flow(value)
    if "{" in text or "}" in text or not _same(_try_decode(text, param), value if t is not float else float(value)):
        raise ValueError(f"parameter '{param.name}' = {value!r} has no text that BehaviorTree.CPP reads as a value "
                         "(braces read as a blackboard reference)")
    return text


def _try_decode(text: str, param: Param) -> Any:
    try:
        return decode(text, param)
    except ValueError:
        return ValueError


def decode(text: str, param: Param) -> Any:
    """The value of ``param`` that the attribute text ``text`` holds (:func:`encode`'s inverse), checked against it.

    Raises:
        ValueError: text that is not such a value, or a value the parameter refuses.
    """
    t = param.type
    try:
        if t is str:
            value: Any = text
        elif t is bool:
            if text.strip().lower() not in ("true", "false"):
                raise ValueError(f"parameter '{param.name}' must be true or false, got {text!r}")
            value = text.strip().lower() == "true"
        elif t is int:
            value = int(text)
        elif t is float:
            value = float(text)
        elif t is list:
            if text.lstrip().startswith("["):
                value = _scalar(text)
            else:
                value = [_scalar(part) for part in text.split(";")] if text else []
        elif t is dict:
            value = _scalar("{" + text + "}")
        else:
            value = _scalar(text)
    except FileErrors as exc:
        raise ValueError(f"parameter '{param.name}': {text!r} is not a value ({exc.diagnostics[0].message})") from None
    except ValueError as exc:
        if str(exc).startswith("parameter"):
            raise
        raise ValueError(f"parameter '{param.name}' must be {param.type_name}, got {text!r}") from None
    value, problem = param.check(value)
    if problem:
        raise ValueError(problem)
    return value


# ------------------------------------------------------------------ export

def _builtin(kind: str, attrs: dict[str, Any]) -> tuple[str, dict[str, str]] | None:
    """BT.CPP's built-in ID and attributes for one of our composites or decorators; None when the built-in would lose some of it."""
    if kind == "sequence":
        return ("Sequence" if attrs["memory"] else "ReactiveSequence"), {}
    if kind == "selector":
        return ("Fallback" if attrs["memory"] else "ReactiveFallback"), {}
    if kind == "parallel":
        if attrs["policy"] == "one":
            return "Parallel", {"success_count": "1", "failure_count": "1"}
        if attrs["policy"] == "all" and attrs["synchronise"]:
            return "Parallel", {"success_count": "-1", "failure_count": "1"}
        return None
    if kind == "retry":
        return ("RetryUntilSuccessful", {"num_attempts": str(attrs["attempts"])}) if not attrs["give_up_on"] else None
    if kind == "timeout":
        msec = round(attrs["seconds"] * 1000)
        return ("Timeout", {"msec": str(msec)}) if math.isclose(msec / 1000, attrs["seconds"], rel_tol=1e-12) else None
    if kind == "repeat":
        return "Repeat", {"num_cycles": str(attrs["count"])}
    simple = {"inverter": "Inverter", "force_success": "ForceSuccess", "force_failure": "ForceFailure"}
    return (simple[kind], {}) if kind in simple else None


def _key_text(key: str, scope: Scope) -> str:
    """An absolute key as the file of ``scope`` writes it in BT.CPP: a port's name, a private key, or ``@key`` (the root's)."""
    for port, outer in scope.remap.items():
        if outer == key:
            return port
    if key.startswith(scope.prefix + "/"):
        return key[len(scope.prefix) + 1:]
    return "@" + key[1:]


def _key_of(text: str, port: str) -> str | None:
    """The key of a ``{key}`` reference as a tree file writes it (``{@key}``: ``/key``; ``{=}``: the port's own name); None if not one."""
    text = text.strip()
    if not (text.startswith("{") and text.endswith("}")) or len(text) < 3:
        return None
    inner = text[1:-1].strip()
    if inner == "=":
        return port
    return "/" + inner[1:] if inner.startswith("@") else inner


@dataclass
class _Export:
    """The state of one export: the loaded tree's nodes by path, the trees written, the models of the IDs used."""

    registry: Registry
    nodes: dict[str, Any]
    blackboard: dict[str, Any]
    trees: dict[str, ET.Element] = field(default_factory=dict)
    texts: dict[str, str] = field(default_factory=dict)
    models: dict[str, ET.Element] = field(default_factory=dict)

    def problem(self, path: str, message: str) -> TreeError:
        info = self.nodes.get(path)
        return TreeError([Diagnostic(info.file if info else "", info.line if info else 0, 0, path, message)])

    def attr(self, path: str, value: Any, param: Param) -> str:
        try:
            return encode(value, param)
        except ValueError as exc:
            raise self.problem(path, str(exc)) from None

    def tree(self, stem: str, body: ET.Element, data: YMap, scope: Scope, file: str) -> str:
        """Register a ``<BehaviorTree>`` of ``body`` under ``stem`` (``stem_2`` ... when another differs) and its model; its ID."""
        element = ET.Element("BehaviorTree")
        element.append(body)
        text = ET.tostring(body, encoding="unicode")
        tree_id, n = stem, 1
        while tree_id in self.texts and self.texts[tree_id] != text:
            n += 1
            tree_id = f"{stem}_{n}"
        if tree_id in self.texts:
            return tree_id
        element.set("ID", tree_id)
        self.trees[tree_id], self.texts[tree_id] = element, text
        ports = declared_ports(Context(self.registry), data) or {}
        initial = {k: self.blackboard[scope.resolve(k)] for k in (data.get("blackboard") or {}) if scope.resolve(k) in self.blackboard}
        if ports or initial:
            model = ET.Element("SubTree", ID=tree_id)
            for name in {**ports, **initial}:
                port = ports.get(name)
                attrs = {"name": name, **({"type": port.type} if port else {})}
                if name in initial:
                    attrs["default"] = self.attr(f"{file}: blackboard", initial[name], Param(name, object))
                item = ET.SubElement(model, _PORT_TAGS[port.direction] if port else "input_port", attrs)
                item.text = port.doc if port and port.doc else None
            self.models[f"SubTree:{tree_id}"] = model
        return tree_id

    def node(self, data: YMap, parent: str, scope: Scope, folder: Path) -> ET.Element:
        kind = next(k for k in data if k in ALL_KINDS)
        head = data[kind]
        name = data.get("name", head if kind == "behaviour" else Path(head).stem) if kind in ("behaviour", "subtree") else (kind if head is None else head)
        path = f"{parent}/{name}"
        info = self.nodes[path]
        if kind == "behaviour":
            return self.behaviour(self.registry.get(head), info, path, scope)
        if kind == "subtree":
            return self.subtree(data, head, name, path, scope, folder)
        items = data["children"] if kind in COMPOSITE_ATTRS else [data["child"]]
        children = [self.node(c, path, scope, folder) for c in items]
        builtin = _builtin(kind, info.attrs)
        if builtin is not None:
            tag, attrs = builtin
        else:
            tag, attrs = _custom_id(kind), {}
            for p in (COMPOSITE_ATTRS.get(kind) or DECORATOR_ATTRS[kind]):
                value = info.attrs[p.name]
                if (kind, p.name) in KEY_ATTRS:
                    attrs[p.name] = "{" + _key_text(value, scope) + "}"
                elif not (kind in CONDITION_KINDS and p.name == "value" and info.attrs["op"] in ("is_set", "is_unset")):
                    attrs[p.name] = self.attr(path, value, p)
            self.models.setdefault(tag, self.kind_model(kind))
        element = ET.Element(tag, {"name": name, **attrs})
        element.extend(children)
        return element

    def behaviour(self, spec: BehaviourSpec, info: Any, path: str, scope: Scope) -> ET.Element:
        attrs = {"name": info.name}
        for p in spec.params:
            value = info.attrs.get(p.name, p.default)
            if not p.required and not p.weights and _same(value, p.default):  # a weights file as the loader resolved it, always
                continue
            attrs[p.name] = self.attr(path, value, p)
        for port, key in (*zip(spec.reads, info.reads), *zip(spec.writes, info.writes)):
            attrs[port.name] = "{" + _key_text(key, scope) + "}"
        self.models.setdefault(spec.name, self.behaviour_model(spec))
        return ET.Element(spec.name, attrs)

    def subtree(self, data: YMap, file: str, name: str, path: str, scope: Scope, folder: Path) -> ET.Element:
        sub_path = (folder / file).resolve()
        sub = load_file(sub_path, "tree file")
        ports = declared_ports(Context(self.registry), sub)
        given = data.get("remap") or {}
        remap = {p: scope.resolve(given.get(p, p)) for p in ports} if ports is not None else {k: scope.resolve(v) for k, v in given.items()}
        inner = Scope(file, sub_path.parent, {}, remap, path, ())
        body = self.node(sub["root"], path, inner, sub_path.parent)
        tree_id = self.tree(sub_path.stem, body, sub, inner, file)
        attrs = {"ID": tree_id, "name": name}
        for port, key in remap.items():
            attrs[port] = "{" + _key_text(key, scope) + "}"
        return ET.Element("SubTree", attrs)

    @staticmethod
    def port(tag: str, name: str, default: str | None, doc: str, type_name: str | None = None) -> ET.Element:
        item = ET.Element(tag, {"name": name, **({"type": type_name} if type_name else {}), **({"default": default} if default is not None else {})})
        item.text = doc or None
        return item

    def behaviour_model(self, spec: BehaviourSpec) -> ET.Element:
        model = ET.Element("Action", ID=spec.name)
        for p in spec.params:
            default = None if p.required else self.attr(spec.name, p.default, p)
            model.append(self.port("input_port", p.name, default, p.doc, p.type_name))
        for tag, ports in (("input_port", spec.reads), ("output_port", spec.writes)):
            for port in ports:
                model.append(self.port(tag, port.name, None if port.default is None else "{" + port.default + "}", port.doc))
        return model

    def kind_model(self, kind: str) -> ET.Element:
        model = ET.Element(_CATEGORY[kind], ID=_custom_id(kind))
        for p in (COMPOSITE_ATTRS.get(kind) or DECORATOR_ATTRS[kind]):
            default = None if p.required or p.default is None else self.attr(kind, p.default, p)
            model.append(self.port("input_port", p.name, default, p.doc, None if (kind, p.name) in KEY_ATTRS else p.type_name))
        return model


def export_xml(path: str | Path, registry: Registry, *, params: dict[str, Any] | None = None) -> str:
    """The tree file ``path`` (and the subtree files it includes) as BehaviorTree.CPP 4 XML.

    Args:
        path: the tree file.
        registry: the behaviours it may name (their ports and docs go into the ``TreeNodesModel``).
        params: values of the file's declared parameters (default: their defaults), substituted as the loader does.

    Raises:
        TreeError: every problem of the file, as the loader reports them; or a value that has no XML text.
    """
    from bt_grasp.tree.loader import load_tree

    path = Path(path)
    tree = load_tree(path, registry, params=params)
    state = _Export(registry, {n.path: n for n in tree.nodes}, tree.blackboard)
    data = load_file(path, "tree file")
    scope = Scope(str(path), path.resolve().parent, {}, {}, "", ())
    main = state.tree(tree.name, state.node(data["root"], "", scope, path.resolve().parent), data, scope, str(path))
    root = ET.Element("root", BTCPP_format="4", main_tree_to_execute=main)
    root.extend([state.trees[main], *(t for i, t in state.trees.items() if i != main)])
    models = ET.SubElement(root, "TreeNodesModel")
    models.extend(state.models[k] for k in sorted(state.models))
    ET.indent(root, "  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


# ------------------------------------------------------------------ import

@dataclass
class XNode:
    """One element of an XML file, with the line and column it starts at."""

    tag: str
    attrs: dict[str, str]
    line: int
    column: int
    children: list["XNode"] = field(default_factory=list)
    text: str = ""


class _Builder(xml.sax.handler.ContentHandler):
    def __init__(self) -> None:
        super().__init__()
        self.stack: list[XNode] = []
        self.root: XNode | None = None

    def startElement(self, name: str, attrs: Any) -> None:  # noqa: N802  (SAX's name)
        loc = self._locator
        node = XNode(name, dict(attrs.items()), loc.getLineNumber() if loc else 0, (loc.getColumnNumber() + 1) if loc else 0)
        if self.stack:
            self.stack[-1].children.append(node)
        else:
            self.root = node
        self.stack.append(node)

    def endElement(self, name: str) -> None:  # noqa: N802
        self.stack.pop()

    def characters(self, content: str) -> None:
        if self.stack:
            self.stack[-1].text += content


def parse_xml(path: str | Path) -> XNode:
    """The elements of an XML file (at most 1 MiB of UTF-8; no DTD, so no entities).

    Raises:
        TreeError: the file cannot be read, holds a DTD, or is not well-formed XML (at its line and column).
    """
    display = str(path)
    try:
        text = read_source(path, "BehaviorTree.CPP XML file", display)
    except FileErrors as exc:
        raise TreeError(exc.diagnostics) from None
    if "<!DOCTYPE" in text or "<!ENTITY" in text:
        at = text.find("<!")
        line = text.count("\n", 0, at) + 1
        raise TreeError([Diagnostic(display, line, at - text.rfind("\n", 0, at), "", "a DTD (<!DOCTYPE or <!ENTITY) is refused: BehaviorTree.CPP XML has none")])
    builder = _Builder()
    parser = xml.sax.make_parser()
    parser.setFeature(xml.sax.handler.feature_external_ges, False)
    parser.setFeature(xml.sax.handler.feature_external_pes, False)
    parser.setContentHandler(builder)
    try:
        import io

        parser.parse(io.StringIO(text))
    except xml.sax.SAXParseException as exc:
        raise TreeError([Diagnostic(display, exc.getLineNumber(), exc.getColumnNumber() + 1, "", f"malformed XML: {exc.getMessage()}")]) from None
    assert builder.root is not None
    return builder.root


@dataclass
class Imported:
    """Tree files made from an XML file: the main tree's and each subtree's, as YAML data.

    Attributes:
        main: the main tree's ID.
        files: each tree's data (the mapping a tree file holds) by its ID; subtrees include each other as ``ID.yaml``
            in :attr:`folder`, which the main tree includes as ``FOLDER/ID.yaml``.
        folder: the folder of the subtree files, relative to the main tree file's.
    """

    main: str
    files: dict[str, dict[str, Any]]
    folder: str

    def paths(self, out: Path) -> dict[Path, str]:
        """The YAML text of each file, by its path when the main tree is written as ``out``."""
        def dump(data: dict[str, Any]) -> str:
            return yaml.safe_dump(data, sort_keys=False, allow_unicode=True, width=120)

        texts = {out: dump(self.files[self.main])}
        for tree_id, data in self.files.items():
            if tree_id != self.main:
                texts[out.parent / self.folder / f"{tree_id}.yaml"] = dump(data)
        return texts


def _literal(value: Any) -> Any:
    """A value as a tree file writes it: a string that starts with ``$`` is written ``$$`` (not a parameter)."""
    if isinstance(value, str) and value.startswith("$"):
        return "$" + value
    if isinstance(value, list):
        return [_literal(v) for v in value]
    if isinstance(value, dict):
        return {k: _literal(v) for k, v in value.items()}
    return value


class _Import:
    """The state of one import: the file, the registry, the problems so far, the trees by ID, the trees made."""

    def __init__(self, file: str, registry: Registry, folder: str):
        self.file, self.registry, self.folder = file, registry, folder
        self.diags: list[Diagnostic] = []
        self.trees: dict[str, XNode] = {}
        self.models: dict[str, XNode] = {}
        self.files: dict[str, dict[str, Any]] = {}
        self.main = ""

    def error(self, node: XNode, path: str, message: str) -> None:
        self.diags.append(Diagnostic(self.file, node.line, node.column, path, message))

    def values(self, node: XNode, path: str, params: dict[str, Param], skip: set[str], what: str) -> dict[str, Any]:
        """The attributes of ``node`` decoded by the parameters they name; unknown ones and bad values reported."""
        out: dict[str, Any] = {}
        for attr, text in node.attrs.items():
            if attr in skip:
                continue
            if attr not in params:
                self.error(node, path, f"unknown attribute '{attr}' of {what}{suggest(attr, params)} (attributes: {', '.join(params) or 'none'})")
                continue
            try:
                out[attr] = _literal(decode(text, params[attr]))
            except ValueError as exc:
                self.error(node, path, f"{what}: {exc}")
        for name, p in params.items():
            if p.required and name not in node.attrs and name not in skip:
                self.error(node, path, f"{what} needs '{name}' ({p.doc or p.type_name})")
        return out

    def key(self, node: XNode, path: str, attr: str) -> str | None:
        key = _key_of(node.attrs[attr], attr)
        if key is None:
            self.error(node, path, f"port '{attr}' takes a blackboard key as {{key}}, got {node.attrs[attr]!r}")
        return key

    def tree(self, tree_id: str, at: XNode, path: str) -> str | None:
        """Make the tree file of ``tree_id`` (once); its name, or None when there is no such tree."""
        if tree_id not in self.trees:
            self.error(at, path, f"no <BehaviorTree ID=\"{tree_id}\">{suggest(tree_id, self.trees)} in the file")
            return None
        if tree_id in self.files:
            return tree_id
        data: dict[str, Any] = {"name": tree_id}
        self.files[tree_id] = data  # before its nodes: a tree that includes itself is reported by the loader as a cycle
        element = self.trees[tree_id]
        model = self.models.get(tree_id)
        ports: dict[str, Any] = {}
        initial: dict[str, Any] = {}
        for item in model.children if model else []:
            name = item.attrs.get("name", "")
            if item.tag not in _DIRECTIONS or not name:
                self.error(item, "", f"<{item.tag}> of a SubTree model must be input_port, output_port or inout_port with a name")
                continue
            if "type" in item.attrs:
                ports[name] = {"direction": _DIRECTIONS[item.tag], "type": item.attrs["type"], **({"doc": item.text.strip()} if item.text.strip() else {})}
            if "default" in item.attrs:
                try:
                    initial[name] = _literal(decode(item.attrs["default"], Param(name, object)))
                except ValueError as exc:
                    self.error(item, "", str(exc))
        if ports:
            data["ports"] = ports
        if initial:
            data["blackboard"] = initial
        if len(element.children) != 1:
            self.error(element, "", f"<BehaviorTree ID=\"{tree_id}\"> must have exactly one child, the root node (it has {len(element.children)})")
            return tree_id
        root = self.node(element.children[0], "", tree_id)
        if root is not None:
            data["root"] = root
        return tree_id

    def node(self, x: XNode, parent: str, tree_id: str) -> dict[str, Any] | None:
        node_id = x.attrs.get("ID", "") if x.tag in ("Action", "Condition", "Control", "Decorator") else x.tag
        skip = {"name"} | ({"ID"} if node_id != x.tag else set())
        kind = self.kind_of(node_id)
        default_name = node_id if kind == "behaviour" else kind or node_id
        name = x.attrs.get("name", default_name)
        path = f"{parent}/{name}"
        if node_id == "SubTree":
            return self.include(x, path, name, tree_id)
        if kind is None:
            known = [*KIND_OF_BUILTIN, *_KIND_OF_CUSTOM, *self.registry.names()]
            if node_id in OTHER_BUILTINS:
                self.error(x, path, f"BehaviorTree.CPP's '{node_id}' has no bt-grasp equivalent")
            else:
                self.error(x, path, f"unknown node '{node_id}'{suggest(node_id, known)}: neither a BehaviorTree.CPP built-in that bt-grasp maps, "
                                    "nor a registered behaviour (bt-grasp behaviours lists them)")
            return None
        if kind == "behaviour":
            if x.children:
                self.error(x, path, f"behaviour '{node_id}' is a leaf, but has {len(x.children)} children")
            return self.behaviour(x, path, name, self.registry.get(node_id), skip)
        out: dict[str, Any] = {kind: name}
        out.update(self.attributes(x, path, node_id, kind, skip))
        children = [c for c in (self.node(child, path, tree_id) for child in x.children)]
        if kind in COMPOSITE_ATTRS:
            if not x.children:
                self.error(x, path, f"'{node_id}' needs at least one child")
            out["children"] = children
        elif len(x.children) != 1:
            self.error(x, path, f"'{node_id}' is a decorator: it needs exactly one child (it has {len(x.children)})")
        else:
            out["child"] = children[0]
        return None if any(c is None for c in children) else out

    def kind_of(self, node_id: str) -> str | None:
        """Our kind of a node ID: a composite or decorator, ``behaviour``, or None when unknown."""
        if node_id in KIND_OF_BUILTIN:
            return KIND_OF_BUILTIN[node_id]
        if node_id in _KIND_OF_CUSTOM:
            return _KIND_OF_CUSTOM[node_id]
        return "behaviour" if node_id in self.registry else None

    def attributes(self, x: XNode, path: str, node_id: str, kind: str, skip: set[str]) -> dict[str, Any]:
        """Our attributes of a composite or decorator, from the built-in's or from our own node's."""
        what = f"'{node_id}'"
        if node_id in _KIND_OF_CUSTOM:
            specs = {p.name: p for p in (COMPOSITE_ATTRS.get(kind) or DECORATOR_ATTRS[kind])}
            keys = {name for k, name in KEY_ATTRS if k == kind}
            attrs = self.values(x, path, {n: p for n, p in specs.items() if n not in keys}, skip | keys, what)
            for name in (n for n in x.attrs if n in keys):  # in the document's order: the same YAML every run
                key = self.key(x, path, name)
                if key is not None:
                    attrs[name] = key
            for name in sorted(keys - set(x.attrs)):
                self.error(x, path, f"{what} needs '{name}' ({specs[name].doc})")
            return {n: v for n, v in attrs.items() if n in keys or specs[n].required or not _same(v, specs[n].default)}
        count = Param("count", int, -1, "", minimum=-1)
        if node_id in ("ReactiveSequence", "ReactiveFallback"):
            self.values(x, path, {}, skip, what)
            return {"memory": False}
        if node_id == "Parallel":
            given = self.values(x, path, {"success_count": count, "failure_count": Param("failure_count", int, 1, "", minimum=-1)}, skip, what)
            success, failure, n = given.get("success_count", -1), given.get("failure_count", 1), len(x.children)
            if failure != 1 and not (failure == -1 and n == 1):
                self.error(x, path, f"'Parallel' with failure_count={failure}: a bt-grasp parallel fails when one child fails (failure_count=1)")
            elif success == 1 and n > 1:
                return {"policy": "one"}
            elif success not in (-1, n):
                self.error(x, path, f"'Parallel' with success_count={success} of {n} children: a bt-grasp parallel succeeds when all "
                                    "(success_count=-1) or one (1) succeed, or the selected ones (BtGraspParallel)")
            return {}
        if node_id in ("RetryUntilSuccessful", "Repeat"):
            attr, ours = ("num_attempts", "attempts") if node_id == "RetryUntilSuccessful" else ("num_cycles", "count")
            given = self.values(x, path, {attr: Param(attr, int, minimum=1)}, skip, what)
            if attr not in given:
                return {}
            return {ours: given[attr], **({"give_up_on": []} if node_id == "RetryUntilSuccessful" else {})}
        if node_id == "Timeout":
            given = self.values(x, path, {"msec": Param("msec", int, minimum=1)}, skip, what)
            return {"seconds": given["msec"] / 1000} if "msec" in given else {}
        self.values(x, path, {}, skip, what)
        return {}

    def behaviour(self, x: XNode, path: str, name: str, spec: BehaviourSpec, skip: set[str]) -> dict[str, Any]:
        ports = {p.name: p.default for p in (*spec.reads, *spec.writes)}
        params = self.values(x, path, {n: p for n, p in spec.all_params.items() if n not in ports}, skip | set(ports), f"behaviour '{spec.name}'")
        for port in (n for n in x.attrs if n in ports):  # in the document's order: the same YAML every run
            key = self.key(x, path, port)
            if key is not None and key != ports[port]:  # a port on its default key is left out, as a tree file would
                params[port] = key
        out: dict[str, Any] = {"behaviour": spec.name}
        if name != spec.name:
            out["name"] = name
        if params:
            out["params"] = params
        return out

    def include(self, x: XNode, path: str, name: str, tree_id: str) -> dict[str, Any] | None:
        if "ID" not in x.attrs:
            self.error(x, path, "<SubTree> needs the ID of a <BehaviorTree>")
            return None
        sub_id = self.tree(x.attrs["ID"], x, path)
        if sub_id is None:
            return None
        declared = self.files[sub_id].get("ports")
        remap: dict[str, str] = {}
        for attr in x.attrs:
            if attr in ("ID", "name", "_autoremap"):
                continue
            key = self.key(x, path, attr)
            if key is not None and (declared is None or key != attr):
                remap[attr] = key
        here = f"{self.folder}/{sub_id}.yaml" if tree_id == self.main else f"{sub_id}.yaml"
        return {"subtree": here, **({"name": name} if name != sub_id else {}), **({"remap": remap} if remap else {})}


def import_xml(path: str | Path, registry: Registry, folder: str) -> Imported:
    """The tree files of a BehaviorTree.CPP 4 XML file whose nodes are all known.

    Args:
        path: the XML file.
        registry: the behaviours its custom node IDs may name.
        folder: the folder, relative to the main tree file, where the subtree files go.

    Raises:
        TreeError: every problem at its line: malformed XML, a root that is not ``<root BTCPP_format="4">``, an unknown
            node (with a did-you-mean), an attribute a node does not take, a value that does not suit its parameter.
    """
    display = str(path)
    top = parse_xml(path)
    state = _Import(display, registry, folder)
    if top.tag != "root" or top.attrs.get("BTCPP_format") != "4":
        state.error(top, "", f"not BehaviorTree.CPP 4 XML: the root element must be <root BTCPP_format=\"4\">, got <{top.tag}"
                             + (f" BTCPP_format=\"{top.attrs['BTCPP_format']}\"" if "BTCPP_format" in top.attrs else "") + ">")
        raise TreeError(state.diags)
    for child in top.children:
        if child.tag == "BehaviorTree":
            if "ID" not in child.attrs:
                state.error(child, "", "<BehaviorTree> needs an ID")
            else:
                state.trees[child.attrs["ID"]] = child
        elif child.tag == "TreeNodesModel":
            state.models.update({m.attrs["ID"]: m for m in child.children if m.tag == "SubTree" and "ID" in m.attrs})
    main = top.attrs.get("main_tree_to_execute") or (next(iter(state.trees)) if len(state.trees) == 1 else "")
    if not main:
        state.error(top, "", "which tree is the main one? main_tree_to_execute is not set and the file has "
                             f"{len(state.trees)} <BehaviorTree> elements")
    else:
        state.main = main
        state.tree(main, top, "")
    if state.diags:
        raise TreeError(state.diags)
    return Imported(main, state.files, folder)
