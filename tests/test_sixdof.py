"""The 6-DoF pipeline: back-projection, outlier removal, normals, the sampler, the thesis' filter, the approach check."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from bt_grasp.geometry import pose, rot_x, rot_z
from bt_grasp.grasping import GraspSet
from bt_grasp.grasping.sixdof import SamplerParams, filter_grasps, orientation_distance, sample_grasps
from bt_grasp.perception import depth_to_points, estimate_normals, remove_outliers, voxel_downsample

EYE = np.array([-0.35, 0.0, 0.25])  # a camera in front of and above the objects, as in the printer


def single_view(mesh: trimesh.Trimesh, eye: np.ndarray = EYE, n: int = 6000) -> tuple[np.ndarray, np.ndarray]:
    """Points of a convex mesh's surface that face ``eye`` (what one depth view sees), 4 mm voxels, and their normals."""
    points, faces = trimesh.sample.sample_surface_even(mesh, n, seed=0)
    seen = np.einsum("ij,ij->i", mesh.face_normals[faces], eye - points) > 0
    cloud = voxel_downsample(points[seen], 0.004)
    return cloud, estimate_normals(cloud, eye)


def test_back_projection_of_a_rendered_object_lies_on_it():
    """The vase's masked depth in the printer, back-projected into the base frame, lies on the vase (radius 4.2 cm)."""
    from bt_grasp.tools.bench.attempt import resolve_object_set
    from hal.sim.cell import make_sim_cell

    cell = make_sim_cell("printer", resolve_object_set("default", 0), target="vase", seed=0)
    try:
        frame = cell.camera.capture()
        seg = cell.ground_truth.segmentation(frame.index)
        mask = seg == cell.ground_truth.object_names().index("vase")
        T = frame.T_base_cam
        points = depth_to_points(frame.depth, frame.intrinsics.matrix, mask) @ T[:3, :3].T + T[:3, 3]
        axis = cell.ground_truth.object_pose("vase")
    finally:
        cell.close()
    local = (points - axis[:3, 3]) @ axis[:3, :3]
    assert len(points) > 2000
    assert np.percentile(np.hypot(local[:, 0], local[:, 1]), 95) < 0.046  # sensor noise and edge pixels aside
    assert local[:, 2].min() > -0.01  # nothing below the bed it stands on


def test_outlier_removal_drops_isolated_points_and_keeps_the_surface():
    rng = np.random.default_rng(0)
    plane = np.column_stack([rng.uniform(0, 0.1, (2000, 2)), rng.normal(0, 0.0005, 2000)])
    stray = rng.uniform(0.3, 0.5, (20, 3))
    keep = remove_outliers(np.vstack([plane, stray]), neighbours=20, std_ratio=2.0)
    assert not keep[2000:].any()
    assert keep[:2000].mean() > 0.97
    assert remove_outliers(plane[:5]).all()  # too few to judge: all kept
    with pytest.raises(ValueError, match="neighbours"):
        remove_outliers(plane, neighbours=0)


def test_normals_are_the_surface_normals_facing_the_camera():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.05)
    cloud, normals = single_view(sphere)
    radial = cloud / np.linalg.norm(cloud, axis=1, keepdims=True)
    assert np.einsum("ij,ij->i", normals, radial).min() > 0.95
    with pytest.raises(ValueError, match="at least 3"):
        estimate_normals(cloud[:2], EYE)


