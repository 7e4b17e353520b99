"""Planar grasps: pre- and post-processing, the image-to-base transform, selectivity, antipodal labels, GG-CNN."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from bt_grasp.errors import ErrorCode, PlanningFailed
from bt_grasp.geometry import look_at
from bt_grasp.grasping.antipodal import antipodal_grasps
from bt_grasp.grasping.planar import (
    WINDOW, crop_window, downsample, inpaint_depth, local_maxima, mask_extent, normalise_depth, plane_depth, planar_grasps, postprocess,
    selective_depth, window_on_mask,
)
from tests.conftest import REPO

K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])


def test_window_and_inpainting():
    w = crop_window((480, 640), 240, 320)
    assert (w.top, w.left, w.size) == (90, 170, WINDOW)
    assert crop_window((480, 640), 10, 630) == type(w)(0, 340, WINDOW)  # clamped inside the image
    with pytest.raises(ValueError, match="smaller than"):
        crop_window((200, 640), 100, 100)
    depth = np.full((5, 5), 0.5, np.float32)
    depth[2, 2] = 0.0
    depth[0, :] = 0.7
    depth[1, 0] = 0.7
    depth[0, 0] = np.nan
    filled = inpaint_depth(depth)
    assert filled[2, 2] == pytest.approx(0.5) and filled[0, 0] == pytest.approx(0.7)
    with pytest.raises(ValueError, match="no valid pixel"):
        inpaint_depth(np.zeros((4, 4)))
    x = normalise_depth(np.array([[0.0, 10.0], [0.5, 0.5]], np.float32))
    assert x.max() == 1.0 and x.dtype == np.float32
    # 1 cm above the mean is a tenth of the unit: inputs of order one on a table, not hundredths
    x = normalise_depth(np.array([[0.49, 0.51], [0.50, 0.50]], np.float32))
    np.testing.assert_allclose(x, [[-0.1, 0.1], [0.0, 0.0]], atol=1e-5)


def test_mask_extent_and_downsampling_match_their_plain_forms():
    rng = np.random.default_rng(0)
    mask = np.zeros((480, 640), bool)
    mask[100:180, 420:470] = rng.random((80, 50)) < 0.4
    rows, cols = np.nonzero(mask)
    row, col, box = mask_extent(mask)
    assert (row, col) == pytest.approx((rows.mean(), cols.mean())) and box == (rows.min(), cols.min(), rows.max(), cols.max())
    assert window_on_mask(mask) == crop_window(mask.shape, rows.mean(), cols.mean())
    with pytest.raises(ValueError, match="empty"):
        mask_extent(np.zeros((4, 4), bool))
    image = rng.random((2, 6, 8)).astype(np.float32)
    np.testing.assert_allclose(downsample(image), image.reshape(2, 3, 2, 4, 2).mean(axis=(-3, -1)), rtol=1e-6)


def test_postprocessing_smooths_and_finds_local_maxima():
    q = np.zeros((100, 100), np.float32)
    q[20, 30] = 1.0
    q[70, 60] = 0.8
    q[72, 62] = 0.7  # next to the second: smoothing merges them into one broad, stronger peak
    cos2 = np.full_like(q, np.cos(2 * 0.3))
    sin2 = np.full_like(q, np.sin(2 * 0.3))
    qs, angle, width = postprocess(q, cos2, sin2, np.full_like(q, 0.2), sigma=2.0)
    assert qs.max() < 1.0 and angle[20, 30] == pytest.approx(0.3, abs=1e-5) and width[0, 0] == pytest.approx(30.0)
    peaks = local_maxima(qs, k=5, min_distance=8, threshold=0.001)
    assert peaks.tolist() == [[71, 61], [20, 30]]


def test_a_pixel_becomes_a_top_down_grasp_in_the_base_frame():
    # a camera 0.5 m above the table looking straight down; image x (u) along base -y
    T_base_cam = look_at(np.array([0.5, 0.0, 0.5]), np.array([0.5, 0.0, 0.0]))
    window = crop_window((480, 640), 240, 320)
    depth = plane_depth((480, 640), K, T_base_cam, 0.03)  # an object top 3 cm above the table everywhere
    crop = window.crop(depth)
    row, col = 150 + 20, 150 - 10  # 20 px down and 10 px left of the centre pixel (239.5, 319.5) + 0.5
    angle = np.zeros((WINDOW, WINDOW))  # closing along image u
    width = np.full((WINDOW, WINDOW), 60.0)  # pixels
    grasps = planar_grasps(np.array([[row, col]]), np.ones((WINDOW, WINDOW)), angle, width, crop, window, K, T_base_cam, surface_z=0.0,
                           depth_offset=0.01)
    T = grasps.poses[0]
    u, v = col + window.left, row + window.top
    z = 0.47
    expected = T_base_cam @ np.array([(u - K[0, 2]) * z / 600, (v - K[1, 2]) * z / 600, z, 1.0])
    np.testing.assert_allclose(T[:2, 3], expected[:2], atol=1e-9)
    assert T[2, 3] == pytest.approx(0.0355)  # 3 cm - 1 cm would put the fingertips into the table
    np.testing.assert_allclose(T[:3, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(T[:3, 0], T_base_cam[:3, 0], atol=1e-12)  # closing along the camera's x
    assert grasps.widths[0] == pytest.approx(60 * 0.47 / 600)


def test_plane_depth_is_the_empty_table():
    T_base_cam = look_at(np.array([0.5, 0.1, 0.6]), np.array([0.55, 0.0, 0.0]))
    depth = plane_depth((480, 640), K, T_base_cam, 0.0)
    v, u = 100, 500
    z = depth[v, u]
    p = T_base_cam @ np.array([(u - K[0, 2]) * z / 600, (v - K[1, 2]) * z / 600, z, 1.0])
    assert p[2] == pytest.approx(0.0, abs=1e-6)  # float32 depth
    w = crop_window((480, 640), 200, 400)
    K_window = K.copy()
    K_window[:2, 2] -= (w.left, w.top)
    assert np.allclose(plane_depth((w.size, w.size), K_window, T_base_cam, 0.0), w.crop(depth))  # a window's I_0 alone, as PlanarGrasps takes it


def test_selective_depth_keeps_only_the_masked_object():
    live = np.full((4, 4), 0.5, np.float32)
    live[0, 0], live[3, 3] = 0.45, 0.44  # two objects
    empty = np.full((4, 4), 0.5, np.float32)
    empty[1, 1] = 0.0  # a hole in I_0
    keep = np.zeros((4, 4), bool)
    keep[0, 0] = True
    out = selective_depth(live, empty, keep)
    assert out[0, 0] == pytest.approx(0.45) and out[3, 3] == pytest.approx(0.5) and out[1, 1] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="one shape"):
        selective_depth(live, empty[:3], keep)


def test_antipodal_grasps_on_a_box_and_a_cylinder():
    box = trimesh.creation.box(extents=(0.06, 0.04, 0.05))
    labels = antipodal_grasps(box, 0.0)
    angles = np.degrees(np.arctan2(labels.closing[:, 1], labels.closing[:, 0])) % 180
    across = np.isclose(angles, 90, atol=12)
    along = np.isclose(angles, 0, atol=12) | np.isclose(angles, 180, atol=12)
    assert across.any() and along.any() and (across | along).all()
    assert np.allclose(labels.widths[across], 0.04, atol=0.002) and np.allclose(labels.widths[along], 0.06, atol=0.002)
    cylinder = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48)
    labels = antipodal_grasps(cylinder, 0.0, friction=0.5)
    assert len(labels) > 20 and labels.widths.max() == pytest.approx(0.06, abs=0.001)
    off_axis = np.linalg.norm(labels.centres[:, :2], axis=1)
    assert off_axis.max() < 0.03 * np.sin(np.arctan(0.5)) + 0.002  # within the friction cone of the axis
    assert len(antipodal_grasps(trimesh.creation.box(extents=(0.2, 0.2, 0.05)), 0.0, max_width=0.13)) == 0  # too wide


def test_ggcnn_has_the_published_size_and_shapes():
    torch = pytest.importorskip("torch")
    from bt_grasp.grasping.ggcnn import GGCNN, PUBLISHED_PARAMETERS, load_ggcnn, parameter_count

    model = GGCNN()
    assert parameter_count(model) == PUBLISHED_PARAMETERS == 62_420
    outputs = model(torch.zeros(2, 1, WINDOW, WINDOW))
    assert [tuple(o.shape) for o in outputs] == [(2, 1, WINDOW, WINDOW)] * 4
    with pytest.raises(ValueError, match=r"\(B, 1, H, W\)"):
        model(torch.zeros(1, WINDOW, WINDOW))
    with pytest.raises(FileNotFoundError, match="bt-grasp train ggcnn"):
        load_ggcnn("nowhere.pt")


def test_the_inference_form_of_ggcnn_gives_the_same_maps():
    """InferenceGGCNN (sub-pixel last layer, merged heads) equals GGCNN on trained weights, at the window's and another size."""
    torch = pytest.importorskip("torch")
    from torch import nn

    from bt_grasp.grasping.ggcnn import InferenceGGCNN, load_ggcnn, subpixel_weights

    model = load_ggcnn(REPO / "weights" / "ggcnn.pt")
    fast = InferenceGGCNN(model)
    gen = torch.Generator().manual_seed(0)
    for shape in [(1, 1, 156, 156), (2, 1, 72, 96)]:
        x = torch.rand(shape, generator=gen)
        with torch.inference_mode():
            assert torch.allclose(fast(x), torch.cat(model(x), dim=1), atol=1e-5)
    with pytest.raises(ValueError, match="kernel 5, stride 2"):
        subpixel_weights(nn.ConvTranspose2d(8, 16, 5, stride=2, padding=2))


