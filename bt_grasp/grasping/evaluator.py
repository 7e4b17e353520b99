"""The learned 6-DoF grasp evaluator: a small PointNet that scores a grasp from the object's points seen in the gripper's frame.

In the spirit of 6-DOF GraspNet's evaluator: the input is the object's cloud
transformed into the grasp frame (origin at the TCP, z approach, x closing;
see :mod:`bt_grasp.grasping.grasp_set`), cropped to the points within
:data:`CROP_RADIUS` of the TCP, :data:`POINTS` of them drawn, with the
grasp's width as a second input; the output is the probability that the
grasp lifts the object and holds it through a shake.  Trained by ``bt-grasp
train evaluator`` on ``bt-grasp dataset grasp-trials``.  torch is imported
only by the network's functions.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bt_grasp.geometry import check_points, check_poses
from bt_grasp.grasping.grasp_set import GraspSet

#: Points the network sees per grasp.
POINTS = 256
#: Points farther than this from the TCP are left out, metres (the 2F-140's reach around its TCP).
CROP_RADIUS = 0.12


def grasp_frame_points(points_base: np.ndarray, T_base_grasp: np.ndarray, rng: np.random.Generator, n_points: int = POINTS,
                       radius: float = CROP_RADIUS) -> np.ndarray:
    """(N, n_points, 3) float32: for each grasp, the object's points in its grasp frame, within ``radius`` of the TCP,
    ``n_points`` drawn (with repetition when fewer lie there; all zeros when none does).

    Raises:
        ValueError: malformed points or poses.
    """
    points_base = check_points(points_base, "points_base")
    T = check_poses(T_base_grasp, "T_base_grasp").reshape(-1, 4, 4)
    out = np.zeros((len(T), n_points, 3), dtype=np.float32)
    for i, pose in enumerate(T):
        local = (points_base - pose[:3, 3]) @ pose[:3, :3]
        near = local[np.einsum("ij,ij->i", local, local) <= radius * radius]
        if len(near):
            out[i] = near[rng.choice(len(near), size=n_points, replace=len(near) < n_points)]
    return out


def build_evaluator() -> Any:
    """The network: per-point MLP 3-64-128-256, max-pooled, with the width, then 256-128-1 (a logit)."""
    import torch
    from torch import nn

    class GraspEvaluator(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.points = nn.Sequential(nn.Conv1d(3, 64, 1), nn.ReLU(), nn.Conv1d(64, 128, 1), nn.ReLU(), nn.Conv1d(128, 256, 1))
            self.head = nn.Sequential(nn.Linear(257, 128), nn.ReLU(), nn.Linear(128, 1))

        def forward(self, points: torch.Tensor, widths: torch.Tensor) -> torch.Tensor:
            """points (B, P, 3) grasp frame, metres; widths (B,) metres -> (B,) logits."""
            features = self.points((points * 10.0).transpose(1, 2)).max(dim=2).values  # decimetres: inputs near 1
            return self.head(torch.cat([features, widths[:, None] * 10.0], dim=1))[:, 0]

    return GraspEvaluator()


class GraspEvaluatorModel:
    """A trained evaluator: :meth:`score` gives each grasp's success probability.

    Args:
        weights: a file written by ``bt-grasp train evaluator``.

    Raises:
        FileNotFoundError: no such file (with the command that makes one).
        ValueError: the file is not an evaluator's.
    """

    def __init__(self, weights: str | Path):
        import torch

        from bt_grasp.weights import load_into

        self.net = load_into(build_evaluator(), weights, "grasp evaluator", "evaluator")
        self._torch = torch

    def score(self, points_base: np.ndarray, T_base_grasp: np.ndarray, widths: np.ndarray, seed: int = 0) -> np.ndarray:
        """(N,) success probabilities of the grasps on the object's cloud (base frame)."""
        torch = self._torch
        x = grasp_frame_points(points_base, T_base_grasp, np.random.default_rng(seed))
        with torch.inference_mode():
            logits = self.net(torch.from_numpy(x), torch.as_tensor(np.asarray(widths, dtype=np.float32)))
        return torch.sigmoid(logits).numpy().astype(np.float64)

    def evaluate(self, grasps: GraspSet, points_base: np.ndarray, top_k: int = 400, refine_steps: int = 3, refine_top: int = 30) -> GraspSet:
        """The ``top_k`` best grasps of a set (by their present score) scored by the evaluator, the ``refine_top`` best of
        those refined by ``refine_steps`` gradient steps, best first; the others are recorded as rejected."""
        from dataclasses import replace

        grasps = grasps.keep(np.arange(len(grasps)) < top_k, "generate", f"beyond the best {top_k} evaluated")
        scored = replace(grasps, scores=self.score(points_base, grasps.poses, grasps.widths), source=f"{grasps.source}+evaluator")
        scored = scored.sorted_by(-scored.scores)
        k = min(refine_top, len(scored))
        if refine_steps and k:
            poses, scores = scored.poses.copy(), scored.scores.copy()
            poses[:k], scores[:k] = self.refine(points_base, poses[:k], scored.widths[:k], steps=refine_steps)
            scored = replace(scored, poses=poses, scores=scores).sorted_by(-scores)
        return scored

    def refine(self, points_base: np.ndarray, T_base_grasp: np.ndarray, widths: np.ndarray, steps: int = 5, step_m: float = 0.003,
               step_rad: float = 0.05, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Move each grasp uphill on the evaluator's score, as 6-DOF GraspNet's gradient refinement does: ``steps``
        steps of ``step_m`` metres and ``step_rad`` radians along the gradient of the logit with respect to a small
        motion of the grasp in its own frame (the object's points seen from it move the opposite way).  Each grasp
        keeps the best pose it visited; returns the poses (N, 4, 4) and their probabilities (N,).
        """
        torch = self._torch
        T = np.asarray(T_base_grasp, dtype=np.float64).reshape(-1, 4, 4)
        local = torch.from_numpy(grasp_frame_points(points_base, T, np.random.default_rng(seed)))
        w = torch.as_tensor(np.asarray(widths, dtype=np.float32))
        motion = torch.zeros(len(T), 6, requires_grad=True)  # translation (m) and rotation vector (rad), grasp frame
        best_motion = torch.zeros(len(T), 6)
        with torch.no_grad():
            best = torch.sigmoid(self.net(local, w))
        for _ in range(steps):
            moved = _move_points(torch, local, motion)
            logit = self.net(moved, w)
            (grad,) = torch.autograd.grad(logit.sum(), motion)
            with torch.no_grad():
                for part, size in ((slice(0, 3), step_m), (slice(3, 6), step_rad)):
                    g = grad[:, part]
                    motion[:, part] += size * g / g.norm(dim=1, keepdim=True).clamp_min(1e-12)
                p = torch.sigmoid(self.net(_move_points(torch, local, motion), w))
                better = p > best
                best = torch.where(better, p, best)
                best_motion[better] = motion[better]
        return T @ _motion_matrices(best_motion.numpy().astype(np.float64)), best.numpy().astype(np.float64)


def _rotation(torch: Any, rotvec: Any) -> Any:
    """(N, 3, 3) rotations from (N, 3) rotation vectors (Rodrigues), differentiable."""
    angle = rotvec.norm(dim=1, keepdim=True).clamp_min(1e-12)
    k = rotvec / angle
    K = torch.zeros(len(rotvec), 3, 3, dtype=rotvec.dtype)
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K = K - K.transpose(1, 2)
    a = angle[:, :, None]
    return torch.eye(3, dtype=rotvec.dtype)[None] + torch.sin(a) * K + (1 - torch.cos(a)) * K @ K


def _move_points(torch: Any, local: Any, motion: Any) -> Any:
    """The points as seen from grasps moved by ``motion`` (N, 6) in their own frames: R^T (p - t)."""
    return (local - motion[:, None, :3]) @ _rotation(torch, motion[:, 3:])


def _motion_matrices(motion: np.ndarray) -> np.ndarray:
    """(N, 4, 4) poses of the motions (N, 6) of :meth:`GraspEvaluatorModel.refine`, in the grasps' frames."""
    import torch

    out = np.tile(np.eye(4), (len(motion), 1, 1))
    out[:, :3, :3] = _rotation(torch, torch.from_numpy(motion[:, 3:])).numpy()
    out[:, :3, 3] = motion[:, :3]
    return out
