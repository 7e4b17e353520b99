"""``bt-grasp train ggcnn``: train GG-CNN on a grasp data set, on the CPU, reproducibly.

Training follows the published recipe, the four maps (quality, cos 2 theta,
sin 2 theta, width / 150 px) regressed with mean squared error and Adam,
except that angle and width are regressed only where a grasp is labelled
(see :func:`grasp_loss`), and that it trains on crops around the labels
(see :func:`training_crops`); the inputs are the pre-processed windows
(inpainted, mean subtracted, scaled, clipped, at half resolution), augmented with the eight flips and quarter turns of the square (the angle
maps transformed with them).  The held-out split is the last 10% of the
samples.  Accuracy is the grasp-rectangle metric: the best predicted grasp
of an image is correct when its rectangle (width w, height w / 2) overlaps a
labelled one with IoU > 0.25 and their angles differ by less than 30 degrees.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from bt_grasp.files import write_text
from bt_grasp.grasping.planar import (
    NETWORK_MULTIPLE,
    NETWORK_STRIDE,
    WIDTH_SCALE_PX,
    grasp_maps,
    inpaint_depth,
    local_maxima,
    network_input,
)
from bt_grasp.progress import Progress
from bt_grasp.weights import save_weights


def load_dataset(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of ``grasps.npz`` in a data set folder (or the file itself).

    Raises:
        FileNotFoundError: naming the command that makes one.
    """
    path = Path(path)
    file = path / "grasps.npz" if path.is_dir() else path
    if not file.is_file():
        raise FileNotFoundError(f"no grasp data set at '{file}': make one with 'bt-grasp dataset grasps --out {path}'")
    with np.load(file) as data:
        return {k: data[k] for k in ("depth", "quality", "angle", "width")}


