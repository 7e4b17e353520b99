"""The detector's instance grouping and metrics, and the data set generators (small, in the simulated cell)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bt_grasp.detection.detector import DOWNSCALE, Detection, instances, network_input
from bt_grasp.detection.train import average_precision, box_iou


def test_instances_are_connected_regions_of_a_class():
    probs = np.zeros((3, 30, 40))
    probs[0] = 1.0
    probs[:, 2:8, 2:8] = [[[0.0]], [[0.9]], [[0.1]]]  # a class-1 blob
    probs[:, 20:26, 30:38] = [[[0.0]], [[0.8]], [[0.2]]]  # another class-1 blob
    probs[:, 12:18, 12:20] = [[[0.1]], [[0.2]], [[0.7]]]  # a class-2 blob
    probs[:, 28:29, 0:1] = [[[0.0]], [[0.0]], [[1.0]]]  # a speck: too small
    found = instances(probs, ("a", "b"), (120, 160), min_area=100, min_score=0.5)
    assert [(d.cls, round(d.score, 2)) for d in found] == [("a", 0.9), ("a", 0.8), ("b", 0.7)]
    first = found[0]
    assert first.box == (2 * DOWNSCALE, 2 * DOWNSCALE, 8 * DOWNSCALE, 8 * DOWNSCALE) and first.mask.sum() == 36 * DOWNSCALE**2


def test_network_input_is_quarter_resolution_rgbd():
    rgb = np.full((480, 640, 3), 255, np.uint8)
    depth = np.full((480, 640), 0.5, np.float32)
    depth[:40, :40] = 0.45  # 5 cm above the table
    depth[100:104, 100:104] = 0.0
    x = network_input(rgb, depth)
    assert x.shape == (4, 120, 160) and x.dtype == np.float32
    assert x[:3].max() == pytest.approx(1.0) and x[3, 0, 0] == pytest.approx(0.5) and x[3, 60, 80] == pytest.approx(0.0)


def test_box_iou_and_average_precision():
    assert box_iou((0, 0, 10, 10), (0, 0, 10, 10)) == 1.0 and box_iou((0, 0, 10, 10), (5, 0, 15, 10)) == pytest.approx(1 / 3)
    mask = np.zeros((2, 2), bool)
    truths = [[("a", (0, 0, 10, 10))], [("a", (20, 20, 30, 30))]]
    perfect = [[Detection("a", 0.9, (0, 0, 10, 10), mask)], [Detection("a", 0.8, (20, 20, 30, 30), mask)]]
    assert average_precision(perfect, truths, "a", 0.5) == pytest.approx(1.0)
    half = [[Detection("a", 0.9, (0, 0, 10, 10), mask)], [Detection("a", 0.95, (50, 50, 60, 60), mask)]]
    assert 0.2 < average_precision(half, truths, "a", 0.5) < 0.6  # one hit, one false positive ranked first
    assert np.isnan(average_precision(perfect, truths, "b", 0.5))


def test_detection_data_set_is_coco_like(tmp_path):
    from bt_grasp.tools.datasets.detection import generate

    summary = generate(tmp_path, images=3, seed=1)
    coco = json.loads((tmp_path / "annotations.json").read_text())
    assert summary["images"] == 3 and len(coco["images"]) == 3 and len(coco["categories"]) == 6
    assert coco["annotations"] and all(a["bbox"][2] > 0 and a["area"] > 0 for a in coco["annotations"])
    from PIL import Image

    labels = np.asarray(Image.open(tmp_path / coco["images"][0]["label_file"]))
    ids = {a["instance"] for a in coco["annotations"] if a["image_id"] == 0}
    assert set(np.unique(labels)) - {0} == ids

    journal = tmp_path / "samples.jsonl"  # a run killed before its last image: the rerun renders that one only
    lines = journal.read_text().splitlines()
    journal.write_text("\n".join(lines[:2]) + "\n")
    (tmp_path / "labels" / "00002.png").unlink()
    assert generate(tmp_path, images=3, seed=1)["annotations"] == summary["annotations"]
    assert json.loads((tmp_path / "annotations.json").read_text()) == coco
    assert len(journal.read_text().splitlines()) == 3
    with pytest.raises(ValueError, match="other settings"):
        generate(tmp_path, images=4, seed=1)


def test_grasp_data_set_has_labelled_maps(tmp_path):
    from bt_grasp.tools.datasets.grasps import generate

    meta = generate(tmp_path, images=2, seed=3)
    with np.load(tmp_path / "grasps.npz") as data:
        assert data["depth"].shape == (2, 300, 300) and data["quality"].dtype == np.uint8
        q = data["quality"]
        assert q.sum() > 0 and meta["labelled_grasps"] > 0
        assert np.abs(data["angle"][q > 0]).max() <= np.pi / 2 + 1e-3 and (data["width"][q > 0] > 0).all()


def test_the_shipped_detector_finds_the_objects_of_a_scene():
    from bt_grasp.detection import SegmentationDetector
    from conftest import REPO
    from hal.sim.cell import make_sim_cell

    detector = SegmentationDetector(REPO / "weights" / "detector.pt")
    cell = make_sim_cell("tabletop", seed=3, target="vase")
    frame = cell.camera.capture()
    seg = cell.ground_truth.segmentation(frame.index)
    found = detector.detect(frame.rgb, frame.depth)
    vase = next(d for d in found if d.cls == "vase")
    truth = seg == cell.ground_truth.object_names().index("vase")
    assert (vase.mask & truth).sum() / (vase.mask | truth).sum() > 0.5
    cell.close()
    with pytest.raises(FileNotFoundError, match="bt-grasp train detector"):
        SegmentationDetector(REPO / "weights" / "nowhere.pt")


def test_holes_in_the_depth_are_filled_before_detection():
    """Blobs of holes (15% of the pixels) make the detector see objects that are not there; filled, it sees what it sees
    in the whole frame (a class seen with confidence in one is seen in the other).  In the printer too."""
    from scipy import ndimage

    from bt_grasp.collision import own_gripper_depth
    from bt_grasp.detection import SegmentationDetector
    from bt_grasp.detection.detector import not_own_gripper
    from bt_grasp.perception import fill_depth_holes
    from conftest import REPO
    from hal.sim.cell import make_sim_cell

    detector = SegmentationDetector(REPO / "weights" / "detector.pt")
    for scene, target in (("tabletop", "bar_clamp"), ("printer", "nozzle")):
        cell = make_sim_cell(scene, seed=3, target=target)
        frame = cell.camera.capture()
        cell.close()
        own = own_gripper_depth(frame.intrinsics.matrix, frame.depth.shape)
        holes = ndimage.binary_dilation(np.random.default_rng(0).random(frame.depth.shape) < 0.004, iterations=4)
        depth = np.where(holes, 0.0, frame.depth).astype(np.float32)

        def seen(detect_on: np.ndarray, least: float) -> set[str]:
            return {d.cls for d in not_own_gripper(detector.detect(frame.rgb, detect_on), frame.depth, own) if d.score >= least}

        whole, filled = frame.depth, fill_depth_holes(depth)
        assert target in seen(frame.depth, 0.6)
        assert not seen(depth, 0.6) <= seen(frame.depth, 0.5)  # unfilled, the holes make phantoms
        assert seen(whole, 0.6) <= seen(filled, 0.5) and seen(filled, 0.6) <= seen(whole, 0.5)


def test_the_robots_own_fingers_are_not_objects():
    """The open fingers, seen against the printer's dark bed, look like vases to the detector; they lie on the gripper's
    own pixels, and are dropped."""
    from bt_grasp.collision import own_gripper_depth
    from bt_grasp.detection import SegmentationDetector
    from bt_grasp.detection.detector import not_own_gripper
    from conftest import REPO
    from hal.sim.cell import make_sim_cell

    cell = make_sim_cell("printer", seed=5, target="nozzle")
    frame = cell.camera.capture()
    truth = cell.ground_truth.segmentation(frame.index)
    cell.close()
    own = own_gripper_depth(frame.intrinsics.matrix, frame.depth.shape)
    assert not ((frame.depth <= own) & (frame.depth > 0) & (truth >= 0)).any()  # no pixel of the object is the gripper's
    assert ((frame.depth <= own) & (frame.depth > 0)).mean() > 0.05  # the fingers and the coupling fill the image's bottom
    detections = SegmentationDetector(REPO / "weights" / "detector.pt").detect(frame.rgb, frame.depth)
    kept = not_own_gripper(detections, frame.depth, own)
    assert "vase" in {d.cls for d in detections} and kept[0].cls == "nozzle" and "vase" not in {d.cls for d in kept}


def test_filling_depth_holes():
    from bt_grasp.perception import fill_depth_holes

    depth = np.full((40, 60), 0.5, np.float32)
    depth[:, 30:] = 0.8
    assert fill_depth_holes(depth) is depth  # nothing to fill: not copied
    holed = depth.copy()
    holed[10:14, 5:9] = 0.0
    holed[20, 40] = np.nan
    filled = fill_depth_holes(holed)
    assert np.all(filled[10:14, 5:9] == 0.5) and filled[20, 40] == 0.8  # from the valid pixels around
    assert np.array_equal(filled[holed > 0], holed[holed > 0]) and np.isnan(holed[20, 40])  # the input is left alone
    with pytest.raises(ValueError, match="no valid pixel"):
        fill_depth_holes(np.zeros((8, 8)))


def test_folding_batch_norm_keeps_the_outputs():
    import copy

    import torch

    from bt_grasp.detection.detector import build_network, fuse_batch_norm

    torch.manual_seed(0)
    net = build_network(3)
    for m in net.modules():  # statistics and affine terms far from the identity
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-1, 1)
            m.running_var.uniform_(0.5, 2)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.5, 0.5)
    net.eval()
    fused = fuse_batch_norm(copy.deepcopy(net))
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fused.modules())
    x = torch.randn(2, 4, 30, 40)
    with torch.inference_mode():
        torch.testing.assert_close(fused(x), net(x), rtol=1e-4, atol=1e-4)
