"""``bt-grasp bench --protocol clutter``: VGN's clutter-removal protocol (Breyer et al., CoRL 2020) with the whole arm.

A *round* is one task: a fresh scene of N objects (the round's seed), the
clearing tree (``trees/clear_table.yaml``) run to its end, then the judge.
As in VGN's ``experiments/clutter_removal.py`` the round ends when the table
is clear, after two failed grasps in a row, or when no grasp is found; here
the tree itself applies that rule (its ``repeat_until`` loop, which counts a
pick that found no grasp as a failure too), and the bench stops a round at
``max_time`` simulated seconds.

The judge uses the simulator's ground truth (the tree never does):

* **placed**: the objects the world holds after settling, before the first tick;
* **grasps attempted**: each closing of the gripper the tree commanded (a
  ``Grip`` node with ``action: close`` entering RUNNING, or finishing in the
  tick it started), on the way to a pick;
* **successful grasps**: objects lifted and delivered: in a bin at the end of
  the round (at most one per closing); ``in_own_bin`` counts those in their
  class' bin;
* **removed**: the successful grasps, as VGN counts them (its declutter rate
  sums the grasp labels; an object pushed out of the workspace is taken out
  of its simulation but not counted as cleared); here an object that fell off
  the table is counted apart, as ``off_table``;
* **left**: the objects still on the table (or in the hand) at the end.

A round's time is the span the cell is busy, counted as the pick bench counts an attempt's
(:mod:`~bt_grasp.tools.bench.timeline`): the frames at the camera's frame period, the behaviours' computation at the
wall time their code took, the motion as the union of the arm's trajectories and the gripper's commands (recorded
through the HAL, :class:`~bt_grasp.tools.bench.recording.MotionRecorder`), and the sensing and computation that ran
while a motion started in an earlier tick went on (*hidden*: a tree that decides the next pick while the arm carries
the current object, ``trees/clear_table_flow.yaml``) counted once, beside the motion, not after it.  Picks per hour
are the successful grasps over that time.

GSR = successful grasps / grasps attempted and DR = removed / placed, pooled
over the rounds as VGN pools them (its DR keeps only the rounds that logged a
grasp; here every round counts).  Rounds are clusters (the picks of one pile
are not independent), so the 95% intervals are a percentile bootstrap over
rounds (:func:`cluster_bootstrap`, seeded): resampling whole rounds keeps
their correlation, which a Wilson interval on the pooled counts would ignore.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
import zlib
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from bt_grasp.files import write_text
from bt_grasp.specs import D435
from bt_grasp.tools.bench.attempt import warm_up, worker_threads
from bt_grasp.tools.bench.timeline import COMPUTE_STAGES, MOTION_STAGES, AttemptClock, AttemptTime
from bt_grasp.tools.bench.report import _md, _pct

#: Height below the table top under which an object has fallen off the table, metres.
OFF_TABLE_Z = -0.05
#: Resamples of the bootstrap over rounds.
BOOTSTRAP_RESAMPLES = 2000


@dataclass(frozen=True)
class RoundSpec:
    """Everything a round depends on.

    Attributes:
        tree: path of the clearing tree.
        scene: the placement's scene: ``pile``, ``packed`` (packaged) or a scene file.
        objects: the object set (``default``, ``random:N``, a folder of meshes).
        objects_per_round: N, the objects placed (the scene's ``placement.count`` is replaced by it).
        index: the round's number, from 0.
        seed: the bench's seed.
        max_time: simulated seconds before the round is stopped.
        tick_rate: ticks per simulated second.
        params: (name, value) of parameters the tree declares.
        targets: for a target-driven run, the classes that must end in their bins, in order (placed first).
    """

    tree: str
    scene: str
    objects: str
    objects_per_round: int
    index: int
    seed: int
    max_time: float = 900.0
    tick_rate: float = 25.0
    params: tuple[tuple[str, Any], ...] = ()
    targets: tuple[str, ...] = ()

    @property
    def round_seed(self) -> int:
        """The seed of this round's scene: the same for every tree, so trees compare on the same piles."""
        return zlib.crc32(f"{self.seed}/{self.scene}/{self.objects}/{self.objects_per_round}/{self.index}".encode())


@dataclass
class RoundResult:
    """What one round did (one line of ``rounds.jsonl``)."""

    tree: str
    round: int
    seed: int
    placed: int
    attempts: int
    successes: int
    removed: int
    in_own_bin: int
    off_table: int
    left: int
    runs: list[str]
    error: str
    node: str
    message: str
    ticks: int
    sim_time: float
    sensing_s: float
    computation_s: float
    motion_s: float
    targets: dict[str, bool] = field(default_factory=dict)
    moved_for_targets: int = 0
    wall_s: float = 0.0
    arm_s: float = 0.0
    hidden_s: float = 0.0

    @property
    def busy_s(self) -> float:
        """The span the cell was busy: sensing + computation + motion - hidden, seconds (see the module's docstring)."""
        return self.sensing_s + self.computation_s + self.motion_s - self.hidden_s

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


class _Closings:
    """Counts the closings of the gripper from a run's events: a ``close`` Grip node entering RUNNING (or finishing in one tick)."""

    def __init__(self, close_paths: set[str]):
        self.close_paths = close_paths
        self.last: dict[str, str] = {}
        self.count = 0

    def __call__(self, event: dict[str, Any]) -> None:
        if event["event"] != "tick":
            return
        for path, status, _ in event["status"]:
            if path not in self.close_paths:
                continue
            before = self.last.get(path, "INVALID")
            if before != "RUNNING" and (status == "RUNNING" or status in ("SUCCESS", "FAILURE") and before != status):
                self.count += 1
            self.last[path] = status


def judge_round(cell: Any, placed: Sequence[str], attempts: int, targets: Sequence[str] = ()) -> dict[str, Any]:
    """The round's counts from the ground truth after the tree has finished (see the module's definitions).

    Args:
        cell: the simulated cell (``ground_truth``, ``bins``).
        placed: the names of the objects placed.
        attempts: the closings of the gripper the tree commanded.
        targets: for a target-driven run, the classes that must end in their bins.
    """
    truth, bins = cell.ground_truth, cell.bins
    in_bin, own, off = [], 0, 0
    for name in placed:
        p = truth.object_pose(name)[:3, 3]
        holder = bins.holding(p)
        if holder is not None:
            in_bin.append(name)
            own += holder in bins.taking(truth.object_class(name))
        elif p[2] < OFF_TABLE_Z:
            off += 1
    successes = min(len(in_bin), attempts)
    done = {}
    for cls in targets:
        names = [n for n in placed if truth.object_class(n) == cls]
        done[cls] = bool(names) and all(n in in_bin and bins.holding(truth.object_pose(n)[:3, 3]) in bins.taking(cls) for n in names)
    moved = sum(1 for n in in_bin if truth.object_class(n) not in targets) if targets else 0
    return {"placed": len(placed), "attempts": attempts, "successes": successes, "removed": successes, "in_own_bin": own,
            "off_table": off, "left": len(placed) - len(in_bin) - off, "targets": done, "moved_for_targets": moved}


def _pick_history(tree: Any) -> list[str]:
    """Each run of the tree's clearing loop (its ``repeat_until``): ``success`` or the failed run's error code."""
    from bt_grasp.tree.decorators import RepeatUntil

    loops = [o for o in tree.objects if isinstance(o, RepeatUntil)] if hasattr(tree, "objects") else []
    return list(loops[0].history) if loops else []


def run_round(spec: RoundSpec) -> RoundResult:
    """Run one round in this process and judge it (the function the bench's workers call)."""
    from behaviours import default_registry
    from bt_grasp.tree import Runner, load_tree
    from bt_grasp.tools.bench.recording import MotionRecorder
    from hal.sim.cell import make_sim_cell
    from hal.sim.objects import resolve_object_set
    from hal.sim.scene import load_scene

    start = time.perf_counter()
    registry = default_registry()
    tree = load_tree(spec.tree, registry, params=dict(spec.params))
    stage_of = {n.path: getattr(registry.get(n.type).cls, "stage", "") for n in tree.nodes if n.kind == "behaviour"}
    close_paths = {n.path for n in tree.nodes if n.kind == "behaviour" and n.type == "Grip" and n.attrs.get("action", "close") == "close"}
    scene = load_scene(spec.scene)
    scene = dataclasses.replace(scene, placement=dataclasses.replace(scene.placement, count=spec.objects_per_round))
    objects = resolve_object_set(spec.objects, spec.seed)
    classes = _round_classes(list(objects), spec) if spec.targets else None
    cell = make_sim_cell(scene, objects, classes=classes, seed=spec.round_seed)
    clock = AttemptClock(stage_of, [(n.path, obj) for n, obj in zip(tree.nodes, tree.objects) if n.kind == "behaviour"], D435.fps)
    closings = _Closings(close_paths)
    try:
        placed = list(cell.ground_truth.object_names())
        recorder = MotionRecorder(cell.clock)
        recorder.install(cell)
        result = Runner(tree, cell.clock, tick_rate=spec.tick_rate, max_time=spec.max_time, seed=spec.round_seed,
                        listeners=[clock, closings], setup_kwargs={"cell": cell}).run()
        recorder.finish(cell.gripper.width())
        counts = judge_round(cell, placed, closings.count, spec.targets)
    finally:
        cell.close()
    spent = round_time(clock, recorder, result.stats, stage_of)
    return RoundResult(
        tree=Path(spec.tree).stem, round=spec.index, seed=spec.round_seed, runs=_pick_history(tree), error=result.error.value,
        node=result.node, message=result.message, ticks=result.ticks, sim_time=round(result.time, 6),
        sensing_s=round(spent.sensing_s, 6), computation_s=round(spent.computation_s, 6), motion_s=round(spent.motion_s, 6),
        arm_s=round(spent.arm_s, 6), hidden_s=round(spent.hidden_s, 6), wall_s=round(time.perf_counter() - start, 3), **counts)


def round_time(clock: AttemptClock, recorder: Any, stats: dict[str, Any], stage_of: dict[str, str]) -> AttemptTime:
    """Where a round's time went (:class:`~bt_grasp.tools.bench.timeline.AttemptTime`): the frames ``clock`` saw used, the
    computing behaviours' wall time (``stats``: each node path's ``busy_s``; a motion behaviour's own is its planning),
    and the arm's and the gripper's motions ``recorder`` kept (:class:`~bt_grasp.tools.bench.recording.MotionRecorder`),
    what ran during a motion counted once."""
    computation = 0.0
    for path, stat in stats.items():
        stage = stage_of.get(path, "")
        if stage in COMPUTE_STAGES or stage in MOTION_STAGES:
            computation += stat.busy_s
    return clock.time(len(clock.frames) / clock.fps, computation, [(m.start, m.end) for m in recorder.motions],
                      [(g.start, g.end) for g in recorder.gripper])


def _round_classes(known: list[str], spec: RoundSpec) -> list[str]:
    """The classes of a target-driven round: the targets, then distractors drawn with the round's seed, N in all."""
    unknown = [c for c in spec.targets if c not in known]
    if unknown:
        raise ValueError(f"unknown target class(es) {', '.join(unknown)} (known: {', '.join(known)})")
    if len(spec.targets) > spec.objects_per_round:
        raise ValueError(f"{len(spec.targets)} target classes do not fit {spec.objects_per_round} objects per round")
    others = [c for c in known if c not in spec.targets]
    rng = np.random.default_rng([spec.round_seed, 5])
    extra = rng.choice(len(others), size=min(spec.objects_per_round - len(spec.targets), len(others)), replace=False)
    return [*spec.targets, *(others[i] for i in extra)]


# ----------------------------------------------------------------------------- the report

def cluster_bootstrap(numerators: Sequence[float], denominators: Sequence[float], resamples: int = BOOTSTRAP_RESAMPLES,
                      seed: int = 0) -> tuple[float, float]:
    """95% percentile-bootstrap interval of a pooled ratio sum(num) / sum(den), resampling whole rounds (clusters).

    Resamples whose denominator is 0 are left out; (0, 0) when there are no rounds or no denominator at all."""
    num, den = np.asarray(numerators, dtype=np.float64), np.asarray(denominators, dtype=np.float64)
    if len(num) == 0 or den.sum() == 0:
        return 0.0, 0.0
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(num), size=(resamples, len(num)))
    n, d = num[idx].sum(axis=1), den[idx].sum(axis=1)
    ratios = n[d > 0] / d[d > 0]
    return float(np.percentile(ratios, 2.5)), float(np.percentile(ratios, 97.5))


