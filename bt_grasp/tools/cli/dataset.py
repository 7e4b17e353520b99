"""``bt-grasp dataset``: training data generated in the simulated cell (``grasps``, ``detection``, ``grasp-trials``)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bt_grasp.tools.datasets.detection import PLACEMENTS
from bt_grasp.tools.cli.common import (
    EXIT_OK, FRACTION, SEED, BadInput, check_scene, executor, executor_arguments, number, object_set, output_folder,
)


def add_parser(sub: Any) -> None:
    p = sub.add_parser("dataset", help="generate training data in the simulated cell")
    ds = p.add_subparsers(dest="dataset_command", required=True, metavar="DATASET")
    q = ds.add_parser("grasps", help="depth crops with antipodal planar grasp labels, for GG-CNN")
    q.add_argument("--objects", default="default", help="'default', 'random:N' or a directory of OBJ/STL meshes")
    q.add_argument("--images", type=number(int, min=1, max=10**7), default=400)
    q.add_argument("--check", type=number(int, min=0, max=10**6), default=0, metavar="N", help="also try N labelled and rejected grasps in the simulator")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--out", required=True, help="output folder (a rerun with the same folder resumes)")
    executor_arguments(q, "sample")
    q.set_defaults(func=cmd_dataset_grasps)
    q = ds.add_parser("detection", help="RGB-D images with instance masks, boxes and classes (COCO-style)")
    q.add_argument("--objects", default="default", help="'default', 'random:N' or a directory of OBJ/STL meshes")
    q.add_argument("--images", type=number(int, min=1, max=10**7), default=1000)
    q.add_argument("--clutter", type=number(int, min=0, max=20), default=2, help="most pybullet_data random objects added as unlabelled clutter")
    q.add_argument("--scene", default="tabletop", help="the packaged scene (tabletop, printer) or a scene file to render")
    q.add_argument("--own-colours", type=FRACTION, default=0.25, help="share of the images whose furniture keeps the scene's colours")
    q.add_argument("--placement", choices=PLACEMENTS,
                   help="how the objects lie: spread apart, in a pile, or packed upright and close together (VGN's clutter; the packaged "
                        "pile or packed scene unless --scene names one of that kind); default: as the scene lays them out")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--out", required=True, help="output folder (a rerun with the same folder resumes)")
    executor_arguments(q, "sample")
    q.set_defaults(func=cmd_dataset_detection)
    q = ds.add_parser("grasp-trials", help="simulated 6-DoF grasp trials (lift and shake), for the grasp evaluator")
    q.add_argument("--objects", default="default", help="'default', 'random:N' or a directory of OBJ/STL meshes")
    q.add_argument("--trials", type=number(int, min=1, max=10**7), default=500)
    q.add_argument("--scene", default="printer", help="the packaged scene (printer, tabletop) or a scene file")
    q.add_argument("--random-share", type=FRACTION, default=1 / 3, help="share of the trials on pybullet_data random objects")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--out", required=True, help="output folder (a rerun with the same folder resumes)")
    executor_arguments(q, "sample")
    q.set_defaults(func=cmd_dataset_grasp_trials)


def cmd_dataset_grasps(args: argparse.Namespace) -> int:
    from bt_grasp.tools.datasets.grasps import generate

    output_folder(args.out)
    object_set(args.objects, args.seed)  # a bad set is bad input before any work
    meta = _generate(args, generate, args.out, args.objects, args.images, args.seed)
    if args.check:
        from bt_grasp.tools.datasets.grasps import check_labels

        meta["label_check"] = check_labels(args.check, args.objects, args.seed)
        (Path(args.out) / "meta.json").write_text(json.dumps(meta, indent=2))
    print(json.dumps(meta))
    return EXIT_OK


def cmd_dataset_grasp_trials(args: argparse.Namespace) -> int:
    from bt_grasp.tools.datasets.grasp_trials import generate

    output_folder(args.out)
    check_scene(args.scene)
    object_set(args.objects, args.seed)
    print(json.dumps(_generate(args, generate, args.out, args.objects, args.trials, args.seed, args.scene, args.random_share)))
    return EXIT_OK


def cmd_dataset_detection(args: argparse.Namespace) -> int:
    from bt_grasp.tools.datasets.detection import generate

    output_folder(args.out)
    check_scene(args.scene)
    object_set(args.objects, args.seed)
    print(json.dumps(_generate(args, generate, args.out, args.objects, args.images, args.seed, args.clutter, args.scene,
                               own_colours=args.own_colours, placement=args.placement)))
    return EXIT_OK


def _generate(args: argparse.Namespace, generate: Callable[..., dict[str, Any]], *positional: Any, **options: Any) -> dict[str, Any]:
    """Run a data set's ``generate`` on the command's executor; a data set made with other settings, or lost samples, are the user's to see."""
    runs_on = executor(args)
    try:
        return generate(*positional, stream=sys.stderr, executor=runs_on, **options)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    finally:
        runs_on.close()
