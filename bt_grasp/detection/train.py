"""``bt-grasp train detector``: train the segmentation detector on a ``dataset detection`` folder, on the CPU.

Per-pixel cross-entropy at quarter resolution (background weighted down),
Adam, flips for augmentation; the last 10% of the images are held out.
Metrics on the held-out images: box AP at IoU 0.5 and averaged over IoU
0.5:0.95 (COCO's 101-point interpolated precision), per class and mean, per
data set, per occlusion level where the data set labels occlusion (the
objects of other levels ignored, as COCO ignores those outside an area
range), and the CPU inference time per frame; :func:`evaluate` gives the
same figures of trained weights on other data sets.  Each epoch's training and held-out loss
go in the metrics' ``history`` (the curves beside the model card) and on the
progress.

Fine-tuning (``init``): the network starts from trained detector weights
instead of random ones (their classes and width must be the data's and the
training's); the metrics name the file and its SHA-256 (``init``,
``init_sha256``), so the model card ties the result to what it grew from.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from bt_grasp.detection.detector import DEFAULT_WIDTH, DOWNSCALE, Detection, instances, network_input
from bt_grasp.files import write_text
from bt_grasp.progress import Progress
from bt_grasp.weights import WeightsError, read_detector, save_weights, state_of


def load_detection_set(path: str | Path) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """The images' records and the annotations file of a data set folder.

    Raises:
        FileNotFoundError: naming the command that makes one.
    """
    path = Path(path)
    file = path / "annotations.json"
    if not file.is_file():
        raise FileNotFoundError(f"no detection data set at '{path}': make one with 'bt-grasp dataset detection --out {path}'")
    coco = json.loads(file.read_text())
    return coco["images"], coco


def class_names(coco: dict[str, Any]) -> tuple[str, ...]:
    """The class names of a data set's annotations, in the order of their ids (id 1 first; 0 is the background)."""
    return tuple(c["name"] for c in sorted(coco["categories"], key=lambda c: c["id"]))


