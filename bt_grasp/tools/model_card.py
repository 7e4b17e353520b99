"""Model cards: the data, the command, the time, the metrics and the training curves of a trained weights file, beside it.

A card is markdown beside the weights, named after them (``detector.pt`` -> ``detector.pt.md``), that opens with a YAML
front matter holding the same facts for programs: ``weights``, ``data``
(the data set folders and their settings), ``command``, ``time`` (training
seconds on this machine's CPU) and ``metrics`` (held-out).

The training's metrics, with its per-epoch ``history``, lie beside the
weights as JSON (``detector.pt`` -> ``detector.json``); the curves drawn from
that history are a PNG named after the weights (``detector.pt.png``), which
the card shows in its "Training curves" section.  ``bt-grasp train curves
WEIGHTS`` draws them again from the JSON (no training) and links them from a
card that lacks them.
"""

from __future__ import annotations

import json
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from bt_grasp.files import replacing, write_text


def card_path(weights: str | Path) -> Path:
    """Where the card of a weights file lies: beside it, its name with ``.md`` added."""
    weights = Path(weights)
    return weights.with_name(weights.name + ".md")


def metrics_path(weights: str | Path) -> Path:
    """Where the training wrote the metrics (with the per-epoch ``history``) of a weights file: its name with ``.json`` for its suffix."""
    return Path(weights).with_suffix(".json")


def curves_path(weights: str | Path) -> Path:
    """Where the training curves of a weights file lie: beside it, its name with ``.png`` added."""
    weights = Path(weights)
    return weights.with_name(weights.name + ".png")


#: The figures a training's history may hold per epoch: (legend, panel).  Losses are per sample, as the training computes them.
CURVES: dict[str, tuple[str, str]] = {
    "loss": ("training loss", "loss"),
    "train_loss": ("training loss", "loss"),
    "val_loss": ("held-out loss", "loss"),
    "reconstruction": ("training reconstruction error", "reconstruction"),
    "kl": ("training KL divergence", "kl"),
    "val_accuracy": ("held-out accuracy", "accuracy"),
}
#: Each panel of the curves: (y axis label with its unit, factor from the history's value to the axis').
PANELS: dict[str, tuple[str, float]] = {
    "loss": ("loss per sample (dimensionless)", 1.0),
    "reconstruction": ("squared code error (lengths in dm)", 1.0),
    "kl": ("KL divergence per sample (nats)", 1.0),
    "accuracy": ("accuracy (% of held-out samples)", 100.0),
}
#: Size of the curves' figure per panel, inches (at 100 dots per inch).
PANEL_SIZE_IN = (4.4, 3.3)


def history_series(history: Sequence[dict[str, Any]], source: str | Path) -> list[str]:
    """The figures of a training's ``history`` (keys of :data:`CURVES`, in its order) that some epoch holds.

    Raises:
        ValueError: no history, an entry without its ``epoch`` number, or a figure with no known curve (naming ``source``).
    """
    if not history:
        raise ValueError(f"'{source}' holds no training history (a per-epoch 'history' list): no curves to draw")
    if not all(isinstance(h, dict) and isinstance(h.get("epoch"), int) for h in history):
        raise ValueError(f"'{source}': every entry of 'history' must be an object with an integer 'epoch'")
    keys = {k for h in history for k in h if k != "epoch"}
    unknown = sorted(keys - set(CURVES))
    if unknown:
        raise ValueError(f"'{source}': no curve is known for the history's {', '.join(unknown)} (known: {', '.join(CURVES)})")
    return [k for k in CURVES if k in keys]


def write_curves(weights: str | Path, history: Sequence[dict[str, Any]], title: str) -> Path:
    """Draw the training curves of ``weights`` from its per-epoch ``history`` into :func:`curves_path` (atomically); its path.

    One panel per kind of figure (losses; a VAE's reconstruction error and KL divergence; accuracy), each
    against the epoch; figures measured only some epochs (GG-CNN's held-out
    loss, every 10th) are marked.  A loss falling by more than ten times is
    drawn on a log scale.

    Raises:
        ValueError: see :func:`history_series`.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import MaxNLocator

    weights = Path(weights)
    series = history_series(history, metrics_path(weights))
    panels = [p for p in PANELS if any(CURVES[k][1] == p for k in series)]
    fig, axes = plt.subplots(1, len(panels), figsize=(PANEL_SIZE_IN[0] * len(panels), PANEL_SIZE_IN[1]), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        ylabel, factor = PANELS[panel]
        values = []
        for key in (k for k in series if CURVES[k][1] == panel):
            points = [(h["epoch"], factor * float(h[key])) for h in history if isinstance(h.get(key), (int, float))]
            epochs, ys = zip(*points)
            sparse = len(points) < len(history) / 2
            ax.plot(epochs, ys, marker="o" if sparse else None, markersize=3, linewidth=1.2, label=CURVES[key][0])
            values += ys
        if panel in ("loss", "reconstruction") and min(values) > 0 and max(values) > 10 * min(values):
            ax.set_yscale("log")
        if panel == "accuracy":
            ax.set_ylim(0, 100)
        ax.xaxis.set_major_locator(MaxNLocator(integer=True))
        ax.set_xlabel("epoch (one pass over the training set)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{title}\ntraining curves of {weights.name}", fontsize=10)
    fig.tight_layout()
    path = curves_path(weights)
    with replacing(path) as temporary:
        fig.savefig(temporary, format="png", dpi=100)
    plt.close(fig)
    return path


#: The heading of the card's section that shows the curves.
CURVES_HEADING = "## Training curves"


def curves_section(weights: str | Path, history: Sequence[dict[str, Any]]) -> list[str]:
    """The card's lines that show the curves of ``weights`` and say how they are drawn again."""
    weights = Path(weights)
    drawn = ", ".join(CURVES[k][0] for k in history_series(history, metrics_path(weights)))
    return [CURVES_HEADING, "", f"![Training curves of {weights.name}]({curves_path(weights).name})", "",
            f"Per epoch, from the history in `{metrics_path(weights).name}`: {drawn}. Drawn again from it (no training) by "
            f"`bt-grasp train curves {weights.as_posix()}`.", ""]


