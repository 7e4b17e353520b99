"""A run's own folder: its decision pictures go there (beside its log), linked from the log by ``picture`` events."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bt_grasp.tools.cli import main
from bt_grasp.tree.runlog import RunFolder, RunLogError, RunReader

#: Look at the table once and draw the decision: the shortest tree with a picture leaf.
LOOK = """\
name: look
root:
  sequence: look
  children:
    - behaviour: Observe
    - behaviour: SaveDecision
"""


def _pictures(log: Path) -> list[dict]:
    return [e for e in map(json.loads, log.read_text().splitlines()) if e["event"] == "picture"]


def test_two_runs_with_their_own_logs_keep_their_own_pictures_linked_from_each_log(tmp_path, monkeypatch, capsys):
    tree = tmp_path / "look.yaml"
    tree.write_text(LOOK)
    monkeypatch.chdir(tmp_path)
    logs = [tmp_path / "a" / "run.jsonl", tmp_path / "b" / "run.jsonl"]
    for seed, log in enumerate(logs):
        assert main(["run", str(tree), "--scene", "tabletop", "--seed", str(seed), "--log", str(log), "--quiet"]) == 0
    files = []
    for log in logs:
        events = _pictures(log)
        assert [(e["tick"], e["node"]) for e in events] == [(1, "/look/SaveDecision")]
        assert isinstance(events[0]["time"], float) and set(events[0]) == {"event", "tick", "time", "node", "file"}
        picture = log.parent / events[0]["file"]
        assert events[0]["file"] == "run_files/decision_00000.png" and picture.is_file() and picture.stat().st_size > 0
        files.append(picture.read_bytes())
        assert [e["event"] for e in RunReader(log)][-2:] == ["picture", "end"]  # the reader takes the log whole
    assert files[0] != files[1]  # two seeds, two tables: neither run overwrote the other's picture
    assert not (tmp_path / "out").exists()  # nothing went to the working folder


def test_without_a_log_each_run_claims_a_new_numbered_folder_and_run_folder_chooses(tmp_path, monkeypatch, capsys):
    (tmp_path / "look.yaml").write_text(LOOK)
    monkeypatch.chdir(tmp_path)
    for _ in range(2):
        assert main(["run", "look.yaml", "--scene", "tabletop", "--quiet"]) == 0
    assert sorted(p.relative_to(tmp_path).as_posix() for p in (tmp_path / "out" / "runs").rglob("*.png")) == [
        "out/runs/look-1/decision_00000.png", "out/runs/look-2/decision_00000.png"]
    log = tmp_path / "logs" / "run.jsonl"
    assert main(["run", "look.yaml", "--scene", "tabletop", "--quiet", "--log", str(log), "--run-folder", "pictures"]) == 0
    assert _pictures(log)[0]["file"] == str(tmp_path / "pictures" / "decision_00000.png")  # not under the log's folder: absolute
    assert (tmp_path / "pictures" / "decision_00000.png").is_file()


def test_a_run_folder_that_is_a_file_is_refused_before_the_run(tmp_path, monkeypatch, capsys):
    (tmp_path / "look.yaml").write_text(LOOK)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "run_files").write_text("")
    assert main(["run", "look.yaml", "--scene", "tabletop", "--log", "run.jsonl"]) == 2
    assert "the run's folder beside --log (or give --run-folder) 'run_files' is a file, not a folder" in capsys.readouterr().err
    assert main(["run", "look.yaml", "--scene", "tabletop", "--run-folder", "look.yaml"]) == 2
    assert "--run-folder 'look.yaml' is a file, not a folder" in capsys.readouterr().err
    assert not (tmp_path / "run.jsonl").exists()


def test_the_reference_of_a_file_is_relative_to_the_log_folder_when_under_it(tmp_path):
    folder = RunFolder.beside(tmp_path / "logs" / "run.jsonl")
    assert folder.wanted == tmp_path / "logs" / "run_files"
    assert folder.reference(folder.file("p.png")) == "run_files/p.png"
    assert folder.reference(tmp_path / "elsewhere.png") == str(tmp_path / "elsewhere.png")
    assert folder.file("p.png", "sub") == tmp_path / "logs" / "run_files" / "sub" / "p.png"
    assert folder.file("p.png", str(tmp_path / "abs")) == tmp_path / "abs" / "p.png"
    assert RunFolder(tmp_path / "x").reference(tmp_path / "x" / "p.png") == str(tmp_path / "x" / "p.png")  # no log: absolute


@pytest.mark.parametrize("picture, message", [
    ({"tick": 2, "time": 0.0, "node": "/n", "file": "f.png"}, "'tick' must be the number of a tick logged before it (1 to 1)"),
    ({"tick": 1, "time": 0.0, "node": "/other", "file": "f.png"}, "'node' must be the path of a node of the start event"),
    ({"tick": 1, "time": 0.0, "node": "/n", "file": ""}, "'file' must be the picture's file (text)"),
    ({"tick": 1, "node": "/n", "file": "f.png"}, "picture event has no 'time'"),
])
def test_the_reader_checks_picture_events(tmp_path, picture, message):
    start = {"event": "start", "tree": "t", "file": "t.yaml", "seed": 0, "tick_rate": 10.0, "blackboard": {},
             "nodes": [{"path": "/n", "name": "n", "kind": "behaviour", "type": "Succeed", "depth": 0}]}
    events = [start, {"event": "tick", "tick": 1, "time": 0.0, "status": [["/n", "SUCCESS", ""]], "writes": []}, {"event": "picture", **picture}]
    log = tmp_path / "run.jsonl"
    log.write_text("".join(json.dumps(e) + "\n" for e in events))
    with pytest.raises(RunLogError, match=f"run.jsonl:3: .*{message.replace('(', '.').replace(')', '.')}"):
        list(RunReader(log))


def test_each_bench_attempt_gets_its_own_folder_under_out(tmp_path):
    from bt_grasp.tools.bench import BenchSettings, run_bench
    from bt_grasp.tools.bench.attempt import AttemptResult
    from bt_grasp.tools.executor import LocalExecutor

    folders = []

    def attempt(spec):
        folders.append(spec.folder)
        return AttemptResult(tree=Path(spec.tree).stem, object=spec.target, index=spec.index, seed=0, outcome="success", error="none",
                             node="", message="", ticks=1, sim_time=1.0, frames=1, sensing_s=0.0, computation_s=0.0, motion_s=1.0)

    settings = BenchSettings(("trees/pick_tabletop.yaml",), "tabletop", "default", ("vase", "nozzle"), 2, 0)
    run_bench(settings, tmp_path / "bench", attempt=attempt, executor=LocalExecutor(1))  # one worker: this process
    assert sorted(folders) == sorted(str(tmp_path / "bench" / "attempts" / "pick_tabletop" / name)
                                     for name in ("nozzle-000", "nozzle-001", "vase-000", "vase-001"))
