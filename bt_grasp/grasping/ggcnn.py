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


class InferenceGGCNN(nn.Module):
    """A trained GG-CNN rearranged for fast CPU inference: the same four maps, as one (B, 4, H, W) tensor.

    The last transposed convolution (9x9, stride 3), which torch runs slowly
    on the CPU, becomes its exact sub-pixel equivalent: one 3x3 convolution
    with 3 x 3 x 32 output channels and a pixel shuffle (:func:`subpixel_weights`);
    the four 2x2 heads become one convolution with four outputs.  About
    twice as fast; the outputs agree with :class:`GGCNN`'s to float rounding.
    """

    def __init__(self, model: GGCNN) -> None:
        super().__init__()
        self.encoder = model.encoder
        self.decoder = nn.Sequential(*list(model.decoder)[:-2])
        last = model.decoder[-2]
        assert isinstance(last, nn.ConvTranspose2d)
        self.stride, self.output_padding = last.stride[0], last.output_padding[0]
        self.taps = last.kernel_size[0] // self.stride
        weight, bias = subpixel_weights(last)
        self.register_buffer("up_weight", weight)
        self.register_buffer("up_bias", bias)
        heads = (model.quality, model.cos2, model.sin2, model.width)
        self.heads = nn.Conv2d(heads[0].in_channels, len(heads), heads[0].kernel_size)
        with torch.no_grad():
            self.heads.weight.copy_(torch.cat([h.weight for h in heads]))
            self.heads.bias.copy_(torch.cat([h.bias for h in heads]))
        self.eval()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.decoder(self.encoder(x))
        rows, cols = (n * self.stride + self.output_padding for n in h.shape[-2:])  # the transposed convolution's output size
        before = (self.taps - 1) // 2
        after = before + (1 if self.output_padding else 0)
        h = nn.functional.conv2d(nn.functional.pad(h, (before, after, before, after)), self.up_weight, self.up_bias)
        h = nn.functional.pixel_shuffle(torch.relu_(h), self.stride)[..., :rows, :cols]  # the ReLU before the shuffle (a
        return self.heads(h)  # permutation: the same values), in place on the convolution's output: a quarter of the time


def subpixel_weights(deconv: nn.ConvTranspose2d) -> tuple[torch.Tensor, torch.Tensor]:
    """Weights and bias of the convolution that, followed by ``pixel_shuffle(stride)``, equals ``deconv``.

    An output pixel Y = s m + r of a transposed convolution with stride s
    sums the inputs i = m - 1 .. m + 1 (for 3 taps) through kernel rows
    r + s (T - 1 - t), t = 0 .. T - 1: a T x T convolution per phase r.
    Holds for square kernels k = T s with T odd and padding s (T - 1) / 2,
    as in GG-CNN's last layer (k 9, s 3, padding 3).

    Raises:
        ValueError: a transposed convolution of another shape.
    """
    (k, _), (s, _), (p, _) = deconv.kernel_size, deconv.stride, deconv.padding
    taps = k // s
    if k % s or taps % 2 == 0 or p != s * (taps - 1) // 2 or deconv.groups != 1 or deconv.dilation != (1, 1):
        raise ValueError(f"no sub-pixel form for a transposed convolution with kernel {k}, stride {s}, padding {p}")
    w = deconv.weight.detach()  # (in, out, k, k)
    rows = torch.tensor([[r + s * (taps - 1 - t) for t in range(taps)] for r in range(s)])  # (s phases, taps)
    # kernel[o, ry, rx, c, ty, tx] = w[c, o, rows[ry, ty], rows[rx, tx]]
    kernel = w[:, :, rows[:, None, :, None], rows[None, :, None, :]]  # (in, out, s, s, taps, taps)
    kernel = kernel.permute(1, 2, 3, 0, 4, 5).reshape(w.shape[1] * s * s, w.shape[0], taps, taps)
    bias = deconv.bias.detach() if deconv.bias is not None else torch.zeros(w.shape[1])
    return kernel.contiguous(), bias.repeat_interleave(s * s)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def load_ggcnn(path: str | Path) -> GGCNN:
    """GG-CNN weights from a file written by ``bt-grasp train ggcnn`` (loaded with ``weights_only``).

    Raises:
        FileNotFoundError: no such file (with the command that makes one).
        ValueError: the file is not a GG-CNN state dict.
    """
    from bt_grasp.weights import load_into

    return load_into(GGCNN(), path, "GG-CNN", "ggcnn")
