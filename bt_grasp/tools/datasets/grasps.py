"""``bt-grasp dataset grasps``: depth crops with planar grasp labels for GG-CNN, from the simulated cell.

Each sample is a scene of the tabletop cell (1 to 4 objects of the set, at
random, with random colours) seen by the wrist camera from a random pose
around the observation pose, with the sensor's noise.  Labels come from the
simulator's ground truth by antipodal analysis of the object meshes
(:mod:`bt_grasp.grasping.antipodal`): at a contact height of half the
object (at most 3 cm, at least 5 mm), every horizontal closing line whose
outermost contacts lie within the friction cone, whose width fits the
gripper, and whose fingers (the gripper model at the opening) touch neither
the table nor another object.  Each good grasp marks a small disk of the
crop with quality 1, its image angle and its width in pixels; where disks
overlap, the narrowest grasp is kept and, among equally wide ones, the one
nearest the image's u axis, so that each pixel has one learnable angle.

``OUT/grasps.npz`` holds ``depth`` (N, 300, 300) float16 metres (0 where
invalid), ``quality`` uint8, ``angle`` float16 radians, ``width`` float16
pixels, and ``meta.json`` the settings and counts.  ``check_labels`` runs a
sample of the labelled grasps (and of rejected ones) in the simulator and
reports how often each holds.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bt_grasp.collision import clear_at_opening
from bt_grasp.files import replacing, write_text
from bt_grasp.geometry import pose
from bt_grasp.grasping.antipodal import PlanarGraspLabels, antipodal_grasps
from bt_grasp.grasping.planar import MIN_TCP_HEIGHT, WINDOW, crop_window
from bt_grasp.perception import depth_to_points

#: Radius of the disk each labelled grasp marks in the maps, pixels.
LABEL_RADIUS = 4
#: Grasps whose widths differ by less than this count as equally wide when labels overlap, metres.
WIDTH_BIN = 0.005


@dataclass(frozen=True)
class LabelledGrasp:
    """A labelled grasp of one sample, in the base frame: centre at the TCP, closing direction, width, object."""

    T_base_grasp: np.ndarray
    width: float
    object: str


def _contact_height(base: float, top: float) -> float:
    return base + float(np.clip(0.5 * (top - base), 0.005, 0.03))


def object_grasps(cell: Any, name: str, scene_points: np.ndarray) -> tuple[PlanarGraspLabels, np.ndarray]:
    """Antipodal grasps of one object whose fingers clear the table and the other objects, and their TCP poses (N, 4, 4)."""
    spec = next(o.spec for o in cell.world.objects if o.name == name)
    mesh = spec.to_trimesh()
    mesh.apply_transform(cell.ground_truth.object_pose(name))
    base, top = float(mesh.bounds[0][2]), float(mesh.bounds[1][2])
    labels = antipodal_grasps(mesh, _contact_height(base, top))
    if len(labels) == 0:
        return labels, np.zeros((0, 4, 4))
    approach = np.array([0.0, 0.0, -1.0])
    poses = np.repeat(np.eye(4)[None], len(labels), axis=0)
    for i, (c, b) in enumerate(zip(labels.centres, labels.closing)):
        tcp = c.copy()
        tcp[2] = max(c[2], base + MIN_TCP_HEIGHT)
        poses[i] = pose(np.column_stack([b, np.cross(approach, b), approach]), tcp)
    keep = clear_at_opening(poses, labels.widths, scene_points, margin=0.01, camera=False)
    return PlanarGraspLabels(labels.centres[keep], labels.closing[keep], labels.widths[keep]), poses[keep]


def scene_cloud(cell: Any, exclude: str, density: int = 3000) -> np.ndarray:
    """Points of the table top (around the objects) and of every object but ``exclude``, base frame."""
    rng = np.random.default_rng(0)
    pl = cell.scene.placement
    table = np.column_stack([rng.uniform(pl.lo[0] - 0.15, pl.hi[0] + 0.15, 4000), rng.uniform(pl.lo[1] - 0.15, pl.hi[1] + 0.15, 4000), np.full(4000, pl.z)])
    parts = [table]
    for obj in cell.world.objects:
        if obj.name == exclude:
            continue
        mesh = obj.spec.to_trimesh()
        mesh.apply_transform(cell.ground_truth.object_pose(obj.name))
        parts.append(np.asarray(mesh.sample(density, seed=0)))
    return np.concatenate(parts)


def label_maps(frame: Any, window: Any, seg: np.ndarray, cell: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[LabelledGrasp]]:
    """Quality, angle and width maps of the crop, and the labelled grasps (base frame)."""
    K = frame.intrinsics.matrix
    crop_seg = window.crop(seg)
    crop_depth = window.crop(frame.depth)
    quality = np.zeros((window.size, window.size), np.uint8)
    angle = np.zeros((window.size, window.size), np.float32)
    width = np.zeros((window.size, window.size), np.float32)
    grasps: list[LabelledGrasp] = []
    yy, xx = np.mgrid[-LABEL_RADIUS:LABEL_RADIUS + 1, -LABEL_RADIUS:LABEL_RADIUS + 1]
    disk = (yy**2 + xx**2) <= LABEL_RADIUS**2
    T_cam_base = np.linalg.inv(frame.T_base_cam)
    for index, obj in enumerate(cell.world.objects):
        mine = (crop_seg == index) & (crop_depth > 0)
        if mine.sum() < 20:
            continue
        labels, poses = object_grasps(cell, obj.name, scene_cloud(cell, obj.name))
        if len(labels) == 0:
            continue
        r, c = np.nonzero(mine)
        z = crop_depth[r, c]
        pts_cam = depth_to_points(window.crop(frame.depth) * mine, _crop_K(K, window))
        pts = pts_cam @ frame.T_base_cam[:3, :3].T + frame.T_base_cam[:3, 3]
        for centre, closing, w, T in _overwrite_order(labels, poses, T_cam_base):
            nearest = int(np.argmin(np.linalg.norm(pts[:, :2] - centre[:2], axis=1)))
            if np.linalg.norm(pts[nearest, :2] - centre[:2]) > 0.004:
                continue  # the grasp centre is not seen from this pose
            row, col, depth = r[nearest], c[nearest], z[nearest]
            theta = float(_image_angle(closing, T_cam_base))
            r0, r1 = max(row - LABEL_RADIUS, 0), min(row + LABEL_RADIUS + 1, window.size)
            c0, c1 = max(col - LABEL_RADIUS, 0), min(col + LABEL_RADIUS + 1, window.size)
            d = disk[r0 - row + LABEL_RADIUS:r1 - row + LABEL_RADIUS, c0 - col + LABEL_RADIUS:c1 - col + LABEL_RADIUS]
            quality[r0:r1, c0:c1][d] = 1
            angle[r0:r1, c0:c1][d] = theta
            width[r0:r1, c0:c1][d] = w * K[0, 0] / depth
            grasps.append(LabelledGrasp(T, float(w), obj.name))
    return quality, angle, width, grasps


def _image_angle(closing: np.ndarray, T_cam_base: np.ndarray) -> np.ndarray:
    """Image angles in (-pi/2, pi/2] of closing directions (..., 3) in the base frame."""
    b_cam = closing @ T_cam_base[:3, :3].T
    theta = np.arctan2(-b_cam[..., 1], b_cam[..., 0])
    return (theta + np.pi / 2) % np.pi - np.pi / 2


def _overwrite_order(labels: PlanarGraspLabels, poses: np.ndarray, T_cam_base: np.ndarray) -> Any:
    """The grasps in the order they are painted into the maps, the last painted winning where disks overlap.

    Where labels overlap, the narrowest grasp (the most stable), within
    :data:`WIDTH_BIN` m, wins; among grasps of the same width, the one
    nearest the image's u axis.  A pixel then has one angle that the depth
    image determines (a box's short side) or, where the object allows every
    angle (a cylinder), one fixed convention, instead of an arbitrary pick
    that a network could only learn as an average.
    """
    theta = _image_angle(labels.closing, T_cam_base)
    order = np.lexsort((-np.abs(theta), -np.round(labels.widths / WIDTH_BIN)))
    return zip(labels.centres[order], labels.closing[order], labels.widths[order], poses[order])


def _crop_K(K: np.ndarray, window: Any) -> np.ndarray:
    Kc = K.copy()
    Kc[0, 2] -= window.left
    Kc[1, 2] -= window.top
    return Kc


def random_view(cell: Any, rng: np.random.Generator) -> None:
    """Put the camera at a random pose around the scene's observation pose (set-up only)."""
    from bt_grasp.geometry import look_at, invert
    from bt_grasp.collision import camera_pose_in_grasp_frame

    scene = cell.scene
    eye = np.array(scene.observe_eye) + rng.uniform([-0.06, -0.06, -0.1], [0.06, 0.06, 0.06])
    target = np.array(scene.observe_target) + np.append(rng.uniform(-0.04, 0.04, 2), 0.0)
    T_tcp = look_at(eye, target) @ invert(camera_pose_in_grasp_frame())
    q = cell.kinematics.ik(T_tcp, q_ref=cell.observe_joints).best()[0]
    if not np.isnan(q).any():
        cell.arm.set_joints(q)


@dataclass(frozen=True)
class GraspsJob:
    """One sample of a planar grasp data set: its index and the data set's settings."""

    index: int
    objects: str
    seed: int


def make_sample(job: GraspsJob) -> dict[str, Any]:
    """Render and label one sample (a worker's task): the crop's ``depth``, ``quality``, ``angle`` and ``width`` maps, and ``grasps``."""
    from bt_grasp.tools.datasets import object_sets
    from hal.sim.cell import make_sim_cell

    object_set = object_sets(job.objects, job.seed)[0]
    classes = list(object_set)
    rng = np.random.default_rng([job.seed, job.index])
    count = int(rng.integers(1, 5))
    chosen = [classes[k] for k in rng.choice(len(classes), size=min(count, len(classes)), replace=False)]
    cell = make_sim_cell("tabletop", object_set, classes=chosen, seed=int(rng.integers(2**31)))
    try:
        random_view(cell, rng)
        frame = cell.camera.render(0)
        window = crop_window(frame.depth.shape, frame.depth.shape[0] / 2, frame.depth.shape[1] / 2)
        q, a, w, grasps = label_maps(frame, window, cell.ground_truth.segmentation(0), cell)
    finally:
        cell.close()
    return {"depth": window.crop(frame.depth).astype(np.float16), "quality": q, "angle": a.astype(np.float16), "width": w.astype(np.float16),
            "grasps": len(grasps)}


def generate(out: str | Path, objects: str = "default", images: int = 200, seed: int = 0, stream: Any = None,
             executor: Any = None) -> dict[str, Any]:
    """Write ``images`` samples to ``OUT/grasps.npz`` and ``OUT/meta.json`` (resuming what a previous run began); the meta data.

    ``executor``: where samples are made (default: this process).
    """
    from bt_grasp.tools.datasets import load_arrays, run_samples, save_arrays
    from hal.sim.inputs import input_files

    out = Path(out)
    maps = ("depth", "quality", "angle", "width")

    def record(job: GraspsJob, sample: dict[str, Any]) -> dict[str, Any]:
        save_arrays(out, job.index, {k: sample[k] for k in maps})
        return {"index": job.index, "grasps": sample["grasps"]}

    settings = {"objects": objects, "images": images, "seed": seed}
    rows, seconds = run_samples(out, settings, make_sample, [GraspsJob(i, objects, seed) for i in range(images)], record,
                                input_files("tabletop", objects), executor, stream,
                                counts=lambda rows: f"{sum(r['grasps'] for r in rows)} labelled grasps", desc="dataset grasps", unit="image")
    samples = [load_arrays(out, r["index"]) for r in rows]
    with replacing(out / "grasps.npz") as temporary:
        np.savez_compressed(temporary, **{k: np.stack([s[k] for s in samples]) for k in maps})
    meta = {**settings, "window": WINDOW, "labelled_grasps": sum(r["grasps"] for r in rows), "seconds": round(seconds, 1),
            "label_radius_px": LABEL_RADIUS}
    write_text(out / "meta.json", json.dumps(meta, indent=2))
    return meta


def check_labels(trials: int = 20, objects: str = "default", seed: int = 0) -> dict[str, Any]:
    """Try labelled grasps, and grasps the analysis rejected, in the simulator; how often each lifts its object.

    Each trial builds a one-object scene, draws one labelled grasp and one
    rejected candidate (the same centre turned 45 degrees, when the analysis
    rejects that), and runs each as a scripted top-down pick in a fresh copy
    of the scene: a success is the object 15 cm up and between the fingers.
    """
    from hal.sim.objects import resolve_object_set
    from hal.sim.cell import make_sim_cell
    from hal.sim.scripted import pick

    object_set = resolve_object_set(objects, seed)
    classes = list(object_set)
    results = {"labelled": [], "rejected": []}
    for i in range(trials):
        rng = np.random.default_rng([seed, 20, i])
        cls = classes[i % len(classes)]
        scene_seed = int(rng.integers(2**31))

        def trial(T: np.ndarray, width: float) -> bool:
            cell = make_sim_cell("tabletop", object_set, classes=[cls], seed=scene_seed)
            try:
                z0 = cell.ground_truth.object_pose(cls)[2, 3]
                try:
                    pick(cell, T, width)
                except RuntimeError:
                    return False
                return bool(cell.ground_truth.object_pose(cls)[2, 3] - z0 > 0.15 and cell.ground_truth.in_contact_with_fingers(cls))
            finally:
                cell.close()

        probe = make_sim_cell("tabletop", object_set, classes=[cls], seed=scene_seed)
        try:
            labels, poses = object_grasps(probe, cls, scene_cloud(probe, cls))
            spec = probe.world.objects[0].spec
            mesh = spec.to_trimesh()
            mesh.apply_transform(probe.ground_truth.object_pose(cls))
        finally:
            probe.close()
        if len(labels) == 0:
            continue
        k = int(rng.integers(len(labels)))
        results["labelled"].append(trial(poses[k], float(labels.widths[k])))
        turned = poses[k].copy()
        c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
        turned[:3, :2] = turned[:3, :2] @ np.array([[c, -s], [s, c]])
        b = turned[:3, 0]
        same_line = np.abs(labels.closing @ b) > np.cos(np.radians(6))
        near = np.linalg.norm(labels.centres[:, :2] - poses[k][:2, 3], axis=1) < 0.005
        if not (same_line & near).any():  # the analysis rejects the turned grasp
            results["rejected"].append(trial(turned, 0.13))
    lab, rej = results["labelled"], results["rejected"]
    return {
        "trials": trials, "labelled_tried": len(lab), "labelled_success_rate": round(float(np.mean(lab)), 3) if lab else None,
        "rejected_tried": len(rej), "rejected_success_rate": round(float(np.mean(rej)), 3) if rej else None,
    }
