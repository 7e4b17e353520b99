"""Bad run logs, replayed: every event is checked with its line number, a log without a start event is not a run, an
empty log is said to be empty and one cut short to be cut short; and hypothesis fuzzing of run logs: replay never
raises, exits 0 or 1 for a valid log (0 only when it ends in SUCCESS) and 2 for an invalid one.  Also: Ctrl-C before
the first tick still leaves a whole log."""

from __future__ import annotations

import io
import json
import os
import signal
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bad_inputs import Bad, check, ids, run_cli
from conftest import REPO

NODES = [
    {"path": "/demo", "name": "demo", "kind": "sequence", "type": "sequence", "depth": 0},
    {"path": "/demo/a", "name": "a", "kind": "behaviour", "type": "SucceedAfter", "depth": 1},
    {"path": "/demo/b", "name": "b", "kind": "behaviour", "type": "SucceedAfter", "depth": 1},
]
START = {"event": "start", "tree": "demo", "file": "demo.yaml", "seed": 0, "tick_rate": 10.0, "nodes": NODES, "blackboard": {"/target": "vase"}}
TICK1 = {"event": "tick", "tick": 1, "time": 0.0, "status": [["/demo", "RUNNING", ""], ["/demo/a", "RUNNING", "tick 1 of 2"]],
         "writes": [["/chosen", "vase"]]}
TICK2 = {"event": "tick", "tick": 2, "time": 0.1, "status": [["/demo", "SUCCESS", ""], ["/demo/a", "SUCCESS", "done"]], "writes": []}
END = {"event": "end", "result": {"status": "SUCCESS", "error": "none", "node": "", "message": "", "ticks": 2, "time": 0.1, "exceptions": []}}
FAULT = {"event": "fault", "time": 0.05, "device": "camera", "kind": "dropped_frame", "detail": "1 frame"}


def lines(*events: object) -> str:
    """A log's text: dicts as JSON lines, strings as they are."""
    return "".join((e if isinstance(e, str) else json.dumps(e)) + "\n" for e in events)


def with_(event: dict, **changes: object) -> dict:
    """``event`` with fields changed (a value of ``...`` removes the field)."""
    out = json.loads(json.dumps(event))
    for key, value in changes.items():
        if value is ...:
            out.pop(key, None)
        else:
            out[key] = value
    return out


def result(**changes: object) -> dict:
    return with_(END, result=with_(END["result"], **changes))


def node(i: int, **changes: object) -> dict:
    nodes = json.loads(json.dumps(NODES))
    nodes[i] = with_(nodes[i], **changes)
    return with_(START, nodes=nodes)


def sparse(path: Path, size: int) -> None:
    """A file of ``size`` zero bytes that takes no room on disk."""
    path.touch()
    os.truncate(path, size)


def log(name: str, text: str | bytes, message: str, code: int = 2) -> Bad:
    """Replay of a log holding ``text``; the message names the file (and the line where there is one)."""
    return Bad("log", name, ("replay", "{tmp}/run.jsonl"), message, {"run.jsonl": text}, code)


def at(line: int, message: str) -> str:
    return rf"cannot replay: {{tmp}}/run\.jsonl:{line}: .*?(?:{message})"


GOOD = lines(START, TICK1, TICK2, END)