def test_the_inference_form_applies_the_relu_before_the_shuffle_to_the_bit():
    """The inference form's ReLU runs in place before the pixel shuffle (a permutation of the values): its maps equal, to
    the bit, those of the ReLU after the shuffle, as the transposed convolution it stands for has it."""
    torch = pytest.importorskip("torch")
    from torch import nn

    from bt_grasp.grasping.ggcnn import InferenceGGCNN, load_ggcnn

    fast = InferenceGGCNN(load_ggcnn(REPO / "weights" / "ggcnn.pt")).to(memory_format=torch.channels_last)

    def relu_after_the_shuffle(x: torch.Tensor) -> torch.Tensor:
        h = fast.decoder(fast.encoder(x))
        rows, cols = (n * fast.stride + fast.output_padding for n in h.shape[-2:])
        before = (fast.taps - 1) // 2
        after = before + (1 if fast.output_padding else 0)
        h = nn.functional.conv2d(nn.functional.pad(h, (before, after, before, after)), fast.up_weight, fast.up_bias)
        return fast.heads(torch.relu(nn.functional.pixel_shuffle(h, fast.stride)[..., :rows, :cols]))

    gen = torch.Generator().manual_seed(1)
    for shape in [(1, 1, 300, 300), (2, 1, 72, 96)]:
        x = torch.rand(shape, generator=gen).contiguous(memory_format=torch.channels_last)
        with torch.inference_mode():
            assert torch.equal(fast(x), relu_after_the_shuffle(x))


