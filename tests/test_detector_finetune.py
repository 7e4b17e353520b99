"""``bt-grasp train detector --init WEIGHTS``: fine-tuning starts from the given weights, records them (path and SHA-256)
in the metrics and the model card with the command that trained them, and refuses weights of other classes or width,
missing or not a detector's, with one line and exit code 2.

The data set is drawn here (no simulator): a few small COCO-like images of two boxes on a table, as ``dataset
detection`` writes them, so that a training takes a fraction of a second.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from PIL import Image

from bt_grasp.detection.train import train
from bt_grasp.tools.cli import main

#: Image size of the drawn data set, pixels (a multiple of the detector's downscale, 4).
HEIGHT, WIDTH = 48, 64


def _data_set(folder: Path, classes: tuple[str, ...] = ("box", "can"), images: int = 4, seed: int = 0) -> Path:
    """A detection data set folder of ``images`` frames: a grey table 0.7 m away and one box of each class, 5 cm high,
    of the class's colour, at random places; annotations, depth (metres) and instance labels as ``dataset detection``
    writes them."""
    rng = np.random.default_rng(seed)
    for sub in ("images", "depth", "labels"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    records, annotations = [], []
    for i in range(images):
        rgb = np.full((HEIGHT, WIDTH, 3), 120, np.uint8)
        depth = np.full((HEIGHT, WIDTH), 0.7, np.float32)
        label = np.zeros((HEIGHT, WIDTH), np.uint8)
        for k in range(len(classes)):
            x0, y0 = int(rng.integers(0, WIDTH // 2 - 12)) + k * WIDTH // 2, int(rng.integers(0, HEIGHT - 16))
            rgb[y0:y0 + 16, x0:x0 + 12] = (200, 40, 40) if k == 0 else (40, 40, 200)
            depth[y0:y0 + 16, x0:x0 + 12] = 0.65
            label[y0:y0 + 16, x0:x0 + 12] = k + 1
            annotations.append({"id": len(annotations) + 1, "image_id": i, "category_id": k + 1, "instance": k + 1,
                                "bbox": [x0, y0, 12, 16], "area": 192, "iscrowd": 0})
        name = f"{i:05d}"
        Image.fromarray(rgb).save(folder / "images" / f"{name}.png")
        np.save(folder / "depth" / f"{name}.npy", depth)
        Image.fromarray(label).save(folder / "labels" / f"{name}.png")
        records.append({"id": i, "file_name": f"images/{name}.png", "depth_file": f"depth/{name}.npy", "label_file": f"labels/{name}.png",
                        "width": WIDTH, "height": HEIGHT})
    categories = [{"id": k + 1, "name": c} for k, c in enumerate(classes)]
    (folder / "annotations.json").write_text(json.dumps({"images": records, "annotations": annotations, "categories": categories}))
    return folder


def _conv_weights(path: Path) -> dict[str, torch.Tensor]:
    """The convolution kernels of a detector file (the tensors the optimiser changes; batch norm's running figures move
    with every forward pass in training, whatever the learning rate)."""
    model = torch.load(path, weights_only=True)["model"]
    return {k: v for k, v in model.items() if k.endswith("weight") and v.ndim == 4}


def test_fine_tuning_starts_from_the_given_weights_and_records_them(tmp_path):
    data = _data_set(tmp_path / "data")
    base = tmp_path / "base.pt"
    train(data, base, epochs=2, batch_size=2, lr=5e-2, seed=1, width=4)
    tuned, fresh = tmp_path / "tuned.pt", tmp_path / "fresh.pt"
    metrics = train(data, tuned, epochs=1, batch_size=2, lr=1e-7, seed=0, width=4, init=base)
    train(data, fresh, epochs=1, batch_size=2, lr=1e-7, seed=0, width=4)
    start, after, scratch = _conv_weights(base), _conv_weights(tuned), _conv_weights(fresh)
    # with a learning rate this small, one epoch leaves the kernels where they started: the base's, not a fresh network's
    assert all(torch.allclose(after[k], start[k], atol=1e-5) for k in start)
    assert not all(torch.allclose(scratch[k], start[k], atol=1e-5) for k in start)
    assert metrics["init"] == str(base) and metrics["init_sha256"] == hashlib.sha256(base.read_bytes()).hexdigest()
    assert json.loads(tuned.with_suffix(".json").read_text())["init_sha256"] == metrics["init_sha256"]
    assert "init" not in json.loads(fresh.with_suffix(".json").read_text())


def test_the_fine_tuned_card_names_the_start_and_the_command_that_trained_it(tmp_path, capsys, monkeypatch):
    data = _data_set(tmp_path / "data")
    base, tuned = tmp_path / "base.pt", tmp_path / "tuned.pt"

    def bt_grasp(*args: str) -> int:
        monkeypatch.setattr("sys.argv", ["bt-grasp", *args])  # the card writer records the command line of a run of bt-grasp
        return main(list(args))

    assert bt_grasp("train", "detector", "--data", str(data), "--out", str(base), "--epochs", "1", "--batch-size", "2", "--width", "4") == 0
    assert bt_grasp("train", "detector", "--data", str(data), "--out", str(tuned), "--epochs", "1", "--batch-size", "2", "--width", "4",
                    "--init", str(base), "--lr", "5e-4") == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    card = (tmp_path / "tuned.pt.md").read_text()
    sha = hashlib.sha256(base.read_bytes()).hexdigest()
    front = yaml.safe_load(card.split("---\n")[1])
    assert printed["init_sha256"] == sha and front["metrics"]["init_sha256"] == sha and front["metrics"]["init"] == str(base)
    base_command = f"bt-grasp train detector --data {data} --out {base} --epochs 1 --batch-size 2 --width 4"
    assert f"Fine-tuned from `{base}` (SHA-256 `{sha}`" in card and f"trained by `{base_command}`" in card
    # weights without a card: the card says so
    (tmp_path / "base.pt.md").unlink()
    assert bt_grasp("train", "detector", "--data", str(data), "--out", str(tuned), "--epochs", "1", "--batch-size", "2", "--width", "4",
                    "--init", str(base)) == 0
    assert "no card beside them" in (tmp_path / "tuned.pt.md").read_text()


@pytest.mark.parametrize("case", ["classes", "width", "missing", "text", "not-a-detector", "same-as-out", "with-evaluate"])
def test_weights_that_cannot_start_the_training_are_one_line_and_exit_code_2(case, tmp_path, capsys):
    data = _data_set(tmp_path / "data", images=2)
    base = tmp_path / "base.pt"
    train(data, base, epochs=1, batch_size=2, seed=0, width=4)
    out = tmp_path / "tuned.pt"
    args = ["train", "detector", "--data", str(data), "--out", str(out), "--epochs", "1", "--width", "4", "--init", str(base)]
    if case == "classes":
        args[3] = str(_data_set(tmp_path / "other", classes=("box", "jar"), images=2))
        expected = f"detector weights '{base}': classes ['box', 'can'], the data set '{args[3]}' has ['box', 'jar']"
    elif case == "width":
        args[args.index("--width") + 1] = "6"
        expected = f"detector weights '{base}': width 4, the training's is 6 (give --width 4)"
    elif case == "missing":
        args[-1] = str(tmp_path / "none.pt")
        expected = f"--init '{args[-1]}' not found"
    elif case == "text":
        (tmp_path / "notes.pt").write_text("weights to come\n")
        args[-1] = str(tmp_path / "notes.pt")
        expected = f"detector weights '{args[-1]}': expected a PyTorch file written by 'bt-grasp train detector', found text"
    elif case == "not-a-detector":
        torch.save({"model": {"w": torch.zeros(2)}}, tmp_path / "other.pt")
        args[-1] = str(tmp_path / "other.pt")
        expected = f"detector weights '{args[-1]}': expected a detector file written by 'bt-grasp train detector'"
    elif case == "same-as-out":
        args[args.index("--out") + 1] = str(base)
        expected = f"--out '{base}' is one of the command's input files"
    else:
        args += ["--evaluate", str(base)]
        expected = "--init starts a training from weights; --evaluate trains nothing"
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and expected in err, err
    assert not out.exists()
