"""``bt-grasp train ggcnn``: train GG-CNN on a grasp data set, on the CPU, reproducibly.

Training follows the published recipe, the four maps (quality, cos 2 theta,
sin 2 theta, width / 150 px) regressed with mean squared error and Adam,
except that angle and width are regressed only where a grasp is labelled
(see :func:`grasp_loss`); the
inputs are the pre-processed crops (inpainted, mean subtracted, clipped),
augmented with the eight flips and quarter turns of the square (the angle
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

from bt_grasp.grasping.planar import WIDTH_SCALE_PX, inpaint_depth, local_maxima, normalise_depth, postprocess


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
    """Network inputs (N, 1, S, S) and targets (N, 4, S, S), float32."""
    x = np.stack([normalise_depth(inpaint_depth(d.astype(np.float32))) for d in data["depth"]])[:, None]
    q = data["quality"].astype(np.float32)
    a = data["angle"].astype(np.float32)
    w = data["width"].astype(np.float32)
    y = np.stack([q, np.cos(2 * a) * q, np.sin(2 * a) * q, np.clip(w / WIDTH_SCALE_PX, 0.0, 1.0) * q], axis=1)  # zero where unlabelled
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


def rectangle_accuracy(outputs: np.ndarray, targets: np.ndarray, data_angle: np.ndarray, data_width: np.ndarray) -> float:
    """Fraction of images whose best predicted grasp matches a labelled one (IoU > 0.25, angle < 30 degrees)."""
    hits = 0
    for out, q_true, a_true, w_true in zip(outputs, targets[:, 0], data_angle, data_width):
        q, ang, wid = postprocess(out[0], out[1], out[2], out[3])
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


def train(data_dir: str | Path, out: str | Path, epochs: int = 20, batch_size: int = 8, lr: float = 1e-3, seed: int = 0,
          stream: Any = None) -> dict[str, Any]:
    """Train GG-CNN; write the weights (``out``) and ``out`` with ``.json`` (the metrics); return the metrics."""
    import torch

    from bt_grasp.grasping.ggcnn import GGCNN, parameter_count

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    torch.set_num_threads(max(torch.get_num_threads(), 1))
    data = load_dataset(data_dir)
    x, y = prepare(data)
    n = len(x)
    n_val = max(int(round(0.1 * n)), 1)
    train_idx, val_idx = np.arange(n - n_val), np.arange(n - n_val, n)
    model = GGCNN().to(memory_format=torch.channels_last)  # about twice as fast on the CPU
    optimiser = torch.optim.Adam(model.parameters(), lr=lr)
    start = time.perf_counter()
    history = []
    for epoch in range(epochs):
        model.train()
        order = rng.permutation(train_idx)
        losses = []
        for i in range(0, len(order), batch_size):
            batch = order[i:i + batch_size]
            xb, yb = augment(x[batch], y[batch], int(rng.integers(4)), bool(rng.integers(2)))
            outputs = model(torch.from_numpy(xb).contiguous(memory_format=torch.channels_last))
            loss = grasp_loss(outputs, torch.from_numpy(yb))
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            losses.append(float(loss.detach()))
        val_loss = evaluate_loss(model, x[val_idx], y[val_idx])
        history.append({"epoch": epoch + 1, "train_loss": float(np.mean(losses)), "val_loss": val_loss})
        if stream is not None:
            stream.write(f"epoch {epoch + 1}/{epochs}: train loss {np.mean(losses):.4f}, held-out loss {val_loss:.4f}\n")
            stream.flush()
    seconds = time.perf_counter() - start
    outputs = predict(model, x[val_idx])
    accuracy = rectangle_accuracy(outputs, y[val_idx], data["angle"][val_idx].astype(np.float32), data["width"][val_idx].astype(np.float32))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"model": {k: v.contiguous() for k, v in model.state_dict().items()}}, out)
    metrics = {"samples": n, "held_out": n_val, "epochs": epochs, "batch_size": batch_size, "lr": lr, "seed": seed,
               "parameters": parameter_count(model), "train_seconds": round(seconds, 1), "held_out_loss": history[-1]["val_loss"],
               "rectangle_accuracy_iou25_angle30": round(accuracy, 4), "history": history}
    out.with_suffix(".json").write_text(json.dumps(metrics, indent=2))
    return metrics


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