def test_grasp_maps_come_back_at_window_resolution_with_single_pixel_peaks():
    from bt_grasp.grasping.planar import NETWORK_STRIDE, grasp_maps

    n = WINDOW // NETWORK_STRIDE
    raw = np.zeros((4, n + 6, n + 6), np.float32)  # the network's padded output
    raw[0, 40, 60] = 1.0
    raw[1], raw[2], raw[3] = np.cos(2 * 0.4), np.sin(2 * 0.4), 0.1
    q, angle, width = grasp_maps(raw)
    assert q.shape == angle.shape == width.shape == (WINDOW, WINDOW)
    peaks = local_maxima(q, k=10, threshold=0.001)
    assert peaks.tolist() == [[80, 120]]  # the 2 x 2 plateau of one network pixel, counted once
    assert angle[80, 120] == pytest.approx(0.4, abs=1e-5) and width[80, 120] == pytest.approx(0.1 * 150 * NETWORK_STRIDE)


def _run_leaf(load, text, blackboard, cell):
    from bt_grasp.tree import Runner

    tree = load(text, blackboard=blackboard)
    runner = Runner(tree, setup_kwargs={"cell": cell})
    return runner.run(), runner.blackboard


def test_the_realignment_decision(load):
    """InWindow succeeds for a mask that fits one window with its margin, and fails (so the tree realigns) otherwise."""
    tree = "root:\n  behaviour: InWindow\n  params: {margin: 20}\n"
    mask = np.zeros((480, 640), bool)
    mask[200:260, 300:380] = True
    assert _run_leaf(load, tree, {"target_mask": mask}, cell=object())[0].succeeded
    edge = np.zeros((480, 640), bool)
    edge[200:260, 5:80] = True  # touches the image's left edge: part of the object may be out of view
    assert not _run_leaf(load, tree, {"target_mask": edge}, cell=object())[0].succeeded
    wide = np.zeros((480, 640), bool)
    wide[200:260, 100:420] = True  # wider than a 300 px window
    assert not _run_leaf(load, tree, {"target_mask": wide}, cell=object())[0].succeeded
    result, _ = _run_leaf(load, tree, {"target_mask": None}, cell=object())  # the last detection missed
    assert result.error.value == "detection_miss"


