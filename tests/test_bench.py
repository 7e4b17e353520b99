"""The bench: a small real bench in the simulated cell, resuming after a kill, and the report's arithmetic."""

from __future__ import annotations

import json
from collections import Counter

import pytest

from bt_grasp.tools.bench import AttemptResult, BenchSettings, build_report, read_results, run_bench, to_markdown, wilson_interval
from conftest import REPO

ORACLE = str(REPO / "trees" / "oracle_tabletop.yaml")
DETERMINISTIC = ("tree", "object", "index", "seed", "outcome", "error", "node", "message", "ticks", "sim_time", "frames", "sensing_s", "motion_s")


def small(**kwargs) -> BenchSettings:
    return BenchSettings((ORACLE,), "tabletop", "default", ("vase", "part_3"), 2, 7, **kwargs)


def test_a_small_bench_on_two_workers_reports_what_its_records_say(tmp_path):
    report = run_bench(small(), tmp_path, workers=2)
    records = read_results(tmp_path / "results.jsonl")
    assert len(records) == 4 and {(r["object"], r["index"]) for r in records} == {(o, i) for o in ("vase", "part_3") for i in (0, 1)}
    r = report["trees"]["oracle_tabletop"]
    outcomes = Counter(rec["outcome"] for rec in records)
    assert r["attempts"] == 4 and r["successes"] == outcomes["success"] >= 3
    for obj in ("vase", "part_3"):
        rows = [rec for rec in records if rec["object"] == obj]
        assert r["per_object"][obj]["attempts"] == 2
        assert r["per_object"][obj]["success"] == sum(rec["outcome"] == "success" for rec in rows)
    # the span the cell is busy: what ran during a motion (the motion leaves' own polling, here) is counted once
    assert all(0 <= rec["hidden_s"] < rec["computation_s"] and rec["arm_s"] <= rec["motion_s"] for rec in records)
    mean_total = sum(rec["sensing_s"] + rec["computation_s"] + rec["motion_s"] - rec["hidden_s"] for rec in records) / 4
    assert r["attempt_time_s"]["total"] == pytest.approx(mean_total)
    assert r["mpph"] == pytest.approx(r["success_rate"] * 3600 / mean_total)
    # the limit is a lower bound of what the arm and the gripper really took, and the report's MPPH at it is higher
    assert all(0 < rec["limit_arm_s"] <= rec["arm_s"] and 0 < rec["limit_s"] <= rec["motion_s"] for rec in records)
    assert r["mpph_limit"] > r["mpph"] and r["fraction_of_limit"] == pytest.approx(r["limit_s"]["total"] / mean_total)
    assert all(rec["frames"] >= 1 and rec["sensing_s"] == pytest.approx(rec["frames"] / 30, abs=1e-5) for rec in records)
    assert all(rec["motion_s"] > 2.0 and 0 < rec["computation_s"] < rec["wall_s"] for rec in records)
    assert (tmp_path / "report.md").read_text().startswith("# bt-grasp bench: tabletop")
    assert json.loads((tmp_path / "report.json").read_text())["trees"]["oracle_tabletop"]["attempts"] == 4
    assert {p.name for p in tmp_path.glob("*.png")} == {"cumulative_successes_oracle_tabletop.png", "stage_times_oracle_tabletop.png"}


def test_a_killed_bench_resumes_to_the_same_report(tmp_path):
    whole = run_bench(small(), tmp_path / "whole", workers=1)
    partial = tmp_path / "partial"
    run_bench(small(), partial, workers=1, limit=1)  # "killed" after one attempt
    with (partial / "results.jsonl").open("a") as fh:
        fh.write('{"tree": "oracle_tabl')  # and the line being written when it died is torn
    resumed = run_bench(small(), partial, workers=1)
    a = {(r["object"], r["index"]): {k: r[k] for k in DETERMINISTIC} for r in read_results(tmp_path / "whole" / "results.jsonl")}
    b = {(r["object"], r["index"]): {k: r[k] for k in DETERMINISTIC} for r in read_results(partial / "results.jsonl")}
    assert a == b
    for key in ("attempts", "successes", "success_rate", "success_ci95", "per_object"):
        assert resumed["trees"]["oracle_tabletop"][key] == whole["trees"]["oracle_tabletop"][key]
    for key in ("sensing", "motion"):
        assert resumed["trees"]["oracle_tabletop"]["attempt_time_s"][key] == pytest.approx(whole["trees"]["oracle_tabletop"]["attempt_time_s"][key])
    with pytest.raises(ValueError, match="other settings"):
        run_bench(small(max_time=30.0), partial, workers=1)