def prepare(data: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Network inputs (N, 1, S, S) and targets (N, 4, S, S) at the network's resolution, float32.

    Inputs are :func:`~bt_grasp.grasping.planar.network_input`; targets are
    the label maps sampled at the network's pixels (zero in the padding),
    widths in network pixels over :data:`WIDTH_SCALE_PX`.
    """
    x = np.stack([network_input(inpaint_depth(d.astype(np.float32))) for d in data["depth"]])[:, None]
    q = data["quality"][:, ::NETWORK_STRIDE, ::NETWORK_STRIDE].astype(np.float32)
    a = data["angle"][:, ::NETWORK_STRIDE, ::NETWORK_STRIDE].astype(np.float32)
    w = data["width"][:, ::NETWORK_STRIDE, ::NETWORK_STRIDE].astype(np.float32) / NETWORK_STRIDE
    y = np.stack([q, np.cos(2 * a) * q, np.sin(2 * a) * q, np.clip(w / WIDTH_SCALE_PX, 0.0, 1.0) * q], axis=1)  # zero where unlabelled
    pad = x.shape[-1] - y.shape[-1]
    y = np.pad(y, ((0, 0), (0, 0), (0, pad), (0, pad)))
    return x.astype(np.float32), y.astype(np.float32)


def augment(x: np.ndarray, y: np.ndarray, k: int, flip: bool) -> tuple[np.ndarray, np.ndarray]:
    """A quarter turn ``k`` times and an optional left-right flip of a batch, with the angle maps turned too."""
    x, y = np.rot90(x, k, axes=(2, 3)), np.rot90(y, k, axes=(2, 3)).copy()
    # turning the image counter-clockwise by 90 degrees adds 90 degrees to theta: 2 theta + 180, cos and sin change sign
    if k % 2:
        y[:, 1:3] *= -1.0
    if flip:
        x, y = x[:, :, :, ::-1], y[:, :, :, ::-1].copy()
        y[:, 2] *= -1.0  # theta -> -theta
    return np.ascontiguousarray(x), np.ascontiguousarray(y)


def _corners(row: float, col: float, theta: float, width: float) -> np.ndarray:
    d = np.array([np.cos(theta), -np.sin(theta)])  # (u, v) of the closing direction
    n = np.array([-d[1], d[0]])
    half_w, half_h = width / 2, width / 4
    c = np.array([col, row])
    return np.array([c + d * half_w + n * half_h, c - d * half_w + n * half_h, c - d * half_w - n * half_h, c + d * half_w - n * half_h])


def _inside(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    inside = np.ones(len(points), dtype=bool)
    for i in range(4):
        a, b = poly[i], poly[(i + 1) % 4]
        cross = (b[0] - a[0]) * (points[:, 1] - a[1]) - (b[1] - a[1]) * (points[:, 0] - a[0])
        inside &= cross >= 0
    if not inside.any():  # the other winding
        inside = np.ones(len(points), dtype=bool)
        for i in range(4):
            a, b = poly[i], poly[(i + 1) % 4]
            inside &= (b[0] - a[0]) * (points[:, 1] - a[1]) - (b[1] - a[1]) * (points[:, 0] - a[0]) <= 0
    return inside


def rectangle_iou(a: tuple[float, float, float, float], b: tuple[float, float, float, float]) -> float:
    """IoU of two grasp rectangles (row, col, theta, width px; height width / 2), by rasterising them at 0.5 px."""
    pa, pb = _corners(*a), _corners(*b)
    lo = np.minimum(pa.min(axis=0), pb.min(axis=0))
    hi = np.maximum(pa.max(axis=0), pb.max(axis=0))
    us, vs = np.meshgrid(np.arange(lo[0], hi[0] + 0.5, 0.5), np.arange(lo[1], hi[1] + 0.5, 0.5))
    pts = np.column_stack([us.ravel(), vs.ravel()])
    ia, ib = _inside(pts, pa), _inside(pts, pb)
    union = (ia | ib).sum()
    return float((ia & ib).sum() / union) if union else 0.0


def rectangle_accuracy(outputs: np.ndarray, q_labels: np.ndarray, data_angle: np.ndarray, data_width: np.ndarray) -> float:
    """Fraction of images whose best predicted grasp matches a labelled one (IoU > 0.25, angle < 30 degrees).

    ``outputs`` are the network's raw maps (N, 4, S, S); the labels are the
    data set's maps at the window's resolution (N, W, W).
    """
    hits = 0
    for out, q_true, a_true, w_true in zip(outputs, q_labels, data_angle, data_width):
        q, ang, wid = grasp_maps(out, q_true.shape[-1])
        peaks = local_maxima(q, 1, threshold=0.0)
        labelled = np.argwhere(q_true > 0)
        if len(peaks) == 0 or len(labelled) == 0:
            continue
        r, c = peaks[0]
        pred = (float(r), float(c), float(ang[r, c]), max(float(wid[r, c]), 1.0))
        near = labelled[np.linalg.norm(labelled - [r, c], axis=1) < max(pred[3], 10.0)]
        for rr, cc in near[:: max(len(near) // 50, 1)]:
            diff = abs((float(a_true[rr, cc]) - pred[2] + np.pi / 2) % np.pi - np.pi / 2)
            if diff < np.radians(30) and rectangle_iou(pred, (float(rr), float(cc), float(a_true[rr, cc]), max(float(w_true[rr, cc]), 1.0))) > 0.25:
                hits += 1
                break
    return hits / len(outputs) if len(outputs) else 0.0


def training_crops(x: np.ndarray, y: np.ndarray, indices: np.ndarray, size: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One ``size`` x ``size`` crop (a multiple of 12) of each sample in ``indices``, around a random labelled pixel (anywhere when none).

    GG-CNN is fully convolutional, so it trains on crops at the scale it
    runs at; crops around the labels show it the grasps several times more
    often per second of CPU than whole windows, most of which are table.
    """
    xs, ys = [], []
    s = x.shape[-1]
    for i in indices:
        labelled = np.argwhere(y[i, 0] > 0)
        if len(labelled):
            r, c = labelled[rng.integers(len(labelled))] + rng.integers(-size // 4, size // 4 + 1, 2) - size // 2
        else:
            r, c = rng.integers(0, s - size + 1, 2)
        r, c = int(np.clip(r, 0, s - size)), int(np.clip(c, 0, s - size))
        xs.append(x[i, :, r:r + size, c:c + size])
        ys.append(y[i, :, r:r + size, c:c + size])
    return np.stack(xs), np.stack(ys)


def train(data_dir: str | Path, out: str | Path, epochs: int = 250, batch_size: int = 32, lr: float = 2e-3, seed: int = 0,
          crop: int = 72, stream: Any = None) -> dict[str, Any]:
    """Train GG-CNN; write the weights (``out``) and ``out`` with ``.json`` (the metrics); return the metrics.

    An epoch is one ``crop``-pixel crop (network pixels, a multiple of 12)
    of every training sample (see :func:`training_crops`), each turned and
    flipped at random.  The held-out loss is measured every 10 epochs and at the last;
    ``stream``: where the progress goes (None: nowhere).
    """
    import torch

    from bt_grasp.grasping.ggcnn import GGCNN, parameter_count

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    data = load_dataset(data_dir)
    x, y = prepare(data)
    n = len(x)
    n_val = max(int(round(0.1 * n)), 1)
    train_idx, val_idx = np.arange(n - n_val), np.arange(n - n_val, n)
    if crop % NETWORK_MULTIPLE or crop > x.shape[-1]:
        raise ValueError(f"crop of {crop} px: it must be a multiple of {NETWORK_MULTIPLE} and at most the network's input ({x.shape[-1]} px)")
    model = GGCNN().to(memory_format=torch.channels_last)  # about twice as fast on the CPU
    optimiser = torch.optim.Adam(model.parameters(), lr=lr)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=max(epochs, 1))
    start = time.perf_counter()
    history = []
    with Progress(epochs, "train ggcnn", "epoch", stream) as progress:
        for epoch in range(epochs):
            model.train()
            xs, ys = training_crops(x, y, rng.permutation(train_idx), crop, rng)
            losses = []
            for i in range(0, len(xs), batch_size):
                xb, yb = augment(xs[i:i + batch_size], ys[i:i + batch_size], int(rng.integers(4)), bool(rng.integers(2)))
                outputs = model(torch.from_numpy(xb).contiguous(memory_format=torch.channels_last))
                loss = grasp_loss(tuple(o[..., :crop, :crop] for o in outputs), torch.from_numpy(yb))
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                losses.append(float(loss.detach()))
            schedule.step()
            entry: dict[str, float] = {"epoch": epoch + 1, "train_loss": float(np.mean(losses))}
            if (epoch + 1) % 10 == 0 or epoch + 1 == epochs:
                entry["val_loss"] = evaluate_loss(model, x[val_idx], y[val_idx])
            history.append(entry)
            held_out = [h["val_loss"] for h in history if "val_loss" in h]
            progress.update(figures=f"train loss {entry['train_loss']:.4f}" + (f", held-out {held_out[-1]:.4f}" if held_out else ""))
    seconds = time.perf_counter() - start
    outputs = predict(model, x[val_idx])
    accuracy = rectangle_accuracy(outputs, data["quality"][val_idx], data["angle"][val_idx].astype(np.float32), data["width"][val_idx].astype(np.float32))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_weights({"model": {k: v.contiguous() for k, v in model.state_dict().items()}}, out)
    metrics = {"samples": n, "held_out": n_val, "epochs": epochs, "batch_size": batch_size, "lr": lr, "crop_px": crop, "seed": seed,
               "parameters": parameter_count(model), "train_seconds": round(seconds, 1), "held_out_loss": history[-1]["val_loss"],
               "held_out_angle_loss": round(angle_loss(outputs, y[val_idx]), 4),
               "rectangle_accuracy_iou25_angle30": round(accuracy, 4), "history": history}
    write_text(out.with_suffix(".json"), json.dumps(metrics, indent=2))
    return metrics


def angle_loss(outputs: np.ndarray, targets: np.ndarray) -> float:
    """Mean squared error of (cos 2 theta, sin 2 theta) summed, over labelled pixels: 1.0 for a network that predicts no angle."""
    labelled = targets[:, 0] > 0
    if not labelled.any():
        return 0.0
    return float(sum(np.mean((outputs[:, k][labelled] - targets[:, k][labelled]) ** 2) for k in (1, 2)))


def grasp_loss(outputs: Any, target: Any) -> Any:
    """MSE of the quality map everywhere, and of cos 2 theta, sin 2 theta and width where a grasp is labelled.

    Regressing the angle and width maps on every pixel (as the published
    recipe does with dense rectangle labels) drives them to zero under
    sparse labels; regressing them where the quality label is 1 lets the
    quality head say where and the others say how.
    """
    import torch

    quality = torch.nn.functional.mse_loss(outputs[0], target[:, 0:1])
    labelled = target[:, 0:1] > 0
    if not labelled.any():
        return quality
    rest = sum(torch.nn.functional.mse_loss(outputs[k][labelled], target[:, k:k + 1][labelled]) for k in (1, 2, 3))
    return quality + rest


def predict(model: Any, x: np.ndarray, batch: int = 8) -> np.ndarray:
    """(N, 4, S, S) raw outputs of the model on inputs (N, 1, S, S)."""
    import torch

    model.eval()
    out = []
    with torch.inference_mode():
        for i in range(0, len(x), batch):
            xb = torch.from_numpy(x[i:i + batch]).contiguous(memory_format=torch.channels_last)
            out.append(torch.cat(model(xb), dim=1).contiguous().numpy())
    return np.concatenate(out)


def evaluate_loss(model: Any, x: np.ndarray, y: np.ndarray) -> float:
    """:func:`grasp_loss` over a held-out set."""
    import torch

    if not len(x):
        return 0.0
    outputs = torch.from_numpy(predict(model, x))
    return float(grasp_loss(tuple(outputs[:, k:k + 1] for k in range(4)), torch.from_numpy(y)))
