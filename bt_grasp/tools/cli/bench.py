"""``bt-grasp bench``: many seeded pick attempts in the simulated cell, with the thesis' tables (one tree, several, or a sweep)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from bt_grasp.tools.cli.common import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, BadInput, assignments, executor, executor_arguments, object_set, registry


def add_parser(sub: Any) -> None:
    p = sub.add_parser("bench", help="many seeded pick attempts in the simulated cell, with the thesis' tables")
    p.add_argument("--tree", help="the tree to bench")
    p.add_argument("--compare", nargs="+", metavar="TREE", help="several trees on the same seeds, side by side")
    p.add_argument("--scene", default="tabletop", help="tabletop, printer, or a scene file")
    p.add_argument("--objects", default="default", help="'default', 'random:N' (pybullet_data's random objects) or a directory of OBJ/STL meshes")
    p.add_argument("--classes", default=None, help="comma-separated classes to pick (default: every class of the set)")
    p.add_argument("--trials-per-object", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    executor_arguments(p, "attempt")
    p.add_argument("--max-time", type=float, default=120.0, help="simulated seconds per attempt before it is stopped")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="value of a parameter the trees declare (each tree)")
    p.add_argument("--sweep", default=None, metavar="NAME=V1,V2,...",
                   help="one bench per value of a parameter the trees declare, and the curve of success against generation time")
    p.add_argument("--out", required=True, help="output folder (a rerun with the same folder resumes)")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    from bt_grasp.tools.bench import BenchSettings, run_bench, to_markdown
    from bt_grasp.tree import TreeError, load_tree
    from hal.sim.scene import SceneError, load_scene

    trees = list(args.compare or []) + ([args.tree] if args.tree and not args.compare else [])
    if not trees:
        raise BadInput("bench needs --tree TREE or --compare TREE_A TREE_B ...")
    if args.trials_per_object < 1:
        raise BadInput("--trials-per-object must be at least 1")
    params = assignments(args.param, "--param")
    sweep_name, sweep_values = None, []
    if args.sweep:
        sweep_name, _, raw = args.sweep.partition("=")
        sweep_values = [v for item in raw.split(",") if item for v in assignments([f"{sweep_name}={item}"], "--sweep").values()]
        if not sweep_name or not sweep_values or sweep_name in params:
            raise BadInput(f"--sweep takes NAME=V1,V2,... of a parameter not also given by --param, got {args.sweep!r}")
    for tree in trees:
        for value in sweep_values or [None]:
            try:
                load_tree(tree, registry(), params={**params, **({sweep_name: value} if sweep_name else {})})
            except TreeError as exc:
                print(str(exc), file=sys.stderr)
                return EXIT_BAD_INPUT
    try:
        load_scene(args.scene)
    except SceneError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    objects = object_set(args.objects, args.seed)
    classes = tuple(args.classes.split(",")) if args.classes else tuple(objects)
    unknown = [c for c in classes if c not in objects]
    if unknown:
        raise BadInput(f"--classes: unknown class(es) {', '.join(unknown)} (known: {', '.join(objects)})")
    settings = BenchSettings(tuple(trees), args.scene, args.objects, classes, args.trials_per_object, args.seed, args.max_time,
                             tuple(sorted(params.items())))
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
