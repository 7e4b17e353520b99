"""Reading and writing the weights that ``bt-grasp train`` writes: one place for the checks and their messages.

Files are read with ``torch.load(..., weights_only=True)`` (tensors and plain
containers only, never code), on the CPU, and written whole or not at all
(:func:`save_weights`: an interrupted training leaves the previous file, or none).

A file that cannot be one of the networks is a :class:`WeightsError` that says
what was expected and what was found: no file, a folder, an empty file, text,
a zip or pickle that is not PyTorch's, a pickle holding Python objects (refused
as it is: such a file is never loaded unsafely), or the state of another
network.  :func:`check_weights` runs the whole check once per file's content,
so the tree loader reports a bad file at the line that names it, before
anything is set up.

Paths: a relative weights path written in a tree file is relative to that
file's folder (as its subtrees are); a behaviour's default (``weights/ggcnn.pt``)
is relative to the folder of the shipped data (:data:`bt_grasp.shipped.ROOT`,
which holds ``weights/``, in a checkout and in an installed wheel alike); one
given on the command line (``--param``) to the working folder.
"""

from __future__ import annotations

import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: The largest weights file read, bytes.
MAX_WEIGHTS_BYTES = 512 << 20


class WeightsError(ValueError):
    """A weights file that cannot be the network asked for: the message says what was expected and what was found."""


#: The networks a weights file may hold: name -> (the network in words, the ``bt-grasp train`` subcommand).
NETWORKS: dict[str, tuple[str, str]] = {
    "ggcnn": ("GG-CNN", "ggcnn"),
    "detector": ("detector", "detector"),
    "evaluator": ("grasp evaluator", "evaluator"),
    "sampler": ("grasp sampler", "sampler"),
}


def _builder(network: str, state: Any) -> Callable[[], Any]:
    """The module whose state a ``network`` file holds (the detector's depends on the file's classes and width)."""
    if network == "ggcnn":
        from bt_grasp.grasping.ggcnn import GGCNN

        return GGCNN
    if network == "evaluator":
        from bt_grasp.grasping.evaluator import build_evaluator

        return build_evaluator
    if network == "sampler":
        from bt_grasp.grasping.vae import build_vae

        return build_vae
    if network == "detector":
        from bt_grasp.detection.detector import build_network

        return lambda: build_network(len(state["classes"]), int(state["width"]))
    raise KeyError(network)


def _found(path: Path, head: bytes) -> str:
    """What a file that is not a PyTorch file looks like, in a few words."""
    if not head:
        return "an empty file"
    if head.startswith(b"PK\x03\x04"):
        try:
            with zipfile.ZipFile(path) as z:
                names = z.namelist()
        except (zipfile.BadZipFile, OSError):
            return "a damaged zip archive"
        if not any(n.endswith("data.pkl") for n in names):
            return f"a zip archive of {len(names)} file(s) without PyTorch's data.pkl"
        return "a damaged PyTorch archive"
    if head[:1] == b"\x80":
        return "a damaged pickle"
    try:
        text = head.decode("utf-8")
        if any(ord(c) < 32 and c not in "\t\r\n" for c in text):
            raise UnicodeDecodeError("utf-8", head, 0, 1, "a control character")
    except UnicodeDecodeError:
        return f"{len(head)}+ bytes of binary data that are neither a zip archive nor a pickle"
    first = text.strip().splitlines()[0][:40] if text.strip() else ""
    return f"text ({first!r}...)" if first else "blank text"


def _describe(value: Any) -> str:
    if isinstance(value, dict):
        keys = [str(k) for k in list(value)[:4]]
        return f"a mapping of {len(value)} key(s) ({', '.join(keys)}{', ...' if len(value) > 4 else ''})"
    return f"a {type(value).__name__}"


def read_weights(path: str | Path, what: str, network: str) -> Any:
    """What ``bt-grasp train NETWORK`` saved in ``path``, read safely.

    Args:
        path: the file.
        what: the network in words, for the messages ("grasp evaluator").
        network: the ``bt-grasp train`` subcommand that makes such a file.

    Raises:
        FileNotFoundError: no such file (with the command that makes one).
        WeightsError: a folder, a device, too large, or not a PyTorch file of tensors (what was found, said).
    """
    import pickle

    import torch

    path = Path(path)
    expected = f"{what} weights '{path}'"
    if path.is_dir():
        raise WeightsError(f"{expected}: a folder, not a weights file")
    if not path.exists():
        raise FileNotFoundError(f"{expected} not found: train them with 'bt-grasp train {network} --data DIR --out {path}'")
    if not path.is_file():
        raise WeightsError(f"{expected}: not a regular file (a device or a pipe?)")
    size = path.stat().st_size
    if size > MAX_WEIGHTS_BYTES:
        raise WeightsError(f"{expected}: {size:,} bytes, more than the {MAX_WEIGHTS_BYTES:,} a weights file may have")
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except OSError as exc:
        raise WeightsError(f"{expected}: cannot be read ({exc.strerror or exc})") from None
    if not (head.startswith(b"PK\x03\x04") or head[:1] == b"\x80"):
        raise WeightsError(f"{expected}: expected a PyTorch file written by 'bt-grasp train {network}', found {_found(path, head)}")
    import warnings

    try:
        with warnings.catch_warnings():  # torch's remarks on a file's pickle protocol are no help to the user
            warnings.simplefilter("ignore")
            return torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        text = str(exc)
        if "Weights only load failed" in text or "Unsupported global" in text or "GLOBAL" in text:
            raise WeightsError(f"{expected}: expected tensors written by 'bt-grasp train {network}', found a pickle that holds Python "
                               "objects (it could run code when loaded): refused; bt-grasp never loads a weights file unsafely") from None
        raise WeightsError(f"{expected}: expected a PyTorch file written by 'bt-grasp train {network}', found {_found(path, head)}") from None
    except Exception:  # noqa: BLE001  (torch raises EOFError, RuntimeError, ... for a damaged file: its text helps no one)
        raise WeightsError(f"{expected}: expected a PyTorch file written by 'bt-grasp train {network}', found {_found(path, head)}") from None


