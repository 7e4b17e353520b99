"""Object families like real parts: seeded generators of closed meshes of industrial and household shapes.

In the spirit of EGAD (Morrison et al., 2020), the families spread over shape
complexity and grasp difficulty, from plates and rings to gears on shafts and
thin-walled vases.  Each family draws its parts from a seed; the geometry is
built with :mod:`hal.sim.parts` (extrusions of profiles with holes, bodies
turned on a lathe, rings), then put at rest and given a material:

================  ===============================================================================
extrusion         a random profile with round holes, extruded
bracket_l         an L bracket (a foot and an upright)
bracket_u         a U channel
bracket_z         a Z bracket (foot, web and top flange)
shaft_stepped     a turned shaft of two to four steps
shaft_flanged     a shaft with a flange at its end or along it
gear_shaft        one or two spur gears on a shaft
vessel            a thin-walled body of revolution from a random profile: a vase, a cup, a nozzle
clamp             a C clamp, or a split ring clamp with its two lugs
ring              a ring of rectangular section, lying flat
plate             a low flat plate (rounded rectangle or polygon) with holes
long_part         a bar, T, L or channel section lying flat, far longer than it is high
================  ===============================================================================

Every part is written watertight (closed, consistently wound, positive
volume), in the object frame :func:`hal.sim.objects.mesh_objects` expects
(lowest point at z = 0, x-y centre at the origin, metres, z up), resting on its
largest stable face (the largest face of its convex hull under which its centre
of mass lies), or as built where the family says so: a vessel stands on its
base, a ring, a plate and a long part lie flat.  Its largest extent lies within
the family's size range (3 to 15 cm over all), its mass (closed volume times
the density of its material, :data:`MATERIALS`) within the family's mass range,
and its narrowest side within the 2F-140's stroke, with a margin.

Deterministic for a seed: part ``k`` of a family is drawn from its own stream
(the split's, the seed, the family's name, ``k``), so that a larger count adds
parts and leaves the first ones as they were.  The two splits' streams differ,
so that ``--split train`` and ``--split test`` give sets that share no mesh:

    bt-grasp objects generate --family all --count 4 --split train --seed 0 --out parts/train
    bt-grasp objects generate --family all --count 2 --split test --seed 0 --out parts/test
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hal.sim.decompose import GRIPPER_STROKE
from hal.sim.objects import MANIFEST, recentred
from hal.sim.parts import c_profile, extrude, l_profile, lathe, ring, u_profile, z_profile


@dataclass(frozen=True)
class Material:
    """A material of generated parts.

    Attributes:
        name: its key in :data:`MATERIALS` (written in the manifest).
        density: kg/m^3, of the solid material.
        what: what it stands for.
    """

    name: str
    density: float
    what: str


#: The materials of generated parts, by name; densities in kg/m^3 (typical published figures for the solid material).
MATERIALS: dict[str, Material] = {m.name: m for m in (
    Material("abs", 1050.0, "ABS, injection-moulded"),
    Material("pla", 1240.0, "PLA, printed solid"),
    Material("aluminium", 2700.0, "aluminium alloy (6061, 6082), machined or extruded"),
)}

#: The two sets a user trains and tests on: each draws from its own random stream, so that they share no mesh.
SPLITS: dict[str, int] = {"train": 0, "test": 1}
#: Every family's parts are 3 to 15 cm along their longest side (largest extent, metres).
SIZE_RANGE = (0.03, 0.15)
#: A part's narrowest side, at most, metres: within the 2F-140's stroke less a margin for the fingers' approach.
MAX_NARROWEST = GRIPPER_STROKE - 0.02
#: The tilt, radians, a part resting on a face must take before it tips over (its centre of mass beyond the face's edge),
#: at least: a shaft too slender to stand on its end lies on its side.
TIP_MARGIN = np.radians(10.0)
#: Angles round a gear on a shaft (its teeth, 10 to 28, are drawn over them: 6 angles a tooth at the least).
GEAR_SECTIONS = 180
#: How many draws a part may take to meet its family's ranges before the generator gives up (a family that is wrong).
MAX_DRAWS = 50


class GenerationError(RuntimeError):
    """A family that cannot make a part within its ranges (a bug in the family, not bad input)."""


@dataclass(frozen=True)
class Family:
    """A family of generated parts.

    Attributes:
        name: the family's name, and its parts' class names' prefix (``bracket_l_017``).
        what: one line on what its parts are.
        size: (min, max) of a part's largest extent, metres.
        mass: (min, max) of a part's mass, kilograms.
        materials: the names of the materials it is made of (:data:`MATERIALS`), one drawn per part.
        rest: ``largest_face`` (put on the largest stable face of its convex hull) or ``as_built`` (the builder's pose:
            standing on its base, or lying flat).
        build: ``(rng, size) -> trimesh.Trimesh``: a closed mesh about ``size`` metres at its largest (scaled to the drawn
            size exactly afterwards).
    """

    name: str
    what: str
    size: tuple[float, float]
    mass: tuple[float, float]
    materials: tuple[str, ...]
    rest: str
    build: Callable[[np.random.Generator, float], Any]


@dataclass(frozen=True)
class GeneratedPart:
    """One generated part, in its object frame (see the module's description).

    Attributes:
        name: its class name (``FAMILY_KKK``).
        family: the family's name.
        index: ``k``, its number in the family's stream.
        seed: the generator's seed.
        split: ``train`` or ``test``.
        material: a key of :data:`MATERIALS`.
        density: kg/m^3.
        mass: kilograms (closed volume times density).
        extents: (3,) the axis-aligned size along x, y, z, metres.
        mesh: the closed trimesh mesh, metres.
    """

    name: str
    family: str
    index: int
    seed: int
    split: str
    material: str
    density: float
    mass: float
    extents: tuple[float, float, float]
    mesh: Any


# --- planar helpers -------------------------------------------------------------------------------------------------

def _circle(centre: tuple[float, float], radius: float, sides: int = 16) -> np.ndarray:
    a = 2 * np.pi * np.arange(sides) / sides
    return np.column_stack([centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a)])


def _inside(polygon: np.ndarray, p: np.ndarray) -> bool:
    """Whether ``p`` lies inside ``polygon`` (n, 2), by the crossings of a ray to +x."""
    x, y = polygon[:, 0], polygon[:, 1]
    x2, y2 = np.roll(x, -1), np.roll(y, -1)
    crosses = ((y > p[1]) != (y2 > p[1])) & (p[0] < x + (p[1] - y) * (x2 - x) / np.where(y2 == y, 1e-300, y2 - y))
    return bool(np.count_nonzero(crosses) % 2)


def _edge_distance(polygon: np.ndarray, p: np.ndarray) -> float:
    """The distance from ``p`` to the nearest edge of ``polygon`` (n, 2)."""
    a, b = polygon, np.roll(polygon, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + t[:, None] * ab - p, axis=1)))


def _holes(rng: np.random.Generator, outline: np.ndarray, count: int, radius: tuple[float, float], wall: float) -> list[np.ndarray]:
    """Up to ``count`` round holes inside ``outline``, radii drawn from ``radius`` (metres), each at least ``wall`` from
    the outline and from each other."""
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    placed: list[tuple[np.ndarray, float]] = []
    for _ in range(40 * count):
        if len(placed) == count:
            break
        r = float(rng.uniform(*radius))
        c = rng.uniform(lo, hi)
        if not _inside(outline, c) or _edge_distance(outline, c) < r + wall:
            continue
        if any(np.linalg.norm(c - c2) < r + r2 + wall for c2, r2 in placed):
            continue
        placed.append((c, r))
    return [_circle((float(c[0]), float(c[1])), r) for c, r in placed]


def _rounded_rectangle(width: float, depth: float, corner: float, per_corner: int = 4) -> np.ndarray:
    """A rectangle ``width`` x ``depth`` (metres) with round corners of radius ``corner``, centred, counter-clockwise."""
    pts = []
    for cx, cy, a0 in ((width / 2 - corner, depth / 2 - corner, 0.0), (-width / 2 + corner, depth / 2 - corner, np.pi / 2),
                       (-width / 2 + corner, -depth / 2 + corner, np.pi), (width / 2 - corner, -depth / 2 + corner, 1.5 * np.pi)):
        for a in a0 + np.linspace(0.0, np.pi / 2, per_corner):
            pts.append((cx + corner * np.cos(a), cy + corner * np.sin(a)))
    return np.array(pts)


def _random_outline(rng: np.random.Generator, radius: float, vertices: tuple[int, int] = (6, 11)) -> np.ndarray:
    """A random star-shaped polygon about the origin, counter-clockwise, reaching ``radius`` metres at most."""
    n = int(rng.integers(*vertices))
    angles = np.sort(rng.uniform(0.0, 2 * np.pi, n))
    angles = np.linspace(0.0, 2 * np.pi, n, endpoint=False) * 0.5 + angles * 0.5  # still in order, and kept apart
    radii = radius * rng.uniform(0.55, 1.0, n)
    return np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])


# --- the families' builders (each about `size` metres at its largest; the caller scales it exactly) -----------------

def _extrusion(rng: np.random.Generator, size: float) -> Any:
    holes: list[np.ndarray] = []
    while not holes:  # an outline too thin for any hole is drawn again
        outline = _random_outline(rng, size / 2)
        holes = _holes(rng, outline, int(rng.integers(1, 4)), (0.05 * size, 0.12 * size), 0.06 * size)
    return extrude(outline, float(rng.uniform(0.15, 0.5)) * size, holes)


def _bracket_l(rng: np.random.Generator, size: float) -> Any:
    w, h = size * rng.uniform(0.5, 1.0), size * rng.uniform(0.4, 1.0)
    return extrude(l_profile(w, h, min(w, h) * rng.uniform(0.08, 0.2)), size * rng.uniform(0.25, 0.8))


def _bracket_u(rng: np.random.Generator, size: float) -> Any:
    w, h = size * rng.uniform(0.5, 1.0), size * rng.uniform(0.3, 0.8)
    t = min(w, h) * rng.uniform(0.08, 0.18)
    return extrude(u_profile(w, h, t, t * rng.uniform(0.8, 1.4)), size * rng.uniform(0.25, 0.9))


def _bracket_z(rng: np.random.Generator, size: float) -> Any:
    h = size * rng.uniform(0.35, 0.8)
    f, g = size * rng.uniform(0.25, 0.5), size * rng.uniform(0.25, 0.5)
    return extrude(z_profile(f, g, h, min(f, g, h) * rng.uniform(0.12, 0.3)), size * rng.uniform(0.25, 0.8))


def _steps(radii: list[float], lengths: list[float]) -> tuple[np.ndarray, np.ndarray, float]:
    """A turned shaft's rings (radii, heights) from its steps, bottom to top, and its length (metres)."""
    r, z, top = [], [], 0.0
    for radius, length in zip(radii, lengths):
        r += [radius, radius]
        z += [top, top + length]
        top += length
    return np.array(r), np.array(z), top


def _shaft_stepped(rng: np.random.Generator, size: float) -> Any:
    n = int(rng.integers(2, 5))
    radii = list(size * rng.uniform(0.05, 0.16, n))
    for i in range(1, n):  # a step is a step: at least 10% in radius
        if abs(radii[i] - radii[i - 1]) < 0.1 * radii[i - 1]:
            radii[i] = radii[i - 1] * 0.75
    lengths = list(size * rng.dirichlet(np.ones(n) * 2.0))
    r, z, top = _steps(radii, lengths)
    return lathe(r, z, 0.0, top)


def _shaft_flanged(rng: np.random.Generator, size: float) -> Any:
    shaft, flange = size * rng.uniform(0.05, 0.12), size * rng.uniform(0.22, 0.45)
    thick = size * rng.uniform(0.05, 0.12)
    below = 0.0 if rng.random() < 0.5 else size * rng.uniform(0.15, 0.5)  # at the end, or along the shaft
    r, z, top = _steps([shaft, flange, shaft] if below else [flange, shaft], ([below] if below else []) + [thick, size - below - thick])
    return lathe(r, z, 0.0, top)


def _gear_radii(rng: np.random.Generator, outer: float, sections: int) -> np.ndarray:
    """A spur gear's radius at ``sections`` angles round it (a trapezoidal tooth profile), ``outer`` metres at the tips."""
    teeth = int(rng.integers(10, 29))
    depth = outer * min(0.25, 2.25 * 2.0 / (teeth + 2))  # a module's 2.25, for a pitch diameter of module x teeth
    phase = (np.arange(sections) * teeth / sections) % 1.0
    tooth = np.clip(np.minimum(phase, 1.0 - phase) * 4.0 - 0.3, 0.0, 1.0)  # 0 at the root, 1 at the tip
    return outer - depth * (1.0 - tooth)


def _gear_shaft(rng: np.random.Generator, size: float) -> Any:
    shaft = size * rng.uniform(0.05, 0.09)
    gears = int(rng.integers(1, 3))
    outers = list(size * rng.uniform(0.2, 0.42, gears))
    widths = list(size * rng.uniform(0.08, 0.18, gears))
    free = size * (1.0 - 0.05 * (gears + 1)) - sum(widths)  # shaft between and beyond the gears: 5% of the size at least
    gaps = 0.05 * size + free * rng.dirichlet(np.ones(gears + 1))
    n = GEAR_SECTIONS
    rows, heights, top = [np.full(n, shaft)], [0.0], 0.0
    for k in range(gears):
        top += gaps[k]
        g = _gear_radii(rng, outers[k], n)
        rows += [np.full(n, shaft), g, g, np.full(n, shaft)]
        heights += [top, top, top + widths[k], top + widths[k]]
        top += widths[k]
    top += gaps[-1]
    rows.append(np.full(n, shaft))
    heights.append(top)
    return lathe(np.array(rows), np.array(heights), 0.0, top)


def _vessel(rng: np.random.Generator, size: float) -> Any:
    """A thin-walled body of revolution: its outer radius a smooth random curve up its height, its wall and bottom thin."""
    kind = ("vase", "cup", "nozzle")[int(rng.integers(3))]
    height = size
    base = height * rng.uniform(0.18, 0.4)
    if kind == "vase":  # a belly and a narrow neck
        control = [base, base * rng.uniform(1.1, 1.6), base * rng.uniform(1.0, 1.5), base * rng.uniform(0.45, 0.7), base * rng.uniform(0.6, 0.9)]
    elif kind == "cup":  # widening to the rim
        control = list(base * np.cumsum([1.0, *rng.uniform(0.0, 0.15, 4)]))
    else:  # narrowing to a tip
        control = list(base * np.cumprod([1.0, *rng.uniform(0.55, 0.95, 4)]))
    z = np.linspace(0.0, height, 20)
    outer = np.interp(z, np.linspace(0.0, height, len(control)), control)
    outer = np.convolve(np.pad(outer, 2, mode="edge"), np.ones(5) / 5, mode="valid")  # smooth
    wall = max(min(outer) * rng.uniform(0.12, 0.3), 0.012 * size)
    bottom = wall * rng.uniform(1.0, 2.0)
    inner_z = z[z > bottom][::-1]
    inner = np.interp(inner_z, z, outer) - wall
    return lathe(np.concatenate([outer, inner]), np.concatenate([z, inner_z]), 0.0, bottom)


def _split_ring(outer: float, inner: float, gap: float, lug: float, lug_angle: float, arc: int = 32) -> np.ndarray:
    """A split ring clamp's outline (metres, counter-clockwise): an annulus open at +x by ``gap`` radians on each side,
    with a lug reaching ``lug`` past the outer radius on either side of the opening, ``lug_angle`` radians wide."""
    def at(r: float, a: float) -> tuple[float, float]:
        return (r * np.cos(a), r * np.sin(a))

    g, w = gap, lug_angle
    pts = [at(inner, g), at(outer + lug, g), at(outer + lug, g + w)]
    pts += [at(outer, a) for a in np.linspace(g + w, 2 * np.pi - g - w, arc)]
    pts += [at(outer + lug, 2 * np.pi - g - w), at(outer + lug, 2 * np.pi - g)]
    pts += [at(inner, a) for a in np.linspace(2 * np.pi - g, g, arc)[:-1]]
    return np.array(pts)


def _clamp(rng: np.random.Generator, size: float) -> Any:
    if rng.random() < 0.5:
        w, h = size * rng.uniform(0.55, 1.0), size * rng.uniform(0.5, 1.0)
        t = min(w, h) * rng.uniform(0.12, 0.22)
        return extrude(c_profile(w, h, t, (w - t) * rng.uniform(0.3, 0.8)), size * rng.uniform(0.2, 0.5))
    outer = size * rng.uniform(0.3, 0.4)
    inner = outer * rng.uniform(0.6, 0.85)
    return extrude(_split_ring(outer, inner, float(rng.uniform(0.08, 0.2)), outer * rng.uniform(0.15, 0.3), float(rng.uniform(0.2, 0.35))),
                   size * rng.uniform(0.1, 0.3))


def _ring(rng: np.random.Generator, size: float) -> Any:
    outer = size / 2
    return ring(outer, outer * rng.uniform(0.45, 0.85), size * rng.uniform(0.08, 0.35))


def _plate(rng: np.random.Generator, size: float) -> Any:
    if rng.random() < 0.5:
        w, d = size, size * rng.uniform(0.4, 1.0)
        outline = _rounded_rectangle(w, d, min(w, d) * rng.uniform(0.05, 0.25))
    else:
        outline = _random_outline(rng, size / 2, (5, 9))
    holes = _holes(rng, outline, int(rng.integers(0, 5)), (0.04 * size, 0.1 * size), 0.05 * size)
    plate = extrude(outline, size * rng.uniform(0.03, 0.1), holes)  # the outline in x-z, the thickness along y
    plate.apply_transform(np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]]))  # lying flat: y up
    return plate


