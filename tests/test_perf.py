"""bt-grasp perf's decision benchmark: the baseline commit's files, the worker's protocol, the figures side by side."""

from __future__ import annotations

import io
import json

import pytest

from bt_grasp.tools import perf
from bt_grasp.tools.cli import main


def test_a_baseline_is_a_commit_of_the_checkout(tmp_path):
    head = perf.resolve_commit("HEAD")
    assert len(head) == 40 and perf.resolve_commit(head[:10]) == head
    with pytest.raises(ValueError, match="names no commit"):
        perf.resolve_commit("no-such-ref-anywhere")
    with pytest.raises(ValueError, match="not one"):
        perf.resolve_commit("HEAD", root=tmp_path)


def test_the_cli_refuses_a_baseline_that_is_no_commit(capsys):
    assert main(["perf", "--only", "decisions", "--baseline", "no-such-ref-anywhere"]) == 2
    assert "--baseline: 'no-such-ref-anywhere' names no commit" in capsys.readouterr().err


def test_a_commits_files_are_exported_as_git_has_them(tmp_path):
    root = perf.export_commit(perf.resolve_commit("HEAD"), tmp_path / "base")
    assert (root / "trees" / "pick_tabletop.yaml").is_file() and (root / "bt_grasp" / "tools" / "perf.py").is_file()
    assert (root / "bt_grasp" / "shipped" / "trees").is_symlink()  # links stay links, inside the folder


def test_the_worker_answers_each_request_on_its_own_line(monkeypatch):
    """One ready line, then one reply per request line (an attempt's error as an error reply), the rest of the output aside."""
    monkeypatch.setattr("bt_grasp.tools.bench.attempt.warm_up", lambda threads: None)

    def measure(request):
        if request["index"] < 0:
            raise RuntimeError("no such attempt")
        return {"decision_s": 0.01 * request["index"]}

    monkeypatch.setattr(perf, "measure_attempt", measure)
    replies = io.StringIO()
    perf.serve_decisions(1, io.StringIO('{"index": 2}\n{"index": -1}\n'), replies)
    lines = [json.loads(line[len(perf.REPLY):]) for line in replies.getvalue().splitlines() if line.startswith(perf.REPLY)]
    assert lines[0] == {"ready": True} and lines[1] == {"decision_s": 0.02} and "no such attempt" in lines[2]["error"]


def _run(decision_ms: float, outcome: str = "success", ticks: int = 100) -> dict:
    return {"decision_s": decision_ms / 1000, "stages": {"detect": decision_ms / 2000, "ik": decision_ms / 2000}, "outcome": outcome,
            "ticks": ticks, "sim_time": ticks / 25}


def test_the_figures_put_each_median_beside_the_baselines():
    now = [_run(10), _run(20), _run(30, "grasp_failure")]
    base = [_run(40), _run(60), _run(80, "grasp_failure", ticks=90)]
    figures = perf._decision_figures("planar", {"now": now, "baseline": base})
    keys = list(figures)
    assert keys.index("planar_median_ms_baseline") == keys.index("planar_median_ms") + 1
    assert figures["planar_median_ms"] == 20.0 and figures["planar_median_ms_baseline"] == 60.0 and figures["planar_speedup"] == 3.0
    assert figures["planar_detect_median_ms"] == 10.0 and figures["planar_successes"] == 2 and figures["planar_same_runs"] == "2/3"
    assert figures["planar_target_ms"] == perf.DECISION_TARGETS_MS["planar"]
    alone = perf._decision_figures("planar", {"now": now})
    assert "planar_speedup" not in alone and "planar_median_ms_baseline" not in alone
