"""One bench attempt: a pure function of (tree, scene, object set, seed, object, index), run in a worker.

The attempt builds its own simulated cell (its own pybullet client), runs the
tree to the end against the cell's simulated clock, and judges the outcome
from the simulator's ground truth after the tree has finished, never from
the tree's own status:

* ``bin`` scenes (the table): success when the requested object lies in a
  bin that takes its class (the cell's one bin assignment, ``cell.bins``,
  which MoveToBin reads too: several ``any`` bins all count);
* ``removed`` scenes (the printer): success when the requested object is
  held by both fingers with its centre outside the scene's interior box (the
  thesis' criterion), or lies in one of the scene's bins (taken out and
  put away).

Picking another object instead is ``wrong_object``; a run that ends with
``detection_miss`` is a recognition failure; grasp failures are the others
where the object was found but not delivered.

Each attempt also counts the *other objects moved* (:func:`others_moved`),
what target-driven picking in clutter pays to reach its target: an object
other than the target is moved when it ends in a bin (taken off the target,
or picked by mistake), or when its frame's origin ends
:data:`MOVED_DISTANCE` or more from where it lay when the tree started
(pushed, knocked over, dragged along). In a pile the target may roll out
of the workspace while it settles (the placement takes it away): the
attempt's scene is drawn again (:data:`TARGET_DRAWS` draws, seeded from the
attempt), and an attempt whose target was in none is ``not_placed``, a
skipped attempt the report counts apart, not a failure of the tree.

Time is counted as a real cell would spend it
(:mod:`bt_grasp.tools.bench.timeline`): sensing is the camera's frame period
for every frame used; computation is the measured wall time of the
behaviours' own code (the motion behaviours' planning included, rendering
excluded); motion is the simulated time the arm or the gripper moved (one
that moved while the other did is counted once); the attempt's time is the
span the cell is busy, sensing and computation that ran while a motion
already under way went on not added again.  Beside it, the attempt's *limit*
(:mod:`bt_grasp.tools.bench.limit`): the least time its arm and gripper
could take at the hardware's published limits for the same joint positions
with no stop between them, from what the arm and the gripper were sent
(:class:`~bt_grasp.tools.bench.recording.MotionRecorder`).
Workers import the libraries once before their first attempt
(:func:`warm_up`), so that no attempt's computation counts an import.
"""

from __future__ import annotations

import time
import zlib
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from bt_grasp.specs import D435
from bt_grasp.tools.bench.timeline import COMPUTE_STAGES, MOTION_STAGES, AttemptClock
from hal.sim.objects import resolve_object_set  # noqa: F401  (where it lived before; the cell's own now)

#: Error codes that mean the object was found but not delivered.
GRASP_FAILURE_CODES = ("slip", "no_grasp", "all_in_collision", "no_ik_solution", "none")
#: How far an object other than the target must end from where it lay to count as moved, metres (its frame's origin).
MOVED_DISTANCE = 0.03
#: Draws of an attempt's scene, the attempt's seed then others from it, before an attempt whose target was never placed
#: (it rolled out of a pile's workspace as the pile settled) is skipped.
TARGET_DRAWS = 3
#: The outcome of an attempt whose target was placed in none of its draws: skipped, and reported apart.
NOT_PLACED = "not_placed"


@dataclass(frozen=True)
class AttemptSpec:
    """Everything an attempt depends on.

    Attributes:
        tree: path of the tree file.
        scene: packaged scene name or scene file.
        objects: object set: ``default``, ``random:N`` (pybullet_data's random
            objects) or a directory of meshes.
        target: the class to pick.
        index: the attempt's number for this object, from 0.
        seed: the bench's seed.
        max_time: simulated seconds before the attempt is stopped.
        tick_rate: ticks per simulated second.
        params: (name, value) of parameters the tree declares.
        folder: the attempt's own folder, where its leaves draw their decision pictures (``""``: none are drawn).
        cell: a twin cell file: the attempt runs through the twin of its scene and seed (the real backends on
            emulators, in real time: :func:`hal.emulated.twin.twin_of`), judged from the twin's simulated cell
            (``""``: the simulated cell, on its simulated clock).
    """

    tree: str
    scene: str
    objects: str
    target: str
    index: int
    seed: int
    max_time: float = 120.0
    tick_rate: float = 25.0
    params: tuple[tuple[str, Any], ...] = ()
    folder: str = ""
    cell: str = ""

    @property
    def attempt_seed(self) -> int:
        """The seed of this attempt's cell: the same for every tree, so trees compare on equal scenes."""
        return self.draw_seed(0)

    def draw_seed(self, draw: int) -> int:
        """The seed of the attempt's ``draw``-th scene (0: :attr:`attempt_seed`), drawn again when its target was not placed."""
        tail = f"/{draw}" if draw else ""
        return zlib.crc32(f"{self.seed}/{self.scene}/{self.objects}/{self.target}/{self.index}{tail}".encode())


