"""The ``bt-grasp`` command.

Exit codes: 0 success; 1 the tree ran and failed (or hit a limit); 2 bad
input (a malformed tree, a missing file, a bad option); 130 interrupted
(Ctrl-C, after the running behaviours were terminated).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
#: Ticks per second of the cell's clock when a tree runs in the simulated cell.
SIM_TICK_RATE = 25.0


class BadInput(Exception):
    """A problem with the command line or its files; printed, exit code 2."""


def _registry() -> Any:
    from behaviours import default_registry

    return default_registry()


def _assignments(items: Sequence[str], option: str) -> dict[str, Any]:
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


def _colour(choice: str, stream: Any) -> bool:
    if choice == "auto":
        return bool(getattr(stream, "isatty", lambda: False)())
    return choice == "always"


def _load(path: str, args: argparse.Namespace | None = None) -> Any:
    from bt_grasp.tree import load_tree

    kwargs: dict[str, Any] = {}
    if args is not None:
        kwargs["params"] = _assignments(args.param, "--param")
        kwargs["blackboard"] = _assignments(args.set, "--set")
    return load_tree(path, _registry(), **kwargs)


def _needs_cell(tree: Any) -> bool:
    """Whether any behaviour of the tree drives a cell (a robot, real or simulated)."""
    from behaviours.cell import CellLeaf

    registry = _registry()
    return any(n.kind == "behaviour" and issubclass(registry.get(n.type).cls, CellLeaf) for n in tree.nodes)


# ---------------------------------------------------------------- commands
def cmd_run(args: argparse.Namespace) -> int:
    from bt_grasp.tree import RunLog, Runner, SimulatedClock, TickPrinter, WallClock

    if args.target is not None:
        args.set = [*args.set, f"target={args.target}"]
    tree = _load(args.tree, args)
    if args.cell is not None and args.scene is not None:
        raise BadInput("--cell (a real cell) and --scene (a simulated one) exclude each other")
    if args.cell is None and (args.yes or args.speed is not None):
        raise BadInput("--yes and --speed are for a real cell (--cell FILE)")
    if args.scene is None and args.cell is None and _needs_cell(tree):
        args.scene = tree.scene or "tabletop"
        print(f"(the tree needs a cell and no --scene was given: running it in the simulated {args.scene} cell)", file=sys.stderr)
    tick_rate = args.tick_rate if args.tick_rate is not None else (SIM_TICK_RATE if args.scene and not args.cell else 10.0)
    if tick_rate <= 0:
        raise BadInput(f"--tick-rate must be positive, got {tick_rate}")
    printer = TickPrinter(sys.stdout, every_tick=args.every_tick, quiet=args.quiet, colour=_colour(args.colour, sys.stdout))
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
            cell = make_sim_cell(args.scene, _object_set(args.objects, args.seed), target=target, seed=args.seed, light=args.light)
        except (SceneError, KeyError) as exc:
            raise BadInput(str(exc).strip('"')) from None
        cell.events.extend(listeners)
        clock: Any = cell.clock
    elif args.cell:
        cell = _real_cell(args)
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


def _open_real_cell(path: str, speed: float | None = None) -> Any:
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


def _real_cell(args: argparse.Namespace) -> Any:
    """Open the real cell of ``--cell`` and ask before anything moves (unless ``--yes``)."""
    cell = _open_real_cell(args.cell, args.speed)
    if not args.yes:
        try:
            answer = input("The arm will move. Is the workspace clear and the emergency stop at hand? Type 'yes' to start: ") if sys.stdin.isatty() else ""
        except (EOFError, KeyboardInterrupt):
            answer = ""
        if answer.strip().lower() != "yes":
            cell.close()
            raise BadInput("not confirmed: nothing moved (give --yes to start without asking)")
    return cell


def cmd_calibrate_record(args: argparse.Namespace) -> int:
    """Record flange poses and camera frames of a fixed calibration target, the arm moved by hand (teach mode)."""
    import numpy as np
    from PIL import Image

    from hal.interfaces import DeviceFault

    if args.poses < 3:
        raise BadInput(f"--poses must be at least 3, got {args.poses}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cell = _open_real_cell(args.cell)
    poses: list[dict[str, Any]] = []
    intrinsics: dict[str, Any] = {}
    try:
        cell.arm.free_drive(True)
        for i in range(args.poses):
            answer = input(f"pose {i + 1}/{args.poses}: move the arm by hand until the camera sees the whole target from a new "
                           "direction, let go, then press Enter (q to finish): ")
            if answer.strip().lower() == "q":
                break
            frame = cell.camera.capture()
            name = f"pose_{i:02d}"
            Image.fromarray(frame.rgb).save(out / f"{name}.png")
            np.save(out / f"{name}_depth.npy", frame.depth)
            intrinsics = {k: getattr(frame.intrinsics, k) for k in ("width", "height", "fx", "fy", "cx", "cy")}
            poses.append({"image": f"{name}.png", "depth": f"{name}_depth.npy", "joints": cell.arm.joint_positions().tolist(),
                          "T_base_tool0": cell.arm.tool0_pose().tolist()})
            print(f"  recorded {name}", file=sys.stderr)
    except DeviceFault as exc:
        print(f"bt-grasp: {exc}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        try:
            cell.arm.free_drive(False)
        finally:
            (out / "recording.json").write_text(json.dumps({"cell": args.cell, "intrinsics": intrinsics, "poses": poses}, indent=1))
            cell.close()
    print(f"{len(poses)} poses in {out / 'recording.json'}; estimate the target's pose in each image (docs/hardware.md), "
          f"then: bt-grasp calibrate solve {out} --targets TARGETS.json")
    return EXIT_OK if len(poses) >= 3 else EXIT_FAILED


def cmd_calibrate_solve(args: argparse.Namespace) -> int:
    """Solve the mount ``T_tool0_cam`` from a recording and the target's pose in each of its images."""
    import numpy as np

    from bt_grasp.calibration import solve_hand_eye
    from hal.real.cell import xyz_rpy_from_pose

    recording, targets = Path(args.recording) / "recording.json", Path(args.targets)
    for path in (recording, targets):
        if not path.is_file():
            raise BadInput(f"'{path}' not found")
    try:
        poses = json.loads(recording.read_text())["poses"]
        by_image = json.loads(targets.read_text())
        used = [p for p in poses if p["image"] in by_image]
        result = solve_hand_eye(np.array([p["T_base_tool0"] for p in used]), np.array([by_image[p["image"]] for p in used]))
    except (ValueError, KeyError, TypeError) as exc:
        raise BadInput(f"cannot solve from '{recording}' and '{targets}': {exc}") from None
    xyz, rpy = xyz_rpy_from_pose(result.T_tool0_cam)
    print(f"# {result.poses} poses ({len(poses) - len(used)} without a target pose left out); the target's implied pose in the "
          f"base frame varies by {result.position_residual * 1000:.1f} mm and {np.degrees(result.rotation_residual):.2f} deg (RMS)")
    print("  mount:")
    print(f"    xyz: [{', '.join(f'{v:.5f}' for v in xyz)}]")
    print(f"    rpy: [{', '.join(f'{v:.5f}' for v in rpy)}]")
    if result.position_residual > 0.005 or result.rotation_residual > np.radians(1.0):
        print("bt-grasp: the residual is large (over 5 mm or 1 deg): check the target's poses and record more, wider-spread poses",
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def cmd_replay(args: argparse.Namespace) -> int:
    from bt_grasp.tree import TickPrinter, read_events

    printer = TickPrinter(sys.stdout, every_tick=args.every_tick, quiet=args.quiet, colour=_colour(args.colour, sys.stdout))
    if not Path(args.log).is_file():
        raise BadInput(f"run log '{args.log}' not found")
    status = "INVALID"
    ended = False
    try:
        for event in read_events(args.log):
            printer(event)
            if event["event"] == "end":
                status, ended = event["result"]["status"], True
    except (ValueError, KeyError, TypeError) as exc:
        raise BadInput(f"cannot replay '{args.log}': {exc}") from None
    if not ended:
        print(f"replay: '{args.log}' has no end event (the run was cut short)", file=sys.stderr)
    return EXIT_OK if status == "SUCCESS" else EXIT_FAILED


def cmd_validate(args: argparse.Namespace) -> int:
    from bt_grasp.tree import TreeError

    bad = 0
    for path in args.files:
        try:
            _load(path)
        except TreeError as exc:
            bad += 1
            print(str(exc), file=sys.stderr)
        else:
            print(f"{path}: ok")
    return EXIT_BAD_INPUT if bad else EXIT_OK


def cmd_show(args: argparse.Namespace) -> int:
    from bt_grasp.tree.text import render_tree

    tree = _load(args.tree)
    print(to_dot(tree.nodes) if args.dot else render_tree(tree.nodes))
    return EXIT_OK


def to_dot(nodes: Sequence[Any]) -> str:
    """The static tree in Graphviz dot: composites as boxes, decorators as ellipses, leaves as notes."""
    shapes = {"sequence": "box", "selector": "box", "parallel": "box", "behaviour": "note", "subtree": "folder"}
    symbols = {"sequence": "→ ", "selector": "? ", "parallel": "⇉ "}
    lines = ["digraph tree {", '  graph [rankdir=TB, fontname="Helvetica"];', '  node [fontname="Helvetica"];']
    ids = {n.path: f"n{i}" for i, n in enumerate(nodes)}
    stack: list[Any] = []
    for n in nodes:
        label = f"{symbols.get(n.kind, '')}{n.name}" + (f"\\n{n.type}" if n.type != n.kind else f"\\n[{n.kind}]")
        lines.append(f'  {ids[n.path]} [label="{label}", shape={shapes.get(n.kind, "ellipse")}];')
        while stack and stack[-1].depth >= n.depth:
            stack.pop()
        if stack:
            lines.append(f"  {ids[stack[-1].path]} -> {ids[n.path]};")
        stack.append(n)
    lines.append("}")
    return "\n".join(lines)


def cmd_behaviours(args: argparse.Namespace) -> int:
    print(_registry().describe())
    return EXIT_OK


def cmd_sim_snapshot(args: argparse.Namespace) -> int:
    import os

    from hal.sim.cell import make_sim_cell
    from hal.sim.scene import SceneError
    from hal.sim.snapshot import write_snapshot

    if args.gui and not os.environ.get("DISPLAY"):
        raise BadInput("--gui needs a display (DISPLAY is not set)")
    try:
        cell = make_sim_cell(args.scene, _object_set(args.objects, args.seed), target=args.target, seed=args.seed, light=args.light, gui=args.gui)
    except SceneError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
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


def _object_set(spec: str, seed: int = 0) -> Any:
    """``default`` (the six classes), ``random:N`` (pybullet_data's random objects) or a directory of meshes."""
    from hal.sim.objects import resolve_object_set as resolve

    try:
        return resolve(spec, seed)
    except (FileNotFoundError, ValueError) as exc:
        raise BadInput(f"--objects {spec}: {exc}") from None


def _executor(args: argparse.Namespace, warm: bool = False) -> Any:
    """The executor the command's ``--workers``, ``--ray``, ``--time-limit`` and ``--retries`` ask for (``warm``: workers import the
    networks first, as bench attempts want)."""
    from bt_grasp.tools.bench.attempt import warm_up, worker_threads
    from bt_grasp.tools.executor import make_executor

    if args.workers is not None and args.workers < 1 or args.retries < 0 or args.time_limit <= 0:
        raise BadInput("--workers must be at least 1, --retries at least 0 and --time-limit positive")
    try:
        executor = make_executor(args.workers, args.ray, time_limit=args.time_limit, retries=args.retries)
    except Exception as exc:  # noqa: BLE001  (Ray missing, or no cluster at the address: the user's to fix)
        raise BadInput(f"--ray {args.ray}: {exc}") from None
    if warm:
        executor.initializer, executor.initargs = warm_up, (worker_threads(executor.workers),)
    return executor


def cmd_bench(args: argparse.Namespace) -> int:
    from bt_grasp.tools.bench import BenchSettings, run_bench, to_markdown
    from bt_grasp.tree import TreeError, load_tree
    from hal.sim.scene import SceneError, load_scene

    trees = list(args.compare or []) + ([args.tree] if args.tree and not args.compare else [])
    if not trees:
        raise BadInput("bench needs --tree TREE or --compare TREE_A TREE_B ...")
    if args.trials_per_object < 1:
        raise BadInput("--trials-per-object must be at least 1")
    params = _assignments(args.param, "--param")
    sweep_name, sweep_values = None, []
    if args.sweep:
        sweep_name, _, raw = args.sweep.partition("=")
        sweep_values = [v for item in raw.split(",") if item for v in _assignments([f"{sweep_name}={item}"], "--sweep").values()]
        if not sweep_name or not sweep_values or sweep_name in params:
            raise BadInput(f"--sweep takes NAME=V1,V2,... of a parameter not also given by --param, got {args.sweep!r}")
    for tree in trees:
        for value in sweep_values or [None]:
            try:
                load_tree(tree, _registry(), params={**params, **({sweep_name: value} if sweep_name else {})})
            except TreeError as exc:
                print(str(exc), file=sys.stderr)
                return EXIT_BAD_INPUT
    try:
        load_scene(args.scene)
    except SceneError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    objects = _object_set(args.objects, args.seed)
    classes = tuple(args.classes.split(",")) if args.classes else tuple(objects)
    unknown = [c for c in classes if c not in objects]
    if unknown:
        raise BadInput(f"--classes: unknown class(es) {', '.join(unknown)} (known: {', '.join(objects)})")
    settings = BenchSettings(tuple(trees), args.scene, args.objects, classes, args.trials_per_object, args.seed, args.max_time,
                             tuple(sorted(params.items())))
    executor = _executor(args, warm=True)
    try:
        if sweep_name:
            from bt_grasp.tools.bench.report import sweep_markdown
            from bt_grasp.tools.bench.runner import run_sweep

            print(sweep_markdown(run_sweep(settings, sweep_name, sweep_values, args.out, executor=executor)))
            print(f"sweep: {Path(args.out) / 'sweep.md'} (and sweep.json, the plots, a bench per value in {args.out}/{sweep_name}=VALUE)")
            return EXIT_OK
        report = run_bench(settings, args.out, executor=executor)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    finally:
        executor.close()
    print(to_markdown(report))
    print(f"report: {Path(args.out) / 'report.md'} (and report.json, results.jsonl, plots)")
    return EXIT_FAILED if report["lost_attempts"] else EXIT_OK


def cmd_dataset_grasps(args: argparse.Namespace) -> int:
    from bt_grasp.tools.datasets.grasps import generate

    _object_set(args.objects, args.seed)  # a bad set is bad input before any work
    meta = _generate(args, generate, args.out, args.objects, args.images, args.seed)
    if args.check:
        from bt_grasp.tools.datasets.grasps import check_labels

        meta["label_check"] = check_labels(args.check, args.objects, args.seed)
        (Path(args.out) / "meta.json").write_text(json.dumps(meta, indent=2))
    print(json.dumps(meta))
    return EXIT_OK


def cmd_dataset_grasp_trials(args: argparse.Namespace) -> int:
    from bt_grasp.tools.datasets.grasp_trials import generate

    _object_set(args.objects, args.seed)
    print(json.dumps(_generate(args, generate, args.out, args.objects, args.trials, args.seed, args.scene, args.random_share)))
    return EXIT_OK


def cmd_dataset_detection(args: argparse.Namespace) -> int:
    from bt_grasp.tools.datasets.detection import generate

    _object_set(args.objects, args.seed)
    print(json.dumps(_generate(args, generate, args.out, args.objects, args.images, args.seed, args.clutter, args.scene,
                               own_colours=args.own_colours)))
    return EXIT_OK


def _generate(args: argparse.Namespace, generate: Callable[..., dict[str, Any]], *positional: Any, **options: Any) -> dict[str, Any]:
    """Run a data set's ``generate`` on the command's executor; a data set made with other settings, or lost samples, are the user's to see."""
    executor = _executor(args)
    try:
        return generate(*positional, stream=sys.stderr, executor=executor, **options)
    except ValueError as exc:
        raise BadInput(str(exc)) from None
    finally:
        executor.close()


def _train(args: argparse.Namespace, train: Callable[..., dict[str, Any]], title: str, notes: str, **options: Any) -> int:
    """Run a training function with the command's options (and the network's own ``options``), write the model card, print the metrics."""
    from bt_grasp.tools.model_card import write_model_card

    try:
        metrics = train(args.data, args.out, epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed, stream=sys.stderr,
                        **options)
    except (FileNotFoundError, ValueError) as exc:
        raise BadInput(str(exc)) from None
    write_model_card(args.out, title, args.data, metrics, notes)
    print(json.dumps({k: v for k, v in metrics.items() if k != "history"}))
    return EXIT_OK


def cmd_train_detector(args: argparse.Namespace) -> int:
    from bt_grasp.detection.train import train

    return _train(args, train, "RGB-D segmentation detector", "Box AP from the connected regions of each class; CPU inference time per 640x480 frame.",
                  width=args.width)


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


def cmd_scenario(args: argparse.Namespace) -> int:
    from collections import Counter

    from bt_grasp.tools.scenario import Scenario, ScenarioError, load_scenario, run_scenario, scenario_files, soak
    from bt_grasp.tree import TreeError

    if args.random is not None:
        if args.random < 1 or args.workers < 1:
            raise BadInput("--random and --workers must be at least 1")
        base = Scenario("soak", "<soak>", args.tree, args.scene, objects=args.objects, target=args.target, max_time=args.max_time)
        try:
            _load(args.tree)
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


def cmd_perf(args: argparse.Namespace) -> int:
    from bt_grasp.tools import perf

    figures = perf.run_all(quick=args.quick, only=args.only)
    print(json.dumps(figures) if args.json else perf.format_figures(figures))
    return EXIT_OK


# ------------------------------------------------------------------ parser
def _executor_arguments(p: argparse.ArgumentParser, task: str) -> None:
    """The options of where a command's tasks run (see :mod:`bt_grasp.tools.executor`)."""
    from bt_grasp.tools.executor import RETRIES, TIME_LIMIT

    p.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default 1); with --ray, tasks at once (default: the cluster's CPUs)")
    p.add_argument("--ray", default=None, metavar="auto|ADDRESS",
                   help="run on a Ray cluster: 'auto' joins the one started on this machine (or starts one), or a cluster's address "
                        "(needs bt-grasp[ray])")
    p.add_argument("--time-limit", type=float, default=TIME_LIMIT, help=f"wall-clock seconds one {task} may run before it is tried again")
    p.add_argument("--retries", type=int, default=RETRIES, help=f"tries again of a {task} whose worker died or that timed out")


def build_parser() -> argparse.ArgumentParser:
    from bt_grasp.detection.detector import DEFAULT_WIDTH

    parser = argparse.ArgumentParser(prog="bt-grasp", description="Behaviour-tree task executive for selective robotic grasping.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def text_options(p: argparse.ArgumentParser) -> None:
        p.add_argument("--every-tick", action="store_true", help="print every tick, not only those where something changed")
        p.add_argument("--quiet", action="store_true", help="print only the result line")
        p.add_argument("--colour", "--color", choices=("auto", "always", "never"), default="auto", help="colour the status words (auto: on a terminal)")

    p = sub.add_parser("run", help="run a tree, printing it tick by tick")
    p.add_argument("tree", help="the YAML tree file")
    p.add_argument("--seed", type=int, default=0, help="seed of the run (default 0)")
    p.add_argument("--tick-rate", type=float, default=None, help=f"ticks per second of the clock (default 10; {SIM_TICK_RATE:g} in a simulated cell)")
    p.add_argument("--max-ticks", type=int, default=None, help="stop after this many ticks")
    p.add_argument("--max-time", type=float, default=None, help="stop after this many seconds of the clock")
    p.add_argument("--realtime", action="store_true", help="tick against the wall clock instead of simulated time")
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

    p = sub.add_parser("calibrate", help="hand-eye calibration of the wrist camera on the real cell (docs/hardware.md)")
    steps = p.add_subparsers(dest="step", required=True, metavar="STEP")
    q = steps.add_parser("record", help="record flange poses and images of a fixed target, the arm moved by hand (teach mode)")
    q.add_argument("--cell", required=True, metavar="FILE", help="the cell file")
    q.add_argument("--out", required=True, help="folder for recording.json and the images")
    q.add_argument("--poses", type=int, default=15, help="how many poses to record (default 15; at least 3)")
    q.set_defaults(func=cmd_calibrate_record)
    q = steps.add_parser("solve", help="the mount T_tool0_cam from a recording and the target's pose in each image")
    q.add_argument("recording", help="the folder of `calibrate record`")
    q.add_argument("--targets", required=True, help="JSON: image file name -> T_cam_target as a 4x4 list (e.g. from OpenCV's solvePnP)")
    q.set_defaults(func=cmd_calibrate_solve)

    p = sub.add_parser("replay", help="print a run log's tick-by-tick text, as the live run printed it")
    p.add_argument("log", help="the JSONL run log")
    text_options(p)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("validate", help="check tree files; errors on stderr as FILE:LINE:COL: node: message")
    p.add_argument("files", nargs="+")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("show", help="print a tree's structure")
    p.add_argument("tree")
    p.add_argument("--dot", action="store_true", help="Graphviz dot instead of text")
    p.set_defaults(func=cmd_show)

    p = sub.add_parser("behaviours", help="list the registered behaviours with their parameters and keys")
    p.set_defaults(func=cmd_behaviours)

    p = sub.add_parser("sim", help="the simulated cell")
    sim = p.add_subparsers(dest="sim_command", required=True, metavar="SIM_COMMAND")
    q = sim.add_parser("snapshot", help="write what the wrist camera sees (RGB, depth) and an overview of the cell")
    q.add_argument("--scene", default="tabletop", help="tabletop, printer, or a scene file (default tabletop)")
    q.add_argument("--objects", default="default", help="'default', 'random:N' or a directory of OBJ/STL meshes")
    q.add_argument("--target", default=None, help="a class that must be in the scene")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--light", type=float, default=None, help="light level 0 to 1 (default: the scene's)")
    q.add_argument("--out", required=True, help="folder to write the images to")
    q.add_argument("--gui", action="store_true", help="also open pybullet's window (needs a display)")
    q.set_defaults(func=cmd_sim_snapshot)

    p = sub.add_parser("bench", help="many seeded pick attempts in the simulated cell, with the thesis' tables")
    p.add_argument("--tree", help="the tree to bench")
    p.add_argument("--compare", nargs="+", metavar="TREE", help="several trees on the same seeds, side by side")
    p.add_argument("--scene", default="tabletop", help="tabletop, printer, or a scene file")
    p.add_argument("--objects", default="default", help="'default', 'random:N' (pybullet_data's random objects) or a directory of OBJ/STL meshes")
    p.add_argument("--classes", default=None, help="comma-separated classes to pick (default: every class of the set)")
    p.add_argument("--trials-per-object", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    _executor_arguments(p, "attempt")
    p.add_argument("--max-time", type=float, default=120.0, help="simulated seconds per attempt before it is stopped")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE", help="value of a parameter the trees declare (each tree)")
    p.add_argument("--sweep", default=None, metavar="NAME=V1,V2,...",
                   help="one bench per value of a parameter the trees declare, and the curve of success against generation time")
    p.add_argument("--out", required=True, help="output folder (a rerun with the same folder resumes)")
    p.set_defaults(func=cmd_bench)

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

    p = sub.add_parser("dataset", help="generate training data in the simulated cell")
    ds = p.add_subparsers(dest="dataset_command", required=True, metavar="DATASET")
    q = ds.add_parser("grasps", help="depth crops with antipodal planar grasp labels, for GG-CNN")
    q.add_argument("--objects", default="default", help="'default', 'random:N' or a directory of OBJ/STL meshes")
    q.add_argument("--images", type=int, default=400)
    q.add_argument("--check", type=int, default=0, metavar="N", help="also try N labelled and rejected grasps in the simulator")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--out", required=True, help="output folder (a rerun with the same folder resumes)")
    _executor_arguments(q, "sample")
    q.set_defaults(func=cmd_dataset_grasps)
    q = ds.add_parser("detection", help="RGB-D images with instance masks, boxes and classes (COCO-style)")
    q.add_argument("--objects", default="default", help="'default', 'random:N' or a directory of OBJ/STL meshes")
    q.add_argument("--images", type=int, default=1000)
    q.add_argument("--clutter", type=int, default=2, help="most pybullet_data random objects added as unlabelled clutter")
    q.add_argument("--scene", default="tabletop", help="the packaged scene (tabletop, printer) or a scene file to render")
    q.add_argument("--own-colours", type=float, default=0.25, help="share of the images whose furniture keeps the scene's colours")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--out", required=True, help="output folder (a rerun with the same folder resumes)")
    _executor_arguments(q, "sample")
    q.set_defaults(func=cmd_dataset_detection)
    q = ds.add_parser("grasp-trials", help="simulated 6-DoF grasp trials (lift and shake), for the grasp evaluator")
    q.add_argument("--objects", default="default", help="'default', 'random:N' or a directory of OBJ/STL meshes")
    q.add_argument("--trials", type=int, default=500)
    q.add_argument("--scene", default="printer", help="the packaged scene (printer, tabletop) or a scene file")
    q.add_argument("--random-share", type=float, default=1 / 3, help="share of the trials on pybullet_data random objects")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--out", required=True, help="output folder (a rerun with the same folder resumes)")
    _executor_arguments(q, "sample")
    q.set_defaults(func=cmd_dataset_grasp_trials)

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
        q.add_argument("--epochs", type=int, default=epochs)
        q.add_argument("--batch-size", type=int, default=batch_size)
        q.add_argument("--lr", type=float, default=lr)
        q.add_argument("--seed", type=int, default=0)
        if name == "detector":
            q.add_argument("--width", type=int, default=DEFAULT_WIDTH, help="channels of the network's first block (more: slower, often better)")
        q.set_defaults(func=func)

    p = sub.add_parser("perf", help="benchmarks, each side by side with its baseline")
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object")
    p.add_argument("--quick", action="store_true", help="smaller workloads (for smoke tests)")
    p.add_argument("--only", action="append", default=None, help="run only this section (repeatable)")
    p.set_defaults(func=cmd_perf)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    import signal

    from bt_grasp.tree import TreeError

    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:  # started as a background job of a shell: Ctrl-C must still stop the arm
        signal.signal(signal.SIGINT, signal.default_int_handler)
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except TreeError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except BadInput as exc:
        print(f"bt-grasp: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("bt-grasp: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
