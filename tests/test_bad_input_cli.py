"""Bad input on the command line: numeric options, option values of the wrong kind, options that need another, and
output paths.  Every case fails before any work (no tree ticked in a cell, no simulated pick, no bench), exit 2, with a
message that names the option (argparse's own ``argument --OPTION:`` or ``bt-grasp: --OPTION ...``).

The harness (``tests/bad_inputs.py``) writes each case's files into a fresh folder (``{tmp}``) and runs it in this
process under a time limit.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
from contextlib import redirect_stderr, redirect_stdout

import pytest

from bad_inputs import Bad, check, ids, run_cli
from conftest import REPO

EX = str(REPO / "trees" / "example.yaml")
PICK = str(REPO / "trees" / "pick_tabletop.yaml")
ORACLE = str(REPO / "trees" / "oracle_tabletop.yaml")
CELL = str(REPO / "hal" / "real" / "example_cell.yaml")
SOME_FILE = {"f.txt": "not a folder\n"}


def opt(name: str, command: tuple[str, ...], option: str, value: str, why: str = "") -> Bad:
    """A numeric option given a value it cannot take: argparse names the option and says what it must be."""
    argv = (*command, f"{option}={value}") if value.startswith("-") and not value[1:2].isdigit() else (*command, option, value)
    return Bad("cli", name, argv, rf"argument {option}: must be .*{why}.*got '{_re(value)}'")


def _re(text: str) -> str:
    import re

    return re.escape(text)


RUN = ("run", EX, "--quiet")
BENCH = ("bench", "--tree", EX, "--out", "{tmp}/bench")
SNAP = ("sim", "snapshot", "--out", "{tmp}/snap")
PARTS = ("sim", "parts", "--out", "{tmp}/parts")
GRASPS = ("dataset", "grasps", "--out", "{tmp}/ds")
DETECT = ("dataset", "detection", "--out", "{tmp}/ds")
TRIALS = ("dataset", "grasp-trials", "--out", "{tmp}/ds")
TRAIN = ("train", "ggcnn", "--data", "{tmp}", "--out", "{tmp}/w.pt")
TRAIN_DET = ("train", "detector", "--data", "{tmp}", "--out", "{tmp}/w.pt")
SOAK = ("scenario", "--random", "1")
RECORD = ("calibrate", "record", "--cell", CELL, "--out", "{tmp}/cal")

NUMBERS = [
    # run
    opt("run-tick-rate-nan", RUN, "--tick-rate", "nan", "finite"),
    opt("run-tick-rate-inf", RUN, "--tick-rate", "inf"),
    opt("run-tick-rate-minus-inf", RUN, "--tick-rate", "-inf"),
    opt("run-tick-rate-zero", RUN, "--tick-rate", "0", "from 0.01 to 1000"),
    opt("run-tick-rate-tiny", RUN, "--tick-rate", "1e-9"),
    opt("run-tick-rate-negative", RUN, "--tick-rate", "-1"),
    opt("run-tick-rate-huge", RUN, "--tick-rate", "1e9", "to 1000"),
    opt("run-tick-rate-overflow", RUN, "--tick-rate", "1e999"),
    opt("run-tick-rate-text", RUN, "--tick-rate", "fast"),
    opt("run-tick-rate-empty", RUN, "--tick-rate", ""),
    opt("run-max-ticks-negative", RUN, "--max-ticks", "-1", "at least 1"),
    opt("run-max-ticks-zero", RUN, "--max-ticks", "0"),
    opt("run-max-ticks-fraction", RUN, "--max-ticks", "2.5", "whole"),
    opt("run-max-ticks-exponent", RUN, "--max-ticks", "1e3", "whole"),
    opt("run-max-ticks-hex", RUN, "--max-ticks", "0x10", "whole"),
    opt("run-max-time-nan", RUN, "--max-time", "nan"),
    opt("run-max-time-inf", RUN, "--max-time", "inf"),
    opt("run-max-time-zero", RUN, "--max-time", "0"),
    opt("run-max-time-negative", RUN, "--max-time", "-5"),
    opt("run-light-above-one", ("run", EX, "--scene", "tabletop"), "--light", "2", "from 0 to 1"),
    opt("run-light-negative", ("run", EX, "--scene", "tabletop"), "--light", "-0.1"),
    opt("run-light-nan", ("run", EX, "--scene", "tabletop"), "--light", "nan"),
    opt("run-seed-negative", RUN, "--seed", "-1", "from 0 to 4294967295"),
    opt("run-seed-too-large", RUN, "--seed", str(2**64)),
    opt("run-seed-fraction", RUN, "--seed", "1.5"),
    opt("run-seed-text", RUN, "--seed", "abc"),
    opt("run-speed-zero", ("run", EX, "--cell", CELL), "--speed", "0"),
    opt("run-speed-above-one", ("run", EX, "--cell", CELL), "--speed", "1.5", "at most 1"),
    opt("run-speed-nan", ("run", EX, "--cell", CELL), "--speed", "nan"),
    # bench
    opt("bench-max-time-negative", BENCH, "--max-time", "-1"),
    opt("bench-max-time-nan", BENCH, "--max-time", "nan"),
    opt("bench-trials-zero", BENCH, "--trials-per-object", "0", "from 1"),
    opt("bench-trials-negative", BENCH, "--trials-per-object", "-3"),
    opt("bench-seed-negative", BENCH, "--seed", "-1"),
    opt("bench-workers-zero", BENCH, "--workers", "0", "from 1"),
    opt("bench-workers-negative", BENCH, "--workers", "-2"),
    opt("bench-workers-text", BENCH, "--workers", "two"),
    opt("bench-time-limit-zero", BENCH, "--time-limit", "0"),
    opt("bench-time-limit-inf", BENCH, "--time-limit", "inf"),
    opt("bench-retries-negative", BENCH, "--retries", "-1", "from 0"),
    opt("bench-retries-fraction", BENCH, "--retries", "1.5"),
    # sim
    opt("snapshot-light-two", SNAP, "--light", "2"),
    opt("snapshot-seed-negative", SNAP, "--seed", "-7"),
    opt("parts-seed-negative", PARTS, "--seed", "-1"),
    # dataset
    opt("grasps-images-zero", GRASPS, "--images", "0", "at least 1|from 1"),
    opt("grasps-images-negative", GRASPS, "--images", "-5"),
    opt("grasps-check-negative", GRASPS, "--check", "-1"),
    opt("detection-images-zero", DETECT, "--images", "0"),
    opt("detection-clutter-negative", DETECT, "--clutter", "-1"),
    opt("detection-clutter-huge", DETECT, "--clutter", "100000"),
    opt("detection-own-colours-above-one", DETECT, "--own-colours", "1.5"),
    opt("detection-own-colours-nan", DETECT, "--own-colours", "nan"),
    opt("detection-workers-zero", DETECT, "--workers", "0"),
    opt("trials-zero", TRIALS, "--trials", "0"),
    opt("trials-random-share-negative", TRIALS, "--random-share", "-0.5"),
    opt("trials-seed-negative", TRIALS, "--seed", "-1"),
    # train
    opt("train-epochs-zero", TRAIN, "--epochs", "0"),
    opt("train-batch-size-zero", TRAIN, "--batch-size", "0"),
    opt("train-lr-zero", TRAIN, "--lr", "0"),
    opt("train-lr-nan", TRAIN, "--lr", "nan"),
    opt("train-lr-huge", TRAIN, "--lr", "10"),
    opt("train-seed-negative", TRAIN, "--seed", "-1"),
    opt("train-width-zero", TRAIN_DET, "--width", "0"),
    # scenario, calibrate
    opt("soak-random-zero", ("scenario",), "--random", "0"),
    opt("soak-workers-zero", SOAK, "--workers", "0"),
    opt("soak-max-time-negative", SOAK, "--max-time", "-1"),
    opt("soak-seed-negative", SOAK, "--seed", "-1"),
    opt("record-poses-two", RECORD, "--poses", "2", "from 3"),
    opt("record-poses-negative", RECORD, "--poses", "-1"),
]

VALUES = [
    Bad("cli", "set-list-for-text", (*RUN, "--set", "target=[1,2]"), r"--set target=.*/target is text.*got list"),
    Bad("cli", "set-mapping-for-text", (*RUN, "--set", "target={a: 1}"), r"--set target=.*got mapping"),
    Bad("cli", "set-number-for-text", (*RUN, "--set", "target=3"), r"--set target=3.*text.*got number"),
    Bad("cli", "set-bool-for-text", (*RUN, "--set", "/target=true"), r"--set /target=True.*got bool"),
    Bad("cli", "set-no-equals", (*RUN, "--set", "novalue"), r"--set takes KEY=VALUE, got 'novalue'"),
    Bad("cli", "set-no-key", (*RUN, "--set", "=3"), r"--set takes KEY=VALUE"),
    Bad("cli", "set-bad-yaml", (*RUN, "--set", "x=[unclosed"), r"--set 'x=\[unclosed': value is not valid YAML"),
    Bad("cli", "set-nan", (*RUN, "--set", "x=.nan"), r"--set 'x=.nan': a value may not hold NaN"),
    Bad("cli", "set-nan-in-list", (*RUN, "--set", "x=[1, .inf]"), r"--set .*NaN or infinity"),
    Bad("cli", "set-alias-bomb", (*RUN, "--set", "x=[&a [1, 1, 1], [*a, *a, *a]]"), r"--set .*anchors and aliases .* not taken on the command line"),
    Bad("cli", "set-nested-deep", (*RUN, "--set", "x=" + "[" * 30 + "]" * 30), r"--set .*nested deeper than 20"),
    Bad("cli", "set-control-character", (*RUN, "--set", "target=\x1b[2J"), r"--set 'target=\\x1b\[2J': value is not valid YAML"),
    Bad("cli", "set-twice", (*RUN, "--set", "a=1", "--set", "a=2"), r"--set a: given twice"),
    Bad("cli", "set-yaml-tag", (*RUN, "--set", "x=!!python/object:os.system ls"), r"--set .*not valid YAML"),
    Bad("cli", "param-no-equals", ("run", PICK, "--param", "attempts"), r"--param takes KEY=VALUE"),
    Bad("cli", "param-wrong-type", ("run", PICK, "--param", "attempts=abc"), r"parameter 'attempts' must be int"),
    Bad("cli", "param-unknown", ("run", EX, "--param", "attempts=3"), r"no parameter 'attempts'"),
    Bad("cli", "objects-random-text", ("run", ORACLE, "--objects", "random:abc"), r"--objects random:abc: random:N takes N.*'abc'"),
    Bad("cli", "objects-random-zero", ("run", ORACLE, "--objects", "random:0"), r"--objects random:0: .*at least 1"),
    Bad("cli", "objects-random-negative", ("run", ORACLE, "--objects", "random:-2"), r"--objects random:-2"),
    Bad("cli", "objects-random-empty", ("run", ORACLE, "--objects", "random:"), r"--objects random:"),
    Bad("cli", "objects-random-too-many", ("run", ORACLE, "--objects", "random:100000"), r"--objects random:100000: .*1 to \d+"),
    Bad("cli", "objects-empty", ("run", ORACLE, "--objects", ""), r"--objects: an empty value"),
    Bad("cli", "bench-objects-random-text", (*BENCH, "--objects", "random:x"), r"--objects random:x"),
    Bad("cli", "target-unknown-class", ("run", ORACLE, "--target", "mug"), r"--target 'mug': not a class of the object set"),
    Bad("cli", "target-empty", ("run", ORACLE, "--target", ""), r"--target '': not a class"),
    Bad("cli", "snapshot-target-unknown", (*SNAP, "--target", "mug"), r"--target 'mug': not a class"),
    Bad("cli", "soak-target-unknown", (*SOAK, "--target", "mug"), r"--target 'mug': not a class"),
    Bad("cli", "bench-classes-unknown", (*BENCH, "--classes", "teapot"), r"--classes: unknown class"),
    Bad("cli", "bench-classes-empty-item", (*BENCH, "--classes", "vase,,nozzle"), r"--classes takes class names"),
    Bad("cli", "bench-classes-twice", (*BENCH, "--classes", "vase,vase"), r"--classes takes class names.*each once"),
    Bad("cli", "bench-classes-empty", (*BENCH, "--classes", ""), r"--classes takes class names"),
    Bad("cli", "bench-sweep-no-values", (*BENCH, "--sweep", "samples="), r"--sweep"),
    Bad("cli", "bench-sweep-no-name", (*BENCH, "--sweep", "=1,2"), r"--sweep takes NAME=V1,V2"),
    Bad("cli", "bench-sweep-no-equals", (*BENCH, "--sweep", "samples"), r"--sweep takes NAME=V1,V2"),
    Bad("cli", "bench-sweep-empty", (*BENCH, "--sweep", ""), r"--sweep takes NAME=V1,V2"),
    Bad("cli", "bench-sweep-twice", ("bench", "--tree", PICK, "--out", "{tmp}/b", "--sweep", "attempts=1,1"), r"--sweep .*given twice"),
    Bad("cli", "bench-sweep-and-param", ("bench", "--tree", PICK, "--out", "{tmp}/b", "--sweep", "attempts=1,2", "--param", "attempts=3"),
        r"--sweep .*not also given by --param"),
    Bad("cli", "perf-only-unknown", ("perf", "--only", "nope"), r"--only: unknown section.*'nope'.*known"),
    Bad("cli", "perf-only-twice", ("perf", "--quick", "--only", "executive", "--only", "executive"), r"--only: a section given twice"),
    Bad("cli", "colour-choice", (*RUN, "--colour", "purple"), r"argument --colour.*invalid choice"),
    Bad("cli", "unknown-option", (*RUN, "--tick-rates", "5"), r"unrecognized arguments: --tick-rates"),
    Bad("cli", "unknown-command", ("runn", EX), r"invalid choice: 'runn'"),
]

COMBINATIONS = [
    Bad("combo", "light-without-scene", (*RUN, "--light", "0.5"), r"--light is for the simulated cell: give --scene"),
    Bad("combo", "objects-without-scene", (*RUN, "--objects", "default"), r"--objects is for the simulated cell"),
    Bad("combo", "light-with-real-cell", ("run", EX, "--cell", CELL, "--light", "0.5"), r"--light is for the simulated cell .*not a real one"),
    Bad("combo", "objects-with-real-cell", ("run", EX, "--cell", CELL, "--objects", "random:3"), r"--objects is for the simulated cell"),
    Bad("combo", "speed-without-cell", (*RUN, "--speed", "0.5"), r"--speed is for a real cell \(--cell FILE\)"),
    Bad("combo", "yes-without-cell", (*RUN, "--yes"), r"--yes is for a real cell"),
    Bad("combo", "cell-and-scene", ("run", EX, "--cell", CELL, "--scene", "tabletop"), r"--cell .* and --scene .* exclude each other"),
    Bad("combo", "cell-missing", ("run", EX, "--cell", "{tmp}/nope.yaml"), r"--cell '.*nope.yaml' not found"),
    Bad("combo", "cell-a-folder", ("run", EX, "--cell", "{tmp}"), r"--cell '.*' is a folder, not a file"),
    Bad("combo", "every-tick-and-quiet", (*RUN, "--every-tick"), r"--every-tick and --quiet exclude each other"),
    Bad("combo", "replay-every-tick-and-quiet", ("replay", "{tmp}/x.jsonl", "--every-tick", "--quiet"), r"--every-tick and --quiet exclude"),
    Bad("combo", "quiet-and-view", (*RUN, "--view", "tree"), r"--quiet prints only the result line: give it or --view tree, not both"),
    Bad("combo", "every-tick-and-transitions", ("run", EX, "--every-tick", "--view", "transitions"),
        r"--every-tick prints the tree at every tick: it is for --view tree, not --view transitions"),
    Bad("combo", "replay-every-tick-and-transitions", ("replay", "{tmp}/x.jsonl", "--every-tick", "--view", "transitions"), r"--every-tick .* for --view tree"),
    Bad("combo", "target-and-set-target", (*RUN, "--target", "vase", "--set", "target=mug"), r"--target and --set target=\.\.\. both set the target"),
    Bad("combo", "soak-option-without-random", ("scenario", "tests/scenarios", "--workers", "2"), r"--workers: for the fault soak only \(--random N\)"),
    Bad("combo", "soak-options-without-random", ("scenario", "tests/scenarios", "--seed", "3", "--max-time", "5"), r"--seed, --max-time: for the fault soak only"),
    Bad("combo", "soak-with-files", ("scenario", "tests/scenarios", "--random", "2"), r"--random N runs the fault soak: give it no scenario files"),
    Bad("combo", "scenario-nothing", ("scenario",), r"scenario needs scenario files or folders, or --random N"),
    Bad("combo", "bench-tree-and-compare", ("bench", "--tree", EX, "--compare", EX, PICK, "--out", "{tmp}/b"), r"--tree and --compare exclude each other"),
    Bad("combo", "bench-compare-one", ("bench", "--compare", EX, "--out", "{tmp}/b"), r"--compare takes two trees or more, got 1"),
    Bad("combo", "bench-compare-twice", ("bench", "--compare", EX, EX, "--out", "{tmp}/b"), r"--compare: a tree given twice"),
    Bad("combo", "bench-no-tree", ("bench", "--out", "{tmp}/b"), r"bench needs --tree TREE or --compare"),
    Bad("combo", "bench-tree-missing", ("bench", "--tree", "{tmp}/none.yaml", "--out", "{tmp}/b"), r"--tree '.*none.yaml' not found"),
    Bad("combo", "bench-tree-a-folder", ("bench", "--tree", "{tmp}", "--out", "{tmp}/b"), r"--tree '.*' is a folder"),
    Bad("combo", "train-data-twice", ("train", "detector", "--data", "{tmp}", "{tmp}", "--out", "{tmp}/w.pt"), r"--data: a folder given twice"),
    Bad("combo", "soak-scene-unknown", (*SOAK, "--scene", "nowhere"), r"nowhere"),
    Bad("combo", "dataset-scene-unknown", (*DETECT, "--scene", "nowhere"), r"--scene: .*nowhere"),
]

PATHS = [
    Bad("paths", "run-log-a-folder", (*RUN, "--log", "{tmp}"), r"--log '{tmp}' is a folder, not a file"),
    Bad("paths", "run-log-under-a-file", (*RUN, "--log", "{tmp}/f.txt/run.jsonl"), r"--log '{tmp}/f.txt/run.jsonl': '{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "run-log-deep-under-a-file", (*RUN, "--log", "{tmp}/f.txt/a/b/run.jsonl"), r"--log .*'{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "run-log-unwritable-proc", (*RUN, "--log", "/proc/bt-grasp/run.jsonl"), r"--log '/proc/bt-grasp/run.jsonl': cannot write in '/proc'"),
    Bad("paths", "run-log-unwritable-sys", (*RUN, "--log", "/sys/run.jsonl"), r"--log '/sys/run.jsonl': cannot write in '/sys'"),
    Bad("paths", "run-log-unwritable-file", (*RUN, "--log", "/proc/version"), r"--log '/proc/version': cannot write it"),
    Bad("paths", "run-log-name-too-long", (*RUN, "--log", "{tmp}/" + "a" * 300), r"--log '.*': File name too long"),
    Bad("paths", "run-log-link-loop", (*RUN, "--log", "{tmp}/loop/run.jsonl"), r"--log '{tmp}/loop/run.jsonl'",
        {"loop": lambda p: p.symlink_to(p)}),
    Bad("paths", "run-log-empty", (*RUN, "--log", ""), r"--log: an empty path"),
    Bad("paths", "run-log-is-the-tree", ("run", "{tmp}/t.yaml", "--quiet", "--log", "{tmp}/t.yaml"), r"--log '{tmp}/t.yaml' is one of the command's input files",
        {"t.yaml": (REPO / "trees" / "example.yaml").read_text()}),
    Bad("paths", "run-log-a-pipe", (*RUN, "--log", "{tmp}/fifo"), r"--log '{tmp}/fifo' is not a regular file", {"fifo": lambda p: os.mkfifo(p)}),
    Bad("paths", "run-log-dangling-link", (*RUN, "--log", "{tmp}/link"), r"--log '{tmp}/link'", {"link": lambda p: p.symlink_to(p.parent / "loop")}),
    Bad("paths", "bench-out-a-file", ("bench", "--tree", EX, "--out", "{tmp}/f.txt"), r"--out '{tmp}/f.txt' is a file, not a folder", SOME_FILE),
    Bad("paths", "bench-out-under-a-file", ("bench", "--tree", EX, "--out", "{tmp}/f.txt/b"), r"--out '{tmp}/f.txt/b': '{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "bench-out-unwritable", ("bench", "--tree", EX, "--out", "/proc/bench"), r"--out '/proc/bench': cannot write in '/proc'"),
    Bad("paths", "bench-out-empty", ("bench", "--tree", EX, "--out", ""), r"--out: an empty path"),
    Bad("paths", "snapshot-out-a-file", ("sim", "snapshot", "--out", "{tmp}/f.txt"), r"--out '{tmp}/f.txt' is a file, not a folder", SOME_FILE),
    Bad("paths", "snapshot-out-under-a-file", ("sim", "snapshot", "--out", "{tmp}/f.txt/s"), r"--out .*'{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "snapshot-out-unwritable", ("sim", "snapshot", "--out", "/sys/snap"), r"--out '/sys/snap': cannot write in '/sys'"),
    Bad("paths", "parts-out-a-file", ("sim", "parts", "--out", "{tmp}/f.txt"), r"--out '{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "parts-out-unwritable", ("sim", "parts", "--out", "/proc/parts"), r"--out '/proc/parts': cannot write"),
    Bad("paths", "grasps-out-a-file", ("dataset", "grasps", "--out", "{tmp}/f.txt"), r"--out '{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "detection-out-a-file", ("dataset", "detection", "--out", "{tmp}/f.txt"), r"--out '{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "detection-out-unwritable", ("dataset", "detection", "--out", "/proc/ds"), r"--out '/proc/ds': cannot write"),
    Bad("paths", "trials-out-under-a-file", ("dataset", "grasp-trials", "--out", "{tmp}/f.txt/t"), r"--out .*'{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "train-out-a-folder", ("train", "ggcnn", "--data", "{tmp}", "--out", "{tmp}"), r"--out '{tmp}' is a folder, not a file"),
    Bad("paths", "train-out-under-a-file", ("train", "ggcnn", "--data", "{tmp}", "--out", "{tmp}/f.txt/w.pt"), r"--out .*'{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "train-out-unwritable", ("train", "evaluator", "--data", "{tmp}", "--out", "/proc/w.pt"), r"--out '/proc/w.pt': cannot write in '/proc'"),
    Bad("paths", "train-card-a-folder", ("train", "ggcnn", "--data", "{tmp}", "--out", "{tmp}/w.pt"), r"--out .*'{tmp}/w.pt.md' .* is a folder",
        {"w.pt.md/x": "a folder where the model card goes"}),
    Bad("paths", "train-data-missing", ("train", "ggcnn", "--data", "{tmp}/none", "--out", "{tmp}/w.pt"), r"--data '{tmp}/none' not found"),
    Bad("paths", "train-data-a-file", ("train", "sampler", "--data", "{tmp}/f.txt", "--out", "{tmp}/w.pt"), r"--data '{tmp}/f.txt' is a file, not a folder", SOME_FILE),
    Bad("paths", "record-out-a-file", ("calibrate", "record", "--cell", CELL, "--out", "{tmp}/f.txt"), r"--out '{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "record-out-unwritable", ("calibrate", "record", "--cell", CELL, "--out", "/proc/cal"), r"--out '/proc/cal': cannot write"),
    Bad("paths", "record-cell-missing", ("calibrate", "record", "--cell", "{tmp}/none.yaml", "--out", "{tmp}/cal"), r"--cell '{tmp}/none.yaml' not found"),
    Bad("paths", "solve-recording-missing", ("calibrate", "solve", "{tmp}/none", "--targets", "{tmp}/f.txt"), r"recording '{tmp}/none' not found", SOME_FILE),
    Bad("paths", "solve-recording-a-file", ("calibrate", "solve", "{tmp}/f.txt", "--targets", "{tmp}/f.txt"), r"recording '{tmp}/f.txt' is a file", SOME_FILE),
    Bad("paths", "solve-no-recording-json", ("calibrate", "solve", "{tmp}", "--targets", "{tmp}/f.txt"), r"recording '{tmp}/recording.json' not found", SOME_FILE),
    Bad("paths", "solve-targets-a-folder", ("calibrate", "solve", "{tmp}", "--targets", "{tmp}"), r"--targets '{tmp}' is a folder", {"recording.json": "{}"}),
]

CASES = NUMBERS + VALUES + COMBINATIONS + PATHS


@pytest.mark.parametrize("case", CASES, ids=ids(CASES))
def test_bad_input(case: Bad, tmp_path):
    check(case, tmp_path)


def test_the_tables_are_distinct_and_large_enough():
    assert len({c.name for c in CASES}) == len(CASES)
    assert len({c.argv for c in CASES}) == len(CASES)
    assert len(CASES) >= 130


def test_no_output_path_is_created_by_a_refused_command(tmp_path):
    (tmp_path / "f.txt").write_text("x")
    code, _, err = run_cli(["bench", "--tree", EX, "--out", str(tmp_path / "new" / "bench"), "--trials-per-object", "0"])
    assert code == 2 and not (tmp_path / "new").exists()
    code, _, err = run_cli(["run", EX, "--log", str(tmp_path / "logs" / "run.jsonl"), "--light", "0.5"])
    assert code == 2 and not (tmp_path / "logs").exists(), err


def test_a_refused_run_leaves_an_old_log_as_it_was(tmp_path):
    log = tmp_path / "run.jsonl"
    log.write_text("the old log\n")
    code, _, err = run_cli(["run", EX, "--log", str(log), "--objects", "default"])
    assert code == 2 and log.read_text() == "the old log\n", err


def test_a_wrong_parameter_value_is_one_error(tmp_path):
    code, _, err = run_cli(["run", PICK, "--param", "attempts=abc"])
    assert code == 2 and len(err.strip().splitlines()) == 1, err


def test_gui_without_a_display_is_refused(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    check(Bad("combo", "gui-without-display", ("sim", "snapshot", "--gui", "--out", "{tmp}/s"), r"--gui needs a display"), tmp_path)


class _ClosedPipe(io.StringIO):
    def write(self, text: str) -> int:
        raise BrokenPipeError(32, "Broken pipe")

    def flush(self) -> None:
        raise BrokenPipeError(32, "Broken pipe")


@pytest.mark.parametrize("argv", [["behaviours"], ["show", EX], ["run", EX], ["run", EX, "--every-tick"]], ids=lambda a: "-".join(a[:1] + a[2:]))
def test_output_into_a_closed_pipe_stops_quietly(argv, tmp_path):
    from bt_grasp.tools.cli import main

    err = io.StringIO()
    with redirect_stdout(_ClosedPipe()), redirect_stderr(err):
        code = main([*argv, "--log", str(tmp_path / "run.jsonl")] if argv[0] == "run" else argv)
    assert code == 141 and "Traceback" not in err.getvalue() and "Error" not in err.getvalue(), err.getvalue()
    if argv[0] == "run":  # the tree was stopped, and its log is whole
        from bt_grasp.tree import RunReader

        reader = RunReader(tmp_path / "run.jsonl")
        events = list(reader)
        assert events[0]["event"] == "start" and reader.result is not None and reader.result["error"] == "exception"


def test_behaviours_into_head_has_no_traceback():
    run = subprocess.run(f"{sys.executable} -m bt_grasp.tools.cli behaviours | head -1", shell=True, capture_output=True, text=True,
                         cwd=REPO, timeout=120)
    assert run.stdout.count("\n") == 1 and run.stderr == "", run.stderr


def test_an_internal_error_is_one_line_and_exit_1(monkeypatch, capsys):
    from bt_grasp.tools.cli import main, show

    def broken(args):
        raise ZeroDivisionError("division by zero\nsecond line")

    monkeypatch.setattr(show, "cmd_show", broken)
    monkeypatch.delenv("BT_GRASP_DEBUG", raising=False)
    from bt_grasp.tools.cli import build_parser  # noqa: F401  (the parser binds cmd_show when it is built)

    assert main(["show", EX]) == 1
    err = capsys.readouterr().err
    assert err == ("bt-grasp: internal error: ZeroDivisionError: division by zero second line "
                   "(this is a bug; set BT_GRASP_DEBUG=1 for the traceback)\n")
    monkeypatch.setenv("BT_GRASP_DEBUG", "1")
    assert main(["show", EX]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and err.endswith("for the traceback)\n")


def test_a_run_refused_for_its_scene_leaves_an_older_log_as_it_was(tmp_path):
    from tests.bad_inputs import run_cli

    old = tmp_path / "old.jsonl"
    old.write_text('{"event":"start"}\n')
    (tmp_path / "bad.yaml").write_text("name: bad\n")
    code, _, err = run_cli(["run", str(REPO / "trees" / "oracle_tabletop.yaml"), "--scene", str(tmp_path / "bad.yaml"), "--log", str(old)])
    assert code == 2 and "bad.yaml" in err and "Traceback" not in err
    assert old.read_text() == '{"event":"start"}\n'
