"""The registry of behaviours a tree file may name.

A :class:`Registry` owns registration, as BehaviorTree.CPP's factory does: the
loader is given a registry and never imports behaviour classes itself, so no
tree file can reach code that was not registered.  Each entry is a
:class:`~bt_grasp.tree.spec.BehaviourSpec` derived from the class' declared
``params``, ``reads`` and ``writes``.

**Plugins.** A package adds its own behaviours (and grasp planners) to every
registry that :func:`behaviours.default_registry` makes, so that the
``bt-grasp`` commands and their workers can name them:

* an entry point of the group ``bt_grasp.behaviours`` (:data:`ENTRY_POINT_GROUP`),
  declared in the package's ``pyproject.toml``::

      [project.entry-points."bt_grasp.behaviours"]
      my_leaves = "my_package.leaves:register"

* or a module named on the command line (``bt-grasp run --plugin my_package.leaves
  ...``) or in the environment (``BT_GRASP_PLUGINS=my_package.leaves,other``,
  :data:`PLUGINS_ENV`).

Either names a *register function*, ``module:function``, or a module, whose
``register`` is that function.  It is called as ``register(registry)`` with
each new registry and registers Leaf classes with ``registry.register(cls)``;
a grasp planner is registered in the process' planner registry
(``bt_grasp.planning.PLANNERS.register(spec)``; registering the same spec again
is a no-op, so a planner may be registered in ``register`` or when the module
is imported).  A plugin that cannot be imported, that registers nothing, or
that takes a name already taken raises :class:`PluginError` naming the plugin.
"""

from __future__ import annotations

import difflib
import functools
import importlib
import inspect
import os
import re
import types
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bt_grasp.tree.leaf import Leaf
from bt_grasp.tree.spec import BehaviourSpec

_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
#: The entry-point group of plugins (see the module's description).
ENTRY_POINT_GROUP = "bt_grasp.behaviours"
#: The environment variable naming plugin modules, separated by commas (``bt-grasp --plugin`` sets it, so that worker processes load them too).
PLUGINS_ENV = "BT_GRASP_PLUGINS"


class PluginError(ValueError):
    """A plugin that cannot be loaded: it does not import, registers nothing, or takes a name already taken (the message names it)."""


