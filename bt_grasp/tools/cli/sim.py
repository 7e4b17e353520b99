"""``bt-grasp sim``: the simulated cell (``snapshot``: what the wrist camera sees, and an overview; ``parts``: generated
concave parts as an object set)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from bt_grasp.tools.cli.common import EXIT_BAD_INPUT, EXIT_OK, FRACTION, SEED, BadInput, object_set, output_folder, sim_target


def add_parser(sub: Any) -> None:
    p = sub.add_parser("sim", help="the simulated cell")
    sim = p.add_subparsers(dest="sim_command", required=True, metavar="SIM_COMMAND")
    q = sim.add_parser("snapshot", help="write what the wrist camera sees (RGB, depth) and an overview of the cell")
    q.add_argument("--scene", default="tabletop", help="tabletop, printer, or a scene file (default tabletop)")
    q.add_argument("--objects", default="default", help="'default', 'random:N' or a directory of OBJ/STL meshes")
    q.add_argument("--target", default=None, help="a class that must be in the scene")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--light", type=FRACTION, default=None, help="light level 0 to 1 (default: the scene's)")
    q.add_argument("--out", required=True, help="folder to write the images to")
    q.add_argument("--gui", action="store_true", help="also open pybullet's window (needs a display)")
    q.set_defaults(func=cmd_sim_snapshot)
    g = sim.add_parser("parts", help="write generated concave parts (U channels, C clamps, L and T brackets, E profiles, rings) "
                                     "as a folder of OBJ meshes, one class each, for --objects")
    g.add_argument("--out", required=True, help="folder to write the meshes to")
    g.add_argument("--seed", type=SEED, default=0, help="seed of the parts' dimensions")
    g.set_defaults(func=cmd_sim_parts)


def cmd_sim_parts(args: argparse.Namespace) -> int:
    from hal.sim.parts import write_concave_parts

    out = output_folder(args.out)
    for path in write_concave_parts(out, args.seed):
        print(f"wrote {path}")
    return EXIT_OK


def cmd_sim_snapshot(args: argparse.Namespace) -> int:
    import os

    from hal.sim.cell import make_sim_cell
    from hal.sim.scene import SceneError
    from hal.sim.snapshot import write_snapshot

    if args.gui and not os.environ.get("DISPLAY"):
        raise BadInput("--gui needs a display (DISPLAY is not set)")
    output_folder(args.out)
    objects = object_set(args.objects, args.seed)
    sim_target(args.target, objects)
    try:
        cell = make_sim_cell(args.scene, objects, target=args.target, seed=args.seed, light=args.light, gui=args.gui)
    except SceneError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyError as exc:
        raise BadInput(str(exc).strip('"')) from None
    try:
        frame = cell.camera.capture()
        assert cell.world is not None
        paths = write_snapshot(frame, cell.world.render_overview(), args.out)
        print(f"scene {cell.scene.name if cell.scene else args.scene}, seed {args.seed}: {', '.join(cell.ground_truth.object_names()) if cell.ground_truth else ''}")
        for path in paths:
            print(f"wrote {path}")
        if args.gui:
            print("close the window or press Ctrl-C to finish")
            import pybullet

            while pybullet.isConnected(cell.world.client):
                cell.world.step()
    finally:
        cell.close()
    return EXIT_OK
