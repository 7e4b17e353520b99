"""The web view of a run: ``bt-grasp view`` writes one self-contained page whose data is the log's events (escaped so
that nothing of a run can close its script), with the decision pictures put in (a missing one said as missing); bad
logs are exit 2 at their line; the live server (``bt-grasp run --serve``) hands out the page, the events and the
pictures, and a port in use is exit 2.  The page's script itself is driven in a browser by test_view_browser.py."""

from __future__ import annotations

import base64
import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from bad_inputs import run_cli
from bt_grasp.tools.view import script_json
from bt_grasp.tools.view import server as live
from bt_grasp.tree import Runner
from bt_grasp.tree.loader import NodeInfo, load_tree
from bt_grasp.tree.runlog import read_events
from conftest import REPO

EXAMPLE = str(REPO / "trees" / "example.yaml")
PNG = b"\x89PNG\r\n\x1a\n" + b"\x00" * 24
HOSTILE = "</script><script>window.pwned = 1</script><!--"
NODES = [
    {"path": "/demo", "name": "demo", "kind": "sequence", "type": "sequence", "depth": 0},
    {"path": f"/demo/{HOSTILE}", "name": HOSTILE, "kind": "behaviour", "type": "SucceedAfter", "depth": 1, "attrs": {"x": HOSTILE}},
]
START = {"event": "start", "tree": "demo", "file": "demo.yaml", "seed": 0, "tick_rate": 10.0, "nodes": NODES, "blackboard": {"/k": HOSTILE}}
END = {"event": "end", "result": {"status": "SUCCESS", "error": "none", "node": "", "message": "", "ticks": 2, "time": 0.1, "exceptions": []}}


def tick(number: int, status: list, writes: list | None = None) -> dict:
    return {"event": "tick", "tick": number, "time": round(0.1 * (number - 1), 9), "status": status, "writes": writes or []}


def write_log(path: Path, *events: dict) -> Path:
    path.write_text("".join(json.dumps(e) + "\n" for e in events))
    return path


def page_data(html: str) -> dict:
    found = re.search(r'<script type="application/json" id="run-data">(.*?)</script>', html, re.S)
    assert found is not None
    return json.loads(found.group(1))


def test_script_json_cannot_close_the_script_or_open_a_comment():
    value = {"a": HOSTILE, "b": "x & y > z", "c": "\u2028"}
    text = script_json(value)
    assert "<" not in text and ">" not in text and "&" not in text and "\u2028" not in text
    assert json.loads(text) == value


def test_view_writes_one_self_contained_page_holding_the_logs_events(tmp_path: Path):
    log, html = tmp_path / "run.jsonl", tmp_path / "out" / "run.html"
    assert run_cli(["run", EXAMPLE, "--log", str(log), "--quiet"])[0] == 0
    code, out, err = run_cli(["view", str(log), "-o", str(html)])
    assert code == 0 and out == "" and f"view: {html} (7 ticks, 0 decision pictures;" in err
    page = html.read_text()
    assert page_data(page)["events"] == list(read_events(log)) and page_data(page)["live"] is False
    # nothing fetched: the only address is the SVG namespace; no links, no external scripts, styles or images
    assert re.findall(r"https?://[^\s\"'<>]*", page) == ["http://www.w3.org/2000/svg"]
    assert "<link" not in page and "@import" not in page and "url(" not in page and re.search(r"<script[^>]*\bsrc=", page) is None
    svg = re.search(r"<svg .*?</svg>", page, re.S)
    assert svg is not None and len(ET.fromstring(svg.group(0)).findall(".//{http://www.w3.org/2000/svg}g[@data-index]")) == len(next(read_events(log))["nodes"])
    assert sorted(p.name for p in html.parent.iterdir()) == ["run.html"]


