"""``bt-grasp perf``: benchmarks that print their figures beside a baseline measured in the same run.

Each section is a function ``(settings) -> dict`` of figures, registered with
:func:`section`; ``bt-grasp perf`` runs them all (or ``--only NAME``) and
prints them as text, or as one JSON object with ``--json``.  Timings are the
best of a few repetitions, alternating the measured code and its baseline, so
that a busy machine disturbs both alike.

The ``decisions`` section's baseline is the same measurement run on another
commit's code (``--baseline REF``, by default :data:`DECISIONS_BASELINE`):
that commit's files, taken from git into a temporary folder, imported by a
worker process of their own beside one of this checkout, the attempts
alternating between the two.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

#: The checkout this module belongs to (its trees, and the git history the decisions' baseline is taken from).
ROOT = Path(__file__).resolve().parents[2]
#: The decisions' baseline by default: the commit before the decision-time work of issue 22.
DECISIONS_BASELINE = "0b901dd512507eb0450573b0f407d91082f69829"


@dataclass(frozen=True)
class Settings:
    """What a run of the sections asks.

    Attributes:
        quick: smaller workloads (for smoke tests).
        baseline: the git commit (any name git resolves) whose code the ``decisions`` section also measures; None: none
            (the default in quick runs).
        threads: the ``decisions`` workers' threads (torch's and numba's); None: the bench's for one worker, every core
            (on a machine that other work keeps busy, threads that wait on each other at every layer time the load, not
            the code: one thread each is the steadier measure there).
    """

    quick: bool = False
    baseline: str | None = DECISIONS_BASELINE
    threads: int | None = None


Section = Callable[[Settings], dict[str, Any]]
SECTIONS: dict[str, Section] = {}


def section(name: str) -> Callable[[Section], Section]:
    """Register a benchmark section under ``name``."""

    def register(fn: Section) -> Section:
        SECTIONS[name] = fn
        return fn

    return register


def best_of(repeats: int, *fns: Callable[[], None]) -> list[float]:
    """Best wall time in seconds of each function over ``repeats`` alternating rounds."""
    best = [float("inf")] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            start = time.perf_counter()
            fn()
            best[i] = min(best[i], time.perf_counter() - start)
    return best


# --------------------------------------------------------------- executive
BRANCHES, LEAVES_PER_BRANCH = 7, 6  # 1 + 7 * (1 + 6) = 50 nodes


def executive_tree_yaml() -> str:
    """A 50-node tree that never finishes: a parallel of 7 reactive sequences, 5 quick successes and 1 long run each."""
    lines = ["name: perf50", "root:", "  parallel: root", "  policy: all", "  children:"]
    for b in range(BRANCHES):
        lines += [f"    - sequence: branch{b}", "      memory: false", "      children:"]
        for leaf in range(LEAVES_PER_BRANCH):
            ticks = 10**9 if leaf == LEAVES_PER_BRANCH - 1 else 0
            lines.append(f"        - {{behaviour: SucceedAfter, name: leaf{leaf}, params: {{ticks: {ticks}}}}}")
    return "\n".join(lines) + "\n"


def bare_py_trees_tree() -> Any:
    """The same 50-node shape built from py_trees' own composites and leaves."""
    import py_trees

    branches = []
    for b in range(BRANCHES):
        leaves: list[py_trees.behaviour.Behaviour] = [py_trees.behaviours.Success(f"leaf{i}") for i in range(LEAVES_PER_BRANCH - 1)]
        leaves.append(py_trees.behaviours.Running(f"leaf{LEAVES_PER_BRANCH - 1}"))
        branches.append(py_trees.composites.Sequence(f"branch{b}", memory=False, children=leaves))
    policy = py_trees.common.ParallelPolicy.SuccessOnAll(synchronise=True)
    return py_trees.composites.Parallel("root", policy=policy, children=branches)


