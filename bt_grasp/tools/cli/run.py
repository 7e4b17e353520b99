"""``bt-grasp run``: run a tree, printing it tick by tick (no cell, the simulated cell, or a real one)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bt_grasp.tools.cli.common import (
    FRACTION, POSITIVE, SEED, SIM_TICK_RATE, TICK_RATE, BadInput, input_file, load, number, object_set, open_real_cell, output_file,
    output_folder, registry, sim_target, text_options, text_printer, text_view,
)


def add_parser(sub: Any) -> None:
    from bt_grasp.tools.cli.view import serve_option

    p = sub.add_parser("run", help="run a tree, printing it tick by tick")
    p.add_argument("tree", help="the YAML tree file, or a shipped tree's name (pick_tabletop)")
    p.add_argument("--seed", type=SEED, default=0, help="seed of the run (default 0)")
    p.add_argument("--tick-rate", type=TICK_RATE, default=None, help=f"ticks per second of the clock (default 10; {SIM_TICK_RATE:g} in a simulated cell)")
    p.add_argument("--max-ticks", type=number(int, min=1), default=None, help="stop after this many ticks")
    p.add_argument("--max-time", type=POSITIVE, default=None, help="stop after this many seconds of the clock")
    p.add_argument("--realtime", action="store_true", help="tick against the wall clock instead of simulated time (a simulated cell is "
                   "held to it, and the behaviours' computations run on a worker thread while the tree ticks)")
    p.add_argument("--log", help="write the run log (JSONL) to this file")
    p.add_argument("--run-folder", default=None, metavar="DIR",
                   help="the run's own folder, where its decision pictures go (default: beside --log, LOG_files/ for LOG.jsonl; "
                        "without --log, a new out/runs/TREE-N/)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="initial blackboard value (YAML), overriding the file's")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="value of a parameter the tree file declares")
    p.add_argument("--scene", default=None, help="run in the simulated cell: tabletop, printer, or a scene file")
    p.add_argument("--objects", default=None, help="with --scene: 'default' or a directory of OBJ/STL meshes")
    p.add_argument("--target", default=None, help="the class to pick (sets the blackboard's target)")
    p.add_argument("--light", type=FRACTION, default=None, help="with --scene: light level 0 to 1")
    p.add_argument("--cell", default=None, metavar="FILE", help="run on the real cell of this cell file (hal/real/example_cell.yaml)")
    p.add_argument("--yes", action="store_true", help="with --cell: start without asking for confirmation")
    p.add_argument("--speed", type=number(float, above=0, max=1), default=None, help="with --cell: fraction of the UR5's joint speeds (default: the cell file's, 0.25)")
    text_options(p)
    serve_option(p)
    p.set_defaults(func=cmd_run)


def uses(tree: Any, base: type) -> bool:
    """Whether any behaviour of the tree is a ``base`` (:class:`~behaviours.cell.CellLeaf`: it drives a cell, a robot real or
    simulated; :class:`~behaviours.cell.PictureLeaf`: it draws)."""
    known = registry()
    return any(n.kind == "behaviour" and issubclass(known.get(n.type).cls, base) for n in tree.nodes)


#: Where a run without --log or --run-folder keeps its files: a new numbered folder per run, named after the tree's file.
RUNS_FOLDER = "out/runs"


def run_folder(args: argparse.Namespace, tree: Any) -> Any:
    """The run's own folder (:class:`~bt_grasp.tree.runlog.RunFolder`): ``--run-folder``, else beside ``--log``, else a new
    ``out/runs/TREE-N``; None when no leaf of the tree draws (nothing to keep), checked before the run starts."""
    from behaviours.cell import PictureLeaf
    from bt_grasp.tree.runlog import RunFolder

    if not uses(tree, PictureLeaf):
        return None
    log_dir = Path(args.log).parent if args.log is not None else None
    if args.run_folder is not None:
        return RunFolder(args.run_folder, log_dir)
    if args.log is not None:
        folder = RunFolder.beside(args.log)
        output_folder(str(folder.wanted), "the run's folder beside --log (or give --run-folder)")
        return folder
    output_folder(RUNS_FOLDER, "the runs' folder (give --log or --run-folder)")
    return RunFolder(Path(RUNS_FOLDER) / Path(tree.file).stem, numbered=True)


def check_options(args: argparse.Namespace) -> None:
    """What can be told from the command line alone, before the tree is read: options that need another one, the log's path."""
    if args.cell is not None and args.scene is not None:
        raise BadInput("--cell (a real cell) and --scene (a simulated one) exclude each other")
    if args.cell is None and (args.yes or args.speed is not None):
        raise BadInput(f"{'--yes' if args.yes else '--speed'} is for a real cell (--cell FILE)")
    if args.cell is not None:
        input_file(args.cell, "--cell")
        for option, value in (("--light", args.light), ("--objects", args.objects)):
            if value is not None:
                raise BadInput(f"{option} is for the simulated cell (--scene), not a real one (--cell)")
    text_view(args)
    if args.target is not None and any(item.partition("=")[0].strip().lstrip("/") == "target" for item in args.set):
        raise BadInput("--target and --set target=... both set the target: give one")
    if args.log is not None:
        output_file(args.log, "--log", inputs=[args.tree, *([args.cell] if args.cell else []), *([args.scene] if args.scene else [])])
    if args.run_folder is not None:
        output_folder(args.run_folder, "--run-folder")