def test_wilson_interval_matches_known_values():
    assert wilson_interval(0, 0) == (0.0, 0.0)
    lo, hi = wilson_interval(68, 100)
    assert lo == pytest.approx(0.5833, abs=1e-3) and hi == pytest.approx(0.7628, abs=1e-3)
    lo, hi = wilson_interval(20, 20)
    assert hi == 1.0 and lo == pytest.approx(0.8389, abs=1e-3)


def _record(tree, obj, index, outcome, error="none", computation=0.05, motion=6.0, frames=2):
    return AttemptResult(tree, obj, index, index, outcome, error, "", "", 100, motion + 1, frames, frames / 30, computation, motion,
                         {"observe": frames / 30, "ik": computation, "motion": motion}).to_dict()


def test_report_tables_and_comparison():
    records = [
        _record("a", "vase", 0, "success"), _record("a", "vase", 1, "grasp_failure", "slip"),
        _record("a", "nozzle", 0, "recognition_failure", "detection_miss"), _record("a", "nozzle", 1, "motion_aborted", "motion_aborted"),
        _record("b", "vase", 0, "success"), _record("b", "vase", 1, "success"),
        _record("b", "nozzle", 0, "wrong_object"), _record("b", "nozzle", 1, "success"),
    ]
    settings = {"trees": ["trees/a.yaml", "trees/b.yaml"], "scene": "tabletop", "objects": "default", "trials_per_object": 2, "seed": 0}
    report = build_report(records, settings)
    a, b = report["trees"]["a"], report["trees"]["b"]
    assert a["per_object"]["vase"] == {"attempts": 2, "success": 1, "grasp_failure": 1, "recognition_failure": 0, "wrong_object": 0, "other": {}}
    assert a["per_object"]["nozzle"]["other"] == {"motion_aborted": 1}
    assert b["success_rate"] == 0.75 and b["per_object"]["nozzle"]["wrong_object"] == 1
    per_attempt = 2 / 30 + 0.05 + 6.0
    assert b["mpph"] == pytest.approx(0.75 * 3600 / per_attempt)
    assert b["stages"]["ik"]["median_s"] == pytest.approx(0.05)
    text = to_markdown(report)
    assert "| vase | 2 | 1 | 1 | 0 | 0 | - |" in text and "| nozzle | 2 | 0 | 0 | 1 | 0 | motion_aborted 1 |" in text
    assert "## Comparison" in text and "| b | 75.0% |" in text and "| vase | 1/2 | 2/2 |" in text


def test_a_sweep_benches_each_value_and_plots_success_against_generation_time(tmp_path):
    from bt_grasp.tools.bench.runner import run_sweep

    def attempt(spec):  # more samples: more successes, and more time generating
        samples = dict(spec.params)["samples"]
        result = AttemptResult(**_record("s", spec.target, spec.index, "success" if spec.index < samples else "grasp_failure", "slip"))
        result.stages["generate"] = 0.001 * samples
        return result

    settings = BenchSettings(("trees/s.yaml",), "tabletop", "default", ("vase", "nozzle"), 4, 0)
    sweep = run_sweep(settings, "samples", [1, 3], tmp_path, attempt=attempt)
    rows = sweep["trees"]["s"]
    assert [(r["value"], r["successes"], r["attempts"]) for r in rows] == [(1, 2, 8), (3, 6, 8)]
    assert [r["median_generate_s"] for r in rows] == pytest.approx([0.001, 0.003])
    assert (tmp_path / "samples=3" / "report.md").is_file() and (tmp_path / "sweep_s.png").is_file()
    assert "| 3 | 6/8 = 75.0% |" in (tmp_path / "sweep.md").read_text()
    with pytest.raises(ValueError, match="both swept and set"):
        run_sweep(BenchSettings(("trees/s.yaml",), "tabletop", "default", ("vase",), 1, 0, params=(("samples", 2),)), "samples", [1], tmp_path)


def test_the_files_a_bench_ships_to_its_workers_include_weights_named_in_planner_options():
    """pick_tabletop names GG-CNN's weights inside GenerateGrasps' options: a Ray worker needs that file too."""
    from bt_grasp.tools.bench.runner import BenchSettings, bench_files

    names = {p.name for p in bench_files(BenchSettings(("trees/pick_tabletop.yaml",), "tabletop", "default", (), 1, 0))}
    assert {"detector.pt", "ggcnn.pt", "pick_tabletop.yaml", "grasp_and_bin.yaml"} <= names


