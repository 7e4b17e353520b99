"""Target-driven picking in clutter: find what covers the target, and make it the object to pick before the target.

The fallback itself is written in the trees (``pick_tabletop.yaml``, ``pick_tabletop_6dof.yaml``)::

    selector: free_or_uncover
      - TargetFree                      # nothing covers the target: go on and take it
      - retry: uncover (at most max_moved tries)
          - PickCoverer                 # the pick target is now the object on top of it
          - plan, take it to its own class' bin, drop it
          - look again
          - TargetFree                  # still covered: the next try takes the next one off

The covering test is :func:`bt_grasp.detection.occlusion.covering`; these leaves only read and write the blackboard.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any

from py_trees.common import Status

from behaviours.cell import CellComputeLeaf
from bt_grasp.detection import occlusion
from bt_grasp.tree.errors import ErrorCode, PlanningFailed
from bt_grasp.tree.leaf import Leaf
from bt_grasp.tree.spec import Param, Port


class TargetFree(CellComputeLeaf):
    """Succeed when no detected object covers the target in the latest frame; fail when one does, writing the one most in
    the way for :class:`PickCoverer` (:func:`bt_grasp.detection.occlusion.covering`: a neighbour whose mask borders the
    target's and whose surface is higher there)."""

    params = (
        Param("border_px", int, occlusion.BORDER_PX, "pixels around the target's mask in which a neighbour borders it", minimum=0),
        Param("min_contact_px", int, occlusion.MIN_CONTACT_PX, "fewest bordering pixels of a neighbour that covers the target", minimum=1),
        Param("min_rise", float, occlusion.MIN_RISE, "least height of a covering neighbour over the target along their edge, metres",
              minimum=0.0),
    )
    reads = (
        Port("frame", "frame", "the RGB-D frame the detections are from"),
        Port("detections", "detections", "every detection of the frame"),
        Port("mask", "target_mask", "(H, W) bool pixels of the requested object"),
        Port("target", "target", "the requested class"),
    )
    writes = (Port("coverer", "coverer", "the detection that covers the target most (None when it is free)"),)
    stage = "detect"

    def request(self) -> Callable[[], list[occlusion.Cover]]:
        frame, mask = self.read("frame"), self.read("mask")
        if mask is None or not mask.any():
            raise PlanningFailed(ErrorCode.DETECTION_MISS, "the target was not detected in the latest frame")
        self._detections, self._target = list(self.read("detections")), self.read("target")
        p = self.param
        return partial(occlusion.covering, self._detections, mask, frame.depth, frame.intrinsics.matrix, frame.T_base_cam,
                       p["border_px"], p["min_contact_px"], p["min_rise"])

    def finish(self, covers: list[occlusion.Cover]) -> Status:
        if not covers:
            self.write("coverer", None)
            self.feedback_message = f"nothing covers the {self._target}"
            return Status.SUCCESS
        top = covers[0]
        self.write("coverer", self._detections[top.index])
        others = f"; {len(covers) - 1} more" if len(covers) > 1 else ""
        return self.fail(ErrorCode.FAILED, f"the {top.cls} covers the {self._target} ({top.contact_px} px of its edge, "
                                           f"{top.rise * 100:.1f} cm higher){others}")


class PickCoverer(Leaf):
    """Make the object that covers the target the one to pick next: its class (its bin) and its mask.

    The coverer is used once: a pick of it that fails leaves none to pick, so a
    retry of the uncovering fails here (``detection_miss``) and the attempt looks
    again rather than plan on a frame from before the failed pick.
    """

    reads = (Port("coverer", "coverer", "the detection that covers the target (TargetFree); none yet: nothing to pick", optional=True),)
    writes = (
        Port("pick_class", "pick_class", "the class of the object to pick now (its bin)"),
        Port("pick_mask", "pick_mask", "(H, W) bool pixels of the object to pick now"),
        Port("used", "coverer", "cleared once taken"),
    )

    def update(self) -> Status:
        coverer: Any = self.read("coverer", None)
        if coverer is None:
            return self.fail(ErrorCode.DETECTION_MISS, "no covering object known from the latest look: look again")
        self.write("pick_class", coverer.cls)
        self.write("pick_mask", coverer.mask)
        self.write("used", None)
        self.feedback_message = f"uncovering: pick the {coverer.cls} first"
        return Status.SUCCESS


UNCOVER_BEHAVIOURS = (TargetFree, PickCoverer)
