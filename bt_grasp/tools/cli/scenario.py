"""``bt-grasp scenario``: scenario files (tree, scene, faults, expectations), or a random fault soak."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from bt_grasp.tools.cli.common import (
    EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, POSITIVE, SEED, BadInput, check_scene, input_file, load, number, object_set, sim_target,
    tree_file,
)


def add_parser(sub: Any) -> None:
    p = sub.add_parser("scenario", help="run scenario files (tree, scene, faults, expectations), or a random fault soak")
    p.add_argument("paths", nargs="*", metavar="FILE_OR_DIR", help="scenario files, or folders of them")
    p.add_argument("--random", type=number(int, min=1, max=10**6), default=None, metavar="N", help="run the tree under N random fault schedules instead")
    p.add_argument("--seed", type=SEED, default=None, help="seed of the random schedules")
    p.add_argument("--tree", default=None, help="with --random: the tree file, or a shipped tree's name (default pick_tabletop); with "
                                                "scenario files: run each with this tree instead of its own (its scene, faults and expectations kept)")
    p.add_argument("--scene", default=None, help="with --random: the scene")
    p.add_argument("--objects", default=None, help="with --random: the object set")
    p.add_argument("--target", default=None, help="with --random: the class to pick (default: the tree's)")
    p.add_argument("--max-time", type=POSITIVE, default=None, help="with --random: simulated seconds per run")
    p.add_argument("--workers", type=number(int, min=1, max=1024), default=None, help="with --random: worker processes")
    p.add_argument("--cell", default=None, metavar="FILE", help="run the scenario files through the twin of this twin cell file "
                                                               "(hal/real/twin_cell.yaml): the real backends, the faults at the emulators, in real time")
    p.set_defaults(func=cmd_scenario)


def cmd_scenario(args: argparse.Namespace) -> int:
    from collections import Counter

    from bt_grasp.progress import Progress
    from bt_grasp.tools.scenario import Scenario, ScenarioError, load_scenario, run_scenario, scenario_files, soak
    from bt_grasp.tree import TreeError
    from bt_grasp.tree.text import printable

    soak_options = {"--seed": args.seed, "--scene": args.scene, "--objects": args.objects, "--target": args.target,
                    "--max-time": args.max_time, "--workers": args.workers}
    if args.random is None:
        given = [option for option, value in soak_options.items() if value is not None]
        if given:
            raise BadInput(f"{', '.join(given)}: for the fault soak only (--random N)")
    else:
        if args.paths:
            raise BadInput("--random N runs the fault soak: give it no scenario files (or run the files without --random)")
        if args.cell is not None:
            raise BadInput("--cell: the scenario files run through a twin, not the fault soak (--random N)")
        args.seed = 0 if args.seed is None else args.seed
        args.tree = tree_file("pick_tabletop" if args.tree is None else args.tree)  # a file, or a shipped tree by its name
        args.scene = "tabletop" if args.scene is None else args.scene
        args.objects = "default" if args.objects is None else args.objects
        args.max_time = 150.0 if args.max_time is None else args.max_time
        args.workers = 1 if args.workers is None else args.workers
        base = Scenario("soak", "<soak>", args.tree, args.scene, objects=args.objects, target=args.target, max_time=args.max_time)
        try:
            tree = load(args.tree)
        except TreeError as exc:
            print(str(exc), file=sys.stderr)
            return EXIT_BAD_INPUT
        check_scene(args.scene)
        objects = object_set(args.objects, args.seed)
        sim_target(args.target if args.target is not None else tree.blackboard.get("/target"), objects)

        counts: Counter[str] = Counter()

        def show(run: Any) -> None:
            kinds = ", ".join(f"{f.device}.{f.kind}" for f in run.faults)
            progress.note(f"{run.index:4d}  {run.verdict:12s}  {run.result.error:16s}  [{kinds}]" + (f"  {run.reason}" if run.verdict == "unsafe" else ""),
                          sys.stdout)
            counts[run.verdict] += 1
            progress.update(figures=f"{counts['success']} success, {counts['safe_failure']} safe failure, {counts['unsafe']} unsafe")

        with Progress(args.random, "soak", "run", sys.stderr) as progress:
            runs = soak(base, args.random, args.seed, workers=args.workers, on_run=show)
        print(f"soak: {len(runs)} runs (seed {args.seed}): {counts['success']} success, {counts['safe_failure']} safe failure, "
              f"{counts['unsafe']} otherwise")
        return EXIT_OK if counts["unsafe"] == 0 else EXIT_FAILED
    if not args.paths:
        raise BadInput("scenario needs scenario files or folders, or --random N")
    if args.cell is not None:
        twin_cell_file(args.cell)
    try:
        scenarios = [load_scenario(f) for f in scenario_files(args.paths)]
    except ScenarioError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.tree is not None:  # the same scenarios with another tree: its file checked once, before any run
        import dataclasses

        args.tree = tree_file(args.tree)
        try:
            load(args.tree)
        except TreeError as exc:
            print(str(exc), file=sys.stderr)
            return EXIT_BAD_INPUT
        scenarios = [dataclasses.replace(s, tree=args.tree) for s in scenarios]
    failed = skipped = 0
    for scenario in scenarios:
        try:
            result = run_scenario(scenario, cell_file=args.cell)
        except ValueError as exc:  # what of the scenario this cell cannot carry out (a world fault on a twin ...)
            if args.cell is None:
                raise BadInput(f"{scenario.file}: {exc}") from None
            print(f"SKIP  {printable(scenario.name)}  (not through the twin: {printable(str(exc))})", flush=True)
            skipped += 1
            continue
        print(result.report(), flush=True)
        failed += not result.passed
    ran = len(scenarios) - skipped
    print(f"{ran - failed} of {ran} scenarios passed" + (f" through the twin of {args.cell}; {skipped} not run through it" if args.cell else ""))
    if ran == 0:  # nothing given could run through the twin
        return EXIT_BAD_INPUT
    return EXIT_OK if failed == 0 else EXIT_FAILED


def twin_cell_file(path: str) -> None:
    """Check ``--cell``: a twin cell file that loads.

    Raises:
        BadInput: no such file, a malformed one (its lines), or a real cell's file.
    """
    from hal.real.cell import CellFileError, load_cell_config

    input_file(path, "--cell")
    try:
        config = load_cell_config(path)
    except CellFileError as exc:
        raise BadInput(str(exc)) from None
    if config.twin is None:
        raise BadInput(f"--cell '{path}': not a twin cell file (no 'twin' key): scenarios inject faults, never on a real cell")
