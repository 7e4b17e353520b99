"""The web view in a real browser (Debian's headless chromium through chromedriver and selenium): the page made by
``bt-grasp view`` from a real run's log is stepped with its own controls (arrow keys, buttons, the slider), and the
statuses, feedback, tick and clock it shows are the log's at that tick, computed here from the JSONL; a decision
picture of a tick is shown from its data: URI; the live page of ``bt-grasp run --serve`` follows a run to its end.  Skipped only when chromium or chromedriver is not installed
(``.ci/run`` installs them)."""

from __future__ import annotations

import io
import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from PIL import Image

from bad_inputs import run_cli
from bt_grasp.tree.runlog import read_events
from conftest import REPO

CHROMIUM, CHROMEDRIVER = shutil.which("chromium"), shutil.which("chromedriver")
pytestmark = pytest.mark.skipif(not (CHROMIUM and CHROMEDRIVER), reason="needs Debian's chromium and chromium-driver (apt-get install chromium chromium-driver)")


def expected_states(log: Path) -> tuple[list[str], list[dict[str, Any]]]:
    """The paths of the log's nodes, and for each tick (0: the start) every node's (status, feedback), from the JSONL."""
    events = list(read_events(log))
    paths = [n["path"] for n in events[0]["nodes"]]
    state = {p: ("INVALID", "") for p in paths}
    states = [{"tick": 0, "time": None, "nodes": dict(state), "changes": 0}]
    for event in events:
        if event["event"] == "tick":
            for path, status, feedback in event["status"]:
                state[path] = (status, feedback)
            states.append({"tick": event["tick"], "time": event["time"], "nodes": dict(state), "changes": len(event["status"])})
    return paths, states


@pytest.fixture(scope="module")
def browser():
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for argument in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--window-size=1400,900"):
        options.add_argument(argument)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.set_page_load_timeout(60)
    driver.set_script_timeout(30)
    try:
        yield driver
    finally:
        driver.quit()


def shown(driver: Any) -> dict[str, Any]:
    """What the page shows: the tick and clock labels, and each node's status and feedback by its place in the tree."""
    return driver.execute_script("""
        var nodes = {};
        document.querySelectorAll('#tree g.node').forEach(function (g) {
          var fb = g.querySelector('text.feedback');
          nodes[g.getAttribute('data-index')] = [g.getAttribute('data-status'), fb ? fb.textContent : null];
        });
        return {tick: document.body.getAttribute('data-tick'), tickLabel: document.getElementById('tick-label').textContent,
                time: document.getElementById('time-label').textContent, nodes: nodes,
                changes: document.querySelectorAll('#changes tr').length};
    """)


def check(driver: Any, paths: list[str], expected: dict[str, Any], last: int) -> None:
    page = shown(driver)
    assert page["tick"] == str(expected["tick"])
    if expected["tick"]:
        assert page["tickLabel"] == f"tick {expected['tick']} of {last}" and page["time"] == f"t = {expected['time']:.3f} s"
    assert page["changes"] == expected["changes"]
    for i, path in enumerate(paths):
        status, feedback = expected["nodes"][path]
        got_status, got_feedback = page["nodes"][str(i)]
        assert got_status == status, f"tick {expected['tick']}: {path} shows {got_status}, the log says {status}"
        assert got_feedback == feedback or (got_feedback.endswith("…") and feedback.startswith(got_feedback[:-1])), (path, got_feedback, feedback)


def test_stepping_the_page_shows_the_logs_statuses_at_each_tick(tmp_path: Path, browser):
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    log, html = tmp_path / "run.jsonl", tmp_path / "run.html"
    assert run_cli(["run", str(REPO / "trees" / "example.yaml"), "--log", str(log), "--quiet"])[0] == 0
    assert run_cli(["view", str(log), "-o", str(html)])[0] == 0
    paths, states = expected_states(log)
    last = states[-1]["tick"]
    browser.get(html.as_uri())
    check(browser, paths, states[0], last)  # the start: nothing ticked
    body = browser.find_element(By.TAG_NAME, "body")
    for _ in range(3):
        body.send_keys(Keys.ARROW_RIGHT)
    check(browser, paths, states[3], last)
    browser.find_element(By.ID, "next").click()
    check(browser, paths, states[4], last)
    browser.find_element(By.ID, "prev").click()
    browser.find_element(By.ID, "prev").click()
    check(browser, paths, states[2], last)
    body.send_keys(Keys.END)
    check(browser, paths, states[-1], last)
    assert "SUCCESS" in browser.find_element(By.ID, "run-result").text
    browser.execute_script("var s = document.getElementById('slider'); s.value = '5'; s.dispatchEvent(new Event('input'));")
    check(browser, paths, states[5], last)
    # a node's parameters and ports, on click
    index = paths.index("/demo/choose_target")
    browser.find_element(By.CSS_SELECTOR, f'#tree g.node[data-index="{index}"]').click()
    detail = browser.find_element(By.ID, "node-detail").text
    assert "/demo/choose_target" in detail and "CopyBlackboard" in detail and "/target" in detail and "/chosen" in detail