def clutter_report(records: Sequence[dict[str, Any]], settings: dict[str, Any]) -> dict[str, Any]:
    """GSR, DR (with their 95% intervals over rounds), objects left per round, failures by error code, picks per hour,
    and for target-driven runs their success and the objects moved to reach the targets."""
    rounds = sorted(records, key=lambda r: r["round"])
    attempts = [r["attempts"] for r in rounds]
    successes = [r["successes"] for r in rounds]
    removed = [r["removed"] for r in rounds]
    placed = [r["placed"] for r in rounds]
    seconds = sum(r["sensing_s"] + r["computation_s"] + r["motion_s"] - r.get("hidden_s", 0.0) for r in rounds)  # each overlap once
    failures = Counter(code for r in rounds for code in r["runs"] if code != "success")
    ends = Counter("table clear" if r["error"] == "none" else r["error"] for r in rounds)
    report: dict[str, Any] = {
        "settings": settings, "rounds": len(rounds),
        "placed": sum(placed), "attempts": sum(attempts), "successes": sum(successes), "removed": sum(removed),
        "in_own_bin": sum(r["in_own_bin"] for r in rounds), "off_table": sum(r["off_table"] for r in rounds),
        "gsr": sum(successes) / sum(attempts) if sum(attempts) else 0.0, "gsr_ci95": list(cluster_bootstrap(successes, attempts)),
        "dr": sum(removed) / sum(placed) if sum(placed) else 0.0, "dr_ci95": list(cluster_bootstrap(removed, placed)),
        "interval": f"percentile bootstrap over rounds ({BOOTSTRAP_RESAMPLES} resamples, seed 0)",
        "left_histogram": {str(k): v for k, v in sorted(Counter(r["left"] for r in rounds).items())},
        "failures": dict(sorted(failures.items())), "round_ends": dict(sorted(ends.items())),
        "picks_per_hour": 3600.0 * sum(successes) / seconds if seconds > 0 else 0.0,
        "time_s": {"sensing": sum(r["sensing_s"] for r in rounds), "computation": sum(r["computation_s"] for r in rounds),
                   "motion": sum(r["motion_s"] for r in rounds), "arm": sum(r.get("arm_s", 0.0) for r in rounds),
                   "hidden": sum(r.get("hidden_s", 0.0) for r in rounds), "busy": seconds},
    }
    targets = settings.get("targets") or []
    if targets:
        hits = sum(all(r["targets"].get(c, False) for c in targets) for r in rounds)
        report["target"] = {"classes": list(targets), "rounds": len(rounds), "successes": hits,
                            "success_rate": hits / len(rounds) if rounds else 0.0,
                            "moved_mean": float(np.mean([r["moved_for_targets"] for r in rounds])) if rounds else 0.0}
    return report


