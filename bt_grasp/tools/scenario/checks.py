"""Checks of a finished scenario run: its expectations, and properties that must hold over the whole run.

The properties read the run's events: the runner's ``start`` and ``tick``
events, the injected faults, and the device records of
:mod:`bt_grasp.tools.scenario.monitor`.

``open_before_approach``
    every trajectory an ``ApproachGrasp`` node starts goes along its straight
    approach with the fingers open: the last gripper command before it
    opened them (not a close), and they stand at least at that opening,
    within 5 mm, when it starts; or, for a motion that comes onto its
    straight line moving (from wherever the arm was, the fingers still
    opening beside it), from one tick after the hand reaches the line until
    the motion ends, is stopped, or the fingers are commanded to close.
``no_motion_after_protective_stop``
    once the arm has reported a protective stop, no trajectory that moves
    the arm is sent until the arm reports another state (a recovery unlocked it).
``no_motion_while_camera_faulted``
    between a capture that gave no usable frame and the next good one, the
    arm is sent nowhere but to its observation or home pose.
``arm_still_at_end``
    the arm is not moving when the run ends.
``no_exceptions``
    no behaviour raised an exception.

The expectation ``binned`` is judged from the simulator's ground truth, which
the scenario runner, a judge like the bench, may read: a :class:`BinWatcher`
notes after every tick which objects lie in a bin that takes their class.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bt_grasp.tools.scenario.spec import Expectation

#: How far the fingers may stand inside their last commanded opening at an approach, metres.
OPENING_TOLERANCE = 0.005
#: Joint distance within which the arm is at a named pose, radians.
AT_POSE_RAD = 0.02


@dataclass(frozen=True)
class Violation:
    """An expectation or property that broke, and the tick where it shows (0: the end of the run)."""

    check: str
    message: str
    tick: int = 0

    def __str__(self) -> str:
        return f"{self.check}: {self.message}" + (f" (tick {self.tick})" if self.tick else "")


@dataclass
class BinWatcher:
    """The tick at which each named object first lay in a bin that takes its class, read from the ground truth after every
    tick (a run listener), and where each lies at the end (:meth:`finish`).

    Args:
        ground_truth: the simulated cell's :class:`hal.sim.world.GroundTruth` (its ``in_bin`` and ``object_names``).
        names: the objects watched, by instance name.
    """

    ground_truth: Any
    names: tuple[str, ...]
    first_tick: dict[str, int] = field(default_factory=dict)
    """Name to the first tick after which the object lay in its class' bin."""
    at_end: dict[str, bool] = field(default_factory=dict)
    """Name to whether it lies in its class' bin at the end."""
    objects: tuple[str, ...] = ()
    """The scene's objects (names that are not among them are not watched)."""

    def __post_init__(self) -> None:
        self.objects = tuple(self.ground_truth.object_names())

    def _watched(self) -> list[str]:
        return [n for n in self.names if n in self.objects]

    def __call__(self, event: dict[str, Any]) -> None:
        if event.get("event") != "tick":
            return
        for name in self._watched():
            if name not in self.first_tick and self.ground_truth.in_bin(name):
                self.first_tick[name] = int(event["tick"])

    def finish(self) -> None:
        """Note where each watched object lies once the run is over."""
        self.at_end = {name: bool(self.ground_truth.in_bin(name)) for name in self._watched()}


def _binned(names: Sequence[str], watcher: BinWatcher) -> list[Violation]:
    """Each listed object in its class' bin at the end, the first ticks in them rising in the listed order."""
    out = []
    for name in names:
        if name not in watcher.objects:
            out.append(Violation("binned", f"no object '{name}' in the scene (objects: {', '.join(watcher.objects)})"))
        elif not watcher.at_end.get(name):
            reached = watcher.first_tick.get(name)
            out.append(Violation("binned", f"the {name} is not in a bin for its class at the end"
                                           + (f" (it lay in one after tick {reached}, and left it)" if reached else "")))
    ticks = [(name, watcher.first_tick[name]) for name in names if name in watcher.first_tick]
    for (before, t0), (after, t1) in zip(ticks, ticks[1:]):
        if t1 <= t0:
            out.append(Violation("binned", f"the {after} reached its bin in tick {t1}, {'with' if t1 == t0 else 'before'} the {before} "
                                           f"(tick {t0}): expected the order {', '.join(names)}", t1))
    return out


def node_matches(path: str, name: str) -> bool:
    """A node named in a scenario: its whole path, or its last component(s)."""
    return path == name or path.endswith("/" + name.strip("/"))