@pytest.mark.parametrize("shape", ["cylinder", "box"])
def test_the_sampler_finds_grasps_across_a_cylinder_and_a_box(shape):
    """On one view of each shape, the sampler finds grasps whose closing axis spans the object where the fingers fit."""
    if shape == "cylinder":
        mesh = trimesh.creation.cylinder(radius=0.03, height=0.12)  # axis z, 6 cm across
    else:
        mesh = trimesh.creation.box(extents=(0.05, 0.08, 0.10))
    mesh.apply_transform(pose(rot_z(0.4), (0.0, 0.0, 0.06)))
    cloud, normals = single_view(mesh)
    grasps = sample_grasps(cloud, normals, EYE, np.random.default_rng(0), SamplerParams(samples=150))
    assert len(grasps) > 50
    assert np.all(np.diff(grasps.scores) <= 0) and grasps.scores.min() >= 0 and grasps.scores.max() <= 1
    closing = grasps.poses[:, :3, 0]
    assert np.all(grasps.widths <= SamplerParams().max_width)
    if shape == "cylinder":
        across = np.abs(closing[:, 2]) < 0.2  # closing across the axis: the width is a chord, the diameter at most
        assert across.sum() > 20
        assert abs(np.percentile(grasps.widths[across], 90) - 0.06) < 0.004  # chords off the axis are shorter
        assert np.all(np.abs(grasps.widths[across][:10] - 0.06) < 0.006)  # the best ten of them
        assert grasps.scores[across].max() > 0.9  # both pads on squarely facing surface
    else:
        side = np.abs(closing @ (rot_z(0.4) @ [0.0, 1.0, 0.0])) > 0.98  # across the 8 cm side, within 11 degrees
        assert side.sum() > 5
        assert abs(np.median(grasps.widths[side]) - 0.08) < 0.004


def test_the_sampler_refuses_a_cloud_too_small_to_grasp():
    with pytest.raises(ValueError, match="fewer than"):
        sample_grasps(np.zeros((3, 3)), np.tile([0.0, 0.0, 1.0], (3, 1)), EYE, np.random.default_rng(0))
    with pytest.raises(ValueError, match="budget"):
        SamplerParams(budget=-1.0)


def test_the_budget_stops_sampling_and_returns_what_it_has():
    cloud, normals = single_view(trimesh.creation.cylinder(radius=0.03, height=0.12))
    ticks = iter(range(1000))
    clock = lambda: float(next(ticks))  # one second per call
    few = sample_grasps(cloud, normals, EYE, np.random.default_rng(0), SamplerParams(samples=200, chunk=20, budget=1.5), clock=clock)
    every = sample_grasps(cloud, normals, EYE, np.random.default_rng(0), SamplerParams(samples=200, chunk=20))
    assert 0 < len(few) < len(every)


def test_the_filter_keeps_good_scores_near_the_present_orientation_and_ranks_them():
    R_now = rot_x(np.pi)  # approach straight down
    rotations = [R_now, R_now @ rot_z(np.pi), R_now @ rot_x(0.5), R_now @ rot_x(1.5), R_now]
    scores = [0.7, 0.9, 0.95, 0.99, 0.3]
    grasps = GraspSet.of(np.stack([pose(R) for R in rotations]), np.full(5, 0.05), np.array(scores))
    assert np.allclose(orientation_distance(grasps.poses[:, :3, :3], R_now), [0.0, 0.0, 0.5, 1.5, 0.0])  # a half turn is the same grasp
    kept = filter_grasps(grasps, R_now, min_score=0.6, max_angle=np.radians(60), angle_weight=0.5)
    assert list(kept.scores) == [0.9, 0.95, 0.7]  # 0.99 is 86 degrees away, 0.3 scores too low; 0.95 pays for its 29 degrees
    assert [r.count for r in kept.rejections] == [1, 1]


def test_the_lever_of_the_weight_is_the_centre_of_mass_off_the_closing_axis_and_ranks_the_grasps():
    from bt_grasp.grasping.sixdof import weight_lever

    down = rot_x(np.pi)  # approach straight down, closing along the base x
    centre = np.array([0.5, 0.0, 0.02])  # a rod lying along y, its centre here
    along = [pose(down, (0.5, y, 0.02)) for y in (0.0, 0.03, -0.06)]  # across the rod, at 0, 3 and 6 cm from its centre
    assert np.allclose(weight_lever(np.stack(along), centre), [0.0, 0.03, 0.06])
    # the same offset along the closing axis, or straight above the centre, turns nothing about it
    assert np.allclose(weight_lever(np.stack([pose(down, (0.53, 0.0, 0.02)), pose(down, (0.5, 0.0, 0.1))]), centre), 0.0)
    rod = np.column_stack([np.full(13, 0.5), np.linspace(-0.06, 0.06, 13), np.full(13, 0.02)])
    grasps = GraspSet.of(np.stack(along), np.full(3, 0.03), np.array([0.8, 0.9, 0.95])).of_object(rod)
    assert list(filter_grasps(grasps, down, 0.5, np.radians(60)).scores) == [0.95, 0.9, 0.8]
    # at 5 per metre the 6 cm lever costs 0.3 and the 3 cm one 0.15: the centred grasp first
    assert list(filter_grasps(grasps, down, 0.5, np.radians(60), lever_weight=5.0).scores) == [0.8, 0.9, 0.95]
    with pytest.raises(ValueError, match="object points"):
        filter_grasps(GraspSet.of(np.stack(along), np.full(3, 0.03), np.ones(3)), down, 0.5, np.radians(60), lever_weight=5.0)


