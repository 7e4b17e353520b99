"""``bt-grasp dataset detection``: RGB-D images of the cell with instance masks, boxes and classes (COCO-style).

Each image is a scene of the cell (the tabletop by default, or the printer)
with 1 to 4 objects of the set at random (one in the printer, whose bed
holds one; 2 to the placement's count in a pile or packed set), random colours per object (so that a detector learns shape, not
paint), random colours of the furniture (the table, the printer's frame and
walls; a quarter of the images keep the scene's own), a random light level, pybullet_data random objects as clutter
(labelled as background), and the wrist camera at a random pose around the
observation pose.  Annotations come from the simulator's segmentation.

``placement`` says how the objects lie: ``spread`` (objects
``min_separation`` apart), ``pile`` or ``packed`` (VGN's clutter placements
of the scene format, the clutter among them); by default as the scene lays them out, and ``pile`` or
``packed`` alone render the packaged scene of that name.

Each annotation carries its object's occlusion: the share of the object's
pixels that other objects hide, ``1 - area / full_area``, where ``area``
counts the object's pixels in the image and ``full_area`` its pixels in a
render from the same camera pose with every other object (labelled or
clutter) taken out of the scene (the furniture, bins and robot stay, so
what they hide is not counted, nor what lies outside the image).
Objects with fewer than 30 visible pixels are not annotated (they are
labelled background).

``OUT/images/NNNNN.png`` (RGB), ``OUT/depth/NNNNN.npy`` (float16 metres),
``OUT/labels/NNNNN.png`` (uint8 instance ids: 0 background, i + 1 the i-th
annotation of the image) and ``OUT/annotations.json``: ``images``,
``annotations`` (``bbox`` [x, y, w, h] in pixels, ``area``, ``category_id``,
``instance``, and ``occlusion`` and ``full_area`` as above) and ``categories``, as COCO lays them out.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bt_grasp.files import replacing, write_text

#: Most objects (labelled and clutter) in one scene: what the tabletop's placement region holds.
MAX_OBJECTS = 5
#: How the objects of an image lie (``--placement``): the scene's own placement, or VGN's clutter placements.
PLACEMENTS = ("spread", "pile", "packed")
#: The scene rendered unless told otherwise.
DEFAULT_SCENE = "tabletop"
#: Draws of an image's scene (objects, seed) tried before its scene's error stands: one whose objects do not come to rest
#: is drawn again, the n-th draw from the seed sequence [seed, 10, index, n] (the first from [seed, 10, index]).
DRAWS = 3
#: Fewest visible pixels of an annotated object.
MIN_PIXELS = 30


@dataclass(frozen=True)
class DetectionJob:
    """One image of a detection data set: its index and the data set's settings."""

    index: int
    objects: str
    seed: int
    clutter: int
    scene: str
    own_colours: float = 0.0
    placement: str | None = None


def placed_scene(scene: str, placement: str | None = None) -> Any:
    """The spec of the scene whose objects lie as ``placement`` says (one of :data:`PLACEMENTS`; None: as ``scene`` lays
    them out): ``scene`` (a packaged name or a file) if its placement is of that kind, else, for ``pile`` or ``packed``
    and the default scene, the packaged scene of that name (the tabletop cell with VGN's clutter workspace).

    Raises:
        ValueError: an unknown placement, or one the scene does not have (a scene file of another kind).
    """
    from hal.sim.scene import load_scene

    if placement is None:
        return load_scene(scene)
    if placement not in PLACEMENTS:
        raise ValueError(f"unknown placement '{placement}' (known: {', '.join(PLACEMENTS)})")
    spec = load_scene(scene)
    kind = spec.placement.kind
    if kind == placement:
        return spec
    if scene == DEFAULT_SCENE and placement != "spread":
        return load_scene(placement)
    raise ValueError(f"placement '{placement}': scene '{scene}' lays its objects out as '{kind}'; give --placement {kind}, or a "
                     f"scene whose placement kind is '{placement}' (the packaged '{placement}' scene when --scene is left out)")


