"""``bt-grasp train``: a network trained on a generated data set, on the CPU, with its model card and training curves;
``bt-grasp train curves``: the curves drawn again from a training's metrics."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from typing import Any

from bt_grasp.tools.cli.common import EXIT_OK, SEED, BadInput, input_file, input_folder, number, output_file


def add_parser(sub: Any) -> None:
    from bt_grasp.detection.detector import DEFAULT_WIDTH

    p = sub.add_parser("train", help="train a network on a generated data set, on the CPU")
    tr = p.add_subparsers(dest="train_command", required=True, metavar="NETWORK")
    for name, help_text, default_out, epochs, batch_size, lr, func in (
        ("ggcnn", "GG-CNN on a 'dataset grasps' folder", "weights/ggcnn.pt", 250, 32, 2e-3, cmd_train_ggcnn),
        ("detector", "the RGB-D segmentation detector on a 'dataset detection' folder", "weights/detector.pt", 12, 8, 2e-3, cmd_train_detector),
        ("evaluator", "the 6-DoF grasp evaluator on a 'dataset grasp-trials' folder", "weights/evaluator.pt", 60, 64, 1e-3, cmd_train_evaluator),
        ("sampler", "the learned 6-DoF grasp sampler (a VAE) on a 'dataset grasp-trials' folder", "weights/grasp_vae.pt", 300, 64, 1e-3,
         cmd_train_sampler),
    ):
        q = tr.add_parser(name, help=help_text)
        q.add_argument("--data", required=True, nargs="+" if name == "detector" else None,
                       help="data set folder(s)" if name == "detector" else "data set folder")
        q.add_argument("--out", default=default_out)
        q.add_argument("--epochs", type=number(int, min=1, max=100000), default=epochs)
        q.add_argument("--batch-size", type=number(int, min=1, max=65536), default=batch_size)
        q.add_argument("--lr", type=number(float, above=0, max=1), default=lr, help="learning rate (above 0, at most 1)")
        q.add_argument("--seed", type=SEED, default=0)
        if name == "detector":
            q.add_argument("--width", type=number(int, min=1, max=512), default=DEFAULT_WIDTH, help="channels of the network's first block (more: slower, often better)")
            q.add_argument("--init", metavar="WEIGHTS", help="fine-tune: start from these trained detector weights (of the data's classes "
                                                             "and --width; a lower --lr than from scratch, such as 5e-4) instead of random ones")
            q.add_argument("--evaluate", metavar="WEIGHTS", help="train nothing: print the AP (overall, per class, data set and occlusion "
                                                                 "level) of these weights on every image of --data (a held-out set)")
        q.set_defaults(func=func)
    q = tr.add_parser("curves", help="draw a trained network's curves again from the history in its metrics JSON (no training)")
    q.add_argument("weights", nargs="+", metavar="WEIGHTS",
                   help="weights files: reads NAME.json beside each, writes WEIGHTS.png and shows it in the card WEIGHTS.md")
    q.set_defaults(func=cmd_train_curves)


def _train(args: argparse.Namespace, train: Callable[..., dict[str, Any]], title: str, notes: str | Callable[[dict[str, Any]], str],
           inputs: Sequence[str] = (), **options: Any) -> int:
    """Run a training function with the command's options (and the network's own ``options``), write the model card, print the metrics.

    ``notes``: the card's notes, or a function of the metrics that gives them; ``inputs``: files the training reads
    besides its data (``--out`` must be none of them)."""
    from bt_grasp.tools.model_card import card_path, curves_path, metrics_path, write_model_card

    for folder in args.data if isinstance(args.data, list) else [args.data]:
        input_folder(folder, "--data")
    if isinstance(args.data, list) and len(set(args.data)) != len(args.data):
        raise BadInput("--data: a folder given twice")
    out = output_file(args.out, "--out", inputs)
    for beside in (card_path(out), metrics_path(out), curves_path(out)):
        if beside.is_dir():
            raise BadInput(f"--out '{args.out}': '{beside}' (written beside the weights) is a folder")
    try:
        metrics = train(args.data, args.out, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed, stream=sys.stderr,
                        **options)
    except (FileNotFoundError, ValueError) as exc:
        raise BadInput(str(exc)) from None
    write_model_card(args.out, title, args.data, metrics, notes(metrics) if callable(notes) else notes)
    print(json.dumps({k: v for k, v in metrics.items() if k != "history"}))
    return EXIT_OK


def cmd_train_curves(args: argparse.Namespace) -> int:
    """Draw each weights file's curves from its metrics JSON and show them in its card; print the PNGs' paths."""
    from bt_grasp.tools.model_card import curves_path, metrics_path, redraw_curves

    for weights in args.weights:
        if weights.endswith(".json"):
            raise BadInput(f"WEIGHTS '{weights}': give the weights file (the metrics JSON beside it is read), such as "
                           f"'{weights[:-len('.json')]}.pt'")
        input_file(str(metrics_path(weights)), f"WEIGHTS '{weights}': its metrics")
        output_file(str(curves_path(weights)), f"WEIGHTS '{weights}': its curves")
    for weights in args.weights:
        try:
            print(redraw_curves(weights))
        except (FileNotFoundError, ValueError) as exc:
            raise BadInput(str(exc)) from None
    return EXIT_OK


def cmd_train_detector(args: argparse.Namespace) -> int:
    from bt_grasp.detection.train import evaluate, train

    if args.evaluate is not None:
        if args.init is not None:
            raise BadInput("--init starts a training from weights; --evaluate trains nothing: give one of them")
        input_file(args.evaluate, "--evaluate")
        for folder in args.data:
            input_folder(folder, "--data")
        try:
            print(json.dumps(evaluate(args.evaluate, args.data, stream=sys.stderr)))
        except (FileNotFoundError, ValueError) as exc:
            raise BadInput(str(exc)) from None
        return EXIT_OK
    notes = "Box AP from the connected regions of each class; CPU inference time per 640x480 frame."
    if args.init is None:
        return _train(args, train, "RGB-D segmentation detector", notes, width=args.width)
    input_file(args.init, "--init")
    return _train(args, train, "RGB-D segmentation detector (fine-tuned)", lambda metrics: f"{_fine_tune_note(args.init, metrics)} {notes}",
                  inputs=[args.init], width=args.width, init=args.init)


def _fine_tune_note(init: str, metrics: dict[str, Any]) -> str:
    """The card's words on the weights a training started from: the file, its SHA-256 and the command that trained it
    (from the front matter of its own card, when it has one), so that the chain of commands reproduces the result."""
    import yaml

    from bt_grasp.tools.model_card import card_path

    card = card_path(init)
    command = None
    if card.is_file():
        try:
            parts = card.read_text(encoding="utf-8").split("---\n", 2)
            fields = yaml.safe_load(parts[1]) if len(parts) == 3 and not parts[0] else None
        except (OSError, UnicodeDecodeError, yaml.YAMLError):  # a card is documentation: one that cannot be read names no command
            fields = None
        command = fields.get("command") if isinstance(fields, dict) else None
    chain = (f"those weights were trained by `{command}` (their card: `{card}`)" if isinstance(command, str)
             else f"no card beside them (`{card}`) says how they were trained")
    return (f"Fine-tuned from `{init}` (SHA-256 `{metrics['init_sha256']}`, the weights as they were when this training started): "
            f"{chain}; run that first, then this card's command.")


def cmd_train_evaluator(args: argparse.Namespace) -> int:
    from bt_grasp.grasping.train_evaluator import train

    return _train(args, train, "6-DoF grasp evaluator (PointNet)",
                  "Labels: simulated trials of the 2F-140 (lift 15 cm and shake); input: the object's points in the grasp frame.")


def cmd_train_sampler(args: argparse.Namespace) -> int:
    from bt_grasp.grasping.train_vae import train

    return _train(args, train, "Learned 6-DoF grasp sampler (conditional VAE)",
                  "Data: the successful simulated trials of the 2F-140 (lift and shake); the proposals pass the geometric "
                  "sampler's hand test before use.")


def cmd_train_ggcnn(args: argparse.Namespace) -> int:
    from bt_grasp.grasping.train_ggcnn import train

    return _train(args, train, "GG-CNN (62,420 parameters)",
                  "Labels: antipodal analysis of the object meshes (friction 0.5, fingers clear of the table and neighbours).")
