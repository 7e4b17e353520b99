"""The time a bench attempt spends, as a real cell would, with what ran at the same time counted once.

An attempt runs on the simulated clock, where a computation takes no time
(it runs inside the tick, :class:`~bt_grasp.tree.work.InlineWork`) and the
camera's frames arrive at once.  The bench counts them as a real cell would
spend them: a frame costs the camera's frame period (``D435.fps``), a
computation the wall time the behaviour's code took.  A real cell does them
on the clock too, and where the arm or the gripper was already moving when
they began, they run beside that motion instead of after it:

* **motion** is the time the arm or the gripper moved: the union of the arm's
  trajectories (from the moment the arm took one to the moment it reported it
  over) and of the gripper's commands (likewise), so that a gripper that opens
  while the arm moves, or a watch beside a motion, is counted once;
* **sensing** and **computation** happen at the tick that asked for them;
  each is *hidden* as far as a motion that started before that tick still
  runs after it, one at a time (one worker: a second computation in the same
  motion starts when the first ends), and the rest of it is added;
* the attempt's time is ``sensing + computation + motion - hidden``: the span
  the cell is busy.  Ticks in which nothing moves, senses or computes (the
  simulated tree waiting for its next tick) are not counted, as before.

With no overlap (every stage after the last) this is the sum of the stages;
a tree that plans the next pick while the arm carries the current one gets
that planning for free, up to the carry's length.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from bt_grasp.specs import D435

#: Stages whose busy time is computation.
COMPUTE_STAGES = ("detect", "generate", "filter", "collision", "ik", "plan")
#: Stages whose nodes move a device (their own code's time is planning: the ``plan`` stage).
MOTION_STAGES = ("motion", "gripper")
#: Times closer than this on the simulated clock are the same instant, seconds.
SAME_TIME = 1e-9


def union_length(intervals: Iterable[tuple[float, float]]) -> float:
    """The length of the union of intervals (start, end), seconds."""
    total, reach = 0.0, -math.inf
    for start, end in sorted(intervals):
        if end <= reach:
            continue
        total += end - max(start, reach)
        reach = end
    return total


def hidden_time(busy: Sequence[tuple[float, float]], work: Sequence[tuple[float, float]]) -> float:
    """How much of the work ran while a device moved, seconds (see the module's docstring).

    Args:
        busy: (start, end) of each motion of the arm or the gripper, seconds.
        work: (time, seconds) of each piece of sensing or computation: when it was asked for, and how long it takes.
    """
    hidden, free_at = 0.0, -math.inf
    for at, seconds in sorted(work):
        window = max((end for start, end in busy if start < at - SAME_TIME and end > at), default=None)
        begin = max(at, free_at)
        if window is None or window <= begin:
            continue
        covered = min(seconds, window - begin)
        hidden += covered
        free_at = begin + covered  # the worker is busy until then (the window's end, where the work outlasts it)
    return hidden


@dataclass(frozen=True)
class AttemptTime:
    """Where an attempt's time went (seconds; see the module's docstring).

    Attributes:
        sensing_s: the frames used, at the camera's frame period.
        computation_s: the behaviours' own code, wall time.
        motion_s: the arm or the gripper moving (the union).
        arm_s: the arm moving.
        hidden_s: sensing and computation that ran while the arm or the gripper moved.
    """

    sensing_s: float
    computation_s: float
    motion_s: float
    arm_s: float
    hidden_s: float

    @property
    def gripper_s(self) -> float:
        """The gripper moving while the arm stood still."""
        return self.motion_s - self.arm_s

    @property
    def total_s(self) -> float:
        """The span the cell is busy: sensing + computation + motion - hidden."""
        return self.sensing_s + self.computation_s + self.motion_s - self.hidden_s


class AttemptClock:
    """Listens to a run's events: the frames used and when, the sensing and the computation asked for at each tick, and
    the simulated time each motion-stage node spends running (the per-stage table).

    Args:
        stage_of: each behaviour's path to its stage.
        leaves: (path, leaf) of the tree's behaviours, whose ``busy_s`` (wall time of their own code) it reads at each tick.
        fps: the camera's frame rate (a frame costs its period).
    """

    def __init__(self, stage_of: dict[str, str], leaves: Sequence[tuple[str, Any]] = (), fps: float = D435.fps):
        self.stage_of = stage_of
        self.fps = fps
        self._counted = [(path, leaf) for path, leaf in leaves if stage_of.get(path, "") in COMPUTE_STAGES + MOTION_STAGES]
        self._busy = {path: 0.0 for path, _ in self._counted}
        self.started: dict[str, float] = {}
        self.motion: dict[str, float] = {}
        self.frame_times: dict[int, float] = {}
        self.work: list[tuple[float, float]] = []

    @property
    def frames(self) -> set[int]:
        """The frames the run used (their camera index)."""
        return set(self.frame_times)

    def __call__(self, event: dict[str, Any]) -> None:
        if event["event"] != "tick":
            return
        t = event["time"]
        for path, status, _ in event["status"]:
            stage = self.stage_of.get(path, "")
            if stage not in MOTION_STAGES:
                continue
            if status == "RUNNING":
                self.started.setdefault(path, t)
            elif path in self.started:
                self.motion[stage] = self.motion.get(stage, 0.0) + t - self.started.pop(path)
        for _, value in event["writes"]:
            if isinstance(value, dict) and value.get("type") == "RGBDFrame" and int(value["index"]) not in self.frame_times:
                self.frame_times[int(value["index"])] = t
                self.work.append((t, 1.0 / self.fps))
        spent = 0.0
        for path, leaf in self._counted:
            busy = float(getattr(leaf, "busy_s", 0.0))
            spent += busy - self._busy[path]
            self._busy[path] = busy
        if spent > 0.0:
            self.work.append((t, spent))

    def time(self, sensing_s: float, computation_s: float, arm: Sequence[tuple[float, float]],
             gripper: Sequence[tuple[float, float]]) -> AttemptTime:
        """The attempt's time from its sensing and computation totals and the (start, end) of its arm's and gripper's
        motions, on this run's clock (seconds from its first tick)."""
        busy = [*arm, *gripper]
        return AttemptTime(sensing_s, computation_s, union_length(busy), union_length(arm), hidden_time(busy, self.work))
