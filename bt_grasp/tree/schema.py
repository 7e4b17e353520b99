"""The registry as data: each behaviour and planner as JSON, and a JSON Schema of the tree format generated from it.

:func:`registry_json` is what ``bt-grasp behaviours --json`` prints;
:func:`tree_schema` is what ``bt-grasp behaviours --schema`` writes, for an
editor to complete and check tree files (VS Code's YAML extension reads it from
a first line ``# yaml-language-server: $schema=tree.schema.json``).

The schema describes the format that :mod:`bt_grasp.tree.loading` reads
(docs/trees.md): the seven top-level keys; parameter declarations (a mapping of
``type``/``default``/``doc``/``minimum``/``maximum``/``choices``, or a bare
default); port declarations; each node kind with its attributes, closed
(an unknown key is an error, as the loader says); ``behaviour:`` nodes with
``params`` constrained per behaviour (types, ranges, choices, required ones,
no unknown ones); subtree includes; and a ``$name`` substitution wherever the
loader substitutes one (a value of a parameter, an attribute, a blackboard
value, inside lists and mappings).  What only the loader can check (the data
flow, the files a tree names, the parameters an included file declares, guards
whose value does not suit their operator) stays the loader's: a file the schema
accepts may still be refused by ``bt-grasp validate``, never the other way round
for the shipped trees.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from bt_grasp.tree.loading.kinds import COMPOSITE_ATTRS, DECORATOR_ATTRS
from bt_grasp.tree.loading.params import PARAM_TYPES
from bt_grasp.tree.loading.ports import DIRECTIONS
from bt_grasp.tree.registry import Registry, planner_plugin
from bt_grasp.tree.spec import Param, Port

#: The JSON Schema dialect of :func:`tree_schema` (the one editors' YAML support reads best).
DIALECT = "http://json-schema.org/draft-07/schema#"
#: ``$name``: the value of the file's parameter ``name`` (``$$`` escapes a ``$``, so ``$$x`` is the string ``$x``).
SUBSTITUTION = r"^\$[A-Za-z_][A-Za-z0-9_]*$"
_JSON_TYPES = {int: "integer", float: "number", bool: "boolean", str: "string", list: "array", dict: "object"}
_NODE = {"$ref": "#/definitions/node"}
_SUB = {"$ref": "#/definitions/substitution"}


def _plain(value: Any) -> Any:
    """``value`` as JSON holds it (tuples as lists)."""
    if isinstance(value, (tuple, list)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


# ------------------------------------------------------------------ the registry as JSON

def param_json(p: Param) -> dict[str, Any]:
    """One parameter: name, type, whether required, default, doc, range, choices, the network of a weights file."""
    out: dict[str, Any] = {"name": p.name, "type": p.type_name, "required": p.required}
    if not p.required:
        out["default"] = _plain(p.default)
    out["doc"] = p.doc
    for key in ("minimum", "maximum", "choices", "weights"):
        if getattr(p, key) is not None:
            out[key] = _plain(getattr(p, key))
    return out


def port_json(port: Port) -> dict[str, Any]:
    """One port: its parameter name, its default key (None: the tree must name one), doc, and whether a read is optional."""
    return {"name": port.name, "key": port.default, "doc": port.doc, "optional": port.optional}


def registry_json(registry: Registry, planners: Iterable[Any] = ()) -> dict[str, Any]:
    """Every behaviour of ``registry`` and every planner (:class:`bt_grasp.planning.PlannerSpec`) as plain JSON data.

    A behaviour: ``name``, ``doc`` (its first line), ``module`` and ``class`` it is defined by, ``plugin`` (the plugin that
    registered it, or null), ``params``, ``reads`` and ``writes``.  A planner: ``name``, ``doc``, ``module``, ``plugin``,
    ``params`` (its options), ``needs`` (the observation's fields it reads) and ``budget`` (the option ``scale`` multiplies).
    """
    behaviours = [{
        "name": spec.name, "doc": spec.doc, "module": spec.cls.__module__, "class": spec.cls.__qualname__,
        "plugin": registry.plugin_of(spec.name),
        "params": [param_json(p) for p in spec.params],
        "reads": [port_json(r) for r in spec.reads],
        "writes": [{k: v for k, v in port_json(w).items() if k != "optional"} for w in spec.writes],
    } for spec in registry]
    listed = []
    for spec in planners:
        factory = spec.factory
        module = factory.partition(":")[0] if isinstance(factory, str) else getattr(factory, "__module__", None)
        listed.append({"name": spec.name, "doc": spec.doc, "module": module, "plugin": planner_plugin(spec.name),
                       "params": [param_json(p) for p in spec.params], "needs": list(spec.needs), "budget": spec.budget})
    return {"behaviours": behaviours, "planners": listed}


# ------------------------------------------------------------------ the JSON Schema of tree files

def value_schema(p: Param) -> dict[str, Any]:
    """What a tree file may write for ``p``: a value of its type, range and choices, or a ``$name`` substitution (also as an
    item of a list or an entry of a mapping, where the loader substitutes too)."""
    schema: dict[str, Any] = {}
    if p.doc:
        schema["description"] = p.doc
    json_type = _JSON_TYPES.get(p.type)
    own: dict[str, Any] = {"type": json_type} if json_type else {}
    if p.choices is not None and p.type is list:  # a list parameter with choices takes a list of them
        own["items"] = {"anyOf": [{"enum": _plain(p.choices)}, _SUB]}
    elif p.choices is not None:
        own["enum"] = _plain(p.choices)
    for bound in ("minimum", "maximum"):
        if getattr(p, bound) is not None:
            own[bound] = getattr(p, bound)
    if not p.required:
        schema["default"] = _plain(p.default)
    if not own:  # any value
        return schema
    schema["anyOf"] = [own, _SUB]
    return schema


def _params_schema(params: Sequence[Param], what: str) -> dict[str, Any]:
    required = [p.name for p in params if p.required]
    schema: dict[str, Any] = {
        "type": "object" if required else ["object", "null"], "description": what,
        "properties": {p.name: value_schema(p) for p in params}, "additionalProperties": False,
    }
    if required:
        schema["required"] = required
    return schema


def _behaviour_params(registry: Registry) -> list[dict[str, Any]]:
    """For each registered behaviour: when ``behaviour:`` names it, ``params`` is its table, and a required one makes ``params`` required."""
    out = []
    for spec in registry:
        table = list(spec.all_params.values())
        then: dict[str, Any] = {"properties": {"params": _params_schema(table, f"parameters and ports of {spec.name}")}}
        if any(p.required for p in table):
            then["required"] = ["params"]
        out.append({"if": {"properties": {"behaviour": {"const": spec.name}}, "required": ["behaviour"]}, "then": then})
    return out


def _node_name(kind: str) -> dict[str, Any]:
    return {"description": f"the node's name (null: '{kind}')", "anyOf": [{"type": "string", "pattern": "^[^/]+$"}, {"type": "null"}]}


def _kind_schemas(registry: Registry) -> dict[str, dict[str, Any]]:
    """One closed schema per node kind."""
    kinds: dict[str, dict[str, Any]] = {}
    for kind, attrs in COMPOSITE_ATTRS.items():
        kinds[kind] = {
            "type": "object", "required": [kind, "children"], "additionalProperties": False,
            "properties": {kind: _node_name(kind), "children": {"type": "array", "minItems": 1, "items": _NODE},
                           **{p.name: value_schema(p) for p in attrs}},
        }
    for kind, attrs in DECORATOR_ATTRS.items():
        kinds[kind] = {
            "type": "object", "required": [kind, "child", *(p.name for p in attrs if p.required)], "additionalProperties": False,
            "properties": {kind: _node_name(kind), "child": _NODE, **{p.name: value_schema(p) for p in attrs}},
        }
    names = registry.names()
    kinds["behaviour"] = {
        "type": "object", "required": ["behaviour"], "additionalProperties": False,
        "properties": {
            "behaviour": {"description": "a registered behaviour ('bt-grasp behaviours' lists them)", "enum": names},
            "name": {"description": "the node's name (default: the behaviour's)", "type": "string", "pattern": "^[^/]+$"},
            "params": {"type": ["object", "null"], "description": "the behaviour's parameters and ports"},
        },
        "allOf": _behaviour_params(registry),
    }
    kinds["subtree"] = {
        "type": "object", "required": ["subtree"], "additionalProperties": False,
        "properties": {
            "subtree": {"description": "the path of a tree file, relative to this file", "type": "string", "minLength": 1},
            "name": {"description": "the node's name (default: the file's stem)", "type": "string", "pattern": "^[^/]+$"},
            "params": {"description": "values of the parameters the included file declares", "type": ["object", "null"]},
            "remap": {"description": "the included file's port (key) to this tree's key", "type": ["object", "null"],
                      "additionalProperties": {"type": "string", "minLength": 1}},
        },
    }
    return kinds


def _node(kinds: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """A node: a mapping with a kind key; the kind it has picks its schema (each closed, so a second kind key is refused),
    so that an editor says what is wrong where it is, and completes the kind keys."""
    return {
        "description": "one node: a composite, a decorator, a behaviour or a subtree",
        "type": "object",
        "properties": {kind: {"description": f"a {kind} node"} for kind in kinds},
        "anyOf": [{"required": [kind]} for kind in kinds],
        "allOf": [{"if": {"required": [kind]}, "then": {"$ref": f"#/definitions/{kind}"}} for kind in kinds],
    }


def _declaration() -> dict[str, Any]:
    """A parameter's declaration under ``params:``: a mapping of its keys, or a bare default value."""
    declared = {
        "type": "object", "additionalProperties": False,
        "properties": {
            "type": {"enum": list(PARAM_TYPES)}, "default": {}, "doc": {"type": "string"},
            "minimum": {"type": "number"}, "maximum": {"type": "number"}, "choices": {"type": "array"},
        },
    }
    return {"description": "a declaration {type, default, doc, minimum, maximum, choices} (without type and default: taken from where "
                           "$name is used), or the default value itself",
            "anyOf": [declared, {"not": {"type": "object"}}]}


def tree_schema(registry: Registry, scenes: Sequence[str] = ()) -> dict[str, Any]:
    """The JSON Schema (draft 7) of a tree file whose behaviours are ``registry``'s.

    Args:
        registry: the behaviours ``behaviour:`` may name, with their parameters.
        scenes: the packaged scenes, offered for ``scene:`` (a scene file's path is allowed too).
    """
    kinds = _kind_schemas(registry)
    top = {
        "name": {"type": "string", "description": "the tree's name (default: the file's stem)"},
        "description": {"type": "string"},
        "scene": {"description": "the simulated scene the tree is written for: a packaged one or a scene file (relative to this file)",
                  "anyOf": [{"enum": list(scenes)}, {"type": "string", "minLength": 1}] if scenes else [{"type": "string", "minLength": 1}]},
        "params": {"type": ["object", "null"], "description": "parameters of this file, used as $name",
                   "propertyNames": {"pattern": "^[A-Za-z_][A-Za-z0-9_]*$"}, "additionalProperties": {"$ref": "#/definitions/declaration"}},
        "ports": {"type": ["object", "null"], "description": "the keys this file takes from and gives to a tree that includes it",
                  "propertyNames": {"pattern": r"^[^/\s][^\s]*$"}, "additionalProperties": {"$ref": "#/definitions/port"}},
        "blackboard": {"type": ["object", "null"], "description": "initial values (keys relative to this file)",
                       "propertyNames": {"minLength": 1}},
        "root": _NODE,
    }
    return {
        "$schema": DIALECT,
        "title": "bt-grasp tree file",
        "description": "A behaviour tree of bt-grasp (docs/trees.md), with the behaviours of the registry it was generated from.",
        "type": "object", "required": ["root"], "additionalProperties": False, "properties": top,
        "definitions": {
            "substitution": {"type": "string", "pattern": SUBSTITUTION, "description": "$name: the value of this file's parameter 'name'"},
            "declaration": _declaration(),
            "port": {"type": "object", "required": ["direction"], "additionalProperties": False,
                     "properties": {"direction": {"enum": list(DIRECTIONS)}, "type": {"type": "string"}, "doc": {"type": "string"}}},
            "node": _node(kinds),
            **kinds,
        },
    }
