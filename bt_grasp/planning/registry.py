"""The one planner protocol, and the registry trees name planners from.

A grasp planner is a plain callable: a :class:`GraspObservation` in, a
:class:`~bt_grasp.grasping.GraspSet` out (best first), as VGN's planners are.
GG-CNN, the geometric sampler, the learned sampler and the simulator's oracle
all have that shape, so a tree swaps them by name (``GenerateGrasps`` with
``planner: geometric``), and a user's own generator is registered the same
way::

    from bt_grasp.planning import PLANNERS, PlannerSpec
    from bt_grasp.tree.spec import Param

    class Centroid:
        def __init__(self, width: float):
            self.width = width
        def __call__(self, observation):
            ...  # -> GraspSet

    PLANNERS.register(PlannerSpec("centroid", Centroid, "one top grasp at the cloud's centroid",
                                  params=(Param("width", float, 0.05, "opening, metres"),), needs=("cloud",)))

The work that runs them off the tick measures their wall time (the job's
``seconds``), which the benches count as computation.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any

from bt_grasp.grasping.observation import GraspPlanner
from bt_grasp.tree.registry import suggest
from bt_grasp.tree.spec import Param

@dataclass(frozen=True)
class PlannerSpec:
    """A registered planner.

    Attributes:
        name: what a tree calls it.
        factory: builds the planner from its options (keyword arguments named as
            ``params``); a callable, or ``"module:attribute"`` imported on first
            use (so that registering it loads neither torch nor a simulator).
        doc: one line.
        params: its options, as behaviour parameters are declared (type, default, range, doc).
        needs: the :class:`GraspObservation` fields it reads; the leaf fails
            with a typed code when one is missing.
        budget: the option that "more effort" scales (``GenerateGrasps``' ``scale``), if any.
        wants_cell: the factory also takes ``cell=`` (the cell the tree runs
            on): a planner that needs the simulated cell refuses any other.
        on_main: it reads the simulator (the oracle's ground truth): it runs on
            the runner's thread between ticks, never on a worker.
    """

    name: str
    factory: Callable[..., GraspPlanner] | str
    doc: str = ""
    params: tuple[Param, ...] = ()
    needs: tuple[str, ...] = ()
    budget: str | None = None
    wants_cell: bool = False
    on_main: bool = False

    def options(self, given: Mapping[str, Any]) -> dict[str, Any]:
        """The options with defaults filled in, each checked.

        Raises:
            ValueError: an unknown option (with a did-you-mean), a missing required one, or a bad value.
        """
        declared = {p.name: p for p in self.params}
        out: dict[str, Any] = {}
        for key, value in given.items():
            if key not in declared:
                raise ValueError(f"planner '{self.name}' has no option '{key}'{suggest(str(key), declared)} "
                                 f"(options: {', '.join(declared) or 'none'})")
            value, message = declared[key].check(value)
            if message:
                raise ValueError(f"planner '{self.name}': {message}")
            out[key] = value
        for p in self.params:
            if p.name not in out:
                if p.required:
                    raise ValueError(f"planner '{self.name}' needs option '{p.name}' ({p.doc})")
                out[p.name] = p.default
        if self.budget is not None and self.budget not in declared:
            raise ValueError(f"planner '{self.name}': its budget '{self.budget}' is not one of its options")
        return out

    def build(self, options: Mapping[str, Any], cell: Any = None) -> GraspPlanner:
        """The planner, from checked options (see :meth:`options`)."""
        factory = self.factory
        if isinstance(factory, str):
            module, _, attribute = factory.partition(":")
            factory = getattr(importlib.import_module(module), attribute)
        kwargs = dict(options)
        if self.wants_cell:
            kwargs["cell"] = cell
        return factory(**kwargs)


@dataclass
class PlannerRegistry:
    """Planners by the name tree files use for them."""

    _specs: dict[str, PlannerSpec] = field(default_factory=dict)

    def register(self, spec: PlannerSpec) -> PlannerSpec:
        """Add ``spec``; registering the same spec again is a no-op.

        Raises:
            ValueError: another planner has that name, or the name is not an identifier.
        """
        if not spec.name.isidentifier():
            raise ValueError(f"planner name {spec.name!r} must be an identifier")
        known = self._specs.get(spec.name)
        if known is not None and known != spec:
            raise ValueError(f"planner '{spec.name}' is already registered")
        self._specs[spec.name] = spec
        return spec

    def get(self, name: str) -> PlannerSpec:
        """The spec of ``name``; KeyError with a did-you-mean when unknown."""
        try:
            return self._specs[name]
        except KeyError:
            raise KeyError(f"unknown planner '{name}'{suggest(name, self._specs)} (planners: {', '.join(sorted(self._specs))})") from None

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __iter__(self) -> Iterator[PlannerSpec]:
        return iter(sorted(self._specs.values(), key=lambda s: s.name))

    def describe(self) -> str:
        """Every planner with its options, as text (``bt-grasp behaviours`` prints it)."""
        lines: list[str] = []
        for spec in self:
            needs = f" (needs {', '.join(spec.needs)})" if spec.needs else ""
            lines.append(f"{spec.name}: {spec.doc}{needs}")
            lines.extend(f"    option {p.describe()}" for p in spec.params)
        return "\n".join(lines)


#: The process' planner registry: the engine's planners, and what a user or a package adds.
PLANNERS = PlannerRegistry()
