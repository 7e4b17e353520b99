"""Declared interfaces of behaviours: parameters and blackboard ports.

Every behaviour class declares, as class attributes,

* ``params``: a tuple of :class:`Param`, the values a tree file may set;
* ``reads`` and ``writes``: tuples of :class:`Port`, the blackboard keys it
  reads and writes.  A port is itself a parameter whose value is a key name, so
  a tree file can rewire it (``params: {image: rgb_left}``).

The loader validates a leaf's parameters against these declarations and uses
the ports for its static data-flow check; ``bt-grasp behaviours`` prints them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: Sentinel default of a parameter that a tree file must set.
REQUIRED: Any = _Required()

_TYPE_NAMES = {int: "int", float: "float", bool: "bool", str: "str", list: "list", dict: "dict", object: "any"}


@dataclass(frozen=True)
class Param:
    """One parameter of a behaviour.

    Attributes:
        name: the key in the tree file's ``params`` mapping.
        type: one of ``int``, ``float``, ``bool``, ``str``, ``list``, ``dict``
            or ``object`` (any YAML value).  An ``int`` is accepted for a
            ``float``; a ``bool`` is never accepted as a number.
        default: the value when the file does not set it, or :data:`REQUIRED`.
        doc: one line, with the unit where there is one ("seconds", "metres").
        minimum, maximum: inclusive bounds for numbers.
        choices: the allowed values, when they are a closed set.
        weights: the parameter is the path of a weights file of this network (``ggcnn``, ``detector``,
            ``evaluator``, ``sampler``; :data:`bt_grasp.weights.NETWORKS`): the loader resolves it (a path written in a
            tree file against that file's folder, the default against the project's) and checks the file at its line.
    """

    name: str
    type: type
    default: Any = REQUIRED
    doc: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[Any, ...] | None = None
    weights: str | None = None

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    @property
    def type_name(self) -> str:
        return _TYPE_NAMES.get(self.type, self.type.__name__)

    def check(self, value: Any) -> tuple[Any, str | None]:
        """Validate ``value`` and coerce it (an int for a float becomes a float).

        Returns:
            ``(value, None)`` when valid, else ``(value, message)``.
        """
        t = self.type
        if t is not object:
            ok = isinstance(value, t) and not (t in (int, float) and isinstance(value, bool))
            if t is float and isinstance(value, int) and not isinstance(value, bool):
                value, ok = float(value), True
            if not ok:
                return value, f"parameter '{self.name}' must be {self.type_name}, got {type(value).__name__} {value!r}"
            if t is float and not math.isfinite(value):
                return value, f"parameter '{self.name}' must be finite, got {value!r}"
        if self.minimum is not None and value < self.minimum:
            return value, f"parameter '{self.name}' = {value!r} is below its minimum {self.minimum!r}"
        if self.maximum is not None and value > self.maximum:
            return value, f"parameter '{self.name}' = {value!r} is above its maximum {self.maximum!r}"
        if self.choices is not None:
            # a list parameter with choices takes a list of them
            allowed = ", ".join(repr(c) for c in self.choices)
            if isinstance(value, list):
                bad = [v for v in value if v not in self.choices]
                if bad:
                    return value, f"parameter '{self.name}' has {bad[0]!r}, which is not one of {allowed}"
            elif value not in self.choices:
                return value, f"parameter '{self.name}' = {value!r} is not one of {allowed}"
        return value, None

    def describe(self) -> str:
        """One line for ``bt-grasp behaviours``."""
        parts = [f"{self.name}: {self.type_name}"]
        parts.append("required" if self.required else f"default {self.default!r}")
        if self.minimum is not None or self.maximum is not None:
            lo = "-inf" if self.minimum is None else repr(self.minimum)
            hi = "inf" if self.maximum is None else repr(self.maximum)
            parts.append(f"range [{lo}, {hi}]")
        if self.choices is not None:
            parts.append("one of " + ", ".join(repr(c) for c in self.choices))
        text = ", ".join(parts)
        return f"{text}  -- {self.doc}" if self.doc else text


@dataclass(frozen=True)
class Port:
    """A blackboard key a behaviour reads or writes.

    The port is set in a tree file like a string parameter, its value being the
    key name; ``default`` is the key used when the file does not rewire it.

    Attributes:
        name: the parameter name of the port.
        default: the default blackboard key (``None``: the file must name it).
        doc: what the value under the key is, with its frame and unit.
        optional: for a read, the behaviour copes with the key being absent,
            so the static data-flow check does not require a writer.
    """

    name: str
    default: str | None = None
    doc: str = ""
    optional: bool = False

    def as_param(self) -> Param:
        return Param(self.name, str, REQUIRED if self.default is None else self.default, self.doc)


@dataclass(frozen=True)
class BehaviourSpec:
    """The manifest of a registered behaviour, derived from its class."""

    name: str
    cls: type
    doc: str
    params: tuple[Param, ...] = ()
    reads: tuple[Port, ...] = ()
    writes: tuple[Port, ...] = ()
    all_params: dict[str, Param] = field(default_factory=dict, compare=False)

    def __post_init__(self) -> None:
        table: dict[str, Param] = {}
        for p in (*self.params, *(r.as_param() for r in self.reads), *(w.as_param() for w in self.writes)):
            if p.name in table:
                raise ValueError(f"behaviour '{self.name}' declares parameter '{p.name}' twice")
            table[p.name] = p
        self.all_params.update(table)
