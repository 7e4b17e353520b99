"""bt-grasp bench --protocol clutter: GSR and DR as VGN's protocol defines them, the judge, resuming, bad options."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from bt_grasp.tools.bench.clutter import ClutterSettings, RoundResult, RoundSpec, _Closings, clutter_report, judge_round, run_clutter_bench
from bt_grasp.tools.cli import main
from bt_grasp.tools.executor import LocalExecutor


def scripted_round(spec: RoundSpec) -> RoundResult:
    """A round with known outcomes: 5 placed, picks S, F, S, F, F (the rule ends it), 2 delivered, 3 left."""
    runs = ["success", "slip", "success", "no_grasp", "slip"][: 5 if spec.index % 2 == 0 else 1]
    successes = runs.count("success")
    closings = sum(r != "no_grasp" for r in runs)
    return RoundResult(tree="clear_table", round=spec.index, seed=spec.round_seed, placed=5, attempts=closings, successes=successes,
                       removed=successes, in_own_bin=successes, off_table=0, left=5 - successes, runs=runs,
                       error="none" if len(runs) == 1 else "slip", node="", message="", ticks=10, sim_time=60.0,
                       sensing_s=1.0, computation_s=2.0, motion_s=57.0)


def settings(rounds=2, **kw):
    return ClutterSettings("trees/clear_table.yaml", "tabletop", "default", 5, rounds, 0, **kw)


def test_gsr_and_dr_of_a_scripted_round_are_the_protocols():
    rec = scripted_round(RoundSpec("t", "tabletop", "default", 5, 0, 0)).to_dict()
    r = clutter_report([rec], settings(1).to_dict())
    assert (r["attempts"], r["successes"], r["placed"], r["removed"]) == (4, 2, 5, 2)  # the no-grasp run closed nothing
    assert r["gsr"] == pytest.approx(2 / 4) and r["dr"] == pytest.approx(2 / 5)
    assert r["failures"] == {"no_grasp": 1, "slip": 2} and r["left_histogram"] == {"3": 1}
    assert r["picks_per_hour"] == pytest.approx(3600 * 2 / 60)


def test_five_grasps_s_f_s_f_f_give_gsr_and_dr_two_fifths():
    rec = {**scripted_round(RoundSpec("t", "tabletop", "default", 5, 0, 0)).to_dict(), "attempts": 5, "runs": ["success", "slip", "success", "slip", "slip"]}
    r = clutter_report([rec], settings(1).to_dict())
    assert r["gsr"] == pytest.approx(0.4) and r["dr"] == pytest.approx(0.4)
    assert r["gsr_ci95"] == [pytest.approx(0.4), pytest.approx(0.4)]  # one round: nothing to resample


def test_rounds_are_pooled_and_the_interval_resamples_rounds():
    recs = [scripted_round(RoundSpec("t", "tabletop", "default", 5, i, 0)).to_dict() for i in range(6)]
    r = clutter_report(recs, settings(6).to_dict())
    assert r["dr"] == pytest.approx((3 * 2 + 3 * 1) / 30)
    lo, hi = r["dr_ci95"]
    assert 1 / 5 <= lo < r["dr"] < hi <= 2 / 5  # between the rounds' own rates


def test_the_judge_counts_bins_the_floor_and_closings():
    poses = {"a": [0.2, -0.42, 0.02], "b": [0.6, -0.42, 0.02], "c": [0.5, 0.0, 0.02], "d": [0.5, 0.9, -0.6]}
    cls = {"a": "bar_clamp", "b": "bar_clamp", "c": "vase", "d": "nozzle"}

    def pose(n):
        T = np.eye(4)
        T[:3, 3] = poses[n]
        return T

    bins = {"bar_clamp_bin": (0.2, -0.42), "nozzle_bin": (0.6, -0.42)}
    holding = lambda p: next((b for b, (x, y) in bins.items() if abs(p[0] - x) < 0.08 and abs(p[1] - y) < 0.08 and p[2] < 0.1), None)  # noqa: E731
    cell = SimpleNamespace(ground_truth=SimpleNamespace(object_pose=pose, object_class=cls.get),
                           bins=SimpleNamespace(holding=holding, taking=lambda c: ("bar_clamp_bin",) if c == "bar_clamp" else ("nozzle_bin",)))
    got = judge_round(cell, list(poses), attempts=3, targets=("bar_clamp",))
    assert got == {"placed": 4, "attempts": 3, "successes": 2, "removed": 2, "in_own_bin": 1, "off_table": 1, "left": 1,
                   "targets": {"bar_clamp": False}, "moved_for_targets": 0}
    assert judge_round(cell, list(poses), attempts=1)["successes"] == 1  # never more deliveries than closings


def test_closings_are_counted_from_the_close_nodes_events():
    count = _Closings({"/p/close"})
    for status in ("RUNNING", "RUNNING", "SUCCESS", "INVALID", "RUNNING", "FAILURE", "SUCCESS"):
        count({"event": "tick", "status": [["/p/close", status, ""], ["/p/open", "RUNNING", ""]], "writes": []})
    assert count.count == 3


def test_a_bench_resumes_and_refuses_other_settings(tmp_path):
    out = tmp_path / "bench"
    run_clutter_bench(settings(3), out, round_fn=scripted_round, limit=1, executor=LocalExecutor(1))
    assert len((out / "rounds.jsonl").read_text().splitlines()) == 1
    calls = []

    def counted(spec):
        calls.append(spec.index)
        return scripted_round(spec)

    report = run_clutter_bench(settings(3), out, round_fn=counted, executor=LocalExecutor(1))
    assert calls == [1, 2] and report["rounds"] == 3
    assert json.loads((out / "report.json").read_text())["placed"] == 15
    assert "GSR" in (out / "report.md").read_text()
    with pytest.raises(ValueError, match="other settings"):
        run_clutter_bench(settings(3, max_time=10.0), out, round_fn=scripted_round, executor=LocalExecutor(1))


@pytest.mark.parametrize("args, message", [
    (["--rounds", "0"], "--rounds"),
    (["--placement", "no_such_scene"], "--placement"),
    (["--target-class", "no_such_class"], "--target-class"),
    (["--objects-per-round", "7"], "--objects-per-round 7"),
    (["--compare", "trees/clear_table.yaml", "trees/clear_table_planar.yaml"], "--compare"),
    (["--param", "order=sideways"], "order"),
])
def test_bad_clutter_options_exit_2(tmp_path, capsys, args, message):
    placement = [] if "--placement" in args else ["--placement", "tabletop"]
    code = main(["bench", "--protocol", "clutter", "--out", str(tmp_path / "o"), *placement, *args])
    assert code == 2
    assert message in capsys.readouterr().err


def test_clutter_options_without_the_protocol_exit_2(tmp_path, capsys):
    assert main(["bench", "--tree", "trees/pick_tabletop.yaml", "--rounds", "3", "--out", str(tmp_path / "o")]) == 2
    assert "--rounds belongs to --protocol clutter" in capsys.readouterr().err