def _sample(root: Path, record: dict[str, Any], coco: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    from PIL import Image

    rgb = np.asarray(Image.open(root / record["file_name"]).convert("RGB"))
    depth = np.load(root / record["depth_file"]).astype(np.float32)
    inst = np.asarray(Image.open(root / record["label_file"]))
    classes = np.zeros(inst.shape, np.int64)
    for ann in coco["annotations_by_image"].get(record["id"], []):
        classes[inst == ann["instance"]] = ann["category_id"]
    h, w = depth.shape
    hh, ww = h // DOWNSCALE, w // DOWNSCALE
    # the label of a block is its most frequent class (background unless an object covers half of it)
    blocks = classes[: hh * DOWNSCALE, : ww * DOWNSCALE].reshape(hh, DOWNSCALE, ww, DOWNSCALE).transpose(0, 2, 1, 3).reshape(hh, ww, -1)
    counts = np.stack([(blocks == k).sum(axis=2) for k in range(len(coco["categories"]) + 1)], axis=2)
    target = counts.argmax(axis=2)
    return network_input(rgb, depth), target, rgb, depth


def box_iou(a: tuple[int, int, int, int], b: tuple[int, int, int, int]) -> float:
    ix = max(0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


#: Occlusion levels the metrics report AP at: (label, lowest share hidden, highest), a truth in the bin whose
#: lowest share is below its occlusion and whose highest is at least it (the first bin takes 0 too).
OCCLUSION_BINS = (("0-25%", 0.0, 0.25), ("25-50%", 0.25, 0.5), ("50-75%", 0.5, 0.75), (">75%", 0.75, 1.0))

#: A true object of an image: its class, its box (x0, y0, x1, y1) pixels, x1 and y1 exclusive, and, where the data set
#: has it, its occlusion (the share of its pixels other objects hide, from 0 to 1).
Truth = tuple[str, tuple[int, int, int, int]] | tuple[str, tuple[int, int, int, int], float | None]


def occlusion_bin(occlusion: float | None) -> str | None:
    """The label of the :data:`OCCLUSION_BINS` bin an occlusion falls in (None for None)."""
    if occlusion is None:
        return None
    return next(label for label, lo, hi in OCCLUSION_BINS if occlusion <= hi and (occlusion > lo or lo == 0.0))


def average_precision(detections: list[list[Detection]], truths: list[list[Truth]], cls: str, iou: float,
                      counted: Callable[[Truth], bool] | None = None) -> float:
    """COCO-style AP (101-point interpolation) of one class at one IoU threshold.

    ``counted``: which truths count (default: all).  The others are ignored
    as COCO ignores objects outside an area range: a detection that matches
    none of the counted truths but one of the ignored ones is neither a hit
    nor a false positive; one that matches nothing is a false positive.
    """
    scored = []
    n_true = sum(1 for t in truths for truth in t if truth[0] == cls and (counted is None or counted(truth)))
    if n_true == 0:
        return float("nan")
    for image, (dets, trues) in enumerate(zip(detections, truths)):
        for d in dets:
            if d.cls == cls:
                scored.append((d.score, image, d.box))
    scored.sort(key=lambda s: -s[0])
    used: set[tuple[int, int]] = set()
    tp = []
    for _, image, box in scored:
        best, best_j, best_ignored, best_ignored_j = 0.0, -1, 0.0, -1
        for j, truth in enumerate(truths[image]):
            if truth[0] == cls and (image, j) not in used:
                v = box_iou(box, truth[1])
                if counted is None or counted(truth):
                    if v > best:
                        best, best_j = v, j
                elif v > best_ignored:
                    best_ignored, best_ignored_j = v, j
        if best >= iou:
            used.add((image, best_j))
            tp.append(1)
        elif best_ignored >= iou:
            used.add((image, best_ignored_j))
        else:
            tp.append(0)
    if not tp:
        return 0.0
    tp_cum = np.cumsum(tp)
    precision = tp_cum / np.arange(1, len(tp) + 1)
    recall = tp_cum / n_true
    envelope = np.maximum.accumulate(precision[::-1])[::-1]
    points = np.linspace(0, 1, 101)
    return float(np.mean([envelope[recall >= r].max() if (recall >= r).any() else 0.0 for r in points]))


def _per_class_ap(detections: list[list[Detection]], truths: list[list[Truth]], classes: Sequence[str],
                  counted: Callable[[Truth], bool] | None = None) -> dict[str, dict[str, float | None]]:
    """AP at IoU 0.5 and averaged over 0.5:0.95 of each class (None for a class with no (counted) true object)."""
    per_class: dict[str, dict[str, float | None]] = {}
    for cls in classes:
        ap50 = average_precision(detections, truths, cls, 0.5, counted)
        aps = [average_precision(detections, truths, cls, t, counted) for t in np.arange(0.5, 0.96, 0.05)]
        ap = float("nan") if np.isnan(aps).all() else float(np.nanmean(aps))
        per_class[cls] = {"ap50": None if np.isnan(ap50) else round(ap50, 4), "ap50_95": None if np.isnan(ap) else round(ap, 4)}
    return per_class


def _mean_ap(per_class: dict[str, dict[str, float | None]]) -> dict[str, float]:
    """mAP at 0.5 and 0.5:0.95 over the classes that have true objects."""
    return {key: round(float(np.mean([v[k] for v in per_class.values() if v[k] is not None] or [0.0])), 4)
            for key, k in (("map50", "ap50"), ("map50_95", "ap50_95"))}


def detection_metrics(detections: list[list[Detection]], truths: list[list[Truth]], classes: Sequence[str],
                      folder_of: Sequence[str]) -> dict[str, Any]:
    """The evaluation's figures of detections in images against their truths: ``map50`` and ``map50_95`` (means over
    the classes), ``per_class``, ``by_data_set`` (``folder_of``: each image's folder) and, where the truths carry
    occlusions, ``by_occlusion``: per :data:`OCCLUSION_BINS` bin, the true objects in it and the mAPs counting only
    them (see :func:`average_precision`)."""
    per_class = _per_class_ap(detections, truths, classes)
    by_folder = {}
    for folder in dict.fromkeys(folder_of):
        pick = [i for i, f in enumerate(folder_of) if f == folder]
        by_folder[folder] = _mean_ap(_per_class_ap([detections[i] for i in pick], [truths[i] for i in pick], classes))
    metrics: dict[str, Any] = {**_mean_ap(per_class), "per_class": per_class, "by_data_set": by_folder}
    levels = [occlusion_bin(t[2] if len(t) > 2 else None) for image in truths for t in image]
    if any(level is not None for level in levels):
        metrics["by_occlusion"] = {}
        for label, _, _ in OCCLUSION_BINS:
            objects = levels.count(label)
            counted = (lambda t, label=label: occlusion_bin(t[2] if len(t) > 2 else None) == label)
            figures = _mean_ap(_per_class_ap(detections, truths, classes, counted)) if objects else {"map50": None, "map50_95": None}
            metrics["by_occlusion"][label] = {"objects": objects, **figures}
    return metrics


def load_truths(root: Path, records: list[dict[str, Any]], coco: dict[str, Any]) -> list[list[Truth]]:
    """Each image's true objects (class, box, occlusion or None) from a data set's annotations."""
    names = class_names(coco)
    by_image: dict[int, list[dict[str, Any]]] = {}
    for ann in coco["annotations"]:
        by_image.setdefault(ann["image_id"], []).append(ann)
    return [[(names[a["category_id"] - 1], (a["bbox"][0], a["bbox"][1], a["bbox"][0] + a["bbox"][2], a["bbox"][1] + a["bbox"][3]),
              a.get("occlusion")) for a in by_image.get(r["id"], [])] for r in records]


def evaluate(weights: str | Path, data_dir: str | Path | Sequence[str | Path], stream: Any = None) -> dict[str, Any]:
    """The figures of :func:`detection_metrics` of a trained detector (``weights``, as :class:`SegmentationDetector`
    runs it) on every image of one or more data set folders (a held-out set: none of it trained on).

    Raises:
        FileNotFoundError: a folder holds no data set.
        ValueError: a folder's classes are not the detector's.
    """
    from PIL import Image

    from bt_grasp.detection.detector import SegmentationDetector

    detector = SegmentationDetector(weights)
    folders = [Path(data_dir)] if isinstance(data_dir, (str, Path)) else [Path(d) for d in data_dir]
    detections, truths, folder_of = [], [], []
    sets = [(root, *load_detection_set(root)) for root in folders]
    for root, records, coco in sets:
        names = class_names(coco)
        if names != detector.classes:
            raise ValueError(f"data set '{root}' has classes {list(names)}, the detector '{weights}' has {list(detector.classes)}")
    with Progress(sum(len(records) for _, records, _ in sets), "evaluate detector", "image", stream) as progress:
        for root, records, coco in sets:
            truths += load_truths(root, records, coco)
            for r in records:
                rgb = np.asarray(Image.open(root / r["file_name"]).convert("RGB"))
                detections.append(detector.detect(rgb, np.load(root / r["depth_file"]).astype(np.float32)))
                folder_of.append(str(root))
                progress.update()
    return {"weights": str(weights), "images": len(detections), **detection_metrics(detections, truths, detector.classes, folder_of)}


def held_out_loss(net: Any, x: np.ndarray, y: np.ndarray, weight: Any, batch_size: int) -> float:
    """The training's weighted cross-entropy (nats per unit of weight) of the network on held-out inputs and block labels."""
    import torch

    net.eval()
    total, weights = 0.0, 0.0
    with torch.inference_mode():
        for i in range(0, len(x), batch_size):
            yb = torch.from_numpy(y[i:i + batch_size])
            total += float(torch.nn.functional.cross_entropy(net(torch.from_numpy(x[i:i + batch_size])), yb, weight=weight, reduction="sum"))
            weights += float(weight[yb].sum())
    return total / weights if weights else 0.0


def initial_state(init: str | Path, classes: Sequence[str], width: int, data: str | Path) -> tuple[dict[str, Any], str]:
    """The network state of the detector weights ``init`` to fine-tune from, checked against the ``classes`` of the data
    set ``data`` and the ``width`` of the training, and the file's SHA-256 (hex).

    Raises:
        FileNotFoundError: no such file.
        WeightsError: not a detector file (see :func:`bt_grasp.weights.read_detector`), or its classes or width are not
            the data's and the training's (what differs, said).
    """
    state = read_detector(init)
    expected = f"detector weights '{init}'"
    if tuple(state["classes"]) != tuple(classes):
        raise WeightsError(f"{expected}: classes {list(state['classes'])}, the data set '{data}' has {list(classes)}: fine-tuning needs the same "
                           "classes in the same order")
    if state["width"] != width:
        raise WeightsError(f"{expected}: width {state['width']}, the training's is {width} (give --width {state['width']})")
    from bt_grasp.detection.detector import build_network

    model = state_of(state, build_network(len(classes), width), init, "detector", "detector")
    return model, hashlib.sha256(Path(init).read_bytes()).hexdigest()


def train(data_dir: str | Path | Sequence[str | Path], out: str | Path, epochs: int = 12, batch_size: int = 8, lr: float = 2e-3, seed: int = 0,
          stream: Any = None, width: int = DEFAULT_WIDTH, init: str | Path | None = None) -> dict[str, Any]:
    """Train the detector on one or more data set folders (the same classes in each, for example a tabletop and a printer set);
    write the weights (``out``) and the metrics (``out`` with ``.json``); return the metrics.

    The last 10% of each folder's images are held out.  ``stream``: where the progress goes (None: nowhere).
    ``init``: detector weights to start from (fine-tuning; usually with a lower ``lr`` than from scratch), checked
    before any image is read (:func:`initial_state`); None: random weights (seeded by ``seed``).

    Raises:
        FileNotFoundError: a folder holds no data set, or ``init`` is not there.
        ValueError: the folders' classes differ; ``init`` is not a detector file, or not of the data's classes and ``width``.
    """
    import torch

    from bt_grasp.detection.detector import build_network

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    folders = [Path(data_dir)] if isinstance(data_dir, (str, Path)) else [Path(d) for d in data_dir]
    sets = [(root, *load_detection_set(root)) for root in folders]
    start_state, init_sha256 = None, None
    if init is not None:
        first = class_names(sets[0][2])
        start_state, init_sha256 = initial_state(init, first, width, folders[0])
    classes: tuple[str, ...] | None = None
    train_set, val_set, val_truths, val_folder = [], [], [], []
    for root, records, coco in sets:
        by_image: dict[int, list[dict[str, Any]]] = {}
        for ann in coco["annotations"]:
            by_image.setdefault(ann["image_id"], []).append(ann)
        coco["annotations_by_image"] = by_image
        names = class_names(coco)
        if classes is not None and names != classes:
            raise ValueError(f"data set '{root}' has classes {list(names)}, '{folders[0]}' has {list(classes)}")
        classes = names
        samples = [_sample(root, r, coco) for r in records]
        n_val = max(int(round(0.1 * len(samples))), 1)
        train_set += samples[:-n_val]
        val_set += samples[-n_val:]
        val_folder += [str(root)] * n_val
        val_truths += load_truths(root, records[-n_val:], coco)
    assert classes is not None
    x = np.stack([s[0] for s in train_set]).astype(np.float32)
    y = np.stack([s[1] for s in train_set]).astype(np.int64)
    net = build_network(len(classes), width)
    if start_state is not None:
        net.load_state_dict(start_state)
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)
    weight = torch.ones(len(classes) + 1)
    weight[0] = 0.2
    x_val = np.stack([s[0] for s in val_set]).astype(np.float32)
    y_val = np.stack([s[1] for s in val_set]).astype(np.int64)
    start = time.perf_counter()
    history = []
    with Progress(epochs, "train detector", "epoch", stream) as progress:
        for epoch in range(epochs):
            net.train()
            order = rng.permutation(len(x))
            losses = []
            for i in range(0, len(order), batch_size):
                b = order[i:i + batch_size]
                xb, yb = x[b], y[b]
                if rng.integers(2):
                    xb, yb = xb[..., ::-1], yb[..., ::-1]
                if rng.integers(2):
                    xb, yb = xb[..., ::-1, :], yb[..., ::-1, :]
                logits = net(torch.from_numpy(np.ascontiguousarray(xb)))
                loss = torch.nn.functional.cross_entropy(logits, torch.from_numpy(np.ascontiguousarray(yb)), weight=weight)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                losses.append(float(loss.detach()))
            history.append({"epoch": epoch + 1, "loss": float(np.mean(losses)), "val_loss": held_out_loss(net, x_val, y_val, weight, batch_size)})
            progress.update(figures=f"loss {history[-1]['loss']:.4f}, held-out {history[-1]['val_loss']:.4f}")
    seconds = time.perf_counter() - start
    net.eval()
    detections, infer = [], []
    for _, _, rgb, depth in val_set:
        t0 = time.perf_counter()
        with torch.inference_mode():
            probs = torch.softmax(net(torch.from_numpy(network_input(rgb, depth)[None])), dim=1)[0].numpy()
        detections.append(instances(probs, classes, depth.shape))
        infer.append(time.perf_counter() - t0)
    figures = detection_metrics(detections, val_truths, classes, val_folder)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_weights({"model": net.state_dict(), "classes": list(classes), "width": width}, out)
    metrics = {
        "images": len(train_set) + len(val_set), "held_out": len(val_set), "epochs": epochs, "seed": seed, "width": width,
        **({"init": str(init), "init_sha256": init_sha256} if init is not None else {}),
        "classes": list(classes), "parameters": int(sum(p.numel() for p in net.parameters())), "train_seconds": round(seconds, 1),
        **figures, "cpu_inference_ms_median": round(1000 * float(np.median(infer)), 2), "history": history,
    }
    write_text(out.with_suffix(".json"), json.dumps(metrics, indent=2))
    return metrics