def occlusions(seg: np.ndarray, alone: np.ndarray, which: list[int]) -> list[tuple[int, int, float]]:
    """For each object index in ``which``: its visible pixels (``seg == index``), its pixels alone (``alone[k]``, the
    k-th of ``which`` rendered with the other objects out of the scene) and its occlusion ``1 - visible / alone``
    (0 for an object not in view alone).  ``seg``: (H, W) object indices (-1 elsewhere); ``alone``: (K, H, W) bool."""
    out = []
    for k, index in enumerate(which):
        visible, full = int(np.count_nonzero(seg == index)), int(np.count_nonzero(alone[k]))
        out.append((visible, full, 1.0 - visible / full if full else 0.0))
    return out


def render_image(job: DetectionJob) -> dict[str, Any]:
    """Render one image (a worker's task): ``rgb``, ``depth`` (float16 metres), ``labels`` (instance ids) and ``annotations``
    (``bbox``, ``area``, ``category_id``, ``instance``; no ids yet)."""
    from bt_grasp.tools.datasets import object_sets
    from bt_grasp.tools.datasets.grasps import random_view
    from hal.sim.cell import make_sim_cell
    from hal.sim.scene import SceneError

    spec = placed_scene(job.scene, job.placement)
    heap = spec.placement.kind != "spread"
    most = spec.placement.count if heap else MAX_OBJECTS if spec.placement.count > 1 else 1  # the printer's bed holds one
    object_set, distractors = object_sets(job.objects, job.seed, 20 if job.clutter else 0, job.seed + 1)
    classes = list(object_set)
    for draw in range(DRAWS):
        rng = np.random.default_rng([job.seed, 10, job.index, *([draw] if draw else [])])  # the first draw as before draws were retried
        count = min(int(rng.integers(2, most + 1)) if heap else int(rng.integers(1, 5)), most)  # a pile of at least two
        chosen = [classes[k] for k in rng.choice(len(classes), size=min(count, len(classes)), replace=False)]
        n_clutter = int(rng.integers(0, max(min(job.clutter, most - len(chosen)), 0) + 1)) if job.clutter else 0
        extra = [list(distractors)[k] for k in rng.choice(len(distractors), size=n_clutter, replace=False)]
        try:
            cell = make_sim_cell(spec, {**object_set, **distractors}, classes=chosen + extra, seed=int(rng.integers(2**31)),
                                 light=float(rng.uniform(0.35, 1.0)))
            break
        except SceneError:  # the draw did not come to rest (a rocking clutter object): the image is drawn again
            if draw == DRAWS - 1:
                raise
    try:
        import pybullet as p

        repaint = np.random.default_rng([job.seed, 11, job.index]).random() >= job.own_colours  # its own stream: the rest stays as it was
        for part in spec.furniture if repaint else ():  # the scene file's furniture (not the bins)
            body = cell.world.furniture[part.name]
            p.changeVisualShape(body, -1, rgbaColor=[*rng.uniform(0.25, 0.85, 3), 1.0], physicsClientId=cell.world.client)
        random_view(cell, rng)
        frame = cell.camera.render(0)
        seg = cell.ground_truth.segmentation(0)
        class_of = [cell.ground_truth.object_class(name) for name in cell.ground_truth.object_names()]
        labelled = [i for i, cls in enumerate(class_of) if cls in chosen]  # the clutter is background
        hidden = dict(zip(labelled, occlusions(seg, cell.camera.objects_alone(labelled), labelled)))
    finally:
        cell.close()
    category_of = {c: i + 1 for i, c in enumerate(classes)}
    labels = np.zeros(seg.shape, np.uint8)
    annotations = []
    for index, (visible, full, occlusion) in hidden.items():
        if visible < MIN_PIXELS:
            continue
        pixels = seg == index
        labels[pixels] = len(annotations) + 1
        rows, cols = np.nonzero(pixels)
        x0, y0, x1, y1 = int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1
        annotations.append({"category_id": category_of[class_of[index]], "instance": len(annotations) + 1, "bbox": [x0, y0, x1 - x0, y1 - y0],
                            "area": visible, "full_area": full, "occlusion": round(occlusion, 4), "iscrowd": 0})
    return {"rgb": frame.rgb, "depth": frame.depth.astype(np.float16), "labels": labels, "annotations": annotations}


