"""Progress of long jobs (bench, data sets, soak, training) and the training curves beside each model card.

The figures are checked, never the timing: lines are written at tenths of the total in these tests (the time-based line
is set out of reach), and a terminal's bar is checked in its last state, which closing always draws."""

from __future__ import annotations

import io
import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from bt_grasp.progress import Progress

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def test_a_log_gets_a_line_at_the_start_each_tenth_and_the_end_with_count_figures_rate_and_time_left():
    log = io.StringIO()
    with Progress(40, "bench", "attempt", log, initial=8, figures="5 successes", interval=math.inf) as progress:
        for i in range(32):
            progress.update(figures=f"{5 + i // 2} successes")
    lines = log.getvalue().splitlines()
    assert lines[0].startswith("bench: 8/40 attempts (20%), ") and lines[0].endswith(", 5 successes")
    counts = [int(re.match(r"bench: (\d+)/40 attempts", line).group(1)) for line in lines]
    assert counts == [8, 12, 16, 20, 24, 28, 32, 36, 40]  # a tenth is 4 attempts
    assert lines[-1].startswith("bench: 40/40 attempts (100%), ") and lines[-1].endswith(", 20 successes")
    for line in lines[1:]:
        assert re.search(r"\d\d:\d\d elapsed, \d\d:\d\d left at +[\d.]+(attempt/s|s/attempt), ", line), line
    assert progress.n == 40 and progress.figures == "20 successes"


def test_a_log_is_not_flooded_by_many_small_updates():
    log = io.StringIO()
    with Progress(5000, "dataset grasps", "image", log, interval=math.inf) as progress:
        for _ in range(5000):
            progress.update(figures="labelled grasps")
    assert len(log.getvalue().splitlines()) == 11  # the start and each tenth
    assert "\r" not in log.getvalue()


def test_a_terminal_gets_one_bar_redrawn_in_place_and_a_clean_line_after_it():
    screen, out = Terminal(), io.StringIO()
    with Progress(10, "soak", "run", screen) as progress:
        for i in range(10):
            progress.note(f"run {i}", out)
            progress.update(figures=f"{i + 1} success, 0 safe failure, 0 unsafe")
    text = screen.getvalue()
    assert text.endswith("\n") and text.count("\n") == 1  # redrawn with carriage returns; one newline when it ends
    last = text.rstrip("\n").split("\r")[-1]
    assert last.startswith("soak: 100%|") and "10/10 [" in last and last.endswith(", 10 success, 0 safe failure, 0 unsafe]")
    assert re.search(r"\[\d\d:\d\d<\d\d:\d\d, +[\d.]+(run/s|s/run), ", last), last
    assert out.getvalue().splitlines() == [f"run {i}" for i in range(10)]


def test_an_interrupt_closes_the_bar_and_leaves_the_line_clean():
    screen, log = Terminal(), io.StringIO()
    for stream in (screen, log):
        with pytest.raises(KeyboardInterrupt):
            with Progress(10, "train ggcnn", "epoch", stream, interval=math.inf) as progress:
                for epoch in range(10):
                    if epoch == 3:
                        raise KeyboardInterrupt
                    progress.update(figures=f"train loss {1 / (epoch + 1):.4f}")
    assert screen.getvalue().endswith("\n") and "3/10 [" in screen.getvalue().split("\r")[-1]
    assert log.getvalue().splitlines()[-1].startswith("train ggcnn: 3/10 epochs (30%)")  # where it stopped
    assert log.getvalue().endswith(", train loss 0.3333\n")


def test_no_stream_shows_nothing_and_bad_counts_are_refused():
    with Progress(3, "bench", "attempt", None) as progress:
        progress.update(figures="1 successes")
        progress.note("a line", out := io.StringIO())
    assert out.getvalue() == "a line\n"
    with pytest.raises(ValueError, match="4 of 3 attempts"):
        Progress(3, "bench", "attempt", None, initial=4)


def test_a_resumed_bench_starts_its_progress_at_what_the_journal_holds(tmp_path):
    from bt_grasp.tools.bench import AttemptResult, BenchSettings, run_bench

    def attempt(spec):
        outcome = "success" if spec.index % 2 == 0 else "grasp_failure"
        return AttemptResult("s", spec.target, spec.index, spec.index, outcome, "none", "", "", 10, 1.0, 1, 0.0, 0.01, 1.0, {"ik": 0.01})

    settings = BenchSettings(("trees/s.yaml",), "tabletop", "default", ("vase", "nozzle"), 3, 0)
    run_bench(settings, tmp_path, stream=io.StringIO(), attempt=attempt, limit=2)  # stopped after two attempts (both index 0: successes)
    log = io.StringIO()
    run_bench(settings, tmp_path, stream=log, attempt=attempt)
    lines = log.getvalue().splitlines()
    assert lines[0].startswith("bench: 2/6 attempts (33%), ") and lines[0].endswith(", 2 succeeded")
    assert lines[-2].startswith("bench: 6/6 attempts (100%), ") and lines[-2].endswith(", 4 succeeded")
    assert lines[-1].startswith("this run: 4 attempts in ")


@dataclass(frozen=True)
class Job:
    index: int


