"""Concave parts, generated: closed meshes of profiles (U channels, C clamps, L and T brackets, E profiles) and rings.

The default six objects are compounds of convex primitives; these are single
concave meshes, as a user's CAD exports are, so the simulator must decompose
them to get their contacts right (:mod:`hal.sim.decompose`).  Every part is
a closed, consistently wound mesh whose graspable widths fit the 2F-140, with
its dimensions drawn from a seed.

The building blocks are shared with :mod:`hal.sim.families` (parts of
families like real ones): :func:`extrude` (a profile, with holes, by
:func:`ear_clip`), :func:`lathe` (rings about an axis: turned shafts,
thin-walled vessels, gears), :func:`ring`, and the profiles of brackets and
clamps (:func:`u_profile`, :func:`c_profile`, :func:`l_profile`,
:func:`z_profile`).

    bt-grasp sim parts --out my_parts --seed 0        # then: bt-grasp bench ... --objects my_parts
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

#: The profile families and their generators (each returns a polygon in its plane, metres, counter-clockwise).
FAMILIES = ("u_channel", "c_clamp", "l_bracket", "t_bracket", "e_profile", "ring")


def ear_clip(polygon: np.ndarray, holes: Sequence[np.ndarray] = ()) -> np.ndarray:
    """(T, 3) vertex indices of triangles covering a simple polygon (n, 2), counter-clockwise, less its ``holes``, by ear
    clipping; the indices count the polygon's vertices, then each hole's, in order (``np.vstack([polygon, *holes])``).

    Each hole is a simple polygon (either winding) inside the polygon, apart from it and from the other holes; it is
    joined to the polygon by a bridge to the nearest vertex it can see, so that one polygon remains to clip.

    Raises:
        ValueError: the polygon is not simple and counter-clockwise (no ear found), or a hole sees no vertex of it.
    """
    pts = np.vstack([np.asarray(polygon, dtype=np.float64), *[np.asarray(h, dtype=np.float64) for h in holes]])
    left = list(range(len(polygon)))
    loops, start = [], len(polygon)
    for h in holes:
        loop = list(range(start, start + len(h)))
        start += len(h)
        loops.append(loop if _signed_area(pts[loop]) < 0 else loop[::-1])  # clockwise, as a hole is walked round
    for loop in sorted(loops, key=lambda lp: -float(pts[lp, 0].max())):  # the rightmost hole first
        left = _bridged(pts, left, loop, [lp for lp in loops if lp is not loop])
    triangles = []

    def cross(o: int, a: int, b: int) -> float:
        return float((pts[a, 0] - pts[o, 0]) * (pts[b, 1] - pts[o, 1]) - (pts[a, 1] - pts[o, 1]) * (pts[b, 0] - pts[o, 0]))

    def inside(p: int, a: int, b: int, c: int) -> bool:
        return cross(a, b, p) >= 0 and cross(b, c, p) >= 0 and cross(c, a, p) >= 0

    while len(left) > 3:
        for k in range(len(left)):
            a, b, c = left[k - 1], left[k], left[(k + 1) % len(left)]
            if cross(a, b, c) <= 1e-15:
                continue  # reflex or flat: not an ear
            if any(inside(p, a, b, c) for p in left if p not in (a, b, c)):
                continue
            triangles.append((a, b, c))
            left.pop(k)
            break
        else:
            raise ValueError("ear clipping found no ear: the polygon must be simple and counter-clockwise")
    triangles.append(tuple(left))
    return np.array(triangles, dtype=np.int64)


def _signed_area(polygon: np.ndarray) -> float:
    """The signed area of a polygon (n, 2), positive when counter-clockwise."""
    x, y = polygon[:, 0], polygon[:, 1]
    return float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y)) / 2


def _crosses(p: np.ndarray, q: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the segments p-q and a-b cross at a point inside both (touching at an end does not count)."""
    def side(o: np.ndarray, u: np.ndarray, v: np.ndarray) -> float:
        return float((u[0] - o[0]) * (v[1] - o[1]) - (u[1] - o[1]) * (v[0] - o[0]))

    return side(p, q, a) * side(p, q, b) < 0 and side(a, b, p) * side(a, b, q) < 0


def _bridged(pts: np.ndarray, outer: list[int], hole: list[int], others: list[list[int]]) -> list[int]:
    """The polygon ``outer`` (indices into ``pts``, counter-clockwise) with the clockwise ``hole`` joined in by a bridge
    from its rightmost vertex to the nearest vertex of ``outer`` that it sees past every edge of ``outer`` and ``others``."""
    j = max(range(len(hole)), key=lambda i: float(pts[hole[i], 0]))
    m = hole[j]
    walk = hole[j:] + hole[:j]
    edges = [(outer[i], outer[(i + 1) % len(outer)]) for i in range(len(outer))]
    edges += [(lp[i], lp[(i + 1) % len(lp)]) for lp in [hole, *others] for i in range(len(lp))]
    for k in sorted(range(len(outer)), key=lambda i: float(np.sum((pts[outer[i]] - pts[m]) ** 2))):
        v = outer[k]
        if not any(_crosses(pts[m], pts[v], pts[a], pts[b]) for a, b in edges if v not in (a, b) and m not in (a, b)):
            return outer[:k + 1] + walk + [m] + outer[k:]
    raise ValueError("a hole sees no vertex of the polygon: it must lie inside it, apart from the other holes")