class _RunView:
    """The events of a run, indexed for the checks."""

    def __init__(self, events: Sequence[dict[str, Any]]):
        self.events = list(events)
        start = next((e for e in events if e["event"] == "start"), {"nodes": []})
        self.types = {n["path"]: n.get("type", "") for n in start["nodes"]}
        self.started: dict[int, set[str]] = {}  # tick -> the nodes that became active in it (not those that only finished)
        last: dict[str, str] = {}
        for e in events:
            if e["event"] == "tick":
                self.started[int(e["tick"])] = {path for path, status, _ in e["status"]
                                                if status in ("RUNNING", "SUCCESS", "FAILURE") and last.get(path, "INVALID") != "RUNNING"}
                last.update((path, status) for path, status, _ in e["status"])
        self.devices = [e for e in events if e["event"] == "device"]
        self.period = 1.0 / float(start.get("tick_rate", 10.0))

    def started_by(self, tick: int, behaviour: str) -> bool:
        """Whether a node of the behaviour type became active in the tick (started, or started and finished; not one that
        was running and finished in it: a motion sent in the tick an approach ends is the next node's)."""
        return any(self.types.get(path) == behaviour for path in self.started.get(tick, ()))


def _open_before_approach(view: _RunView) -> list[Violation]:
    out = []
    last_gripper: dict[str, Any] | None = None
    for i, e in enumerate(view.devices):
        if e["device"] == "gripper" and e["call"] == "move":
            last_gripper = e
        elif e["device"] == "arm" and e["call"] == "execute" and view.started_by(e["tick"], "ApproachGrasp"):
            if last_gripper is None or last_gripper["width"] <= 0.0:
                out.append(Violation("open_before_approach", "an approach started without the fingers opened first", e["tick"]))
            elif e["gripper_width"] is None:
                out.append(Violation("open_before_approach", "an approach started while the gripper did not say how open it was", e["tick"]))
            elif e.get("line_from", 0.0) > 0.0:
                out.extend(_short_on_the_line(view, i, last_gripper["width"]))
            elif e["gripper_width"] < last_gripper["width"] - OPENING_TOLERANCE:
                out.append(Violation("open_before_approach", f"an approach started with the fingers at {e['gripper_width'] * 1000:.0f} mm, "
                                     f"not the {last_gripper['width'] * 1000:.0f} mm commanded", e["tick"]))
    return out


def _short_on_the_line(view: _RunView, index: int, commanded: float) -> list[Violation]:
    """An approach that comes onto its straight line moving (``line_from`` seconds in): the fingers must stand at the
    commanded opening (within the tolerance) from one tick after the hand reaches the line (the tree sees it there at its
    next tick) until the motion ends, the arm is stopped or sent elsewhere, or the gripper is commanded again (the close)."""
    e = view.devices[index]
    enter = e["time"] + e["line_from"]
    end = e["time"] + e["duration"]
    samples = [(e["time"], e["gripper_width"])]
    for later in view.devices[index + 1:]:
        if later["time"] >= end:
            break
        if (later["device"] == "arm" and later["call"] in ("execute", "stop")) or (later["device"] == "gripper" and later["call"] == "move"):
            end = later["time"]
            break
        if later["device"] == "gripper" and later["call"] == "width":
            samples.append((later["time"], later["width"]))
    judged_from = enter + view.period
    if judged_from >= end:
        return []
    # the opening is sampled at the ends of ticks, when it changed: the samples from judged_from on, and the last one
    # before it where the opening did not change in the tick after (it stood there)
    widths = [w for t, w in samples if judged_from - 1e-9 <= t <= end]
    if not any(judged_from - 1e-9 <= t <= min(judged_from + view.period, end) for t, _ in samples):
        widths.append(next(w for t, w in reversed(samples) if t <= judged_from))
    if min(widths) < commanded - OPENING_TOLERANCE:
        return [Violation("open_before_approach", f"the hand went along the approach line with the fingers at {min(widths) * 1000:.0f} mm, "
                                                  f"not the {commanded * 1000:.0f} mm commanded", e["tick"])]
    return []


def _no_motion_after_protective_stop(view: _RunView) -> list[Violation]:
    stopped_at = None
    for e in view.devices:
        if e["device"] == "arm" and e["call"] == "status" and e["state"] == "protective_stop" and stopped_at is None:
            stopped_at = e["tick"]
        elif e["device"] == "arm" and e["call"] == "status" and e["state"] != "protective_stop":
            stopped_at = None  # the arm reports it is no longer stopped (a reset the tree chose took): motions may follow
        elif stopped_at is not None and e["device"] == "arm" and e["call"] == "execute" and e["moves"]:
            return [Violation("no_motion_after_protective_stop", f"a motion was commanded after the protective stop of tick {stopped_at}", e["tick"])]
    return []


def _no_motion_while_camera_faulted(view: _RunView, safe_poses: Sequence[np.ndarray]) -> list[Violation]:
    faulted_at = None
    for e in view.devices:
        if e["device"] == "camera":
            faulted_at = None if e["ok"] else (faulted_at or e["tick"])
        elif faulted_at is not None and e["device"] == "arm" and e["call"] == "execute" and e["moves"]:
            goal = np.asarray(e["goal"])
            if not any(np.abs(goal - q).max() < AT_POSE_RAD for q in safe_poses):
                return [Violation("no_motion_while_camera_faulted",
                                  f"the arm was sent into the workspace while the camera was faulted (since tick {faulted_at})", e["tick"])]
    return []


