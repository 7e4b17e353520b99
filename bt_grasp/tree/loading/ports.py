"""Ports of a tree file: the blackboard keys it takes from and gives to the tree that includes it.

A file declares them under ``ports:``, each with its direction (``in``: the
includer must have written it before; ``out``: a behaviour of the file writes
it; ``inout``: both), a type name and a doc::

    ports:
      frame: {direction: in, type: Frame, doc: "the RGB-D frame"}
      grasp: {direction: out, type: PlannedGrasp, doc: "the chosen grasp"}

When a file is included, each port is remapped to the includer's key of the
same name unless the include's ``remap:`` names it; every other key of the
file stays private to it (``/<include path>/<key>``).  When a file is loaded
on its own, its input ports count as given for the data-flow check.
"""

from __future__ import annotations

from dataclasses import dataclass

from bt_grasp.tree.loading.model import Context, Def, Scope, key_mark, value_mark
from bt_grasp.tree.registry import suggest
from bt_grasp.yamlsrc import Mark, YMap

DIRECTIONS = ("in", "out", "inout")
PORT_KEYS = ("direction", "type", "doc")


@dataclass(frozen=True)
class PortDecl:
    """One declared port of a tree file."""

    name: str
    direction: str
    type: str
    doc: str
    mark: Mark

    @property
    def is_input(self) -> bool:
        return self.direction in ("in", "inout")

    @property
    def is_output(self) -> bool:
        return self.direction in ("out", "inout")


def declared_ports(ctx: Context, data: YMap) -> dict[str, PortDecl] | None:
    """The ports a file declares under ``ports:`` (None when it has no ``ports:`` key)."""
    if "ports" not in data:
        return None
    decl = data["ports"]
    if decl is None:
        return {}
    if not isinstance(decl, YMap):
        ctx.error(value_mark(data, "ports"), "", "'ports' must be a mapping of key name to {direction, type, doc}")
        return {}
    out: dict[str, PortDecl] = {}
    for name, spec in decl.items():
        mark = key_mark(decl, name)
        if not isinstance(name, str) or not name or name.startswith("/") or any(c.isspace() for c in name):
            ctx.error(mark, "", f"port name {name!r} must be a blackboard key of the file: not empty, no spaces, not absolute ('/...')")
            continue
        if not isinstance(spec, YMap):
            ctx.error(value_mark(decl, name), "", f"port '{name}' is declared as {{direction: in|out|inout, type: TYPE, doc: TEXT}}, got {spec!r:.40}")
            continue
        for k in spec:
            if k not in PORT_KEYS:
                ctx.error(key_mark(spec, k), "", f"unknown key {k!r} in the declaration of port '{name}'{suggest(str(k), PORT_KEYS)} (keys: {', '.join(PORT_KEYS)})")
        direction = spec.get("direction")
        if direction not in DIRECTIONS:
            where = value_mark(spec, "direction") if "direction" in spec else spec.mark
            got = f"got {direction!r}" if "direction" in spec else "it has none"
            ctx.error(where, "", f"port '{name}' needs 'direction:', one of {', '.join(DIRECTIONS)} ({got})")
            continue
        bad = [k for k in ("type", "doc") if k in spec and not isinstance(spec[k], str)]
        for k in bad:
            ctx.error(value_mark(spec, k), "", f"port '{name}': '{k}' must be a string")
        if bad:
            continue
        out[name] = PortDecl(name, direction, str(spec.get("type", "any")), str(spec.get("doc", "")), mark)
    return out


def implicit_remap(ports: dict[str, PortDecl], explicit: dict[str, str], outer: Scope) -> dict[str, str]:
    """The include's remap: its explicit entries, and each other port to the includer's key of the same name."""
    return {**{p: outer.resolve(p) for p in ports}, **explicit}


def check_outputs(ctx: Context, ports: dict[str, PortDecl] | None, scope: Scope, root: Def | None, file: str) -> None:
    """Every output port of a file is written by one of its behaviours."""
    if not ports or root is None:
        return
    written: set[str] = set()

    def collect(d: Def) -> None:
        written.update(d.writes)
        for c in d.children:
            collect(c)

    collect(root)
    for port in ports.values():
        key = scope.resolve(port.name)
        if port.is_output and key not in written:
            ctx.error(port.mark, "", f"output port '{port.name}' of '{file}' is written by none of its behaviours")