def clutter_markdown(report: dict[str, Any]) -> str:
    """The report as markdown."""
    s = report["settings"]
    lo, hi = report["gsr_ci95"]
    dlo, dhi = report["dr_ci95"]
    lines = [f"# bt-grasp bench, clutter protocol: {_md(Path(s['tree']).stem)} on {_md(s['placement'])}, "
             f"{s['objects_per_round']} objects per round, {report['rounds']} rounds, objects {_md(s['objects'])}, seed {s['seed']}", ""]
    if report.get("lost_rounds"):
        lines += [f"**{report['lost_rounds']} round(s) lost** (listed in failures.jsonl; a rerun with the same --out tries them again).", ""]
    lines += [
        "| GSR | 95% CI | DR | 95% CI | grasps | successful | placed | removed | in own bin | off the table | picks per hour |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        f"| {_pct(report['gsr'])} | {_pct(lo)} to {_pct(hi)} | {_pct(report['dr'])} | {_pct(dlo)} to {_pct(dhi)} | {report['attempts']} | "
        f"{report['successes']} | {report['placed']} | {report['removed']} | {report['in_own_bin']} | {report['off_table']} | "
        f"{report['picks_per_hour']:.0f} |", "",
        f"Intervals: {report['interval']} (rounds are clusters).", "",
        "| objects left at the end | " + " | ".join(report["left_histogram"]) + " |",
        "|---|" + "---|" * len(report["left_histogram"]),
        "| rounds | " + " | ".join(str(v) for v in report["left_histogram"].values()) + " |", "",
        "| failed picks by error code | count |", "|---|---|",
        *(f"| {_md(k)} | {v} |" for k, v in report["failures"].items()), *(["| none | 0 |"] if not report["failures"] else []), "",
        "| the round ended by | rounds |", "|---|---|", *(f"| {_md(k)} | {v} |" for k, v in report["round_ends"].items()), "",
    ]
    t = report["time_s"]
    lines += [f"Time, all rounds: sensing {t['sensing']:.1f} s, computation {t['computation']:.1f} s, motion {t['motion']:.1f} s "
              f"(the arm {t['arm']:.1f} s), hidden {t['hidden']:.1f} s (sensing and computation while a motion went on, counted once); "
              f"busy {t['busy']:.1f} s, {t['busy'] / max(report['successes'], 1):.2f} s per successful grasp.", ""]
    if "target" in report:
        g = report["target"]
        lines += [f"Target-driven ({', '.join(map(_md, g['classes']))}): every target in its bin in {g['successes']}/{g['rounds']} rounds "
                  f"= {_pct(g['success_rate'])}; {g['moved_mean']:.2f} other objects moved per round.", ""]
    return "\n".join(lines)


