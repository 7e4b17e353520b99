"""``bt-grasp train sampler``: train the learned grasp sampler (:mod:`bt_grasp.grasping.vae`) on the successful trials of
a ``dataset grasp-trials`` folder, on the CPU.

Each successful trial gives a cloud and a grasp that held: the trial's points
(stored in the grasp's frame, within 12 cm of its TCP) are put back into the
base frame, which is the object's cloud as the pipeline saw it, cropped to the
gripper's reach.  The loss is the code's reconstruction error (the closing
axis up to its sign: the 2F-140 is symmetric under a half turn about its
approach) plus ``beta`` times the latent's KL divergence from N(0, I); Adam.
Each batch is augmented by a turn of the object and its grasp about the
vertical through the centroid (up to 15 degrees either way), 2 mm jitter of
the points and a fresh draw of them.  The last 10% of the successes are held
out; the metrics are their reconstruction errors, and how near the prior's
samples come to the held-out grasp (for each held-out cloud, 64 samples: the
distance of the nearest, and the angle between the approaches of the nearest).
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

from bt_grasp.geometry import rot_z


def successful_grasps(data: dict[str, np.ndarray]) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """The clouds (base frame, each (P, 3)), poses (N, 4, 4) and widths (N,) of the trials that held."""
    clouds, poses, widths = [], [], []
    for points, T, width, ok in zip(data["points"], data["poses"], data["widths"], data["labels"]):
        local = points.astype(np.float64)
        if not ok or not np.abs(local).sum() > 0:  # a trial without points near its TCP teaches nothing
            continue
        clouds.append(local @ T[:3, :3].T + T[:3, 3])
        poses.append(T)
        widths.append(width)
    return clouds, np.array(poses), np.array(widths)


def _batch(clouds: list[np.ndarray], poses: np.ndarray, widths: np.ndarray, index: np.ndarray, rng: np.random.Generator,
           augment: bool) -> tuple[np.ndarray, np.ndarray]:
    from bt_grasp.grasping.vae import cloud_input, encode_grasps

    xs, codes = [], []
    for i in index:
        cloud, T = clouds[i], poses[i].copy()
        if augment:
            R = rot_z(rng.uniform(-np.radians(15.0), np.radians(15.0)))
            c = cloud.mean(axis=0)
            cloud = (cloud - c) @ R.T + c + rng.normal(0.0, 0.002, cloud.shape)
            T[:3, :3], T[:3, 3] = R @ T[:3, :3], R @ (T[:3, 3] - c) + c
        x, centroid = cloud_input(cloud, rng)
        xs.append(x)
        codes.append(encode_grasps(T, widths[i], centroid)[0])
    return np.stack(xs), np.stack(codes)


def _reconstruction(torch: Any, out: Any, code: Any) -> Any:
    """Per-sample squared error of codes: position, approach, width, and the closing axis up to its sign."""
    x_err = torch.minimum(((out[:, 3:6] - code[:, 3:6]) ** 2).sum(1), ((out[:, 3:6] + code[:, 3:6]) ** 2).sum(1))
    return ((out[:, :3] - code[:, :3]) ** 2).sum(1) + ((out[:, 6:9] - code[:, 6:9]) ** 2).sum(1) + x_err + (out[:, 9] - code[:, 9]) ** 2


def train(data_dir: str | Path, out: str | Path, epochs: int = 300, batch_size: int = 64, lr: float = 1e-3, seed: int = 0,
          stream: Any = None, beta: float = 0.05) -> dict[str, Any]:
    """Train the sampler; write the weights (``out``) and the metrics (``out`` with ``.json``); return the metrics.

    ``stream``: where the progress goes (None: nowhere).
    """
    import torch

    from bt_grasp.grasping.train_evaluator import load_trials
    from bt_grasp.grasping.vae import LATENT, build_vae, decode_grasps

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    clouds, poses, widths = successful_grasps(load_trials(data_dir))
    if len(clouds) < 20:
        raise ValueError(f"'{data_dir}' holds {len(clouds)} successful trials: too few to learn from")
    n_val = max(int(round(0.1 * len(clouds))), 1)
    train_index = np.arange(len(clouds) - n_val)
    net = build_vae()
    optimiser = torch.optim.Adam(net.parameters(), lr=lr)
    start = time.perf_counter()
    history = []
    with Progress(epochs, "train sampler", "epoch", stream) as progress:
        for epoch in range(epochs):
            net.train()
            order = rng.permutation(train_index)
            losses = []
            for i in range(0, len(order), batch_size):
                x, code = (torch.from_numpy(a) for a in _batch(clouds, poses, widths, order[i:i + batch_size], rng, augment=True))
                mu, logvar = net.encode(x, code)
                z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
                recon = _reconstruction(torch, net.decode(x, z), code).mean()
                kl = (-0.5 * (1 + logvar - mu**2 - logvar.exp()).sum(1)).mean()
                loss = recon + beta * kl
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                losses.append((float(recon.detach()), float(kl.detach())))
            recon_mean, kl_mean = np.mean(losses, axis=0)
            history.append({"epoch": epoch + 1, "reconstruction": float(recon_mean), "kl": float(kl_mean)})
            progress.update(figures=f"reconstruction {recon_mean:.4f}, KL {kl_mean:.3f}")
    seconds = time.perf_counter() - start
    net.eval()
    held = np.arange(len(clouds) - n_val, len(clouds))
    eval_rng = np.random.default_rng(seed + 1)
    x, code = _batch(clouds, poses, widths, held, eval_rng, augment=False)
    with torch.inference_mode():
        mu, _ = net.encode(torch.from_numpy(x), torch.from_numpy(code))
        rebuilt = net.decode(torch.from_numpy(x), mu).numpy()
        samples = net.decode(torch.from_numpy(np.repeat(x, 64, axis=0)),  # each cloud 64 times, with its own latents
                             torch.from_numpy(eval_rng.standard_normal((64 * len(held), LATENT)).astype(np.float32))).numpy()
    position_error, approach_error, nearest, nearest_angle = [], [], [], []
    for k, i in enumerate(held):
        centroid = clouds[i].mean(axis=0)
        T_true = poses[i]
        T_rebuilt, _ = decode_grasps(rebuilt[k:k + 1], centroid)
        position_error.append(np.linalg.norm(T_rebuilt[0, :3, 3] - T_true[:3, 3]))
        approach_error.append(np.degrees(np.arccos(np.clip(T_rebuilt[0, :3, 2] @ T_true[:3, 2], -1.0, 1.0))))
        T_samples, _ = decode_grasps(samples[64 * k:64 * (k + 1)], centroid)
        d = np.linalg.norm(T_samples[:, :3, 3] - T_true[:3, 3], axis=1)
        j = int(np.argmin(d))
        nearest.append(d[j])
        nearest_angle.append(np.degrees(np.arccos(np.clip(T_samples[j, :3, 2] @ T_true[:3, 2], -1.0, 1.0))))
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_weights({"model": net.state_dict()}, out)
    metrics = {
        "successful_trials": len(clouds), "held_out": n_val, "epochs": epochs, "seed": seed, "beta": beta,
        "parameters": int(sum(t.numel() for t in net.parameters())), "train_seconds": round(seconds, 1),
        "reconstruction_position_mm": round(float(np.median(position_error)) * 1000, 1),
        "reconstruction_approach_deg": round(float(np.median(approach_error)), 1),
        "nearest_of_64_samples_mm": round(float(np.median(nearest)) * 1000, 1),
        "nearest_of_64_samples_approach_deg": round(float(np.median(nearest_angle)), 1),
        "history": history,
    }
    write_text(out.with_suffix(".json"), json.dumps(metrics, indent=2))
    return metrics