def test_a_grasp_whose_approach_crosses_a_wall_is_rejected_though_the_grasp_itself_is_clear(load):
    """CloudCollisions checks the way in: a wall of points 8 cm behind the grasp, across its approach."""
    from bt_grasp.tree import Runner

    T = pose(rot_x(np.pi), (0.5, 0.0, 0.2))  # approach straight down
    grasps = GraspSet.of(np.stack([T, pose(rot_x(np.pi), (0.5, 0.5, 0.2))]), np.array([0.04, 0.04]))
    g = np.linspace(-0.15, 0.15, 40)
    wall = np.column_stack([0.5 + np.repeat(g, 40), np.tile(g, 40), np.full(1600, 0.2 + 0.45)])  # 45 cm above the first grasp: beyond the gripper's 25 cm behind its TCP
    tree = "root:\n  behaviour: CloudCollisions\n  params: {pregrasp_distance: %s}\n"
    for distance, kept in ((0.1, 2), (0.4, 1)):
        runner = Runner(load(tree % distance, blackboard={"grasps": grasps, "workspace_cloud": wall}), setup_kwargs={"cell": object()})
        assert runner.run().succeeded
        assert len(runner.blackboard.get("/grasps")) == kept


def test_the_evaluator_sees_the_object_in_the_grasp_frame():
    """A point on the TCP's closing axis lands on the x axis; points beyond the crop are left out; an empty crop is zeros."""
    from bt_grasp.grasping.evaluator import CROP_RADIUS, grasp_frame_points

    T = pose(rot_z(np.pi / 2) @ rot_x(np.pi), (0.5, 0.1, 0.2))  # approach down, closing along base y
    points = np.array([[0.5, 0.13, 0.2], [0.5, 0.1, 0.2 + CROP_RADIUS + 0.01]])  # 3 cm along the closing axis; one too far
    local = grasp_frame_points(points, T[None], np.random.default_rng(0), n_points=8)
    assert local.shape == (1, 8, 3) and local.dtype == np.float32
    assert np.allclose(local[0], [0.03, 0.0, 0.0], atol=1e-6)  # only the near point, drawn eight times
    far = grasp_frame_points(points[1:], T[None], np.random.default_rng(0), n_points=4)
    assert not far.any()
    turned = grasp_frame_points(points, (T @ pose(rot_z(np.pi)))[None], np.random.default_rng(0), n_points=1)
    assert np.allclose(turned[0, 0], [-0.03, 0.0, 0.0], atol=1e-6)  # the half-turned grasp sees it mirrored: the symmetry training uses


