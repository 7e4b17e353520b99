"""The clearing tree's leaves: a still look, every object in the frame, whether the table is clear, which object to take next.

Thin leaves over :mod:`bt_grasp.planning.clutter`: they read the frame and
its detections, hand the work to the engine off the tick, and write back.
What is on the table is what the camera and the detector see (an object in a
bin is put away, a detection lying on a bin's walls is the bin's, one outside
the ``workspace`` is not the tree's), never the simulator's truth.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import partial
from typing import Any

import numpy as np
from py_trees.common import Status

from behaviours.cell import CellComputeLeaf, CellLeaf
from behaviours.planar import Detect
from bt_grasp.grasping import GraspObservation
from bt_grasp.planning import PLANNERS, TABLE_Z
from bt_grasp.planning.clutter import (ORDERS, UNKNOWN_CLASS, SeenObject, choose_next, depth_change, failed_before, on_bins, on_table, seen_objects,
                                      unexplained)
from bt_grasp.tree.errors import ErrorCode, PlanningFailed
from bt_grasp.tree.spec import Param, Port
from hal.interfaces import DeviceFault

#: How far a bin's walls and rim reach (TableClear's, ChooseNext's and DetectObjects' one declaration of it).
BIN_MARGIN = Param("bin_margin", float, 0.02, "how far beyond a bin's inside its walls and rim reach, metres: a detection mostly on a "
                   "bin is the bin's, not an object on the table", minimum=0.0)
#: The parameters that say what counts as on the table (TableClear's and ChooseNext's, so that a tree gives them once).
TABLE_PARAMS = (
    Param("classes", list, [], "only these classes count, in the order 'listed' takes them (selective clearing); []: every class"),
    Param("workspace", list, [], "[x_min, y_min, x_max, y_max] of the table's area to clear, base frame, metres; []: all but the bins"),
    Param("min_points", int, 20, "fewest valid depth pixels of a detection's mask to count it", minimum=1),
    BIN_MARGIN,
)


class TableLeaf(CellComputeLeaf):
    """A leaf that places the frame's detections on the table (:func:`~bt_grasp.planning.clutter.on_table`)."""

    params = TABLE_PARAMS
    reads = (Port("frame", "frame", "the RGB-D frame"), Port("detections", "detections", "every detection of the frame"))
    stage = "detect"

    def __init__(self, name: str, params: Mapping[str, Any] | None = None, keys: Mapping[str, str] | None = None):
        super().__init__(name, params, keys)
        workspace = self.param["workspace"]
        if workspace and (len(workspace) != 4 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in workspace)
                          or workspace[0] >= workspace[2] or workspace[1] >= workspace[3]):
            raise ValueError(f"workspace must be [x_min, y_min, x_max, y_max] in metres with min < max, got {workspace!r}")
        if not all(isinstance(c, str) and c for c in self.param["classes"]):
            raise ValueError(f"classes must be a list of class names, got {self.param['classes']!r}")
        self.workspace = tuple(float(v) for v in workspace) if workspace else None
        self.classes = tuple(self.param["classes"])

    def table(self) -> Callable[[], list[SeenObject]]:
        """The job that lists what is on the table in the present frame (read now, by value)."""
        bins = self.cell.bins
        return partial(self._table, self.read("frame"), list(self.read("detections")), lambda p: bins.holding(p) is not None,
                       partial(on_bins, bins=list(bins.bins), margin=self.param["bin_margin"]))

    def _table(self, frame: Any, detections: list[Any], in_a_bin: Callable[[np.ndarray], bool],
               on_a_bin: Callable[[np.ndarray], np.ndarray]) -> list[SeenObject]:
        return on_table(seen_objects(frame, detections, self.param["min_points"], on_a_bin), in_a_bin, self.workspace, self.classes)


