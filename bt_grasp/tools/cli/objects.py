"""``bt-grasp objects``: object sets made for the cell (``generate``: parts of a family like real ones, as a folder of
OBJ meshes with their manifest, for ``--objects``; ``families``: the families and their ranges)."""

from __future__ import annotations

import argparse
from typing import Any

from bt_grasp.tools.cli.common import COUNT, EXIT_OK, SEED, BadInput, output_folder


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
    except ValueError as exc:  # a manifest already there that is not ours to merge into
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
