"""``bt-grasp bench``: many seeded pick attempts in the simulated cell, with the thesis' tables (one tree, several, or a sweep)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bt_grasp.tools.cli.common import (
    check_scene,
    EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, POSITIVE, SEED, BadInput, assignments, executor, executor_arguments, input_file, number,
    object_set, output_folder, registry, tree_file,
)


#: Simulated seconds a pick attempt may take unless --max-time says otherwise.
ATTEMPT_TIME = 120.0
#: Simulated seconds a clutter round may take unless --max-time says otherwise.
CLUTTER_ROUND_TIME = 900.0


def add_parser(sub: Any) -> None:
    p = sub.add_parser("bench", help="many seeded pick attempts in the simulated cell, with the thesis' tables")
    p.add_argument("--tree", help="the tree to bench")
    p.add_argument("--compare", nargs="+", metavar="TREE", help="several trees on the same seeds, side by side")
    p.add_argument("--scene", default="tabletop", help="tabletop, printer, or a scene file")
    p.add_argument("--objects", default="default", help="'default', 'random:N' (pybullet_data's random objects) or a directory of OBJ/STL meshes")
    p.add_argument("--classes", default=None, help="comma-separated classes to pick (default: every class of the set)")
    p.add_argument("--trials-per-object", type=number(int, min=1, max=100000), default=20)
    p.add_argument("--seed", type=SEED, default=0)
    executor_arguments(p, "attempt")
    p.add_argument("--max-time", type=POSITIVE, default=None,
                   help=f"simulated seconds per attempt (default {ATTEMPT_TIME:g}), or per clutter round (default {CLUTTER_ROUND_TIME:g}), before it is stopped")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="value of a parameter the trees declare (each tree)")
    p.add_argument("--sweep", default=None, metavar="NAME=V1,V2,...",
                   help="one bench per value of a parameter the trees declare, and the curve of success against generation time")
    p.add_argument("--out", required=True, help="output folder (a rerun with the same folder resumes)")
    p.add_argument("--cell", default=None, metavar="FILE",
                   help="run every attempt through the twin of this twin cell file (hal/real/twin_cell.yaml): the real backends on "
                        "emulators of the attempt's scene and seed, in real time, judged from the twin's simulator (one worker unless --workers)")
    c = p.add_argument_group("the clutter protocol (VGN's clutter removal: rounds of clearing a pile; --protocol clutter)")
    c.add_argument("--protocol", choices=("picks", "clutter"), default="picks",
                   help="picks: seeded pick attempts (the default); clutter: rounds of clearing the table, GSR and DR")
    c.add_argument("--placement", default=None, help="the clutter scene: pile, packed, or a scene file (default pile)")
    c.add_argument("--objects-per-round", type=number(int, min=1, max=1000), default=None, help="objects placed in each round (default 5)")
    c.add_argument("--rounds", type=number(int, min=1, max=100000), default=None, help="rounds, each on a fresh scene of its own seed (default 20)")
    c.add_argument("--target-class", action="append", default=[], metavar="CLASS",
                   help="target-driven rounds: a class that must end in its bin (repeat for several, in order); each round places them")
    p.set_defaults(func=cmd_bench)


def cmd_clutter(args: argparse.Namespace) -> int:
    """``bt-grasp bench --protocol clutter``: rounds of the clearing tree (:mod:`bt_grasp.tools.bench.clutter`)."""
    from bt_grasp.tools.bench.clutter import ClutterSettings, clutter_markdown, run_clutter_bench
    from bt_grasp.tree import TreeError, load_tree

    for flag, given in (("--compare", args.compare), ("--sweep", args.sweep), ("--classes", args.classes)):
        if given is not None:
            raise BadInput(f"{flag} is not an option of --protocol clutter (one --tree; --target-class for target-driven rounds)")
    args.placement = args.placement or "pile"
    args.objects_per_round = args.objects_per_round or 5
    args.rounds = args.rounds or 20
    tree = tree_file(args.tree or "clear_table")
    input_file(tree, "--tree")
    output_folder(args.out)
    params = assignments(args.param, "--param")
    targets = tuple(args.target_class)
    if targets and "classes" not in params:  # a clearing tree's selective mode takes the targets, in order
        selective = {**params, "classes": list(targets), "order": params.get("order", "listed")}
        try:
            load_tree(tree, registry(), params=selective)
            params = selective
        except TreeError:
            pass  # a tree without those parameters: it is given the others only
    try:
        load_tree(tree, registry(), params=params)
    except TreeError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        check_scene(args.placement)
    except BadInput as exc:
        raise BadInput(str(exc).replace("--scene", "--placement", 1)) from None
    objects = object_set(args.objects, args.seed)
    unknown = [c for c in targets if c not in objects]
    if unknown:
        raise BadInput(f"--target-class: unknown class(es) {', '.join(unknown)} (known: {', '.join(objects)})")
    if len(set(targets)) != len(targets):
        raise BadInput(f"--target-class: a class given twice ({', '.join(targets)})")
    if len(targets) > args.objects_per_round:
        raise BadInput(f"--target-class: {len(targets)} targets do not fit --objects-per-round {args.objects_per_round}")
    if args.objects_per_round > len(objects):
        raise BadInput(f"--objects-per-round {args.objects_per_round}: a round places distinct classes, and the object set "
                       f"{args.objects!r} has {len(objects)}")
    settings = ClutterSettings(tree, args.placement, args.objects, args.objects_per_round, args.rounds, args.seed,
                               args.max_time if args.max_time is not None else CLUTTER_ROUND_TIME, tuple(sorted(params.items())), targets)
    runs_on = executor(args, warm=True)
    try:
        report = run_clutter_bench(settings, args.out, executor=runs_on)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    finally:
        runs_on.close()
    print(clutter_markdown(report))
    print(f"report: {Path(args.out) / 'report.md'} (and report.json, rounds.jsonl)")
    return EXIT_FAILED if report["lost_rounds"] else EXIT_OK


def cmd_bench(args: argparse.Namespace) -> int:
    from bt_grasp.tools.bench import BenchSettings, run_bench, to_markdown
    from bt_grasp.tree import TreeError, load_tree

    if args.protocol == "clutter":
        if args.cell is not None:
            raise BadInput("--cell: the twin benches pick attempts (--protocol picks), not clutter rounds")
        return cmd_clutter(args)
    if args.cell is not None:
        from bt_grasp.tools.cli.scenario import twin_cell_file

        twin_cell_file(args.cell)
        if args.objects != "default":
            raise BadInput(f"--objects {args.objects}: a twin's scene has the default objects (--cell)")
        if args.ray is not None:
            raise BadInput("--cell: a twin runs on this machine's loopback, not on a Ray cluster (--ray)")
    for flag, given in (("--placement", args.placement), ("--objects-per-round", args.objects_per_round), ("--rounds", args.rounds),
                        ("--target-class", args.target_class or None)):
        if given is not None:
            raise BadInput(f"{flag} belongs to --protocol clutter")
    if args.max_time is None:
        args.max_time = ATTEMPT_TIME
    if args.tree and args.compare:
        raise BadInput("--tree and --compare exclude each other (--compare TREE_A TREE_B ... benches several)")
    trees = list(args.compare or []) + ([args.tree] if args.tree else [])
    if not trees:
        raise BadInput("bench needs --tree TREE or --compare TREE_A TREE_B ...")
    if args.compare is not None and len(args.compare) < 2:
        raise BadInput(f"--compare takes two trees or more, got {len(args.compare)} (one tree: --tree)")
    if len(set(trees)) != len(trees):
        raise BadInput(f"--compare: a tree given twice ({', '.join(t for t in trees if trees.count(t) > 1)})")
    trees = [tree_file(tree) for tree in trees]  # a shipped tree by its name
    for tree in trees:
        input_file(tree, "--compare" if args.compare else "--tree")
    output_folder(args.out)
    params = assignments(args.param, "--param")
    sweep_name, sweep_values = None, []
    if args.sweep is not None:
        sweep_name, _, raw = args.sweep.partition("=")
        if not sweep_name.strip() or "=" not in args.sweep:
            raise BadInput(f"--sweep takes NAME=V1,V2,..., got {args.sweep!r}")
        sweep_values = [v for item in raw.split(",") if item for v in assignments([f"{sweep_name}={item}"], "--sweep").values()]
        if not sweep_name or not sweep_values or sweep_name in params:
            raise BadInput(f"--sweep takes NAME=V1,V2,... of a parameter not also given by --param, got {args.sweep!r}")
        if len({repr(v) for v in sweep_values}) != len(sweep_values):
            raise BadInput(f"--sweep {args.sweep!r}: a value given twice")
    for tree in trees:
        for value in sweep_values or [None]:
            try:
                load_tree(tree, registry(), params={**params, **({sweep_name: value} if sweep_name else {})})
            except TreeError as exc:
                print(str(exc), file=sys.stderr)
                return EXIT_BAD_INPUT
    check_scene(args.scene)
    objects = object_set(args.objects, args.seed)
    classes = tuple(args.classes.split(",")) if args.classes is not None else tuple(objects)
    if args.classes is not None and (not all(c.strip() for c in classes) or len(set(classes)) != len(classes)):
        raise BadInput(f"--classes takes class names separated by commas, each once, got {args.classes!r}")
    unknown = [c for c in classes if c not in objects]
    if unknown:
        raise BadInput(f"--classes: unknown class(es) {', '.join(unknown)} (known: {', '.join(objects)})")
    settings = BenchSettings(tuple(trees), args.scene, args.objects, classes, args.trials_per_object, args.seed, args.max_time,
                             tuple(sorted(params.items())), args.cell or "")
    runs_on = executor(args, warm=True)
    try:
        if sweep_name:
            from bt_grasp.tools.bench.report import sweep_markdown
            from bt_grasp.tools.bench.runner import run_sweep

            print(sweep_markdown(run_sweep(settings, sweep_name, sweep_values, args.out, executor=runs_on)))
            print(f"sweep: {Path(args.out) / 'sweep.md'} (and sweep.json, the plots, a bench per value in {args.out}/{sweep_name}=VALUE)")
            return EXIT_OK
        report = run_bench(settings, args.out, executor=runs_on)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    finally:
        runs_on.close()
    print(to_markdown(report))
    print(f"report: {Path(args.out) / 'report.md'} (and report.json, results.jsonl, plots)")
    return EXIT_FAILED if report["lost_attempts"] else EXIT_OK
