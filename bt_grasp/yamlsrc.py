"""Safe YAML loading that remembers where every mapping, key and item came from.

Tree files, scene files and scenario files are all read through
:func:`load_yaml`, and all report problems as :class:`Diagnostic` s.  The loader builds plain Python data (``dict``, ``list``, scalars) from
:class:`yaml.SafeLoader`, except that mappings are :class:`YMap` and sequences
:class:`YList`, which carry the :class:`Mark` of themselves, of each key and of
each value, so that a loader can report ``FILE:LINE:COL`` for any
problem.  Only YAML's standard tags are accepted (no Python objects), duplicate
keys are reported rather than silently overwritten, and aliases are bounded so
that an "alias bomb" cannot exhaust memory.

Files are read through :func:`read_source`, the one place that turns a path
into text: a missing path, a folder, a device or pipe (``/dev/zero``), a file
larger than :data:`MAX_FILE_BYTES` (refused before it is read), one that is not
UTF-8, or one holding control characters (NUL, BEL ...) is a located
:class:`Diagnostic`, never an exception of the operating system or the YAML
reader.
"""

from __future__ import annotations

import math
import re
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml


@dataclass(frozen=True, order=True)
class Diagnostic:
    """One located problem in a data file (a tree, a scene, a scenario).

    Attributes:
        file: the path of the file, as given to the loader.
        line: 1-based line number (0 when the problem has no location).
        column: 1-based column number (0 when unknown).
        node: where in the document: a tree node's path (``/root/child``) or
            a key path (``placement.lo``); ``""`` when not inside one.
        message: what is wrong, in words a person can act on.
    """

    file: str
    line: int
    column: int
    node: str
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}:{self.column}"
        return f"{where}: {self.node}: {self.message}" if self.node else f"{where}: {self.message}"


class FileErrors(ValueError):
    """A data file is malformed; every problem found is listed, located."""

    def __init__(self, diagnostics: list[Diagnostic]):
        if not diagnostics:
            raise ValueError(f"{type(self).__name__} needs at least one diagnostic")
        self.diagnostics = sorted(set(diagnostics))
        super().__init__("\n".join(str(d) for d in self.diagnostics))


@dataclass(frozen=True)
class Mark:
    """A 1-based position in a source file."""

    file: str
    line: int
    column: int


_NOWHERE = Mark("<none>", 0, 0)


