"""``bt-grasp dataset grasp-trials``: simulated 6-DoF grasp trials, the training data of the grasp evaluator.

Each trial builds a one-object scene (the printer by default: the object on
its bed; an object of the set or, for about a third of the trials, one of
pybullet_data's random objects), takes a frame from a random view around the
observation pose, builds the object's cloud as the pipeline does (from the
simulator's segmentation, outliers removed, 3 mm voxels), samples grasps
with the geometric sampler, keeps those whose open gripper clears the
workspace cloud on its way in, whose grasp and pre-grasp the arm reaches
and whose arm clears the scene's known obstacles on the way in (as the
pipeline's ``SelectReachable`` checks it), and draws one: half of the
trials the best-scored, half any (so that failures are as well represented
as successes).  The simulated
2F-140 then tries it: the arm is put at the pre-grasp, moves in on a line,
closes, lifts 4 cm, backs out 20 cm the way it came and shakes (6 cm strokes
sideways and back).  Success: both fingers still touch the object, which is
more than 10 cm from where it stood.

``OUT/trials.npz``: ``points`` (N, P, 3) float16, the object's points in the
grasp frame (:func:`bt_grasp.grasping.evaluator.grasp_frame_points`);
``widths`` (N,), ``labels`` (N,) bool, ``scores`` (N,) the sampler's,
``objects`` (N,) names, ``poses`` (N, 4, 4) and ``object_poses`` (N, 4, 4)
base frame; ``OUT/meta.json``; the trials one by one in ``OUT/samples.jsonl``
and ``OUT/samples/`` (see :mod:`bt_grasp.tools.datasets`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bt_grasp.files import replacing, write_text
from bt_grasp.grasping.evaluator import POINTS
from bt_grasp.grasping.grasp_set import DEFAULT_OPENING_MARGIN, approach_openings

#: The test: lift off the bed, then back out along the approach, metres; the least distance the object must have moved.
LIFT, BACK_OUT, MIN_MOVE = 0.04, 0.20, 0.10
#: The shake: sideways strokes, metres.
SHAKE = 0.06
#: Candidates whose arm approach is checked before a trial gives up on its scene.
MOST_TRIED = 30


def _object_cloud(frame: Any, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The object's cloud and normals, as ``ObjectCloud`` makes them (outliers removed, 3 mm voxels)."""
    from bt_grasp.perception import estimate_normals, frame_cloud, remove_outliers, voxel_downsample

    raw = frame_cloud(frame, mask)
    cloud = voxel_downsample(raw[remove_outliers(raw)], 0.003) if len(raw) > 20 else raw
    return cloud, (estimate_normals(cloud, frame.T_base_cam[:3, 3]) if len(cloud) >= 3 else np.zeros_like(cloud))


def try_grasp(cell: Any, name: str, T_base_grasp: np.ndarray, width: float, q_pre: np.ndarray) -> bool | None:
    """Run one trial (see the module's description) in ``cell``; whether the object was held through the shake, or
    None when a line of the test cannot be planned (the test, not the grasp, failed)."""
    from bt_grasp.motion import PlanningError

    try:
        return _trial(cell, name, T_base_grasp, width, q_pre)
    except PlanningError:
        return None


def _trial(cell: Any, name: str, T_base_grasp: np.ndarray, width: float, q_pre: np.ndarray) -> bool:
    from bt_grasp.geometry import pose
    from hal.interfaces import MotionStatus
    from hal.sim.scripted import grip, move_line

    truth = cell.ground_truth
    start = truth.object_pose(name)[:3, 3]
    cell.arm.set_joints(q_pre)
    grip(cell, float(approach_openings(width, DEFAULT_OPENING_MARGIN)))
    if move_line(cell, T_base_grasp) is not MotionStatus.SUCCEEDED:
        return False
    grip(cell, 0.0)
    T = pose(T_base_grasp[:3, :3], T_base_grasp[:3, 3] + (0.0, 0.0, LIFT))
    for offset in (np.zeros(3), -BACK_OUT * T_base_grasp[:3, 2], (0.0, SHAKE, 0.0), (0.0, -2 * SHAKE, 0.0), (0.0, SHAKE, 0.0)):
        T = pose(T[:3, :3], T[:3, 3] + offset)
        if move_line(cell, T) is not MotionStatus.SUCCEEDED:
            return False
    return bool(truth.in_contact_with_fingers(name) and np.linalg.norm(truth.object_pose(name)[:3, 3] - start) > MIN_MOVE)


@dataclass(frozen=True)
class TrialJob:
    """One grasp trial: its index and the data set's settings."""

    index: int
    objects: str
    seed: int
    scene: str
    random_share: float