def cmd_run(args: argparse.Namespace) -> int:
    from behaviours.cell import CellLeaf
    from bt_grasp.clock import PacedClock
    from bt_grasp.tools.cli.view import after_run, live_view
    from bt_grasp.tree import RunLog, Runner, SimulatedClock, WallClock

    check_options(args)
    if args.target is not None:
        args.set = [*args.set, f"target={args.target}"]
    tree = load(args.tree, args)
    if args.log is not None:
        output_file(args.log, "--log", inputs=tree.files)
    folder = run_folder(args, tree)
    if args.scene is None and args.cell is None and uses(tree, CellLeaf):
        args.scene = tree.scene or "tabletop"
        print(f"(the tree needs a cell and no --scene was given: running it in the simulated {args.scene} cell)", file=sys.stderr)
    if args.scene is None:
        for option, value in (("--light", args.light), ("--objects", args.objects)):
            if value is not None:
                raise BadInput(f"{option} is for the simulated cell: give --scene (this tree drives no cell)")
    tick_rate = args.tick_rate if args.tick_rate is not None else (SIM_TICK_RATE if args.scene and not args.cell else 10.0)
    printer = text_printer(args, sys.stdout)
    listeners: list[Callable[[dict[str, Any]], None]] = [printer]
    log: Any = None
    view = live_view(args, tree, listeners)  # --serve

    def runner(clock: Any, cell: Any = None) -> Any:
        return Runner(tree, clock, tick_rate=tick_rate, max_ticks=args.max_ticks, max_time=args.max_time,
                      seed=args.seed, listeners=listeners, setup_kwargs={"cell": cell} if cell else None, folder=folder)

    def start_log() -> None:
        nonlocal log
        if args.log and log is None:
            try:
                log = RunLog(args.log)
            except OSError as exc:
                raise BadInput(f"--log '{args.log}': cannot write it ({exc.strerror or exc})") from None
            listeners.insert(0, log.event)

    cell = None
    try:
        if args.scene:
            from hal.sim.cell import make_sim_cell
            from hal.sim.scene import SceneError

            objects = object_set("default" if args.objects is None else args.objects, args.seed)
            sim_target(tree.blackboard.get("/target"), objects, "--target" if args.target is not None else "the target (/target)")
            start_log()
            try:
                cell = make_sim_cell(args.scene, objects, target=tree.blackboard.get("/target"), seed=args.seed, light=args.light)
            except (SceneError, KeyError) as exc:
                raise BadInput(str(exc).strip('"')) from None
            cell.events.extend(listeners)
            clock: Any = PacedClock(cell.clock) if args.realtime else cell.clock  # held to the wall clock: computations on a worker
        elif args.cell:
            cell = real_cell(args, tree.blackboard.get("/target"))
            start_log()
            cell.events.extend(listeners)
            clock = cell.clock
        else:
            start_log()
            clock = WallClock() if args.realtime else SimulatedClock()
    except KeyboardInterrupt:  # before the first tick: the log still holds a whole run (its start, and its end: interrupted)
        try:
            start_log()
        except BadInput:
            pass
        if log is not None:
            try:
                runner(SimulatedClock()).abandon()
            finally:
                log.close()
        if cell is not None:
            cell.close()
        raise
    except BaseException:
        if log is not None:
            log.close()
        if cell is not None:
            cell.close()
        if view is not None:
            view.close()
        raise
    try:
        result = runner(clock, cell).run()
        twin_outcome(cell, tree.blackboard.get("/target"), result.error.value)
    finally:
        if log is not None:
            log.close()
        if cell is not None:
            from hal.interfaces import DeviceFault

            try:
                cell.close()
            except DeviceFault as exc:  # the run's result stands; say what could not be closed
                print(f"bt-grasp: {exc}", file=sys.stderr)
    if view is not None:
        after_run(view, result)
    return result.exit_code


def twin_outcome(cell: Any, target: str | None, error: str) -> None:
    """After a run on a twin cell: what the simulator's ground truth says of it (the bench's judge), on stderr."""
    twin = getattr(cell, "twin", None)
    if twin is None or target is None:
        return
    from bt_grasp.tools.bench.attempt import judge

    twin.still()  # the world stands still while it is judged
    stops = "".join(f"; the controller's {e.reason} at t = {e.sim_time:.2f} s" for e in twin.process.measurements().safety_events)
    print(f"twin: {judge(twin.truth, target, error)} (the simulator's ground truth for {target}){stops}", file=sys.stderr)


def real_cell(args: argparse.Namespace, target: str | None = None) -> Any:
    """Open the real cell of ``--cell`` (placing ``target`` first in a twin's scene) and ask before anything moves (unless
    ``--yes``, or the cell is a twin)."""
    cell = open_real_cell(args.cell, args.speed, target)
    if not args.yes and getattr(cell, "twin", None) is None:
        try:
            answer = input("The arm will move. Is the workspace clear and the emergency stop at hand? Type 'yes' to start: ") if sys.stdin.isatty() else ""
        except (EOFError, KeyboardInterrupt):
            answer = ""
        if answer.strip().lower() != "yes":
            cell.close()
            raise BadInput("not confirmed: nothing moved (give --yes to start without asking)")
    return cell