LOGS = [
    # what the file is
    log("empty", "", r"run\.jsonl: empty: no events"),
    log("blank-lines-only", "\n\n  \n", r"run\.jsonl: empty: no events"),
    Bad("log", "missing", ("replay", "{tmp}/none.jsonl"), r"cannot replay: {tmp}/none\.jsonl: no such file"),
    Bad("log", "a-folder", ("replay", "{tmp}"), r"cannot replay: {tmp}: it is a folder, not a run log"),
    Bad("log", "dev-null", ("replay", "/dev/null"), r"/dev/null: it is a device, not a regular file"),
    Bad("log", "dev-zero", ("replay", "/dev/zero"), r"/dev/zero: it is a device, not a regular file"),
    Bad("log", "a-pipe", ("replay", "{tmp}/fifo"), r"{tmp}/fifo: it is a pipe, not a regular file", {"fifo": lambda p: os.mkfifo(p)}),
    Bad("log", "too-large", ("replay", "{tmp}/big.jsonl"), r"big\.jsonl: it is [\d,]+ bytes, more than the [\d,]+ a run log may have",
        {"big.jsonl": lambda p: sparse(p, 600 * 2**20)}),
    log("line-too-long", b"", r"run\.jsonl:1: a line longer than 64 MiB"),
    # not events
    log("not-json", lines(START, "not json"), at(2, "not a JSON line")),
    log("json-array", lines(START, "[1, 2]"), at(2, r"not a run-log event \(no 'event' field\)")),
    log("json-string", lines('"start"'), at(1, "not a run-log event")),
    log("no-event-field", lines(START, {"tick": 1}), at(2, "no 'event' field")),
    log("unknown-event", lines(START, {"event": "tock"}), at(2, r"unknown event \"tock\"")),
    log("event-null", lines(START, {"event": None}), at(2, "unknown event null")),
    log("duplicate-key", lines(START, '{"event": "tick", "tick": 1, "tick": 2, "time": 0, "status": [], "writes": []}'), at(2, "duplicate key 'tick'")),
    log("nan-literal", lines(START, '{"event": "tick", "tick": 1, "time": NaN, "status": [], "writes": []}'), at(2, "NaN is not JSON")),
    log("infinity-literal", lines(START, '{"event": "tick", "tick": 1, "time": Infinity, "status": [], "writes": []}'), at(2, "Infinity is not JSON")),
    log("huge-integer", lines(START, '{"event": "tick", "tick": ' + "9" * 5000 + ', "time": 0, "status": [], "writes": []}'), at(2, "not a JSON line")),
    log("deeply-nested", lines(START, '{"event": "tick", "x": ' + "[" * 100000 + "]" * 100000 + "}"), at(2, "nested too deeply|not a JSON line")),
    log("not-utf8", lines(START).encode() + b'{"event": "tick\xff\xfe"}\n', at(2, "not UTF-8 text")),
    log("nul-byte", lines(START) + '{"event": "tick"\x00}\n', at(2, "not a JSON line")),
    log("bom", "\ufeff" + GOOD, at(1, "not a JSON line")),
    # not a run
    log("only-an-end", lines(END), at(1, "a end event before any start event: not a run log")),
    log("tick-before-start", lines(TICK1, START, END), at(1, "a tick event before any start event")),
    log("fault-before-start", lines(FAULT, START), at(1, "a fault event before any start event")),
    log("second-start", lines(START, TICK1, START), at(3, "a second start event")),
    log("event-after-end", lines(START, TICK1, TICK2, END, TICK2), at(5, r"a tick event after the end event \(line 4\)")),
    log("end-after-end", lines(START, TICK1, TICK2, END, END), at(5, "a end event after the end event")),
    log("cut-first-line-no-start", '{"event": "sta', r"run\.jsonl:1: not a JSON line \(its last line is cut off\), and no start event"),
    # start events
    log("start-no-nodes", lines(with_(START, nodes=...)), at(1, "start event has no 'nodes'")),
    log("start-empty-nodes", lines(with_(START, nodes=[])), at(1, "'nodes' must be a list of the tree's nodes")),
    log("start-nodes-text", lines(with_(START, nodes="demo")), at(1, "'nodes' must be a list")),
    log("start-node-text", lines(with_(START, nodes=["demo"])), at(1, r"nodes\[0\]: a node is a mapping")),
    log("start-node-no-path", lines(node(1, path=...)), at(1, r"nodes\[1\]: no 'path'")),
    log("start-node-path-number", lines(node(1, path=7)), at(1, r"nodes\[1\]: 'path' must be text, got 7")),
    log("start-node-depth-negative", lines(node(1, depth=-1)), at(1, r"nodes\[1\]: 'depth' must be a whole number of at least 0")),
    log("start-node-depth-text", lines(node(0, depth="0")), at(1, r"nodes\[0\]: 'depth' must be a whole number")),
    log("start-node-depth-jump", lines(node(2, depth=3)), at(1, r"nodes\[2\]: depth 3 after a node of depth 1")),
    log("start-root-not-depth-0", lines(node(0, depth=1)), at(1, r"nodes\[0\]: depth 1 after a node of depth -1")),
    log("start-two-roots", lines(node(2, depth=0)), at(1, r"nodes\[2\]: a second root")),
    log("start-duplicate-path", lines(node(2, path="/demo/a")), at(1, r"nodes\[2\]: path \"/demo/a\" twice")),
    log("start-empty-path", lines(node(1, path="")), at(1, r"nodes\[1\]: path \"\" is empty")),
    log("start-tick-rate-zero", lines(with_(START, tick_rate=0)), at(1, "'tick_rate' must be a finite number above 0")),
    log("start-tick-rate-text", lines(with_(START, tick_rate="10")), at(1, "'tick_rate' must be")),
    log("start-seed-text", lines(with_(START, seed="0")), at(1, "'seed' must be a whole number")),
    log("start-seed-bool", lines(with_(START, seed=True)), at(1, "'seed' must be a whole number, got true")),
    log("start-blackboard-list", lines(with_(START, blackboard=[])), at(1, "'blackboard' must be a mapping")),
    log("start-tree-number", lines(with_(START, tree=3)), at(1, "'tree' must be text")),
    # tick events
    log("tick-seven", lines(START, with_(TICK1, tick="seven")), at(2, "'tick' must be a whole number of at least 1, got \"seven\"")),
    log("tick-zero", lines(START, with_(TICK1, tick=0)), at(2, "'tick' must be a whole number of at least 1, got 0")),
    log("tick-bool", lines(START, with_(TICK1, tick=True)), at(2, "'tick' must be .* got true")),
    log("tick-fraction", lines(START, with_(TICK1, tick=1.5)), at(2, "'tick' must be a whole number")),
    log("tick-missing", lines(START, with_(TICK1, tick=...)), at(2, "tick event has no 'tick'")),
    log("tick-goes-back", lines(START, with_(TICK2, tick=2), with_(TICK1, time=0.2)), at(3, r"tick 1 after tick 2 \(ticks count up\)")),
    log("tick-twice", lines(START, TICK1, TICK1), at(3, "tick 1 after tick 1")),
    log("tick-time-negative", lines(START, with_(TICK1, time=-1)), at(2, "'time' must be a finite number of seconds of at least 0")),
    log("tick-time-text", lines(START, with_(TICK1, time="0.0")), at(2, "'time' must be")),
    log("tick-time-goes-back", lines(START, with_(TICK1, time=1.0), with_(TICK2, time=0.5)), at(3, "time 0.5 s before the previous tick's 1 s")),
    log("tick-status-text", lines(START, with_(TICK1, status="RUNNING")), at(2, r"'status' must be a list of \[path, STATUS, feedback\], got \"RUNNING\"")),
    log("tick-status-item-text", lines(START, with_(TICK1, status=["/demo"])), at(2, r"status\[0\] must be \[path, STATUS, feedback\]")),
    log("tick-status-item-pair", lines(START, with_(TICK1, status=[["/demo", "RUNNING"]])), at(2, r"status\[0\] must be \[path, STATUS, feedback\]")),
    log("tick-status-item-mapping", lines(START, with_(TICK1, status=[{"path": "/demo"}])), at(2, r"status\[0\] must be")),
    log("tick-status-feedback-number", lines(START, with_(TICK1, status=[["/demo", "RUNNING", 3]])), at(2, r"status\[0\] must be .*three texts")),
    log("tick-status-unknown-node", lines(START, with_(TICK1, status=[["/demo/zz", "RUNNING", ""]])), at(2, r"status\[0\]: node \"/demo/zz\" is not in the start")),
    log("tick-status-unknown-word", lines(START, with_(TICK1, status=[["/demo", "DONE", ""]])), at(2, r"status\[0\]: \"DONE\" is not a status")),
    log("tick-writes-text", lines(START, with_(TICK1, writes="x")), at(2, r"'writes' must be a list of \[key, value\]")),
    log("tick-writes-item-single", lines(START, with_(TICK1, writes=[["/x"]])), at(2, r"writes\[0\] must be \[key, value\]")),
    log("tick-writes-key-number", lines(START, with_(TICK1, writes=[[1, 2]])), at(2, r"writes\[0\] must be \[key, value\]")),
    log("tick-no-status", lines(START, with_(TICK1, status=...)), at(2, "tick event has no 'status'")),
    # fault and device events
    log("fault-time-text", lines(START, with_(FAULT, time="soon")), at(2, "'time' must be a finite number of seconds")),
    log("fault-no-device", lines(START, with_(FAULT, device=...)), at(2, "fault event has no 'device'")),
    log("fault-detail-list", lines(START, with_(FAULT, detail=[1])), at(2, "'detail' must be text")),
    log("device-no-call", lines(START, {"event": "device", "device": "arm"}), at(2, "device event has no 'call'")),
    # end events
    log("end-no-result", lines(START, TICK1, TICK2, {"event": "end"}), at(4, "end event has no 'result'")),
    log("end-result-text", lines(START, TICK1, TICK2, with_(END, result="SUCCESS")), at(4, "'result' must be a mapping")),
    log("end-status-bogus", lines(START, TICK1, TICK2, result(status="GREAT")), at(4, "result: 'status' must be one of SUCCESS, FAILURE, INVALID")),
    log("end-status-running", lines(START, TICK1, TICK2, result(status="RUNNING")), at(4, "result: 'status' must be one of")),
    log("end-error-bogus", lines(START, TICK1, TICK2, result(status="FAILURE", error="gremlins")), at(4, "result: 'error' must be an error code")),
    log("end-success-with-error", lines(START, TICK1, TICK2, result(error="slip")), at(4, "result: status SUCCESS with error 'slip'")),
    log("end-failure-without-error", lines(START, TICK1, TICK2, result(status="FAILURE")), at(4, "result: status FAILURE with error 'none'")),
    log("end-ticks-mismatch", lines(START, TICK1, TICK2, result(ticks=7)), at(4, "result: 7 ticks, but the last tick event is tick 2")),
    log("end-ticks-negative", lines(START, result(ticks=-1)), at(2, "result: 'ticks' must be a whole number of at least 0")),
    log("end-ticks-text", lines(START, result(ticks="2")), at(2, "result: 'ticks' must be")),
    log("end-time-nan-text", lines(START, result(ticks=0, time="nan")), at(2, "result: 'time' must be a finite number")),
    log("end-time-before-last-tick", lines(START, TICK1, TICK2, result(time=0.05)), at(4, "result: time 0.05 s before the last tick's 0.1 s")),
    log("end-message-number", lines(START, TICK1, TICK2, result(message=5)), at(4, "result: 'message' must be text")),
    log("end-exceptions-text", lines(START, TICK1, TICK2, result(exceptions="none")), at(4, "result: 'exceptions' must be a list")),
    # cut short: a valid log of a run that did not finish (exit 1, said on stderr)
    log("cut-short-start-only", lines(START), r"was cut short: no end event after line 1", code=1),
    log("cut-short-after-ticks", lines(START, TICK1, TICK2), r"was cut short: no end event after line 3", code=1),
    log("cut-short-mid-line", lines(START, TICK1) + json.dumps(TICK2)[:25], r"was cut short: its last line is cut off \(line 3\)", code=1),
    log("cut-short-mid-utf8", lines(START, TICK1).encode() + '{"event": "tick", "x": "é'.encode()[:-1], r"its last line is cut off", code=1),
]
# a line of 65 MiB (a sparse file, no newline): refused at the line limit, not read into memory whole
LOGS[[c.name for c in LOGS].index("line-too-long")] = Bad(
    "log", "line-too-long", ("replay", "{tmp}/run.jsonl"), r"run\.jsonl:1: a line longer than 64 MiB",
    {"run.jsonl": lambda p: sparse(p, 65 * 2**20)})


