"""Target-driven picking in clutter: which detected object covers the target, and the leaves that act on it."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from bt_grasp.detection import Detection
from bt_grasp.detection.occlusion import covering, pixel_heights
from bt_grasp.geometry import look_at

H, W = 120, 160
K = np.array([[150.0, 0.0, (W - 1) / 2], [0.0, 150.0, (H - 1) / 2], [0.0, 0.0, 1.0]])
EYE = 0.6  # the camera 0.6 m above the table, looking straight down
T_BASE_CAM = look_at(np.array([0.5, 0.0, EYE]), np.array([0.5, 0.0, 0.0]))


def box(r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
    m = np.zeros((H, W), dtype=bool)
    m[r0:r1, c0:c1] = True
    return m


def scene(*objects: tuple[str, np.ndarray, float]) -> tuple[list[Detection], np.ndarray]:
    """Detections and the depth of a camera looking straight down on boxes of the given top heights (painted in order:
    a later one hides an earlier one where they overlap, as an object lying on another does)."""
    depth = np.full((H, W), EYE, dtype=np.float32)
    detections, visible = [], []
    for cls, mask, top in objects:
        for v in visible:
            v &= ~mask
        visible.append(mask.copy())
        depth[mask] = EYE - top
    for (cls, _, _), mask in zip(objects, visible):
        rows, cols = np.nonzero(mask)
        detections.append(Detection(cls, 0.9, (int(cols.min()), int(rows.min()), int(cols.max()) + 1, int(rows.max()) + 1), mask))
    return detections, depth


def test_heights_are_the_base_z_of_each_pixel():
    depth = np.full((H, W), EYE - 0.03, dtype=np.float32)
    depth[0, 0] = 0.0
    z = pixel_heights(depth, K, T_BASE_CAM)
    assert np.isnan(z[0, 0]) and np.allclose(z[1:, 1:], 0.03, atol=1e-6)


def test_an_object_lying_on_the_target_covers_it():
    detections, depth = scene(("vase", box(30, 90, 30, 100), 0.04), ("part_3", box(50, 80, 80, 130), 0.07))
    covers = covering(detections, detections[0].mask, depth, K, T_BASE_CAM)
    assert [c.cls for c in covers] == ["part_3"]
    assert covers[0].rise == pytest.approx(0.03, abs=1e-3) and covers[0].contact_px >= 25


def test_a_lower_neighbour_touching_the_target_does_not_cover_it():
    detections, depth = scene(("vase", box(30, 90, 30, 80), 0.08), ("part_1", box(40, 70, 80, 120), 0.02))
    assert covering(detections, detections[0].mask, depth, K, T_BASE_CAM) == []
    # the other way round, the vase stands higher along part_1's edge: it is in part_1's way
    assert [c.cls for c in covering(detections, detections[1].mask, depth, K, T_BASE_CAM)] == ["vase"]


def test_neighbours_apart_from_the_target_do_not_cover_it():
    detections, depth = scene(("vase", box(30, 90, 20, 60), 0.04), ("gear_box", box(30, 90, 75, 120), 0.09))
    assert covering(detections, detections[0].mask, depth, K, T_BASE_CAM) == []
    assert covering(detections, detections[0].mask, depth, K, T_BASE_CAM, border_px=16)[0].cls == "gear_box"


def test_a_brush_of_a_few_pixels_is_not_a_cover():
    detections, depth = scene(("vase", box(30, 90, 30, 80), 0.03), ("nozzle", box(86, 100, 76, 90), 0.06))
    assert covering(detections, detections[0].mask, depth, K, T_BASE_CAM, min_contact_px=100) == []
    assert covering(detections, detections[0].mask, depth, K, T_BASE_CAM, min_contact_px=5)[0].cls == "nozzle"


def test_the_object_most_in_the_way_comes_first_and_the_target_itself_is_left_out():
    detections, depth = scene(("vase", box(30, 90, 30, 100), 0.03), ("part_1", box(20, 40, 40, 60), 0.05),
                              ("part_3", box(50, 80, 80, 130), 0.08))
    covers = covering([*detections, Detection("vase", 0.6, (30, 30, 100, 90), detections[0].mask)], detections[0].mask, depth, K,
                      T_BASE_CAM)
    assert [c.cls for c in covers] == ["part_3", "part_1"]


def test_bad_inputs_are_refused():
    detections, depth = scene(("vase", box(30, 90, 30, 100), 0.04))
    with pytest.raises(ValueError, match="empty"):
        covering(detections, np.zeros((H, W), dtype=bool), depth, K, T_BASE_CAM)
    with pytest.raises(ValueError, match="depth image"):
        covering(detections, np.ones((4, 4), dtype=bool), depth, K, T_BASE_CAM)


# ------------------------------------------------------------------ the leaves
def _frame(depth):
    return SimpleNamespace(depth=depth, intrinsics=SimpleNamespace(matrix=K), T_base_cam=T_BASE_CAM, index=1)


def _leaf(cls, blackboard, name="leaf"):
    from bt_grasp.tree.work import InlineWork

    class Clock:
        def now(self):
            return 0.0

    clock = Clock()
    leaf = cls(name, {p.name: p.default for p in cls.params}, {port.name: "/" + port.default for port in (*cls.reads, *cls.writes)})
    leaf.setup(blackboard=blackboard, clock=clock, seed=0, work=InlineWork(clock), run_folder=None, cell=SimpleNamespace())
    return leaf


def _tick(leaf):
    for _ in leaf.tick():
        pass
    return leaf.status


def test_target_free_names_the_coverer_and_pick_coverer_makes_it_the_pick_once():
    from py_trees.common import Status

    from behaviours.uncover import PickCoverer, TargetFree
    from bt_grasp.tree.blackboard import Blackboard
    from bt_grasp.tree.errors import ErrorCode

    detections, depth = scene(("vase", box(30, 90, 30, 100), 0.04), ("part_3", box(50, 80, 80, 130), 0.07))
    bb = Blackboard()
    for key, value in {"frame": _frame(depth), "detections": detections, "target_mask": detections[0].mask, "target": "vase"}.items():
        bb.set("/" + key, value)
    free = _leaf(TargetFree, bb)
    assert _tick(free) is Status.FAILURE and free.failure.code is ErrorCode.FAILED
    assert "the part_3 covers the vase" in free.feedback_message and bb.get("/coverer") is detections[1]
    pick = _leaf(PickCoverer, bb, "pick")
    assert _tick(pick) is Status.SUCCESS
    assert bb.get("/pick_class") == "part_3" and bb.get("/pick_mask") is detections[1].mask and bb.get("/coverer") is None
    pick.stop(Status.INVALID)
    assert _tick(pick) is Status.FAILURE and pick.failure.code is ErrorCode.DETECTION_MISS  # used once: look again

    bb.set("/detections", detections[:1])
    free = _leaf(TargetFree, bb)
    assert _tick(free) is Status.SUCCESS and bb.get("/coverer") is None