def test_the_evaluator_learns_a_rule_its_trials_follow(tmp_path):
    """Trials whose outcome is 'the object's points are centred between the pads' train an evaluator that predicts it."""
    pytest.importorskip("torch")
    from bt_grasp.grasping.evaluator import GraspEvaluatorModel, grasp_frame_points
    from bt_grasp.grasping.train_evaluator import train

    rng = np.random.default_rng(0)
    n = 400
    offsets = rng.uniform(-0.04, 0.04, n)  # how far off the closing axis's centre the object lies
    blob = rng.normal(0.0, 0.01, (n, 256, 3))
    blob[:, :, 0] += offsets[:, None]
    np.savez_compressed(tmp_path / "trials.npz", points=blob.astype(np.float16), widths=np.full(n, 0.04), labels=np.abs(offsets) < 0.015,
                        scores=np.zeros(n), objects=np.array(["blob"] * n), poses=np.tile(np.eye(4), (n, 1, 1)), object_poses=np.tile(np.eye(4), (n, 1, 1)))
    metrics = train(tmp_path, tmp_path / "evaluator.pt", epochs=40, seed=0)
    assert metrics["accuracy"] > 0.85 and metrics["top_quarter_success_rate"] > metrics["held_out_success_rate"]
    model = GraspEvaluatorModel(tmp_path / "evaluator.pt")
    centred = rng.normal(0.0, 0.01, (300, 3)) + (0.5, 0.0, 0.2)
    T = np.stack([pose(t=(0.5, 0.0, 0.2)), pose(t=(0.5 - 0.035, 0.0, 0.2))])  # on the blob, and 3.5 cm off it along x
    assert grasp_frame_points(centred, T, rng).shape == (2, 256, 3)
    p_on, p_off = model.score(centred, T, np.array([0.04, 0.04]))
    assert p_on > 0.5 > p_off
    refined, p_refined = model.refine(centred, T[1:], np.array([0.04]), steps=12, step_m=0.003)
    assert p_refined[0] > 0.5 and abs(refined[0, 0, 3] - 0.5) < 0.015  # moved onto the blob by the evaluator's gradient
    assert np.allclose(refined[0, :3, :3] @ refined[0, :3, :3].T, np.eye(3), atol=1e-9)
    with pytest.raises(FileNotFoundError, match="bt-grasp train evaluator"):
        GraspEvaluatorModel(tmp_path / "nowhere.pt")


def test_a_window_of_the_frame_back_projects_to_the_same_points():
    from types import SimpleNamespace

    from bt_grasp.perception import frame_cloud

    rng = np.random.default_rng(0)
    K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
    frame = SimpleNamespace(depth=rng.uniform(0.4, 0.6, (480, 640)).astype(np.float32), intrinsics=SimpleNamespace(matrix=K),
                            T_base_cam=pose(rot_x(np.pi), (0.4, 0.0, 0.6)))
    mask = np.zeros((480, 640), bool)
    mask[100:200, 300:420] = True
    assert np.allclose(frame_cloud(frame, window=(100, 200, 300, 420)), frame_cloud(frame, mask))
    assert np.allclose(frame_cloud(frame, stride=2, window=(100, 200, 300, 420)), frame_cloud(frame, mask & (np.arange(480)[:, None] % 2 == 0)
                                                                                               & (np.arange(640)[None] % 2 == 0), 1))


def test_grasp_trials_are_written_and_a_rerun_makes_only_the_missing_ones(tmp_path):
    from bt_grasp.tools.datasets.grasp_trials import generate

    summary = generate(tmp_path, trials=4, seed=0)
    with np.load(tmp_path / "trials.npz") as data:
        first = {k: data[k] for k in data.files}
    assert summary["kept"] + summary["skipped"] == 4 and summary["kept"] >= 2 and first["points"].shape == (summary["kept"], 256, 3)
    assert first["labels"].sum() == summary["successes"] and first["poses"].shape == (summary["kept"], 4, 4)
    journal = tmp_path / "samples.jsonl"
    journal.write_text("\n".join(journal.read_text().splitlines()[1:]) + "\n")  # trial 0 lost
    again = generate(tmp_path, trials=4, seed=0)
    assert {k: v for k, v in again.items() if k != "seconds"} == {k: v for k, v in summary.items() if k != "seconds"}
    with np.load(tmp_path / "trials.npz") as data:
        assert all(np.array_equal(data[k], first[k]) for k in first)


