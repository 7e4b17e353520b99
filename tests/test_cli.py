"""The bt-grasp command: exit codes, validate, show, behaviours, replay, perf, Ctrl-C."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from bt_grasp.tools.cli import main
from conftest import REPO

EXAMPLE = str(REPO / "trees" / "example.yaml")


def test_run_succeeds_with_exit_code_0(capsys):
    assert main(["run", EXAMPLE, "--colour", "never"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("   0.000 s  INVALID -> RUNNING  /demo\n") and "\033[" not in out


def test_run_failure_is_exit_code_1(capsys, write_tree):
    path = write_tree("root:\n  behaviour: Fail\n  params: {code: no_grasp, message: nothing to hold}\n")
    assert main(["run", str(path), "--quiet"]) == 1
    assert capsys.readouterr().out == "result: FAILURE [no_grasp] at /Fail: nothing to hold (1 tick, t=0.000 s)\n"


def test_bad_input_is_exit_code_2(capsys, write_tree):
    path = write_tree("root:\n  behaviour: Nope\n")
    assert main(["run", str(path)]) == 2
    assert "unknown behaviour 'Nope'" in capsys.readouterr().err
    assert main(["run", EXAMPLE, "--set", "novalue"]) == 2
    assert main(["run", EXAMPLE, "--tick-rate", "0"]) == 2


def test_set_overrides_initial_blackboard(capsys):
    # with a mug the check succeeds, the settle subtree is skipped, and the guard on /settled fails
    assert main(["run", EXAMPLE, "--quiet", "--set", "target=mug"]) == 1
    assert capsys.readouterr().out == "result: FAILURE [failed] at /demo/only_if_settled: guard false: /settled == True (3 ticks, t=0.200 s)\n"


def test_validate_reports_on_stderr(capsys, write_tree):
    bad = write_tree("root:\n  sequence: s\n  children: []\n", "bad.yaml")
    assert main(["validate", EXAMPLE]) == 0
    assert main(["validate", EXAMPLE, str(bad)]) == 2
    captured = capsys.readouterr()
    assert f"{bad}:3:13: /s: a selector" not in captured.err
    assert f"{bad}:3:13: /s: a sequence needs 'children:'" in captured.err
    assert captured.out.count(": ok") == 2


def test_show_text_and_dot(capsys):
    assert main(["show", EXAMPLE]) == 0
    assert capsys.readouterr().out.startswith("demo (sequence)  memory=True\n  choose_target (CopyBlackboard)")
    assert main(["show", "--dot", EXAMPLE]) == 0
    dot = capsys.readouterr().out
    assert dot.startswith("digraph tree {") and "n0 -> n1;" in dot and dot.rstrip().endswith("}")


def test_behaviours_lists_parameters_and_keys(capsys):
    assert main(["behaviours"]) == 0
    out = capsys.readouterr().out
    assert "SucceedAfter: Stay RUNNING for a number of ticks, then succeed." in out
    assert "    reads  source (key, default None)  -- the key read" in out


def test_replay_prints_what_run_printed(capsys, tmp_path):
    log = str(tmp_path / "run.jsonl")
    assert main(["run", EXAMPLE, "--log", log]) == 0
    live = capsys.readouterr().out
    assert main(["replay", log]) == 0
    assert capsys.readouterr().out == live
    assert main(["replay", str(tmp_path / "missing.jsonl")]) == 2


def test_perf_json_is_one_object(capsys):
    assert main(["perf", "--json", "--quick"]) == 0
    figures = json.loads(capsys.readouterr().out)
    executive = figures["executive"]
    assert executive["nodes"] == 50 and executive["executive_ticks_per_s"] > 0 and executive["cost_ratio_vs_same_nodes"] > 0


def test_ctrl_c_terminates_the_tree_and_exits_cleanly(write_tree, tmp_path):
    path = write_tree("root:\n  behaviour: SucceedAfter\n  params: {ticks: 100000}\n")
    log = tmp_path / "run.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "bt_grasp.tools.cli", "run", str(path), "--realtime", "--quiet", "--log", str(log)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    deadline = time.monotonic() + 60
    while not (log.exists() and '"event":"tick"' in log.read_text().replace(" ", "")) and time.monotonic() < deadline:  # the run is ticking
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert "result: INVALID [interrupted]" in out
    last = json.loads(log.read_text().splitlines()[-1])
    assert last["event"] == "end" and last["result"]["error"] == "interrupted"


def test_sim_snapshot_writes_the_images(tmp_path, capsys):
    import numpy as np

    assert main(["sim", "snapshot", "--scene", "printer", "--seed", "3", "--target", "vase", "--out", str(tmp_path)]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["depth.npy", "depth.png", "overview.png", "rgb.png"]
    depth = np.load(tmp_path / "depth.npy")
    assert depth.shape == (480, 640) and depth.dtype == np.float32 and (depth > 0).mean() > 0.5
    assert "scene printer, seed 3: vase" in capsys.readouterr().out
    assert main(["sim", "snapshot", "--scene", "nowhere", "--out", str(tmp_path)]) == 2
    assert main(["sim", "snapshot", "--objects", str(tmp_path / "none"), "--out", str(tmp_path)]) == 2


def test_bench_refuses_bad_input(tmp_path, capsys, write_tree):
    bad = write_tree("root:\n  behaviour: Nope\n")
    assert main(["bench", "--out", str(tmp_path)]) == 2
    assert main(["bench", "--tree", str(bad), "--out", str(tmp_path)]) == 2
    assert main(["bench", "--tree", EXAMPLE, "--scene", "nowhere", "--out", str(tmp_path)]) == 2
    assert main(["bench", "--tree", EXAMPLE, "--classes", "teapot", "--out", str(tmp_path)]) == 2
    assert main(["bench", "--tree", EXAMPLE, "--objects", "random:0", "--out", str(tmp_path)]) == 2
    assert main(["bench", "--tree", EXAMPLE, "--sweep", "samples=", "--out", str(tmp_path)]) == 2
    assert main(["bench", "--tree", EXAMPLE, "--sweep", "nope=1,2", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "bench needs --tree" in err and "unknown behaviour 'Nope'" in err and "unknown class(es) teapot" in err
    assert "--sweep takes NAME=V1,V2" in err and "nope" in err


def test_run_in_the_simulated_cell(capsys):
    code = main(["run", str(REPO / "trees" / "oracle_tabletop.yaml"), "--scene", "tabletop", "--target", "nozzle", "--seed", "1", "--quiet"])
    out = capsys.readouterr().out
    assert code == 0 and out.startswith("result: SUCCESS")


def test_run_takes_the_scene_the_tree_names(capsys):
    code = main(["run", str(REPO / "trees" / "oracle_printer.yaml"), "--target", "vase", "--quiet"])
    captured = capsys.readouterr()
    assert code == 0 and captured.out.startswith("result: SUCCESS")
    assert "in the simulated printer cell" in captured.err


def test_every_shipped_weights_file_has_a_model_card_with_its_facts(tmp_path):
    import yaml

    from bt_grasp.tools.model_card import card_path, write_model_card

    for weights in sorted((REPO / "weights").glob("*.pt")):
        text = card_path(weights).read_text()
        _, head, body = text.split("---\n", 2)
        card = yaml.safe_load(head)
        assert card["weights"] == weights.name and card["command"].startswith("bt-grasp train ")
        assert card["data"] and card["time"]["train_seconds"] > 0 and card["metrics"], weights.name
        assert "## Data" in body and "## Metrics" in body
        assert f"![Training curves of {weights.name}]({weights.name}.png)" in body and (weights.parent / f"{weights.name}.png").is_file()
    data = tmp_path / "data"
    data.mkdir()
    (data / "meta.json").write_text('{"images": 3, "seed": 1}')
    (tmp_path / "w.pt").write_bytes(b"x")
    history = [{"epoch": 1, "loss": 0.5}, {"epoch": 2, "loss": 0.4}]
    card = write_model_card(tmp_path / "w.pt", "A network", data, {"train_seconds": 1.5, "map50": 0.5, "history": history})
    head = yaml.safe_load(card.read_text().split("---\n")[1])
    assert head["data"] == [{"folder": str(data), "settings": {"images": 3, "seed": 1}}] and head["metrics"] == {"train_seconds": 1.5, "map50": 0.5}
    assert "![Training curves of w.pt](w.pt.png)" in card.read_text() and (tmp_path / "w.pt.png").is_file()
