"""The text of a run: the transitions view line by line, the tree view only where a status changed, replay equal to live,
and names and messages that cannot forge lines."""

from __future__ import annotations

import io

import pytest

from bt_grasp.tools.cli import main
from bt_grasp.tree import RunLog, Runner, TickPrinter
from conftest import REPO

NODES = [
    {"path": "/pick", "name": "pick", "kind": "sequence", "type": "sequence", "depth": 0},
    {"path": "/pick/look", "name": "look", "kind": "behaviour", "type": "Observe", "depth": 1},
    {"path": "/pick/move", "name": "move", "kind": "behaviour", "type": "MoveToJoints", "depth": 1},
]
START = {"event": "start", "tree": "pick", "file": "pick.yaml", "seed": 0, "tick_rate": 10.0, "nodes": NODES, "blackboard": {}}


def tick(number: int, time: float, *status: list[str]) -> dict:
    return {"event": "tick", "tick": number, "time": time, "status": list(status), "writes": []}


def end(status: str, ticks: int, time: float, error: str = "none", node: str = "", message: str = "") -> dict:
    return {"event": "end", "result": {"status": status, "error": error, "node": node, "message": message, "ticks": ticks, "time": time,
                                       "exceptions": []}}


#: A pick whose move is stopped by an injected protective stop, the arm's calls recorded as device events; ticks 3 and 4
#: change nothing but feedback (a progress figure) and tick 5 nothing at all.
STREAM = [
    START,
    tick(1, 0.0, ["/pick", "RUNNING", ""], ["/pick/look", "RUNNING", "waiting for a frame"]),
    tick(2, 0.1, ["/pick/look", "SUCCESS", "frame 1"], ["/pick/move", "RUNNING", "moving 0%"]),
    {"event": "device", "device": "arm", "call": "execute", "tick": 3, "time": 0.15, "moves": True, "goal": [0.5, -1.0]},
    tick(3, 0.2, ["/pick/move", "RUNNING", "moving 40%"]),
    tick(4, 0.3, ["/pick/move", "RUNNING", "moving 80%"]),
    tick(5, 0.4),
    {"event": "fault", "time": 0.45, "device": "arm", "kind": "protective_stop", "detail": "motion=1"},
    tick(6, 0.5, ["/pick", "FAILURE", ""], ["/pick/move", "FAILURE", "protective stop"]),
    end("FAILURE", 6, 0.5, "protective_stop", "/pick/move", "protective stop"),
]


def printed(events: list[dict], **options) -> str:
    out = io.StringIO()
    printer = TickPrinter(out, **options)
    for event in events:
        printer(event)
    return out.getvalue()


def trees(text: str) -> int:
    """How many trees the tree view printed (the header line of each)."""
    return sum(line.startswith("tick ") for line in text.splitlines())


def test_transitions_view_is_one_line_per_status_change_with_faults_and_devices_inline():
    assert printed(STREAM).splitlines() == [
        "   0.000 s  INVALID -> RUNNING  /pick",
        "   0.000 s  INVALID -> RUNNING  /pick/look -- waiting for a frame",
        "   0.100 s  RUNNING -> SUCCESS  /pick/look -- frame 1",
        "   0.100 s  INVALID -> RUNNING  /pick/move -- moving 0%",
        '   0.150 s  device: arm execute moves=true goal=[0.5,-1.0]',
        "   0.450 s  fault injected: arm protective_stop motion=1",
        "   0.500 s  RUNNING -> FAILURE  /pick",
        "   0.500 s  RUNNING -> FAILURE  /pick/move -- protective stop",
        "result: FAILURE [protective_stop] at /pick/move: protective stop (6 ticks, t=0.500 s)",
    ]


def test_a_change_of_feedback_alone_does_not_print_the_tree_and_shows_at_the_next_print():
    text = printed(STREAM, view="tree")
    assert [line for line in text.splitlines() if line.startswith("tick ")] == ["tick 1  t=0.000 s", "tick 2  t=0.100 s", "tick 6  t=0.500 s"]
    assert text.count("moving 40%") == 0 and "device at t=0.150 s: arm execute" in text
    assert "fault injected at t=0.450 s: arm protective_stop motion=1\n" in text
    last_tree = text.split("tick 6  t=0.500 s\n")[1]
    assert last_tree.splitlines()[:3] == ["  FAILURE  pick (sequence)", "  SUCCESS    look (Observe) -- frame 1",
                                          "  FAILURE    move (MoveToJoints) -- protective stop"]
    assert trees(printed(STREAM, view="tree", every_tick=True)) == 6
    # tick 4's feedback is what the tree shows next, even when the next print has no change of that node's status
    stream = [*STREAM[:6], tick(5, 0.4, ["/pick/look", "INVALID", ""])]
    assert "RUNNING    move (MoveToJoints) -- moving 80%" in printed(stream, view="tree").split("tick 5  t=0.400 s")[1]


