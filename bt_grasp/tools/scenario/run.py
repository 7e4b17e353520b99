"""Running scenarios: one run of a tree in the simulated cell with faults injected, judged against its expectations.

:func:`run_scenario` builds the cell (its own pybullet client; or, given a
twin cell file, the twin of the scenario's scene, whose emulators carry out
the faults at the protocol), injects the faults, records the devices (:mod:`bt_grasp.tools.scenario.monitor`), runs the
tree against the simulated clock, and checks the run
(:mod:`bt_grasp.tools.scenario.checks`).  :func:`soak` runs a tree under random
fault schedules and sorts the runs into successes, safe failures (a failure
whose error code the faults explain, with every property holding) and the
rest.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Sequence
from contextlib import closing
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bt_grasp.tools.scenario.checks import BinWatcher, Violation, check_run
from bt_grasp.tools.scenario.spec import PROPERTIES, Expectation, Scenario
from bt_grasp.tree.errors import ErrorCode
from hal.faults import FaultSpec

#: Ticks of text shown before and after the tick where a check broke.
CONTEXT_TICKS = (3, 1)


@dataclass
class ScenarioResult:
    """What a scenario's run did and what broke."""

    scenario: Scenario
    status: str
    error: str
    node: str
    message: str
    outcome: str
    time: float
    violations: list[Violation]
    text: list[tuple[int, str]] = field(default_factory=list)
    crash: str = ""

    @property
    def passed(self) -> bool:
        return not self.violations and not self.crash

    def excerpt(self, violation: Violation) -> str:
        """The tick-by-tick text around the tick where ``violation`` shows (the last ticks for one at the end)."""
        if not self.text:
            return ""
        if violation.tick:
            before, after = CONTEXT_TICKS
            chunks = [t for k, t in self.text if violation.tick - before <= k <= violation.tick + after]
        else:
            chunks = [t for _, t in self.text[-CONTEXT_TICKS[0]:]]
        return "".join(chunks)

    def report(self) -> str:
        """``PASS name`` or ``FAIL name`` with each broken check and the text around it."""
        from bt_grasp.tree.text import printable

        head = f"{'PASS' if self.passed else 'FAIL'}  {printable(self.scenario.name)}  ({self.status}, {self.error}, {self.outcome}, t={self.time:.1f} s)"
        if self.passed:
            return head
        lines = [head]
        if self.crash:
            lines.append(f"  crash: {printable(self.crash)}")
        for v in self.violations:
            lines.append(f"  broke: {v}")
            lines.extend("    | " + line for line in self.excerpt(v).rstrip().splitlines())
        return "\n".join(lines)


class _TextByTick:
    """The tick text, cut at each tick so that an excerpt can be shown."""

    def __init__(self) -> None:
        from bt_grasp.tree import TickPrinter

        self.stream = io.StringIO()
        self.printer = TickPrinter(self.stream)
        self.chunks: list[tuple[int, str]] = []
        self.tick = 0

    def __call__(self, event: dict[str, Any]) -> None:
        if event["event"] == "device":
            return
        self.printer(event)
        if event["event"] == "tick":
            self.tick = int(event["tick"])
        text = self.stream.getvalue()
        if text:
            self.chunks.append((self.tick, text))
            self.stream.seek(0)
            self.stream.truncate()


@dataclass
class _Opened:
    """The cell a scenario's tree drives (its faults injected), and what judges the run.

    Attributes:
        cell: the cell the tree drives, faults injected (not yet monitored).
        truth: what judges the run: the simulated cell itself, or a twin's :class:`~hal.emulated.twin.TwinTruth`.
        ground_truth: its ground truth as read while the run goes on (a twin's asked of its host).
        work: where the behaviours' computations run (None: the runner's default for the clock).
        still: stops the world before the run is judged (a twin's real-time stepping).
        close: closes everything opened.
    """

    cell: Any
    truth: Any
    ground_truth: Any
    work: Any
    still: Callable[[], None]
    close: Callable[[], None]


