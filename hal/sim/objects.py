"""Objects to pick: six procedural stand-ins for the thesis' test classes, and user meshes by path.

Each default object is a compound of convex primitives (boxes and
cylinders), so its collision shape is stable in pybullet, and it keeps the
hard feature of the class it stands for:

==========  ===================================================================
bar_clamp   a C-shaped clamp: a bar with two jaws and a screw
gear_box    a housing with an input and an output shaft
nozzle      a tapered nozzle standing on a flange: small contact area at its tip
part_1      a machined U-shaped bracket
part_3      a stepped block with a boss
vase        a revolved vase with a narrow neck and a lip
==========  ===================================================================

All fit the 2F-140 (their graspable widths are 2 to 9 cm), weigh 0.1 to 0.5 kg,
and have a friction coefficient of 0.5 (plastic or aluminium against the
rubber pads, whose own coefficient multiplies it in Bullet).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bt_grasp.geometry import pose, rot_x, rot_y

#: Default class names, in the order the bins are laid out.
DEFAULT_CLASSES = ("bar_clamp", "gear_box", "nozzle", "part_1", "part_3", "vase")
#: Density of a user mesh whose folder's manifest gives none: solid plastic (PLA, ABS), kg/m^3.
DEFAULT_DENSITY = 1200.0
#: The manifest beside a folder of meshes: per class (file stem), or ``default``, its ``density`` in kg/m^3 or its
#: ``mass`` in kg (which then stands, whatever the volume), and what :mod:`hal.sim.families` notes of a part it made
#: (``family``, ``material``, ``size`` (m), ``seed``, ``split``, ``index``: read as information).
MANIFEST = "objects.yaml"
#: The keys a manifest's class entry may hold beside ``density`` and ``mass``: information, checked for their kind only.
MANIFEST_NOTES = {"family": "str", "material": "str", "size": "vector", "seed": "int", "split": "str", "index": "int"}


@dataclass(frozen=True)
class Piece:
    """One convex primitive of an object, in the object's frame (origin on its resting face's centre, z up).

    Attributes:
        kind: ``box`` (size = full extents) or ``cylinder`` (size = radius, length; axis along local z).
        size: metres.
        T_obj_piece: (4, 4) pose of the piece's centre.
    """

    kind: str
    size: tuple[float, ...]
    T_obj_piece: np.ndarray


@dataclass(frozen=True)
class ReferenceGrasp:
    """A known good grasp of an object class, for scripted picks in tests and benchmarks.

    Attributes:
        T_obj_grasp: (4, 4) grasp pose in the object frame (grasp frame: z
            approach, x closing); the listed ones approach from above.
        width: the object's width between the pads, metres.
    """

    T_obj_grasp: np.ndarray
    width: float


def _top_grasp(x: float, y: float, z: float, closing_along_y: bool, width: float) -> ReferenceGrasp:
    R = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # approach -z, closing +x
    if closing_along_y:
        R = R @ np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return ReferenceGrasp(pose(R, (x, y, z)), width)


@dataclass(frozen=True)
class ObjectSpec:
    """An object class to spawn.

    Attributes:
        name: the class name.
        pieces: its primitives (empty for a mesh object).
        mass: kilograms; for a mesh, None: its closed volume times ``density``.
        friction: lateral friction coefficient.
        mesh_path: a user mesh (OBJ or STL) instead of pieces; the simulator decomposes it into convex parts
            (:mod:`hal.sim.decompose`), and its mass and inertia come from its closed volume.
        scale: scale of the mesh.
        density: kg/m^3 of a mesh whose ``mass`` is None.
        grasps: known good grasps (ground truth for scripted picks; none for a user mesh).
    """

    name: str
    pieces: tuple[Piece, ...] = ()
    mass: float | None = 0.2
    friction: float = 0.5
    mesh_path: Path | None = None
    scale: float = 1.0
    grasps: tuple[ReferenceGrasp, ...] = ()
    density: float = DEFAULT_DENSITY

    def to_trimesh(self):  # type: ignore[no-untyped-def]
        """The object's surface as one trimesh mesh in its frame (for grasp labels and point clouds)."""
        import trimesh

        if self.mesh_path is not None:
            mesh = recentred(trimesh.load(self.mesh_path, force="mesh"))
            mesh.apply_scale(self.scale)
            return mesh
        meshes = []
        for p in self.pieces:
            if p.kind == "box":
                meshes.append(trimesh.creation.box(extents=p.size, transform=p.T_obj_piece))
            else:
                meshes.append(trimesh.creation.cylinder(radius=p.size[0], height=p.size[1], sections=24, transform=p.T_obj_piece))
        return trimesh.util.concatenate(meshes)