def test_the_hand_test_scores_and_centres_proposed_grasps_as_the_sampler_does():
    from bt_grasp.grasping.sixdof import score_hands

    mesh = trimesh.creation.box(extents=(0.05, 0.08, 0.10))
    mesh.apply_transform(pose(t=(0.0, 0.0, 0.06)))
    cloud, normals = single_view(mesh)
    across = np.eye(4)
    across[:3, :3] = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])  # closing along y, approach along -x
    off_centre, beside = across.copy(), across.copy()
    across[:3, 3] = (0.0, 0.0, 0.06)
    off_centre[:3, 3] = (0.0, 0.02, 0.06)  # 2 cm off along the closing axis: centred again on the points
    beside[:3, 3] = (0.0, 0.2, 0.06)  # nothing between the pads
    grasps = score_hands(cloud, normals, EYE, np.stack([across, off_centre, beside]), source="test")
    assert len(grasps) == 2 and grasps.source == "test"
    assert np.allclose(grasps.poses[:, :3, 3], [0.0, 0.0, 0.06], atol=0.004)
    assert np.allclose(grasps.widths, 0.08, atol=0.006)  # the points' extent across the 8 cm side
    assert np.all((grasps.scores >= 0.0) & (grasps.scores <= 1.0))


def test_the_learned_sampler_learns_where_its_trials_grasp(tmp_path):
    """Trials that all held a box from the front (approach along +x) train a sampler whose proposals come from the front."""
    pytest.importorskip("torch")
    from bt_grasp.grasping.train_vae import train
    from bt_grasp.grasping.vae import GraspVAESampler, decode_grasps, encode_grasps

    rng = np.random.default_rng(0)
    n = 64
    points, poses = [], []
    for _ in range(n):
        mesh = trimesh.creation.box(extents=(0.05, 0.07, 0.08))
        centre = np.array([0.7, 0.0, 0.14]) + rng.uniform(-0.05, 0.05, 3) * (1, 1, 0)
        mesh.apply_transform(pose(t=centre))
        cloud, _ = single_view(mesh, eye=centre + (-0.35, 0.0, 0.25), n=1500)
        T = np.eye(4)
        T[:3, :3] = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]) @ rot_z(0.0)  # closing y, approach +x
        T[:3, 3] = centre + (rng.normal(0.0, 0.005), 0.0, rng.normal(0.0, 0.005))
        local = (cloud - T[:3, 3]) @ T[:3, :3]
        points.append(local[rng.choice(len(local), 256)])
        poses.append(T)
    np.savez_compressed(tmp_path / "trials.npz", points=np.array(points, np.float16), widths=np.full(n, 0.07), labels=np.ones(n, bool),
                        scores=np.ones(n), objects=np.array(["box"] * n), poses=np.array(poses), object_poses=np.array(poses))
    T_check, w_check = decode_grasps(encode_grasps(np.array(poses[:3]), np.full(3, 0.07), np.zeros(3)), np.zeros(3))
    assert np.allclose(T_check, poses[:3]) and np.allclose(w_check, 0.07)  # the code is the grasp
    metrics = train(tmp_path, tmp_path / "vae.pt", epochs=25, batch_size=32, seed=0)
    assert (tmp_path / "vae.json").is_file() and metrics["successful_trials"] == n
    sampler = GraspVAESampler(tmp_path / "vae.pt")
    box = trimesh.creation.box(extents=(0.05, 0.07, 0.08))
    box.apply_transform(pose(t=(0.7, 0.0, 0.14)))
    cloud, normals = single_view(box, eye=np.array([0.35, 0.0, 0.39]), n=1500)
    T, _ = sampler.propose(cloud, 200, np.random.default_rng(1))
    assert np.median(T[:, 0, 2]) > 0.7  # approaching along +x, as every trial did
    assert np.median(np.linalg.norm(T[:, :3, 3] - (0.7, 0.0, 0.14), axis=1)) < 0.03
    grasps = sampler.sample(cloud, normals, np.array([0.35, 0.0, 0.39]), 200, np.random.default_rng(1))
    assert len(grasps) > 0 and grasps.source == "vae" and np.all(np.diff(grasps.scores) <= 0)
    with pytest.raises(FileNotFoundError, match="bt-grasp train sampler"):
        GraspVAESampler(tmp_path / "nowhere.pt")


