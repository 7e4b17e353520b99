"""Scenes as data: furniture boxes, bins, an object placement region, an observation pose, light.

The packaged scenes are ``tabletop``, ``printer``, and the clutter scenes ``pile`` and ``packed`` (``hal/sim/scenes/*.yaml``);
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
      kind: spread                  # spread (the default), pile or packed: see below
      lo: [0.38, -0.22]
      hi: [0.66, 0.22]
      z: 0.0                        # height of the surface they rest on
      min_separation: 0.13          # between object centres
      count: 4                      # objects on the surface (the target and distractors)
    observe: {eye: [0.52, 0.0, 0.58], target: [0.52, 0.0, 0.0]}   # where the camera looks from and at
    light: 1.0                      # 0 (dark) to 1 (full light)
    success: bin                    # bin: the object ends in its class' bin; removed: held outside `interior`, or in a bin
    interior: {lo: [0.55, -0.22, 0.06], hi: [0.97, 0.22, 0.54]}   # for `removed`: the box it must leave
    stack:                          # objects laid on others once the placement has come to rest (see below)
      - {object: part_3, lies_on: gear_box, offset: [0.0, 0.0], yaw: 0.0}

Clutter placements follow VGN's protocol (Breyer et al., CoRL 2020, ``vgn/simulation.py``), its dimensions scaled by
:data:`CLUTTER_SCALE`, the 2F-140's finger depth over the Panda's (0.065 / 0.05 m)::

    placement: {kind: pile, count: 5}      # lo, hi: the workspace, default a CLUTTER_WORKSPACE square under observe's eye
    placement: {kind: packed, count: 5, lo: [0.325, -0.195], hi: [0.715, 0.195], z: 0.0, attempts: 15}

- ``pile``: a box (``box: [inner x, inner y, wall height]``, default :data:`PILE_BOX_FRACTION` of the workspace and
  :data:`PILE_BOX_HEIGHT`) stands centred in the workspace; ``count`` objects are dropped into it one by one, each at a
  random orientation from ``drop_height`` above the surface (default :data:`PILE_DROP_HEIGHT`) over the workspace's
  middle third, each given up to a second to come to rest; then the box is taken away.
- ``packed``: objects stand upright (their resting face down, a random yaw) at random over the middle
  :data:`PACKED_REGION` of the workspace, 2 mm above the surface; one that would touch another is taken away and tried
  elsewhere, up to ``attempts`` tries in all (default 12, VGN's, or 3 per object if that is more).

Then the world waits until every object is at rest (:func:`hal.sim.world.SimWorld.wait_until_rest`) and takes away
those that leave the workspace as they leave (their centre outside ``lo``-``hi``, or 2 cm below the surface): the
objects placed are those that remain
(:meth:`hal.sim.world.GroundTruth.placement`).  A round draws ``count`` distinct classes of the object set (a bin per
class; a target named by class is one object): a count above the set's classes is an error at ``placement.count``.

``stack`` lays objects on others, in the file's order, once the placement has come to rest: a covered target, as in
a pile, but chosen.  ``object`` and ``lies_on`` (not ``on``, which YAML reads as true) are instance names (a class's
first object is named by its class); both must be among the objects placed (a drawn placement places them first).
``object`` is lifted over ``lies_on``, its origin ``offset`` (x, y, metres, default 0, 0) from that object's origin
along that object's own x and y axes, turned to that object's yaw plus ``yaw`` (radians; default: it keeps its own),
and let go with its lowest point :data:`STACK_DROP_GAP` above that object's highest; then the world waits until
everything rests again.  An object that does not come to rest touching the one below is an error at ``stack[i]``
(change the offset or the yaw, or lay it on another object).

Besides each value's type, a scene is checked as geometry (:func:`check_geometry`), every problem located: the bins
have a positive size, stand apart, clear of the placement region and of the furniture, within the arm's reach, and no
class has two; the placement region lies in reach and holds its ``count`` objects ``min_separation`` apart (a clutter workspace: its box
fits in it, and the camera at ``observe`` sees all of it); the camera's eye is away from its target, above it, and a pose
the arm reaches; furniture sizes and mesh scales are positive.

Every class of the object set gets a bin (:func:`hal.sim.bins.assign_bins`): the one that names it; else
a bin named for a class the set does not have, in the file's order (a set of the user's own classes
takes over the packaged scenes' bins); else the ``any`` bins, spread over the classes in turn; else a
bin laid out for it on the table beside the others, where the arm reaches its drop pose, out of the
camera's view at ``observe`` and clear of the placement region and of the way from the robot to it.
``bins: auto`` (or ``bins: []``) names none: the cell lays out one bin per class.  A bin's name
(``name``, default its class, ``any_2`` for a second ``any``) is unique; a laid-out bin is ``auto_N``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from bt_grasp.specs import D435, ROBOTIQ_2F140, D435Spec
from bt_grasp.yamlsrc import Diagnostic, FileErrors, Mark, Reader, YMap, load_yaml, read_source
from hal.interfaces import bin_names, read_bin_classes

PACKAGED = ("tabletop", "printer", "pile", "packed")
#: A bin's inner extents (x, y) and its wall height, metres: what a dropped object fits in and the arm reaches over.
BIN_EXTENTS = (0.05, 1.0)
BIN_HEIGHT = (0.01, 0.5)
#: Horizontal distance from the robot's base axis, metres, at which the arm works: a placement corner, a bin's centre,
#: the camera's eye (the UR5 reaches 0.85 m; it cannot work over its own base).
REACH = (0.15, 0.85)
#: Most objects a scene may place.
MAX_COUNT = 50
#: How a placement puts its objects down: at random without overlap (the default), dropped into a box, or standing close.
PLACEMENT_KINDS = ("spread", "pile", "packed")
#: VGN's clutter dimensions are for the Panda hand's 0.05 m finger depth; ours are scaled by the 2F-140's (its pads' length).
CLUTTER_SCALE = ROBOTIQ_2F140.pad_length / 0.05
#: Side of the default clutter workspace, metres: VGN's six finger depths (0.30 m for the Panda).
CLUTTER_WORKSPACE = 6 * ROBOTIQ_2F140.pad_length
#: A pile's box, inner side over the workspace's: VGN sets its box 2 cm inside each side of its 0.30 m workspace (0.26 / 0.30).
PILE_BOX_FRACTION = 0.26 / 0.30
#: A pile's box wall height, metres (VGN's box file ships with its data, not its code: our choice, half its side).
PILE_BOX_HEIGHT = 0.5 * 0.26 * CLUTTER_SCALE
#: Height above the surface from which a pile's objects are dropped, metres (VGN: 0.2 m).
PILE_DROP_HEIGHT = 0.2 * CLUTTER_SCALE
#: Where a pile's objects are dropped and a packed set's stand, as fractions of the workspace on each axis (VGN: the middle
#: third; 0.08 to 0.22 m of 0.30 m).
PILE_DROP_REGION = (1 / 3, 2 / 3)
PACKED_REGION = (0.08 / 0.30, 0.22 / 0.30)
#: Tries at a packed placement in all (VGN's), unless 3 per object is more.
PACKED_ATTEMPTS = 12
#: Gap between an object laid on another (``stack``) and the top of the one below when it is let go, metres.
STACK_DROP_GAP = 0.005
_KIND_KEYS = {"spread": ("min_separation",), "pile": ("box", "drop_height"), "packed": ("attempts",)}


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
    """Where and how ``count`` objects are placed, base frame, metres.

    ``spread``: at random in the rectangle ``lo``-``hi`` (x, y) on the surface at height ``z``, centres
    ``min_separation`` apart.  ``pile`` and ``packed`` (VGN's clutter, see the module's description): ``lo``-``hi`` is the
    workspace; a pile is dropped into a ``box`` (inner x, inner y, wall height) from ``drop_height`` above ``z``; a
    packed set stands upright, placed in at most ``attempts`` tries.
    """

    lo: tuple[float, float]
    hi: tuple[float, float]
    z: float
    min_separation: float
    count: int
    kind: str = "spread"
    box: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drop_height: float = PILE_DROP_HEIGHT
    attempts: int = PACKED_ATTEMPTS

    @property
    def clutter(self) -> bool:
        """A pile or packed placement (VGN's protocol): objects may touch, and those that leave the workspace are removed."""
        return self.kind != "spread"

    @property
    def centre(self) -> tuple[float, float]:
        """The region's centre (x, y)."""
        return ((self.lo[0] + self.hi[0]) / 2, (self.lo[1] + self.hi[1]) / 2)

    def subregion(self, fractions: tuple[float, float]) -> tuple[tuple[float, float], tuple[float, float]]:
        """The part of the region from ``fractions[0]`` to ``fractions[1]`` of it on each axis, as (lo, hi)."""
        a, b = fractions
        return ((self.lo[0] + a * (self.hi[0] - self.lo[0]), self.lo[1] + a * (self.hi[1] - self.lo[1])),
                (self.lo[0] + b * (self.hi[0] - self.lo[0]), self.lo[1] + b * (self.hi[1] - self.lo[1])))


@dataclass(frozen=True)
class StackSpec:
    """An object laid on another once the placement rests (``stack``): instance ``object`` on instance ``lies_on``, its
    origin ``offset`` (x, y, metres) from that one's along its x and y axes, turned to its yaw plus ``yaw`` radians
    (None: it keeps its own yaw)."""

    object: str
    lies_on: str
    offset: tuple[float, float] = (0.0, 0.0)
    yaw: float | None = None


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
    stack: tuple[StackSpec, ...] = ()
    """Objects laid on others once the placement rests, in order (:class:`StackSpec`)."""
    marks: dict[str, Mark] = field(default_factory=dict, compare=False, repr=False)
    """Where the file gives ``placement``, ``observe``, ``bins`` (and ``bins[i]``): for the errors found when the cell is built."""

    def error(self, key: str, message: str) -> "SceneError":
        """A :class:`SceneError` at the file's ``key`` (its top when the file does not give it)."""
        mark = self.marks.get(key) or self.marks.get(key.split("[")[0].split(".")[0]) or Mark(self.file, 1, 1)
        return SceneError([Diagnostic(self.file, mark.line, mark.column, key, message)])


def _read_bins(r: Reader, data: YMap, marks: dict[str, Mark]) -> list[BinSpec]:
    """The ``bins`` list (``class`` or ``classes``, ``at``, optional ``name``), or none for ``auto``."""
    if data.get("bins") == "auto":
        return []
    if isinstance(data.get("bins"), str):
        r.error(data.value_marks["bins"], "bins", f"must be a list of bins or 'auto', got {data['bins']!r:.40}")
        return []
    entries: list[tuple[str | None, tuple[str, ...], tuple[float, float]]] = []
    for where, item in r.mappings(data, "bins", ("name", "class", "classes", "at")):
        marks[where] = item.mark
        classes = read_bin_classes(r, item, where)
        name = r.get(item, "name", where, "str", None)
        entries.append((name, classes, r.get(item, "at", where, "vector", length=2) or (0, 0)))
    names = bin_names([(n, c) for n, c, _ in entries])
    for n in sorted({n for n in names if names.count(n) > 1}):
        r.error(data.value_marks.get("bins", data.mark), "bins", f"bin name {n!r} is given more than once")
    return [BinSpec(n, c, tuple(at)) for n, (_, c, at) in zip(names, entries)]  # type: ignore[arg-type]


def _read_stack(r: Reader, data: YMap, marks: dict[str, Mark]) -> list[StackSpec]:
    """The ``stack`` list: each entry's ``object`` and ``lies_on`` (two different objects; an object laid once), its ``offset``
    and ``yaw``, checked and located."""
    out: list[StackSpec] = []
    laid: dict[str, str] = {}
    for where, item in r.mappings(data, "stack", ("object", "lies_on", "offset", "yaw")):
        marks[where] = item.mark
        if True in item:
            r.error(item.key_marks.get(True, item.mark), where, "YAML reads the key 'on' as true: write 'lies_on: NAME'")
        marks.update({f"{where}.{k}": v for k, v in item.value_marks.items() if isinstance(k, str)})
        top, below = r.get(item, "object", where, "str"), r.get(item, "lies_on", where, "str")
        offset = r.get(item, "offset", where, "vector", (0.0, 0.0), length=2)
        if offset is not None and math.hypot(*offset) > 0.2:
            r.error(item.value_marks["offset"], f"{where}.offset", f"must be within 0.2 m of the object below (x, y, metres), got {list(offset)}")
        yaw = r.get(item, "yaw", where, "float", None)
        if yaw is not None and abs(yaw) > 2 * math.pi:
            r.error(item.value_marks["yaw"], f"{where}.yaw", f"must be from -2 pi to 2 pi radians, got {yaw}")
        if top is not None and top == below:
            r.error(item.value_marks["lies_on"], f"{where}.lies_on", f"'{top}' cannot lie on itself: name another object")
        elif top is not None and top in laid:
            r.error(item.value_marks["object"], f"{where}.object", f"'{top}' is already laid on something ({laid[top]}): an object is laid once")
        if top is not None and below is not None:
            laid.setdefault(top, where)
            out.append(StackSpec(top, below, tuple(offset or (0.0, 0.0)), yaw))  # type: ignore[arg-type]
    return out


def _read_placement(r: Reader, pm: YMap) -> dict:
    """The ``placement`` mapping's values, each checked and located; a clutter kind's defaults are filled in by :func:`_placement`."""
    kind = r.get(pm, "kind", "placement", "str", "spread")
    if kind is not None and kind not in PLACEMENT_KINDS:
        r.error(pm.value_marks["kind"], "placement.kind", f"must be {', '.join(PLACEMENT_KINDS[:-1])} or {PLACEMENT_KINDS[-1]}, got {kind!r:.40}")
        kind = None
    r.check_keys(pm, "placement", ("kind", "lo", "hi", "z", "count") + tuple(k for keys in _KIND_KEYS.values() for k in keys))
    for other, keys in _KIND_KEYS.items():
        for key in keys:
            if kind is not None and other != kind and key in pm:
                r.error(pm.key_marks.get(key, pm.mark), f"placement.{key}", f"applies to a {other} placement, not to kind {kind!r}")
    clutter = kind in ("pile", "packed")
    lo = r.get(pm, "lo", "placement", "vector", None if clutter else ..., length=2)
    hi = r.get(pm, "hi", "placement", "vector", None if clutter else ..., length=2)
    if (lo is None) != (hi is None) and clutter:
        r.error(pm.mark, "placement", "give both 'lo' and 'hi' (the workspace), or neither for the default square under observe's eye")
    if lo is not None and hi is not None and not (lo[0] < hi[0] and lo[1] < hi[1]):
        r.error(pm.mark, "placement", f"lo {list(lo)} must be below hi {list(hi)} in x and y")
    count = r.get(pm, "count", "placement", "int", 1)
    if count is not None and count < 1:
        r.error(pm.value_marks["count"], "placement.count", f"must be at least 1, got {count}")
    elif count is not None and count > MAX_COUNT:
        r.error(pm.value_marks["count"], "placement.count", f"must be at most {MAX_COUNT}, got {count}")
    separation = r.get(pm, "min_separation", "placement", "float", 0.1)
    if separation is not None and not separation > 0:
        r.error(pm.value_marks["min_separation"], "placement.min_separation", f"must be positive (metres between object centres), got {separation}")
    z = r.get(pm, "z", "placement", "float", 0.0)
    if z is not None and not -0.2 <= z <= 1.0:
        r.error(pm.value_marks["z"], "placement.z", f"must be a surface height from -0.2 to 1.0 m, got {z}")
    box = r.get(pm, "box", "placement", "vector", None, length=3)
    if box is not None and not min(box) > 0:
        r.error(pm.value_marks["box"], "placement.box", f"a pile's box (inner x, inner y, wall height) must be positive, got {list(box)}")
        box = None
    drop = r.get(pm, "drop_height", "placement", "float", PILE_DROP_HEIGHT)
    if drop is not None and not 0.05 <= drop <= 1.0:
        r.error(pm.value_marks["drop_height"], "placement.drop_height", f"must be 0.05 to 1.0 m above the surface, got {drop}")
    attempts = r.get(pm, "attempts", "placement", "int", None)
    if attempts is not None and count is not None and not count <= attempts <= 100 * MAX_COUNT:
        r.error(pm.value_marks["attempts"], "placement.attempts", f"must be from count ({count}) to {100 * MAX_COUNT} tries, got {attempts}")
    return {"kind": kind or "spread", "lo": lo, "hi": hi, "z": z if z is not None else 0.0, "min_separation": separation or 0.1,
            "count": count or 1, "box": box, "drop_height": drop or PILE_DROP_HEIGHT, "attempts": attempts}


def _placement(fields: dict, observe_eye: tuple[float, float, float]) -> Placement:
    """A :class:`Placement` from the checked values: a clutter workspace defaults to a :data:`CLUTTER_WORKSPACE` square
    centred under the camera's eye (a camera looking down and back, as the wrist camera must for its fingers to hide none
    of the workspace, sees it there), a pile's box to :data:`PILE_BOX_FRACTION` of it, the attempts to VGN's."""
    kind, lo, hi = fields["kind"], fields["lo"], fields["hi"]
    if lo is None or hi is None:
        half = CLUTTER_WORKSPACE / 2
        lo = (observe_eye[0] - half, observe_eye[1] - half)
        hi = (observe_eye[0] + half, observe_eye[1] + half)
        lo, hi = (round(lo[0], 6), round(lo[1], 6)), (round(hi[0], 6), round(hi[1], 6))
    box = fields["box"] or (round(PILE_BOX_FRACTION * (hi[0] - lo[0]), 6), round(PILE_BOX_FRACTION * (hi[1] - lo[1]), 6), round(PILE_BOX_HEIGHT, 6))
    attempts = fields["attempts"] or max(PACKED_ATTEMPTS, 3 * fields["count"])
    return Placement(tuple(lo), tuple(hi), fields["z"], fields["min_separation"], fields["count"], kind,  # type: ignore[arg-type]
                     tuple(box) if kind == "pile" else (0.0, 0.0, 0.0), fields["drop_height"], attempts)  # type: ignore[arg-type]


def scene_path(name_or_path: str | Path) -> Path:
    """The file of a packaged scene name, or the given path."""
    if str(name_or_path) in PACKAGED:
        return Path(str(resources.files("hal.sim").joinpath("scenes", f"{name_or_path}.yaml")))
    return Path(name_or_path)


def load_scene(name_or_path: str | Path) -> SceneSpec:
    """Load and validate a scene by packaged name (:data:`PACKAGED`) or path.

    Raises:
        SceneError: the file is missing or malformed, or its geometry impossible (every problem, located).
    """
    path = scene_path(name_or_path)
    file = str(name_or_path) if str(name_or_path) in PACKAGED else str(path)
    if not path.exists() and not path.is_symlink():
        known = ", ".join(PACKAGED)
        raise SceneError([Diagnostic(file, 0, 0, "", f"no scene file '{path}' (packaged scenes: {known})")])
    try:
        data = load_yaml(read_source(path, "scene file", file), file)
    except FileErrors as exc:
        raise SceneError(exc.diagnostics) from None
    r = Reader(file)
    if not isinstance(data, YMap):
        raise SceneError([Diagnostic(file, 1, 1, "", "a scene file is a mapping (see hal/sim/scenes/tabletop.yaml)")])
    marks: dict[str, Mark] = {key: data.value_marks.get(key, data.mark) for key in data if isinstance(key, str)}
    r.check_keys(data, "", ("name", "description", "furniture", "bins", "bin_size", "placement", "observe", "light", "success", "interior",
                          "stack"))
    name = r.get(data, "name", "", "str")
    description = r.get(data, "description", "", "str", "")
    furniture = []
    for where, item in r.mappings(data, "furniture", ("name", "box", "mesh", "scale", "at", "rgba")):
        marks[where] = item.mark
        mesh = None
        if "mesh" in item:
            mesh_name = r.get(item, "mesh", where, "str")
            if mesh_name is not None:
                mesh = str((path.parent / mesh_name).resolve())
                if Path(mesh).is_dir():
                    r.error(item.value_marks["mesh"], f"{where}.mesh", f"mesh '{mesh_name}' is a folder, not a mesh file (looked at {mesh})")
                elif not Path(mesh).is_file():
                    r.error(item.value_marks["mesh"], f"{where}.mesh", f"mesh file '{mesh_name}' not found (looked for {mesh})")
                elif Path(mesh).suffix.lower() not in (".obj", ".stl"):
                    r.error(item.value_marks["mesh"], f"{where}.mesh", f"mesh file '{mesh_name}' is not an OBJ or STL file")
            box = (1.0, 1.0, 1.0)
        else:
            box = r.get(item, "box", where, "vector", length=3)
            if box is not None and min(box) <= 0:
                r.error(item.value_marks["box"], f"{where}.box", f"extents must be positive, got {list(box)}")
        scale = r.get(item, "scale", where, "float", 1.0)
        if scale is not None and not scale > 0:
            r.error(item.value_marks["scale"], f"{where}.scale", f"must be positive, got {scale}")
        rgba = r.get(item, "rgba", where, "vector", (0.7, 0.7, 0.7, 1.0), length=4)
        if rgba is not None and not all(0.0 <= c <= 1.0 for c in rgba):
            r.error(item.value_marks["rgba"], f"{where}.rgba", f"each of red, green, blue, alpha must be between 0 and 1, got {list(rgba)}")
        furniture.append(FurnitureBox(r.get(item, "name", where, "str") or where, box or (1, 1, 1), r.get(item, "at", where, "vector", length=3) or (0, 0, 0),
                                      rgba or (0.7, 0.7, 0.7, 1.0), mesh, scale or 1.0))
    bins = _read_bins(r, data, marks)
    bin_size = r.get(data, "bin_size", "", "vector", (0.17, 0.17, 0.06), length=3)
    pm = data.get("placement")
    placement_fields: dict | None = None
    if not isinstance(pm, YMap):
        r.error(data.value_marks.get("placement", data.mark), "placement", "missing or not a mapping {kind, lo, hi, z, min_separation, count}")
    else:
        marks["placement"] = pm.mark
        marks.update({f"placement.{k}": v for k, v in pm.value_marks.items() if isinstance(k, str)})
        placement_fields = _read_placement(r, pm)
    ob = data.get("observe")
    eye = target = None
    if not isinstance(ob, YMap):
        r.error(data.value_marks.get("observe", data.mark), "observe", "missing or not a mapping {eye, target}")
    else:
        marks["observe"] = ob.mark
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
        if lo3 and hi3 and not all(a < b for a, b in zip(lo3, hi3)):
            r.error(im.mark, "interior", f"lo {list(lo3)} must be below hi {list(hi3)} on every axis")
        interior = (lo3, hi3) if lo3 and hi3 else None
    elif im is not None:
        r.error(data.value_marks["interior"], "interior", "must be a mapping {lo, hi}")
    if success == "removed" and interior is None and "interior" not in data:
        r.error(data.mark, "interior", "success 'removed' needs 'interior: {lo: [x, y, z], hi: [x, y, z]}', the box the object must leave")
    stack = _read_stack(r, data, marks)
    if r.diags:
        raise SceneError(r.diags)
    assert placement_fields is not None and eye is not None and target is not None
    placement = _placement(placement_fields, eye)
    spec = SceneSpec(name, description, tuple(furniture), tuple(bins), bin_size, placement, eye, target, float(light), file,
                     success or "bin", interior, tuple(stack), marks)
    problems = check_geometry(spec)
    if problems:
        raise SceneError(problems)
    return spec


def check_geometry(scene: SceneSpec) -> list[Diagnostic]:
    """What makes a scene impossible to build or to pick in, each located at its key (see the module's description)."""
    out: list[Diagnostic] = []

    def error(key: str, message: str) -> None:
        out.extend(scene.error(key, message).diagnostics)

    sx, sy, h = scene.bin_size
    if not (BIN_EXTENTS[0] <= sx <= BIN_EXTENTS[1] and BIN_EXTENTS[0] <= sy <= BIN_EXTENTS[1]) or not BIN_HEIGHT[0] <= h <= BIN_HEIGHT[1]:
        error("bin_size", f"a bin's inner extents must be {BIN_EXTENTS[0]:g} to {BIN_EXTENTS[1]:g} m and its wall {BIN_HEIGHT[0]:g} to "
                          f"{BIN_HEIGHT[1]:g} m high, got {list(scene.bin_size)}")
        sx = sy = 0.0
    named: dict[str, int] = {}
    for i, b in enumerate(scene.bins):
        where = f"bins[{i}]"
        for c in b.classes:
            if c in named:
                error(where, f"class '{c}' has two bins (bins[{named[c]}] and bins[{i}]): a class goes to one bin")
            named.setdefault(c, i)
        distance = math.hypot(*b.at)
        if not REACH[0] <= distance <= REACH[1]:
            error(where, f"bin '{b.name}' at {list(b.at)} is {distance:.2f} m from the robot's base axis: the arm drops from "
                         f"{REACH[0]:g} to {REACH[1]:g} m")
        for j, other in enumerate(scene.bins[:i]):
            if abs(b.at[0] - other.at[0]) < sx and abs(b.at[1] - other.at[1]) < sy:
                error(where, f"bin '{b.name}' at {list(b.at)} overlaps bin '{other.name}' at {list(other.at)} (bins are {sx:g} x {sy:g} m)")
        pl = scene.placement
        if sx and b.at[0] + sx / 2 > pl.lo[0] and b.at[0] - sx / 2 < pl.hi[0] and b.at[1] + sy / 2 > pl.lo[1] and b.at[1] - sy / 2 < pl.hi[1]:
            error(where, f"bin '{b.name}' at {list(b.at)} stands in the placement region {list(pl.lo)} to {list(pl.hi)}")
        for f in scene.furniture:
            if f.mesh is None and f.at[2] + f.size[2] / 2 > 0.002 and f.at[2] - f.size[2] / 2 < h \
                    and abs(b.at[0] - f.at[0]) < (sx + f.size[0]) / 2 and abs(b.at[1] - f.at[1]) < (sy + f.size[1]) / 2:
                error(where, f"bin '{b.name}' at {list(b.at)} stands inside the furniture '{f.name}'")
    pl = scene.placement
    corners = [(x, y) for x in (pl.lo[0], pl.hi[0]) for y in (pl.lo[1], pl.hi[1])]
    far = max(corners, key=lambda c: math.hypot(*c))
    if math.hypot(*far) > REACH[1]:
        error("placement", f"the placement region reaches {list(far)}, {math.hypot(*far):.2f} m from the robot's base axis: out of the "
                           f"arm's {REACH[1]:g} m reach")
    if all(abs(x) < REACH[0] and abs(y) < REACH[0] for x, y in corners):
        error("placement", f"the placement region {list(pl.lo)} to {list(pl.hi)} lies over the robot's base")
    fits = (math.floor((pl.hi[0] - pl.lo[0]) / pl.min_separation) + 1) * (math.floor((pl.hi[1] - pl.lo[1]) / pl.min_separation) + 1)
    if pl.kind == "pile" and (pl.box[0] > pl.hi[0] - pl.lo[0] or pl.box[1] > pl.hi[1] - pl.lo[1]):
        error("placement.box", f"the pile's box {list(pl.box)} is wider than the workspace ({pl.hi[0] - pl.lo[0]:.3g} x "
                               f"{pl.hi[1] - pl.lo[1]:.3g} m): the objects would fall outside it")
    if pl.clutter:
        pass  # objects may touch: the box or the packing decides how many fit, and the world reports how many did
    elif pl.count > fits:
        error("placement", f"{pl.count} objects {pl.min_separation:g} m apart do not fit in the placement region "
                           f"({pl.hi[0] - pl.lo[0]:.3g} x {pl.hi[1] - pl.lo[1]:.3g} m holds {fits}): widen it, or lower count or min_separation")
    eye, target = scene.observe_eye, scene.observe_target
    gap = math.dist(eye, target)
    if gap < 0.1:
        error("observe", f"the eye {list(eye)} is {gap:.3f} m from its target {list(target)}: the camera must look from at least 0.1 m "
                         "(the D435 sees nothing nearer than about 0.2 m)")
    elif eye[2] <= target[2]:
        error("observe", f"the eye {list(eye)} must be above its target {list(target)}: the wrist camera looks down at the table")
    elif not REACH[0] <= math.hypot(eye[0], eye[1]) <= REACH[1] or not -0.1 <= eye[2] <= 1.0:
        error("observe", f"the eye {list(eye)} is out of the arm's reach")
    else:
        problem = observation_problem(scene) or (unseen_workspace(scene) if pl.clutter else "")
        if problem:
            error("observe", problem)
    return out


def unseen_workspace(scene: SceneSpec, camera: D435Spec = D435, samples: int = 9) -> str:
    """Why the wrist camera at ``observe`` does not see the whole placement region on its surface ("" when it does): a
    clutter round is judged on every object in the workspace, so a ``samples`` x ``samples`` grid over it, corners
    included, must fall in the colour image (the simulated camera's pinhole, :class:`hal.sim.devices.SimCamera`) and not
    behind the gripper's own fingers (:func:`bt_grasp.collision.own_gripper_depth`, at any opening)."""
    import numpy as np

    from bt_grasp.collision import own_gripper_depth
    from bt_grasp.geometry import invert, look_at

    pl = scene.placement
    T_cam_base = invert(look_at(np.array(scene.observe_eye), np.array(scene.observe_target)))
    f = (camera.height / 2) / math.tan(math.radians(camera.color_fov_deg[1]) / 2)
    K = np.array([[f, 0.0, (camera.width - 1) / 2], [0.0, f, (camera.height - 1) / 2], [0.0, 0.0, 1.0]])
    own = own_gripper_depth(K, (camera.height, camera.width), margin=0.0, camera=camera)
    x, y = np.meshgrid(np.linspace(pl.lo[0], pl.hi[0], samples), np.linspace(pl.lo[1], pl.hi[1], samples))
    points = np.column_stack([x.ravel(), y.ravel(), np.full(x.size, pl.z)])
    cam = points @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    depth = np.maximum(cam[:, 2], 1e-9)
    u, v = np.round(K[0, 0] * cam[:, 0] / depth + K[0, 2]).astype(int), np.round(K[1, 1] * cam[:, 1] / depth + K[1, 2]).astype(int)
    inside = (cam[:, 2] > 0) & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    seen = inside.copy()
    seen[inside] = own[v[inside], u[inside]] == 0
    if seen.all():
        return ""
    worst = points[np.flatnonzero(~seen)[0]]
    why = "behind the gripper's fingers" if inside[np.flatnonzero(~seen)[0]] else "outside the image"
    return (f"the camera at the eye {list(scene.observe_eye)} looking at {list(scene.observe_target)} does not see all of the workspace "
            f"{list(pl.lo)} to {list(pl.hi)}: {(~seen).sum()} of its {samples}x{samples} grid points, e.g. "
            f"{[round(float(c), 3) for c in worst[:2]]}, lie {why}: raise the eye or move its target, or shrink the workspace")


def observation_problem(scene: SceneSpec) -> str:
    """Why the arm cannot put the default wrist camera at the scene's ``observe`` pose ("" when it can)."""
    import numpy as np

    from bt_grasp.collision import camera_pose_in_grasp_frame, tcp_in_flange_frame
    from bt_grasp.geometry import invert, look_at
    from bt_grasp.kinematics import UR5Kinematics

    T_base_cam = look_at(np.array(scene.observe_eye), np.array(scene.observe_target))
    T_base_tcp = T_base_cam @ invert(camera_pose_in_grasp_frame())
    if not UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame()).ik(T_base_tcp).reachable[0]:
        return f"the arm cannot put the wrist camera at the eye {list(scene.observe_eye)} looking at {list(scene.observe_target)}: out of reach"
    return ""
