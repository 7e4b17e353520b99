"""What the commands share: exit codes, bad input, the registry, ``KEY=VALUE`` options, tree loading, object sets, executors."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any

import yaml

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
#: The exit code after SIGTERM (128 + 15, as a shell reports a process the signal ended).
EXIT_TERMINATED = 143
#: Ticks per second of the cell's clock when a tree runs in the simulated cell.
SIM_TICK_RATE = 25.0


class BadInput(Exception):
    """A problem with the command line or its files; printed, exit code 2."""


def registry() -> Any:
    from behaviours import default_registry

    return default_registry()


def assignments(items: Sequence[str], option: str) -> dict[str, Any]:
    """``KEY=VALUE`` pairs, values parsed as YAML scalars (``3`` is an int, ``true`` a bool)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise BadInput(f"{option} takes KEY=VALUE, got {item!r}")
        try:
            out[key] = yaml.safe_load(raw) if raw else ""
        except yaml.YAMLError as exc:
            raise BadInput(f"{option} {item!r}: value is not valid YAML: {exc}") from None
    return out


def colour(choice: str, stream: Any) -> bool:
    if choice == "auto":
        return bool(getattr(stream, "isatty", lambda: False)())
    return choice == "always"


def load(path: str, args: argparse.Namespace | None = None) -> Any:
    """The tree of a file, with the ``--param`` and ``--set`` values of ``args`` (if given)."""
    from bt_grasp.tree import load_tree

    kwargs: dict[str, Any] = {}
    if args is not None:
        kwargs["params"] = assignments(args.param, "--param")
        kwargs["blackboard"] = assignments(args.set, "--set")
    return load_tree(path, registry(), **kwargs)


def object_set(spec: str, seed: int = 0) -> Any:
    """``default`` (the six classes), ``random:N`` (pybullet_data's random objects) or a directory of meshes."""
    from hal.sim.objects import resolve_object_set as resolve

    try:
        return resolve(spec, seed)
    except (FileNotFoundError, ValueError) as exc:
        raise BadInput(f"--objects {spec}: {exc}") from None


def open_real_cell(path: str, speed: float | None = None) -> Any:
    """Open the real cell of a cell file and print its state; nothing moves."""
    from hal.interfaces import DeviceFault
    from hal.real.cell import CellFileError, connect_cell, load_cell_config

    try:
        config = load_cell_config(path)
    except CellFileError as exc:
        raise BadInput(str(exc)) from None
    try:
        cell = connect_cell(config, speed)
    except ValueError as exc:
        raise BadInput(f"--speed: {exc}") from None
    except DeviceFault as exc:
        raise BadInput(f"cannot open the cell of '{path}': {exc}") from None
    try:
        q, width = cell.arm.joint_positions(), cell.gripper.width()
    except DeviceFault as exc:
        cell.close()
        raise BadInput(f"cannot read the cell of '{path}': {exc}") from None
    print(f"cell '{config.name}' ({path}): arm at {config.arm.host}, joints [{', '.join(f'{x:.3f}' for x in q)}] rad; "
          f"gripper open {width * 1000:.0f} mm; camera {config.camera.settings.serial or '(first found)'}; "
          f"speed {cell.limits.speed_scaling:.0%} of the UR5's", file=sys.stderr)
    return cell


def executor(args: argparse.Namespace, warm: bool = False) -> Any:
    """The executor the command's ``--workers``, ``--ray``, ``--time-limit`` and ``--retries`` ask for (``warm``: workers import the
    networks first, as bench attempts want)."""
    from bt_grasp.tools.bench.attempt import warm_up, worker_threads
    from bt_grasp.tools.executor import make_executor

    if args.workers is not None and args.workers < 1 or args.retries < 0 or args.time_limit <= 0:
        raise BadInput("--workers must be at least 1, --retries at least 0 and --time-limit positive")
    try:
        made = make_executor(args.workers, args.ray, time_limit=args.time_limit, retries=args.retries)
    except Exception as exc:  # noqa: BLE001  (Ray missing, or no cluster at the address: the user's to fix)
        raise BadInput(f"--ray {args.ray}: {exc}") from None
    if warm:
        made.initializer, made.initargs = warm_up, (worker_threads(made.workers),)
    return made


def executor_arguments(p: argparse.ArgumentParser, task: str) -> None:
    """The options of where a command's tasks run (see :mod:`bt_grasp.tools.executor`)."""
    from bt_grasp.tools.executor import RETRIES, TIME_LIMIT

    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default 1); with --ray, tasks at once (default: the cluster's CPUs)")
    p.add_argument("--ray", default=None, metavar="auto|ADDRESS",
                   help="run on a Ray cluster: 'auto' joins the one started on this machine (or starts one), or a cluster's address "
                        "(needs bt-grasp[ray])")
    p.add_argument("--time-limit", type=float, default=TIME_LIMIT, help=f"wall-clock seconds one {task} may run before it is tried again")
    p.add_argument("--retries", type=int, default=RETRIES, help=f"tries again of a {task} whose worker died or that timed out")


def text_options(p: argparse.ArgumentParser) -> None:
    """The options of the tick-by-tick text (``run``, ``replay``)."""
    p.add_argument("--every-tick", action="store_true", help="print every tick, not only those where something changed")
    p.add_argument("--quiet", action="store_true", help="print only the result line")
    p.add_argument("--colour", "--color", choices=("auto", "always", "never"), default="auto", help="colour the status words (auto: on a terminal)")