def test_each_grasp_opens_as_wide_as_its_check_cleared_and_the_motion_opens_that_wide(load):
    """CloudCollisions tries the widest opening first: a grasp with a wall 3.5 cm off its pad keeps the narrow margin, a
    free one the wide margin; SelectReachable's choice carries that opening, and Grip pre_grasp opens to it."""
    from bt_grasp.collision import clear_along_approach
    from bt_grasp.grasping import PlannedGrasp

    T_free, T_tight = pose(rot_x(np.pi), (0.5, 0.3, 0.2)), pose(rot_x(np.pi), (0.5, 0.0, 0.2))
    grasps = GraspSet.of(np.stack([T_tight, T_free]), np.array([0.04, 0.04]))
    for x in np.linspace(0.015, 0.08, 30):  # walls beside the tight grasp's fingers, along its closing axis (base x)
        wall = np.array([[0.5 + s * x, y, z] for s in (-1, 1) for y in np.linspace(-0.05, 0.05, 15) for z in np.linspace(0.15, 0.25, 15)])
        if clear_along_approach(T_tight[None], [0.04], wall, 0.02, 0.1, 4)[0] and not clear_along_approach(T_tight[None], [0.04], wall, 0.04, 0.1, 4)[0]:
            break
    else:
        pytest.fail("no wall distance that a 2 cm margin clears and a 4 cm one does not")
    tree = "root:\n  behaviour: CloudCollisions\n  params: {opening_margins: [0.04, 0.02], pregrasp_distance: 0.1}\n"
    from bt_grasp.tree import Runner

    runner = Runner(load(tree, blackboard={"grasps": grasps, "workspace_cloud": wall}), setup_kwargs={"cell": object()})
    assert runner.run().succeeded
    kept = runner.blackboard.get("/grasps")
    assert len(kept) == 2 and np.allclose(kept.openings, [0.06, 0.08])
    assert PlannedGrasp(kept.poses[0], 0.04, np.zeros(6), np.zeros(6), 0.1, float(kept.openings[0])).opening == pytest.approx(0.06)
    with pytest.raises(Exception, match="opening_margins"):
        load("root:\n  behaviour: CloudCollisions\n  params: {opening_margins: [-0.01]}\n", blackboard={"grasps": grasps, "workspace_cloud": wall})


def test_a_detection_too_small_to_plan_on_is_a_miss_and_unmeasured_depth_a_camera_fault():
    """A fragment of a partly hidden object is no camera fault (a clearing round would end on it as on a hardware fault);
    a mask large enough whose depth the sensor did not measure is one."""
    from types import SimpleNamespace

    from bt_grasp.errors import ErrorCode, PlanningFailed
    from bt_grasp.perception import object_cloud

    K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
    depth = np.full((480, 640), 0.5, np.float32)
    frame = SimpleNamespace(depth=depth, intrinsics=SimpleNamespace(matrix=K), T_base_cam=pose(rot_x(np.pi), (0.4, 0.0, 0.6)))
    fragment = np.zeros((480, 640), bool)
    fragment[200:207, 300:307] = True  # 7 x 7 pixels: 9 left off the edge
    with pytest.raises(PlanningFailed) as miss:
        object_cloud(frame, fragment)
    assert miss.value.code is ErrorCode.DETECTION_MISS and "too small a detection" in str(miss.value)
    sparse = np.zeros((480, 640), bool)
    sparse[200:240, 300:302] = True  # 80 pixels, 36 off the edge; at 3 mm voxels a thin sliver of about 6 cells
    with pytest.raises(PlanningFailed) as small:
        object_cloud(frame, sparse, erode_px=0)
    assert small.value.code is ErrorCode.DETECTION_MISS and "left after filtering" in str(small.value)
    block = np.zeros((480, 640), bool)
    block[150:250, 250:350] = True
    unmeasured = SimpleNamespace(depth=np.where(block, 0.0, depth).astype(np.float32), intrinsics=frame.intrinsics, T_base_cam=frame.T_base_cam)
    with pytest.raises(PlanningFailed) as fault:
        object_cloud(unmeasured, block)
    assert fault.value.code is ErrorCode.CAMERA_FAULT
    assert len(object_cloud(frame, block).points) >= 30


def test_the_samplers_cross_products_are_numpys_to_the_bit():
    from bt_grasp.grasping.sixdof import cross

    rng = np.random.default_rng(1)
    a, b = rng.normal(size=(500, 3)), rng.normal(size=(500, 3))
    np.testing.assert_array_equal(cross(a, b), np.cross(a, b))
    np.testing.assert_array_equal(cross(a, b[:1]), np.cross(a, b[:1]))  # broadcast