def recentred(mesh):  # type: ignore[no-untyped-def]
    """The mesh moved so that its lowest point is at z = 0 and its x-y centre at the origin (an object's frame)."""
    lo, hi = mesh.bounds
    mesh.apply_translation([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    return mesh


def _box(size: tuple[float, float, float], at: tuple[float, float, float], R: np.ndarray | None = None) -> Piece:
    return Piece("box", size, pose(R, at))


def _cyl(radius: float, length: float, at: tuple[float, float, float], R: np.ndarray | None = None) -> Piece:
    return Piece("cylinder", (radius, length), pose(R, at))


def default_objects() -> dict[str, ObjectSpec]:
    """The six default classes by name."""
    horizontal_x = rot_y(np.pi / 2)
    horizontal_y = rot_x(np.pi / 2)
    objects = [
        ObjectSpec("bar_clamp", (
            _box((0.14, 0.025, 0.02), (0.0, 0.0, 0.01)),           # the bar
            _box((0.02, 0.025, 0.07), (-0.06, 0.0, 0.045)),        # fixed jaw
            _box((0.02, 0.025, 0.055), (0.045, 0.0, 0.0375)),      # sliding jaw
            _cyl(0.006, 0.05, (0.045, 0.0, 0.075)),                # screw
        ), mass=0.30, grasps=(_top_grasp(-0.01, 0.0, 0.035, True, 0.025),)),
        ObjectSpec("gear_box", (
            _box((0.07, 0.055, 0.045), (0.0, 0.0, 0.0225)),
            _cyl(0.008, 0.04, (0.055, 0.0, 0.025), horizontal_x),   # output shaft
            _cyl(0.006, 0.03, (0.0, -0.04, 0.03), horizontal_y),    # input shaft
        ), mass=0.45, grasps=(_top_grasp(0.0, 0.0, 0.038, True, 0.055),)),
        ObjectSpec("nozzle", (
            _cyl(0.03, 0.012, (0.0, 0.0, 0.006)),                   # flange
            _cyl(0.02, 0.04, (0.0, 0.0, 0.032)),
            _cyl(0.014, 0.03, (0.0, 0.0, 0.067)),
            _cyl(0.008, 0.025, (0.0, 0.0, 0.0945)),                 # the tip
        ), mass=0.12, grasps=(_top_grasp(0.0, 0.0, 0.05, False, 0.04),)),
        ObjectSpec("part_1", (
            _box((0.08, 0.04, 0.012), (0.0, 0.0, 0.006)),           # base plate
            _box((0.012, 0.04, 0.05), (-0.034, 0.0, 0.037)),         # two uprights
            _box((0.012, 0.04, 0.05), (0.034, 0.0, 0.037)),
        ), mass=0.20, grasps=(_top_grasp(0.0, 0.0, 0.036, True, 0.04),)),
        ObjectSpec("part_3", (
            _box((0.09, 0.05, 0.02), (0.0, 0.0, 0.01)),
            _box((0.045, 0.05, 0.025), (-0.0225, 0.0, 0.0325)),      # the step
            _cyl(0.012, 0.02, (0.025, 0.0, 0.03)),                   # boss
        ), mass=0.35, grasps=(_top_grasp(-0.0225, 0.0, 0.04, True, 0.05),)),
        ObjectSpec("vase", (
            _cyl(0.035, 0.01, (0.0, 0.0, 0.005)),
            _cyl(0.042, 0.06, (0.0, 0.0, 0.04)),                     # body
            _cyl(0.03, 0.015, (0.0, 0.0, 0.0775)),                   # shoulder
            _cyl(0.016, 0.03, (0.0, 0.0, 0.1)),                      # narrow neck
            _cyl(0.024, 0.008, (0.0, 0.0, 0.119)),                   # lip
        ), mass=0.25, grasps=(_top_grasp(0.0, 0.0, 0.05, False, 0.084),)),
    ]
    return {o.name: o for o in objects}


def mesh_objects(directory: str | Path, scale: float = 1.0) -> dict[str, ObjectSpec]:
    """User meshes (``*.obj``, ``*.stl``) of a directory, one class per file named after its stem; each weighs its closed
    volume times its density, from the folder's manifest (:data:`MANIFEST`, ``{CLASS: {density: KG_M3}, default:
    {density: KG_M3}}``) or :data:`DEFAULT_DENSITY`, or the ``mass`` (kg) its manifest entry gives.

    Every mesh is checked as an object to pick (:func:`hal.sim.decompose.check_mesh`: readable, closed, finite, of a size
    the gripper can hold) before the set is returned, and two files of one class (``x.obj`` beside ``x.stl``) are refused.

    Raises:
        FileNotFoundError: the directory does not exist or holds no mesh.
        ValueError: a file instead of a folder; two meshes of one class; a mesh that cannot be an object
            (:class:`~hal.sim.decompose.MeshError`, naming the file and why); the manifest is malformed (its file and
            line named), or names a class that has no mesh.
    """
    from hal.interfaces import ANY_CLASS
    from hal.sim.decompose import MeshError, check_mesh

    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise ValueError(f"'{directory}' is a file, not a folder of meshes (give the folder that holds it)")
    if not directory.is_dir():
        raise FileNotFoundError(f"object directory '{directory}' does not exist")
    files = sorted(p for p in directory.iterdir() if p.suffix.lower() in (".obj", ".stl") and not p.name.startswith("."))
    if not files:
        raise FileNotFoundError(f"object directory '{directory}' has no .obj or .stl mesh")
    by_class: dict[str, list[Path]] = {}
    for p in files:
        by_class.setdefault(p.stem, []).append(p)
    twice = {c: ps for c, ps in by_class.items() if len(ps) > 1}
    if twice:
        c, ps = next(iter(sorted(twice.items())))
        raise ValueError(f"class '{c}' has {len(ps)} meshes ({', '.join(p.name for p in ps)}) in {directory}: one file a class; remove or rename one")
    for p in files:
        if p.stem == ANY_CLASS or not p.stem.strip() or any(c.isspace() or c in "/\\:" for c in p.stem):
            raise MeshError(f"mesh '{p}': its class name '{p.stem}' is {'reserved (bins of class any take every class)' if p.stem == ANY_CLASS else 'not a name'}: rename the file")
        repairs = check_mesh(p, scale)
        if repairs:
            import sys

            print(f"warning: mesh '{p}': {repairs} (check the mesh)", file=sys.stderr)
    densities, masses = _manifest(directory, [p.stem for p in files])
    return {p.stem: ObjectSpec(p.stem, mesh_path=p, scale=scale, mass=masses.get(p.stem),
                               density=densities.get(p.stem, densities.get("default", DEFAULT_DENSITY)))
            for p in files}


def _manifest(directory: Path, classes: list[str]) -> tuple[dict[str, float], dict[str, float]]:
    """The densities (kg/m^3) and masses (kg) of a mesh folder's manifest by class (densities also for ``default``), checked."""
    from bt_grasp.yamlsrc import Diagnostic, FileErrors, Reader, YMap, load_file

    path = directory / MANIFEST
    if not path.exists():
        return {}, {}
    data = load_file(path, "manifest")
    r = Reader(str(path))
    out: dict[str, float] = {}
    masses: dict[str, float] = {}
    if not isinstance(data, YMap):
        raise FileErrors([Diagnostic(str(path), 1, 1, "", "the manifest is a mapping of class (or default) to {density: KG_M3}")])
    for cls, entry in data.items():
        where = str(cls)
        if cls != "default" and cls not in classes:
            r.error(data.key_marks.get(cls, data.mark), where, f"no mesh of class '{cls}' in {directory} (classes: {', '.join(classes)})")
            continue
        if not isinstance(entry, YMap):
            r.error(data.value_marks.get(cls, data.mark), where, "must be a mapping {density: KG_M3} or {mass: KG}")
            continue
        r.check_keys(entry, where, ("density",) if cls == "default" else ("density", "mass", *MANIFEST_NOTES))
        density = r.get(entry, "density", where, "float", None)
        if density is not None and not 1.0 <= density <= 25_000.0:
            r.error(entry.value_marks["density"], f"{where}.density", f"must be a density in kg/m^3 from 1 to 25000, got {density}")
        elif density is not None:
            out[str(cls)] = float(density)
        mass = r.get(entry, "mass", where, "float", None) if cls != "default" else None
        if mass is not None and not 0.0 < mass <= 25.0:
            r.error(entry.value_marks["mass"], f"{where}.mass", f"must be a mass in kg above 0 and at most 25, got {mass}")
        elif mass is not None:
            masses[str(cls)] = float(mass)
        for key, kind in MANIFEST_NOTES.items():
            if key in entry:
                r.get(entry, key, where, kind, None, length=3)
        if density is None and mass is None:
            r.error(data.value_marks.get(cls, data.mark), where, "gives neither 'density' (kg/m^3) nor 'mass' (kg)")
    if r.diags:
        raise FileErrors(r.diags)
    return out, masses


def random_objects(count: int, seed: int = 0) -> dict[str, ObjectSpec]:
    """``count`` of pybullet_data's random objects (``random_urdfs/NNN``), chosen by ``seed`` among those whose mesh is a closed
    object the cell can pick, at the scale and mass of their URDFs."""
    import re

    import pybullet_data

    root = Path(pybullet_data.getDataPath()) / "random_urdfs"
    folders = sorted(p for p in root.iterdir() if p.is_dir() and (p / f"{p.name}.obj").is_file())
    if not 1 <= count <= len(folders):
        raise ValueError(f"random object count must be 1 to {len(folders)}, got {count}")
    from hal.sim.decompose import MeshError, check_mesh

    out = {}
    for i in np.random.default_rng([seed, 5]).permutation(len(folders)):  # in a seeded order, skipping the few that are not closed
        folder = folders[i]
        urdf = (folder / f"{folder.name}.urdf").read_text()
        scale = re.search(r'scale="([0-9.eE+-]+)', urdf)
        mesh = folder / f"{folder.name}.obj"
        try:
            check_mesh(mesh, float(scale.group(1)) if scale else 1.0)
        except MeshError:
            continue
        mass = re.search(r'<mass value="([0-9.eE+-]+)', urdf)
        name = f"random_{folder.name}"
        out[name] = ObjectSpec(name, mesh_path=mesh, scale=float(scale.group(1)) if scale else 1.0, mass=float(mass.group(1)) if mass else 0.1)
        if len(out) == count:
            break
    if len(out) < count:
        raise ValueError(f"random object count {count} is more than the {len(out)} of pybullet_data's random objects whose meshes the "
                         f"cell can pick")
    return dict(sorted(out.items()))


def resolve_object_set(spec: str, seed: int) -> dict[str, ObjectSpec]:
    """Object classes by name: ``default``, ``random:N`` (pybullet_data's random objects, chosen by ``seed``) or a directory of meshes."""
    if spec == "default":
        return default_objects()
    if spec.startswith("random:"):
        count = spec.split(":", 1)[1]
        if not count.strip().isdigit():
            raise ValueError(f"random:N takes a whole number of objects, got {count!r}")
        return random_objects(int(count), seed)
    return mesh_objects(spec)
