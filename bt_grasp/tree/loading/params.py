"""Parameters of a tree file: their declaration (``params:``), their binding to the values given, and ``$name`` substitution."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from bt_grasp.tree.loading.model import BAD, Context, Scope, key_mark, value_mark
from bt_grasp.tree.registry import suggest
from bt_grasp.tree.spec import REQUIRED, Param
from bt_grasp.yamlsrc import Mark, YMap

PARAM_TYPES = {"int": int, "float": float, "bool": bool, "str": str, "list": list, "dict": dict, "any": object}
DECLARATION_KEYS = ("type", "default", "doc", "minimum", "maximum", "choices")


def declared_params(ctx: Context, data: YMap, file: str, folder: Path, stack: tuple[Path, ...] = ()) -> dict[str, Param]:
    """The parameters a file declares under ``params:``.

    A declaration with neither ``type`` nor ``default`` (``samples: {}``,
    ``samples: {doc: ...}``) inherits them, with the range, choices and doc,
    from the behaviour, subtree or node attribute it is substituted into
    (``$samples``); keys it gives itself override those.

    Args:
        folder: the file's directory (its subtree includes are relative to it).
        stack: the files including it, itself last (to stop at an include cycle).
    """
    decl = data.get("params")
    if decl is None:
        return {}
    if not isinstance(decl, YMap):
        ctx.error(value_mark(data, "params"), "", "'params' must be a mapping of parameter name to declaration")
        return {}
    out: dict[str, Param] = {}
    inheriting = [name for name, spec in decl.items() if isinstance(spec, YMap) and "type" not in spec and "default" not in spec]
    uses = substitutions(ctx, data.get("root"), set(inheriting), folder, stack) if inheriting else {}
    for name, spec in decl.items():
        mark = key_mark(decl, name)
        if not isinstance(name, str) or not name.isidentifier():
            ctx.error(mark, "", f"parameter name {name!r} must be an identifier")
            continue
        if isinstance(spec, YMap):
            unknown = [k for k in spec if k not in DECLARATION_KEYS]
            for k in unknown:
                ctx.error(key_mark(spec, k), "", f"unknown key {k!r} in the declaration of parameter '{name}'")
            if name in inheriting:
                param = inherited(ctx, name, spec, uses.get(name, []), mark)
                if param is None:  # reported: declared as taking anything, its uses substitute nothing and report nothing more
                    out[name] = Param(name, object, BAD)
                    continue
            else:
                tname = spec.get("type", "any")
                if tname not in PARAM_TYPES:
                    ctx.error(value_mark(spec, "type"), "", f"parameter '{name}': unknown type {tname!r}{suggest(str(tname), PARAM_TYPES)}")
                    continue
                choices = spec.get("choices")
                param = Param(name, PARAM_TYPES[tname], spec.get("default", REQUIRED), str(spec.get("doc", "")),
                              spec.get("minimum"), spec.get("maximum"), tuple(choices) if isinstance(choices, list) else None)
            if not param.required:
                _, msg = param.check(param.default)
                if msg:
                    ctx.error(value_mark(spec, "default") if "default" in spec else mark, "", f"default of {msg}")
                    continue
        else:
            param = Param(name, type(spec) if isinstance(spec, (int, float, bool, str)) else object, spec)
        out[name] = param
    return out


def _reference(value: Any) -> str | None:
    """``name`` for a ``$name`` value (not ``$$...``), else None."""
    if isinstance(value, str) and value.startswith("$") and not value.startswith("$$"):
        return value[1:]
    return None


def substitutions(ctx: Context, node: Any, names: set[str], folder: Path, stack: tuple[Path, ...]) -> dict[str, list[tuple[Param, str]]]:
    """Where each of ``names`` is substituted in a file's nodes: the declaration of the parameter or attribute it is
    substituted into, and a few words naming it.  Looks ahead without reporting anything (the walk reports)."""
    from bt_grasp.tree.loading.kinds import ALL_KINDS, COMPOSITE_ATTRS, DECORATOR_ATTRS
    from bt_grasp.tree.loading.reading import parse_quietly

    found: dict[str, list[tuple[Param, str]]] = {}

    def use(value: Any, target: Param | None, where: str) -> None:
        name = _reference(value)
        if name in names and target is not None:
            found.setdefault(name, []).append((target, where))

    def visit(n: Any) -> None:
        if isinstance(n, list):
            for item in n:
                visit(item)
            return
        if not isinstance(n, YMap):
            return
        kinds = [k for k in n if k in ALL_KINDS]
        if len(kinds) != 1:
            return
        kind, head = kinds[0], n[kinds[0]]
        given = n.get("params")
        given = given if isinstance(given, YMap) else YMap()
        if kind == "behaviour":
            try:
                spec = ctx.registry.get(head)
            except (KeyError, TypeError):
                spec = None
            for key, value in given.items():
                if spec is not None:
                    use(value, spec.all_params.get(key), f"parameter '{key}' of behaviour {spec.name}")
        elif kind == "subtree":
            if isinstance(head, str) and head:
                path = (folder / head).resolve()
                sub = parse_quietly(ctx, path) if path not in stack and path.is_file() else None
                if sub is not None:
                    declared = declared_params(ctx.quiet(), sub, head, path.parent, (*stack, path))
                    for key, value in given.items():
                        use(value, declared.get(key), f"parameter '{key}' of subtree {head}")
        else:
            for p in COMPOSITE_ATTRS.get(kind) or DECORATOR_ATTRS.get(kind) or ():
                if p.name in n:
                    use(n[p.name], p, f"attribute '{p.name}' of {kind} '{head}'")
        visit(n.get("child"))
        visit(n.get("children"))

    visit(node)
    return found


def _brief(p: Param) -> str:
    return f"{p.type_name}, {'required' if p.required else f'default {p.default!r}'}"


def inherited(ctx: Context, name: str, spec: YMap, uses: list[tuple[Param, str]], mark: Mark) -> Param | None:
    """The declaration a parameter without type and default takes from where it is substituted (None, reported, when it cannot)."""
    if not uses:
        ctx.error(mark, "", f"parameter '{name}' declares neither 'type' nor 'default', and is substituted ('${name}') into no behaviour "
                            "parameter, subtree parameter or node attribute to take them from; declare them")
        return None
    first, where = uses[0]
    for other, other_where in uses[1:]:
        if other.type is not first.type or (other.required, None if other.required else other.default) != (first.required, None if first.required else first.default):
            ctx.error(mark, "", f"parameter '{name}' declares neither 'type' nor 'default', and the parameters it is substituted into differ: "
                                f"{where} ({_brief(first)}) and {other_where} ({_brief(other)}); declare them")
            return None
    minimums = [p.minimum for p, _ in uses if p.minimum is not None]
    maximums = [p.maximum for p, _ in uses if p.maximum is not None]
    choices = next((p.choices for p, _ in uses if p.choices is not None), None)
    given = spec.get("choices")
    return Param(name, first.type, first.default, str(spec.get("doc", first.doc)),
                 spec.get("minimum", max(minimums) if minimums else None), spec.get("maximum", min(maximums) if maximums else None),
                 tuple(given) if isinstance(given, list) else choices, weights=first.weights)


def value_bases(declared: dict[str, Param], given: dict[str, Path], folder: Path) -> dict[str, Path]:
    """The folder each parameter's value is relative to as a path: ``given``'s for the values given; for a default, the
    shipped data's (:data:`bt_grasp.shipped.ROOT`) when it is a behaviour's (an inherited weights file), else the declaring file's ``folder``."""
    from bt_grasp.shipped import ROOT as SHIPPED

    return {name: given.get(name, SHIPPED if p.weights else folder) for name, p in declared.items()}