class AwaitStill(CellLeaf):
    """Look again until the scene holds still, so that what the frame shows is where it will be: after ``interval``
    seconds another frame; when fewer than ``max_blocks`` blocks of its depth moved by more than ``step`` since the
    one before (:func:`~bt_grasp.planning.clutter.depth_change`), SUCCESS with it; otherwise wait and look again.

    An object a failed pick dropped, or one a pick knocked off the pile, may still roll when the next look is taken:
    a grasp planned on that frame closes where it was.  After ``max_wait`` seconds the latest frame is taken as it is
    (SUCCESS, saying so: the pick goes on, on the newest view).  The frame it leaves is always the latest one taken.
    The arm must stand still at the look's pose (the camera rides on it).  FAILURE ``camera_fault`` when the camera
    gives no frame.
    """

    params = (
        Param("interval", float, 0.2, "seconds between two looks", minimum=0.0),
        Param("step", float, 0.005, "least change of a block's mean depth that counts as motion, metres", minimum=0.0005),
        Param("max_blocks", int, 4, "most blocks (4 x 4 pixels) that may move in a still scene", minimum=0),
        Param("max_wait", float, 3.0, "seconds of looking before the latest frame is taken as it is", minimum=0.0),
    )
    reads = (Port("frame", "frame", "the look's frame (Observe)"),)
    writes = (Port("latest", "frame", "the latest frame: a still one, or the last taken after max_wait"),)
    stage = "observe"

    def initialise(self) -> None:
        self._frame = self.read("frame")
        self._start = self.now()
        self._due = self._start + self.param["interval"]
        self._looks = 0
        self.job = None

    def _capture(self) -> Any:
        try:
            return self.cell.camera.capture()
        except DeviceFault as exc:
            raise PlanningFailed(ErrorCode.CAMERA_FAULT, str(exc)) from None

    def update(self) -> Status:
        if self.job is None:
            if self.now() < self._due - 1e-9:
                self.feedback_message = f"next look in {self._due - self.now():.2f} s"
                return Status.RUNNING
            self.job = self.work.submit(self._capture, self.stage, on_main=True)  # a device read: between ticks
        if not self.job.done():
            return Status.RUNNING
        try:
            frame = self.collect(self.job)
        except PlanningFailed as exc:
            return self.fail(exc.code, exc.message)
        moved = depth_change(self._frame.depth, frame.depth, self.param["step"])
        self._frame, self._looks = frame, self._looks + 1
        self.write("latest", frame)
        waited = self.now() - self._start
        if moved <= self.param["max_blocks"]:
            self.feedback_message = f"still: {moved} blocks moved in {self.param['interval']:.2f} s (look {self._looks})"
            return Status.SUCCESS
        if waited >= self.param["max_wait"] - 1e-9:
            self.feedback_message = f"still moving after {waited:.1f} s ({moved} blocks): the latest frame as it is"
            return Status.SUCCESS
        self._due = self.now() + self.param["interval"]
        self.feedback_message = f"{moved} blocks moved: looking again"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.job is not None and new_status is Status.INVALID:
            self.job.cancel()
        self.job = None


class DetectObjects(Detect):
    """Every object the detector finds in the latest frame (no class requested): ``detections``, possibly none.

    With ``unexplained``, what else stands on the table (above ``table_z`` by ``height``, off the bins and the cell's
    known obstacles, where no detection's mask reaches: :func:`~bt_grasp.planning.clutter.unexplained`) is reported
    too, each region a detection of class ``unknown`` with score 0: an object the detector missed in a pile, or a part
    it was never trained on, is still on the table.
    """

    params = (
        *Detect.params,
        Param("unexplained", bool, False, "also report what stands on the table where no detection is, as class 'unknown' (score 0)"),
        TABLE_Z,
        Param("height", float, 0.015, "with unexplained: how far above the table a point stands to be something on it, metres",
              minimum=0.002),
        Param("min_pixels", int, 150, "with unexplained: fewest pixels of a region of it", minimum=1),
        BIN_MARGIN,
    )
    reads = (Port("frame", "frame", "the RGB-D frame"),)
    writes = (Port("detections", "detections", "every detection of the frame"),)

    def request(self) -> Callable[[], list[Any]]:
        self._frame = self.read("frame")
        if not self.param["unexplained"]:
            return partial(self._detect, self._frame)
        on_a_bin = partial(on_bins, bins=list(self.cell.bins.bins), margin=self.param["bin_margin"])
        return partial(self._with_unexplained, self._frame, on_a_bin, list(getattr(self.cell, "obstacles", [])))

    def _with_unexplained(self, frame: Any, on_a_bin: Callable[[np.ndarray], np.ndarray], obstacles: list[Any]) -> list[Any]:
        from bt_grasp.detection import Detection

        detections = self._detect(frame)
        p = self.param
        regions = unexplained(frame, [d.mask for d in detections], on_a_bin, obstacles, p["table_z"], p["height"], p["min_pixels"])
        for mask in regions:
            v, u = np.nonzero(mask)
            detections.append(Detection(UNKNOWN_CLASS, 0.0, (int(u.min()), int(v.min()), int(u.max()) + 1, int(v.max()) + 1), mask))
        return detections

    def finish(self, detections: list[Any]) -> Status:
        self.write("detections", detections)
        seen = ", ".join(f"{d.cls} ({d.score:.2f})" for d in detections) or "nothing"
        self.feedback_message = f"frame {self._frame.index}: {seen}"
        return Status.SUCCESS