class _Truth:
    """A scripted ground truth: poses of named objects (their frames' origins), their classes, what the placement placed."""

    def __init__(self, at, classes=None, placed=None):
        import numpy as np

        self.at = {n: np.asarray(v, dtype=float) for n, v in at.items()}
        self.classes = classes or {n: n for n in at}
        self.placed = tuple(at) if placed is None else placed

    def object_pose(self, name):
        import numpy as np

        T = np.eye(4)
        T[:3, 3] = self.at[name]
        return T

    def object_class(self, name):
        return self.classes[name]

    def placement(self):
        from types import SimpleNamespace

        return SimpleNamespace(placed=self.placed)


class _Bins:
    def holding(self, p):
        return "bin" if p[1] > 0.4 else None  # the scripted bins lie beyond y = 0.4


def test_the_objects_moved_are_those_binned_or_displaced_by_3_cm_or_more():
    from types import SimpleNamespace

    from bt_grasp.tools.bench.attempt import others_moved

    start = {"vase": (0.5, 0.0, 0.0), "nozzle": (0.6, 0.1, 0.0), "part_3": (0.45, -0.1, 0.0), "gear_box": (0.55, -0.05, 0.0)}
    end = {"vase": (0.6, 0.45, 0.01),      # taken off the target to its bin
           "nozzle": (0.6, 0.129, 0.0),    # nudged by 2.9 cm: not moved
           "part_3": (0.45, -0.1, 0.031),  # lifted 3.1 cm (knocked onto another): moved
           "gear_box": (0.55, -0.05, 0.0)}
    cell = SimpleNamespace(ground_truth=_Truth(end), bins=_Bins())
    assert others_moved(cell, start) == (2, 1)
    assert others_moved(cell, {"nozzle": start["nozzle"]}) == (0, 0)


def test_a_target_that_rolled_off_is_drawn_again_then_skipped_and_reported_apart():
    from types import SimpleNamespace

    from bt_grasp.tools.bench.attempt import NOT_PLACED, TARGET_DRAWS, AttemptSpec, placed_with_target

    spec = AttemptSpec("trees/pick_tabletop.yaml", "pile", "default", "vase", 3, 0)
    seeds, closed = [], []

    def make(placed_from):
        def make_cell(seed):
            seeds.append(seed)
            has = len(seeds) >= placed_from
            cell = SimpleNamespace(ground_truth=_Truth({"vase": (0, 0, 0), "nozzle": (1, 0, 0)}, placed=("vase", "nozzle") if has else ("nozzle",)))
            cell.close = lambda: closed.append(seed)
            return cell
        return make_cell

    cell, draws = placed_with_target(make(2), spec)
    assert draws == 2 and seeds == [spec.attempt_seed, spec.draw_seed(1)] and closed == [spec.attempt_seed] and cell is not None
    assert len({spec.draw_seed(k) for k in range(TARGET_DRAWS)}) == TARGET_DRAWS
    seeds.clear(), closed.clear()
    assert placed_with_target(make(99), spec) == (None, TARGET_DRAWS) and closed == seeds and len(seeds) == TARGET_DRAWS

    records = [AttemptResult(**{**_record("a", "vase", i, o), "others_moved": m, "others_binned": b, "draws": d}).to_dict()
               for i, (o, m, b, d) in enumerate([("success", 0, 0, 1), ("success", 2, 1, 2), ("grasp_failure", 1, 0, 1), (NOT_PLACED, 0, 0, 3)])]
    r = build_report(records, {"trees": ["a.yaml"], "scene": "pile", "objects": "default", "trials_per_object": 4, "seed": 0})["trees"]["a"]
    assert r["attempts"] == 3 and r["successes"] == 2 and r["skipped_not_placed"] == 1 and r["redrawn"] == 1
    assert r["others_moved"] == {"mean": 1.0, "distribution": {"0": 1, "1": 1, "2": 1}, "binned_mean": pytest.approx(1 / 3)}
    text = to_markdown(build_report(records, {"trees": ["a.yaml"], "scene": "pile", "objects": "default", "trials_per_object": 4, "seed": 0}))
    assert "Other objects moved per attempt (ended in a bin, or 3 cm or more from where they lay): mean 1.00 (attempts by objects moved: 0: 1, 1: 1, 2: 1)" in text
    assert "1 attempt(s) on a scene drawn again; 1 skipped, in no draw" in text and "| vase | 3 | 2 | 1 | 0 | 0 | - |" in text


# ----------------------------------------------------------------------------- the limit and the attempt's span