# ----------------------------------------------------------------------------- the bench

@dataclass(frozen=True)
class ClutterSettings:
    """What a clutter bench runs: R rounds of N objects, one tree, one placement, from one seed."""

    tree: str
    placement: str
    objects: str
    objects_per_round: int
    rounds: int
    seed: int
    max_time: float = 900.0
    params: tuple[tuple[str, Any], ...] = ()
    targets: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        return {"protocol": "clutter", "tree": self.tree, "placement": self.placement, "objects": self.objects,
                "objects_per_round": self.objects_per_round, "rounds": self.rounds, "seed": self.seed, "max_time": self.max_time,
                "params": dict(self.params), "targets": list(self.targets)}

    def specs(self) -> list[RoundSpec]:
        return [RoundSpec(self.tree, self.placement, self.objects, self.objects_per_round, i, self.seed, self.max_time,
                          params=self.params, targets=self.targets) for i in range(self.rounds)]


def _key(record: dict[str, Any]) -> tuple[str, int]:
    return record["tree"], int(record["round"])


def _spec_key(spec: RoundSpec) -> tuple[str, int]:
    return Path(spec.tree).stem, spec.index


def run_clutter_bench(settings: ClutterSettings, out: str | Path, workers: int = 1, stream: TextIO | None = None,
                      limit: int | None = None, round_fn: Callable[[RoundSpec], Any] = run_round, executor: Any = None) -> dict[str, Any]:
    """Run (or finish) a clutter bench into ``out`` (``rounds.jsonl``, ``bench.json``, ``report.md``, ``report.json``) and
    return its report; ``limit``: stop after this many new rounds; ``round_fn``: what runs a round (a double in tests).

    Raises:
        ValueError: ``out`` holds a bench with other settings.
    """
    stream = sys.stderr if stream is None else stream  # the stderr of the call, not of the import
    from bt_grasp.progress import Progress
    from bt_grasp.tools.bench.runner import BenchSettings, bench_files, claim_folder
    from bt_grasp.tools.executor import Bundle, Journal, LocalExecutor, report_failures

    out = claim_folder(out, settings.to_dict())
    journal = Journal(out / "rounds.jsonl", _key)
    todo = [s for s in settings.specs() if _spec_key(s) not in journal.done]
    if limit is not None:
        todo = todo[:limit]
    own = executor is None
    executor = executor or LocalExecutor(workers, initializer=warm_up, initargs=(worker_threads(workers),))
    progress = Progress(settings.rounds, "clutter bench", "round", stream, initial=len(journal.done))
    start = time.perf_counter()
    try:
        with progress:
            files = bench_files(BenchSettings((settings.tree,), settings.placement, settings.objects, (), 1, settings.seed,
                                              params=settings.params)) if executor.remote else []
            bundle = Bundle.of(files) if executor.remote else None
            failures = journal.run(todo, _spec_key, round_fn, executor, lambda spec, result: result.to_dict(), bundle,
                                   on_record=lambda row: progress.update(figures=f"{row['successes']}/{row['placed']} removed"))
    finally:
        if own:
            executor.close()
    report_failures(failures, journal, stream)
    if todo:
        stream.write(f"this run: {len(todo) - len(failures)} rounds in {time.perf_counter() - start:.1f} s\n")
    wanted = {_spec_key(s) for s in settings.specs()}
    report = clutter_report([r for r in journal.records if _key(r) in wanted], settings.to_dict())
    report["lost_rounds"] = len(failures)
    write_text(out / "report.json", json.dumps(report, indent=2))
    write_text(out / "report.md", clutter_markdown(report))
    return report