def _long_part(rng: np.random.Generator, size: float) -> Any:
    """A section (bar, T, L or channel) extruded along y, ``size`` long, a fifth to a third of it wide and lower still."""
    w = size * rng.uniform(0.12, 0.3)
    h = min(w, size * rng.uniform(0.08, 0.22))
    t = min(w, h) * rng.uniform(0.25, 0.4)
    kind = int(rng.integers(4))
    if kind == 0:
        section = np.array([[0, 0], [w, 0], [w, h], [0, h]])
    elif kind == 1:  # a T lying on its flange
        s = t
        section = np.array([[0, 0], [w, 0], [w, t], [(w + s) / 2, t], [(w + s) / 2, h], [(w - s) / 2, h], [(w - s) / 2, t], [0, t]])
    elif kind == 2:
        section = l_profile(w, h, t)
    else:
        section = u_profile(w, h, t, t)
    return extrude(section - [w / 2, 0.0], size)


#: The families by name, in the order ``--family all`` makes them.
FAMILIES: dict[str, Family] = {f.name: f for f in (
    Family("extrusion", "a random profile with round holes, extruded", (0.05, 0.15), (0.005, 1.0), ("abs", "pla", "aluminium"), "largest_face", _extrusion),
    Family("bracket_l", "an L bracket: a foot and an upright", (0.04, 0.15), (0.003, 0.8), ("pla", "aluminium"), "largest_face", _bracket_l),
    Family("bracket_u", "a U channel", (0.04, 0.15), (0.003, 0.8), ("pla", "aluminium"), "largest_face", _bracket_u),
    Family("bracket_z", "a Z bracket: foot, web and top flange", (0.04, 0.15), (0.003, 0.8), ("pla", "aluminium"), "largest_face", _bracket_z),
    Family("shaft_stepped", "a turned shaft of two to four steps", (0.05, 0.15), (0.003, 0.8), ("aluminium", "abs"), "largest_face", _shaft_stepped),
    Family("shaft_flanged", "a shaft with a flange at its end or along it", (0.05, 0.15), (0.003, 0.8), ("aluminium", "abs"), "largest_face", _shaft_flanged),
    Family("gear_shaft", "one or two spur gears on a shaft", (0.05, 0.15), (0.003, 1.0), ("aluminium", "pla"), "largest_face", _gear_shaft),
    Family("vessel", "a thin-walled body of revolution: a vase, a cup, a nozzle", (0.05, 0.15), (0.002, 0.6), ("abs", "pla"), "as_built", _vessel),
    Family("clamp", "a C clamp, or a split ring clamp with its lugs", (0.04, 0.15), (0.003, 0.8), ("aluminium", "pla"), "largest_face", _clamp),
    Family("ring", "a ring of rectangular section, lying flat", (0.03, 0.12), (0.001, 0.8), ("aluminium", "abs"), "as_built", _ring),
    Family("plate", "a low flat plate (rounded rectangle or polygon) with holes", (0.04, 0.15), (0.001, 0.6), ("aluminium", "abs", "pla"), "as_built", _plate),
    Family("long_part", "a bar, T, L or channel section lying flat, far longer than it is high", (0.09, 0.15), (0.003, 0.8), ("aluminium", "pla"), "as_built", _long_part),
)}