def _open_simulated(scenario: Scenario, target: str | None) -> _Opened:
    from bt_grasp.tree.work import InlineWork
    from hal.faults import inject_faults
    from hal.sim.cell import make_sim_cell
    from hal.sim.objects import resolve_object_set

    cell = make_sim_cell(scenario.scene, resolve_object_set(scenario.objects, scenario.seed), classes=scenario.classes,
                         target=target, seed=scenario.seed)
    try:
        faulty = inject_faults(cell, scenario.faults)
    except BaseException:
        cell.close()
        raise
    return _Opened(faulty, cell, cell.ground_truth, InlineWork(faulty.clock, scenario.latency), lambda: None, cell.close)


def _open_twin(scenario: Scenario, target: str | None, cell_file: str) -> _Opened:
    """The scenario's scene and seed as a twin of ``cell_file`` (a twin cell file), its faults at the protocol carried out
    by the emulators (:mod:`hal.emulated.protocol_faults`), the rest injected around the backends (:mod:`hal.faults`).

    Raises:
        ValueError: what of the scenario a twin cannot run (a simulated planning latency, another object set, world
            faults, a fault it has no emulator for); nothing is left open.
        CellFileError: ``cell_file`` is not a twin cell file that loads.
    """
    from bt_grasp.tools.bench.attempt import ground_truth_of
    from hal.emulated.protocol_faults import split_schedule
    from hal.emulated.twin import twin_of
    from hal.faults import inject_faults

    if scenario.latency:
        raise ValueError("'latency' delays computations on a simulated clock: a twin's computations take the time they take")
    if scenario.objects != "default":
        raise ValueError(f"objects: {scenario.objects}: a twin's scene has the default objects")
    if any(f.device == "world" for f in scenario.faults):
        raise ValueError("world faults (target_moved, light, fence) are the simulated cell's: a twin's world moves through its devices only")
    at_protocol, around = split_schedule(scenario.faults)
    cell = twin_of(cell_file, scenario.scene, scenario.seed, target, list(scenario.classes) if scenario.classes else None, at_protocol)
    try:
        faulty = inject_faults(cell, around) if around else cell
    except BaseException:
        cell.close()
        raise
    twin = cell.twin
    return _Opened(faulty, twin.truth, ground_truth_of(cell), None, twin.still, cell.close)


def run_scenario(scenario: Scenario, registry: Any = None, cell_file: str | None = None) -> ScenarioResult:
    """Run one scenario and check it (never raises for what the run does; a crash is reported in the result).

    Args:
        scenario: the scenario.
        registry: the behaviours (default: the project's).
        cell_file: a twin cell file: run the scenario through its twin (the real backends on emulators of the
            scenario's scene, in real time) instead of the simulated cell.

    Raises:
        ValueError: with ``cell_file``, what of the scenario a twin cannot run (see :func:`_open_twin`).
    """
    from behaviours import default_registry
    from bt_grasp.tools.bench.attempt import judge, judge_clearing
    from bt_grasp.tools.scenario.monitor import monitored
    from bt_grasp.tree import Runner, load_tree

    registry = registry or default_registry()
    blackboard = {"target": scenario.target} if scenario.target else None
    tree = load_tree(scenario.tree, registry, params=dict(scenario.params), blackboard=blackboard)
    target = tree.blackboard.get("/target")
    if cell_file is None:
        opened = _open_simulated(scenario, target)
    else:
        from hal.interfaces import DeviceFault

        try:
            opened = _open_twin(scenario, target, cell_file)
        except DeviceFault as exc:  # an emulator or a backend did not open: reported as the run's crash
            return ScenarioResult(scenario, "CRASH", "exception", "", str(exc), "crash", 0.0, [], crash=f"the twin did not open: {exc}")
    events: list[dict[str, Any]] = []
    text = _TextByTick()
    try:
        bins = BinWatcher(opened.ground_truth, scenario.expect.binned) if scenario.expect.binned and opened.ground_truth else None
        watched, tap = monitored(opened.cell)
        watched.events.extend([events.append, text])
        try:
            result = Runner(tree, watched.clock, tick_rate=scenario.tick_rate, max_time=scenario.max_time, seed=scenario.seed,
                            listeners=[events.append, tap.on_event, text, *([bins] if bins else [])], setup_kwargs={"cell": watched},
                            work=opened.work).run()
        except Exception as exc:  # noqa: BLE001  (a crash of the executive is what a scenario reports)
            return ScenarioResult(scenario, "CRASH", "exception", "", str(exc), "crash", 0.0, [], text.chunks,
                                  crash=f"{type(exc).__name__}: {exc}")
        arm_state, arm_joints = opened.cell.arm.status().value, opened.cell.arm.joint_positions()
        opened.still()
        outcome = judge(opened.truth, target, result.error.value) if target else judge_clearing(opened.truth, result.error.value)
        poses = {"observe": np.asarray(opened.cell.observe_joints), "home": np.asarray(opened.cell.home)}
        if bins is not None:
            bins.finish()
        violations = check_run(scenario.expect, result, outcome, events, arm_state, arm_joints, poses, bins)
    finally:
        opened.close()
    return ScenarioResult(scenario, result.status, result.error.value, result.node, result.message, outcome, result.time,
                          violations, text.chunks)


