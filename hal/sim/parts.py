"""Concave parts, generated: closed meshes of profiles (U channels, C clamps, L and T brackets, E profiles) and rings.

The default six objects are compounds of convex primitives; these are single
concave meshes, as a user's CAD exports are, so the simulator must decompose
them to get their contacts right (:mod:`hal.sim.decompose`).  Every part is
a closed, consistently wound mesh whose graspable widths fit the 2F-140, with
its dimensions drawn from a seed.

    bt-grasp sim parts --out my_parts --seed 0        # then: bt-grasp bench ... --objects my_parts
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

#: The profile families and their generators (each returns a polygon in its plane, metres, counter-clockwise).
FAMILIES = ("u_channel", "c_clamp", "l_bracket", "t_bracket", "e_profile", "ring")


def ear_clip(polygon: np.ndarray) -> np.ndarray:
    """(T, 3) vertex indices of triangles covering a simple polygon (n, 2), counter-clockwise, by ear clipping.

    Raises:
        ValueError: the polygon is not simple and counter-clockwise (no ear found).
    """
    pts = np.asarray(polygon, dtype=np.float64)
    left = list(range(len(pts)))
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


def extrude(profile: np.ndarray, depth: float):  # type: ignore[no-untyped-def]
    """A closed prism: the profile (n, 2) in the x-z plane (x right, z up, counter-clockwise seen from -y) extruded
    ``depth`` metres along y, centred on y = 0."""
    import trimesh

    n = len(profile)
    front = np.column_stack([profile[:, 0], np.full(n, -depth / 2), profile[:, 1]])
    back = front + [0.0, depth, 0.0]
    caps = ear_clip(profile)
    faces = [caps[:, ::-1], caps + n]  # the -y cap faces -y, the +y cap +y
    sides = [[i, (i + 1) % n, (i + 1) % n + n] for i in range(n)] + [[i, (i + 1) % n + n, i + n] for i in range(n)]
    mesh = trimesh.Trimesh(np.vstack([front, back]), np.vstack([*faces, np.array(sides)]), process=True)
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


def _u(rng: np.random.Generator) -> np.ndarray:
    w, h, t, b = rng.uniform(0.10, 0.13), rng.uniform(0.05, 0.08), rng.uniform(0.012, 0.018), rng.uniform(0.01, 0.015)
    return np.array([[0, 0], [w, 0], [w, h], [w - t, h], [w - t, b], [t, b], [t, h], [0, h]])


def _c(rng: np.random.Generator) -> np.ndarray:
    w, h, t, lip = rng.uniform(0.07, 0.10), rng.uniform(0.06, 0.09), rng.uniform(0.012, 0.018), rng.uniform(0.02, 0.03)
    return np.array([[0, 0], [w, 0], [w, t], [t, t], [t, h - t], [lip + t, h - t], [lip + t, h], [0, h]])


def _l(rng: np.random.Generator) -> np.ndarray:
    w, h, t = rng.uniform(0.08, 0.12), rng.uniform(0.05, 0.08), rng.uniform(0.012, 0.02)
    return np.array([[0, 0], [w, 0], [w, t], [t, t], [t, h], [0, h]])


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