def test_a_data_set_shows_its_records_as_they_come(tmp_path):
    from bt_grasp.tools.datasets import run_samples

    log = io.StringIO()
    rows, _ = run_samples(tmp_path, {"kind": "squares"}, _square, [Job(i) for i in range(20)], lambda job, value: {"index": job.index, "value": value},
                          stream=log, counts=lambda rows: f"{sum(r['value'] for r in rows)} summed", desc="dataset squares", unit="square")
    assert [r["value"] for r in rows] == [i * i for i in range(20)]
    lines = log.getvalue().splitlines()
    assert lines[0].startswith("dataset squares: 0/20 squares (0%), ")
    assert lines[-1].startswith("dataset squares: 20/20 squares (100%), ") and lines[-1].endswith(f", {sum(i * i for i in range(20))} summed")
    assert len(lines) == 11


def _square(job: Job) -> int:
    return job.index * job.index


def _trials(folder: Path, n: int = 64) -> None:
    rng = np.random.default_rng(0)
    np.savez_compressed(folder / "trials.npz", points=rng.normal(0.0, 0.01, (n, 256, 3)).astype(np.float16), widths=np.full(n, 0.04),
                        labels=rng.random(n) < 0.5, scores=np.zeros(n), objects=np.array(["blob"] * n), poses=np.tile(np.eye(4), (n, 1, 1)),
                        object_poses=np.tile(np.eye(4), (n, 1, 1)))


def _valid_png(path: Path) -> tuple[int, int]:
    from PIL import Image

    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert 5_000 < path.stat().st_size < 150_000, path.stat().st_size
    with Image.open(path) as image:
        image.verify()
    with Image.open(path) as image:
        return image.size


def test_a_tiny_training_shows_its_epochs_and_writes_its_curves_beside_its_card(tmp_path, capsys):
    pytest.importorskip("torch")
    from bt_grasp.tools.cli import main

    _trials(tmp_path)
    weights = tmp_path / "evaluator.pt"
    assert main(["train", "evaluator", "--data", str(tmp_path), "--out", str(weights), "--epochs", "2"]) == 0
    err = capsys.readouterr().err
    last = [line for line in err.splitlines() if line.startswith("train evaluator: ")][-1]
    assert re.match(r"train evaluator: 2/2 epochs \(100%\), .* left at .*, loss [\d.]+, held-out [\d.]+, accuracy [\d.]+$", last), err
    history = json.loads((tmp_path / "evaluator.json").read_text())["history"]
    assert [h["epoch"] for h in history] == [1, 2] and all({"loss", "val_loss", "val_accuracy"} <= set(h) for h in history)
    curves = tmp_path / "evaluator.pt.png"
    width, height = _valid_png(curves)
    assert width > 2 * height  # two panels: the losses and the held-out accuracy
    card = (tmp_path / "evaluator.pt.md").read_text()
    assert "## Training curves" in card and "![Training curves of evaluator.pt](evaluator.pt.png)" in card
    assert f"`bt-grasp train curves {weights.as_posix()}`" in card
    assert card.index("## Training curves") < card.index("## Notes")


def test_curves_are_drawn_again_from_a_history_into_a_card_kept_as_it_was(tmp_path, capsys):
    from bt_grasp.tools.cli import main

    weights = tmp_path / "ggcnn.pt"
    history = [{"epoch": e, "train_loss": 1.0 / e, **({"val_loss": 1.2 / e} if e % 10 == 0 else {})} for e in range(1, 31)]
    (tmp_path / "ggcnn.json").write_text(json.dumps({"epochs": 30, "history": history}))
    card = tmp_path / "ggcnn.pt.md"
    card.write_text("---\nweights: ggcnn.pt\n---\n# GG-CNN\n\n## Metrics (held-out split)\n\n| metric | value |\n\n## Notes by hand\n\nKept.\n")
    for _ in range(2):  # twice: the section is replaced, not repeated
        assert main(["train", "curves", str(weights)]) == 0
    assert capsys.readouterr().out.splitlines() == [str(tmp_path / "ggcnn.pt.png")] * 2
    text = card.read_text()
    assert text.count("## Training curves") == 1 and text.index("| metric | value |") < text.index("## Training curves") < text.index("## Notes by hand")
    assert "from the history in `ggcnn.json`: training loss, held-out loss." in text and text.endswith("## Notes by hand\n\nKept.\n")
    width, height = _valid_png(tmp_path / "ggcnn.pt.png")
    assert width < 2 * height  # losses only: one panel


@pytest.mark.parametrize("metrics, said", [
    ({"epochs": 3}, "holds no training history"),
    ({"history": [{"epoch": 1, "sharpness": 2.0}]}, "no curve is known for the history's sharpness"),
    ("not json", "is not JSON"),
])
def test_curves_of_a_metrics_file_without_a_usable_history_are_refused_in_one_line(tmp_path, capsys, metrics, said):
    from bt_grasp.tools.cli import main

    (tmp_path / "net.json").write_text(metrics if isinstance(metrics, str) else json.dumps(metrics))
    assert main(["train", "curves", str(tmp_path / "net.pt")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and said in err[0] and "net.json" in err[0]
    assert not (tmp_path / "net.pt.png").exists()


def test_curves_want_the_weights_file_and_its_metrics_beside_it(tmp_path, capsys):
    from bt_grasp.tools.cli import main

    assert main(["train", "curves", str(tmp_path / "net.json")]) == 2
    assert "give the weights file" in capsys.readouterr().err
    assert main(["train", "curves", str(tmp_path / "missing.pt")]) == 2
    assert "missing.json' not found" in capsys.readouterr().err