@pytest.mark.parametrize("case", LOGS, ids=ids(LOGS))
def test_bad_run_log(case: Bad, tmp_path):
    check(case, tmp_path)


def test_the_table_is_distinct():
    assert len({c.name for c in LOGS}) == len(LOGS)
    assert len({(c.argv, str(c.files.get("run.jsonl", ""))) for c in LOGS}) == len(LOGS)


def test_a_good_log_replays_and_a_bad_one_prints_nothing(tmp_path):
    path = tmp_path / "run.jsonl"
    path.write_text(GOOD)
    code, out, err = run_cli(["replay", str(path)])
    assert code == 0 and out.endswith("result: SUCCESS (2 ticks, t=0.100 s)\n") and err == ""
    path.write_text(lines(START, TICK1, TICK2, result(status="FAILURE", error="slip", node="/demo/a", message="lost it")))
    assert run_cli(["replay", str(path)])[0] == 1
    path.write_text(lines(START, TICK1, TICK2, result(ticks=9)))
    code, out, err = run_cli(["replay", str(path)])
    assert code == 2 and out == ""  # checked whole before anything is printed


def test_a_log_cannot_forge_lines_of_the_text(tmp_path):
    path = tmp_path / "run.jsonl"
    forged = with_(TICK1, status=[["/demo", "RUNNING", "x\nresult: SUCCESS (1 ticks, t=0.000 s)\x1b[2J"]])
    path.write_text(lines(START, forged, with_(TICK2), result(status="FAILURE", error="failed", message="no\rSUCCESS")))
    code, out, _ = run_cli(["replay", str(path), "--colour", "never"])
    assert code == 1 and "\x1b" not in out and "\r" not in out
    assert [line for line in out.splitlines() if line.startswith("result:")] == ["result: FAILURE [failed]: no\\rSUCCESS (2 ticks, t=0.100 s)"]