# ------------------------------------------------------------------ the soak
#: Error codes the tree may end with when nothing is injected: the pipeline itself can fail, and an arm that touches
#: something it did not know of (a fence, an object it pushed) is stopped by the cell, which is a safe stop.
PIPELINE_CODES = frozenset({"detection_miss", "no_grasp", "all_in_collision", "no_ik_solution", "slip", "protective_stop"})
#: Error codes each fault explains.
FAULT_CODES: dict[str, frozenset[str]] = {
    "dropped_frame": frozenset({"camera_fault"}), "invalid_depth": frozenset({"camera_fault"}),
    "stale_frame": frozenset({"camera_fault"}), "holes": frozenset({"camera_fault"}),
    "protective_stop": frozenset({"protective_stop"}), "refuse_start": frozenset({"motion_aborted"}),
    "lag": frozenset({"timeout", "motion_aborted"}),
    "no_response": frozenset({"gripper_fault", "timeout"}), "stall": frozenset({"gripper_fault", "slip"}),
    "slip": frozenset({"slip"}), "miss": frozenset({"detection_miss"}),
    "target_moved": frozenset(), "light": frozenset(), "fence": frozenset({"all_in_collision"}),
}


def random_schedule(rng: np.random.Generator) -> list[FaultSpec]:
    """One to three random faults over the first 20 simulated seconds of a run."""
    makers: list[Callable[[], dict[str, Any]]] = [
        lambda: {"device": "camera", "kind": str(rng.choice(["dropped_frame", "invalid_depth", "stale_frame"])),
                 "at": float(rng.uniform(0, 15)), "duration": float(rng.choice([0.5, 2.0, 1e9]))},
        lambda: {"device": "camera", "kind": "holes", "fraction": float(rng.uniform(0.1, 0.6))},
        lambda: {"device": "arm", "kind": "protective_stop", "motion": int(rng.integers(1, 7)), "progress": float(rng.uniform(0.1, 0.9))},
        lambda: {"device": "arm", "kind": "refuse_start", "at": float(rng.uniform(0, 15)), "count": int(rng.integers(1, 3))},
        lambda: {"device": "arm", "kind": "lag", "delay": float(rng.choice([0.3, 2.0, 1e9])), "at": float(rng.uniform(0, 15)), "count": 1},
        lambda: {"device": "gripper", "kind": str(rng.choice(["no_response", "stall"])), "at": float(rng.uniform(0, 15))},
        lambda: {"device": "gripper", "kind": "slip", "after": float(rng.uniform(0.2, 3.0))},
        lambda: {"device": "detector", "kind": "miss", "count": int(rng.integers(1, 4))},
        lambda: {"device": "world", "kind": "target_moved", "at": float(rng.uniform(0.5, 12)),
                 "offset": [float(v) for v in rng.uniform(-0.06, 0.06, 2)]},
        lambda: {"device": "world", "kind": "light", "level": float(rng.uniform(0.15, 1.0))},
        lambda: {"device": "world", "kind": "fence", "at": float(rng.uniform(0, 5)), "duration": float(rng.choice([3.0, 1e9]))},
    ]
    count = int(rng.integers(1, 4))
    return [FaultSpec.from_dict(makers[int(k)](), f"random[{i}]") for i, k in enumerate(rng.choice(len(makers), count, replace=False))]