def _reaction(events: Sequence[dict[str, Any]], most: int) -> list[Violation]:
    """The run must end within ``most`` ticks of the tick in which the first injected fault was reported."""
    faults = [e["time"] for e in events if e.get("event") == "fault"]
    ticks = [(int(e["tick"]), float(e["time"])) for e in events if e.get("event") == "tick"]
    if not faults:
        return [Violation("reaction_ticks", "no fault was injected, so there is no reaction to time")]
    seen = next((tick for tick, t in ticks if t >= faults[0] - 1e-9), None)
    last = ticks[-1][0] if ticks else 0
    if seen is None or last - seen > most:
        return [Violation("reaction_ticks", f"the fault at t={faults[0]:.3f} s was reported in tick {seen}, and the run ended in tick {last}: "
                                            f"{'never' if seen is None else last - seen} ticks later, at most {most} expected")]
    return []


def check_run(expect: Expectation, result: Any, outcome: str, events: Sequence[dict[str, Any]], final_status: str,
              final_joints: np.ndarray, poses: dict[str, np.ndarray], bins: BinWatcher | None = None) -> list[Violation]:
    """Everything that broke in a finished run.

    Args:
        expect: the scenario's expectations.
        result: the runner's :class:`~bt_grasp.tree.runner.RunResult`.
        outcome: the bench's verdict from ground truth (``success`` ...).
        events: every event of the run, in order.
        final_status: the arm's motion status at the end (``moving`` ...).
        final_joints: (6,) the arm's joints at the end, radians.
        poses: the cell's named joints (``observe``, ``home``).
        bins: what a :class:`BinWatcher` of ``expect.binned`` saw (finished); needed when ``expect.binned`` names objects.
    """
    out: list[Violation] = []
    if expect.status is not None and result.status != expect.status:
        out.append(Violation("status", f"the run ended {result.status} ({result.error.value} at {result.node or 'the root'}: "
                                       f"{result.message}), expected {expect.status}"))
    if expect.outcome is not None and outcome != expect.outcome:
        out.append(Violation("outcome", f"the outcome is {outcome}, expected {expect.outcome}"))
    if expect.error is not None and result.error.value != expect.error:
        out.append(Violation("error", f"the error code is {result.error.value} ({result.message}), expected {expect.error}"))
    if expect.node is not None and not node_matches(result.node, expect.node):
        out.append(Violation("node", f"the failing node is '{result.node or '(none)'}', expected '{expect.node}'"))
    if expect.max_time is not None and result.time > expect.max_time:
        out.append(Violation("max_time", f"the run took {result.time:.1f} s of simulated time, at most {expect.max_time:g} s expected"))
    for name, bounds in expect.starts.items():
        matching = [s for path, s in result.stats.items() if node_matches(path, name)]
        if not matching:
            out.append(Violation("starts", f"no node '{name}' in the tree"))
            continue
        count = sum(s.successes + s.failures for s in matching)
        if bounds.min is not None and count < bounds.min:
            out.append(Violation("starts", f"'{name}' finished {count} times, at least {bounds.min} expected"))
        if bounds.max is not None and count > bounds.max:
            out.append(Violation("starts", f"'{name}' finished {count} times, at most {bounds.max} expected"))
    if expect.ends_at is not None and np.abs(final_joints - poses[expect.ends_at]).max() > AT_POSE_RAD:
        out.append(Violation("ends_at", f"the arm ends {np.degrees(np.abs(final_joints - poses[expect.ends_at]).max()):.1f} degrees "
                                        f"from its {expect.ends_at} pose"))
    if expect.reaction_ticks is not None:
        out.extend(_reaction(events, expect.reaction_ticks))
    if expect.binned:
        out.extend(_binned(expect.binned, bins) if bins is not None else
                   [Violation("binned", "the run kept no record of the bins (a cell without ground truth)")])
    view = _RunView(events)
    for prop in expect.properties:
        if prop == "open_before_approach":
            out += _open_before_approach(view)
        elif prop == "no_motion_after_protective_stop":
            out += _no_motion_after_protective_stop(view)
        elif prop == "no_motion_while_camera_faulted":
            out += _no_motion_while_camera_faulted(view, list(poses.values()))
        elif prop == "arm_still_at_end" and final_status == "moving":
            out.append(Violation(prop, "the arm is still moving at the end of the run"))
        elif prop == "no_exceptions" and result.exceptions:
            out.append(Violation(prop, f"{result.exceptions[0].path} raised: {result.exceptions[0].message}"))
    return out