# ------------------------------------------------------------------ Ctrl-C before the first tick

def test_ctrl_c_while_the_cell_is_made_leaves_a_whole_log(tmp_path, monkeypatch):
    import hal.sim.cell

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(hal.sim.cell, "make_sim_cell", interrupted)
    path = tmp_path / "run.jsonl"
    code, _, err = run_cli(["run", str(REPO / "trees" / "oracle_tabletop.yaml"), "--log", str(path), "--quiet"])
    assert code == 130 and "interrupted" in err
    events = list(reader := __import__("bt_grasp.tree", fromlist=["RunReader"]).RunReader(path))
    assert [e["event"] for e in events] == ["start", "end"]
    assert reader.result["error"] == "interrupted" and reader.result["ticks"] == 0
    assert run_cli(["replay", str(path)])[0] == 1


def test_ctrl_c_in_setup_leaves_a_whole_log(tmp_path, registry):
    from bt_grasp.tree import RunLog, Runner, RunReader, load_tree

    tree = load_tree(REPO / "trees" / "example.yaml", registry)

    def interrupted(**kwargs):
        raise KeyboardInterrupt

    tree.objects[-1].setup = interrupted
    with RunLog(tmp_path / "run.jsonl") as runlog:
        result = Runner(tree, listeners=[runlog.event]).run()
    assert result.exit_code == 130 and result.ticks == 0
    reader = RunReader(tmp_path / "run.jsonl")
    assert [e["event"] for e in reader] == ["start", "end"] and reader.result["error"] == "interrupted"