def save_weights(state: Any, path: str | Path) -> Path:
    """``torch.save(state, path)`` through a temporary file renamed over ``path`` (its folder made if needed); the path."""
    import torch

    from bt_grasp.files import replacing

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as temporary:
        torch.save(state, temporary)
    return path


def state_of(state: Any, model: Any, path: str | Path, what: str, network: str) -> Any:
    """The state dict in what a file held, checked against ``model``'s (every key, every shape).

    Raises:
        WeightsError: not a state dict, or the state of another network (what was expected and what was found).
    """
    import torch

    expected = f"{what} weights '{path}'"
    inner = state["model"] if isinstance(state, dict) and "model" in state else state
    if not isinstance(inner, dict) or not inner or not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in inner.items()):
        raise WeightsError(f"{expected}: expected the {what}'s state (a mapping of names to tensors, written by 'bt-grasp train {network}'), "
                           f"found {_describe(inner)}")
    own = model.state_dict()
    missing = [k for k in own if k not in inner]
    unexpected = [k for k in inner if k not in own]
    shapes = [k for k in own if k in inner and tuple(inner[k].shape) != tuple(own[k].shape)]
    if missing or unexpected or shapes:
        parts = []
        if missing:
            parts.append(f"{len(missing)} of its {len(own)} tensors missing (such as '{missing[0]}')")
        if unexpected:
            parts.append(f"{len(unexpected)} tensors it does not have (such as '{unexpected[0]}')")
        if shapes:
            k = shapes[0]
            parts.append(f"{len(shapes)} of another shape (such as '{k}': {tuple(inner[k].shape)} where it has {tuple(own[k].shape)})")
        raise WeightsError(f"{expected}: expected the state of a {what} ({len(own)} tensors, written by 'bt-grasp train {network}'), "
                           f"found that of another network: {'; '.join(parts)}")
    return inner


def load_into(model: Any, path: str | Path, what: str, network: str) -> Any:
    """``model`` (a torch module) with the state of ``path`` loaded (a ``{"model": state}`` file or a bare state), in eval mode.

    Raises:
        FileNotFoundError: no such file.
        WeightsError: the file does not hold this network's state (what was expected and what was found).
    """
    state = state_of(read_weights(path, what, network), model, path, what, network)
    model.load_state_dict(state)
    return model.eval()


def read_detector(path: str | Path) -> Any:
    """The contents of a detector file (``model``, ``classes``, ``width``), checked.

    Raises:
        FileNotFoundError: no such file.
        WeightsError: not a detector file.
    """
    state = read_weights(path, "detector", "detector")
    expected = f"detector weights '{path}'"
    if not isinstance(state, dict) or not {"classes", "model", "width"} <= state.keys():
        raise WeightsError(f"{expected}: expected a detector file written by 'bt-grasp train detector' (model, classes, width), found "
                           f"{_describe(state)}")
    classes, width = state["classes"], state["width"]
    if not isinstance(classes, (list, tuple)) or not classes or not all(isinstance(c, str) and c for c in classes) \
            or not isinstance(width, int) or isinstance(width, bool) or not 1 <= width <= 1024:
        raise WeightsError(f"{expected}: expected a list of class names and a width from 1 to 1024, found classes {classes!r:.60} and width "
                           f"{width!r:.20}")
    return state


_CHECKED: dict[tuple[str, str, int, int], str] = {}


def check_weights(path: str | Path, network: str) -> str:
    """Why ``path`` cannot be read as the weights of ``network`` (one of :data:`NETWORKS`); ``""`` when it can.

    The whole check (the file read safely, its state against the network's); done once per file and content.
    """
    path = Path(path)
    what, command = NETWORKS[network]
    try:
        info = path.stat()
        key = (str(path.resolve()), network, info.st_mtime_ns, info.st_size)
    except OSError:
        key = None
    if key is not None and key in _CHECKED:
        return _CHECKED[key]
    try:
        if network == "detector":
            state = read_detector(path)
            model = _builder(network, state)()
            state_of(state, model, path, what, command)
        else:
            state_of(read_weights(path, what, command), _builder(network, None)(), path, what, command)
        problem = ""
    except (FileNotFoundError, WeightsError) as exc:
        problem = str(exc)
    if key is not None:
        _CHECKED[key] = problem
    return problem