def test_hostile_names_feedback_and_values_stay_data(tmp_path: Path):
    log = write_log(tmp_path / "run.jsonl", START, tick(1, [["/demo", "RUNNING", HOSTILE], [f"/demo/{HOSTILE}", "RUNNING", HOSTILE]],
                                                        [["/k", HOSTILE]]), tick(2, [["/demo", "SUCCESS", ""]]), END)
    html = tmp_path / "run.html"
    assert run_cli(["view", str(log), "-o", str(html)])[0] == 0
    page = html.read_text()
    assert page.count("<script") == 2 and page.count("</script>") == 2 and "<script>window.pwned" not in page
    assert "<!--" not in page.split('id="run-data">', 1)[1]
    assert page_data(page)["events"] == list(read_events(log))
    svg = re.search(r"<svg .*?</svg>", page, re.S)
    assert svg is not None and ET.fromstring(svg.group(0)).find(".//{http://www.w3.org/2000/svg}script") is None


def test_pictures_are_put_in_and_a_missing_one_is_said(tmp_path: Path):
    (tmp_path / "run_files").mkdir()
    (tmp_path / "run_files" / "decision.png").write_bytes(PNG)
    (tmp_path / "notes.txt").write_text("not an image")
    pictures = [{"event": "picture", "tick": 1, "time": 0.0, "node": "/demo", "file": "run_files/decision.png"},
                {"event": "picture", "tick": 1, "time": 0.0, "node": "/demo", "file": "run_files/gone.png"},
                {"event": "picture", "tick": 2, "time": 0.1, "node": "/demo", "file": str(tmp_path / "notes.txt")}]
    log = write_log(tmp_path / "run.jsonl", START, tick(1, [["/demo", "RUNNING", ""]]), *pictures[:2],
                    tick(2, [["/demo", "SUCCESS", ""]]), pictures[2], END)
    html = tmp_path / "page.html"
    code, _, err = run_cli(["view", str(log), "-o", str(html)])
    assert code == 0 and "3 decision pictures, 2 missing" in err
    assert "picture 'run_files/gone.png' of tick 1: no such file" in err
    shown = [e for e in page_data(html.read_text())["events"] if e["event"] == "picture"]
    assert shown[0]["src"] == "data:image/png;base64," + base64.b64encode(PNG).decode()
    assert shown[1]["missing"] == "no such file" and "src" not in shown[1]
    assert shown[2]["missing"] == "not a PNG or JPEG image"


def test_a_log_cut_short_is_viewed_up_to_there_with_exit_1(tmp_path: Path):
    log = write_log(tmp_path / "run.jsonl", START, tick(1, [["/demo", "RUNNING", ""]]))
    code, _, err = run_cli(["view", str(log), "-o", str(tmp_path / "run.html")])
    assert code == 1 and "was cut short: no end event after line 2" in err
    assert page_data((tmp_path / "run.html").read_text())["cut_short"] == "cut short: no end event after line 2"


@pytest.mark.parametrize("make, out, message", [
    (lambda d: write_log(d / "run.jsonl", START, {"event": "tick"}), "{d}/x.html", "{d}/run.jsonl:2: tick event has no 'tick'"),
    (lambda d: (d / "run.jsonl").write_text(json.dumps(START) + "\n{oops\n" + json.dumps(END) + "\n") and d / "run.jsonl",
     "{d}/x.html", "{d}/run.jsonl:2: not a JSON line"),
    (lambda d: d / "none.jsonl", "{d}/x.html", "{d}/none.jsonl: no such file"),
    (lambda d: write_log(d / "run.jsonl", START, END), "{d}/run.jsonl", "one of the command's input files"),
    (lambda d: write_log(d / "run.jsonl", START, END), "{d}", "is a folder, not a file"),
])
def test_view_refuses_bad_input_with_exit_2(tmp_path: Path, make, out: str, message: str):
    log = make(tmp_path)
    code, stdout, err = run_cli(["view", str(log), "-o", out.format(d=tmp_path)])
    assert code == 2 and message.format(d=tmp_path) in err and err.count("\n") == 1 and stdout == ""
    assert not (tmp_path / "x.html").exists()