def test_grasps_are_generated_on_the_requested_object_only():
    """With the target's mask (from the simulator's ground truth), every GG-CNN grasp lands on the target, none on a neighbour
    (the ggcnn planner, called as every planner is: an observation in, a GraspSet out)."""
    from bt_grasp.grasping import GraspObservation
    from bt_grasp.planning import PLANNERS
    from bt_grasp.tools.bench.attempt import resolve_object_set
    from hal.sim.cell import make_sim_cell

    spec = PLANNERS.get("ggcnn")
    planner = spec.build(spec.options({"weights": str(REPO / "weights" / "ggcnn.pt"), "top_k": 24, "min_quality": 0.02}))
    cell = make_sim_cell("tabletop", resolve_object_set("default", 0), target="vase", seed=4)
    try:
        frame = cell.camera.capture()
        seg = cell.ground_truth.segmentation(frame.index)
        names = [o.name for o in cell.world.objects]
        mask = seg == names.index("vase")
        grasps = planner(GraspObservation(target="vase", frame=frame, mask=mask))
        assert len(grasps) > 0 and grasps.source == "ggcnn"
        vase = cell.ground_truth.object_pose("vase")[:2, 3]
        others = [cell.ground_truth.object_pose(n)[:2, 3] for n in names if n != "vase"]
        for centre in grasps.poses[:, :2, 3]:
            assert np.linalg.norm(centre - vase) < 0.05  # within the vase's 4.2 cm radius, and its outline seen from an angle
            assert all(np.linalg.norm(centre - o) > 0.08 for o in others)
        with pytest.raises(PlanningFailed) as missed:  # an empty mask: the detection missed, a typed failure the tree acts on
            planner(GraspObservation(target="vase", frame=frame, mask=np.zeros_like(mask)))
        assert missed.value.code is ErrorCode.DETECTION_MISS
    finally:
        cell.close()


def test_inpainting_is_the_nearest_valid_pixel_for_small_and_large_holes():
    from scipy import ndimage

    rng = np.random.default_rng(0)
    depth = rng.uniform(0.4, 0.6, (120, 160)).astype(np.float32)
    depth[50:54, 70:75] = 0.0  # a small hole: the bounding-box path
    big = depth.copy()
    big[10:110, 20:150] = 0.0  # holes wider than the margin: the whole-image path
    big[60, 80] = 0.45
    for d in (depth, big):
        _, (rows, cols) = ndimage.distance_transform_edt(d <= 0, return_indices=True)
        np.testing.assert_array_equal(inpaint_depth(d), d[rows, cols])