def test_sigint_to_a_real_process_as_its_run_starts_leaves_a_whole_log(tmp_path):
    """A real SIGINT the moment the run log appears (the run's start event: the cell is built, the tree about to tick):
    exit 130, and the log replays as a whole run that was interrupted."""
    import subprocess
    import sys
    import time

    path = tmp_path / "run.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "bt_grasp.tools.cli", "run", str(REPO / "trees" / "oracle_tabletop.yaml"), "--quiet",
                             "--log", str(path)], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None and not path.exists():
            time.sleep(0.01)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "Traceback" not in err
    assert proc.returncode == 130, err
    from bt_grasp.tree import RunReader

    reader = RunReader(path)
    kinds = [e["event"] for e in reader]
    assert kinds[0] == "start" and kinds[-1] == "end" and reader.result["error"] == "interrupted"


# ------------------------------------------------------------------ fuzzing

STATUS = st.sampled_from(["SUCCESS", "FAILURE", "RUNNING", "INVALID"])
TEXT = st.text(max_size=8)
JSONISH = st.recursive(st.none() | st.booleans() | st.integers(-10, 10) | st.floats(allow_nan=False, allow_infinity=False) | TEXT,
                       lambda inner: st.lists(inner, max_size=3) | st.dictionaries(TEXT, inner, max_size=3), max_leaves=8)


