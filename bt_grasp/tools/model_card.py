"""Model cards: the data, the command, the time and the metrics of a trained weights file, beside it.

A card is markdown beside the weights, named after them (``detector.pt`` -> ``detector.pt.md``), that opens with a YAML
front matter holding the same facts for programs: ``weights``, ``data``
(the data set folders and their settings), ``command``, ``time`` (training
seconds on this machine's CPU) and ``metrics`` (held-out).
"""

from __future__ import annotations

import json
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bt_grasp.files import write_text


def card_path(weights: str | Path) -> Path:
    """Where the card of a weights file lies: beside it, its name with ``.md`` added."""
    weights = Path(weights)
    return weights.with_name(weights.name + ".md")


def front_matter(weights: str | Path, data: Sequence[dict[str, Any]], command: str, seconds: Any, metrics: dict[str, Any]) -> str:
    """The card's YAML front matter (between ``---`` lines): weights, data, command, time and the scalar metrics."""
    import yaml

    fields = {"weights": Path(weights).name, "data": list(data), "command": command, "time": {"train_seconds": seconds, "machine": "CPU, 2 cores"},
              "metrics": {k: v for k, v in metrics.items() if isinstance(v, (int, float, str)) and not isinstance(v, bool)}}
    return "---\n" + yaml.safe_dump(fields, sort_keys=False, width=200) + "---\n"


def write_model_card(weights: str | Path, title: str, data_dir: str | Path | Sequence[str | Path], metrics: dict[str, Any],
                     notes: str = "") -> Path:
    """Write ``<weights>.md`` (``detector.pt`` -> ``detector.pt.md``) from the data sets' ``meta.json``, the command line, and the metrics; its path."""
    weights = Path(weights)
    folders = [Path(data_dir)] if isinstance(data_dir, (str, Path)) else [Path(d) for d in data_dir]
    data, sources = [], []
    for folder in folders:
        meta_file = folder / "meta.json"
        meta = json.loads(meta_file.read_text()) if meta_file.is_file() else {}
        sources.append({"folder": str(folder), "settings": meta})
        data.append(f"Generated in the simulated cell by `bt-grasp dataset` with: `{json.dumps(meta)}`." if meta else f"From `{folder}`.")
    command = "bt-grasp " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if Path(sys.argv[0]).name == "bt-grasp" else "(called from Python)"
    shown = {k: v for k, v in metrics.items() if k not in ("history", "per_class", "by_data_set")}
    lines = [
        front_matter(weights, sources, command, metrics.get("train_seconds"), metrics) + f"# {title}", "",
        f"Model card of `{weights.name}`: the data it was trained on, the command that trained it, the training time and the "
        "held-out metrics.", "",
        f"Weights: `{weights.name}` ({weights.stat().st_size / 1024:.0f} KiB), loaded with `torch.load(..., weights_only=True)`.", "",
        "## Data", "",
        *data, "",
        "## Command", "", f"    {command}", "",
        "## Time", "",
        f"Training: {metrics.get('train_seconds', '?')} s on this machine's CPU (2 cores), seed {metrics.get('seed', '?')}.", "",
        "## Metrics (held-out split)", "", "| metric | value |", "|---|---|",
    ]
    lines += [f"| {k} | {v} |" for k, v in shown.items()]
    if "per_class" in metrics:
        lines += ["", "| class | AP@0.5 | AP@0.5:0.95 |", "|---|---|---|"]
        lines += [f"| {c} | {v['ap50']} | {v['ap50_95']} |" for c, v in metrics["per_class"].items()]
    if len(metrics.get("by_data_set", {})) > 1:
        lines += ["", "| held-out images of | mAP@0.5 | mAP@0.5:0.95 |", "|---|---|---|"]
        lines += [f"| `{d}` | {v['map50']} | {v['map50_95']} |" for d, v in metrics["by_data_set"].items()]
    if notes:
        lines += ["", "## Notes", "", notes]
    card = card_path(weights)
    write_text(card, "\n".join(lines) + "\n")
    return card