@dataclass
class AttemptResult:
    """What one attempt did (one line of ``results.jsonl``)."""

    tree: str
    object: str
    index: int
    seed: int
    outcome: str
    error: str
    node: str
    message: str
    ticks: int
    sim_time: float
    frames: int
    sensing_s: float
    computation_s: float
    motion_s: float
    stages: dict[str, float] = field(default_factory=dict)
    wall_s: float = 0.0
    others_moved: int = 0
    """Objects other than the target that ended in a bin or :data:`MOVED_DISTANCE` or more from where they lay."""
    others_binned: int = 0
    """Of those, the ones that ended in a bin."""
    draws: int = 1
    """Scenes drawn until the target was placed (:data:`TARGET_DRAWS` at most; the last of a ``not_placed`` attempt)."""
    arm_s: float = 0.0
    """Of ``motion_s`` (the arm or the gripper moving), the time the arm moved; the rest is the gripper with the arm still."""
    hidden_s: float = 0.0
    """Sensing and computation that ran while a motion went on, counted in ``motion_s`` only."""
    limit_s: float = 0.0
    """The attempt's limit (:mod:`bt_grasp.tools.bench.limit`): ``limit_arm_s + limit_gripper_s``."""
    limit_arm_s: float = 0.0
    """The arm through the same joint positions at its published limits, stopping only where the attempt needed it still."""
    limit_gripper_s: float = 0.0
    """The gripper's travel with the arm still, at its rated speed."""

    @property
    def attempt_s(self) -> float:
        """The attempt's duration as a real cell would spend it: sensing + computation + motion, less what of the first
        two ran while a motion went on (:mod:`bt_grasp.tools.bench.timeline`)."""
        return self.sensing_s + self.computation_s + self.motion_s - self.hidden_s

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _held(truth: Any, name: str) -> bool:
    return bool(truth.in_contact_with_fingers(name))


def judge_clearing(cell: Any, error: str) -> str:
    """The outcome of a run with no target (a clearing tree) from the ground truth: success when every object lies in a
    bin, else the run's error code (``objects_left`` when it ended without one)."""
    truth = cell.ground_truth
    if all(cell.bins.holding(truth.object_pose(n)[:3, 3]) is not None for n in truth.object_names()):
        return "success"
    return error if error != "none" else "objects_left"


def judge(cell: Any, target: str, error: str) -> str:
    """The outcome of an attempt from the ground truth: success, wrong_object, recognition_failure, grasp_failure, or the error code.

    On a ``bin`` scene the target must lie in a bin that takes its class, by the cell's one bin assignment
    (``cell.bins.taking``: the bin MoveToBin chose, or another that takes the class, such as a second ``any``
    bin); another object in any bin, or held, is a wrong object."""
    truth = cell.ground_truth
    names = truth.object_names()
    target_name = next(n for n in names if truth.object_class(n) == target)
    others = [n for n in names if n != target_name]
    scene = cell.scene
    bins = cell.bins

    def in_a_bin(n: str) -> bool:
        return bins.holding(truth.object_pose(n)[:3, 3]) is not None

    if scene.success == "removed":
        lo, hi = scene.interior

        def delivered(n: str) -> bool:
            c = truth.object_pose(n)[:3, 3]
            return _held(truth, n) and not all(lo[k] <= c[k] <= hi[k] for k in range(3)) or in_a_bin(n)
    else:

        def delivered(n: str) -> bool:
            return in_a_bin(n) or _held(truth, n)

    if scene.success == "removed" and delivered(target_name) or scene.success != "removed" and in_its_bin(cell, target_name, target):
        return "success"
    if any(delivered(n) for n in others):
        return "wrong_object"
    if error == "detection_miss":
        return "recognition_failure"
    if error in GRASP_FAILURE_CODES:
        return "grasp_failure"
    return error


