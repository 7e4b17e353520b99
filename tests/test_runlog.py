"""The run log: every transition and write, with tick and time; replay gives the live text exactly."""

from __future__ import annotations

import io
import json
from dataclasses import dataclass

import numpy as np

from bt_grasp.tree import RunLog, Runner, TickPrinter, load_tree, read_events, summarise
from conftest import REPO


def live_and_replayed(tree, tmp_path, **printer):
    live = io.StringIO()
    with RunLog(tmp_path / "run.jsonl") as log:
        Runner(tree, listeners=[log.event, TickPrinter(live, **printer)]).run()
    replayed = io.StringIO()
    replay = TickPrinter(replayed, **printer)
    for event in read_events(tmp_path / "run.jsonl"):
        replay(event)
    return live.getvalue(), replayed.getvalue()


def test_replay_gives_identical_text(tmp_path, registry):
    tree = load_tree(REPO / "trees" / "example.yaml", registry)
    live, replayed = live_and_replayed(tree, tmp_path)
    assert live == replayed and "   0.600 s  RUNNING -> SUCCESS  /demo\n" in live


def test_replay_gives_identical_text_every_tick(tmp_path, load):
    text = "root:\n  behaviour: StatusScript\n  params: {statuses: [RUNNING, RUNNING, RUNNING, SUCCESS]}\n"
    for every_tick, printed in ((True, 4), (False, 2)):
        live, replayed = live_and_replayed(load(text), tmp_path, view="tree", every_tick=every_tick)
        assert live == replayed
        assert sum(line.startswith("tick ") for line in live.splitlines()) == printed


def test_log_holds_every_transition_and_write(tmp_path, registry):
    tree = load_tree(REPO / "trees" / "example.yaml", registry)
    with RunLog(tmp_path / "run.jsonl") as log:
        Runner(tree, listeners=[log.event]).run()
    events = list(read_events(tmp_path / "run.jsonl"))
    assert [e["event"] for e in (events[0], events[-1])] == ["start", "end"]
    assert events[0]["blackboard"] == {"/target": "vase"}
    writes = [(e["tick"], e["time"], key, value) for e in events if e["event"] == "tick" for key, value in e["writes"]]
    assert writes == [(1, 0.0, "/chosen", "vase"), (6, 0.5, "/settled", True)]
    flaky = [(e["tick"], status) for e in events if e["event"] == "tick" for path, status, _ in e["status"] if path == "/demo/retry_flaky/flaky"]
    assert flaky == [(1, "FAILURE"), (2, "FAILURE"), (3, "SUCCESS")]  # tick 2: new feedback
    assert events[-1]["result"]["status"] == "SUCCESS"


def test_large_values_are_summarised():
    @dataclass
    class Grasp:
        width: float
        pose: np.ndarray

    assert summarise(np.zeros((480, 640), np.float32)) == {"array": [480, 640], "dtype": "float32"}
    assert summarise(list(range(100))) == {"type": "list", "len": 100}
    assert summarise(Grasp(0.05, np.eye(4))) == {"type": "Grasp", "width": 0.05, "pose": {"array": [4, 4], "dtype": "float64"}}
    assert summarise(float("nan")) == "nan"
    json.dumps(summarise({"a": [np.float32(1.5), object()]}))


def test_reading_a_broken_log_names_the_line(tmp_path):
    path = tmp_path / "bad.jsonl"
    path.write_text('{"event": "start"}\nnot json\n')
    try:
        list(read_events(path))
    except ValueError as exc:
        assert str(exc).startswith(f"{path}:2: not a JSON line")
    else:  # pragma: no cover
        raise AssertionError("no error")