def bind_params(ctx: Context, declared: dict[str, Param], given: dict[str, Any], marks: YMap, mark: Mark, node: str, file: str) -> dict[str, Any]:
    """Check the values given for a file's declared parameters; fill in defaults."""
    values: dict[str, Any] = {}
    for name, value in given.items():
        vmark = marks.value_marks.get(name, mark)
        if name not in declared:
            ctx.error(vmark, node, f"'{file}' has no parameter {name!r}{suggest(str(name), declared)} (declared: {', '.join(declared) or 'none'})")
            continue
        value, msg = declared[name].check(value)
        if msg:
            ctx.error(vmark, node, msg)
            values[name] = BAD  # reported: its uses are not reported again
            continue
        values[name] = value
    for name, p in declared.items():
        if name not in values and name not in marks and name not in given:
            if p.required:
                ctx.error(mark, node, f"missing required parameter '{name}' of '{file}'")
            else:
                values[name] = p.default
    return values


def subst(ctx: Context, value: Any, mark: Mark, node: str, scope: Scope) -> Any:
    """``$name``: the value of the scope's parameter ``name`` (``$$`` escapes a ``$``), also inside lists and mappings
    (``options: {samples: $samples}``); any other value as it is."""
    if isinstance(value, dict):
        items = {k: subst(ctx, v, getattr(value, "value_marks", {}).get(k, mark), node, scope) for k, v in value.items()}
        return BAD if any(v is BAD for v in items.values()) else items
    if isinstance(value, list):
        seq = [subst(ctx, v, mark, node, scope) for v in value]
        return BAD if any(v is BAD for v in seq) else seq
    if not (isinstance(value, str) and value.startswith("$")):
        return value
    if value.startswith("$$"):
        return value[1:]
    name = value[1:]
    if name in scope.params:
        return scope.params[name]
    ctx.error(mark, node, f"unknown parameter '{value}'{suggest(name, scope.params)} (parameters of '{scope.file}': {', '.join(scope.params) or 'none'})")
    return BAD


def blackboard_values(ctx: Context, data: YMap, scope: Scope) -> None:
    """The file's ``blackboard:`` initial values, by absolute key, into ``ctx.initial``."""
    bb = data.get("blackboard")
    if bb is None:
        return
    if not isinstance(bb, YMap):
        ctx.error(value_mark(data, "blackboard"), "", "'blackboard' must be a mapping of key to initial value")
        return
    for key, value in bb.items():
        if not isinstance(key, str) or not key:
            ctx.error(key_mark(bb, key), "", f"blackboard key {key!r} must be a non-empty string")
            continue
        ctx.initial[scope.resolve(key)] = subst(ctx, value, value_mark(bb, key), "", scope)
