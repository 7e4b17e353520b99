"""Reading and writing the weights that ``bt-grasp train`` writes: one place for the checks and their messages.

Files are read with ``torch.load(..., weights_only=True)`` (tensors and plain
containers only, never code), on the CPU, and written whole or not at all
(:func:`save_weights`: an interrupted training leaves the previous file, or none).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def read_weights(path: str | Path, what: str, network: str) -> Any:
    """What ``bt-grasp train NETWORK`` saved in ``path``.

    Args:
        path: the file.
        what: the network in words, for the messages ("grasp evaluator").
        network: the ``bt-grasp train`` subcommand that makes such a file.

    Raises:
        FileNotFoundError: no such file (with the command that makes one).
    """
    import torch

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} weights '{path}' not found: train them with 'bt-grasp train {network} --data DIR --out {path}'")
    return torch.load(path, map_location="cpu", weights_only=True)


def save_weights(state: Any, path: str | Path) -> Path:
    """``torch.save(state, path)`` through a temporary file renamed over ``path`` (its folder made if needed); the path."""
    import torch

    from bt_grasp.files import replacing

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as temporary:
        torch.save(state, temporary)
    return path


def load_into(model: Any, path: str | Path, what: str, network: str) -> Any:
    """``model`` (a torch module) with the state of ``path`` loaded (a ``{"model": state}`` file or a bare state), in eval mode.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file does not hold this network's state.
    """
    state = read_weights(path, what, network)
    try:
        model.load_state_dict(state["model"] if isinstance(state, dict) and "model" in state else state)
    except (RuntimeError, KeyError, TypeError) as exc:
        raise ValueError(f"'{path}' is not a {what} file: {exc}") from None
    return model.eval()