class YMap(dict):  # type: ignore[type-arg]
    """A mapping that knows where it, its keys and its values stand in the file."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.mark: Mark = _NOWHERE
        self.key_marks: dict[Any, Mark] = {}
        self.value_marks: dict[Any, Mark] = {}


class YList(list):  # type: ignore[type-arg]
    """A sequence that knows where it and each of its items stand in the file."""

    def __init__(self, *args: Any):
        super().__init__(*args)
        self.mark: Mark = _NOWHERE
        self.item_marks: list[Mark] = []


def _mark(loader: "_LocatingLoader", node: yaml.Node) -> Mark:
    m = node.start_mark
    return Mark(loader.file, m.line + 1, m.column + 1)


class _LocatingLoader(yaml.SafeLoader):
    file: str = "<string>"
    duplicates: list[Diagnostic]


def _construct_map(loader: _LocatingLoader, node: yaml.MappingNode) -> YMap:
    loader.flatten_mapping(node)
    out = YMap()
    out.mark = _mark(loader, node)
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise yaml.constructor.ConstructorError(
                None, None, "found an unhashable mapping key", key_node.start_mark
            ) from None
        if key in out:
            km = _mark(loader, key_node)
            loader.duplicates.append(
                Diagnostic(loader.file, km.line, km.column, "", f"duplicate key {key!r} in a mapping")
            )
        out[key] = loader.construct_object(value_node, deep=True)
        out.key_marks[key] = _mark(loader, key_node)
        out.value_marks[key] = _mark(loader, value_node)
    return out


def _construct_seq(loader: _LocatingLoader, node: yaml.SequenceNode) -> YList:
    out = YList(loader.construct_object(child, deep=True) for child in node.value)
    out.mark = _mark(loader, node)
    out.item_marks = [_mark(loader, child) for child in node.value]
    return out


_LocatingLoader.add_constructor("tag:yaml.org,2002:map", _construct_map)
_LocatingLoader.add_constructor("tag:yaml.org,2002:seq", _construct_seq)

#: Upper bound on YAML nodes in one document (aliases counted every time they are used).
MAX_NODES = 100_000
#: Upper bound on the nesting of one document (mappings and lists inside each other).
MAX_DEPTH = 200
#: Upper bound on the size of a data file (a tree, a scene, a cell file, a manifest), bytes: refused before it is parsed.
MAX_FILE_BYTES = 1 << 20

#: Characters a data file may not hold: C0 controls but tab, newline and carriage return; DEL; C1 controls but NEL; surrogates;
#: U+FFFE and U+FFFF (what YAML's reader refuses, found here first to name them).
_CONTROL = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f-\x84\x86-\x9f\ud800-\udfff\ufffe\uffff]")
_CONTROL_NAMES = {0: "NUL", 7: "BEL", 8: "BS", 0x0B: "VT", 0x0C: "FF", 0x1B: "ESC", 0x7F: "DEL"}


class _TooDeep(Exception):
    def __init__(self, node: yaml.Node):
        self.node = node


def _position(text: str, offset: int) -> tuple[int, int]:
    """1-based line and column of a character offset in ``text``."""
    line = text.count("\n", 0, offset) + 1
    return line, offset - (text.rfind("\n", 0, offset) + 1) + 1


def control_character(text: str, file: str) -> Diagnostic | None:
    """The first character of ``text`` a data file may not hold, located; None when there is none."""
    m = _CONTROL.search(text)
    if m is None:
        return None
    code = ord(m.group())
    name = _CONTROL_NAMES.get(code, "a control character" if code < 0xD800 else "not a character")
    line, col = _position(text, m.start())
    return Diagnostic(file, line, col, "", f"the file holds U+{code:04X} ({name}), which a text file may not hold: is it a binary file?")


def read_source(path: str | Path, what: str, file: str | None = None, max_bytes: int = MAX_FILE_BYTES) -> str:
    """The text of a data file, checked before it is parsed.

    Args:
        path: the file.
        what: what it should be, in words (``tree file``, ``scene file``), for the messages.
        file: the name to report (default: ``path`` as given).
        max_bytes: the largest file accepted.

    Raises:
        FileErrors: no such file; a folder, a device or a pipe instead of a file; a file larger than ``max_bytes``;
            one that cannot be read; bytes that are not UTF-8 (located); control characters (located).
    """
    path = Path(path)
    name = str(path) if file is None else file

    def fail(message: str, line: int = 0, col: int = 0) -> FileErrors:
        return FileErrors([Diagnostic(name, line, col, "", message)])

    from bt_grasp.files import unreadable

    problem = unreadable(path, sys.maxsize)
    if problem is not None:
        raise fail(f"cannot read {what} '{name}': {problem}")
    info = path.stat()
    if info.st_size > max_bytes:
        raise fail(f"{what} '{name}' is {info.st_size:,} bytes, more than the {max_bytes:,} a {what} may have: refused before parsing")
    try:
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise fail(f"cannot read {what} '{name}': {exc.strerror or exc}") from None
    if len(data) > max_bytes:  # grew while we looked
        raise fail(f"{what} '{name}' is more than the {max_bytes:,} bytes a {what} may have: refused before parsing")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        good = data[: exc.start].decode("utf-8", errors="replace")
        line, col = _position(good, len(good))
        raise fail(f"the file is not UTF-8 text (byte 0x{data[exc.start]:02x} at byte offset {exc.start}): is it a binary file?",
                   line, col) from None
    if text.startswith("\ufeff"):
        text = text[1:]
    bad = control_character(text, name)
    if bad is not None:
        raise FileErrors([bad])
    return text


def load_file(path: str | Path, what: str, file: str | None = None, max_bytes: int = MAX_FILE_BYTES) -> Any:
    """:func:`read_source` and :func:`load_yaml`: the located data of a YAML file.

    Raises:
        FileErrors: the file cannot be read (see :func:`read_source`) or is not valid YAML.
    """
    name = str(path) if file is None else file
    return load_yaml(read_source(path, what, name, max_bytes), name)


def _count_nodes(root: yaml.Node) -> int:
    """Count nodes as a walk would see them, aliases expanded, stopping past the bound."""
    memo: dict[int, int] = {}

    def walk(node: yaml.Node, depth: int) -> int:
        if id(node) in memo:
            return memo[id(node)]
        if depth > MAX_DEPTH:
            raise _TooDeep(node)
        total = 1
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                total += walk(k, depth + 1) + walk(v, depth + 1)
                if total > MAX_NODES:
                    break
        elif isinstance(node, yaml.SequenceNode):
            for child in node.value:
                total += walk(child, depth + 1)
                if total > MAX_NODES:
                    break
        memo[id(node)] = total
        return total

    return walk(root, 0)


def load_yaml(text: str, file: str) -> Any:
    """Parse one YAML document safely, with locations.

    Args:
        text: the document.
        file: the name to report in diagnostics.

    Returns:
        The document as plain data, mappings as :class:`YMap`, sequences as
        :class:`YList`; ``None`` for an empty document.

    Raises:
        FileErrors: on a syntax error, a non-standard tag, several documents,
            duplicate keys, or a document too large.
    """
    bad = control_character(text, file)
    if bad is not None:
        raise FileErrors([bad])
    loader = _LocatingLoader(text)
    loader.file = file
    loader.duplicates = []
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        try:
            count = _count_nodes(node)
        except _TooDeep as deep:
            m = deep.node.start_mark
            raise FileErrors([Diagnostic(file, m.line + 1, m.column + 1, "", f"document nested more than {MAX_DEPTH} levels deep")]) from None
        if count > MAX_NODES:
            m = node.start_mark
            raise FileErrors(
                [Diagnostic(file, m.line + 1, m.column + 1, "", f"document too large (more than {MAX_NODES} nodes once aliases are expanded)")]
            )
        data = loader.construct_document(node)
    except yaml.constructor.ConstructorError as exc:
        mark = exc.problem_mark
        line, col = (mark.line + 1, mark.column + 1) if mark is not None else (0, 0)
        problem = exc.problem or "cannot construct a value"
        if "constructor for the tag" in problem:
            problem = f"unsupported tag {problem.split('tag ', 1)[1]}: only standard YAML values are allowed (no Python objects)"
        raise FileErrors([Diagnostic(file, line, col, "", f"YAML: {problem}")]) from None
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line, col = (mark.line + 1, mark.column + 1) if mark is not None else (0, 0)
        problem = " ".join(p for p in (exc.context, exc.problem) if p) or "invalid YAML"
        raise FileErrors([Diagnostic(file, line, col, "", f"YAML syntax: {problem}")]) from None
    except yaml.reader.ReaderError as exc:
        line, col = _position(text, exc.position) if isinstance(exc.position, int) else (0, 0)
        raise FileErrors([Diagnostic(file, line, col, "", f"YAML: {exc.reason}: U+{ord(exc.character) if isinstance(exc.character, str) else exc.character or 0:04X}")]) from None
    except yaml.YAMLError as exc:
        raise FileErrors([Diagnostic(file, 0, 0, "", f"YAML: {exc}")]) from None
    except RecursionError:
        raise FileErrors([Diagnostic(file, 1, 1, "", f"YAML: document nested more than {MAX_DEPTH} levels deep")]) from None
    finally:
        loader.dispose()
    if loader.duplicates:
        raise FileErrors(loader.duplicates)
    return data


class Reader:
    """Reads values out of located YAML data and collects a :class:`Diagnostic` for each problem (scenes, scenarios)."""

    def __init__(self, file: str):
        self.file = file
        self.diags: list[Diagnostic] = []

    def error(self, mark: Mark, key: str, message: str) -> None:
        self.diags.append(Diagnostic(self.file, mark.line, mark.column, key, message))

    def get(self, m: YMap, key: str, where: str, kind: str, default: Any = ..., length: int = 0) -> Any:
        """A value of the mapping ``m``: ``kind`` is ``str``, ``float``, ``int`` or ``vector``."""
        path = f"{where}.{key}" if where else key
        if key not in m:
            if default is ...:
                self.error(m.mark, where, f"missing '{key}'")
            return None if default is ... else default
        value, mark = m[key], m.value_marks.get(key, m.mark)
        if kind == "vector":
            if not isinstance(value, list) or len(value) != length or not all(is_number(v) for v in value):
                self.error(mark, path, f"must be a list of {length} numbers, got {value!r:.80}")
                return None
            if not all(math.isfinite(v) for v in value):
                self.error(mark, path, f"must be a list of {length} finite numbers, got {list(value)!r}")
                return None
            return tuple(float(v) for v in value)
        if kind in ("float", "int") and is_number(value) and not math.isfinite(value):
            self.error(mark, path, f"must be a finite number, got {value!r}")
            return None
        if kind == "float" and is_number(value):
            return float(value)
        if kind == "int" and isinstance(value, int) and not isinstance(value, bool):
            return value
        if kind == "str" and isinstance(value, str):
            return value
        hint = ""
        if kind in ("float", "int") and isinstance(value, str):
            try:
                float(value)
                hint = f" (YAML reads {value} as text: write it with a decimal point, as {float(value)!r})"
            except ValueError:
                pass
        self.error(mark, path, f"must be {'a number' if kind == 'float' else 'an integer' if kind == 'int' else 'a string'}, got {value!r:.80}{hint}")
        return None

    def mappings(self, data: YMap, key: str, allowed: tuple[str, ...]) -> Iterator[tuple[str, YMap]]:
        """The items of the list ``data[key]`` that are mappings with only ``allowed`` keys, each with its path."""
        items = data.get(key, YList())
        if not isinstance(items, YList):
            self.error(data.value_marks.get(key, data.mark), key, f"must be a list of mappings {{{', '.join(allowed)}}}")
            return
        for i, (item, mark) in enumerate(zip(items, items.item_marks)):
            where = f"{key}[{i}]"
            if not isinstance(item, YMap):
                self.error(mark, where, f"must be a mapping {{{', '.join(allowed)}}}")
                continue
            self.check_keys(item, where, allowed)
            yield where, item

    def check_keys(self, m: YMap, where: str, allowed: tuple[str, ...]) -> None:
        for key in m:
            if key not in allowed:
                self.error(m.key_marks.get(key, m.mark), where, f"unknown key {key!r} (allowed: {', '.join(allowed)})")


def is_number(v: Any) -> bool:
    """An int or a float, not a bool."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)