def suggest(word: str, candidates: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest candidate, or ``""``."""
    close = difflib.get_close_matches(str(word), list(candidates), n=1, cutoff=0.6)
    return f" (did you mean '{close[0]}'?)" if close else ""


#: Checks a tree file's ``scene:``: its value and the tree file's folder in, the scene (a packaged name, or the absolute
#: path of a scene file) and the problems of its file out.
SceneCheck = Callable[[str, Path], "tuple[str, list[str]]"]


class Registry:
    """Behaviour classes by the name tree files use for them.

    Args:
        classes: the behaviours.
        scene_check: how a tree file's ``scene:`` is checked (the devices know their scenes, the engine does not); None:
            the value is taken as it is.
    """

    def __init__(self, classes: Iterable[type[Leaf]] = (), scene_check: SceneCheck | None = None):
        self.scene_check = scene_check
        self._specs: dict[str, BehaviourSpec] = {}
        self._origins: dict[str, str] = {}
        self._loading: str | None = None  # the plugin whose register function is running
        self._applied: set[Any] = set()  # the register functions already called on this registry
        for cls in classes:
            self.register(cls)

    def register(self, cls: type[Leaf], name: str | None = None) -> BehaviourSpec:
        """Register ``cls`` under ``name`` (default: the class name).

        Raises:
            TypeError: ``cls`` is not a :class:`~bt_grasp.tree.leaf.Leaf`.
            ValueError: the name is taken or malformed, or the class declares a
                parameter twice.
        """
        if not (inspect.isclass(cls) and issubclass(cls, Leaf)):
            raise TypeError(f"only subclasses of bt_grasp.tree.Leaf can be registered, not {cls!r}")
        name = name or cls.__name__
        if not _NAME.match(name):
            raise ValueError(f"behaviour name {name!r} must be an identifier")
        if name in self._specs:
            taken = self._specs[name].cls
            by = self._origins.get(name)
            raise ValueError(f"behaviour '{name}' is already registered (by {taken.__module__}.{taken.__qualname__}"
                             f"{f' of plugin {by}' if by else ''}); register yours under another name: registry.register(cls, 'MyName')")
        doc = inspect.getdoc(cls) or ""
        spec = BehaviourSpec(name, cls, doc.splitlines()[0] if doc else "", tuple(cls.params), tuple(cls.reads), tuple(cls.writes))
        self._specs[name] = spec
        if self._loading is not None:
            self._origins[name] = self._loading
        return spec

    def plugin_of(self, name: str) -> str | None:
        """The plugin that registered behaviour ``name`` (as :func:`load_plugin` labels it), or None for one registered directly."""
        return self._origins.get(name)

    def get(self, name: str) -> BehaviourSpec:
        """The spec of ``name``; KeyError with a did-you-mean suggestion when unknown."""
        try:
            return self._specs[name]
        except KeyError:
            raise KeyError(f"unknown behaviour '{name}'{suggest(name, self._specs)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __iter__(self) -> Iterator[BehaviourSpec]:
        return iter(sorted(self._specs.values(), key=lambda s: s.name))

    def names(self) -> list[str]:
        return sorted(self._specs)

    def describe(self) -> str:
        """The whole registry as text: each behaviour, its parameters and keys."""
        lines: list[str] = []
        for spec in self:
            lines.append(f"{spec.name}: {spec.doc}")
            for p in spec.params:
                lines.append(f"    param  {p.describe()}")
            for r in spec.reads:
                opt = ", optional" if r.optional else ""
                lines.append(f"    reads  {r.name} (key, default {r.default!r}{opt})  -- {r.doc}")
            for w in spec.writes:
                lines.append(f"    writes {w.name} (key, default {w.default!r})  -- {w.doc}")
        return "\n".join(lines)


# ------------------------------------------------------------------ plugins

@dataclass(frozen=True)
class Plugin:
    """A plugin to load: what names it, and how to get its register function.

    Attributes:
        label: how messages name it (``plugin 'my_leaves'``, or the entry point with its distribution).
        reference: ``module`` or ``module:function``.
        entry_point: the entry point it came from, if any (loaded with its own ``load()``).
    """

    label: str
    reference: str
    entry_point: Any = None


#: Planner names by the plugin whose import or register function added them (a planner is registered once per process).
_PLANNER_PLUGINS: dict[str, str] = {}


def planner_plugin(name: str) -> str | None:
    """The plugin that registered grasp planner ``name``, or None for one of bt-grasp's."""
    return _PLANNER_PLUGINS.get(name)


def _planner_names() -> set[str]:
    from bt_grasp.planning.registry import PLANNERS

    return {spec.name for spec in PLANNERS}


@functools.cache
def _entry_points() -> tuple[Plugin, ...]:
    """The installed plugins of :data:`ENTRY_POINT_GROUP` (read once per process), sorted by name."""
    from importlib.metadata import entry_points

    found = sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda ep: (ep.name, ep.value))
    out = []
    for ep in found:
        dist = getattr(getattr(ep, "dist", None), "name", None)
        label = f"{ep.name} (entry point '{ep.name} = {ep.value}'{f' of {dist}' if dist else ''}, group {ENTRY_POINT_GROUP})"
        out.append(Plugin(label, ep.value, ep))
    return tuple(out)


def named_plugins(text: str | None = None) -> list[Plugin]:
    """The plugins named in ``text`` (default: the :data:`PLUGINS_ENV` environment variable), comma-separated."""
    text = os.environ.get(PLUGINS_ENV, "") if text is None else text
    return [Plugin(f"'{name}'", name) for name in (item.strip() for item in text.split(",")) if name]


def plugins() -> list[Plugin]:
    """Every plugin this process loads into a default registry: the installed entry points, then those of :data:`PLUGINS_ENV`."""
    return [*_entry_points(), *named_plugins()]