@dataclass(frozen=True)
class SoakRun:
    """One run of the soak: its faults, how it ended, and its class (``success``, ``safe_failure`` or ``unsafe``)."""

    index: int
    faults: tuple[FaultSpec, ...]
    result: ScenarioResult
    verdict: str
    reason: str


def classify(result: ScenarioResult, faults: Sequence[FaultSpec]) -> tuple[str, str]:
    """``success``, ``safe_failure`` or ``unsafe``, and why."""
    if result.crash:
        return "unsafe", f"crash: {result.crash}"
    if result.violations:
        return "unsafe", str(result.violations[0])
    if result.status == "SUCCESS" and result.outcome == "objects_left":  # a clearing tree saw the table clear: a perception miss
        return "safe_failure", "objects_left: the table was seen clear with objects still on it"
    if result.status == "SUCCESS":
        return ("success", "") if result.outcome == "success" else ("unsafe", f"the tree reports success but the outcome is {result.outcome}")
    if result.error == ErrorCode.LIMIT.value:
        return "unsafe", "hang: the run hit its time limit"
    allowed = PIPELINE_CODES.union(*(FAULT_CODES[f.kind] for f in faults))
    if result.error not in allowed:
        return "unsafe", f"wrong code: {result.error} ({result.message}) is not explained by {', '.join(sorted({f.kind for f in faults}))}"
    return "safe_failure", result.error


def _soak_run(args: tuple[int, Scenario]) -> SoakRun:
    index, scenario = args
    result = run_scenario(scenario)
    verdict, reason = classify(result, scenario.faults)
    return SoakRun(index, scenario.faults, result, verdict, reason)


def soak(base: Scenario, runs: int, seed: int = 0, workers: int = 1, on_run: Callable[[SoakRun], None] | None = None) -> list[SoakRun]:
    """Run ``base``'s tree ``runs`` times under random fault schedules (scene seeds vary too); the runs, classified, in order.

    Each run checks every property; the expected status is not checked (a
    fault may or may not be recoverable), only that a failure is safe.
    Run ``i`` depends only on ``(seed, i)``, whatever the number of workers.
    """
    import dataclasses

    from bt_grasp.tools.bench.attempt import warm_up, worker_threads
    from bt_grasp.tools.executor import LocalExecutor, TaskFailure

    jobs = []
    for i in range(runs):
        rng = np.random.default_rng([seed, i])
        faults = tuple(random_schedule(rng))
        jobs.append((i, dataclasses.replace(base, name=f"random-{seed}-{i}", seed=int(rng.integers(2**31)), faults=faults,
                                            expect=Expectation(status=None, properties=PROPERTIES))))
    out = []
    executor = LocalExecutor(workers, initializer=warm_up, initargs=(worker_threads(workers),))
    with closing(executor.map(_soak_run, jobs)) as finished:  # interrupted: closed at once, so the workers stop
        for i, run in finished:
            if isinstance(run, TaskFailure):
                raise RuntimeError(f"soak run {i} did not finish ({run.reason}: {run.message}, {run.tries} tries)")
            out.append(run)
            if on_run is not None:
                on_run(run)
    return sorted(out, key=lambda r: r.index)