def rest_on_largest_face(mesh: Any) -> Any:
    """``mesh`` turned to rest on its largest stable face, and recentred.

    The candidates are the faces of its convex hull (coplanar triangles merged) that are stable with a margin: the centre
    of mass lies above the face, at least :data:`TIP_MARGIN` of tilt from its edges.  Of those, the one on which the mesh
    itself lies flat over the largest area wins (an L bracket on the back of a leg, not across its two tips), then the
    largest hull face (a gear on a shaft, touching the table only along edges, lies on its rim and the shaft's end).  A
    part with no face of that margin rests on the face it tips least easily from.
    """
    import trimesh

    hull = mesh.convex_hull
    in_facet = np.zeros(len(hull.faces), dtype=bool)
    groups = [np.asarray(f) for f in hull.facets]
    for f in groups:
        in_facet[f] = True
    groups += [np.array([i]) for i in np.flatnonzero(~in_facet)]
    com = np.asarray(mesh.center_mass)
    tolerance = 1e-6 * float(np.max(mesh.extents))
    normals, triangles = np.asarray(hull.face_normals), np.asarray(hull.triangles)
    heights = np.einsum("ij,ij->i", com - triangles[:, 0], normals)  # negative: the centre of mass lies inside
    feet = com - heights[:, None] * normals
    under = np.all(trimesh.triangles.points_to_barycentric(triangles, feet) >= -1e-9, axis=1)  # its foot on this triangle
    face_normals, face_points, face_areas = np.asarray(mesh.face_normals), np.asarray(mesh.triangles[:, 0]), np.asarray(mesh.area_faces)
    hull_areas, hull_edges, hull_vertices = np.asarray(hull.area_faces), np.asarray(hull.edges_sorted).reshape(-1, 3, 2), np.asarray(hull.vertices)
    best: tuple[float, float, float] | None = None
    best_normal = None
    for g in groups:
        if not under[g].any():
            continue  # it would tip over an edge
        n, height, foot = normals[g[0]], float(heights[g[0]]), feet[g[0]]
        unique, counts = np.unique(hull_edges[g].reshape(-1, 2), axis=0, return_counts=True)
        boundary = hull_vertices[unique[counts == 1]]  # (E, 2, 3): the face's outline
        ab = boundary[:, 1] - boundary[:, 0]
        t = np.clip(np.einsum("ij,ij->i", foot - boundary[:, 0], ab) / np.einsum("ij,ij->i", ab, ab), 0.0, 1.0)
        to_edge = float(np.min(np.linalg.norm(boundary[:, 0] + t[:, None] * ab - foot, axis=1)))
        flat = (face_normals @ n > 1.0 - 1e-6) & (np.abs((face_points - triangles[g[0], 0]) @ n) < tolerance)
        steady = to_edge >= np.tan(TIP_MARGIN) * abs(height)
        key = (float(steady), float(face_areas[flat].sum()) if steady else to_edge / abs(height), float(hull_areas[g].sum()))
        if best is None or key > best:
            best, best_normal = key, n
    if best_normal is None:  # a convex hull always has a face under its centre of mass
        raise GenerationError("no face of the convex hull holds the centre of mass above it")
    mesh.apply_transform(trimesh.geometry.align_vectors(best_normal, [0.0, 0.0, -1.0]))
    return recentred(mesh)