def _ruckig_time(start, goal, limits):
    """ruckig's time-optimal rest-to-rest time for all joints at once, continuous (not rounded to the control period)."""
    from ruckig import InputParameter, Ruckig, Trajectory

    inp = InputParameter(len(start))
    inp.current_position, inp.target_position = list(start), list(goal)
    inp.max_velocity = [lim.max_velocity for lim in limits]
    inp.max_acceleration = [lim.max_acceleration for lim in limits]
    inp.max_jerk = [lim.max_jerk for lim in limits]
    trajectory = Trajectory(len(start))
    Ruckig(len(start)).calculate(inp, trajectory)
    return trajectory.duration


def test_the_limit_of_one_rest_to_rest_move_is_ruckigs_time_for_it():
    import numpy as np
    from bt_grasp.motion import plan_joint_motion
    from bt_grasp.tools.bench.limit import arm_limits, leg_limit

    limits = arm_limits()
    rng = np.random.default_rng(3)
    for _ in range(4):
        a, b = rng.uniform(-2.5, 2.5, 6), rng.uniform(-2.5, 2.5, 6)
        exact = _ruckig_time(a, b, limits)
        assert leg_limit(np.stack([a, b])) == pytest.approx(exact, rel=1e-9)
        executed = plan_joint_motion(np.stack([a, b]))  # its samples at 125 Hz: the same bound, below the executed time
        assert leg_limit(executed.positions) == pytest.approx(exact, rel=1e-9) and exact <= executed.duration
    short = np.zeros((2, 6))
    short[1, 2] = 1e-3  # a millimetre-scale move of one joint: jerk-limited throughout
    assert leg_limit(short) == pytest.approx(_ruckig_time(short[0], short[1], limits), rel=1e-9)


def test_the_limit_of_a_sequence_is_never_slower_than_stopping_at_each_waypoint():
    import numpy as np
    from bt_grasp.motion import plan_joint_motion
    from bt_grasp.tools.bench.limit import arm_limits, leg_limit

    limits = arm_limits()
    rng = np.random.default_rng(5)
    for n in (3, 5, 8):
        waypoints = rng.uniform(-2.0, 2.0, (n, 6))
        stopping = sum(_ruckig_time(a, b, limits) for a, b in zip(waypoints[:-1], waypoints[1:]))
        executed = plan_joint_motion(waypoints)
        bound, dense = leg_limit(waypoints), leg_limit(executed.positions)
        assert 0 < bound < stopping <= executed.duration and bound <= dense <= executed.duration
        # and never less than the slowest joint's path at full speed
        assert bound >= np.abs(np.diff(waypoints, axis=0)).sum(axis=0).max() / limits[0].max_velocity


def test_a_joint_that_turns_back_is_bounded_below_every_motion_that_does_it():
    """0 -> d -> 0 on one joint: the bound lets it turn with any acceleration, so it is below ruckig's stop-and-go, and
    below every motion ruckig finds that turns with an acceleration of its own (each is a motion that does it)."""
    import numpy as np
    from ruckig import InputParameter, Ruckig, Trajectory
    from bt_grasp.tools.bench.limit import JointLimits, joint_limit, rest_to_rest_time

    lim = JointLimits(3.0, 8.0, 80.0)
    for d in (0.02, 0.3, 2.0):
        bound = joint_limit(np.array([0.0, d, 0.0]), lim)
        assert bound < 2 * rest_to_rest_time(d, lim)
        for turn in np.linspace(-lim.max_acceleration, 0.0, 9):  # at the top: v = 0, a <= 0
            out = InputParameter(1)
            out.current_position, out.target_position = [0.0], [d]
            out.current_velocity, out.current_acceleration, out.target_velocity, out.target_acceleration = [0.0], [0.0], [0.0], [turn]
            out.max_velocity, out.max_acceleration, out.max_jerk = [lim.max_velocity], [lim.max_acceleration], [lim.max_jerk]
            back = InputParameter(1)
            back.current_position, back.target_position = [d], [0.0]
            back.current_velocity, back.current_acceleration, back.target_velocity, back.target_acceleration = [0.0], [turn], [0.0], [0.0]
            back.max_velocity, back.max_acceleration, back.max_jerk = out.max_velocity, out.max_acceleration, out.max_jerk
            there, again = Trajectory(1), Trajectory(1)
            Ruckig(1).calculate(out, there)
            Ruckig(1).calculate(back, again)
            assert bound <= there.duration + again.duration + 1e-9