def extrude(profile: np.ndarray, depth: float, holes: Sequence[np.ndarray] = ()):  # type: ignore[no-untyped-def]
    """A closed prism: the profile (n, 2) in the x-z plane (x right, z up, counter-clockwise seen from -y), less its
    ``holes`` (polygons inside it, see :func:`ear_clip`), extruded ``depth`` metres along y, centred on y = 0."""
    import trimesh

    loops = [np.asarray(profile, dtype=np.float64), *[np.asarray(h, dtype=np.float64) for h in holes]]
    flat = np.vstack(loops)
    n = len(flat)
    front = np.column_stack([flat[:, 0], np.full(n, -depth / 2), flat[:, 1]])
    back = front + [0.0, depth, 0.0]
    caps = ear_clip(loops[0], loops[1:])
    faces = [caps[:, ::-1], caps + n]  # the -y cap faces -y, the +y cap +y (fix_normals settles the holes' walls)
    sides, start = [], 0
    for loop in loops:
        idx = np.arange(start, start + len(loop))
        nxt = np.roll(idx, -1)
        sides += [np.column_stack([idx, nxt, nxt + n]), np.column_stack([idx, nxt + n, idx + n])]
        start += len(loop)
    mesh = trimesh.Trimesh(np.vstack([front, back]), np.vstack([*faces, *sides]), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def lathe(radii: np.ndarray, heights: np.ndarray, start_z: float, end_z: float):  # type: ignore[no-untyped-def]
    """A closed solid about the z axis, from rings: ring k at height ``heights[k]`` (metres) has the radius
    ``radii[k, j]`` at the angle 2 pi j / N (metres; ``radii`` (K, N), or (K,) for a body of revolution, then N = 64).
    The profile starts on the axis at ``start_z``, runs through the rings in order and ends on the axis at ``end_z``, so a
    solid shaft runs bottom to top, a thin-walled cup up its outer wall and down its inner one.  A ring whose radii vary
    with the angle (a gear's teeth) must be star-shaped about the axis."""
    import trimesh

    radii = np.asarray(radii, dtype=np.float64)
    if radii.ndim == 1:
        radii = np.repeat(radii[:, None], 64, axis=1)
    k, n = radii.shape
    a = 2 * np.pi * np.arange(n) / n
    rings = np.stack([radii * np.cos(a), radii * np.sin(a), np.repeat(np.asarray(heights, dtype=np.float64)[:, None], n, axis=1)], axis=-1)
    v = np.vstack([[[0.0, 0.0, start_z]], rings.reshape(-1, 3), [[0.0, 0.0, end_z]]])
    ring = 1 + np.arange(k)[:, None] * n + np.arange(n)[None, :]  # vertex index of ring k, angle j
    nxt = np.roll(ring, -1, axis=1)
    end = len(v) - 1
    faces = [np.column_stack([np.zeros(n, np.int64), nxt[0], ring[0]]), np.column_stack([np.full(n, end), ring[-1], nxt[-1]])]
    for r0, r1, n0, n1 in zip(ring[:-1], ring[1:], nxt[:-1], nxt[1:]):  # the strip between ring k and ring k + 1
        faces += [np.column_stack([r0, n0, n1]), np.column_stack([r0, n1, r1])]
    mesh = trimesh.Trimesh(v, np.vstack(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def ring(outer: float, inner: float, height: float, sections: int = 48):  # type: ignore[no-untyped-def]
    """A closed ring lying flat: an annulus of radii ``outer`` > ``inner`` metres, ``height`` metres tall."""
    import trimesh

    a = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    circle = np.column_stack([np.cos(a), np.sin(a)])
    rings = [np.column_stack([circle * r, np.full(sections, z)]) for z in (0.0, height) for r in (outer, inner)]
    v = np.vstack(rings)  # blocks: bottom outer, bottom inner, top outer, top inner
    bo, bi, to, ti = (k * sections for k in range(4))
    faces = []
    for i in range(sections):
        j = (i + 1) % sections
        for x0, x1 in ((bo, to), (ti, bi), (to, ti), (bi, bo)):  # outer wall, inner wall, top, bottom
            faces += [[x0 + i, x0 + j, x1 + j], [x0 + i, x1 + j, x1 + i]]
    mesh = trimesh.Trimesh(v, np.array(faces), process=True)
    trimesh.repair.fix_normals(mesh)
    return mesh


def u_profile(width: float, height: float, wall: float, base: float) -> np.ndarray:
    """A U channel's profile (metres, counter-clockwise): a base ``base`` thick, two walls ``wall`` thick, open at the top."""
    w, h, t, b = width, height, wall, base
    return np.array([[0, 0], [w, 0], [w, h], [w - t, h], [w - t, b], [t, b], [t, h], [0, h]], dtype=np.float64)


def c_profile(width: float, height: float, wall: float, lip: float) -> np.ndarray:
    """A C clamp's profile (metres, counter-clockwise): a back, a foot and a top jaw whose lip reaches ``lip`` past the back."""
    w, h, t = width, height, wall
    return np.array([[0, 0], [w, 0], [w, t], [t, t], [t, h - t], [lip + t, h - t], [lip + t, h], [0, h]], dtype=np.float64)


def l_profile(width: float, height: float, wall: float) -> np.ndarray:
    """An L bracket's profile (metres, counter-clockwise): a foot ``width`` long and an upright ``height`` tall, ``wall`` thick."""
    w, h, t = width, height, wall
    return np.array([[0, 0], [w, 0], [w, t], [t, t], [t, h], [0, h]], dtype=np.float64)


def z_profile(foot: float, top: float, height: float, wall: float) -> np.ndarray:
    """A Z bracket's profile (metres, counter-clockwise): a foot reaching ``foot`` left of the web, the web ``height`` tall,
    a top flange reaching ``top`` right of it, all ``wall`` thick."""
    f, g, h, t = foot, top, height, wall
    return np.array([[0, 0], [f + t, 0], [f + t, h - t], [f + t + g, h - t], [f + t + g, h], [f, h], [f, t], [0, t]], dtype=np.float64)


def _u(rng: np.random.Generator) -> np.ndarray:
    return u_profile(rng.uniform(0.10, 0.13), rng.uniform(0.05, 0.08), rng.uniform(0.012, 0.018), rng.uniform(0.01, 0.015))


def _c(rng: np.random.Generator) -> np.ndarray:
    return c_profile(rng.uniform(0.07, 0.10), rng.uniform(0.06, 0.09), rng.uniform(0.012, 0.018), rng.uniform(0.02, 0.03))


def _l(rng: np.random.Generator) -> np.ndarray:
    return l_profile(rng.uniform(0.08, 0.12), rng.uniform(0.05, 0.08), rng.uniform(0.012, 0.02))


def _t(rng: np.random.Generator) -> np.ndarray:
    w, h, t, s = rng.uniform(0.09, 0.12), rng.uniform(0.05, 0.07), rng.uniform(0.012, 0.018), rng.uniform(0.02, 0.03)
    m = w / 2
    return np.array([[0, 0], [w, 0], [w, t], [m + s / 2, t], [m + s / 2, h], [m - s / 2, h], [m - s / 2, t], [0, t]])


def _e(rng: np.random.Generator) -> np.ndarray:
    w, h, t, f = rng.uniform(0.10, 0.13), rng.uniform(0.04, 0.06), rng.uniform(0.01, 0.015), rng.uniform(0.012, 0.016)
    m = w / 2
    return np.array([[0, 0], [w, 0], [w, h], [w - f, h], [w - f, t], [m + f / 2, t], [m + f / 2, h], [m - f / 2, h],
                     [m - f / 2, t], [f, t], [f, h], [0, h]])


_PROFILES: dict[str, Callable[[np.random.Generator], np.ndarray]] = {"u_channel": _u, "c_clamp": _c, "l_bracket": _l, "t_bracket": _t,
                                                                     "e_profile": _e}


def concave_part(family: str, rng: np.random.Generator):  # type: ignore[no-untyped-def]
    """One part of a family (see :data:`FAMILIES`), its dimensions drawn from ``rng``; a closed trimesh mesh."""
    if family == "ring":
        outer = rng.uniform(0.035, 0.05)
        return ring(outer, outer - rng.uniform(0.008, 0.014), rng.uniform(0.025, 0.04))
    if family not in _PROFILES:
        raise ValueError(f"unknown part family {family!r} (one of {', '.join(FAMILIES)})")
    return extrude(_PROFILES[family](rng), rng.uniform(0.035, 0.06))


def write_concave_parts(directory: str | Path, seed: int = 0, families: tuple[str, ...] = FAMILIES) -> list[Path]:
    """One OBJ per family in ``directory`` (named after it, so that the folder is an object set), drawn from ``seed``."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    out = []
    for k, family in enumerate(families):
        mesh = concave_part(family, np.random.default_rng([seed, k]))
        path = directory / f"{family}.obj"
        mesh.export(path)
        out.append(path)
    return out
