"""Scenes as data: furniture boxes, bins, an object placement region, an observation pose, light.

The packaged scenes are ``tabletop`` and ``printer`` (``hal/sim/scenes/*.yaml``);
a user writes a new scene file in the same format and passes its path.  All
positions are in the robot's base frame (z up, the table top at z = 0),
metres.  Problems are reported like tree files' (``FILE:LINE:COL: key: message``).

Format::

    name: my_cell
    description: ...
    furniture:                      # boxes (full extents, centre) or meshes (path relative to the file, origin), colour
      - {name: table, box: [1.5, 1.3, 0.04], at: [0.25, 0.0, -0.02], rgba: [0.5, 0.4, 0.3, 1]}
      - {name: fixture, mesh: fixture.stl, scale: 0.001, at: [0.5, 0.3, 0.0]}
    bins:                           # bins on the table (z = 0), centred at `at`; or `bins: auto` (see below)
      - {class: vase, at: [0.6, 0.42]}                        # takes one class
      - {name: small_parts, classes: [nozzle, part_3], at: [0.4, 0.42]}   # takes several
      - {class: any, at: [0.2, 0.42]}                         # takes every class no bin names; several may be given
    bin_size: [0.17, 0.17, 0.06]    # inner extents and wall height
    placement:                      # where objects are dropped at random, without overlap
      lo: [0.38, -0.22]
      hi: [0.66, 0.22]
      z: 0.0                        # height of the surface they rest on
      min_separation: 0.13          # between object centres
      count: 4                      # objects on the surface (the target and distractors)
    observe: {eye: [0.52, 0.0, 0.58], target: [0.52, 0.0, 0.0]}   # where the camera looks from and at
    light: 1.0                      # 0 (dark) to 1 (full light)
    success: bin                    # bin: the object ends in its class' bin; removed: held outside `interior`, or in a bin
    interior: {lo: [0.55, -0.22, 0.06], hi: [0.97, 0.22, 0.54]}   # for `removed`: the box it must leave

Every class of the object set gets a bin (:func:`hal.sim.bins.assign_bins`): the one that names it; else
a bin named for a class the set does not have, in the file's order (a set of the user's own classes
takes over the packaged scenes' bins); else the ``any`` bins, spread over the classes in turn; else a
bin laid out for it on the table beside the others, where the arm reaches its drop pose, out of the
camera's view at ``observe`` and clear of the placement region and of the way from the robot to it.
``bins: auto`` (or ``bins: []``) names none: the cell lays out one bin per class.  A bin's name
(``name``, default its class, ``any_2`` for a second ``any``) is unique; a laid-out bin is ``auto_N``.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from bt_grasp.yamlsrc import Diagnostic, FileErrors, Reader, YMap, load_yaml
from hal.interfaces import ANY_CLASS, bin_names

PACKAGED = ("tabletop", "printer")


class SceneError(FileErrors):
    """A scene file is malformed; every problem is listed, located."""


@dataclass(frozen=True)
class FurnitureBox:
    """A static part of the scene: a box (``size`` full extents) or a mesh (``mesh`` path, ``scale``), at ``at`` (metres).

    A box's ``at`` is its centre; a mesh's is where its own origin goes.
    """

    name: str
    size: tuple[float, float, float]
    at: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    mesh: str | None = None
    scale: float = 1.0


@dataclass(frozen=True)
class BinSpec:
    """A bin named ``name``, centred at ``at`` (x, y) on the table, for ``classes`` (empty: ``any``, every class no bin names)."""

    name: str
    classes: tuple[str, ...]
    at: tuple[float, float]


@dataclass(frozen=True)
class Placement:
    """Where objects are placed: the rectangle ``lo``-``hi`` (x, y) at height ``z``, centres ``min_separation`` apart."""

    lo: tuple[float, float]
    hi: tuple[float, float]
    z: float
    min_separation: float
    count: int


@dataclass(frozen=True)
class SceneSpec:
    """A scene, as loaded from its file."""

    name: str
    description: str
    furniture: tuple[FurnitureBox, ...]
    bins: tuple[BinSpec, ...]
    bin_size: tuple[float, float, float]
    placement: Placement
    observe_eye: tuple[float, float, float]
    observe_target: tuple[float, float, float]
    light: float
    file: str
    success: str = "bin"
    interior: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None


def _read_bins(r: Reader, data: YMap) -> list[BinSpec]:
    """The ``bins`` list (``class`` or ``classes``, ``at``, optional ``name``), or none for ``auto``."""
    if data.get("bins") == "auto":
        return []
    entries: list[tuple[str | None, tuple[str, ...], tuple[float, float]]] = []
    for where, item in r.mappings(data, "bins", ("name", "class", "classes", "at")):
        if "class" in item and "classes" in item:
            r.error(item.mark, where, "give 'class' or 'classes', not both")
        if "classes" in item:
            value = item["classes"]
            if not isinstance(value, list) or not value or not all(isinstance(c, str) and c and c != ANY_CLASS for c in value):
                r.error(item.value_marks["classes"], f"{where}.classes", f"must be a non-empty list of class names, got {value!r}")
                value = []
            classes = tuple(str(c) for c in value)
        else:
            cls = r.get(item, "class", where, "str", ANY_CLASS) or ANY_CLASS
            classes = () if cls == ANY_CLASS else (cls,)
        name = r.get(item, "name", where, "str", None)
        entries.append((name, classes, r.get(item, "at", where, "vector", length=2) or (0, 0)))
    names = bin_names([(n, c) for n, c, _ in entries])
    for n in sorted({n for n in names if names.count(n) > 1}):
        r.error(data.value_marks.get("bins", data.mark), "bins", f"bin name {n!r} is given more than once")
    return [BinSpec(n, c, tuple(at)) for n, (_, c, at) in zip(names, entries)]  # type: ignore[arg-type]


def scene_path(name_or_path: str | Path) -> Path:
    """The file of a packaged scene name, or the given path."""
    if str(name_or_path) in PACKAGED:
        return Path(str(resources.files("hal.sim").joinpath("scenes", f"{name_or_path}.yaml")))
    return Path(name_or_path)


def load_scene(name_or_path: str | Path) -> SceneSpec:
    """Load and validate a scene by packaged name (``tabletop``, ``printer``) or path.

    Raises:
        SceneError: the file is missing or malformed (every problem, located).
    """
    path = scene_path(name_or_path)
    file = str(name_or_path) if str(name_or_path) in PACKAGED else str(path)
    if not path.is_file():
        known = ", ".join(PACKAGED)
        raise SceneError([Diagnostic(file, 0, 0, "", f"no scene file '{path}' (packaged scenes: {known})")])
    try:
        data = load_yaml(path.read_text(encoding="utf-8"), file)
    except FileErrors as exc:
        raise SceneError(exc.diagnostics) from None
    r = Reader(file)
    if not isinstance(data, YMap):
        raise SceneError([Diagnostic(file, 1, 1, "", "a scene file is a mapping")])
    r.check_keys(data, "", ("name", "description", "furniture", "bins", "bin_size", "placement", "observe", "light", "success", "interior"))
    name = r.get(data, "name", "", "str")
    description = r.get(data, "description", "", "str", "")
    furniture = []
    for where, item in r.mappings(data, "furniture", ("name", "box", "mesh", "scale", "at", "rgba")):
        mesh = None
        if "mesh" in item:
            mesh_name = r.get(item, "mesh", where, "str")
            if mesh_name is not None:
                mesh = str((path.parent / mesh_name).resolve())
                if not Path(mesh).is_file():
                    r.error(item.value_marks["mesh"], f"{where}.mesh", f"mesh file '{mesh_name}' not found (looked for {mesh})")
            box = (1.0, 1.0, 1.0)
        else:
            box = r.get(item, "box", where, "vector", length=3)
            if box is not None and min(box) <= 0:
                r.error(item.value_marks["box"], f"{where}.box", f"extents must be positive, got {list(box)}")
        furniture.append(FurnitureBox(r.get(item, "name", where, "str") or where, box or (1, 1, 1), r.get(item, "at", where, "vector", length=3) or (0, 0, 0),
                                      r.get(item, "rgba", where, "vector", (0.7, 0.7, 0.7, 1.0), length=4) or (0.7, 0.7, 0.7, 1.0),
                                      mesh, r.get(item, "scale", where, "float", 1.0) or 1.0))
    bins = _read_bins(r, data)
    bin_size = r.get(data, "bin_size", "", "vector", (0.17, 0.17, 0.06), length=3)
    placement = None
    pm = data.get("placement")
    if not isinstance(pm, YMap):
        r.error(data.value_marks.get("placement", data.mark), "placement", "missing or not a mapping {lo, hi, z, min_separation, count}")
    else:
        r.check_keys(pm, "placement", ("lo", "hi", "z", "min_separation", "count"))
        lo, hi = r.get(pm, "lo", "placement", "vector", length=2), r.get(pm, "hi", "placement", "vector", length=2)
        if lo is not None and hi is not None and not (lo[0] < hi[0] and lo[1] < hi[1]):
            r.error(pm.mark, "placement", f"lo {list(lo)} must be below hi {list(hi)} in x and y")
        count = r.get(pm, "count", "placement", "int", 1)
        if count is not None and count < 1:
            r.error(pm.value_marks["count"], "placement.count", f"must be at least 1, got {count}")
        placement = Placement(lo or (0, 0), hi or (1, 1), r.get(pm, "z", "placement", "float", 0.0) or 0.0,
                              r.get(pm, "min_separation", "placement", "float", 0.1) or 0.1, count or 1)
    ob = data.get("observe")
    eye = target = None
    if not isinstance(ob, YMap):
        r.error(data.value_marks.get("observe", data.mark), "observe", "missing or not a mapping {eye, target}")
    else:
        r.check_keys(ob, "observe", ("eye", "target"))
        eye, target = r.get(ob, "eye", "observe", "vector", length=3), r.get(ob, "target", "observe", "vector", length=3)
    light = r.get(data, "light", "", "float", 1.0)
    if light is not None and not 0.0 <= light <= 1.0:
        r.error(data.value_marks["light"], "light", f"must be between 0 and 1, got {light}")
    success = r.get(data, "success", "", "str", "bin")
    interior = None
    if success not in ("bin", "removed", None):
        r.error(data.value_marks["success"], "success", f"must be 'bin' or 'removed', got {success!r}")
    im = data.get("interior")
    if isinstance(im, YMap):
        r.check_keys(im, "interior", ("lo", "hi"))
        lo3, hi3 = r.get(im, "lo", "interior", "vector", length=3), r.get(im, "hi", "interior", "vector", length=3)
        interior = (lo3, hi3) if lo3 and hi3 else None
    elif im is not None:
        r.error(data.value_marks["interior"], "interior", "must be a mapping {lo, hi}")
    if success == "removed" and interior is None and "interior" not in data:
        r.error(data.mark, "interior", "success 'removed' needs 'interior: {lo: [x, y, z], hi: [x, y, z]}', the box the object must leave")
    if r.diags:
        raise SceneError(r.diags)
    assert placement is not None and eye is not None and target is not None
    return SceneSpec(name, description, tuple(furniture), tuple(bins), bin_size, placement, eye, target, float(light), file,
                     success or "bin", interior)
