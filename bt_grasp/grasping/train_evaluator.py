"""``bt-grasp train evaluator``: train the 6-DoF grasp evaluator on a ``dataset grasp-trials`` folder, on the CPU.

Binary cross-entropy on the trials' outcomes (successes weighted by the
failures-to-successes ratio, so that both count alike), Adam; each batch is
augmented with the gripper's symmetry (a half turn about the approach axis:
x and y flip) and 2 mm jitter of the points.  The last 10% of the trials
are held out; the metrics are the held-out accuracy at 0.5, the precision
and recall of the successes, and the success rate of the held-out trials
the evaluator ranks in its top quarter against that of all of them.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from bt_grasp.files import write_text
from bt_grasp.progress import Progress
from bt_grasp.weights import save_weights


def load_trials(path: str | Path) -> dict[str, np.ndarray]:
    """The arrays of ``trials.npz`` in a data set folder.

    Raises:
        FileNotFoundError: naming the command that makes one.
    """
    file = Path(path) / "trials.npz"
    if not file.is_file():
        raise FileNotFoundError(f"no grasp trials at '{path}': make them with 'bt-grasp dataset grasp-trials --out {path}'")
    with np.load(file) as data:
        return {k: data[k] for k in data.files}


def train(data_dir: str | Path, out: str | Path, epochs: int = 60, batch_size: int = 64, lr: float = 1e-3, seed: int = 0,
          stream: Any = None) -> dict[str, Any]:
    """Train the evaluator; write the weights (``out``) and the metrics (``out`` with ``.json``); return the metrics.

    Each epoch's training loss, held-out loss and held-out accuracy (a logit of 0 or more says success) go in the
    metrics' ``history``; ``stream``: where the progress goes (None: nowhere).
    """
    import torch

    from bt_grasp.grasping.evaluator import build_evaluator

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    data = load_trials(data_dir)
    points, widths, labels = data["points"].astype(np.float32), data["widths"].astype(np.float32), data["labels"].astype(np.float32)
    if len(labels) < 20 or labels.min() == labels.max():
        raise ValueError(f"'{data_dir}' holds {len(labels)} trials with {int(labels.sum())} successes: too few, or of one outcome only")
    n_val = max(int(round(0.1 * len(labels))), 1)
    x, w, y = points[:-n_val], widths[:-n_val], labels[:-n_val]
    net = build_evaluator()
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)
    pos_weight = torch.tensor((len(y) - y.sum()) / max(y.sum(), 1.0))
    start = time.perf_counter()
    history = []
    with Progress(epochs, "train evaluator", "epoch", stream) as progress:
        for epoch in range(epochs):
            net.train()
            order = rng.permutation(len(y))
            losses = []
            for i in range(0, len(order), batch_size):
                b = order[i:i + batch_size]
                turn = np.where(rng.random(len(b)) < 0.5, 1.0, -1.0)  # a half turn about the approach: the same grasp
                xb = x[b] * np.stack([turn, turn, np.ones(len(b))], axis=1)[:, None, :]
                xb = (xb + rng.normal(0.0, 0.002, xb.shape)).astype(np.float32)
                logits = net(torch.from_numpy(xb), torch.from_numpy(w[b]))
                loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, torch.from_numpy(y[b]), pos_weight=pos_weight)
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                losses.append(float(loss.detach()))
            net.eval()
            with torch.inference_mode():
                logits = net(torch.from_numpy(points[-n_val:]), torch.from_numpy(widths[-n_val:]))
                held_loss = float(torch.nn.functional.binary_cross_entropy_with_logits(logits, torch.from_numpy(labels[-n_val:]), pos_weight=pos_weight))
                held_accuracy = float(((logits.numpy() >= 0.0) == (labels[-n_val:] > 0.5)).mean())
            history.append({"epoch": epoch + 1, "loss": float(np.mean(losses)), "val_loss": held_loss, "val_accuracy": held_accuracy})
            progress.update(figures=f"loss {history[-1]['loss']:.4f}, held-out {held_loss:.4f}, accuracy {held_accuracy:.3f}")
    seconds = time.perf_counter() - start
    net.eval()
    with torch.inference_mode():
        p = torch.sigmoid(net(torch.from_numpy(points[-n_val:]), torch.from_numpy(widths[-n_val:]))).numpy()
    truth = labels[-n_val:] > 0.5
    said = p >= 0.5
    top = np.argsort(-p)[: max(n_val // 4, 1)]
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_weights({"model": net.state_dict()}, out)
    metrics = {
        "trials": len(labels), "held_out": n_val, "successes": int(labels.sum()), "epochs": epochs, "seed": seed,
        "parameters": int(sum(t.numel() for t in net.parameters())), "train_seconds": round(seconds, 1),
        "accuracy": round(float((said == truth).mean()), 4),
        "precision": round(float(truth[said].mean()), 4) if said.any() else None,
        "recall": round(float(said[truth].mean()), 4) if truth.any() else None,
        "held_out_success_rate": round(float(truth.mean()), 4),
        "top_quarter_success_rate": round(float(truth[top].mean()), 4),
        "history": history,
    }
    write_text(out.with_suffix(".json"), json.dumps(metrics, indent=2))
    return metrics
