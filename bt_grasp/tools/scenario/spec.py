"""Scenario files: a tree, a scene, a seed, the faults to inject, and what must happen.

A scenario file (YAML)::

    name: detection_misses_once
    description: the detector misses the vase once; the retry finds it
    tree: ../../trees/pick_tabletop.yaml     # from the scenario's folder, else the working directory
    scene: tabletop
    seed: 3
    objects: default                         # or random:N, or a mesh directory
    classes: [vase, nozzle, part_1]          # objects on the table (default: the scene's choice)
    target: vase
    params: {}                               # values of the tree's declared params
    max_time: 120                            # simulated seconds before the run is stopped
    latency: {generate: 5.0}                 # a slow planner: seconds of the run's clock before a stage's computation is done
    faults:                                  # the schedule format of hal/faults.py
      - {device: detector, kind: miss, count: 1}
    expect:
      status: SUCCESS                        # or FAILURE
      outcome: success                       # the bench's verdict from ground truth
      error: none                            # the run's error code
      node: detect                           # the failing node: its path, or its name
      max_time: 60                           # simulated seconds
      starts: {detect: {min: 2, max: 4}}     # activations of a node (path or name)
      ends_at: observe                       # observe or home: where the arm is at the end
      reaction_ticks: 1                      # the run ends at most this many ticks after the first injected fault
      properties: [open_before_approach]     # default: every property of checks.PROPERTIES
      binned: [vase, gear_box]               # these objects (instance names) end in their class' bins, reaching them in this order

The scene is a packaged name or a scene file, from the scenario's folder when it is there (as the tree).
``binned`` is judged from the simulator's ground truth, read after every tick
(:class:`bt_grasp.tools.scenario.checks.BinWatcher`): the tick at which each
object first lay in a bin that takes its class; each listed object must lie
in such a bin at the end, and their first ticks must rise in the listed order
(an object covering the target is moved first).

Every problem of a file is reported at once, located (``FILE:LINE:COL``),
as trees and scenes are.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bt_grasp.tree.errors import ErrorCode
from bt_grasp.yamlsrc import Diagnostic, FileErrors, Reader, YList, YMap, is_number, load_yaml
from hal.faults import FaultSpec

#: Properties that must hold over a whole run (see :mod:`bt_grasp.tools.scenario.checks`).
PROPERTIES = ("open_before_approach", "no_motion_after_protective_stop", "no_motion_while_camera_faulted",
              "arm_still_at_end", "no_exceptions")
_TOP_KEYS = ("name", "description", "tree", "scene", "seed", "objects", "classes", "target", "params", "max_time", "tick_rate",
             "latency", "faults", "expect")
_EXPECT_KEYS = ("status", "outcome", "error", "node", "max_time", "starts", "ends_at", "reaction_ticks", "properties", "binned")
_OUTCOMES = ("success", "wrong_object", "recognition_failure", "grasp_failure", "objects_left", *(c.value for c in ErrorCode))


class ScenarioError(FileErrors):
    """A scenario file is malformed (every problem, located)."""


@dataclass(frozen=True)
class Bounds:
    """Least and most activations of a node (None: no bound)."""

    min: int | None = None
    max: int | None = None


@dataclass(frozen=True)
class Expectation:
    """What must hold at the end of a scenario's run (None: not checked)."""

    status: str | None = "SUCCESS"
    outcome: str | None = None
    error: str | None = None
    node: str | None = None
    max_time: float | None = None
    starts: Mapping[str, Bounds] = field(default_factory=dict)
    ends_at: str | None = None
    reaction_ticks: int | None = None
    properties: tuple[str, ...] = PROPERTIES
    binned: tuple[str, ...] = ()
    """Objects (instance names) that must end in a bin taking their class, and first reach one in this order."""


@dataclass(frozen=True)
class Scenario:
    """One scenario (see the module's docstring for the file format)."""

    name: str
    file: str
    tree: str
    scene: str = "tabletop"
    seed: int = 0
    objects: str = "default"
    classes: tuple[str, ...] | None = None
    target: str | None = None
    params: Mapping[str, Any] = field(default_factory=dict)
    max_time: float = 120.0
    tick_rate: float = 25.0
    faults: tuple[FaultSpec, ...] = ()
    expect: Expectation = field(default_factory=Expectation)
    description: str = ""
    latency: Mapping[str, float] = field(default_factory=dict)