def generate(out: str | Path, objects: str = "default", images: int = 300, seed: int = 0, clutter: int = 2, scene: str = "tabletop",
             stream: Any = None, executor: Any = None, own_colours: float = 0.25, placement: str | None = None) -> dict[str, Any]:
    """Write ``images`` annotated images of ``scene`` under ``out`` (resuming what a previous run began); the data set's summary.

    ``own_colours``: the share of images whose furniture keeps the scene file's colours (the others' are random): the
    cell as it is, where a robot works, must be in the data as well as its variations.
    ``executor``: where images are rendered (default: this process).
    ``placement``: how the objects lie (one of :data:`PLACEMENTS`; None: as the scene lays them out; see :func:`placed_scene`).

    Raises:
        ValueError: a bad share or placement, or ``out`` holds a data set made with other settings.
    """
    from PIL import Image

    from bt_grasp.tools.datasets import object_sets, run_samples

    from hal.sim.inputs import input_files

    out = Path(out)
    for sub in ("images", "depth", "labels"):
        (out / sub).mkdir(parents=True, exist_ok=True)

    def record(job: DetectionJob, sample: dict[str, Any]) -> dict[str, Any]:
        stem = f"{job.index:05d}"
        with replacing(out / "images" / f"{stem}.png") as rgb, replacing(out / "depth" / f"{stem}.npy") as depth, \
                replacing(out / "labels" / f"{stem}.png") as labels:
            Image.fromarray(sample["rgb"]).save(rgb)
            np.save(depth, sample["depth"])
            Image.fromarray(sample["labels"]).save(labels)
        return {"index": job.index, "file_name": f"images/{stem}.png", "depth_file": f"depth/{stem}.npy", "label_file": f"labels/{stem}.png",
                "width": int(sample["rgb"].shape[1]), "height": int(sample["rgb"].shape[0]), "annotations": sample["annotations"]}

    if not 0.0 <= own_colours <= 1.0:
        raise ValueError(f"own_colours is a share from 0 to 1, got {own_colours}")
    kind = placed_scene(scene, placement).placement.kind  # a bad placement before any work
    settings = {"scene": scene, "objects": objects, "images": images, "seed": seed, "clutter": clutter, "own_colours": own_colours}
    if kind != "spread":  # a spread data set's settings stay as they were: an older folder resumes
        settings["placement"] = kind
    jobs = [DetectionJob(i, objects, seed, clutter, scene, own_colours, placement) for i in range(images)]
    rows, seconds = run_samples(out, settings, render_image, jobs, record,
                                input_files(scene, objects), executor, stream,
                                counts=lambda rows: f"{sum(len(r['annotations']) for r in rows)} objects", desc="dataset detection", unit="image")
    classes = list(object_sets(objects, seed)[0])
    records, annotations = [], []
    for row in rows:
        records.append({"id": row["index"], **{k: row[k] for k in ("file_name", "depth_file", "label_file", "width", "height")}})
        annotations += [{"id": len(annotations) + k + 1, "image_id": row["index"], **a} for k, a in enumerate(row["annotations"])]
    categories = [{"id": i + 1, "name": c} for i, c in enumerate(classes)]
    write_text(out / "annotations.json", json.dumps({"images": records, "annotations": annotations, "categories": categories}))
    summary = {**settings, "annotations": len(annotations), "seconds": round(seconds, 1)}
    write_text(out / "meta.json", json.dumps(summary, indent=2))
    return summary