def test_a_finished_node_that_finishes_again_with_new_feedback_is_a_transition():
    stream = [START, tick(1, 0.0, ["/pick/look", "FAILURE", "failure 1 of 2"]), tick(2, 0.1, ["/pick/look", "FAILURE", "failure 2 of 2"]),
              tick(3, 0.2, ["/pick/look", "SUCCESS", "frame 3"])]
    assert printed(stream).splitlines() == [
        "   0.000 s  INVALID -> FAILURE  /pick/look -- failure 1 of 2",
        "   0.100 s  FAILURE -> FAILURE  /pick/look -- failure 2 of 2",
        "   0.200 s  FAILURE -> SUCCESS  /pick/look -- frame 3",
    ]
    assert trees(printed(stream, view="tree")) == 3


def test_a_countdown_and_a_progress_figure_print_a_few_lines_not_one_a_tick(load):
    tree = load("""
        root:
          timeout: limit
          seconds: 100
          child:
            behaviour: SucceedAfter
            name: work
            params: {ticks: 50}
    """)
    out = io.StringIO()
    result = Runner(tree, listeners=[TickPrinter(out)]).run()
    assert result.succeeded and result.ticks == 51
    assert out.getvalue().splitlines() == [
        "   0.000 s  INVALID -> RUNNING  /limit -- 100.000 s left",
        "   0.000 s  INVALID -> RUNNING  /limit/work -- tick 1 of 50",
        "   5.000 s  RUNNING -> SUCCESS  /limit -- child finished with 95.000 s to spare",
        "   5.000 s  RUNNING -> SUCCESS  /limit/work -- done",
        "result: SUCCESS (51 ticks, t=5.000 s)",
    ]
    tree_view = io.StringIO()
    Runner(tree, listeners=[TickPrinter(tree_view, view="tree")]).run()
    assert trees(tree_view.getvalue()) == 2  # the first tick and the last: 49 ticks of countdown print nothing


@pytest.mark.parametrize("options", [[], ["--view", "tree"], ["--every-tick"]], ids=["transitions", "tree", "every-tick"])
def test_replay_prints_what_the_run_printed(options, tmp_path, capsys):
    log = tmp_path / "run.jsonl"
    assert main(["run", str(REPO / "trees" / "example.yaml"), "--colour", "never", "--log", str(log), *options]) == 0
    live = capsys.readouterr().out
    assert main(["replay", str(log), "--colour", "never", *options]) == 0
    assert capsys.readouterr().out == live and live.endswith("result: SUCCESS (7 ticks, t=0.600 s)\n")


def test_a_logged_stream_replays_to_the_same_text(tmp_path):
    from bt_grasp.tree import RunReader

    with RunLog(tmp_path / "run.jsonl") as log:
        for event in STREAM:
            log.event(event)
    for view in ("transitions", "tree"):
        assert printed(list(RunReader(tmp_path / "run.jsonl")), view=view) == printed(STREAM, view=view)


HOSTILE = "a\nb\r\x1b[2J\x07"


def test_hostile_names_and_messages_stay_one_line():
    nodes = [{**NODES[0], "path": f"/{HOSTILE}", "name": HOSTILE, "type": HOSTILE}]
    stream = [
        {**START, "nodes": nodes},
        tick(1, 0.0, [f"/{HOSTILE}", "RUNNING", HOSTILE]),
        {"event": "fault", "time": 0.05, "device": HOSTILE, "kind": HOSTILE, "detail": HOSTILE},
        {"event": "device", "device": HOSTILE, "call": HOSTILE, HOSTILE: HOSTILE},  # no time: a blank time column
        end("FAILURE", 1, 0.1, "failed", f"/{HOSTILE}", HOSTILE),
    ]
    for view in ("transitions", "tree"):
        lines = printed(stream, view=view).splitlines()
        assert len(lines) == (4 if view == "transitions" else 5), lines
        assert all(c.isprintable() for line in lines for c in line)
        assert all("a\\nb\\r\\x1b[2J\\x07" in line for line in lines if not line.startswith("tick "))
    assert printed(stream).splitlines()[2].startswith(" " * 10 + "  device: ")


def test_quiet_prints_the_result_only_and_options_that_disagree_are_refused():
    assert printed(STREAM, quiet=True) == "result: FAILURE [protective_stop] at /pick/move: protective stop (6 ticks, t=0.500 s)\n"
    with pytest.raises(ValueError, match="unknown view 'graph'"):
        TickPrinter(io.StringIO(), view="graph")
    with pytest.raises(ValueError, match="every_tick .* for the tree view"):
        TickPrinter(io.StringIO(), every_tick=True)


def test_colour_paints_the_status_words_only():
    line = printed(STREAM[:2], colour=True).splitlines()[0]
    assert line == "   0.000 s  \033[2mINVALID\033[0m -> \033[33mRUNNING\033[0m  /pick"
