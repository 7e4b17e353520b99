"""Node definitions: each node's kind, name and attributes checked, behaviours against the registry, subtree files included.

The walk turns the YAML of a file (and of every subtree it includes) into
plain :class:`~bt_grasp.tree.loading.model.Def` records, reporting every problem
as a located diagnostic; nothing is built here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bt_grasp.tree.loading.kinds import ALL_KINDS, COMPOSITE_ATTRS, CONDITION_KINDS, DECORATOR_ATTRS, LEAF_KINDS, MAX_TREE_NODES
from bt_grasp.tree.loading.model import BAD, Context, Def, Scope, a, key_mark, mark_of, type_name, value_mark
from bt_grasp.tree.loading.params import bind_params, blackboard_values, declared_params, subst, value_bases
from bt_grasp.tree.loading.ports import check_outputs, declared_ports, implicit_remap
from bt_grasp.tree.loading.reading import read_file
from bt_grasp.tree.registry import suggest
from bt_grasp.tree.spec import Param
from bt_grasp.yamlsrc import Mark, YList, YMap


class NodeReader:
    """Reads node definitions in a load's context (its registry, diagnostics and node count)."""

    def __init__(self, ctx: Context):
        self.ctx = ctx

    def check_attrs(self, data: YMap, specs: tuple[Param, ...], path: str, scope: Scope) -> dict[str, Any]:
        attrs: dict[str, Any] = {}
        for p in specs:
            if p.name not in data:
                if p.required:
                    self.ctx.error(data.mark, path, f"missing required attribute '{p.name}' ({p.doc})")
                else:
                    attrs[p.name] = p.default
                continue
            mark = value_mark(data, p.name)
            value = subst(self.ctx, data[p.name], mark, path, scope)
            if value is BAD:
                continue
            value, msg = p.check(value)
            if msg:
                self.ctx.error(mark, path, msg.replace("parameter", "attribute", 1))
            else:
                attrs[p.name] = value
        return attrs

    def node(self, data: Any, mark: Mark, parent: str, depth: int, scope: Scope) -> Def | None:
        if not isinstance(data, YMap):
            self.ctx.error(mark_of(data, mark), parent, f"a node must be a mapping with one of the keys {', '.join(ALL_KINDS)}; got {type_name(data)} {data!r:.40}")
            return None
        kinds = [k for k in data if k in ALL_KINDS]
        if not kinds:
            keys = [str(k) for k in data]
            hint = next((suggest(k, ALL_KINDS) for k in keys if suggest(k, ALL_KINDS)), "")
            self.ctx.error(data.mark, parent, f"node has no kind{hint}: expected one of {', '.join(ALL_KINDS)} (found keys: {', '.join(keys) or 'none'})")
            return None
        if len(kinds) > 1:
            self.ctx.error(key_mark(data, kinds[1]), parent, f"node has several kinds ({', '.join(kinds)}); split it into nested nodes")
            return None
        self.ctx.count += 1
        if self.ctx.count > MAX_TREE_NODES:
            if self.ctx.count == MAX_TREE_NODES + 1:
                self.ctx.error(data.mark, parent, f"tree has more than {MAX_TREE_NODES} nodes")
            return None
        kind = kinds[0]
        head = data[kind]
        head_mark = value_mark(data, kind)

        # the node's name and type
        if kind in ("behaviour", "subtree"):
            if not isinstance(head, str) or not head:
                what = "a registered behaviour name" if kind == "behaviour" else "the path of a tree file"
                self.ctx.error(head_mark, parent, f"'{kind}:' must be {what}, got {head!r}")
                return None
            default_name = head if kind == "behaviour" else Path(head).stem
            name = data.get("name", default_name)
            name_mark = value_mark(data, "name") if "name" in data else head_mark
        else:
            name = kind if head is None else head
            name_mark = head_mark
        if not isinstance(name, str) or not name or "/" in name:
            self.ctx.error(name_mark, parent, f"node name must be a non-empty string without '/', got {name!r}")
            return None
        path = f"{parent}/{name}"

        # unknown keys
        structural = {"children"} if kind in COMPOSITE_ATTRS else {"child"} if kind in DECORATOR_ATTRS else {"name", "params"} | ({"remap"} if kind == "subtree" else set())
        attr_specs = COMPOSITE_ATTRS.get(kind) or DECORATOR_ATTRS.get(kind) or ()
        allowed = {kind} | structural | {p.name for p in attr_specs}
        for key in data:
            if key in allowed or (key in ("child", "children") and kind not in LEAF_KINDS):
                continue  # a misplaced child/children is reported by the arity check
            km = key_mark(data, key)
            if key == "name":
                self.ctx.error(km, path, f"{a(kind)} takes its name from '{kind}: NAME', not from 'name:'")
            elif kind == "behaviour" and key not in ALL_KINDS:
                self.ctx.error(km, path, f"unknown key {key!r} on a behaviour node{suggest(str(key), allowed)}; behaviour parameters go under 'params:'")
            else:
                self.ctx.error(km, path, f"unknown attribute {key!r} for {a(kind)}{suggest(str(key), allowed)} (allowed: {', '.join(sorted(allowed - {kind}))})")

        d = Def(kind, name, path, data.mark, head if kind == "behaviour" else kind)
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

    def composite(self, d: Def, data: YMap, depth: int, scope: Scope) -> None:
        children = data.get("children")
        if not isinstance(children, YList) or not children:
            if "child" in data and children is None:
                got = "'child:'; a composite takes 'children:'"
            elif children is None:
                got = "none"
            else:
                got = "an empty list" if isinstance(children, list) else f"{type_name(children)} {children!r:.40}"
            self.ctx.error(value_mark(data, "children") if "children" in data else data.mark, d.path,
                       f"{a(d.kind)} needs 'children:', a list of at least one node (got {got})")
            return
        seen: dict[str, Mark] = {}
        for item, mark in zip(children, children.item_marks):
            child = self.node(item, mark, d.path, depth + 1, scope)
            if child is None:
                continue
            if child.name in seen:
                self.ctx.error(mark, d.path, f"duplicate name '{child.name}' among the children of '{d.path}' (first at line {seen[child.name].line}); give each child a distinct name")
                continue
            seen[child.name] = mark
            d.children.append(child)
        if d.kind == "parallel":
            selected = d.attrs.get("selected", [])
            mark = value_mark(data, "selected") if "selected" in data else data.mark
            if d.attrs.get("policy") == "selected":
                if not selected:
                    self.ctx.error(mark, d.path, "policy 'selected' needs 'selected:', the names of the children that must succeed")
                for s in selected:
                    if s not in seen:
                        self.ctx.error(mark, d.path, f"selected child {s!r} is not a child of '{d.path}'{suggest(str(s), seen)}")
            elif selected:
                self.ctx.error(mark, d.path, f"'selected' is only used with policy 'selected' (policy is {d.attrs.get('policy')!r})")

    def decorator(self, d: Def, data: YMap, depth: int, scope: Scope) -> None:
        child = data.get("child")
        if "child" not in data:
            hint = " (got 'children:'; a decorator has exactly one child)" if "children" in data else ""
            self.ctx.error(data.mark, d.path, f"{a(d.kind)} needs 'child:', exactly one node{hint}")
            return
        mark = value_mark(data, "child")
        if isinstance(child, list):
            self.ctx.error(mark, d.path, f"{a(d.kind)} has exactly one child: 'child:' takes one node, not a list of {len(child)}")
            return
        c = self.node(child, mark, d.path, depth + 1, scope)
        if c is not None:
            d.children.append(c)
        if d.kind in CONDITION_KINDS and "key" in d.attrs:
            d.attrs["key"] = scope.resolve(d.attrs["key"])
        if d.kind in CONDITION_KINDS and "op" in d.attrs:
            self.guard_value(d, data)

    def guard_value(self, d: Def, data: YMap) -> None:
        """The reference value fits the operator: a list for ``in``/``not_in``, a finite number or a string to order
        against, none for ``is_set``/``is_unset``, one for the others."""
        import math

        op, value = d.attrs["op"], d.attrs.get("value")
        mark = value_mark(data, "value") if "value" in data else value_mark(data, "op") if "op" in data else data.mark
        if op in ("is_set", "is_unset"):
            if "value" in data:
                self.ctx.error(mark, d.path, f"op '{op}' takes no 'value' (it would be ignored); remove it")
        elif "value" not in data:
            self.ctx.error(mark, d.path, f"op '{op}' needs 'value:', the reference value the key is compared with")
        elif op in ("in", "not_in") and not isinstance(value, list):
            self.ctx.error(mark, d.path, f"op '{op}' needs 'value:' to be a list of the values the key may {'not ' if op == 'not_in' else ''}equal, "
                                         f"got {type_name(value)} {value!r:.40}")
        elif op in ("<", "<=", ">", ">="):
            number = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (number or isinstance(value, str)):
                self.ctx.error(mark, d.path, f"op '{op}' needs 'value:' to be a number (or a string) to order against, got {type_name(value)} {value!r:.40}")
            elif number and not math.isfinite(value):
                self.ctx.error(mark, d.path, f"op '{op}' needs a finite 'value:', got {value!r}")

    def behaviour(self, d: Def, data: YMap, type_name: str, mark: Mark, scope: Scope) -> None:
        try:
            spec = self.ctx.registry.get(type_name)
        except KeyError as exc:
            self.ctx.error(mark, d.path, str(exc.args[0]))
            return
        d.spec = spec
        given = data.get("params") or YMap()
        if not isinstance(given, YMap):
            self.ctx.error(value_mark(data, "params"), d.path, f"'params' must be a mapping of parameter name to value, got {type(given).__name__}")
            return
        table = spec.all_params
        for name, raw in given.items():
            vmark = value_mark(given, name)
            if name not in table:
                known = ", ".join(table) or "none"
                self.ctx.error(key_mark(given, name), d.path,
                           f"unknown parameter {name!r} for behaviour '{spec.name}'{suggest(str(name), table)} (parameters: {known})")
                continue
            value = subst(self.ctx, raw, vmark, d.path, scope)
            if value is BAD:
                continue
            value, msg = table[name].check(value)
            if msg:
                self.ctx.error(vmark, d.path, f"behaviour '{spec.name}': {msg}")
                continue
            d.params[name] = value
        for name, p in table.items():
            if name not in d.params and name not in given:
                if p.required:
                    self.ctx.error(mark, d.path, f"behaviour '{spec.name}' needs parameter '{name}' ({p.doc or p.type_name})")
                else:
                    d.params[name] = p.default
        self.weights_files(d, spec, given, mark, scope)
        for port in (*spec.reads, *spec.writes):
            key = d.params.pop(port.name, None)
            if key is None:
                continue
            if not key or any(c.isspace() for c in key):
                self.ctx.error(mark, d.path, f"port '{port.name}' must name a blackboard key without spaces, got {key!r}")
                continue
            d.keys[port.name] = scope.resolve(key)
        d.reads = [(d.keys[p.name], p.name, p.optional) for p in spec.reads if p.name in d.keys]
        d.writes = [d.keys[p.name] for p in spec.writes if p.name in d.keys]

    def weights_files(self, d: Def, spec: Any, given: YMap, mark: Mark, scope: Scope) -> None:
        """Resolve and check the weights files a behaviour names (its own parameters, and those of a mapping parameter the
        class declares with ``nested_params``, as GenerateGrasps' planner options): a path written in a tree file is
        relative to that file's folder, a default to the shipped data's (:data:`bt_grasp.shipped.ROOT`); a file that is not the network's is an error at its line."""
        from bt_grasp.shipped import ROOT as SHIPPED
        from bt_grasp.weights import check_weights

        def resolve(value: Any, raw: Any, given_here: bool, p: Param, at: Mark, what: str) -> Any:
            if not isinstance(value, str) or not value:
                return value
            path = Path(value).expanduser()
            if not path.is_absolute():
                path = (scope.base_of(raw) if given_here else SHIPPED) / path
            problem = check_weights(path, p.weights or "")
            if problem:
                self.ctx.error(at, d.path, f"{what}: {problem}" if given_here else f"{what} (its default, {value!r}): {problem}")
            return str(path)

        for name, p in spec.all_params.items():
            if p.weights and name in d.params:
                d.params[name] = resolve(d.params[name], given.get(name), name in given, p, value_mark(given, name) if name in given else mark,
                                         f"behaviour '{spec.name}' parameter '{name}'")
        nested = getattr(spec.cls, "nested_params", None)
        if not callable(nested):
            return
        try:
            tables = nested(d.params)
        except Exception:  # noqa: BLE001  (an unknown planner: the class reports it when it is built)
            return
        for name, params in tables.items():
            value = d.params.get(name)
            if not isinstance(value, dict):
                continue
            raw = given.get(name)
            raw = raw if isinstance(raw, YMap) else YMap()
            value = dict(value)
            for p in params:
                if p.weights:
                    here = p.name in value
                    at = value_mark(raw, p.name) if p.name in raw else value_mark(given, name) if name in given else mark
                    value[p.name] = resolve(value.get(p.name, p.default), raw.get(p.name), here, p, at,
                                            f"behaviour '{spec.name}' {name} '{p.name}'")
            d.params[name] = value

    def subtree(self, d: Def, data: YMap, file: str, mark: Mark, depth: int, scope: Scope) -> None:
        path = (scope.dir / file).resolve()
        display = str(Path(scope.file).parent / file) if not Path(file).is_absolute() else file
        if path in scope.stack:
            chain = " -> ".join(p.name for p in (*scope.stack, path))
            self.ctx.error(mark, d.path, f"subtree include cycle: {chain}")
            return
        if path.is_dir():
            self.ctx.error(mark, d.path, f"subtree '{file}' is a folder, not a tree file (looked at {path})")
            return
        if not path.exists():
            self.ctx.error(mark, d.path, f"subtree file '{file}' not found (looked for {path})")
            return
        sub = read_file(self.ctx, path, display, mark, d.path)
        if sub is None:
            return
        declared = declared_params(self.ctx, sub, display, path.parent, (*scope.stack, path))
        ports = declared_ports(self.ctx, sub)
        given = data.get("params") or YMap()
        if not isinstance(given, YMap):
            self.ctx.error(value_mark(data, "params"), d.path, "'params' of a subtree must be a mapping")
            given = YMap()
        values = {k: subst(self.ctx, v, value_mark(given, k), d.path, scope) for k, v in given.items()}
        params = bind_params(self.ctx, declared, {k: v for k, v in values.items() if v is not BAD}, given, mark, d.path, display)
        remap_data = data.get("remap", YMap()) or YMap()
        remap: dict[str, str] = {}
        if not isinstance(remap_data, dict):
            self.ctx.error(value_mark(data, "remap"), d.path, "'remap' must be a mapping of the subtree's key to this tree's key")
        else:
            for inner, outer in remap_data.items():
                if not isinstance(inner, str) or not isinstance(outer, str) or not inner or not outer:
                    rm = key_mark(remap_data, inner) if isinstance(remap_data, YMap) else mark
                    self.ctx.error(rm, d.path, f"remap entries are key: key strings, got {inner!r}: {outer!r}")
                    continue
                if ports is not None and inner not in ports:
                    rm = key_mark(remap_data, inner) if isinstance(remap_data, YMap) else mark
                    self.ctx.error(rm, d.path, f"'{inner}' is not a port of '{display}'{suggest(inner, ports)} (ports: {', '.join(ports) or 'none'}); "
                                               "only a declared port can be remapped")
                    continue
                remap[inner] = scope.resolve(outer)
        explicit = bool(remap)
        if ports:
            remap = implicit_remap(ports, remap, scope)
            d.inputs = [(remap[p.name], p.name) for p in ports.values() if p.is_input]
        bases = value_bases(declared, {k: scope.base_of(v) for k, v in given.items()}, path.parent)
        inner_scope = Scope(display, path.parent, params, remap, d.path, (*scope.stack, path), bases)
        blackboard_values(self.ctx, sub, inner_scope)
        d.attrs = {"file": file, **({"params": params} if params else {}), **({"remap": dict(remap_data)} if explicit else {})}
        if "root" in sub:
            child = self.node(sub["root"], value_mark(sub, "root"), d.path, depth + 1, inner_scope)
            if child is not None:
                d.children.append(child)
                check_outputs(self.ctx, ports, inner_scope, child, display)
                if ports is None and isinstance(remap_data, YMap):
                    used = used_keys(child) | {inner_scope.resolve(str(k)) for k in (sub.get("blackboard") or {}) if isinstance(k, str)}
                    for inner in remap_data:
                        if isinstance(inner, str) and inner in remap and remap[inner] not in used:
                            self.ctx.error(key_mark(remap_data, inner), d.path,
                                           f"remap of '{inner}': no behaviour, guard or blackboard value of '{display}' uses the key '{inner}', "
                                           "so the remap does nothing (a misspelt key?)")


def used_keys(d: Def) -> set[str]:
    """Every blackboard key the nodes under ``d`` read, write or compare (absolute)."""
    keys = {k for k, _, _ in d.reads} | set(d.writes) | {k for k, _ in d.inputs}
    if d.kind in CONDITION_KINDS and isinstance(d.attrs.get("key"), str):
        keys.add(d.attrs["key"])
    for c in d.children:
        keys |= used_keys(c)
    return keys