def run_trial(job: TrialJob) -> dict[str, Any]:
    """One trial (a worker's task): ``skipped`` (why no trial ran) or the tried grasp, its arrays and ``label``."""
    from bt_grasp.collision import ArmCheckers, clear_along_approach, without_own_gripper
    from bt_grasp.tools.datasets import object_sets
    from bt_grasp.tools.datasets.grasps import random_view
    from bt_grasp.geometry import pose
    from bt_grasp.grasping.evaluator import grasp_frame_points
    from bt_grasp.grasping.sixdof import SamplerParams, sample_grasps
    from bt_grasp.perception import frame_cloud, voxel_downsample
    from hal.sim.cell import make_sim_cell

    object_set, extra = object_sets(job.objects, job.seed, 30 if job.random_share > 0 else 0, job.seed + 7)
    rng = np.random.default_rng([job.seed, 30, job.index])
    pool = extra if extra and rng.random() < job.random_share else object_set
    cls = list(pool)[int(rng.integers(len(pool)))]
    cell = make_sim_cell(job.scene, {**object_set, **extra}, classes=[cls], seed=int(rng.integers(2**31)))
    try:
        random_view(cell, rng)
        frame = cell.camera.capture()
        name = cell.ground_truth.object_names()[0]
        mask = cell.ground_truth.segmentation(frame.index) == 0
        cloud, normals = _object_cloud(frame, mask)
        if len(cloud) < SamplerParams().min_points:
            return {"skipped": "too few points"}
        grasps = sample_grasps(cloud, normals, frame.T_base_cam[:3, 3], rng, SamplerParams(samples=120))
        scene_cloud = voxel_downsample(without_own_gripper(frame_cloud(frame, stride=2), frame.T_base_cam), 0.008)  # as WorkspaceCloud
        clear = clear_along_approach(grasps.poses, grasps.widths, scene_cloud, 0.04, 0.12)
        ik = cell.kinematics.ik(np.concatenate([grasps.poses, grasps.poses @ pose(t=(0.0, 0.0, -0.12))]), q_ref=cell.arm.joint_positions())
        n = len(grasps)
        usable = np.flatnonzero(clear & ik.reachable[:n] & ik.reachable[n:])
        order = usable if rng.random() < 0.5 else rng.permutation(usable)  # the best first, or any
        checkers = ArmCheckers(cell.obstacles, cell.kinematics)
        k = next((int(j) for j in order[:MOST_TRIED] if checkers.approach_blocked(grasps.poses[j], float(grasps.openings[j]),
                                                                                 ik.best()[j], 0.12) is None), None)
        if k is None:
            return {"skipped": "no usable grasp"}
        object_pose = cell.ground_truth.object_pose(name)
        success = try_grasp(cell, name, grasps.poses[k], float(grasps.widths[k]), ik.best()[n + k])
        if success is None:
            return {"skipped": "the test could not be planned"}
        return {"points": grasp_frame_points(cloud, grasps.poses[k:k + 1], rng)[0].astype(np.float16), "pose": grasps.poses[k],
                "object_pose": object_pose, "width": float(grasps.widths[k]), "label": bool(success), "score": float(grasps.scores[k]),
                "object": cls}
    finally:
        cell.close()


def generate(out: str | Path, objects: str = "default", trials: int = 500, seed: int = 0, scene: str = "printer",
             random_share: float = 1 / 3, stream: Any = None, executor: Any = None) -> dict[str, Any]:
    """Write ``trials`` grasp trials under ``out`` (resuming what a previous run began); the data set's summary.

    ``executor``: where trials run (default: this process).
    """
    from bt_grasp.tools.datasets import load_arrays, run_samples, save_arrays
    from hal.sim.inputs import input_files

    out = Path(out)

    def record(job: TrialJob, trial: dict[str, Any]) -> dict[str, Any]:
        if "skipped" in trial:
            return {"index": job.index, **trial}
        save_arrays(out, job.index, {"points": trial["points"], "pose": trial["pose"], "object_pose": trial["object_pose"]})
        return {"index": job.index, **{k: trial[k] for k in ("width", "label", "score", "object")}}

    settings = {"scene": scene, "objects": objects, "trials": trials, "seed": seed, "random_share": round(random_share, 3)}
    rows, seconds = run_samples(out, settings, run_trial, [TrialJob(i, objects, seed, scene, random_share) for i in range(trials)], record,
                                input_files(scene, objects), executor, stream,
                                counts=lambda rows: f"{sum('label' in r for r in rows)} kept, {sum(r.get('label', False) for r in rows)} successes",
                                desc="dataset grasp-trials", unit="trial")
    kept = [r for r in rows if "label" in r]
    samples = [load_arrays(out, r["index"]) for r in kept]
    arrays = {"points": np.array([s["points"] for s in samples], np.float16).reshape(-1, POINTS, 3),
              "widths": np.array([r["width"] for r in kept]), "labels": np.array([r["label"] for r in kept], bool),
              "scores": np.array([r["score"] for r in kept]), "objects": np.array([r["object"] for r in kept]),
              "poses": np.array([s["pose"] for s in samples]).reshape(-1, 4, 4),
              "object_poses": np.array([s["object_pose"] for s in samples]).reshape(-1, 4, 4)}
    with replacing(out / "trials.npz") as temporary:
        np.savez_compressed(temporary, **arrays)
    summary = {**settings, "kept": len(kept), "skipped": len(rows) - len(kept), "successes": int(arrays["labels"].sum()),
               "seconds": round(seconds, 1)}
    write_text(out / "meta.json", json.dumps(summary, indent=2))
    return summary