def others_moved(cell: Any, start: dict[str, Any]) -> tuple[int, int]:
    """How many of the objects in ``start`` (instance name to the (3,) position of its frame's origin when the tree
    started, base frame, metres) were moved: (ended in a bin or :data:`MOVED_DISTANCE` or more from there, ended in a
    bin), from the ground truth and the cell's bins."""
    import numpy as np

    moved = binned = 0
    for name, where in start.items():
        now = cell.ground_truth.object_pose(name)[:3, 3]
        in_a_bin = cell.bins.holding(now) is not None
        binned += in_a_bin
        moved += in_a_bin or float(np.linalg.norm(now - np.asarray(where))) >= MOVED_DISTANCE
    return moved, binned


def ground_truth_of(cell: Any) -> Any:
    """The ground truth of a simulated cell, or of a twin cell's simulated cell (asked of the twin's host while it runs)."""
    twin = getattr(cell, "twin", None)
    return cell.ground_truth if twin is None else twin.truth.ground_truth


def judged_cell(cell: Any) -> Any:
    """The simulated cell whose ground truth judges an attempt: the cell, or a twin cell's simulated cell, its world
    stopped first (it stands still while it is judged)."""
    twin = getattr(cell, "twin", None)
    if twin is None:
        return cell
    twin.still()
    return twin.truth


def placed_with_target(make_cell: Any, spec: "AttemptSpec") -> tuple[Any, int]:
    """The attempt's cell, built by ``make_cell(seed)``, with its target among the objects placed
    (:meth:`hal.sim.world.GroundTruth.placement`), and how many draws that took; (None, draws) when no draw of
    :data:`TARGET_DRAWS` placed it (every cell built is closed but the one returned)."""
    for draw in range(TARGET_DRAWS):
        cell = make_cell(spec.draw_seed(draw))
        truth = ground_truth_of(cell)
        if any(truth.object_class(n) == spec.target for n in truth.placement().placed):
            return cell, draw + 1
        cell.close()
    return None, TARGET_DRAWS


def in_its_bin(cell: Any, name: str, cls: str) -> bool:
    """Whether the object ``name`` lies in a bin that takes ``cls``, by the cell's bin assignment (``cell.bins``, the one
    MoveToBin reads and the simulated world keeps)."""
    inside = cell.bins.holding(cell.ground_truth.object_pose(name)[:3, 3])
    return inside is not None and inside in cell.bins.taking(cls)


