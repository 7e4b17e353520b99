"""The learned 6-DoF grasp sampler: a conditional variational autoencoder, in the spirit of 6-DOF GraspNet's.

It learns the distribution of grasps that held in the simulated trials
(``bt-grasp dataset grasp-trials``), conditioned on the object's cloud.  The
cloud is centred on its centroid ``c`` (base frame axes: the object's pose on
the bed and the camera's view are part of what is learned); a grasp is coded
as ten numbers: its TCP relative to ``c`` (decimetres), its closing axis x and
approach axis z (unit vectors in the base frame) and its width (decimetres).

* the encoder, a PointNet of the cloud with the grasp's code, gives the mean
  and log-variance of a 4-dimensional latent;
* the decoder, the same kind of PointNet with a latent, gives a grasp's code;
  its axes are made orthonormal (z first, then x, y = z cross x).

To sample, latents are drawn from the prior N(0, I) and decoded; the
proposals then go through the geometric sampler's own hand test
(:func:`bt_grasp.grasping.sixdof.score_hands`): a hand whose closing region
holds too few points or whose fingers would close on points beyond their
opening is dropped, the others are centred on their points along the closing
axis and get the same contact score as the geometric sampler's grasps.  torch
is imported only by the network's functions.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bt_grasp.geometry import check_points
from bt_grasp.grasping.grasp_set import GraspSet

#: Points of the cloud the networks see.
CLOUD_POINTS = 256
#: Latent dimensions.
LATENT = 4
#: Scale of lengths in the code: decimetres, so that the inputs are near 1.
SCALE = 10.0


def cloud_input(points_base: np.ndarray, rng: np.random.Generator, n_points: int = CLOUD_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """The network's view of a cloud: ``n_points`` of it (drawn, with repetition when fewer), centred and in decimetres
    (n_points, 3) float32, and the centroid (3,) in metres.

    Raises:
        ValueError: malformed or empty points.
    """
    points_base = check_points(points_base, "points_base")
    if len(points_base) == 0:
        raise ValueError("the object's cloud is empty")
    centroid = points_base.mean(axis=0)
    drawn = points_base[rng.choice(len(points_base), size=n_points, replace=len(points_base) < n_points)]
    return ((drawn - centroid) * SCALE).astype(np.float32), centroid


def encode_grasps(T_base_grasp: np.ndarray, widths: np.ndarray, centroid: np.ndarray) -> np.ndarray:
    """(N, 10) codes of grasps: TCP minus the centroid, closing axis, approach axis, width (lengths in decimetres)."""
    T = np.asarray(T_base_grasp, dtype=np.float64).reshape(-1, 4, 4)
    return np.concatenate([(T[:, :3, 3] - centroid) * SCALE, T[:, :3, 0], T[:, :3, 2], np.asarray(widths).reshape(-1, 1) * SCALE],
                          axis=1).astype(np.float32)


def decode_grasps(codes: np.ndarray, centroid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Poses (N, 4, 4) and widths (N,) of codes, the axes made orthonormal (approach first)."""
    codes = np.asarray(codes, dtype=np.float64).reshape(-1, 10)
    z = codes[:, 6:9] / np.linalg.norm(codes[:, 6:9], axis=1, keepdims=True).clip(1e-9)
    x = codes[:, 3:6] - np.einsum("ij,ij->i", codes[:, 3:6], z)[:, None] * z
    x /= np.linalg.norm(x, axis=1, keepdims=True).clip(1e-9)
    T = np.tile(np.eye(4), (len(codes), 1, 1))
    T[:, :3, 0], T[:, :3, 1], T[:, :3, 2] = x, np.cross(z, x), z
    T[:, :3, 3] = codes[:, :3] / SCALE + centroid
    return T, np.clip(codes[:, 9] / SCALE, 0.0, None)


def build_vae() -> Any:
    """The network: a PointNet (3-64-128-128, max-pooled) each for the encoder and the decoder, MLP heads."""
    import torch
    from torch import nn

    def pointnet() -> nn.Module:
        return nn.Sequential(nn.Conv1d(3, 64, 1), nn.ReLU(), nn.Conv1d(64, 128, 1), nn.ReLU(), nn.Conv1d(128, 128, 1))

    class GraspVAE(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.encoder_cloud, self.decoder_cloud = pointnet(), pointnet()
            self.encoder = nn.Sequential(nn.Linear(128 + 10, 128), nn.ReLU(), nn.Linear(128, 2 * LATENT))
            self.decoder = nn.Sequential(nn.Linear(128 + LATENT, 128), nn.ReLU(), nn.Linear(128, 128), nn.ReLU(), nn.Linear(128, 10))

        @staticmethod
        def features(net: nn.Module, cloud: torch.Tensor) -> torch.Tensor:
            return net(cloud.transpose(1, 2)).max(dim=2).values

        def encode(self, cloud: torch.Tensor, code: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            """cloud (B, P, 3), code (B, 10) -> the latent's mean and log-variance, (B, LATENT) each."""
            out = self.encoder(torch.cat([self.features(self.encoder_cloud, cloud), code], dim=1))
            return out[:, :LATENT], out[:, LATENT:]

        def decode(self, cloud: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
            """cloud (B, P, 3) or (1, P, 3) for all, z (B, LATENT) -> codes (B, 10)."""
            features = self.features(self.decoder_cloud, cloud)
            return self.decoder(torch.cat([features.expand(len(z), -1), z], dim=1))

    return GraspVAE()


class GraspVAESampler:
    """A trained sampler: :meth:`sample` proposes grasps for a cloud.

    Args:
        weights: a file written by ``bt-grasp train sampler``.

    Raises:
        FileNotFoundError: no such file (with the command that makes one).
        ValueError: the file is not a sampler's.
    """

    def __init__(self, weights: str | Path):
        import torch

        from bt_grasp.weights import load_into

        self.net = load_into(build_vae(), weights, "grasp sampler", "sampler")
        self._torch = torch

    def propose(self, points_base: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` decoded grasps for the cloud: poses (n, 4, 4) and widths (n,), before the hand test."""
        torch = self._torch
        cloud, centroid = cloud_input(points_base, rng)
        z = rng.standard_normal((n, LATENT)).astype(np.float32)
        with torch.inference_mode():
            codes = self.net.decode(torch.from_numpy(cloud[None]), torch.from_numpy(z)).numpy()
        return decode_grasps(codes, centroid)

    def sample(self, points: np.ndarray, normals: np.ndarray, viewpoint: np.ndarray, n: int, rng: np.random.Generator,
               min_points: int = 15, shallow: float = 0.0) -> GraspSet:
        """Grasps of the cloud (base frame), best score first: ``n`` proposals that pass the geometric hand test; with
        ``shallow`` (metres), each proposal is also tried that far back along its approach and half as far."""
        from bt_grasp.geometry import pose
        from bt_grasp.grasping.sixdof import SamplerParams, score_hands

        T, _ = self.propose(points, n, rng)
        if shallow > 0:
            T = np.concatenate([T, T @ pose(t=(0.0, 0.0, -shallow)), T @ pose(t=(0.0, 0.0, -shallow / 2))])
        grasps = score_hands(points, normals, viewpoint, T, SamplerParams(min_points=min_points), source="vae")
        return grasps.sorted_by(-grasps.scores)
