"""A user mesh as the physics should see it: convex parts for collisions, mass and inertia from its closed volume.

pybullet gives a dynamic body one convex hull per mesh, so a U-shaped part
would be a solid block to the fingers.  :func:`physical_mesh` decomposes the
mesh into convex parts with V-HACD (pybullet's own ``vhacd``) and writes them
as one OBJ of several objects, which pybullet loads as a compound of convex
hulls; the visual shape stays the true mesh.  The decomposition runs once per
mesh content: its result is cached under :func:`cache_dir` by the SHA-256 of
the mesh file and the decomposition's settings, so a bench's attempts and
workers, and later runs, reuse it.

Mass and inertia come from the closed mesh: small holes are filled (with a
warning in :attr:`PhysicalMesh.repairs`), a mesh that stays open is refused
with the reason, since its volume, and so its mass and inertia, are undefined.

:func:`check_mesh` is what an object set's meshes pass when the set is loaded
(:func:`hal.sim.objects.mesh_objects`), before anything is built: a file (not a
folder or a device) of at most :data:`MAX_MESH_BYTES`, readable, finite, closed
(or closed by filling holes), with a volume, and of a size the 2F-140 can pick:
at least :data:`MIN_SIZE` along its longest side, at most :data:`MAX_SIZE`, and
no wider than :data:`GRIPPER_STROKE` across its narrowest side.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: V-HACD's settings (pybullet's ``vhacd`` keywords); part of the cache key.
VHACD_SETTINGS = {"resolution": 200_000, "concavity": 0.0015, "depth": 20, "maxNumVerticesPerCH": 64, "minVolumePerCH": 0.0001}
#: Bump when the cached result's format or meaning changes.
CACHE_VERSION = 1
#: The largest mesh file read, bytes.
MAX_MESH_BYTES = 64 << 20
#: An object's longest side, metres, at least (smaller, the camera and the fingers cannot tell it from the table) ...
MIN_SIZE = 0.01
#: ... and at most (larger, it is no object for a one-arm cell: a mesh in millimetres read as metres?).
MAX_SIZE = 0.5
#: The 2F-140's stroke, metres: an object must be narrower than this across some side to be grasped.
GRIPPER_STROKE = 0.14


class MeshError(ValueError):
    """A mesh the physics cannot use as it is (open, degenerate, unreadable); the message names the file and why."""


@dataclass(frozen=True)
class PhysicalMesh:
    """A user mesh, ready for the simulator (object frame: lowest point at z = 0, x-y centre at the origin; metres
    after ``scale``).

    Attributes:
        visual: OBJ of the true surface, recentred (unscaled: pybullet's ``meshScale`` applies the scale).
        collision: OBJ of the convex parts, one object each (unscaled, as ``visual``).
        parts: how many convex parts.
        volume: m^3 of the closed mesh, scaled.
        centre_of_mass: (3,) in the object frame, metres, scaled (uniform density).
        inertia_principal: (3,) principal moments per kilogram of mass, m^2 (multiply by the mass).
        inertia_axes: (3, 3) the principal axes as columns, object frame.
        repairs: what was done to close the mesh ("" when it was closed already).
        seconds: wall time of the decomposition when it ran (0 when it came from the cache).
    """

    visual: Path
    collision: Path
    parts: int
    volume: float
    centre_of_mass: np.ndarray
    inertia_principal: np.ndarray
    inertia_axes: np.ndarray
    repairs: str
    seconds: float


def cache_dir() -> Path:
    """Where decompositions are kept: ``$BT_GRASP_CACHE/convex``, else ``$XDG_CACHE_HOME/bt-grasp/convex``, else
    ``~/.cache/bt-grasp/convex``."""
    root = os.environ.get("BT_GRASP_CACHE")
    if root:
        return Path(root) / "convex"
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "bt-grasp" / "convex"


def _key(data: bytes, suffix: str) -> str:
    h = hashlib.sha256(data)
    import pybullet
    import trimesh

    versions = {"pybullet": getattr(pybullet, "__version__", "") or str(pybullet.getAPIVersion()), "trimesh": trimesh.__version__}
    h.update(json.dumps({"v": CACHE_VERSION, "vhacd": VHACD_SETTINGS, "suffix": suffix.lower(), **versions}, sort_keys=True).encode())
    return h.hexdigest()[:32]


def closed_mesh(path: Path):  # type: ignore[no-untyped-def]
    """The mesh of ``path`` recentred (lowest point at z = 0, x-y centre at the origin) and closed, and what was repaired.

    Raises:
        MeshError: unreadable, empty, not finite, degenerate (no volume), or open after filling holes.
    """
    import trimesh

    from hal.sim.objects import recentred

    path = Path(path)
    if path.is_dir():
        raise MeshError(f"mesh '{path}': is a folder, not a mesh file")
    if not path.exists():
        raise MeshError(f"mesh '{path}': no such file")
    if not path.is_file():
        raise MeshError(f"mesh '{path}': is not a regular file (a device or a pipe?)")
    if path.stat().st_size > MAX_MESH_BYTES:
        raise MeshError(f"mesh '{path}': is {path.stat().st_size:,} bytes, more than the {MAX_MESH_BYTES:,} a mesh may have")
    if path.suffix.lower() not in (".obj", ".stl"):
        raise MeshError(f"mesh '{path}': is neither an OBJ nor an STL file")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)  # as the file has it: processing would drop NaN vertices unseen
    except Exception as exc:  # noqa: BLE001  (trimesh raises many kinds for a bad file)
        raise MeshError(f"mesh '{path}': cannot be read as {path.suffix.lstrip('.').upper()} ({type(exc).__name__}: {exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"mesh '{path}': holds no triangles")
    if not np.isfinite(mesh.vertices).all():
        raise MeshError(f"mesh '{path}': has vertices that are not finite numbers")
    if len(mesh.faces) and (mesh.faces.min() < 0 or mesh.faces.max() >= len(mesh.vertices)):
        raise MeshError(f"mesh '{path}': has faces naming vertices it does not have")
    mesh.process()
    repairs = []
    mesh.merge_vertices()
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
        if not mesh.is_watertight:
            raise MeshError(f"mesh '{path}': is open ({len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))} edges "
                            f"bound a hole that cannot be filled), so its volume, mass and inertia are undefined: close it")
        repairs.append("filled holes")
    if not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
        repairs.append("fixed winding")
    if mesh.volume < 0:
        trimesh.repair.fix_inversion(mesh)
        repairs.append("turned the faces outwards")
    if mesh.volume <= 1e-12:
        raise MeshError(f"mesh '{path}': encloses no volume (flat or degenerate)")
    return recentred(mesh), ", ".join(repairs)


_CHECKED: dict[tuple[str, int, int, float], str] = {}


def check_mesh(path: str | Path, scale: float = 1.0) -> str:
    """A user mesh checked as an object to pick (see the module's description); what was repaired to close it ("" if nothing).

    Raises:
        MeshError: the reason it cannot be one, naming the file.
    """
    path = Path(path)
    try:
        info = path.stat()
        key = (str(path.resolve()), info.st_mtime_ns, info.st_size, float(scale))
    except OSError:
        key = None
    if key is not None and key in _CHECKED:
        return _CHECKED[key]
    if not (np.isfinite(scale) and scale > 0):
        raise MeshError(f"mesh '{path}': scale must be positive, got {scale}")
    mesh, repairs = closed_mesh(path)
    extents = np.sort(np.asarray(mesh.extents, dtype=np.float64)) * scale
    if extents[-1] < MIN_SIZE:
        raise MeshError(f"mesh '{path}': is {extents[-1] * 1000:.2g} mm at its longest, smaller than the {MIN_SIZE * 1000:g} mm an object "
                        "must have (a mesh in metres read as millimetres? a mesh is read in metres)")
    if extents[-1] > MAX_SIZE:
        raise MeshError(f"mesh '{path}': is {extents[-1]:.3g} m at its longest, more than the {MAX_SIZE:g} m an object may have "
                        "(a mesh in millimetres? a mesh is read in metres: scale it by 0.001)")
    narrowest = extents[0]
    if narrowest > GRIPPER_STROKE:
        try:
            narrowest = min(narrowest, float(np.min(mesh.bounding_box_oriented.extents)) * scale)
        except Exception:  # noqa: BLE001  (an oriented box that cannot be computed: keep the axis-aligned one)
            pass
    if narrowest > GRIPPER_STROKE:
        raise MeshError(f"mesh '{path}': is {narrowest * 100:.3g} cm across its narrowest side, wider than the 2F-140's "
                        f"{GRIPPER_STROKE * 100:g} cm stroke: no grasp can hold it")
    if key is not None:
        _CHECKED[key] = repairs
    return repairs


def physical_mesh(path: str | Path, scale: float = 1.0) -> PhysicalMesh:
    """The convex decomposition, closed volume and inertia of a user mesh (OBJ or STL), from the cache when it has them.

    Raises:
        MeshError: the mesh is unreadable, open or degenerate (see :func:`closed_mesh`).
    """
    import time

    path = Path(path)
    data = path.read_bytes()
    folder = cache_dir() / _key(data, path.suffix)
    meta_file = folder / "mesh.json"
    seconds = 0.0
    if not meta_file.is_file():
        import shutil

        start = time.perf_counter()
        mesh, repairs = closed_mesh(path)
        folder.parent.mkdir(parents=True, exist_ok=True)
        if folder.exists() and not meta_file.is_file():  # without its mesh.json: left by a copy cut short, never by this code
            shutil.rmtree(folder, ignore_errors=True)  # (checked again: another worker's finished result stands)
        work = Path(tempfile.mkdtemp(dir=folder.parent, prefix=".part-"))
        try:
            mesh.export(work / "visual.obj")
            _vhacd(work / "visual.obj", work / "collision.obj", work / "vhacd.log")
            parts = sum(1 for line in (work / "collision.obj").read_text().splitlines() if line.startswith("o "))
            if parts == 0:
                raise MeshError(f"mesh '{path}': the convex decomposition found no part")
            # uniform density, per kilogram: the inertia of unit mass
            inertia = np.asarray(mesh.moment_inertia) / mesh.mass if mesh.mass > 0 else np.eye(3)
            (work / "mesh.json").write_text(json.dumps({
                "source": str(path), "parts": parts, "volume": float(mesh.volume), "centre_of_mass": np.asarray(mesh.center_mass).tolist(),
                "inertia_per_kg": inertia.tolist(), "repairs": repairs}))
            try:
                work.rename(folder)  # atomic: another worker may have finished the same mesh first, and its result stands
            except OSError:
                if not meta_file.is_file():
                    raise
        finally:
            shutil.rmtree(work, ignore_errors=True)
        seconds = time.perf_counter() - start
    meta = json.loads(meta_file.read_text())
    moments, axes = np.linalg.eigh(np.array(meta["inertia_per_kg"]) * scale**2)
    return PhysicalMesh(folder / "visual.obj", folder / "collision.obj", int(meta["parts"]), float(meta["volume"]) * scale**3,
                        np.array(meta["centre_of_mass"]) * scale, moments, axes, str(meta["repairs"]), seconds)


def _vhacd(source: Path, out: Path, log: Path) -> None:
    """pybullet's V-HACD on ``source``, its console output kept out of ours."""
    import pybullet as p

    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            try:
                p.vhacd(str(source), str(out), str(log), **VHACD_SETTINGS)
            finally:
                os.dup2(saved, 1)
    finally:
        os.close(saved)
