"""``bt-grasp objects``: object sets made for the cell (``generate``: parts of a family like real ones, as a folder of
OBJ meshes with their manifest, for ``--objects``; ``families``: the families and their ranges; ``picture``: a folder
of meshes drawn in a grid, each with its class, size and mass)."""

from __future__ import annotations

import argparse
from typing import Any

from bt_grasp.tools.cli.common import COUNT, EXIT_OK, SEED, BadInput, object_set, output_file, output_folder


def add_parser(sub: Any) -> None:
    from hal.sim.families import SPLITS

    p = sub.add_parser("objects", help="generated object sets (families of parts like real ones)")
    objects = p.add_subparsers(dest="objects_command", required=True, metavar="OBJECTS_COMMAND")
    g = objects.add_parser("generate", help="write COUNT parts of a family (or of each, with 'all') as watertight OBJ meshes named by "
                                            "class, with a manifest (objects.yaml) of each one's size, mass, material and family")
    g.add_argument("--family", required=True, help="a family (see 'bt-grasp objects families'), or 'all' for COUNT of each")
    g.add_argument("--count", type=COUNT, default=1, help="parts of the family (of each family, with 'all'; default 1)")
    g.add_argument("--seed", type=SEED, default=0, help="seed of the parts' shapes, sizes and materials (default 0)")
    g.add_argument("--split", choices=tuple(SPLITS), default="train",
                   help="which set: train and test draw from separate streams and share no mesh (default train)")
    g.add_argument("--out", required=True, help="folder to write the meshes and objects.yaml to (entries of other classes in it are kept)")
    g.set_defaults(func=cmd_objects_generate)
    f = objects.add_parser("families", help="list the families, their size and mass ranges and their materials")
    f.set_defaults(func=cmd_objects_families)
    q = objects.add_parser("picture", help="draw the meshes of a folder (an object set) in a grid, each with its class, size and mass")
    q.add_argument("folder", help="a folder of OBJ/STL meshes, with or without its objects.yaml")
    q.add_argument("--out", required=True, help="the PNG to write")
    q.add_argument("--columns", type=COUNT, default=4, help="meshes per row (default 4)")
    q.set_defaults(func=cmd_objects_picture)


def cmd_objects_generate(args: argparse.Namespace) -> int:
    from bt_grasp.tree.registry import suggest
    from hal.sim.families import FAMILIES, write_family
    from hal.sim.objects import MANIFEST

    if args.family != "all" and args.family not in FAMILIES:
        raise BadInput(f"--family {args.family!r}: no such family{suggest(args.family, [*FAMILIES, 'all'])} "
                       f"(families: {', '.join(FAMILIES)}, or all)")
    out = output_folder(args.out)
    try:
        parts = write_family(out, args.family, args.count, args.seed, args.split)
    except ValueError as exc:  # a manifest already there that is not ours to merge into, a mesh that is not ours to replace
        raise BadInput(f"--out {args.out}: {exc}") from None
    for part in parts:
        x, y, z = (e * 100 for e in part.extents)
        print(f"wrote {out / (part.name + '.obj')}: {x:.1f} x {y:.1f} x {z:.1f} cm, {part.mass * 1000:.0f} g of {part.material}")
    print(f"wrote {out / MANIFEST} ({len(parts)} parts, {args.split} split, seed {args.seed})")
    return EXIT_OK


def cmd_objects_families(args: argparse.Namespace) -> int:
    from hal.sim.families import FAMILIES, MATERIALS

    for fam in FAMILIES.values():
        materials = ", ".join(f"{m} ({MATERIALS[m].density:g} kg/m^3)" for m in fam.materials)
        print(f"{fam.name:14s} {fam.size[0] * 100:g}-{fam.size[1] * 100:g} cm, {fam.mass[0] * 1000:g}-{fam.mass[1] * 1000:g} g; "
              f"{fam.what}; {materials}")
    return EXIT_OK


def cmd_objects_picture(args: argparse.Namespace) -> int:
    out = output_file(args.out)
    if out.suffix.lower() != ".png":
        raise BadInput(f"--out '{args.out}': the picture is a PNG (name it .png)")
    objects = object_set(args.folder)
    draw_object_set(objects, out, args.columns)
    print(f"wrote {out} ({len(objects)} classes)")
    return EXIT_OK


def draw_object_set(objects: dict[str, Any], path: Any, columns: int = 4) -> None:
    """The object classes' meshes, each in its object frame (z up, resting as the cell spawns it), shaded from above in a
    grid of ``columns``, each titled with its class, its size along x, y, z (cm) and its mass (g), written to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    rows = -(-len(objects) // columns)
    fig = plt.figure(figsize=(3.0 * columns, 3.0 * rows), dpi=100)
    light = np.array([0.4, -0.5, 0.75]) / np.linalg.norm([0.4, -0.5, 0.75])
    elevation, azimuth = np.radians(28.0), np.radians(-60.0)
    towards_eye = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    for k, (name, spec) in enumerate(objects.items()):
        mesh = spec.to_trimesh()
        ax = fig.add_subplot(rows, columns, k + 1, projection="3d")
        front = mesh.face_normals @ towards_eye > 0.0  # the faces turned away are hidden: matplotlib does not sort depth per pixel
        shade = 0.35 + 0.65 * np.clip(mesh.face_normals[front] @ light, 0.0, 1.0)
        colours = np.column_stack([0.30 * shade, 0.50 * shade, 0.80 * shade, np.ones(len(shade))])
        ax.add_collection3d(Poly3DCollection(mesh.triangles[front], facecolors=colours, edgecolors=colours, linewidths=0.2))
        lo, hi = mesh.bounds
        half = float(np.max(hi - lo)) / 2
        centre = (lo + hi) / 2
        ax.set_xlim(centre[0] - half, centre[0] + half)
        ax.set_ylim(centre[1] - half, centre[1] + half)
        ax.set_zlim(0.0, 2 * half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=np.degrees(elevation), azim=np.degrees(azimuth))
        ax.set_axis_off()
        mass = spec.mass if spec.mass is not None else spec.density * float(mesh.volume)
        x, y, z = (hi - lo) * 100
        ax.set_title(f"{name}\n{x:.1f} x {y:.1f} x {z:.1f} cm, {mass * 1000:.0f} g", fontsize=9)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