def _resolve(path: str, base: Path) -> str:
    """A path from the scenario's folder when it exists there, else as given (from the working directory)."""
    candidate = base / path
    return str(candidate) if not Path(path).is_absolute() and candidate.exists() else path


def load_scenario(path: str | Path) -> Scenario:
    """Read and check a scenario file.

    Raises:
        ScenarioError: every problem of the file, located.
    """
    path = Path(path)
    file = str(path)
    if not path.is_file():
        raise ScenarioError([Diagnostic(file, 0, 0, "", f"no scenario file '{path}'")])
    try:
        data = load_yaml(path.read_text(encoding="utf-8"), file)
    except FileErrors as exc:
        raise ScenarioError(exc.diagnostics) from None
    if not isinstance(data, YMap):
        raise ScenarioError([Diagnostic(file, 1, 1, "", "a scenario file is a mapping (name, tree, scene, faults, expect ...)")])
    r = Reader(file)
    r.check_keys(data, "", _TOP_KEYS)
    name = r.get(data, "name", "", "str", default=path.stem)
    tree = r.get(data, "tree", "", "str")
    if tree is not None:
        tree = _resolve(tree, path.parent)
        if not Path(tree).exists():  # a shipped tree by its name (pick_tabletop)
            from bt_grasp.shipped import shipped_tree

            tree = str(shipped_tree(tree) or tree)
        if not Path(tree).is_file():
            r.error(data.value_marks["tree"], "tree", f"no tree file '{data['tree']}' (from {path.parent} or the working directory), "
                                                      "and no shipped tree of that name")
    scene = r.get(data, "scene", "", "str", default="tabletop")
    scene = _resolve(scene, path.parent) if scene is not None else None
    seed = r.get(data, "seed", "", "int", default=0)
    objects = r.get(data, "objects", "", "str", default="default")
    target = r.get(data, "target", "", "str", default=None)
    max_time = r.get(data, "max_time", "", "float", default=120.0)
    tick_rate = r.get(data, "tick_rate", "", "float", default=25.0)
    description = r.get(data, "description", "", "str", default="")
    classes = data.get("classes")
    if classes is not None and not (isinstance(classes, list) and classes and all(isinstance(c, str) for c in classes)):
        r.error(data.value_marks["classes"], "classes", f"must be a list of class names, got {classes!r}")
        classes = None
    params = data.get("params", {})
    if not isinstance(params, dict):
        r.error(data.value_marks["params"], "params", f"must be a mapping of the tree's parameters, got {params!r}")
        params = {}
    for key, where in (("max_time", max_time), ("tick_rate", tick_rate)):
        if where is not None and where <= 0:
            r.error(data.value_marks[key], key, f"must be positive, got {where!r}")
    latency = data.get("latency", {})
    if not (isinstance(latency, dict) and all(isinstance(k, str) and is_number(v) and v >= 0 for k, v in latency.items())):
        r.error(data.value_marks.get("latency", data.mark), "latency", f"must map stage names to seconds (at least 0), got {latency!r}")
        latency = {}
    faults = _faults(r, data)
    expect = _expectation(r, data)
    if r.diags:
        raise ScenarioError(r.diags)
    return Scenario(name, file, tree, scene, seed, objects, tuple(classes) if classes else None, target, dict(params), max_time,
                    tick_rate, faults, expect, description, {k: float(v) for k, v in latency.items()})


def _faults(r: Reader, data: YMap) -> tuple[FaultSpec, ...]:
    items = data.get("faults", YList())
    if not isinstance(items, YList):
        r.error(data.value_marks.get("faults", data.mark), "faults", "must be a list of faults {device, kind, at, ...}")
        return ()
    out = []
    for i, (item, mark) in enumerate(zip(items, items.item_marks)):
        where = f"faults[{i}]"
        if not isinstance(item, dict):
            r.error(mark, where, f"must be a mapping {{device, kind, ...}}, got {item!r}")
            continue
        try:
            out.append(FaultSpec.from_dict(item, where))
        except ValueError as exc:
            r.error(mark, where, str(exc).removeprefix(f"{where}: "))
    return tuple(out)