def get(url: str) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=10) as answer:
            return answer.status, answer.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def test_live_view_serves_the_page_and_the_runs_events(registry, monkeypatch):
    tree = load_tree(REPO / "trees" / "example.yaml", registry)
    view = live.LiveView(tree.nodes, title="example — live", base=REPO, port=0)
    url = view.start()
    try:
        assert url.startswith("http://127.0.0.1:") and not url.endswith(":0/")
        status, body = get(url + "events?since=0")
        assert status == 200 and json.loads(body) == {"events": [], "next": 0, "done": False}
        assert page_data(get(url)[1].decode())["live"] is True  # before the start: a page that waits for it
        seen: list[dict] = []
        result = Runner(tree, listeners=[view, seen.append]).run()
        assert result.status == "SUCCESS"
        answer = json.loads(get(url + "events?since=0")[1])
        assert answer == {"events": json.loads(json.dumps(seen)), "next": len(seen), "done": True}
        assert json.loads(get(url + f"events?since={len(seen) - 1}")[1])["events"] == [json.loads(json.dumps(seen[-1]))]
        data = page_data(get(url)[1].decode())
        assert data["events"] == json.loads(json.dumps(seen)) and data["live"] is False  # the whole finished run
        monkeypatch.setattr(live, "MAX_EVENTS_PER_ANSWER", 3)
        assert json.loads(get(url + "events?since=2")[1])["next"] == 5 and not json.loads(get(url + "events?since=2")[1])["done"]
        assert get(url + "events?since=-1")[0] == 400 and get(url + "events?since=x")[0] == 400
        assert get(url + "picture/0")[0] == 404 and get(url + "nothing")[0] == 404
    finally:
        view.close()
    with socket.create_server(("127.0.0.1", int(url.rsplit(":", 1)[1].strip("/")))):
        pass  # the port was released


def test_live_view_hands_out_a_pictures_file(tmp_path: Path):
    (tmp_path / "pics").mkdir()
    (tmp_path / "pics" / "a.png").write_bytes(PNG)
    view = live.LiveView([NodeInfo.from_dict(n) for n in NODES], title="t", base=tmp_path, port=0)
    url = view.start()
    try:
        for event in (START, tick(1, [["/demo", "RUNNING", ""]]), {"event": "picture", "tick": 1, "time": 0.0, "node": "/demo", "file": "pics/a.png"},
                      {"event": "picture", "tick": 1, "time": 0.0, "node": "/demo", "file": "pics/b.png"}):
            view(event)
        events = json.loads(get(url + "events?since=2")[1])["events"]
        assert [e["src"] for e in events] == ["picture/2", "picture/3"]
        assert get(url + "picture/2") == (200, PNG)
        assert get(url + "picture/3") == (404, b"no such file")
    finally:
        view.close()


def test_serve_on_a_port_in_use_is_exit_2():
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        code, out, err = run_cli(["run", EXAMPLE, "--serve", str(port), "--quiet"])
    assert code == 2 and err == f"bt-grasp: --serve {port}: port {port} of 127.0.0.1 is in use (give another, or 0 for any free port)\n"


@pytest.mark.parametrize("value", ["-1", "65536", "http"])
def test_serve_refuses_a_port_that_is_not_one(value: str):
    code, _, err = run_cli(["run", EXAMPLE, "--serve", value, "--quiet"])
    assert code == 2 and "--serve" in err


def test_run_serve_serves_the_run_then_the_finished_run_until_ctrl_c(tmp_path: Path):
    """The real command in its own process: the page while it runs, the whole run after its end, exit 0 on Ctrl-C."""
    process = subprocess.Popen([sys.executable, "-m", "bt_grasp.tools.cli", "run", EXAMPLE, "--serve", "0", "--quiet", "--log", str(tmp_path / "run.jsonl")],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    try:
        lines = []
        deadline = time.monotonic() + 60
        while not any("has ended" in line for line in lines):
            assert time.monotonic() < deadline and process.poll() is None, lines
            lines.append(process.stderr.readline())
        url = re.search(r"http://127\.0\.0\.1:\d+/", lines[0]).group(0)
        answer = json.loads(get(url + "events?since=0")[1])
        assert answer["done"] and answer["events"] == list(read_events(tmp_path / "run.jsonl"))
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=30) == 0
        assert process.stdout.read() == "result: SUCCESS (7 ticks, t=0.600 s)\n"
    finally:
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
        process.stdout.close()
        process.stderr.close()