def test_the_attempts_limit_stops_the_arm_only_where_the_attempt_needed_it_still():
    import numpy as np
    from bt_grasp.specs import ROBOTIQ_2F140
    from bt_grasp.tools.bench.limit import ArmMotion, GripperAction, attempt_limit, leg_limit

    q = np.zeros((4, 6))
    q[1, 0], q[2, 0], q[3, 0] = 1.0, 2.0, 3.0
    moves = [ArmMotion(0.0, q[0:2], 1.0), ArmMotion(2.0, q[1:3], 3.0), ArmMotion(4.0, q[2:4], 5.0)]
    through = attempt_limit(moves, [])
    assert through.legs == 1 and through.arm_s == pytest.approx(leg_limit(np.concatenate([m.positions for m in moves])))
    # the gripper closing 0.1 m with the arm still, between the first two moves: a rest there, and its travel at the rated speed
    closing = GripperAction(1.2, 1.8, 0.14, 0.04)
    stopped = attempt_limit(moves, [closing])
    assert stopped.legs == 2 and stopped.gripper_s == pytest.approx(0.1 / ROBOTIQ_2F140.speed_max)
    assert stopped.arm_s == pytest.approx(leg_limit(q[0:2]) + leg_limit(np.concatenate([q[1:3], q[2:4]])))
    assert stopped.arm_s > through.arm_s
    # the gripper opening while the second move runs: hidden behind it, no rest; a frame taken with the arm still: a rest
    assert attempt_limit(moves, [GripperAction(2.5, 3.5, 0.04, 0.14)]) == through
    assert attempt_limit(moves, [], frames=[3.5]).legs == 2 and attempt_limit(moves, [], frames=[2.5]).legs == 1


def test_computation_during_a_motion_under_way_is_counted_once():
    from bt_grasp.tools.bench.timeline import hidden_time, union_length

    assert union_length([(0.0, 2.0), (1.0, 3.0), (5.0, 6.0)]) == pytest.approx(4.0)
    carry = [(1.0, 3.0)]
    assert hidden_time(carry, [(0.5, 0.2)]) == 0.0  # before the motion: added
    assert hidden_time(carry, [(1.0, 0.2)]) == 0.0  # at the tick that starts it (its own planning): added
    assert hidden_time(carry, [(1.5, 0.3)]) == pytest.approx(0.3)  # during it: hidden
    assert hidden_time(carry, [(2.5, 0.8)]) == pytest.approx(0.5)  # outlasts it: the rest is added
    assert hidden_time(carry, [(1.5, 1.0), (1.6, 1.0)]) == pytest.approx(1.5)  # one worker: the second waits for the first


class _Leaf:
    busy_s = 0.0


def test_an_attempt_whose_stages_overlap_spends_its_span_not_their_sum():
    """A constructed run log: the arm carries the object from 1 s to 3 s while the gripper opens (2 s to 2.5 s) and the
    next pick is detected (0.4 s of computation at 1.5 s) beside a watch; a frame at 0.2 s, a plan at 1.0 s."""
    from bt_grasp.tools.bench.timeline import AttemptClock

    detect, carry, watch, grip = _Leaf(), _Leaf(), _Leaf(), _Leaf()
    stage_of = {"/detect": "detect", "/carry": "motion", "/watch": "gripper", "/grip": "gripper"}
    clock = AttemptClock(stage_of, [("/detect", detect), ("/carry", carry), ("/watch", watch), ("/grip", grip)], fps=30.0)

    def tick(t, status=(), writes=()):
        clock({"event": "tick", "tick": int(t * 10), "time": t, "status": [list(s) for s in status], "writes": [list(w) for w in writes]})

    tick(0.2, writes=[("frame", {"type": "RGBDFrame", "index": 6})])
    carry.busy_s = 0.05  # its plan, in the tick that starts the motion
    tick(1.0, [("/carry", "RUNNING", ""), ("/watch", "RUNNING", "")])
    detect.busy_s = 0.4
    tick(1.5, [("/detect", "SUCCESS", "")])
    tick(2.0, [("/grip", "RUNNING", "")])
    tick(2.5, [("/grip", "SUCCESS", "")])
    tick(3.0, [("/carry", "SUCCESS", ""), ("/watch", "INVALID", "")])
    assert clock.frames == {6} and clock.motion == pytest.approx({"motion": 2.0, "gripper": 2.5})  # the stages, summed
    spent = clock.time(1 / 30, 0.45, arm=[(1.0, 3.0)], gripper=[(2.0, 2.5)])
    assert spent.motion_s == pytest.approx(2.0) and spent.gripper_s == pytest.approx(0.0)
    assert spent.hidden_s == pytest.approx(0.4)  # the detection, not the frame or the plan (nothing was moving yet)
    assert spent.total_s == pytest.approx(1 / 30 + 0.05 + 2.0)
