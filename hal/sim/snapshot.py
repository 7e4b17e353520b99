"""``bt-grasp sim snapshot``: what the robot sees, written to files a person can open."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hal.interfaces import RGBDFrame


def colourise_depth(depth: np.ndarray, near: float | None = None, far: float | None = None) -> np.ndarray:
    """(H, W, 3) uint8 false-colour image of a depth image: near is red, far is blue, invalid (0) is black."""
    valid = depth > 0
    if not valid.any():
        return np.zeros(depth.shape + (3,), dtype=np.uint8)
    near = float(np.percentile(depth[valid], 1)) if near is None else near
    far = float(np.percentile(depth[valid], 99)) if far is None else far
    t = np.clip((depth - near) / max(far - near, 1e-6), 0.0, 1.0)
    # blue (far) -> cyan -> green -> yellow -> red (near)
    stops = np.array([[0.9, 0.1, 0.1], [0.95, 0.85, 0.1], [0.2, 0.8, 0.2], [0.1, 0.8, 0.9], [0.15, 0.2, 0.8]])
    x = t * (len(stops) - 1)
    i = np.clip(np.floor(x).astype(int), 0, len(stops) - 2)
    f = (x - i)[..., None]
    rgb = (1 - f) * stops[i] + f * stops[i + 1]
    rgb[~valid] = 0.0
    return (rgb * 255).astype(np.uint8)


def write_snapshot(frame: RGBDFrame, overview: np.ndarray, out: str | Path) -> list[Path]:
    """Write ``rgb.png``, ``depth.png`` (false colour), ``depth.npy`` (metres) and ``overview.png``; their paths."""
    from PIL import Image

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "rgb.png", out / "depth.png", out / "depth.npy", out / "overview.png"]
    Image.fromarray(frame.rgb).save(paths[0])
    Image.fromarray(colourise_depth(frame.depth)).save(paths[1])
    np.save(paths[2], frame.depth)
    Image.fromarray(overview).save(paths[3])
    return paths