def test_nearest_distances_are_the_kd_trees_to_the_bit():
    """On a dense surface with strays, on duplicated points and on a sparse random cloud (where most points fall back to
    the k-d tree), the distances to the k nearest points are cKDTree's, to the bit."""
    from scipy.spatial import cKDTree

    from bt_grasp.perception.cloud import nearest_distances

    rng = np.random.default_rng(2)
    surface = np.column_stack([rng.uniform(0, 0.1, (3000, 2)), 0.02 * np.sin(40 * rng.uniform(0, 0.1, 3000))])
    clouds = [np.vstack([surface, rng.uniform(-0.2, 0.3, (40, 3))]), np.repeat(surface[:400], 3, axis=0), rng.uniform(0, 1, (300, 3)),
              surface[:25]]
    for cloud in clouds:
        for k in (1, 5, 21):
            np.testing.assert_array_equal(nearest_distances(cloud, k), cKDTree(cloud).query(cloud, k=k)[0].reshape(-1, k))
    with pytest.raises(ValueError, match="k must lie"):
        nearest_distances(surface[:3], 4)


def test_grasp_sets_made_from_a_set_keep_its_grasps_in_order():
    """keep, sorted_by, with_openings and of_object: the right grasps, widths, scores and openings (made without checking the
    poses again); a sort key or openings of another length, and poses that are not rotations, are refused."""
    rng = np.random.default_rng(3)
    poses = np.repeat(np.eye(4)[None], 6, axis=0)
    poses[:, :3, 3] = rng.normal(size=(6, 3))
    grasps = GraspSet.of(poses, np.linspace(0.01, 0.06, 6), rng.random(6), source="test")
    kept = grasps.keep(grasps.scores > 0.3, "filter", "low").sorted_by(-grasps.scores[grasps.scores > 0.3])
    order = np.flatnonzero(grasps.scores > 0.3)[np.argsort(-grasps.scores[grasps.scores > 0.3], kind="stable")]
    np.testing.assert_array_equal(kept.poses, poses[order])
    np.testing.assert_array_equal(kept.widths, grasps.widths[order])
    np.testing.assert_array_equal(kept.openings, grasps.openings[order])
    assert kept.source == "test" and [r.stage for r in kept.rejections] == ["filter"] and kept.rejections[0].count == 6 - len(order)
    opened = kept.with_openings(0.01).of_object(np.zeros((4, 3)))
    np.testing.assert_allclose(opened.openings, kept.widths + 0.01)
    assert opened.object_points.shape == (4, 3) and kept.object_points is None  # the set it was made from is unchanged
    with pytest.raises(ValueError, match="sort key"):
        grasps.sorted_by(np.zeros(5))
    with pytest.raises(ValueError, match="opening margins"):
        grasps.with_openings(np.zeros(5))
    poses[0, :3, :3] *= 2.0
    with pytest.raises(ValueError, match="proper rotation"):
        GraspSet.of(poses, np.full(6, 0.02))


def test_voxel_downsampling_by_bins_is_the_sorted_ones_to_the_bit(monkeypatch):
    """The bin per voxel of the box (small boxes) and the sort of the occupied voxels (large ones) give the same centroids."""
    from bt_grasp.perception import cloud

    rng = np.random.default_rng(5)
    points = np.vstack([rng.uniform(-0.3, 0.4, (20000, 3)), rng.normal(0.1, 0.01, (5000, 3))])
    by_bins = [voxel_downsample(points, v) for v in (0.003, 0.008, 0.05)]
    monkeypatch.setattr(cloud, "VOXEL_BINS", 0)
    for v, got in zip((0.003, 0.008, 0.05), by_bins):
        np.testing.assert_array_equal(got, voxel_downsample(points, v))


