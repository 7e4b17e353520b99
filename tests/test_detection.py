"""The detector's instance grouping and metrics, and the data set generators (small, in the simulated cell)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bt_grasp.detection.detector import DOWNSCALE, Detection, depth_parts, instances, network_input
from bt_grasp.detection.train import OCCLUSION_BINS, average_precision, box_iou, detection_metrics, occlusion_bin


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


def _table_with(*boxes: tuple[slice, slice, float]) -> np.ndarray:
    """(120, 160) depth of a table 0.5 m away with boxes (rows, columns, height above the table in metres) on it."""
    depth = np.full((120, 160), 0.5)
    for rows, cols, height in boxes:
        depth[rows, cols] = 0.5 - height
    return depth


def test_a_region_is_cut_where_one_object_stands_above_the_other():
    """Two touching objects of one class, one 3 cm higher: two parts, together the region; a step inside one object that
    the object walls in (a vase's mouth) and a flat region stay whole; no cut without a jump threshold."""
    region = np.zeros((120, 160), bool)
    region[20:80, 20:120] = True
    depth = _table_with((slice(20, 80), slice(20, 70), 0.05), (slice(20, 80), slice(70, 120), 0.08))
    parts = depth_parts(region, depth, 0.01, 500)
    assert len(parts) == 2 and sorted(int(m.sum()) for m in parts) == [3000, 3000]
    assert not (parts[0] & parts[1]).any() and np.array_equal(parts[0] | parts[1], region)
    assert {(int(np.flatnonzero(m.any(axis=0)).min()), int(np.flatnonzero(m.any(axis=0)).max())) for m in parts} == {(20, 69), (70, 119)}
    assert len(depth_parts(region, depth, 0.0, 500)) == 1 and len(depth_parts(region, depth, 0.04, 500)) == 1  # no cut; a step under 4 cm
    mouth = _table_with((slice(20, 80), slice(20, 120), 0.1), (slice(35, 65), slice(50, 90), 0.02))  # 8 cm deep, inside the rim
    assert len(depth_parts(region, mouth, 0.01, 500)) == 1
    assert len(depth_parts(region, _table_with((slice(20, 80), slice(20, 120), 0.05)), 0.01, 500)) == 1
    holes = depth.copy()
    holes[50, 30:40] = 0.0  # a few pixels without depth: edges, given back to the part around them
    assert sorted(int(m.sum()) for m in depth_parts(region, holes, 0.01, 500)) == [3000, 3000]


def test_instances_cut_a_region_along_depth_into_its_objects():
    """One class-1 region at quarter resolution over two objects at different heights: two detections with their own
    masks and boxes given the depth and a step to cut at, one otherwise."""
    probs = np.zeros((2, 30, 40))
    probs[0] = 1.0
    probs[:, 5:20, 5:30] = [[[0.1]], [[0.9]]]
    depth = _table_with((slice(20, 80), slice(20, 70), 0.05), (slice(20, 80), slice(70, 120), 0.08))
    assert len(instances(probs, ("a",), (120, 160))) == 1 and len(instances(probs, ("a",), (120, 160), depth=depth)) == 1  # not asked to cut
    found = instances(probs, ("a",), (120, 160), depth=depth, split_jump=0.01)
    assert sorted(d.box for d in found) == [(20, 20, 70, 80), (70, 20, 120, 80)]
    assert all(d.mask.sum() == 3000 and d.score == pytest.approx(0.9) for d in found)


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


def test_ap_per_occlusion_level_counts_only_that_level():
    """An object 60% hidden and missed, one 10% hidden and found: AP 1 in the 0-25% bin, 0 in the 50-75% bin, no figure
    where no object is; a detection of an ignored (other level) object is no false positive, a stray one is."""
    assert [occlusion_bin(v) for v in (0.0, 0.25, 0.26, 0.6, 0.75, 0.9, None)] == ["0-25%", "0-25%", "25-50%", "50-75%", "50-75%", ">75%", None]
    assert [b[0] for b in OCCLUSION_BINS] == ["0-25%", "25-50%", "50-75%", ">75%"]
    mask = np.zeros((2, 2), bool)
    truths = [[("a", (0, 0, 10, 10), 0.1), ("a", (20, 20, 30, 30), 0.6)]]
    found = [[Detection("a", 0.9, (0, 0, 10, 10), mask)]]
    metrics = detection_metrics(found, truths, ("a",), ["set"])
    assert metrics["by_occlusion"]["0-25%"] == {"objects": 1, "map50": 1.0, "map50_95": 1.0}
    assert metrics["by_occlusion"]["50-75%"] == {"objects": 1, "map50": 0.0, "map50_95": 0.0}
    assert metrics["by_occlusion"][">75%"] == {"objects": 0, "map50": None, "map50_95": None}
    assert metrics["map50"] == pytest.approx(0.5, abs=0.01)
    both = [[Detection("a", 0.9, (0, 0, 10, 10), mask), Detection("a", 0.95, (20, 20, 30, 30), mask)]]
    low = lambda t: t[2] <= 0.25  # noqa: E731
    assert average_precision(both, truths, "a", 0.5, low) == pytest.approx(1.0)  # the 60% one's detection is ignored
    stray = [[Detection("a", 0.9, (0, 0, 10, 10), mask), Detection("a", 0.95, (50, 50, 60, 60), mask)]]
    assert average_precision(stray, truths, "a", 0.5, low) < 0.6
    assert "by_occlusion" not in detection_metrics(found, [[("a", (0, 0, 10, 10))]], ("a",), ["set"])  # an older data set


def test_objects_alone_gives_each_objects_whole_outline_and_leaves_the_world_as_it_was():
    """Rendered alone, an object is at least what the scene shows of it (its occluded pixels come back); the world's
    poses and the next frame's segmentation are unchanged."""
    from hal.sim.cell import make_sim_cell
    from bt_grasp.tools.datasets.detection import occlusions

    cell = make_sim_cell("tabletop", seed=3)
    try:
        seg = cell.ground_truth.segmentation(cell.camera.render(0).index)
        names = cell.ground_truth.object_names()
        before = [cell.ground_truth.object_pose(n) for n in names]
        alone = cell.camera.objects_alone([0, 2])
        assert alone.shape == (2, *seg.shape) and not ((seg == 0) & ~alone[0]).any() and not ((seg == 2) & ~alone[1]).any()
        assert all(np.allclose(b, cell.ground_truth.object_pose(n), rtol=0, atol=1e-12) for b, n in zip(before, names))  # float rounding
        assert np.array_equal(cell.ground_truth.segmentation(cell.camera.render(1).index), seg)
    finally:
        cell.close()
    seg = np.full((4, 10), -1)
    seg[:, :3] = 1  # object 1 covers three of object 0's eight columns
    seg[:, 3:8] = 0
    alone = np.zeros((2, 4, 10), bool)
    alone[0, :, :8], alone[1, :, :3] = True, True
    assert occlusions(seg, alone, [0, 1]) == [(20, 32, pytest.approx(0.375)), (12, 12, 0.0)]
    assert occlusions(seg, np.zeros((1, 4, 10), bool), [5]) == [(0, 0, 0.0)]  # not in view alone: nothing hidden


def test_detection_data_set_is_coco_like(tmp_path):
    from bt_grasp.tools.datasets.detection import generate

    summary = generate(tmp_path, images=3, seed=1)
    coco = json.loads((tmp_path / "annotations.json").read_text())
    assert summary["images"] == 3 and len(coco["images"]) == 3 and len(coco["categories"]) == 6
    assert coco["annotations"] and all(a["bbox"][2] > 0 and a["area"] > 0 for a in coco["annotations"])
    assert all(0.0 <= a["occlusion"] <= 1.0 and a["full_area"] >= a["area"] and
               a["occlusion"] == pytest.approx(1 - a["area"] / a["full_area"], abs=1e-4) for a in coco["annotations"])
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


def _covering_on_the_whole_image(detections, target, depth, K, T, border_px=4, min_contact_px=25, min_rise=0.01, same_object_iou=0.5):
    """The covering test's definition, every step on the whole image: the oracle of the windowed computation."""
    from scipy import ndimage

    from bt_grasp.detection.occlusion import Cover, pixel_heights

    def within(mask):
        return ndimage.binary_dilation(mask, structure=np.ones((3, 3), dtype=bool), iterations=border_px)

    heights = pixel_heights(depth, K, T)
    covers = []
    for i, d in enumerate(detections):
        if np.count_nonzero(d.mask & target) / np.count_nonzero(d.mask | target) >= same_object_iou:
            continue
        contact = heights[d.mask & within(target)]
        contact = contact[np.isfinite(contact)]
        edge = heights[target & ~d.mask & within(d.mask)]
        edge = edge[np.isfinite(edge)]
        if len(contact) >= min_contact_px and len(edge) and np.median(contact) - np.median(edge) >= min_rise:
            covers.append(Cover(i, d.cls, len(contact), float(np.median(contact) - np.median(edge))))
    return sorted(covers, key=lambda c: (-c.rise * c.contact_px, c.index))


def test_covering_on_the_targets_window_equals_the_whole_images_computation():
    """Random piles of boxes (some at the image's edges, some with holes in their depth): the covers, their contact and
    rise, are those of the computation on the whole image, to the bit; and a window's heights are the whole image's."""
    from bt_grasp.detection.occlusion import covering, pixel_heights
    from bt_grasp.geometry import look_at

    h, w = 120, 160
    K = np.array([[150.0, 0.0, 80.3], [0.0, 151.0, 59.7], [0.0, 0.0, 1.0]])
    T = look_at(np.array([0.45, 0.05, 0.6]), np.array([0.5, 0.0, 0.0]))
    rng = np.random.default_rng(4)
    found = 0
    for _ in range(30):
        depth = np.full((h, w), 0.6, dtype=np.float32)
        masks = []
        for _ in range(4):
            r, c = rng.integers(-10, h - 10), rng.integers(-10, w - 10)
            mask = np.zeros((h, w), dtype=bool)
            mask[max(r, 0):r + rng.integers(15, 50), max(c, 0):c + rng.integers(15, 50)] = True
            for m in masks:
                m &= ~mask  # a later box lies on the earlier ones
            masks.append(mask)
            depth[mask] = 0.6 - rng.uniform(0.01, 0.1)
        depth[rng.random((h, w)) < 0.02] = 0.0
        detections = [Detection(f"c{i}", 0.9, (0, 0, w, h), m) for i, m in enumerate(masks) if m.any()]
        for target in detections:
            got = covering(detections, target.mask, depth, K, T)
            assert got == _covering_on_the_whole_image(detections, target.mask, depth, K, T)
            found += len(got)
    assert found > 10  # the piles do cover their targets
    window = (slice(7, 50), slice(90, 160))
    np.testing.assert_array_equal(pixel_heights(depth, K, T, window), pixel_heights(depth, K, T)[window])


def test_the_frozen_network_is_the_eager_one_to_the_bit_and_built_once_per_file(tmp_path):
    """The detector evaluates a scripted, frozen network: its class probabilities equal those of the eager network it
    was made from (batch norm folded, channels-last), to the bit, on the camera's size and on sizes that need padding, on
    its first calls too (TorchScript profiles them); a second detector of the file shares it, a copy of the file gets
    its own."""
    import shutil

    import torch

    from bt_grasp.detection import SegmentationDetector
    from bt_grasp.detection.detector import build_network, fuse_batch_norm
    from bt_grasp.weights import read_detector, state_of
    from conftest import REPO

    path = REPO / "weights" / "detector.pt"
    detector = SegmentationDetector(path)
    state = read_detector(path)
    eager = build_network(len(state["classes"]), int(state["width"]))
    eager.load_state_dict(state_of(state, eager, path, "detector", "detector"))
    eager = fuse_batch_norm(eager.eval()).to(memory_format=torch.channels_last)
    rng = np.random.default_rng(0)
    for h, w in ((480, 640), (480, 640), (480, 640), (300, 420), (476, 636)):
        rgb = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
        depth = (0.5 + 0.1 * rng.random((h, w))).astype(np.float32)
        x = torch.from_numpy(network_input(rgb, depth)[None]).contiguous(memory_format=torch.channels_last)
        with torch.inference_mode():
            expected = torch.softmax(eager(x), dim=1)[0].numpy()
        np.testing.assert_array_equal(detector.probabilities(rgb, depth), expected)
    assert SegmentationDetector(path).net is detector.net
    copy = tmp_path / "detector.pt"
    shutil.copy(path, copy)
    assert SegmentationDetector(copy).net is not detector.net
