"""``bt-grasp run``: run a tree, printing it tick by tick (no cell, the simulated cell, or a real one)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from bt_grasp.tools.cli.common import SIM_TICK_RATE, BadInput, colour, load, object_set, open_real_cell, registry, text_options


def add_parser(sub: Any) -> None:
    p = sub.add_parser("run", help="run a tree, printing it tick by tick")
    p.add_argument("tree", help="the YAML tree file")
    p.add_argument("--seed", type=int, default=0, help="seed of the run (default 0)")
    p.add_argument("--tick-rate", type=float, default=None, help=f"ticks per second of the clock (default 10; {SIM_TICK_RATE:g} in a simulated cell)")
    p.add_argument("--max-ticks", type=int, default=None, help="stop after this many ticks")
    p.add_argument("--max-time", type=float, default=None, help="stop after this many seconds of the clock")
    p.add_argument("--realtime", action="store_true", help="tick against the wall clock instead of simulated time (a simulated cell is "
                   "held to it, and the behaviours' computations run on a worker thread while the tree ticks)")
    p.add_argument("--log", help="write the run log (JSONL) to this file")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="initial blackboard value (YAML), overriding the file's")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="value of a parameter the tree file declares")
    p.add_argument("--scene", default=None, help="run in the simulated cell: tabletop, printer, or a scene file")
    p.add_argument("--objects", default="default", help="with --scene: 'default' or a directory of OBJ/STL meshes")
    p.add_argument("--target", default=None, help="the class to pick (sets the blackboard's target)")
    p.add_argument("--light", type=float, default=None, help="with --scene: light level 0 to 1")
    p.add_argument("--cell", default=None, metavar="FILE", help="run on the real cell of this cell file (hal/real/example_cell.yaml)")
    p.add_argument("--yes", action="store_true", help="with --cell: start without asking for confirmation")
    p.add_argument("--speed", type=float, default=None, help="with --cell: fraction of the UR5's joint speeds (default: the cell file's, 0.25)")
    text_options(p)
    p.set_defaults(func=cmd_run)


def needs_cell(tree: Any) -> bool:
    """Whether any behaviour of the tree drives a cell (a robot, real or simulated)."""
    from behaviours.cell import CellLeaf

    known = registry()
    return any(n.kind == "behaviour" and issubclass(known.get(n.type).cls, CellLeaf) for n in tree.nodes)


def cmd_run(args: argparse.Namespace) -> int:
    from bt_grasp.clock import PacedClock
    from bt_grasp.tree import RunLog, Runner, SimulatedClock, TickPrinter, WallClock

    if args.target is not None:
        args.set = [*args.set, f"target={args.target}"]
    tree = load(args.tree, args)
    if args.cell is not None and args.scene is not None:
        raise BadInput("--cell (a real cell) and --scene (a simulated one) exclude each other")
    if args.cell is None and (args.yes or args.speed is not None):
        raise BadInput("--yes and --speed are for a real cell (--cell FILE)")
    if args.scene is None and args.cell is None and needs_cell(tree):
        args.scene = tree.scene or "tabletop"
        print(f"(the tree needs a cell and no --scene was given: running it in the simulated {args.scene} cell)", file=sys.stderr)
    tick_rate = args.tick_rate if args.tick_rate is not None else (SIM_TICK_RATE if args.scene and not args.cell else 10.0)
    if tick_rate <= 0:
        raise BadInput(f"--tick-rate must be positive, got {tick_rate}")
    printer = TickPrinter(sys.stdout, every_tick=args.every_tick, quiet=args.quiet, colour=colour(args.colour, sys.stdout))
    listeners: list[Callable[[dict[str, Any]], None]] = [printer]
    log = RunLog(args.log) if args.log else None
    if log is not None:
        listeners.insert(0, log.event)
    cell = None
    if args.scene:
        from hal.sim.cell import make_sim_cell
        from hal.sim.scene import SceneError

        target = tree.blackboard.get("/target")
        try:
            cell = make_sim_cell(args.scene, object_set(args.objects, args.seed), target=target, seed=args.seed, light=args.light)
        except (SceneError, KeyError) as exc:
            raise BadInput(str(exc).strip('"')) from None
        cell.events.extend(listeners)
        clock: Any = PacedClock(cell.clock) if args.realtime else cell.clock  # held to the wall clock: computations on a worker
    elif args.cell:
        cell = real_cell(args)
        cell.events.extend(listeners)
        clock = cell.clock
    else:
        clock = WallClock() if args.realtime else SimulatedClock()
    try:
        result = Runner(tree, clock, tick_rate=tick_rate, max_ticks=args.max_ticks, max_time=args.max_time,
                        seed=args.seed, listeners=listeners, setup_kwargs={"cell": cell} if cell else None).run()
    finally:
        if log is not None:
            log.close()
        if cell is not None:
            from hal.interfaces import DeviceFault

            try:
                cell.close()
            except DeviceFault as exc:  # the run's result stands; say what could not be closed
                print(f"bt-grasp: {exc}", file=sys.stderr)
    return result.exit_code


def real_cell(args: argparse.Namespace) -> Any:
    """Open the real cell of ``--cell`` and ask before anything moves (unless ``--yes``)."""
    cell = open_real_cell(args.cell, args.speed)
    if not args.yes:
        try:
            answer = input("The arm will move. Is the workspace clear and the emergency stop at hand? Type 'yes' to start: ") if sys.stdin.isatty() else ""
        except (EOFError, KeyboardInterrupt):
            answer = ""
        if answer.strip().lower() != "yes":
            cell.close()
            raise BadInput("not confirmed: nothing moved (give --yes to start without asking)")
    return cell