def test_a_frames_cloud_is_its_depth_back_projected_into_the_base_frame():
    """frame_cloud (strided, windowed, masked) is depth_to_points moved by T_base_cam, to float rounding (1e-12 m)."""
    from types import SimpleNamespace

    from bt_grasp.geometry import look_at
    from bt_grasp.perception import frame_cloud

    rng = np.random.default_rng(6)
    depth = rng.uniform(0.3, 0.9, (48, 64)).astype(np.float32)
    depth[rng.random((48, 64)) < 0.1] = 0.0
    K = np.array([[60.0, 0.0, 31.7], [0.0, 61.0, 23.2], [0.0, 0.0, 1.0]])
    T = look_at(np.array([0.4, 0.1, 0.6]), np.array([0.5, 0.0, 0.0]))
    frame = SimpleNamespace(depth=depth, intrinsics=SimpleNamespace(matrix=K), T_base_cam=T)
    mask = rng.random((48, 64)) < 0.5
    np.testing.assert_allclose(frame_cloud(frame), depth_to_points(depth, K) @ T[:3, :3].T + T[:3, 3], rtol=0, atol=1e-12)
    K2 = np.array([[30.0, 0.0, (31.7 - 8) / 2], [0.0, 30.5, (23.2 - 4) / 2], [0.0, 0.0, 1.0]])
    expected = depth_to_points(depth[4:40:2, 8:60:2], K2, mask[4:40:2, 8:60:2]) @ T[:3, :3].T + T[:3, 3]
    np.testing.assert_allclose(frame_cloud(frame, mask, stride=2, window=(4, 40, 8, 60)), expected, rtol=0, atol=1e-12)


def test_the_samplers_hands_are_those_of_the_hand_tests_definition():
    """The compiled kernel's hands, widths and scores, against the hand test written out in numpy for every (point,
    hand, depth): a hand fits when its closing region (|y| within half the pad's width, z within half its length of the
    depth) holds at least ``min_points`` points and none beyond the opening (|x| over half the widest); it is centred on
    them along x, as wide as they spread, scored by the best-facing normal at each pad (at least 0.5 at a pad facing away
    from the camera).  Shallow depths too."""
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=24)
    mesh.apply_transform(pose(t=(0.0, 0.0, 0.05)))
    cloud, normals = single_view(mesh, n=3000)
    params = SamplerParams(samples=12, depths=(-0.02, 0.0, 0.015, 0.03))
    grasps = sample_grasps(cloud, normals, EYE, np.random.default_rng(5), params)

    from bt_grasp.grasping.sixdof import hand_rotations, tangent_frames

    chosen = np.random.default_rng(5).choice(len(cloud), size=params.samples, replace=False)
    t1, t2 = tangent_frames(normals[chosen])
    rotations = hand_rotations(normals[chosen], t1, t2, params)
    expected = []
    for s, c in enumerate(cloud[chosen]):
        for R in rotations[s]:
            local = (cloud - c) @ R  # the points in the hand's frame (columns: x closing, y, z approach)
            facing = normals @ R[:, 0]
            for depth in params.depths:
                inside = (np.abs(local[:, 1]) <= params.pad_width / 2) & (np.abs(local[:, 2] - depth) <= params.pad_length / 2)
                x = local[inside, 0]
                if len(x) < params.min_points or np.any(np.abs(x) > params.max_width / 2):
                    continue
                lo, hi = x.min(), x.max()
                q_lo = max(0.0, (-facing[inside][x <= lo + params.contact_band]).max())
                q_hi = max(0.0, facing[inside][x >= hi - params.contact_band].max())
                view_x = (EYE - c) @ R[:, 0]
                q_lo, q_hi = (q_lo if view_x < 0 else max(q_lo, 0.5)), (q_hi if view_x > 0 else max(q_hi, 0.5))
                centre = c + R[:, 0] * (lo + hi) / 2 + R[:, 2] * depth
                expected.append((*centre, hi - lo, (q_lo + q_hi) / 2))
    assert len(expected) > 50
    def in_order(rows: np.ndarray) -> np.ndarray:  # ordered by their values to 1e-9 (rounding does not reorder them)
        return rows[np.lexsort(np.round(rows, 9).T[::-1])]

    found = np.column_stack([grasps.poses[:, :3, 3], grasps.widths, grasps.scores])
    assert found.shape == (len(expected), 5)
    np.testing.assert_allclose(in_order(found), in_order(np.array(expected)), atol=1e-12)