def card_title(card: str | Path) -> str | None:
    """The title of a card (its first ``# `` heading), or None."""
    for line in Path(card).read_text(encoding="utf-8").splitlines():
        if line.startswith("# "):
            return line[2:].strip()
    return None


def link_curves(card: str | Path, section: Sequence[str]) -> None:
    """Put ``section`` (:func:`curves_section`) into a card, in place of its curves section if it has one, else before the
    heading that follows its metrics (at the end when there is none); the rest of the card is kept as it is."""
    card = Path(card)
    lines = card.read_text(encoding="utf-8").splitlines()
    if CURVES_HEADING in lines:
        start = lines.index(CURVES_HEADING)
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
        del lines[start:end]
        at = start
    else:
        metrics = next((i for i, line in enumerate(lines) if line.startswith("## Metrics")), None)
        at = next((i for i in range(metrics + 1, len(lines)) if lines[i].startswith("## ")), len(lines)) if metrics is not None else len(lines)
        if at == len(lines) and lines and lines[-1]:
            lines.append("")
    lines[at:at] = list(section)
    write_text(card, "\n".join(lines).rstrip("\n") + "\n")


def redraw_curves(weights: str | Path) -> Path:
    """Draw the curves of ``weights`` again from the history in its metrics JSON (no training), and show them in its card
    (when it has one) with the card's title; the PNG's path.

    Raises:
        FileNotFoundError: no metrics JSON beside the weights.
        ValueError: the JSON is not a training's metrics with a history (see :func:`history_series`).
    """
    weights = Path(weights)
    source = metrics_path(weights)
    if not source.is_file():
        raise FileNotFoundError(f"'{weights}': no metrics beside it ('{source}', which the training writes)")
    try:
        metrics = json.loads(source.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"'{source}' is not JSON: {exc}") from None
    history = metrics.get("history") if isinstance(metrics, dict) else None
    if not isinstance(history, list):
        raise ValueError(f"'{source}' holds no training history (a per-epoch 'history' list): no curves to draw")
    card = card_path(weights)
    title = (card_title(card) if card.is_file() else None) or weights.name
    path = write_curves(weights, history, title)
    if card.is_file():
        link_curves(card, curves_section(weights, history))
    return path


def front_matter(weights: str | Path, data: Sequence[dict[str, Any]], command: str, seconds: Any, metrics: dict[str, Any]) -> str:
    """The card's YAML front matter (between ``---`` lines): weights, data, command, time and the scalar metrics."""
    import yaml

    fields = {"weights": Path(weights).name, "data": list(data), "command": command, "time": {"train_seconds": seconds, "machine": "CPU, 2 cores"},
              "metrics": {k: v for k, v in metrics.items() if isinstance(v, (int, float, str)) and not isinstance(v, bool)}}
    return "---\n" + yaml.safe_dump(fields, sort_keys=False, width=200) + "---\n"


def write_model_card(weights: str | Path, title: str, data_dir: str | Path | Sequence[str | Path], metrics: dict[str, Any],
                     notes: str = "") -> Path:
    """Write ``<weights>.md`` (``detector.pt`` -> ``detector.pt.md``) from the data sets' ``meta.json``, the command line, and the metrics,
    and the training curves ``<weights>.png`` from the metrics' ``history`` (when it has one); the card's path."""
    weights = Path(weights)
    folders = [Path(data_dir)] if isinstance(data_dir, (str, Path)) else [Path(d) for d in data_dir]
    data, sources = [], []
    for folder in folders:
        meta_file = folder / "meta.json"
        meta = json.loads(meta_file.read_text()) if meta_file.is_file() else {}
        sources.append({"folder": str(folder), "settings": meta})
        data.append(f"Generated in the simulated cell by `bt-grasp dataset` with: `{json.dumps(meta)}`." if meta else f"From `{folder}`.")
    command = "bt-grasp " + " ".join(shlex.quote(a) for a in sys.argv[1:]) if Path(sys.argv[0]).name == "bt-grasp" else "(called from Python)"
    shown = {k: v for k, v in metrics.items() if k not in ("history", "per_class", "by_data_set", "by_occlusion")}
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
    if "by_occlusion" in metrics:
        lines += ["", "Per occlusion level (the share of an object's pixels other objects hide; the objects of other levels "
                  "ignored, as COCO ignores those outside an area range):", "",
                  "| occlusion | objects | mAP@0.5 | mAP@0.5:0.95 |", "|---|---|---|---|"]
        lines += [f"| {level} | {v['objects']} | {v['map50']} | {v['map50_95']} |" for level, v in metrics["by_occlusion"].items()]
    history = metrics.get("history") or []
    if history:
        write_curves(weights, history, title)
        lines += ["", *curves_section(weights, history)[:-1]]
    if notes:
        lines += ["", "## Notes", "", notes]
    card = card_path(weights)
    write_text(card, "\n".join(lines) + "\n")
    return card