def test_a_ticks_decision_picture_and_fault_are_shown(tmp_path: Path, browser):
    from selenium.webdriver.common.by import By

    image = io.BytesIO()
    Image.new("RGB", (64, 48), "orange").save(image, format="PNG")
    (tmp_path / "pics").mkdir()
    (tmp_path / "pics" / "decision.png").write_bytes(image.getvalue())
    nodes = [{"path": "/demo", "name": "demo", "kind": "sequence", "type": "sequence", "depth": 0},
             {"path": "/demo/a", "name": "a", "kind": "behaviour", "type": "SucceedAfter", "depth": 1}]
    events = [{"event": "start", "tree": "demo", "file": "demo.yaml", "seed": 0, "tick_rate": 10.0, "nodes": nodes, "blackboard": {}},
              {"event": "tick", "tick": 1, "time": 0.0, "status": [["/demo", "RUNNING", ""], ["/demo/a", "RUNNING", "1 of 2"]], "writes": []},
              {"event": "fault", "time": 0.05, "device": "camera", "kind": "dropped_frame", "detail": "1 frame"},
              {"event": "tick", "tick": 2, "time": 0.1, "status": [["/demo/a", "RUNNING", "2 of 2"]], "writes": [["/seen", 2]]},
              {"event": "picture", "tick": 2, "time": 0.1, "node": "/demo/a", "file": "pics/decision.png"},
              {"event": "picture", "tick": 2, "time": 0.1, "node": "/demo/a", "file": "pics/gone.png"},
              {"event": "tick", "tick": 3, "time": 0.2, "status": [["/demo", "SUCCESS", ""], ["/demo/a", "SUCCESS", "done"]], "writes": []},
              {"event": "end", "result": {"status": "SUCCESS", "error": "none", "node": "", "message": "", "ticks": 3, "time": 0.2, "exceptions": []}}]
    log, html = tmp_path / "run.jsonl", tmp_path / "run.html"
    log.write_text("".join(json.dumps(e) + "\n" for e in events))
    assert run_cli(["view", str(log), "-o", str(html)])[0] == 0
    browser.get(html.as_uri())
    for _ in range(2):
        browser.find_element(By.ID, "next").click()
    assert browser.find_element(By.TAG_NAME, "body").get_attribute("data-tick") == "2"
    assert "camera dropped_frame" in browser.find_element(By.ID, "events").text  # the fault belongs to the tick in flight
    size = browser.execute_script("var i = document.querySelector('#pictures img'); return [i.complete, i.naturalWidth, i.naturalHeight];")
    assert size == [True, 64, 48]
    assert "picture missing: no such file" in browser.find_element(By.ID, "pictures").text
    blackboard = browser.find_element(By.ID, "blackboard").text
    assert "/seen" in blackboard and "tick 2" in blackboard
    browser.find_element(By.ID, "next").click()
    assert "the last, of tick 2" in browser.find_element(By.ID, "pictures").text


def test_the_live_page_follows_the_run_to_its_end(tmp_path: Path, browser):
    """``bt-grasp run --serve``: the page opened while the run goes on (2 ticks a second on the wall clock) follows it to
    its last tick and shows what the run's log holds there; Ctrl-C then ends the command with the run's own code."""
    import re
    import signal
    import subprocess
    import sys
    import time

    from selenium.webdriver.common.by import By

    log = tmp_path / "run.jsonl"
    process = subprocess.Popen([sys.executable, "-m", "bt_grasp.tools.cli", "run", str(REPO / "trees" / "example.yaml"), "--realtime",
                                "--tick-rate", "2", "--serve", "0", "--quiet", "--log", str(log)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        url = re.search(r"http://127\.0\.0\.1:\d+/", process.stderr.readline()).group(0)
        browser.get(url)
        deadline = time.monotonic() + 60
        while "SUCCESS" not in browser.find_element(By.ID, "run-result").text:
            assert time.monotonic() < deadline, browser.find_element(By.ID, "run-result").text
            time.sleep(0.2)
        paths, states = expected_states(log)
        check(browser, paths, states[-1], states[-1]["tick"])
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=30) == 0
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
        process.stderr.close()
