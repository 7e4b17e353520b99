"""GG-CNN (Morrison, Corke and Leitner, 2018): the published architecture, in torch.

Six (de)convolution layers with 9/5/3 kernels and strides 3/2/2, and four
2x2 output convolutions for grasp quality, cos 2 theta, sin 2 theta and
width: 62,420 parameters.  Input: a (B, 1, 300, 300) normalised depth crop
(see :mod:`bt_grasp.grasping.planar`); outputs: four (B, 1, 300, 300) maps.
torch is imported only here and by the training code.
"""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

#: The number of parameters of the published network.
PUBLISHED_PARAMETERS = 62_420


class GGCNN(nn.Module):
    """The generative grasping CNN."""

    def __init__(self) -> None:
        super().__init__()
        self.encoder = nn.Sequential(
            nn.Conv2d(1, 32, 9, stride=3, padding=3), nn.ReLU(inplace=True),
            nn.Conv2d(32, 16, 5, stride=2, padding=2), nn.ReLU(inplace=True),
            nn.Conv2d(16, 8, 3, stride=2, padding=1), nn.ReLU(inplace=True),
        )
        self.decoder = nn.Sequential(
            nn.ConvTranspose2d(8, 8, 3, stride=2, padding=1, output_padding=1), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(8, 16, 5, stride=2, padding=2, output_padding=1), nn.ReLU(inplace=True),
            nn.ConvTranspose2d(16, 32, 9, stride=3, padding=3, output_padding=1), nn.ReLU(inplace=True),
        )
        self.quality = nn.Conv2d(32, 1, 2)
        self.cos2 = nn.Conv2d(32, 1, 2)
        self.sin2 = nn.Conv2d(32, 1, 2)
        self.width = nn.Conv2d(32, 1, 2)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        if x.ndim != 4 or x.shape[1] != 1:
            raise ValueError(f"GG-CNN takes (B, 1, H, W) depth, got {tuple(x.shape)}")
        h = self.decoder(self.encoder(x))
        return self.quality(h), self.cos2(h), self.sin2(h), self.width(h)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def load_ggcnn(path: str | Path) -> GGCNN:
    """GG-CNN weights from a file written by ``bt-grasp train ggcnn`` (loaded with ``weights_only``).

    Raises:
        FileNotFoundError: no such file (with the command that makes one).
        ValueError: the file is not a GG-CNN state dict.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"GG-CNN weights '{path}' not found: train them with 'bt-grasp train ggcnn --data DIR --out {path}'")
    state = torch.load(path, map_location="cpu", weights_only=True)
    model = GGCNN()
    try:
        model.load_state_dict(state["model"] if isinstance(state, dict) and "model" in state else state)
    except (RuntimeError, KeyError, TypeError) as exc:
        raise ValueError(f"'{path}' is not a GG-CNN state dict: {exc}") from None
    model.eval()
    return model
