"""``bt-grasp scenario``: scenario files (tree, scene, faults, expectations), or a random fault soak."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from bt_grasp.tools.cli.common import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, BadInput, load


def add_parser(sub: Any) -> None:
    p = sub.add_parser("scenario", help="run scenario files (tree, scene, faults, expectations), or a random fault soak")
    p.add_argument("paths", nargs="*", metavar="FILE_OR_DIR", help="scenario files, or folders of them")
    p.add_argument("--random", type=int, default=None, metavar="N", help="run the tree under N random fault schedules instead")
    p.add_argument("--seed", type=int, default=0, help="seed of the random schedules")
    p.add_argument("--tree", default="trees/pick_tabletop.yaml", help="with --random: the tree (default trees/pick_tabletop.yaml)")
    p.add_argument("--scene", default="tabletop", help="with --random: the scene")
    p.add_argument("--objects", default="default", help="with --random: the object set")
    p.add_argument("--target", default=None, help="with --random: the class to pick (default: the tree's)")
    p.add_argument("--max-time", type=float, default=150.0, help="with --random: simulated seconds per run")
    p.add_argument("--workers", type=int, default=1, help="with --random: worker processes")
    p.set_defaults(func=cmd_scenario)


def cmd_scenario(args: argparse.Namespace) -> int:
    from collections import Counter

    from bt_grasp.tools.scenario import Scenario, ScenarioError, load_scenario, run_scenario, scenario_files, soak
    from bt_grasp.tree import TreeError

    if args.random is not None:
        if args.random < 1 or args.workers < 1:
            raise BadInput("--random and --workers must be at least 1")
        base = Scenario("soak", "<soak>", args.tree, args.scene, objects=args.objects, target=args.target, max_time=args.max_time)
        try:
            load(args.tree)
        except TreeError as exc:
            print(str(exc), file=sys.stderr)
            return EXIT_BAD_INPUT

        def show(run: Any) -> None:
            kinds = ", ".join(f"{f.device}.{f.kind}" for f in run.faults)
            print(f"{run.index:4d}  {run.verdict:12s}  {run.result.error:16s}  [{kinds}]" + (f"  {run.reason}" if run.verdict == "unsafe" else ""),
                  flush=True)

        runs = soak(base, args.random, args.seed, workers=args.workers, on_run=show)
        counts = Counter(r.verdict for r in runs)
        print(f"soak: {len(runs)} runs (seed {args.seed}): {counts['success']} success, {counts['safe_failure']} safe failure, "
              f"{counts['unsafe']} otherwise")
        return EXIT_OK if counts["unsafe"] == 0 else EXIT_FAILED
    if not args.paths:
        raise BadInput("scenario needs scenario files or folders, or --random N")
    try:
        scenarios = [load_scenario(f) for f in scenario_files(args.paths)]
    except ScenarioError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    failed = 0
    for scenario in scenarios:
        result = run_scenario(scenario)
        print(result.report(), flush=True)
        failed += not result.passed
    print(f"{len(scenarios) - failed} of {len(scenarios)} scenarios passed")
    return EXIT_OK if failed == 0 else EXIT_FAILED
