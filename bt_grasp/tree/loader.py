"""Load a YAML task tree into a py_trees tree, validating everything first.

The file format is documented in ``docs/trees.md``.  Loading has two phases
(their pieces, one concern a module, are in :mod:`bt_grasp.tree.loading`):

1. *Parse and validate* the file and every subtree it includes into plain
   node definitions, collecting every problem as a located
   :class:`~bt_grasp.tree.errors.Diagnostic`: YAML syntax, unknown keys and
   node kinds, arity, parameter types and ranges, unknown behaviours (with a
   did-you-mean), duplicate sibling names, subtree include cycles, parameter
   declarations (those without type and default inherit them), subtree ports
   (remapped implicitly by name; input ports written before the include,
   output ports written inside), and the static data flow of blackboard keys.
2. If nothing is wrong, *build* the py_trees nodes.  Otherwise raise one
   :class:`~bt_grasp.tree.errors.TreeError` listing all problems.

No key of a tree file imports a module or evaluates an expression: behaviours
come from the :class:`~bt_grasp.tree.registry.Registry` the caller passes,
guards compare data, and subtree parameters are substituted as values
(a string ``$name`` is replaced by the parameter ``name``; ``$$`` escapes).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import py_trees

from bt_grasp.tree.errors import Diagnostic, TreeError
from bt_grasp.tree.loading.building import build
from bt_grasp.tree.loading.dataflow import check_data_flow
from bt_grasp.tree.loading.model import Context, LoadedTree, NodeInfo, Scope, value_mark
from bt_grasp.tree.loading.kinds import (  # noqa: F401  (the node kinds and their attributes, importable from here as before)
    ALL_KINDS, COMPOSITE_ATTRS, DECORATOR_ATTRS, DEFAULT_MEMORY, LEAF_KINDS, MAX_TREE_NODES,
)
from bt_grasp.tree.loading.nodes import NodeReader
from bt_grasp.tree.loading.params import bind_params, blackboard_values, declared_params, value_bases
from bt_grasp.tree.loading.ports import check_outputs, declared_ports
from bt_grasp.tree.loading.reading import FILE_KEYS, read_file  # noqa: F401
from bt_grasp.tree.registry import Registry
from bt_grasp.yamlsrc import Mark, YMap

__all__ = ["LoadedTree", "NodeInfo", "load_tree"]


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
            The file's input ports (``ports:``) count as written before the
            tree starts (a subtree validates on its own); give their values
            with ``blackboard`` to run it.
        blackboard: initial blackboard values that override the file's, by key
            (relative keys are taken at the root, ``target`` is ``/target``).

    Returns:
        The built tree.

    Raises:
        TreeError: with every problem found in the file and its subtrees.
    """
    path = Path(path)
    display = str(path)
    ctx = Context(registry)
    data = read_file(ctx, path, display, None, "")
    if data is None or "root" not in data:
        raise TreeError(ctx.diags)
    declared = declared_params(ctx, data, display, path.resolve().parent, (path.resolve(),))
    bound = bind_params(ctx, declared, params or {}, YMap(), Mark(display, 1, 1), "", display)
    bases = value_bases(declared, {name: Path.cwd() for name in params or {}}, path.resolve().parent)  # the command line's: the working folder's
    scope = Scope(display, path.resolve().parent, bound, {}, "", (path.resolve(),), bases)
    ports = declared_ports(ctx, data)
    ctx.inputs = {scope.resolve(p.name) for p in (ports or {}).values() if p.is_input}  # loaded on its own: given from outside
    blackboard_values(ctx, data, scope)
    for key, value in (blackboard or {}).items():
        ctx.initial[scope.resolve(key)] = value
    scene = data.get("scene")
    check = getattr(registry, "scene_check", None)
    if isinstance(scene, str) and check is not None:  # the scene it is written for: known, or a file that loads
        scene, problems = check(scene, path.resolve().parent)
        for problem in problems:
            ctx.error(value_mark(data, "scene"), "", problem)
    root = NodeReader(ctx).node(data["root"], value_mark(data, "root"), "", 0, scope)
    check_outputs(ctx, ports, scope, root, display)
    if root is not None and not ctx.diags:
        check_data_flow(ctx, root)
    if ctx.diags or root is None:
        raise TreeError(ctx.diags or [Diagnostic(display, 1, 1, "", "no root node")])
    nodes: list[NodeInfo] = []
    objects: list[py_trees.behaviour.Behaviour] = []
    built = build(ctx, root, 0, nodes, objects)
    if built is None or ctx.diags:
        raise TreeError(ctx.diags)
    name = data.get("name", path.stem)
    return LoadedTree(name, data.get("description", ""), display, built, nodes, objects, ctx.initial, scene,
                      tuple(dict.fromkeys(ctx.files)))
