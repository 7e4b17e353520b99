"""``bt-grasp perf``: benchmarks that print their figures beside a baseline measured in the same run.

Each section is a function ``(quick) -> dict`` of figures, registered with
:func:`section`; ``bt-grasp perf`` runs them all (or ``--only NAME``) and
prints them as text, or as one JSON object with ``--json``.  Timings are the
best of a few repetitions, alternating the measured code and its baseline, so
that a busy machine disturbs both alike.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

Section = Callable[[bool], dict[str, Any]]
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
def executive(quick: bool) -> dict[str, Any]:
    """Ticks per second of a 50-node tree through the executive (run log on, text off) and through bare py_trees.

    Two baselines: the very nodes the loader built, ticked by bare
    ``tick_once()`` (the executive's own overhead: runner, statistics, change
    scan, run log), and the same shape built from py_trees' stock leaves.
    """
    from behaviours import default_registry
    from bt_grasp.tree import RunLog, Runner, load_tree

    ticks = 500 if quick else 5000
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


def run_all(quick: bool = False, only: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """Run the sections (all, or those named in ``only``) and return their figures by section."""
    unknown = [name for name in (only or []) if name not in SECTIONS]
    if unknown:
        raise ValueError(f"unknown perf section(s) {', '.join(unknown)}; known: {', '.join(SECTIONS)}")
    return {name: fn(quick) for name, fn in SECTIONS.items() if not only or name in only}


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
def collision(quick: bool) -> dict[str, Any]:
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
    n_ref = 1 if quick else 4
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
def inverse_kinematics(quick: bool) -> dict[str, Any]:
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
    n_ref = 10 if quick else 100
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
def ruckig_planning(quick: bool) -> dict[str, Any]:
    """Planning time per time-optimal jerk-limited joint segment (ruckig), and per Cartesian approach."""
    import numpy as np

    from bt_grasp.collision import tcp_in_flange_frame
    from bt_grasp.kinematics import UR5Kinematics
    from bt_grasp.motion import MotionLimits, plan_cartesian_path, plan_joint_motion
    from bt_grasp.motion.trajectory import _ruckig_segment

    rng = np.random.default_rng(5)
    limits = MotionLimits()
    vmax, amax, jmax = limits.scaled()
    n = 50 if quick else 500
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
def simulator(quick: bool) -> dict[str, Any]:
    """Simulated seconds per wall second over scripted pick cycles with camera frames, and the time of one RGB-D frame."""
    from bt_grasp.specs import ROBOTIQ_2F140
    from hal.sim.cell import make_sim_cell
    from hal.sim.objects import DEFAULT_CLASSES
    from hal.sim.scripted import grip, move_joints, pick, reference_grasp

    classes = DEFAULT_CLASSES[:2] if quick else DEFAULT_CLASSES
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
TICK_TREE = Path(__file__).resolve().parents[2] / "trees" / "pick_printer.yaml"


@section("ticks")
def tick_durations(quick: bool) -> dict[str, Any]:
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
        for seed in ((3,) if quick else (3, 4)):
            starts: list[float] = []

            def on_tick(duration: float, starts: list[float] = starts) -> None:
                durations.append(duration)
                starts.append(time.perf_counter() - duration)

            tree = load_tree(TICK_TREE, registry, blackboard={"target": "vase"})
            cell = make_sim_cell("printer", target="vase", seed=seed)
            clock = PacedClock(cell.clock)
            try:
                result = Runner(tree, clock, tick_rate=25.0, max_time=30.0 if quick else 60.0, seed=seed, setup_kwargs={"cell": cell},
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
def decomposition(quick: bool) -> dict[str, Any]:
    """The convex decomposition of a user's mesh (V-HACD, :mod:`hal.sim.decompose`) on the generated concave parts: seconds
    per mesh into an empty cache, and again from the cache (what every later attempt, worker and run pays)."""
    import os

    from hal.sim.decompose import physical_mesh
    from hal.sim.parts import FAMILIES, write_concave_parts

    families = FAMILIES[:2] if quick else FAMILIES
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