def _stream(family: str, index: int, seed: int, split: str) -> np.random.Generator:
    return np.random.default_rng([SPLITS[split], seed, zlib.crc32(family.encode()), index])


def generate_part(family: str, index: int, seed: int = 0, split: str = "train") -> GeneratedPart:
    """Part ``index`` of ``family`` for ``seed`` and ``split`` (see the module's description).

    Raises:
        KeyError: an unknown family or split.
        GenerationError: the family made no part within its ranges in :data:`MAX_DRAWS` draws (a bug in the family).
    """
    if family not in FAMILIES:
        raise KeyError(f"unknown family {family!r} (families: {', '.join(FAMILIES)})")
    if split not in SPLITS:
        raise KeyError(f"unknown split {split!r} (splits: {', '.join(SPLITS)})")
    fam = FAMILIES[family]
    rng = _stream(family, index, seed, split)
    why = ""
    for _ in range(MAX_DRAWS):
        size = float(rng.uniform(*fam.size))
        mesh = fam.build(rng, size)
        if fam.rest == "largest_face":
            mesh = rest_on_largest_face(mesh)
        mesh.apply_scale(size / float(np.max(mesh.extents)))
        mesh = recentred(mesh)
        material = MATERIALS[fam.materials[int(rng.integers(len(fam.materials)))]]
        mass = float(mesh.volume) * material.density
        extents = tuple(float(e) for e in mesh.extents)
        if not (mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0):
            why = "not closed"
        elif min(extents) > MAX_NARROWEST:
            why = f"{min(extents) * 100:.3g} cm across its narrowest side"
        elif not fam.mass[0] <= mass <= fam.mass[1]:
            why = f"{mass:.3g} kg"
        else:
            return GeneratedPart(f"{family}_{index:03d}", family, index, seed, split, material.name, material.density, mass,
                                 extents, mesh)  # type: ignore[arg-type]
    raise GenerationError(f"family {family!r} made no part within its ranges in {MAX_DRAWS} draws (the last: {why})")


