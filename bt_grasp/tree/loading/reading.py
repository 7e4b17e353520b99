"""Reading tree files: the YAML (with the marks of every key and value) and the file's top-level keys."""

from __future__ import annotations

from pathlib import Path

from bt_grasp.tree.loading.model import Context, key_mark, mark_of, type_name, value_mark
from bt_grasp.tree.registry import suggest
from bt_grasp.yamlsrc import FileErrors, Mark, YMap, load_yaml, read_source

FILE_KEYS = ("name", "description", "scene", "blackboard", "params", "ports", "root")


def read_file(ctx: Context, path: Path, display: str, at: Mark | None, node: str) -> YMap | None:
    """The file's top-level mapping, its top-level keys checked; None (with a diagnostic) when it cannot be used."""
    try:
        text = read_source(path, "tree file", display)
        ctx.files.append(str(path.resolve()))
    except FileErrors as exc:
        for d in exc.diagnostics:  # a file that cannot be read at all is reported where it is included
            where = at if at is not None and d.line == 0 else Mark(d.file, d.line, d.column)
            ctx.error(where, node if d.line == 0 else "", d.message)
        return None
    try:
        data = load_yaml(text, display)
    except FileErrors as exc:
        ctx.diags.extend(exc.diagnostics)
        return None
    top = Mark(display, 1, 1)
    if data is None:
        ctx.error(top, "", "empty file: a tree file is a mapping with a 'root' node")
        return None
    if not isinstance(data, YMap):
        ctx.error(mark_of(data, top), "", f"a tree file is a mapping with a 'root' node, not a {type_name(data)}")
        return None
    for key in data:
        if key not in FILE_KEYS:
            ctx.error(key_mark(data, key), "", f"unknown top-level key {key!r}{suggest(str(key), FILE_KEYS)}; expected {', '.join(FILE_KEYS)}")
    for key in ("name", "description", "scene"):
        if key in data and not isinstance(data[key], str):
            ctx.error(value_mark(data, key), "", f"'{key}' must be a string")
    if "root" not in data:
        ctx.error(data.mark, "", "missing 'root': a tree file needs one root node")
    return data


def parse_quietly(ctx: Context, path: Path) -> YMap | None:
    """The file's top-level mapping, or None when it cannot be read or parsed, reporting nothing (the walk reports it when it gets there)."""
    path = path.resolve()
    if path not in ctx.parsed:
        try:
            data = load_yaml(read_source(path, "tree file"), str(path))
        except FileErrors:
            data = None
        ctx.parsed[path] = data if isinstance(data, YMap) else None
    return ctx.parsed[path]