def worker_threads(workers: int) -> int:
    """torch threads for each of ``workers`` processes sharing this machine's cores."""
    import os

    return max((os.cpu_count() or 1) // max(workers, 1), 1)


def warm_up(threads: int | None = None) -> None:
    """Import what attempts use (scipy, trimesh, torch, the compiled collision kernel) and run each network once, per worker process.

    Args:
        threads: torch's intra-op threads in this process (None: torch's
            default, one per core; workers sharing the cores should split
            them, or every network call waits on the others' threads).
    """
    import numpy as np
    import scipy.interpolate  # noqa: F401  (Cartesian time parameterisation)
    import scipy.spatial  # noqa: F401
    import trimesh  # noqa: F401

    import torch

    if threads is not None:
        torch.set_num_threads(max(int(threads), 1))
    from bt_grasp.collision import check_grasps, robotiq_2f140
    from bt_grasp.detection.detector import build_network
    from bt_grasp.grasping.ggcnn import GGCNN

    check_grasps(np.eye(4)[None], np.zeros((1, 3)), robotiq_2f140(0.1))
    with torch.inference_mode():  # the CPU kernels of the networks are built on their first call
        GGCNN().eval().to(memory_format=torch.channels_last)(torch.zeros(1, 1, 300, 300).contiguous(memory_format=torch.channels_last))
        build_network(6).eval()(torch.zeros(1, 4, 120, 160))


def run_attempt(spec: AttemptSpec) -> AttemptResult:
    """Run one attempt in this process and judge it (the function the bench's workers call)."""
    from behaviours import default_registry
    from bt_grasp.tree import Runner, load_tree
    from bt_grasp.tools.bench.recording import MotionRecorder
    from bt_grasp.tree.runlog import RunFolder
    from hal.sim.cell import make_sim_cell

    start = time.perf_counter()
    registry = default_registry()
    tree = load_tree(spec.tree, registry, params=dict(spec.params), blackboard={"target": spec.target})
    stage_of = {n.path: getattr(registry.get(n.type).cls, "stage", "") for n in tree.nodes if n.kind == "behaviour"}
    objects = resolve_object_set(spec.objects, spec.seed)

    def make_cell(seed: int) -> Any:
        if not spec.cell:
            return make_sim_cell(spec.scene, objects, target=spec.target, seed=seed)
        from hal.emulated.twin import twin_of

        return twin_of(spec.cell, spec.scene, seed, spec.target)

    cell, draws = placed_with_target(make_cell, spec)
    if cell is None:
        return AttemptResult(tree=Path(spec.tree).stem, object=spec.target, index=spec.index, seed=spec.draw_seed(draws - 1), outcome=NOT_PLACED,
                             error="none", node="", message=f"the {spec.target} left the workspace while the scene settled, in {draws} draws",
                             ticks=0, sim_time=0.0, frames=0, sensing_s=0.0, computation_s=0.0, motion_s=0.0,
                             wall_s=round(time.perf_counter() - start, 3), draws=draws)
    seed = spec.draw_seed(draws - 1)
    clock = AttemptClock(stage_of, [(n.path, obj) for n, obj in zip(tree.nodes, tree.objects) if n.kind == "behaviour"], D435.fps)
    try:
        truth = ground_truth_of(cell)
        start_at = {n: truth.object_pose(n)[:3, 3] for n in truth.object_names() if truth.object_class(n) != spec.target}
        recorder = MotionRecorder(cell.clock)
        recorder.install(cell)
        result = Runner(tree, cell.clock, tick_rate=spec.tick_rate, max_time=spec.max_time, seed=seed,
                        listeners=[clock], setup_kwargs={"cell": cell}, folder=RunFolder(spec.folder) if spec.folder else None).run()
        recorder.finish(cell.gripper.width())
        judged = judged_cell(cell)
        outcome = judge(judged, spec.target, result.error.value)
        moved, binned = others_moved(judged, start_at)
    finally:
        cell.close()
    stages: dict[str, float] = {}
    for path, stats in result.stats.items():
        stage = stage_of.get(path, "")
        if stage in MOTION_STAGES:
            stage = "plan"  # a motion behaviour's own time is planning (IK, ruckig, collision checks); its motion is simulated
        if stage in COMPUTE_STAGES:
            stages[stage] = stages.get(stage, 0.0) + stats.busy_s
    stages["observe"] = len(clock.frames) / D435.fps
    stages.update(clock.motion)
    spent = clock.time(stages["observe"], sum(v for k, v in stages.items() if k in COMPUTE_STAGES),
                       [(m.start, m.end) for m in recorder.motions], [(g.start, g.end) for g in recorder.gripper])
    limit = recorder.limit(list(clock.frame_times.values()))
    return AttemptResult(
        tree=Path(spec.tree).stem, object=spec.target, index=spec.index, seed=seed, outcome=outcome,
        error=result.error.value, node=result.node, message=result.message, ticks=result.ticks, sim_time=round(result.time, 6),
        frames=len(clock.frames), sensing_s=round(spent.sensing_s, 6), computation_s=round(spent.computation_s, 6),
        motion_s=round(spent.motion_s, 6), stages={k: round(v, 6) for k, v in sorted(stages.items())},
        wall_s=round(time.perf_counter() - start, 3), others_moved=moved, others_binned=binned, draws=draws,
        arm_s=round(spent.arm_s, 6), hidden_s=round(spent.hidden_s, 6), limit_s=round(limit.total_s, 6),
        limit_arm_s=round(limit.arm_s, 6), limit_gripper_s=round(limit.gripper_s, 6),
    )