def write_family(directory: str | Path, family: str, count: int, seed: int = 0, split: str = "train") -> list[GeneratedPart]:
    """``count`` parts of ``family`` (or of each family, for ``all``) written to ``directory`` as ``NAME.obj``, with their
    entries in its manifest (:data:`hal.sim.objects.MANIFEST`: ``NAME: {family, material, density, mass, size, seed,
    split, index}``, mass in kg, density in kg/m^3, size the extents along x, y, z in metres); the entries of other
    classes already in the manifest are kept, and a part written again by the same split and seed is replaced.

    Raises:
        KeyError: an unknown family or split.
        ValueError: ``count`` below 1; a manifest already there that is not YAML or not a mapping; a mesh already there
            of the part's class that another split or seed, or the user, made (nothing is written).
    """
    import yaml

    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    families = list(FAMILIES) if family == "all" else [family]
    parts = [generate_part(f, k, seed, split) for f in families for k in range(count)]
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    manifest_path = directory / MANIFEST
    manifest: dict[str, Any] = {}
    if manifest_path.is_file():
        try:
            manifest = yaml.safe_load(manifest_path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f"{manifest_path}: the manifest there is not YAML ({' '.join(str(exc).split())}): mend or move it") from None
        if not isinstance(manifest, dict):
            raise ValueError(f"{manifest_path}: the manifest there is not a mapping of class to its entry: move it away")
    for part in parts:  # nothing of another set, or of the user's, is replaced
        entry = manifest.get(part.name)
        there = [p.name for p in directory.glob(f"{part.name}.*") if p.suffix.lower() in (".obj", ".stl")]
        if isinstance(entry, dict) and "family" in entry and (entry.get("split"), entry.get("seed")) != (split, seed):
            raise ValueError(f"{part.name} there is a part of the {entry.get('split')} split, seed {entry.get('seed')}: the {split} split's, "
                             f"seed {seed}, would replace it (give each set its own folder)")
        if there and not (isinstance(entry, dict) and "family" in entry):
            raise ValueError(f"{there[0]} there is not a generated part: {part.name} would replace it (give the set its own folder)")
    for part in parts:
        part.mesh.export(directory / f"{part.name}.obj")
        manifest[part.name] = {"family": part.family, "material": part.material, "density": part.density, "mass": round(part.mass, 6),
                               "size": [round(e, 5) for e in part.extents], "seed": part.seed, "split": part.split, "index": part.index}
    header = "# Generated parts (bt-grasp objects generate): mass in kg, density in kg/m^3, size the extents along x, y, z in m.\n"
    manifest_path.write_text(header + yaml.safe_dump(manifest, sort_keys=True, default_flow_style=None))
    return parts
