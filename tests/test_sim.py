"""The simulated cell: determinism, kinematic consistency, depth, picks that hold and grasps that slip, devices."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bt_grasp.collision import tcp_in_flange_frame
from bt_grasp.geometry import invert, pose
from bt_grasp.motion import EnvelopeViolation, JointTrajectory, plan_joint_motion
from bt_grasp.perception import depth_to_points
from hal.interfaces import DeviceFault, GripperStatus, MotionStatus
from hal.sim.cell import make_sim_cell
from hal.sim.objects import DEFAULT_CLASSES, ObjectSpec, Piece, ReferenceGrasp, default_objects, mesh_objects
from hal.sim.scene import SceneError, load_scene
from hal.sim.scripted import grip, move_joints, move_line, pick, reference_grasp, wait

T_TOOL0_TCP = tcp_in_flange_frame()


@pytest.fixture
def cell():
    c = make_sim_cell("tabletop", seed=3, target="vase")
    yield c
    c.close()


def test_the_same_seed_gives_the_same_scene_images_and_outcome():
    a, b, other = (make_sim_cell("tabletop", seed=s) for s in (5, 5, 6))
    assert a.ground_truth.object_names() == b.ground_truth.object_names()
    for name in a.ground_truth.object_names():
        np.testing.assert_array_equal(a.ground_truth.object_pose(name), b.ground_truth.object_pose(name))
    fa, fb, fo = a.camera.capture(), b.camera.capture(), other.camera.capture()
    np.testing.assert_array_equal(fa.rgb, fb.rgb)
    np.testing.assert_array_equal(fa.depth, fb.depth)
    assert not np.array_equal(fa.rgb, fo.rgb)
    outcomes = []
    for c in (a, b):
        name = c.ground_truth.object_names()[0]
        T, width = reference_grasp(c, name)
        pick(c, T, width)
        outcomes.append(c.ground_truth.object_pose(name))
    np.testing.assert_array_equal(outcomes[0], outcomes[1])
    for c in (a, b, other):
        c.close()


def test_tool0_matches_forward_kinematics(cell):
    rng = np.random.default_rng(0)
    for q in rng.uniform(-np.pi, np.pi, size=(50, 6)):
        cell.arm.set_joints(q)
        np.testing.assert_allclose(cell.arm.tool0_pose(), cell.kinematics.fk_tool0(q), atol=1e-6)


def test_ik_solutions_put_the_simulated_tcp_on_the_pose(cell):
    rng = np.random.default_rng(1)
    kin = cell.kinematics
    targets = kin.fk(rng.uniform(-2.5, 2.5, size=(40, 6)))
    solutions = kin.ik(targets)
    for T, q, ok in zip(targets, solutions.q, solutions.valid):
        for qq in q[ok]:
            cell.arm.set_joints(qq)
            np.testing.assert_allclose(cell.arm.tool0_pose() @ T_TOOL0_TCP, T, atol=1e-6)


def test_a_planned_trajectory_arrives_within_1_mm_and_stays_in_the_envelope(cell):
    kin, envelope = cell.kinematics, cell.arm.envelope
    start = cell.arm.joint_positions()
    goal = kin.fk(start)
    goal[:3, 3] += [0.08, -0.1, -0.25]
    q_goal = kin.ik(goal, q_ref=start).best()[0]
    cell.arm.execute(plan_joint_motion(np.stack([start, q_goal])))
    measured = []
    while cell.arm.status() is MotionStatus.MOVING:
        cell.clock.advance_to(cell.clock.now() + envelope.dt)
        measured.append(cell.arm.joint_positions())
    assert cell.arm.status() is MotionStatus.SUCCEEDED
    assert np.linalg.norm(cell.arm.tool0_pose()[:3, 3] @ np.eye(3) - (goal @ invert(T_TOOL0_TCP))[:3, 3]) < 1e-3
    measured = np.array(measured)
    assert np.all(measured >= np.array(envelope.lower)) and np.all(measured <= np.array(envelope.upper))
    tcp = kin.fk(measured)[:, :3, 3]
    assert np.all(tcp >= envelope.workspace_lo) and np.all(tcp <= envelope.workspace_hi)
    speed = np.abs(np.diff(measured, axis=0)) / envelope.dt
    assert speed.max() <= np.max(envelope.limits.max_velocity) * 1.05


def test_back_projected_depth_recovers_a_known_box():
    box = ObjectSpec("box", (Piece("box", (0.06, 0.04, 0.05), pose(t=(0.0, 0.0, 0.025))),), mass=0.2)
    c = make_sim_cell("tabletop", {"box": box}, classes=["box"], seed=2)
    frame = c.camera.capture()
    mask = c.ground_truth.segmentation(frame.index) == 0
    points = depth_to_points(frame.depth, frame.intrinsics.matrix, mask)
    points_base = points @ frame.T_base_cam[:3, :3].T + frame.T_base_cam[:3, 3]
    top = points_base[points_base[:, 2] > points_base[:, 2].max() - 0.004]
    T_obj = c.ground_truth.object_pose("box")
    local = (top - T_obj[:3, 3]) @ T_obj[:3, :3]
    size_x = np.percentile(local[:, 0], 99.5) - np.percentile(local[:, 0], 0.5)
    size_y = np.percentile(local[:, 1], 99.5) - np.percentile(local[:, 1], 0.5)
    height = np.median(top[:, 2])
    assert abs(size_x - 0.06) < 0.003 and abs(size_y - 0.04) < 0.003 and abs(height - 0.05) < 0.003
    c.close()


@pytest.mark.parametrize("cls", DEFAULT_CLASSES)
def test_each_object_is_lifted_and_carried_to_its_bin(cls):
    c = make_sim_cell("tabletop", seed=1, target=cls)
    T, width = reference_grasp(c, cls)
    z0 = c.ground_truth.object_pose(cls)[2, 3]
    assert pick(c, T, width) is GripperStatus.OBJECT_DETECTED
    assert c.ground_truth.object_pose(cls)[2, 3] - z0 > 0.15
    above_bin = T.copy()
    above_bin[:3, 3] = c.bins.bin_for(cls).T_base_drop[:3, 3] + [0.0, 0.0, 0.05]
    assert move_joints(c, c.kinematics.ik(above_bin, q_ref=c.arm.joint_positions()).best()[0]) is MotionStatus.SUCCEEDED
    assert c.ground_truth.in_contact_with_fingers(cls)  # held through the transport
    grip(c, 0.14)
    c.clock.advance_to(c.clock.now() + 1.0)
    assert c.ground_truth.in_bin(cls, cls) and c.ground_truth.bin_of(cls) is c.bins.bin_for(cls)
    c.close()


def test_an_object_is_lifted_out_of_the_printer_from_its_open_side():
    c = make_sim_cell("printer", seed=4, target="vase")
    T_obj = c.ground_truth.object_pose("vase")
    side = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # approach +x, closing along y, camera up
    T = pose(side, T_obj[:3, 3] + [0.0, 0.0, 0.045])
    status = pick(c, T, 0.084, approach=np.array([-0.22, 0.0, 0.0]), lift=np.array([0.0, 0.0, 0.03]))
    assert status is GripperStatus.OBJECT_DETECTED
    out = T.copy()
    out[:3, 3] += [-0.3, 0.0, 0.03]
    assert move_line(c, out) is MotionStatus.SUCCEEDED
    assert c.ground_truth.in_contact_with_fingers("vase")
    assert c.ground_truth.object_pose("vase")[0, 3] < 0.55  # outside the printer's open front
    c.close()


def test_a_grasp_with_the_pads_on_the_vase_flank_slips():
    c = make_sim_cell("tabletop", seed=1, target="vase")
    T, width = reference_grasp(c, "vase")
    T[:3, 3] += T[:3, :3] @ [0.0, 0.035, 0.0]  # 35 mm off the axis: only the pads' edges touch the curved flank
    z0 = c.ground_truth.object_pose("vase")[2, 3]
    pick(c, T, width)
    assert c.ground_truth.object_pose("vase")[2, 3] - z0 < 0.01
    assert not c.ground_truth.in_contact_with_fingers("vase")
    c.close()


def test_blocked_motion_is_a_protective_stop_until_reset(cell):
    kin = cell.kinematics
    T = kin.fk(cell.arm.joint_positions())
    T[2, 3] = 0.0  # the fingertips 3 cm into the table
    goal = kin.ik(T, q_ref=cell.arm.joint_positions()).best()[0]
    cell.arm.execute(plan_joint_motion(np.stack([cell.arm.joint_positions(), goal])))
    assert wait(cell, cell.arm, MotionStatus.MOVING) is MotionStatus.PROTECTIVE_STOP
    with pytest.raises(DeviceFault, match="protective stop"):
        cell.arm.execute(plan_joint_motion(np.stack([cell.arm.joint_positions(), cell.observe_joints])))
    cell.arm.reset()
    assert cell.arm.status() is MotionStatus.IDLE
    assert move_joints(cell, cell.observe_joints) is MotionStatus.SUCCEEDED


def test_the_arm_refuses_what_the_envelope_refuses(cell):
    q = cell.arm.joint_positions()
    jump = np.stack([q, q + 0.3])
    with pytest.raises(EnvelopeViolation):
        cell.arm.execute(JointTrajectory(jump))
    cell.clock.advance_to(cell.clock.now() + 0.5)
    assert cell.arm.status() is MotionStatus.IDLE
    np.testing.assert_allclose(cell.arm.joint_positions(), q, atol=1e-4)


def test_stop_decelerates_and_reports_stopped(cell):
    q = cell.arm.joint_positions()
    cell.arm.execute(plan_joint_motion(np.stack([q, q + [2.5, 0, 0, 0, 0, 0]])))
    cell.clock.advance_to(cell.clock.now() + 0.6)
    cell.arm.stop()
    assert cell.arm.status() is MotionStatus.STOPPED
    cell.clock.advance_to(cell.clock.now() + 1.0)
    assert 0.3 < cell.arm.joint_positions()[0] - q[0] < 2.0  # it stopped well short of the goal
    assert np.abs(cell.arm.joint_velocities()).max() < 1e-3


def test_gripper_ranges_are_enforced(cell):
    for args in ((0.2, 0.1, 40.0), (0.05, 0.5, 40.0), (0.05, 0.1, 200.0), (float("nan"), 0.1, 40.0)):
        with pytest.raises(ValueError, match="outside the 2F-140"):
            cell.gripper.move(*args)
    assert grip(cell, 0.05) is GripperStatus.ARRIVED and abs(cell.gripper.width() - 0.05) < 0.002


def test_user_meshes_are_loaded_by_path(tmp_path):
    import trimesh

    trimesh.creation.box(extents=(0.05, 0.03, 0.04)).export(tmp_path / "brick.stl")
    trimesh.creation.cylinder(radius=0.02, height=0.08).export(tmp_path / "peg.obj")
    objects = mesh_objects(tmp_path)
    assert sorted(objects) == ["brick", "peg"]
    c = make_sim_cell("tabletop", objects, classes=["brick", "peg"], seed=0)
    frame = c.camera.capture()
    seen = set(np.unique(c.ground_truth.segmentation(frame.index)))
    assert {0, 1} <= seen
    for name in ("brick", "peg"):
        assert 0.0 <= c.ground_truth.object_pose(name)[2, 3] < 0.01  # resting on the table
    c.close()
    with pytest.raises(FileNotFoundError, match="does not exist"):
        mesh_objects(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no .obj or .stl"):
        mesh_objects(tmp_path / "empty")


def test_light_darkens_the_colour_image():
    bright = make_sim_cell("tabletop", seed=2, light=1.0)
    dark = make_sim_cell("tabletop", seed=2, light=0.3)
    assert dark.camera.capture().rgb.mean() < 0.45 * bright.camera.capture().rgb.mean()
    bright.close()
    dark.close()


def test_depth_has_noise_and_holes_at_discontinuities(cell):
    frame = cell.camera.capture()
    assert frame.depth.dtype == np.float32 and frame.rgb.dtype == np.uint8
    seg = cell.ground_truth.segmentation(frame.index)
    edges = np.zeros(seg.shape, dtype=bool)
    edges[:, 1:] |= seg[:, 1:] != seg[:, :-1]
    assert (frame.depth[edges] == 0).mean() > 0.3  # stereo shadows at object outlines
    assert (frame.depth[~edges] == 0).mean() < 0.05
    cell.clock.advance_to(cell.clock.now() + 0.05)
    later = cell.camera.capture()
    assert later.index > frame.index and not np.array_equal(later.depth, frame.depth)  # fresh noise
    assert abs(np.median(later.depth[later.depth > 0]) - np.median(frame.depth[frame.depth > 0])) < 0.002


def test_scene_files_are_validated_with_locations(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\nfurniture:\n  - {name: t, box: [1, 1], at: [0, 0, 0]}\nplacement: {lo: [0, 0], hi: [1, 1], count: 0}\nlight: 2\n")
    with pytest.raises(SceneError) as info:
        load_scene(bad)
    messages = [str(d).replace(f"{tmp_path}/", "") for d in info.value.diagnostics]
    assert messages == [
        "bad.yaml:1:1: observe: missing or not a mapping {eye, target}",
        "bad.yaml:3:20: furniture[0].box: must be a list of 3 numbers, got [1, 1]",
        "bad.yaml:4:44: placement.count: must be at least 1, got 0",
        "bad.yaml:5:8: light: must be between 0 and 1, got 2.0",
    ]
    with pytest.raises(SceneError, match="no scene file"):
        load_scene(tmp_path / "missing.yaml")


def test_a_user_scene_file_builds(tmp_path):
    scene = tmp_path / "shelf.yaml"
    scene.write_text(
        "name: shelf\nfurniture:\n  - {name: table, box: [1.2, 1.2, 0.04], at: [0.3, 0, -0.02]}\n"
        "  - {name: shelf, box: [0.3, 0.6, 0.02], at: [0.55, 0, 0.1]}\n"
        "bins: []\nplacement: {lo: [0.5, -0.2], hi: [0.6, 0.2], z: 0.11, min_separation: 0.1, count: 2}\n"
        "observe: {eye: [0.35, 0, 0.5], target: [0.55, 0, 0.11]}\n"
    )
    c = make_sim_cell(scene, seed=1)
    assert len(c.ground_truth.object_names()) == 2
    assert all(c.ground_truth.object_pose(n)[2, 3] > 0.1 for n in c.ground_truth.object_names())
    c.close()


def test_default_objects_fit_the_gripper_and_weigh_what_they_should():
    for spec in default_objects().values():
        assert 0.1 <= spec.mass <= 0.5 and 0.3 <= spec.friction <= 1.0
        assert spec.grasps and all(0.015 <= g.width <= 0.13 for g in spec.grasps)
        assert isinstance(spec.grasps[0], ReferenceGrasp) and dataclasses.is_dataclass(spec)
        mesh = spec.to_trimesh()
        assert mesh.bounds[0][2] >= -1e-9 and mesh.extents.max() < 0.2


def test_scene_furniture_can_be_a_mesh_and_the_camera_mount_is_configurable(tmp_path):
    import trimesh

    from bt_grasp.specs import D435

    trimesh.creation.box(extents=(0.1, 0.1, 0.1)).export(tmp_path / "block.stl")
    scene = tmp_path / "cell.yaml"
    scene.write_text(
        "name: cell\nfurniture:\n  - {name: table, box: [1.2, 1.2, 0.04], at: [0.3, 0, -0.02]}\n"
        "  - {name: block, mesh: block.stl, at: [0.5, 0.3, 0.05]}\n"
        "placement: {lo: [0.45, -0.1], hi: [0.55, 0.0], count: 1}\nobserve: {eye: [0.5, 0, 0.5], target: [0.5, 0, 0]}\n"
    )
    near = dataclasses.replace(D435, mount_distance=0.18)
    c = make_sim_cell(scene, seed=0, camera=near)
    assert "block" in c.world.furniture
    T_tcp = c.arm.tool0_pose() @ T_TOOL0_TCP
    cam = c.camera.capture().T_base_cam
    assert abs((invert(T_tcp) @ cam)[2, 3] + 0.18) < 1e-6  # the camera sits 18 cm behind the TCP
    c.close()
    (tmp_path / "bad.yaml").write_text(scene.read_text().replace("block.stl", "missing.stl"))
    with pytest.raises(SceneError, match="mesh file 'missing.stl' not found"):
        load_scene(tmp_path / "bad.yaml")


def test_closing_a_world_twice_leaves_a_newer_world_alone():
    first = make_sim_cell("tabletop", seed=0)
    first.close()
    second = make_sim_cell("tabletop", seed=1)  # may reuse the first world's client id
    first.close()
    first.world.__del__()
    assert second.ground_truth.object_pose(second.ground_truth.object_names()[0]).shape == (4, 4)
    second.close()


def test_a_fallback_motion_is_not_stopped_by_the_motion_that_failed_before_it(tmp_path):
    """A selector whose first motion fails at planning and whose second moves: when the selector ticks again it resets
    the failed child, and that must not stop the arm its sibling is moving (it did: 'the arm reports stopped')."""
    from behaviours import default_registry
    from bt_grasp.tree import Runner, load_tree

    path = tmp_path / "fallback.yaml"
    path.write_text("root:\n  selector: move\n  children:\n"
                    "    - {behaviour: Retreat, name: out_of_reach, params: {dz: 2.0}}\n"
                    "    - {behaviour: Retreat, name: down_a_little, params: {dz: -0.05}}\n")
    c = make_sim_cell("tabletop", seed=1)
    try:
        result = Runner(load_tree(path, default_registry()), c.clock, tick_rate=25.0, max_time=10.0, setup_kwargs={"cell": c}).run()
    finally:
        c.close()
    assert result.status == "SUCCESS", result.message