@section("executive")
def executive(settings: Settings) -> dict[str, Any]:
    """Ticks per second of a 50-node tree through the executive (run log on, text off) and through bare py_trees.

    Two baselines: the very nodes the loader built, ticked by bare
    ``tick_once()`` (the executive's own overhead: runner, statistics, change
    scan, run log), and the same shape built from py_trees' stock leaves.
    """
    from behaviours import default_registry
    from bt_grasp.tree import RunLog, Runner, load_tree

    ticks = 500 if settings.quick else 5000
    registry = default_registry()
    with tempfile.TemporaryDirectory() as tmp:
        tree_file = Path(tmp) / "perf50.yaml"
        tree_file.write_text(executive_tree_yaml())
        n_nodes = len(load_tree(tree_file, registry).nodes)

        def through_executive() -> None:
            tree = load_tree(tree_file, registry)
            with RunLog(Path(tmp) / "run.jsonl") as log:
                Runner(tree, max_ticks=ticks, listeners=[log.event]).run()

        def same_nodes_bare() -> None:
            root = load_tree(tree_file, registry).root
            for _ in range(ticks):
                root.tick_once()

        def py_trees_leaves_bare() -> None:
            root = bare_py_trees_tree()
            for _ in range(ticks):
                root.tick_once()

        t_exec, t_same, t_bare = best_of(3, through_executive, same_nodes_bare, py_trees_leaves_bare)
    return {
        "nodes": n_nodes,
        "ticks": ticks,
        "executive_ticks_per_s": round(ticks / t_exec, 1),
        "bare_same_nodes_ticks_per_s": round(ticks / t_same, 1),
        "bare_py_trees_leaves_ticks_per_s": round(ticks / t_bare, 1),
        "cost_ratio_vs_same_nodes": round(t_exec / t_same, 3),
        "cost_ratio_vs_py_trees_leaves": round(t_exec / t_bare, 3),
        "target_cost_ratio": 1.5,
    }