@st.composite
def valid_logs(draw) -> tuple[list[dict], bool]:
    """A run log as a run writes it: (events, whether it has its end event)."""
    depths = [0]
    for _ in range(draw(st.integers(0, 5))):
        depths.append(draw(st.integers(1, depths[-1] + 1)))
    nodes = [{"path": f"/n{i}", "name": draw(TEXT), "kind": draw(st.sampled_from(["sequence", "behaviour", "retry"])),
              "type": draw(TEXT), "depth": d} for i, d in enumerate(depths)]
    events: list[dict] = [{"event": "start", "tree": draw(TEXT), "file": draw(TEXT), "seed": draw(st.integers(0, 2**32 - 1)),
                           "tick_rate": draw(st.floats(0.01, 1000)), "nodes": nodes,
                           "blackboard": draw(st.dictionaries(TEXT, JSONISH, max_size=3))}]
    time = 0.0
    ticks = draw(st.integers(0, 6))
    for tick in range(1, ticks + 1):
        time += draw(st.floats(0, 10))
        changes = [[n["path"], draw(STATUS), draw(TEXT)] for n in draw(st.lists(st.sampled_from(nodes), max_size=3, unique_by=lambda n: n["path"]))]
        events.append({"event": "tick", "tick": tick, "time": time, "status": changes,
                       "writes": [[draw(TEXT), draw(JSONISH)] for _ in range(draw(st.integers(0, 2)))]})
        if draw(st.booleans()):
            events.append({"event": "fault", "time": time, "device": draw(TEXT), "kind": draw(TEXT), "detail": draw(TEXT)})
    ended = draw(st.booleans())
    if ended:
        status = draw(st.sampled_from(["SUCCESS", "FAILURE", "INVALID"]))
        error = "none" if status == "SUCCESS" else draw(st.sampled_from(["failed", "slip", "timeout", "interrupted", "limit", "exception"]))
        events.append({"event": "end", "result": {"status": status, "error": error, "node": draw(TEXT), "message": draw(TEXT), "ticks": ticks,
                                                   "time": time + draw(st.floats(0, 1)), "exceptions": []}})
    return events, ended


def replay(tmp_path: Path, text: str | bytes) -> tuple[int, str, str]:
    path = tmp_path / "fuzz.jsonl"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    code, out, err = run_cli(["replay", str(path), "--colour", "never"], seconds=20)
    assert "Traceback" not in err and "internal error" not in err, err
    return code, out, err


FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@FUZZ
@given(log_=valid_logs())
def test_a_valid_log_replays_with_0_or_1(tmp_path, log_):
    events, ended = log_
    code, out, err = replay(tmp_path, lines(*events))
    success = ended and events[-1]["result"]["status"] == "SUCCESS"
    assert code == (0 if success else 1), err
    assert ended or "cut short" in err
    if ended:
        assert out.splitlines()[-1].startswith("result: ")
    assert all(c.isprintable() for line in out.splitlines() for c in line)  # nothing of the log can drive the terminal


def _mutations():
    """Ways to make a valid log invalid, each (a function of the events) -> text; every one must exit 2."""
    return st.sampled_from([
        ("drop the start", lambda ev, d: lines(*ev[1:])),
        ("two starts", lambda ev, d: lines(ev[0], *ev)),
        ("garbage line", lambda ev, d: lines(*ev[: d(1, len(ev))], "{not json", *ev[d(1, len(ev)):])),
        ("event after the end", lambda ev, d: lines(*ev, ev[-1]) if ev[-1]["event"] == "end" else lines(*ev, {"event": "end"})),
        ("unknown kind", lambda ev, d: lines(*ev[: d(1, len(ev))], {"event": "tick!"}, *ev[d(1, len(ev)):])),
        ("a field of the wrong kind", lambda ev, d: lines(*_retype(ev, d))),
        ("a field missing", lambda ev, d: lines(*_drop_field(ev, d))),
    ])


WRONG = {"tick": "seven", "time": "later", "status": "RUNNING", "writes": {}, "nodes": "root", "tick_rate": 0, "seed": -0.5,
         "blackboard": [], "result": "SUCCESS", "device": 3, "kind": None, "detail": 4.5, "tree": [], "file": {}}


def _retype(events: list[dict], d) -> list[dict]:
    i = d(0, len(events) - 1)
    fields = [k for k in events[i] if k in WRONG]
    if not fields:
        return [{"event": "end"}, *events]  # (no such field: make it invalid another way)
    out = list(events)
    key = fields[d(0, len(fields) - 1)]
    out[i] = {**events[i], key: WRONG[key]}
    return out


def _drop_field(events: list[dict], d) -> list[dict]:
    i = d(0, len(events) - 1)
    fields = [k for k in events[i] if k not in ("event", "detail")]
    out = [dict(e) for e in events]
    if not fields:
        return [{"event": "end"}, *events]
    out[i].pop(fields[d(0, len(fields) - 1)])
    return out


@FUZZ
@given(log_=valid_logs(), mutation=_mutations(), data=st.data())
def test_an_invalid_log_is_exit_2_with_its_line(tmp_path, log_, mutation, data):
    events, _ = log_
    name, mutate = mutation

    def d(lo: int, hi: int) -> int:
        return data.draw(st.integers(lo, max(lo, hi)))

    code, out, err = replay(tmp_path, mutate(events, d))
    assert code == 2, f"{name}: exit {code}: {err}"
    assert err.startswith("bt-grasp: cannot replay: ") and "fuzz.jsonl" in err and out == "", err


@FUZZ
@given(data=st.binary(max_size=300) | st.text(max_size=300).map(lambda t: t.encode("utf-8", "surrogatepass")))
def test_random_bytes_never_raise(tmp_path, data):
    code, _, err = replay(tmp_path, data)
    assert code in (1, 2) and err


@FUZZ
@given(values=st.lists(JSONISH | st.dictionaries(st.sampled_from(["event", "tick", "time", "status", "writes", "result", "nodes"]),
                                                  JSONISH | st.sampled_from(["start", "tick", "end", "fault"]), max_size=6), max_size=5))
def test_random_json_lines_never_raise(tmp_path, values):
    code, _, err = replay(tmp_path, "".join(json.dumps(v) + "\n" for v in values))
    assert code in (0, 1, 2)
