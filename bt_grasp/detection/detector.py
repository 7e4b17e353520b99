"""Instance detection: the detector interface, and a compact RGB-D detector trained here.

A :class:`Detector` returns, for an aligned RGB-D frame, one
:class:`Detection` per object: its class, score, box and mask.  The default,
:class:`SegmentationDetector`, is a small encoder-decoder (about 0.1 M
parameters) that labels every pixel of a quarter-resolution RGB-D image
with a class (or background); instances are the connected regions of each
class, upsampled back to the full image.

Touching objects: two objects of different classes fall in different
regions, so their masks stay apart (VGN's piles and packed sets draw
distinct classes).  Two of one class that touch make one region.  With
``split_jump`` (off by default) the region is cut along the depth image's
edges (:func:`depth_parts`): where one object lies against or on another,
the nearer one's outline is an occluding edge, a step in depth (and a hole
in a stereo sensor's depth), and each part of at least ``min_part`` pixels
that is not walled in by the rest becomes an instance of its own.  It is
off by default because steps inside one object cut it too: on 80 held-out
spread images (``dataset detection --images 80 --seed 8``, objects of one
class never touching) the shipped weights' mAP@0.5 falls from 0.934 to
0.832 (mAP@0.5:0.95 from 0.791 to 0.617) with ``split_jump`` 0.01 m.  Turn
it on for scenes of repeated classes in contact; objects of one class that
meet without a step (two boxes of one height, flush side by side) stay one
region even then: such scenes need another detector through the same
interface (for example torchvision's Mask R-CNN with their own weights).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from scipy import ndimage

#: The detector works at the frame's size divided by this.
DOWNSCALE = 4
#: Channels of the network's first block (the next blocks have 2x and 4x as many).
DEFAULT_WIDTH = 12
#: Depth step between neighbouring pixels, metres, along which a class's region is cut into instances when cutting is
#: asked for (``split_jump``; see the module's description).
SPLIT_JUMP = 0.01
#: Fewest pixels (full image) of a part cut off a region that stands as an instance of its own.
MIN_PART = 1000
#: Least share of a part's outline that borders pixels outside its region for the part to stand as an instance.
MIN_OPEN = 0.3


@dataclass(frozen=True)
class Detection:
    """One detected object.

    Attributes:
        cls: class name.
        score: confidence in [0, 1].
        box: (x0, y0, x1, y1) pixels of the full image, x1 and y1 exclusive.
        mask: (H, W) bool pixels of the object in the full image.
    """

    cls: str
    score: float
    box: tuple[int, int, int, int]
    mask: np.ndarray


class Detector(Protocol):
    """What the pipeline needs of a detector."""

    classes: tuple[str, ...]

    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Detection]:
        """Detections in an aligned frame: rgb (H, W, 3) uint8, depth (H, W) float32 metres (0 invalid)."""
        ...


def network_input(rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
    """(4, H/4, W/4) float32: RGB in [0, 1] and depth relative to its median, each averaged over 4x4 blocks.

    The median is taken over every 4th pixel of every 4th row (a sample of
    the whole image, as good a statistic at a sixteenth of the cost).
    """
    h, w = depth.shape
    hh, ww = h // DOWNSCALE, w // DOWNSCALE
    d = depth[: hh * DOWNSCALE, : ww * DOWNSCALE].astype(np.float32)
    sample = d[::DOWNSCALE, ::DOWNSCALE]
    valid_sample = sample[sample > 0]
    median = float(np.median(valid_sample)) if valid_sample.size else 0.0
    rel = np.where(d > 0, np.clip((median - d) * 10.0, -1.0, 1.0), 0.0).astype(np.float32)  # height above the typical surface, 10 cm = 1
    out = np.empty((4, hh, ww), dtype=np.float32)
    out[:3] = np.moveaxis(_block_sum(rgb[: hh * DOWNSCALE, : ww * DOWNSCALE].astype(np.uint16)), -1, 0) / (255.0 * DOWNSCALE * DOWNSCALE)
    out[3] = _block_sum(rel) / (DOWNSCALE * DOWNSCALE)
    return out


def _block_sum(image: np.ndarray) -> np.ndarray:
    """Sums over DOWNSCALE x DOWNSCALE blocks of an (H, W, ...) image, by adding slices (numpy's reductions over short strided axes are slow)."""
    rows = sum(image[k::DOWNSCALE] for k in range(DOWNSCALE))
    return sum(rows[:, k::DOWNSCALE] for k in range(DOWNSCALE))


def build_network(classes: int, width: int = DEFAULT_WIDTH) -> Any:
    """The encoder-decoder: 4 input channels, ``classes + 1`` output logits (0 is background), ``width`` channels at full resolution.

    Three levels (1, 1/2 and 1/4 of the input's resolution, ``width``, 2x and
    4x as many channels); the decoder adds each encoder level to the
    upsampled features (a U-Net with additive skips).  The full-resolution
    level has one convolution on each side: it holds half of the
    multiply-adds of a two-convolution level: the network runs in 8.1 ms
    against 12.8 ms for the two-convolution, concatenating form (2 threads,
    120x160 input), and trained 30 epochs instead of 16 it reaches the same
    held-out mAP@0.5 (0.906 against 0.907).
    """
    import torch
    from torch import nn

    def conv(a: int, b: int) -> list[nn.Module]:
        return [nn.Conv2d(a, b, 3, padding=1), nn.BatchNorm2d(b), nn.ReLU(inplace=True)]

    class SegNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            w = width
            self.e1 = nn.Sequential(*conv(4, w))
            self.e2 = nn.Sequential(*conv(w, 2 * w), *conv(2 * w, 2 * w))
            self.e3 = nn.Sequential(*conv(2 * w, 4 * w), *conv(4 * w, 4 * w))
            self.pool = nn.MaxPool2d(2)
            self.u2, self.d2 = nn.ConvTranspose2d(4 * w, 2 * w, 2, stride=2), nn.Sequential(*conv(2 * w, 2 * w), *conv(2 * w, 2 * w))
            self.u1, self.d1 = nn.ConvTranspose2d(2 * w, w, 2, stride=2), nn.Sequential(*conv(w, w))
            self.head = nn.Conv2d(w, classes + 1, 1)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            h, w = x.shape[-2:]
            pad_h, pad_w = (-h) % 4, (-w) % 4
            x = nn.functional.pad(x, (0, pad_w, 0, pad_h))
            e1 = self.e1(x)
            e2 = self.e2(self.pool(e1))
            e3 = self.e3(self.pool(e2))
            d2 = self.d2(self.u2(e3) + e2)
            d1 = self.d1(self.u1(d2) + e1)
            return self.head(d1)[..., :h, :w]

    return SegNet()


def fuse_batch_norm(net: Any) -> Any:
    """The network (in eval mode) with every convolution followed by batch norm folded into one convolution (same outputs, fewer passes)."""
    from torch import nn
    from torch.nn.utils.fusion import fuse_conv_bn_eval

    for module in list(net.modules()):
        if isinstance(module, nn.Sequential):
            layers = list(module)
            fused: list[nn.Module] = []
            i = 0
            while i < len(layers):
                if i + 1 < len(layers) and isinstance(layers[i], nn.Conv2d) and isinstance(layers[i + 1], nn.BatchNorm2d):
                    fused.append(fuse_conv_bn_eval(layers[i], layers[i + 1]))
                    i += 2
                else:
                    fused.append(layers[i])
                    i += 1
            for name in list(module._modules):
                del module._modules[name]
            for k, layer in enumerate(fused):
                module.add_module(str(k), layer)
    return net


#: The inference networks built in this process, by weights file (its resolved path, size and modification time).
_NETWORKS: dict[tuple[str, int, int], tuple[tuple[str, ...], Any]] = {}


def inference_network(weights: Path) -> tuple[tuple[str, ...], Any]:
    """The classes and the inference network of a detector weights file: batch norm folded into the convolutions,
    channels-last weights (about a quarter faster on the CPU), scripted and frozen by TorchScript (its outputs equal the
    eager network's to the bit, of any input size; about a quarter faster again at one thread).

    Built once per file and process (a file rewritten since is read again): each tree that detects builds a detector,
    and a bench builds a tree per attempt.  The network is only evaluated, never changed, so its users share it.

    Raises:
        FileNotFoundError, ValueError: as :func:`bt_grasp.weights.read_detector` (no such file, or not a detector's).
    """
    import torch

    from bt_grasp.weights import read_detector, state_of

    stat = weights.stat() if weights.is_file() else None
    key = (str(weights.resolve()), stat.st_size, stat.st_mtime_ns) if stat is not None else None
    if key is not None and key in _NETWORKS:
        return _NETWORKS[key]
    state = read_detector(weights)
    classes = tuple(state["classes"])
    net = build_network(len(classes), int(state["width"]))
    net.load_state_dict(state_of(state, net, weights, "detector", "detector"))
    net = fuse_batch_norm(net.eval()).to(memory_format=torch.channels_last)
    with torch.inference_mode(), warnings.catch_warnings():
        warnings.filterwarnings("ignore", r"`torch\.jit\.\w+` is deprecated", DeprecationWarning)  # torch.compile needs a C++ toolchain
        frozen = torch.jit.freeze(torch.jit.script(net))
    if key is not None:
        _NETWORKS[key] = (classes, frozen)
    return classes, frozen


class SegmentationDetector:
    """The default detector (see the module's description).

    Args:
        weights: a file written by ``bt-grasp train detector`` (classes inside).
        min_area: least area of an instance, full-image pixels.
        min_score: least mean class probability of an instance.
        split_jump: depth step, metres, along which touching objects of one class are cut apart (0, the default: not cut;
            :data:`SPLIT_JUMP` is the step that cuts the objects of this cell).
        min_part: fewest pixels of a part that stands as an instance of its own.
    """

    def __init__(self, weights: str | Path, min_area: int = 150, min_score: float = 0.5, split_jump: float = 0.0,
                 min_part: int = MIN_PART):
        import torch

        self.classes, self.net = inference_network(Path(weights))
        if split_jump < 0 or min_part < 1:
            raise ValueError(f"split_jump is a depth step in metres (0 or more) and min_part a pixel count (1 or more), got {split_jump} and {min_part}")
        self.min_area, self.min_score, self.split_jump, self.min_part = min_area, min_score, split_jump, min_part
        self._torch = torch

    def probabilities(self, rgb: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """(C + 1, H/4, W/4) per-pixel class probabilities (0 is background)."""
        x = self._torch.from_numpy(network_input(rgb, depth)[None]).contiguous(memory_format=self._torch.channels_last)
        with self._torch.inference_mode():
            return self._torch.softmax(self.net(x), dim=1)[0].numpy()

    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Detection]:
        probs = self.probabilities(rgb, depth)
        return instances(probs, self.classes, depth.shape, self.min_area, self.min_score, depth, self.split_jump, self.min_part)


def not_own_gripper(detections: list[Detection], depth: np.ndarray, own_depth: np.ndarray, max_share: float = 0.5) -> list[Detection]:
    """The detections less those of which more than ``max_share`` of the pixels are the robot's own gripper: pixels whose
    depth (metres, 0 invalid) does not go beyond ``own_depth``, where the gripper model ends along each pixel's ray
    (:func:`bt_grasp.collision.own_gripper_depth`; 0 where it is not in view)."""
    kept = []
    for d in detections:
        x0, y0, x1, y1 = d.box  # the gripper's pixels are counted inside the box only: a few thousand, not the whole image
        mask, z, far = d.mask[y0:y1, x0:x1], depth[y0:y1, x0:x1], own_depth[y0:y1, x0:x1]
        if np.count_nonzero(mask & (z > 0) & (z <= far)) <= max_share * np.count_nonzero(mask):
            kept.append(d)
    return kept


def depth_parts(mask: np.ndarray, depth: np.ndarray, jump: float = SPLIT_JUMP, min_part: int = MIN_PART,
                min_open: float = MIN_OPEN) -> list[np.ndarray]:
    """A region's pixels cut along the depth image's edges: one (H, W) bool mask per part, together the whole region.

    ``mask`` (H, W) bool; ``depth`` (H, W) metres, 0 where missing.  A pixel
    is an edge where its depth is missing, or where a 4-neighbour in the
    region is nearer than it by more than ``jump`` metres (the farther side of
    a step: the occluded object's pixels along the occluding one's outline).
    The region less its edges falls into connected parts; those of at least
    ``min_part`` pixels are the candidates, and every other pixel of the region
    (edges, smaller parts) goes to the nearest of them.  A step inside one
    object (a vase's mouth, a stepped housing) walls its deeper side in: a
    candidate of which less than ``min_open`` of the outline borders pixels
    outside the region (the table, other classes, the image's edge) is merged
    into the candidate it borders most, the least open first, whereas
    touching objects each keep most of their outline free.  Fewer than two
    candidates left: the region, whole.
    """
    if jump <= 0:
        return [mask]
    valid = mask & (depth > 0)
    z = np.where(valid, depth, np.nan)  # a neighbour outside the region or without depth is never nearer
    edge = ~valid
    for axis in (0, 1):
        step = np.diff(z, axis=axis)  # z[i + 1] - z[i], NaN beside a pixel without depth (no comparison holds)
        far_second, far_first = step > jump, -step > jump
        if axis == 0:
            edge[1:] |= far_second
            edge[:-1] |= far_first
        else:
            edge[:, 1:] |= far_second
            edge[:, :-1] |= far_first
    parts, n = ndimage.label(mask & ~edge)
    if n < 2:
        return [mask]
    sizes = np.bincount(parts.ravel(), minlength=n + 1)
    big = np.flatnonzero(sizes >= min_part)
    big = big[big > 0]
    if len(big) < 2:
        return [mask]
    keep = np.isin(parts, big)
    nearest = ndimage.distance_transform_edt(~keep, return_distances=False, return_indices=True)
    owner = np.where(mask, parts[nearest[0], nearest[1]], 0)
    owners = list(big)
    while len(owners) >= 2:  # a part mostly walled in by the others is a step inside one object (a vase's mouth): merged
        padded = np.pad(owner, 1)
        shares, rings = [], []
        for b in owners:
            part = padded == b
            ring = ndimage.binary_dilation(part) & ~part
            rings.append(padded[ring])
            shares.append(np.count_nonzero(rings[-1] == 0) / max(len(rings[-1]), 1))
        worst = int(np.argmin(shares))
        if shares[worst] >= min_open:
            break
        beside = rings[worst][rings[worst] != 0]
        into = int(np.bincount(beside).argmax())
        owner[owner == owners[worst]] = into
        owners.pop(worst)
    if len(owners) < 2:
        return [mask]
    return [owner == b for b in owners]


def instances(probs: np.ndarray, classes: tuple[str, ...], shape: tuple[int, int], min_area: int = 150, min_score: float = 0.5,
              depth: np.ndarray | None = None, split_jump: float = 0.0, min_part: int = MIN_PART) -> list[Detection]:
    """Detections from per-pixel class probabilities ((C + 1, H/4, W/4)): the connected regions of each class, each cut
    along the steps of more than ``split_jump`` metres of ``depth`` ((H, W) metres, 0 missing) into touching objects
    (:func:`depth_parts`; not cut without depth or with ``split_jump`` 0), best first.  An instance's score is its class' mean probability over its blocks."""
    labels = probs.argmax(axis=0)
    out: list[Detection] = []
    h, w = shape
    d = DOWNSCALE
    present = np.bincount(labels.ravel(), minlength=len(classes) + 1)
    for k, cls in enumerate(classes, start=1):
        if present[k] * d * d < min_area:
            continue
        regions, _ = ndimage.label(labels == k)
        for r, box in enumerate(ndimage.find_objects(regions), start=1):
            small = regions[box] == r
            if small.sum() * d * d < min_area:
                continue
            top, left = box[0].start * d, box[1].start * d
            (sh, sw) = small.shape
            up = np.broadcast_to(small[:, None, :, None], (sh, d, sw, d)).reshape(sh * d, sw * d)[: h - top, : w - left]
            window = (slice(top, top + up.shape[0]), slice(left, left + up.shape[1]))
            parts = [up] if depth is None or split_jump <= 0 else depth_parts(up, depth[window], split_jump, min_part)
            block_probs = np.broadcast_to(probs[k][box][:, None, :, None], (sh, d, sw, d)).reshape(sh * d, sw * d)[: up.shape[0], : up.shape[1]]
            for part in parts:
                area = int(np.count_nonzero(part))
                if area < min_area:
                    continue
                score = float(block_probs[part].mean())
                if score < min_score:
                    continue
                mask = np.zeros((h, w), dtype=bool)
                mask[window] = part
                rows, cols = np.flatnonzero(part.any(axis=1)), np.flatnonzero(part.any(axis=0))
                x0, y0 = left + int(cols.min()), top + int(rows.min())
                x1, y1 = left + int(cols.max()) + 1, top + int(rows.max()) + 1
                out.append(Detection(cls, score, (x0, y0, x1, y1), mask))
    return sorted(out, key=lambda d: -d.score)