def run_all(settings: Settings = Settings(), only: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """Run the sections (all, or those named in ``only``) and return their figures by section."""
    unknown = [name for name in (only or []) if name not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown perf section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}")
    return {name: fn(settings) for name, fn in SECTIONS.items() if not only or name in only}


def format_figures(figures: dict[str, dict[str, Any]]) -> str:
    """The figures as aligned text, one section after another."""
    lines = []
    for name, values in figures.items():
        lines.append(f"[{name}]")
        width = max((len(k) for k in values), default=0)
        lines += [f"  {k:<{width}}  {v}" for k, v in values.items()]
    return "\n".join(lines)


# --------------------------------------------------------------- collision
def printer_like_cloud(rng: Any, n_points: int = 10_000) -> Any:
    """(n, 3) points on the surfaces of a printer-sized enclosure with a vase on its bed, base frame, metres.

    The enclosure (0.45 m wide, 0.45 deep, 0.5 high) stands 0.55 m in front
    of the robot with its open side towards it: bed, back, left and right
    walls, top, and a gantry bar; the vase is a cylinder 0.08 m across and
    0.15 m high on the bed.  Points are spread by surface area.
    """
    import numpy as np

    x0, x1, y0, y1, z0, z1 = 0.40, 0.85, -0.225, 0.225, 0.0, 0.50
    bed = 0.12
    planes = [  # (origin, u, v) of rectangles
        ((x0, y0, bed), (x1 - x0, 0, 0), (0, y1 - y0, 0)),
        ((x1, y0, z0), (0, y1 - y0, 0), (0, 0, z1 - z0)),
        ((x0, y0, z0), (x1 - x0, 0, 0), (0, 0, z1 - z0)),
        ((x0, y1, z0), (x1 - x0, 0, 0), (0, 0, z1 - z0)),
        ((x0, y0, z1), (x1 - x0, 0, 0), (0, y1 - y0, 0)),
        ((x0, y0, 0.40), (0.03, 0, 0), (0, y1 - y0, 0)),
    ]
    areas = np.array([np.linalg.norm(np.cross(u, v)) for _, u, v in planes])
    vase_area = np.pi * 0.08 * 0.15
    counts = rng.multinomial(n_points, np.append(areas, vase_area) / (areas.sum() + vase_area))
    chunks = []
    for (origin, u, v), count in zip(planes, counts[:-1]):
        s, t = rng.random((2, count))
        chunks.append(np.asarray(origin) + s[:, None] * np.asarray(u) + t[:, None] * np.asarray(v))
    angle, height = rng.uniform(0, 2 * np.pi, counts[-1]), rng.uniform(0, 0.15, counts[-1])
    chunks.append(np.column_stack([0.62 + 0.04 * np.cos(angle), 0.04 * np.sin(angle), bed + height]))
    return np.concatenate(chunks)


def grasps_around_vase(rng: Any, n: int) -> Any:
    """(n, 4, 4) side grasps of the benchmark vase, approaching from the open side with random tilt and offset."""
    import numpy as np

    from bt_grasp.geometry import axis_angle

    T = np.repeat(np.eye(4)[None], n, axis=0)
    for i in range(n):
        yaw = rng.uniform(-0.6, 0.6)
        pitch = rng.uniform(-0.4, 0.4)
        approach = axis_angle([0, 0, 1], yaw) @ axis_angle([0, 1, 0], pitch) @ np.array([1.0, 0.0, 0.0])
        closing = np.cross([0.0, 0.0, 1.0], approach)  # so that y (and the camera) points up
        closing /= np.linalg.norm(closing)
        roll = axis_angle(approach, rng.uniform(-0.5, 0.5))
        x = roll @ closing
        T[i, :3, :3] = np.column_stack([x, np.cross(approach, x), approach])
        T[i, :3, 3] = np.array([0.62, 0.0, 0.12 + rng.uniform(0.02, 0.14)]) + rng.normal(0, 0.004, 3) - approach * rng.uniform(-0.01, 0.03)
    return T


@section("collision")
def collision(settings: Settings) -> dict[str, Any]:
    """256 grasps against a 10,000-point cloud: the batched check against trimesh signed distance per grasp."""
    import numpy as np
    import trimesh

    from bt_grasp.collision import check_grasps, robotiq_2f140
    from bt_grasp.geometry import invert

    rng = np.random.default_rng(7)
    points = printer_like_cloud(rng, 10_000)
    grasps = grasps_around_vase(rng, 256)
    model = robotiq_2f140(0.10)
    check_grasps(grasps[:1], points[:10], model)  # compile (or load the compiled kernel) outside the timing
    (t_batch,) = best_of(5, lambda: check_grasps(grasps, points, model))
    result = check_grasps(grasps, points, model)
    mesh = model.to_trimesh()
    n_ref = 1 if settings.quick else 4
    ref_collides = []

    def signed_distance_baseline() -> None:
        ref_collides.clear()
        for T in grasps[:n_ref]:
            local = points @ invert(T)[:3, :3].T + invert(T)[:3, 3]
            ref_collides.append(bool((trimesh.proximity.signed_distance(mesh, local) >= 0).any()))

    (t_ref,) = best_of(1, signed_distance_baseline)
    per_grasp_ref = t_ref / n_ref
    per_grasp_batch = t_batch / len(grasps)
    return {
        "grasps": len(grasps),
        "points": len(points),
        "colliding_fraction": round(float(result.collides.mean()), 3),
        "batched_ms_total": round(t_batch * 1e3, 3),
        "batched_ms_per_grasp": round(per_grasp_batch * 1e3, 5),
        "signed_distance_ms_per_grasp": round(per_grasp_ref * 1e3, 1),
        "signed_distance_grasps_timed": n_ref,
        "signed_distance_ms_for_256_extrapolated": round(per_grasp_ref * len(grasps) * 1e3, 0),
        "speedup_at_equal_work": round(per_grasp_ref / per_grasp_batch, 0),
        "agree_with_signed_distance": bool(ref_collides == result.collides[:n_ref].tolist()),
        "target_ms_total": 10.0,
        "target_speedup": 1000,
    }


# --------------------------------------------------------------------- IK
@section("ik")
def inverse_kinematics(settings: Settings) -> dict[str, Any]:
    """Batched analytic IK against ikpy's numeric IK on the same reachable poses."""
    import numpy as np

    from bt_grasp.kinematics import UR5Kinematics

    rng = np.random.default_rng(3)
    kin = UR5Kinematics()
    n = 10_000
    q_true = rng.uniform(kin.lower / 2, kin.upper / 2, size=(n, 6))
    poses = kin.fk_tool0(q_true)
    home = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    (t_ours,) = best_of(3, lambda: kin.ik(poses, q_ref=home))
    solutions = kin.ik(poses, q_ref=home)
    figures: dict[str, Any] = {
        "poses": n,
        "analytic_poses_per_s": round(n / t_ours, 0),
        "analytic_success_rate": round(float(solutions.reachable.mean()), 4),
        "analytic_mean_solutions": round(float(solutions.count.mean()), 3),
        "target_poses_per_s": 100_000,
    }
    try:
        from bt_grasp.kinematics.reference import IkpyReference
    except ImportError:
        figures["ikpy"] = "not installed (pip install 'bt-grasp[dev]')"
        return figures
    reference = IkpyReference()
    n_ref = 10 if settings.quick else 100
    successes = 0
    start = time.perf_counter()
    for T in poses[:n_ref]:
        q = reference.ik(T, home)
        successes += bool(np.abs(kin.fk_tool0(q) - T).max() < 1e-5)
    t_ref = time.perf_counter() - start
    figures.update({
        "ikpy_poses_timed": n_ref,
        "ikpy_poses_per_s": round(n_ref / t_ref, 1),
        "ikpy_success_rate_from_home": round(successes / n_ref, 3),
        "speedup": round((n / t_ours) / (n_ref / t_ref), 0),
    })
    return figures


# ----------------------------------------------------------------- ruckig
@section("ruckig")
def ruckig_planning(settings: Settings) -> dict[str, Any]:
    """Planning time per time-optimal jerk-limited joint segment (ruckig), and per Cartesian approach."""
    import numpy as np

    from bt_grasp.collision import tcp_in_flange_frame
    from bt_grasp.kinematics import UR5Kinematics
    from bt_grasp.motion import MotionLimits, plan_cartesian_path, plan_joint_motion
    from bt_grasp.motion.trajectory import _ruckig_segment

    rng = np.random.default_rng(5)
    limits = MotionLimits()
    vmax, amax, jmax = limits.scaled()
    n = 50 if settings.quick else 500
    pairs = rng.uniform(-np.pi, np.pi, size=(n, 2, 6))
    start = time.perf_counter()
    for a, b in pairs:
        _ruckig_segment(a, b, vmax, amax, jmax, 0.008)
    per_segment = (time.perf_counter() - start) / n
    start = time.perf_counter()
    durations = [plan_joint_motion(p).duration for p in pairs[: n // 5]]
    per_plan = (time.perf_counter() - start) / len(durations)
    kin = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())
    home = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
    goal = kin.fk(home)
    goal[2, 3] -= 0.10
    plan_cartesian_path(kin, home, goal)
    (t_cart,) = best_of(5, lambda: plan_cartesian_path(kin, home, goal))
    return {
        "segments": n,
        "ms_per_segment_sampled_at_125_hz": round(per_segment * 1e3, 3),
        "ms_per_joint_plan_with_sampling": round(per_plan * 1e3, 3),
        "mean_segment_duration_s": round(float(np.mean(durations)), 3),
        "ms_per_cartesian_approach_10_cm": round(t_cart * 1e3, 3),
    }


# -------------------------------------------------------------- simulator
@section("sim")
def simulator(settings: Settings) -> dict[str, Any]:
    """Simulated seconds per wall second over scripted pick cycles with camera frames, and the time of one RGB-D frame."""
    from bt_grasp.specs import ROBOTIQ_2F140
    from hal.sim.cell import make_sim_cell
    from hal.sim.objects import DEFAULT_CLASSES
    from hal.sim.scripted import grip, move_joints, pick, reference_grasp

    classes = DEFAULT_CLASSES[:2] if settings.quick else DEFAULT_CLASSES
    sim_seconds = wall = render = 0.0
    frames = 0
    for i, cls in enumerate(classes):
        start = time.perf_counter()
        cell = make_sim_cell("tabletop", seed=i, target=cls)
        t0 = cell.clock.now()

        def frame() -> None:
            nonlocal render, frames
            tick = time.perf_counter()
            cell.camera.capture()
            render += time.perf_counter() - tick
            frames += 1

        frame()  # observe
        T, width = reference_grasp(cell, cls)
        pick(cell, T, width)
        frame()  # verify the hold
        move_joints(cell, cell.kinematics.ik(_over(cell.bins.bin_for(cls).T_base_drop, T), q_ref=cell.arm.joint_positions()).best()[0])
        grip(cell, ROBOTIQ_2F140.stroke)
        frame()  # check the bin
        move_joints(cell, cell.observe_joints)
        sim_seconds += cell.clock.now() - t0
        wall += time.perf_counter() - start
        cell.close()
    return {
        "pick_cycles": len(classes),
        "frames_per_cycle": frames // len(classes),
        "simulated_s_per_cycle": round(sim_seconds / len(classes), 2),
        "wall_s_per_cycle": round(wall / len(classes), 3),
        "real_time_factor": round(sim_seconds / wall, 1),
        "ms_per_rgbd_frame_640x480": round(render / frames * 1e3, 1),
        "target_real_time_factor": 5.0,
    }


def _over(T_bin: Any, T_grasp: Any) -> Any:
    """The grasp pose moved above a bin (same orientation), 5 cm above its drop height."""
    T = T_grasp.copy()
    T[:3, 3] = T_bin[:3, 3] + [0.0, 0.0, 0.05]
    return T


#: The tree of the tick-duration benchmark: the 6-DoF pick (a decision takes a quarter of a second and more).
TICK_TREE = ROOT / "trees" / "pick_printer.yaml"


@section("ticks")
def tick_durations(settings: Settings) -> dict[str, Any]:
    """Tick durations on the wall clock at 25 Hz while the 6-DoF tree picks in the printer (the simulated cell held to the
    wall clock): the computations in the tick (as every leaf ran before it handed its work to a worker) against the
    computations on a worker thread (the default on the wall clock).  p50, p99 and max of the time one tick of the tree
    takes, milliseconds (the target: p99 at most 10 ms), and of the interval from one tick's start to the next (40 ms
    at 25 Hz when nothing is late: what runs between ticks, the physics and the simulated camera's rendering on this
    thread, shows there)."""
    import numpy as np

    from behaviours import default_registry
    from bt_grasp.clock import PacedClock
    from bt_grasp.tree import Runner, load_tree
    from bt_grasp.tree.work import InlineWork, ThreadWork
    from hal.sim.cell import make_sim_cell

    if not TICK_TREE.is_file():
        raise FileNotFoundError(f"the tick benchmark needs the project's trees: no {TICK_TREE} (run it from a checkout)")
    registry = default_registry()
    out: dict[str, Any] = {"tree": TICK_TREE.name, "tick_rate_hz": 25.0}
    for label, make_work in (("in_tick", lambda clock: InlineWork()), ("worker_thread", lambda clock: ThreadWork())):
        durations: list[float] = []
        intervals: list[float] = []
        for seed in ((3,) if settings.quick else (3, 4)):
            starts: list[float] = []

            def on_tick(duration: float, starts: list[float] = starts) -> None:
                durations.append(duration)
                starts.append(time.perf_counter() - duration)

            tree = load_tree(TICK_TREE, registry, blackboard={"target": "vase"})
            cell = make_sim_cell("printer", target="vase", seed=seed)
            clock = PacedClock(cell.clock)
            try:
                result = Runner(tree, clock, tick_rate=25.0, max_time=30.0 if settings.quick else 60.0, seed=seed, setup_kwargs={"cell": cell},
                                work=make_work(clock), on_tick=on_tick).run()
            finally:
                cell.close()
            intervals.extend(np.diff(starts))
            out[f"{label}_result_seed{seed}"] = result.status if result.succeeded else f"{result.status} {result.error.value}"
        ms = np.array(durations) * 1000.0
        out[f"{label}_ticks"] = len(ms)
        out[f"{label}_p50_ms"] = round(float(np.percentile(ms, 50)), 2)
        out[f"{label}_p99_ms"] = round(float(np.percentile(ms, 99)), 2)
        out[f"{label}_max_ms"] = round(float(ms.max()), 2)
        gaps = np.array(intervals) * 1000.0
        out[f"{label}_interval_p50_ms"] = round(float(np.percentile(gaps, 50)), 2)
        out[f"{label}_interval_p99_ms"] = round(float(np.percentile(gaps, 99)), 2)
        out[f"{label}_interval_max_ms"] = round(float(gaps.max()), 2)
    return out


@section("decompose")
def decomposition(settings: Settings) -> dict[str, Any]:
    """The convex decomposition of a user's mesh (V-HACD, :mod:`hal.sim.decompose`) on the generated concave parts: seconds
    per mesh into an empty cache, and again from the cache (what every later attempt, worker and run pays)."""
    import os

    from hal.sim.decompose import physical_mesh
    from hal.sim.parts import FAMILIES, write_concave_parts

    families = FAMILIES[:2] if settings.quick else FAMILIES
    out: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        old = os.environ.get("BT_GRASP_CACHE")
        os.environ["BT_GRASP_CACHE"] = str(Path(tmp) / "cache")
        try:
            for path in write_concave_parts(Path(tmp) / "parts", seed=0, families=families):
                first = physical_mesh(path)
                start = time.perf_counter()
                again = physical_mesh(path)
                out[f"{path.stem}_parts"] = first.parts
                out[f"{path.stem}_first_s"] = round(first.seconds, 3)
                out[f"{path.stem}_cached_s"] = round(time.perf_counter() - start, 4)
                assert again.seconds == 0.0
        finally:
            if old is None:
                os.environ.pop("BT_GRASP_CACHE", None)
            else:
                os.environ["BT_GRASP_CACHE"] = old
    return out


# -------------------------------------------------------------- decisions
#: The trees whose decisions are timed: (label, tree file under trees/, scene).
DECISION_TREES = (("planar", "pick_tabletop.yaml", "tabletop"), ("6dof_tabletop", "pick_tabletop_6dof.yaml", "tabletop"),
                  ("6dof_printer", "pick_printer.yaml", "printer"))
#: The aims of issue 22, median detection to IK per attempt, milliseconds (6-DoF: both 6-DoF trees).
DECISION_TARGETS_MS = {"planar": 25.0, "6dof_tabletop": 120.0, "6dof_printer": 120.0}
#: Attempts per object of each tree (all of the scene's default classes), and in quick runs (the first class only).
DECISION_ATTEMPTS, DECISION_ATTEMPTS_QUICK = 2, 1
#: The reply line of a decision worker (its other output, pybullet's banner for one, is passed over).
REPLY = "bt-grasp-perf-decision "
#: What a decision worker runs: the measurement of this module, on the code of the checkout given (first on the path).
WORKER_BOOT = """import importlib.util, sys
root, harness, threads = sys.argv[1], sys.argv[2], int(sys.argv[3])
sys.path.insert(0, root)
spec = importlib.util.spec_from_file_location("bt_grasp_perf_harness", harness)
module = sys.modules[spec.name] = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
module.serve_decisions(threads)
"""


def measure_attempt(request: dict[str, Any]) -> dict[str, Any]:
    """One bench attempt (:func:`bt_grasp.tools.bench.attempt.run_attempt`) of ``request`` (tree, scene, target, index,
    seed): its decision time (the bench's detection to IK, the sum of its decision stages' computation, seconds), those
    stages' times, and what it did (outcome, ticks, simulated seconds: equal on two commits that decide alike)."""
    from bt_grasp.tools.bench.attempt import AttemptSpec, run_attempt
    from bt_grasp.tools.bench.report import DECISION_STAGES

    result = run_attempt(AttemptSpec(tree=request["tree"], scene=request["scene"], objects="default", target=request["target"],
                                     index=request["index"], seed=request["seed"]))
    stages = {k: result.stages.get(k, 0.0) for k in DECISION_STAGES}
    return {"decision_s": sum(stages.values()), "stages": stages, "outcome": result.outcome, "ticks": result.ticks, "sim_time": result.sim_time}


def serve_decisions(threads: int, requests: IO[str] = sys.stdin, replies: IO[str] = sys.stdout) -> None:
    """A decision worker: the bench's one-worker set-up (``threads`` torch threads, the libraries and kernels warmed up),
    then one :func:`measure_attempt` per JSON line of ``requests``, each answered by one :data:`REPLY` line of JSON
    (``{"error": ...}`` when the attempt raised)."""
    import traceback

    from bt_grasp.tools.bench.attempt import warm_up

    warm_up(threads)
    replies.write(REPLY + json.dumps({"ready": True}) + "\n")
    replies.flush()
    for line in requests:
        try:
            answer = measure_attempt(json.loads(line))
        except Exception:  # noqa: BLE001 - the driver reports it, naming the commit
            answer = {"error": traceback.format_exc(limit=4)}
        replies.write(REPLY + json.dumps(answer) + "\n")
        replies.flush()


class DecisionWorker:
    """A worker process measuring decisions on the code of the checkout at ``root`` (:func:`serve_decisions`)."""

    def __init__(self, root: Path, threads: int, label: str):
        import os

        self.label = label
        self.log = tempfile.TemporaryFile(mode="w+")
        self.process = subprocess.Popen([sys.executable, "-c", WORKER_BOOT, str(root), str(Path(__file__).resolve()), str(threads)],
                                        cwd=root, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log, text=True,
                                        env={**os.environ, "NUMBA_NUM_THREADS": str(threads)})
        self._reply()  # warmed up

    def _reply(self) -> dict[str, Any]:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            if line.startswith(REPLY):
                answer = json.loads(line[len(REPLY):])
                if "error" in answer:
                    raise RuntimeError(f"the decision worker on {self.label} failed:\n{answer['error']}")
                return answer
        self.log.seek(0)
        raise RuntimeError(f"the decision worker on {self.label} ended (exit code {self.process.wait()}):\n{self.log.read()[-2000:]}")

    def measure(self, request: dict[str, Any]) -> dict[str, Any]:
        """:func:`measure_attempt` of ``request`` in the worker."""
        assert self.process.stdin is not None
        self.process.stdin.write(json.dumps(request) + "\n")
        self.process.stdin.flush()
        return self._reply()

    def close(self) -> None:
        if self.process.stdin is not None:
            self.process.stdin.close()
        try:
            self.process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.log.close()


def resolve_commit(ref: str, root: Path = ROOT) -> str:
    """The full hash of the commit ``ref`` names in the checkout at ``root``.

    Raises:
        ValueError: ``root`` is not a git checkout, or ``ref`` names no commit there.
    """
    if not (root / ".git").exists():
        raise ValueError(f"a baseline commit needs the project's git checkout; {root} is not one")
    done = subprocess.run(["git", "-C", str(root), "rev-parse", "--verify", "--quiet", f"{ref}^{{commit}}"], capture_output=True, text=True)
    if done.returncode != 0:
        raise ValueError(f"'{ref}' names no commit of {root}")
    return done.stdout.strip()


def export_commit(commit: str, folder: Path, root: Path = ROOT) -> Path:
    """The files of ``commit`` (``git archive``) written under ``folder``; returns the folder."""
    import io
    import tarfile

    tar = subprocess.run(["git", "-C", str(root), "archive", "--format=tar", commit], capture_output=True, check=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as archive:
        archive.extractall(folder, filter="data")
    return folder


@section("decisions")
def decisions(settings: Settings) -> dict[str, Any]:
    """Detection to IK per attempt, the bench's figure (the decision stages' computation), on bench attempts of the planar
    and the 6-DoF trees (the scenes' default objects, seed 0), with one worker as the bench runs it (its torch and numba
    threads ``settings.threads``, by default the bench's: every core); beside the same
    attempts on the code of ``settings.baseline``, each attempt run by both workers in turn.  Medians over the attempts,
    milliseconds, in all and per stage; ``same_runs``: the attempts whose outcome, ticks and simulated time the two
    commits share (decided alike)."""
    from bt_grasp.tools.bench.attempt import worker_threads
    from hal.sim.objects import DEFAULT_CLASSES

    if not (ROOT / "trees").is_dir():
        raise FileNotFoundError(f"the decision benchmark needs the project's trees: no {ROOT / 'trees'} (run it from a checkout)")
    threads = settings.threads or worker_threads(1)
    classes = DEFAULT_CLASSES[:1] if settings.quick else DEFAULT_CLASSES
    attempts = DECISION_ATTEMPTS_QUICK if settings.quick else DECISION_ATTEMPTS
    trees = DECISION_TREES[:2] if settings.quick else DECISION_TREES
    out: dict[str, Any] = {"torch_threads": threads, "attempts_per_tree": len(classes) * attempts}
    with tempfile.TemporaryDirectory() as tmp:
        roots = {"now": ROOT}
        workers: dict[str, DecisionWorker] = {}
        try:
            workers["now"] = DecisionWorker(ROOT, threads, "this checkout")
            if settings.baseline is not None:
                commit = resolve_commit(settings.baseline)
                out["baseline"] = commit[:12]
                roots["baseline"] = export_commit(commit, Path(tmp) / "baseline")
                workers["baseline"] = DecisionWorker(roots["baseline"], threads, f"commit {commit[:12]}")
            for label, tree, scene in trees:
                def request(side: str, target: str, index: int) -> dict[str, Any]:
                    return {"tree": str(roots[side] / "trees" / tree), "scene": scene, "target": target, "index": index, "seed": 0}

                for side, worker in workers.items():  # first calls (kernels compiled or loaded, caches filled): not counted
                    worker.measure(request(side, classes[0], attempts))
                runs: dict[str, list[dict[str, Any]]] = {side: [] for side in workers}
                for i, (target, index) in enumerate([(c, k) for k in range(attempts) for c in classes]):
                    for side in (list(workers) if i % 2 == 0 else list(reversed(workers))):  # who goes first alternates
                        runs[side].append(workers[side].measure(request(side, target, index)))
                out.update(_decision_figures(label, runs))
        finally:
            for worker in workers.values():
                worker.close()
    return out


def _decision_figures(label: str, runs: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """The figures of one tree's attempts (``runs``: the measurements of each side, ``now`` and maybe ``baseline``), each
    figure of this checkout beside the baseline's."""
    import numpy as np

    def median_ms(side: str, of: Callable[[dict[str, Any]], float]) -> float:
        return round(1000 * float(np.median([of(r) for r in runs[side]])), 1)

    out: dict[str, Any] = {}
    figures: list[tuple[str, Callable[[dict[str, Any]], float]]] = [("median_ms", lambda r: r["decision_s"])]
    figures += [(f"{stage}_median_ms", lambda r, stage=stage: r["stages"][stage]) for stage in runs["now"][0]["stages"]]
    for name, of in figures:
        for side in runs:
            out[f"{label}_{name}" if side == "now" else f"{label}_{name}_baseline"] = median_ms(side, of)
    for side in runs:
        out[f"{label}_successes" if side == "now" else f"{label}_successes_baseline"] = sum(r["outcome"] == "success" for r in runs[side])
    if "baseline" in runs:
        out[f"{label}_speedup"] = round(out[f"{label}_median_ms_baseline"] / max(out[f"{label}_median_ms"], 1e-9), 2)
        same = sum((a["outcome"], a["ticks"], a["sim_time"]) == (b["outcome"], b["ticks"], b["sim_time"])
                   for a, b in zip(runs["now"], runs["baseline"]))
        out[f"{label}_same_runs"] = f"{same}/{len(runs['now'])}"
    out[f"{label}_target_ms"] = DECISION_TARGETS_MS[label]
    return out
