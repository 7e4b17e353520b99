"""Parameters of a tree file: their declaration (``params:``), their binding to the values given, and ``$name`` substitution."""

from __future__ import annotations

from typing import Any

from bt_grasp.tree.loading.model import BAD, Context, Scope, key_mark, value_mark
from bt_grasp.tree.registry import suggest
from bt_grasp.tree.spec import REQUIRED, Param
from bt_grasp.yamlsrc import Mark, YMap

PARAM_TYPES = {"int": int, "float": float, "bool": bool, "str": str, "list": list, "dict": dict, "any": object}
DECLARATION_KEYS = ("type", "default", "doc", "minimum", "maximum", "choices")


def declared_params(ctx: Context, data: YMap, file: str) -> dict[str, Param]:
    """The parameters a file declares under ``params:``."""
    decl = data.get("params")
    if decl is None:
        return {}
    if not isinstance(decl, YMap):
        ctx.error(value_mark(data, "params"), "", "'params' must be a mapping of parameter name to declaration")
        return {}
    out: dict[str, Param] = {}
    for name, spec in decl.items():
        mark = key_mark(decl, name)
        if not isinstance(name, str) or not name.isidentifier():
            ctx.error(mark, "", f"parameter name {name!r} must be an identifier")
            continue
        if isinstance(spec, YMap):
            unknown = [k for k in spec if k not in DECLARATION_KEYS]
            for k in unknown:
                ctx.error(key_mark(spec, k), "", f"unknown key {k!r} in the declaration of parameter '{name}'")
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
                    ctx.error(value_mark(spec, "default"), "", f"default of {msg}")
                    continue
        else:
            param = Param(name, type(spec) if isinstance(spec, (int, float, bool, str)) else object, spec)
        out[name] = param
    return out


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
    """``$name``: the value of the scope's parameter ``name`` (``$$`` escapes a ``$``); any other value as it is."""
    if not (isinstance(value, str) and value.startswith("$")):
        return value
    if value.startswith("$$"):
        return value[1:]
    name = value[1:]
    if name in scope.params:
        return scope.params[name]
    ctx.error(mark, node, f"unknown parameter '{value}'{suggest(name, scope.params)} (parameters of '{scope.file}': {', '.join(scope.params) or 'none'})")
    return BAD