def _expectation(r: Reader, data: YMap) -> Expectation:
    e = data.get("expect")
    if e is None:
        r.error(data.mark, "", "missing 'expect' (what must happen: status, outcome, error, properties ...)")
        return Expectation()
    if not isinstance(e, YMap):
        r.error(data.value_marks["expect"], "expect", "must be a mapping (status, outcome, error, node, max_time, starts, ends_at, properties)")
        return Expectation()
    r.check_keys(e, "expect", _EXPECT_KEYS)
    status = r.get(e, "status", "expect", "str", default="SUCCESS")
    if status not in ("SUCCESS", "FAILURE", None):
        r.error(e.value_marks["status"], "expect.status", f"must be SUCCESS or FAILURE, got {status!r}")
    outcome = r.get(e, "outcome", "expect", "str", default=None)
    if outcome is not None and outcome not in _OUTCOMES:
        r.error(e.value_marks["outcome"], "expect.outcome", f"unknown outcome {outcome!r} (one of {', '.join(_OUTCOMES)})")
    error = r.get(e, "error", "expect", "str", default=None)
    if error is not None and error not in {c.value for c in ErrorCode}:
        r.error(e.value_marks["error"], "expect.error", f"unknown error code {error!r} (one of {', '.join(c.value for c in ErrorCode)})")
    node = r.get(e, "node", "expect", "str", default=None)
    max_time = r.get(e, "max_time", "expect", "float", default=None)
    ends_at = r.get(e, "ends_at", "expect", "str", default=None)
    if ends_at not in (None, "observe", "home"):
        r.error(e.value_marks["ends_at"], "expect.ends_at", f"must be observe or home, got {ends_at!r}")
    reaction = r.get(e, "reaction_ticks", "expect", "int", default=None)
    if reaction is not None and reaction < 0:
        r.error(e.value_marks["reaction_ticks"], "expect.reaction_ticks", f"must be at least 0, got {reaction}")
    properties = e.get("properties", list(PROPERTIES))
    if not isinstance(properties, list) or not all(isinstance(p, str) for p in properties):
        r.error(e.value_marks["properties"], "expect.properties", f"must be a list of property names, got {properties!r}")
        properties = list(PROPERTIES)
    for p in properties:
        if p not in PROPERTIES:
            r.error(e.value_marks["properties"], "expect.properties", f"unknown property {p!r} (one of {', '.join(PROPERTIES)})")
    binned = e.get("binned", [])
    if not (isinstance(binned, list) and all(isinstance(n, str) and n for n in binned)):
        r.error(e.value_marks["binned"], "expect.binned", f"must be a list of object names (vase, vase_2 ...), got {binned!r:.80}")
        binned = []
    for n in sorted({n for n in binned if binned.count(n) > 1}):
        r.error(e.value_marks["binned"], "expect.binned", f"'{n}' is listed more than once: an object reaches its bin once")
    return Expectation(status, outcome, error, node, max_time, _starts(r, e), ends_at, reaction, tuple(properties), tuple(binned))


def _starts(r: Reader, e: YMap) -> dict[str, Bounds]:
    starts = e.get("starts", YMap())
    if not isinstance(starts, YMap):
        r.error(e.value_marks.get("starts", e.mark), "expect.starts", "must map node names to {min, max}")
        return {}
    out = {}
    for node, bounds in starts.items():
        where = f"expect.starts.{node}"
        mark = starts.value_marks.get(node, starts.mark)
        if not isinstance(bounds, YMap) or not set(bounds) <= {"min", "max"} or not bounds:
            r.error(mark, where, f"must be a mapping {{min, max}}, got {bounds!r}")
            continue
        values = dict(bounds)
        if not all(is_number(v) and float(v).is_integer() and v >= 0 for v in values.values()):
            r.error(mark, where, f"bounds must be whole numbers >= 0, got {dict(values)!r}")
            continue
        lo, hi = values.get("min"), values.get("max")
        if lo is not None and hi is not None and lo > hi:
            r.error(mark, where, f"min {lo} is above max {hi}")
            continue
        out[str(node)] = Bounds(None if lo is None else int(lo), None if hi is None else int(hi))
    return out


def scenario_files(paths: list[str]) -> list[Path]:
    """The scenario files named, folders expanded to their ``*.yaml`` files (sorted).

    Raises:
        ScenarioError: a path that does not exist, or a folder without scenarios.
    """
    out: list[Path] = []
    for p in map(Path, paths):
        if p.is_dir():
            found = sorted(p.glob("*.yaml"))
            if not found:
                raise ScenarioError([Diagnostic(str(p), 0, 0, "", "no scenario files (*.yaml) in this folder")])
            out.extend(found)
        elif p.is_file():
            out.append(p)
        else:
            raise ScenarioError([Diagnostic(str(p), 0, 0, "", "no such scenario file or folder")])
    return out