class TableClear(TableLeaf):
    """Succeed when nothing (of ``classes``) is left on the table in the frame's detections, and say so in ``clear``;
    fail (``failed``) while something is, so that a fallback takes it."""

    writes = (Port("clear", "table_clear", "true when the table was seen clear, false while objects are left"),)

    def request(self) -> Callable[[], list[SeenObject]]:
        return self.table()

    def finish(self, left: list[SeenObject]) -> Status:
        self.write("clear", not left)
        if left:
            return self.fail(ErrorCode.FAILED, f"{len(left)} left: {', '.join(o.cls for o in left)}")
        self.feedback_message = "the table is clear" + (f" of {', '.join(self.classes)}" if self.classes else "")
        return Status.SUCCESS


class ChooseNext(TableLeaf):
    """Choose the object to take next (:func:`~bt_grasp.planning.clutter.choose_next`): its class becomes the target
    and its mask the target's.

    Orders: ``topmost`` (highest point first), ``graspable`` (the best score the ``planner`` gives each object's mask
    first; GG-CNN's quality by default), ``listed`` (the first of ``classes`` present).  An object still where an
    earlier choice of the run aimed (a pick that failed on it) comes after the others.  Nothing left to take is a
    ``detection_miss``; no grasp on any object (``graspable``) is ``no_grasp``.
    """

    params = (
        Param("order", str, "topmost", "which object first: topmost, graspable or listed (the order of 'classes')", choices=ORDERS),
        *TABLE_PARAMS,
        Param("planner", str, "ggcnn", "the grasp planner that scores each object for 'graspable' (on the frame and its mask)"),
        Param("options", dict, {}, "that planner's options (bt-grasp behaviours lists each planner's)"),
    )
    writes = (
        Port("target", "target", "the chosen object's class (its bin)"),
        Port("mask", "target_mask", "(H, W) bool pixels of the chosen object"),
    )

    @classmethod
    def nested_params(cls, params: Mapping[str, Any]) -> dict[str, tuple[Param, ...]]:
        """The planner's declarations for ``options`` (the loader resolves and checks the weights files they name)."""
        return {"options": PLANNERS.get(params.get("planner", "ggcnn")).params}

    def __init__(self, name: str, params: Mapping[str, Any] | None = None, keys: Mapping[str, str] | None = None):
        super().__init__(name, params, keys)
        if self.param["order"] == "listed" and not self.classes:
            raise ValueError("order 'listed' needs 'classes', the classes to take in order")
        self.spec = PLANNERS.get(self.param["planner"])
        if "frame" not in self.spec.needs or {"cloud", "normals"} & set(self.spec.needs):
            raise ValueError(f"planner '{self.spec.name}' needs {', '.join(self.spec.needs)}: 'graspable' scores with a planner of "
                             "the frame and a mask (ggcnn)")
        self.options = self.spec.options(self.param["options"])

    def setup(self, **kwargs: Any) -> None:
        super().setup(**kwargs)
        self.planner = self.spec.build(self.options, self.cell) if self.param["order"] == "graspable" else None
        self.aims: list[np.ndarray] = []  # the centres of the run's earlier choices, base frame, metres

    def request(self) -> Callable[[], tuple[SeenObject, float | None]]:
        detections = list(self.read("detections"))
        self._masks = [d.mask for d in detections]
        return partial(self._choose, self.table(), self.read("frame"), self._masks, list(self.aims))

    def _choose(self, table: Callable[[], list[SeenObject]], frame: Any, masks: list[np.ndarray],
                aims: list[np.ndarray]) -> tuple[SeenObject, float | None]:
        left = table()
        scores = None
        if self.planner is not None:
            scores = [self._best_score(frame, o.cls, masks[o.index]) for o in left]
        chosen = choose_next(left, self.param["order"], self.classes, scores, aims)
        return chosen, None if scores is None else scores[left.index(chosen)]

    def _best_score(self, frame: Any, cls: str, mask: np.ndarray) -> float:
        assert self.planner is not None
        try:
            grasps = self.planner(GraspObservation(target=cls, frame=frame, mask=mask, seed=(0, frame.index)))
        except PlanningFailed:
            return float("-inf")
        return float(grasps.scores[0]) if len(grasps) else float("-inf")

    def finish(self, result: tuple[SeenObject, float | None]) -> Status:
        chosen, score = result
        retried = failed_before(chosen, self.aims)
        self.aims.append(chosen.centre)
        self.write("target", chosen.cls)
        self.write("mask", self._masks[chosen.index])
        why = {"topmost": f"top at {chosen.top * 100:.1f} cm", "graspable": f"grasp score {score:.2f}" if score is not None else "",
               "listed": f"class {self.classes.index(chosen.cls) + 1} of {len(self.classes)}" if chosen.cls in self.classes else ""}
        self.feedback_message = f"next: {chosen.cls} ({why[self.param['order']]})" + (
            f"; still where {retried} earlier pick(s) aimed" if retried else "")
        return Status.SUCCESS


CLUTTER_BEHAVIOURS = (AwaitStill, DetectObjects, TableClear, ChooseNext)