def _register_function(plugin: Plugin) -> Callable[[Registry], Any]:
    """The plugin's register function, imported."""
    module_name, _, attribute = plugin.reference.partition(":")
    if not module_name or not all(part.isidentifier() for part in module_name.split(".")) or (
            attribute and not all(part.isidentifier() for part in attribute.split("."))):
        raise PluginError(f"plugin {plugin.label}: {plugin.reference!r} is not MODULE or MODULE:FUNCTION (a dotted Python name)")
    try:
        loaded = plugin.entry_point.load() if plugin.entry_point is not None else importlib.import_module(module_name)
    except ModuleNotFoundError as exc:
        if exc.name and not (module_name == exc.name or module_name.startswith(exc.name + ".")):  # the plugin is there, a module it imports is not
            raise PluginError(f"plugin {plugin.label}: module '{module_name}' imports '{exc.name}', which is not installed") from None
        raise PluginError(f"plugin {plugin.label}: no module named '{module_name}' (is it installed, or on PYTHONPATH?)") from None
    except AttributeError as exc:  # an entry point naming an attribute the module lacks
        raise PluginError(f"plugin {plugin.label}: {exc}") from None
    except Exception as exc:  # noqa: BLE001  (a plugin's import is the plugin's code: any failure is said as its own)
        raise PluginError(f"plugin {plugin.label}: importing '{module_name}' raised {type(exc).__name__}: {' '.join(str(exc).split())}") from None
    if plugin.entry_point is None and attribute:
        for part in attribute.split("."):
            if not hasattr(loaded, part):
                raise PluginError(f"plugin {plugin.label}: module '{module_name}' has no '{attribute}'")
            loaded = getattr(loaded, part)
    if isinstance(loaded, types.ModuleType) and attribute:  # MODULE:FUNCTION named a module (os:path)
        raise PluginError(f"plugin {plugin.label}: '{plugin.reference}' is a module ('{loaded.__name__}'), not a register(registry) function")
    if isinstance(loaded, types.ModuleType):
        if not callable(getattr(loaded, "register", None)):
            raise PluginError(f"plugin {plugin.label}: module '{loaded.__name__}' has no register(registry) function "
                              "(name one as MODULE:FUNCTION)")
        loaded = loaded.register
    if not callable(loaded):
        raise PluginError(f"plugin {plugin.label}: '{plugin.reference}' is {type(loaded).__name__}, not a register(registry) function")
    return loaded


def load_plugin(registry: Registry, plugin: Plugin) -> None:
    """Call the plugin's register function on ``registry`` (once per registry), its behaviours and planners labelled with it.

    Raises:
        PluginError: the plugin does not import, its register function raises (a name already taken, a class that is not a
            Leaf), or it registers neither a behaviour nor a planner.
    """
    planners_before = _planner_names()
    register = _register_function(plugin)
    if register in registry._applied:  # the same function named twice (installed, and given with --plugin)
        return
    behaviours_before = set(registry.names())
    registry._loading = plugin.label
    try:
        register(registry)
    except (ValueError, TypeError) as exc:  # what Registry.register raises: a name taken or malformed, a class that is not a Leaf
        raise PluginError(f"plugin {plugin.label}: {' '.join(str(exc).split())}") from None
    except Exception as exc:  # noqa: BLE001  (the plugin's own code)
        raise PluginError(f"plugin {plugin.label}: register(registry) raised {type(exc).__name__}: {' '.join(str(exc).split())}") from None
    finally:
        registry._loading = None
    registry._applied.add(register)
    for name in _planner_names() - planners_before:
        _PLANNER_PLUGINS[name] = plugin.label
    if set(registry.names()) == behaviours_before and plugin.label not in _PLANNER_PLUGINS.values():
        raise PluginError(f"plugin {plugin.label}: registered neither a behaviour (registry.register(cls)) nor a grasp planner "
                          "(bt_grasp.planning.PLANNERS.register(spec))")


def load_plugins(registry: Registry, which: Iterable[Plugin] | None = None) -> Registry:
    """Load ``which`` plugins (default: :func:`plugins`, the installed ones and those of :data:`PLUGINS_ENV`) into ``registry``; the registry."""
    for plugin in plugins() if which is None else which:
        load_plugin(registry, plugin)
    return registry
