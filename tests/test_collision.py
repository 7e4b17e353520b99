"""Gripper model, batched grasp-vs-cloud check against exact references, point-cloud helpers, arm vs scene."""

from __future__ import annotations

import fcl
import numpy as np
import pytest

from bt_grasp.collision import ArmCollisionChecker, Obstacle, check_grasps, robotiq_2f140, tcp_in_flange_frame
from bt_grasp.collision.grasp_check import RESOLUTION
from bt_grasp.geometry import invert, pose, random_rotations, rot_x
from bt_grasp.kinematics import UR5Kinematics
from bt_grasp.motion import plan_joint_motion
from bt_grasp.specs import ROBOTIQ_2F140


def random_grasps(rng, n: int) -> np.ndarray:
    T = np.repeat(np.eye(4)[None], n, axis=0)
    T[:, :3, :3] = random_rotations(n, rng)
    T[:, :3, 3] = rng.uniform(-0.05, 0.05, size=(n, 3))
    return T


def fcl_reference(T: np.ndarray, points: np.ndarray, model) -> tuple[bool, float]:
    """Exact reference with python-fcl: collision and distance of tiny spheres at the points to the model's boxes."""
    boxes = [fcl.CollisionObject(fcl.Box(*b.size), fcl.Transform(T[:3, :3], T[:3, :3] @ b.center + T[:3, 3])) for b in model.boxes]
    radius = 1e-7
    hit, nearest = False, np.inf
    for p in points:
        sphere = fcl.CollisionObject(fcl.Sphere(radius), fcl.Transform(p))
        for box in boxes:
            if fcl.collide(box, sphere, fcl.CollisionRequest(), fcl.CollisionResult()):
                hit = True
            nearest = min(nearest, fcl.distance(box, sphere, fcl.DistanceRequest(), fcl.DistanceResult()) + radius)
    return hit, nearest


def test_model_places_the_fingers_at_the_opening():
    model = robotiq_2f140(0.06)
    boxes = {b.name: b for b in model.boxes}
    assert boxes["finger_left"].hi[0] == pytest.approx(-0.03) and boxes["finger_right"].lo[0] == pytest.approx(0.03)
    assert boxes["palm"].lo[2] == pytest.approx(-ROBOTIQ_2F140.tcp_offset)
    assert {"palm", "finger_left", "finger_right", "camera", "camera_bracket"} == set(boxes)
    with pytest.raises(ValueError, match="stroke"):
        robotiq_2f140(0.2)


def test_known_grasp_against_known_points():
    model = robotiq_2f140(0.08)
    T = np.eye(4)
    between_pads = np.array([[0.0, 0.0, 0.0], [0.039, 0.0, 0.01]])
    on_a_finger = np.array([[0.045, 0.0, 0.0]])
    in_the_palm = np.array([[0.0, 0.0, -0.15]])
    under_the_tips = np.array([[0.0, 0.0, 0.04]])
    result = check_grasps(np.stack([T] * 4), np.concatenate([between_pads, under_the_tips]), model)
    assert not result.collides.any()
    assert result.clearance[0] == pytest.approx(0.001, abs=1e-12)  # 0.039 is 1 mm from the pad at 0.04
    for cloud in (on_a_finger, in_the_palm):
        assert check_grasps(T[None], cloud, model).collides.all()
    moved = pose(t=(0.0, 0.0, 0.3))  # the same cloud, the gripper moved away
    assert not check_grasps(moved[None], in_the_palm, model).collides.any()


def test_no_collision_is_missed_against_fcl_on_random_cases():
    rng = np.random.default_rng(0)
    model = robotiq_2f140(0.07)
    grasps = random_grasps(rng, 40)
    points = rng.uniform(-0.3, 0.3, size=(60, 3))
    result = check_grasps(grasps, points, model, max_clearance=0.05)
    agree = 0
    for i, T in enumerate(grasps):
        hit, nearest = fcl_reference(T, points, model)
        if hit:
            assert result.collides[i], f"grasp {i}: fcl finds a collision, the batched check does not"
        if result.collides[i] and not hit:
            assert nearest <= RESOLUTION + 1e-6, f"grasp {i}: flagged with the nearest point {nearest} m away"
        if not result.collides[i]:
            assert result.clearance[i] == pytest.approx(min(nearest, 0.05), abs=1e-6)
        agree += result.collides[i] == hit
    assert 5 < result.collides.sum() < 35  # the cases mix both outcomes
    assert agree == len(grasps)


def test_inflation_and_empty_clouds():
    model = robotiq_2f140(0.08)
    T = np.eye(4)[None]
    near = np.array([[0.0, 0.0, 0.035]])  # 2.5 mm beyond the fingertips' plane, between them
    assert not check_grasps(T, near, model).collides[0]
    assert not check_grasps(T, np.array([[0.05, 0.0, 0.035]]), model).collides[0]
    assert check_grasps(T, np.array([[0.05, 0.0, 0.035]]), model, inflate=0.003).collides[0]
    empty = check_grasps(np.stack([np.eye(4)] * 3), np.zeros((0, 3)), model)
    assert not empty.collides.any() and (empty.clearance == 0.02).all()


def test_bad_inputs_are_value_errors():
    model = robotiq_2f140(0.08)
    with pytest.raises(ValueError, match=r"shape \(M, 3\)"):
        check_grasps(np.eye(4)[None], np.zeros((4, 2)), model)
    with pytest.raises(ValueError, match="non-finite"):
        check_grasps(np.eye(4)[None], np.array([[np.nan, 0, 0]]), model)
    bad = np.eye(4)
    bad[0, 0] = 2.0
    with pytest.raises(ValueError, match="proper rotation"):
        check_grasps(bad[None], np.zeros((1, 3)), model)


def test_trimesh_mesh_of_the_model_is_the_same_geometry():
    model = robotiq_2f140(0.1)
    mesh = model.to_trimesh()
    rng = np.random.default_rng(5)
    points = rng.uniform(-0.12, 0.12, size=(400, 3)) + [0, 0, -0.08]
    inside = np.zeros(len(points), dtype=bool)
    for part in mesh.split(only_watertight=False):
        inside |= part.contains(points)
    ours = np.array([check_grasps(np.eye(4)[None], p[None], model).collides[0] for p in points])
    assert (inside == ours).all() and inside.sum() > 20


# --------------------------------------------------------------------- arm
TABLE = Obstacle("table", (2.0, 2.0, 0.05), pose(t=(0.0, 0.0, -0.03)))
WALL = Obstacle("wall", (0.05, 1.0, 1.0), pose(t=(0.45, 0.0, 0.5)))
HOME = np.array([0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])


def test_arm_in_free_space_touches_nothing_and_reaching_through_the_table_does():
    kin = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())
    checker = ArmCollisionChecker([TABLE, WALL], kin, robotiq_2f140(0.1))
    assert checker.collisions(HOME) == []
    down = np.array([0.0, -0.5, 1.57, -1.57, -1.57, 0.0])
    assert ("forearm", "table") in checker.collisions(down)
    traj = plan_joint_motion(np.stack([HOME, down]))
    k, part, obstacle = checker.first_collision(traj.positions, stride=5)
    assert 0 < k < len(traj.positions) and obstacle == "table"
    assert checker.collisions(traj.positions[k]) and not checker.collisions(traj.positions[max(k - 5, 0)])


def test_a_motion_may_leave_a_contact_it_starts_in_but_not_enter_one():
    kin = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())
    T_tcp = kin.fk(HOME)
    wall = Obstacle("bin wall", (0.02, 0.3, 0.1), T_tcp @ pose(t=(0.075, 0.0, 0.03)))  # against the right finger's outside
    checker = ArmCollisionChecker([wall], kin, robotiq_2f140(0.1))
    assert ("gripper/finger_right", "bin wall") in checker.collisions(HOME)

    def tcp_line(dx: float, steps: int = 30) -> np.ndarray:   # (steps, 6) joints along a TCP line in the TCP's x
        poses = np.stack([T_tcp @ pose(t=(dx * s, 0.0, 0.0)) for s in np.linspace(0.0, 1.0, steps)])
        return kin.ik(poses, q_ref=HOME).best()

    away, into = tcp_line(-0.05), tcp_line(0.02)
    assert checker.first_collision(away) == (0, "gripper/finger_right", "bin wall")  # no escape: the start is a hit
    assert checker.first_collision(away, escape=10) is None  # leaves the wall within 10 samples
    assert checker.first_collision(into, escape=10) is not None  # stays in it beyond the escape
    k = next(i for i in range(30) if not checker.collisions(away[i]))
    assert checker.first_collision(away, escape=k - 1) is None  # still touching at sample k - 1, the last one let be
    assert checker.first_collision(away, escape=k - 2) == (k - 1, "gripper/finger_right", "bin wall")  # out too late
    back = np.concatenate([away, away[::-1]])  # leaves, then comes back into it: a hit where it touches again
    hit = checker.first_collision(back, escape=10)
    assert hit is not None and hit[0] > k


def test_gripper_parts_are_checked_on_the_flange():
    kin = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())
    T_tcp = kin.fk(HOME)
    box = Obstacle("block", (0.02, 0.02, 0.02), T_tcp @ pose(t=(0.05, 0.0, 0.0)))  # where the right finger is
    with_gripper = ArmCollisionChecker([box], kin, robotiq_2f140(0.08))
    without = ArmCollisionChecker([box], kin, None)
    assert ("gripper/finger_right", "block") in with_gripper.collisions(HOME)
    assert without.collisions(HOME) == []
    assert invert(T_tcp).shape == (4, 4)


def _shape_points(shape, margin: float, n: int = 9) -> np.ndarray:
    """(M, 3) points filling a link shape (grown by ``margin``), in the shape's frame."""
    g = np.linspace(-0.5, 0.5, n)
    grid = np.stack(np.meshgrid(g, g, g), axis=-1).reshape(-1, 3)
    if shape.kind == "box":
        return grid * (np.array(shape.size) + 2 * margin)
    radius, length = shape.size[0] + margin, shape.size[1] + 2 * margin
    points = grid * (2 * radius, 2 * radius, length)
    return points[np.hypot(points[:, 0], points[:, 1]) <= radius]


def test_the_bounding_sphere_prefilter_misses_no_contact():
    """Over random configurations and tilted boxes the checker reports what pairwise FCL does, less pairs that cannot touch.

    A pair the prefilter skips is shown apart independently: no point filling the part lies in the box.  (FCL's box-box
    test reports some such pairs in contact: the prefilter also removes those false positives.)
    """
    rng = np.random.default_rng(3)
    kin = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())
    obstacles = [TABLE, WALL] + [Obstacle(f"box{i}", tuple(rng.uniform(0.05, 0.4, 3)), pose(R, rng.uniform(-0.6, 0.6, 3)))
                                 for i, R in enumerate(random_rotations(8, rng))]
    margin = 0.01
    checker = ArmCollisionChecker(obstacles, kin, robotiq_2f140(0.1), margin=margin)
    request, found = fcl.CollisionRequest(), 0
    for q in rng.uniform(-np.pi, np.pi, (60, 6)):
        every = {}
        for shape, obj, T in zip(checker.shapes, checker._moving, checker.shape_poses(q)):
            obj.setTransform(fcl.Transform(np.ascontiguousarray(T[:3, :3]), T[:3, 3].copy()))
            for obstacle in obstacles:
                R, t = np.ascontiguousarray(obstacle.T_base_box[:3, :3]), obstacle.T_base_box[:3, 3].copy()
                other = fcl.CollisionObject(fcl.Box(*obstacle.size), fcl.Transform(R, t))
                if fcl.collide(obj, other, request, fcl.CollisionResult()):
                    every[(shape.name, obstacle.name)] = (shape, T, obstacle)
        hits = checker.collisions(q)
        assert [pair for pair in every if pair in hits] == hits
        for pair in set(every) - set(hits):
            shape, T, obstacle = every[pair]
            points = _shape_points(shape, margin) @ T[:3, :3].T + T[:3, 3]
            local = (points - obstacle.T_base_box[:3, 3]) @ obstacle.T_base_box[:3, :3]
            assert not (np.abs(local) <= np.array(obstacle.size) / 2).all(axis=1).any(), pair
        found += len(hits)
    assert found > 20  # the cases do touch


# ------------------------------------------------------------ cloud helpers
def test_voxel_downsample_keeps_one_centroid_per_voxel():
    from bt_grasp.perception import voxel_downsample

    points = np.array([[0.001, 0.001, 0.001], [0.003, 0.003, 0.003], [0.011, 0.0, 0.0], [-0.001, 0.0, 0.0]])
    down = voxel_downsample(points, 0.01)
    expected = np.array([[-0.001, 0.0, 0.0], [0.002, 0.002, 0.002], [0.011, 0.0, 0.0]])
    np.testing.assert_allclose(down, expected, atol=1e-15)
    rng = np.random.default_rng(1)
    cloud = rng.uniform(-0.5, 0.5, size=(20_000, 3))
    down = voxel_downsample(cloud, 0.05)
    assert len(down) <= 20**3 and len(np.unique(np.floor(down / 0.05), axis=0)) == len(down)
    np.testing.assert_allclose(down, voxel_downsample(cloud[::-1], 0.05), atol=1e-12)  # order-free but for rounding
    assert voxel_downsample(np.zeros((0, 3)), 0.01).shape == (0, 3)
    with pytest.raises(ValueError, match="voxel size"):
        voxel_downsample(cloud, 0.0)


def test_cropping_to_the_grasps_changes_no_result():
    from bt_grasp.collision import crop_to_grasps
    from bt_grasp.perception import crop_box

    rng = np.random.default_rng(2)
    model = robotiq_2f140(0.08)
    grasps = random_grasps(rng, 30)
    grasps[:, :3, 3] += [0.4, 0.0, 0.0]
    cloud = rng.uniform(-1.0, 1.0, size=(20_000, 3))
    cropped = crop_to_grasps(cloud, grasps, model, margin=0.02)
    assert len(cropped) < len(cloud) / 4
    full, part = check_grasps(grasps, cloud, model), check_grasps(grasps, cropped, model)
    np.testing.assert_array_equal(full.collides, part.collides)
    np.testing.assert_allclose(full.clearance, part.clearance)
    inside = crop_box(cloud, [0, 0, 0], [0.5, 0.5, 0.5])
    assert (inside >= 0).all() and (inside <= 0.5).all() and len(inside) > 0


def test_the_covering_model_holds_the_real_fingers_at_every_opening_of_its_bin():
    from bt_grasp.collision import covering_model, model_opening

    for opening in (0.0, 0.004, 0.0846, 0.09, 0.1301, 0.14):
        top = float(model_opening(opening))
        assert top - 0.01 - 1e-12 <= opening <= top + 1e-12 or opening == 0.0
        cover = {b.name: b for b in covering_model(top).boxes}
        for real in robotiq_2f140(opening).boxes:
            box = cover[real.name]
            assert np.all(np.array(box.lo) <= np.array(real.lo) + 1e-12) and np.all(np.array(box.hi) >= np.array(real.hi) - 1e-12), (opening, real.name)


def test_the_self_filter_removes_the_gripper_at_any_opening_and_keeps_the_scene():
    from bt_grasp.collision import camera_pose_in_grasp_frame, without_own_gripper

    T_base_grasp = pose(rot_x(np.pi), (0.4, 0.0, 0.5))  # looking down from 50 cm
    T_base_cam = T_base_grasp @ camera_pose_in_grasp_frame()
    fingertips = [T_base_grasp[:3, :3] @ (x, 0.0, 0.03) + T_base_grasp[:3, 3] for x in (-0.06, -0.02, 0.025, 0.065)]  # pads, any opening
    table = np.column_stack([np.random.default_rng(0).uniform(0.2, 0.6, (500, 2)), np.zeros(500)])
    kept = without_own_gripper(np.vstack([fingertips, table]), T_base_cam)
    assert len(kept) == 500 and np.all(kept[:, 2] == 0.0)


def _brute_force(T: np.ndarray, points: np.ndarray, model, max_clearance: float) -> tuple[np.ndarray, np.ndarray]:
    """The batched check's definition over every point and box, without the sphere, the grid or the bounding box."""
    collides, clearance = np.zeros(len(T), dtype=bool), np.zeros(len(T))
    for i, pose_i in enumerate(T):
        local = (points - pose_i[:3, 3]) @ pose_i[:3, :3]
        gap = np.maximum(np.maximum(model.lo[None] - local[:, None], local[:, None] - model.hi[None]), 0.0)  # (M, B, 3)
        d2 = (gap**2).sum(axis=2).min()
        collides[i] = d2 <= RESOLUTION**2
        clearance[i] = 0.0 if collides[i] else min(np.sqrt(d2), max_clearance)
    return collides, clearance


@pytest.mark.parametrize("cubes", [2_000_000, 50])
def test_the_grid_of_the_grasp_check_changes_no_result(monkeypatch, cubes):
    """A table with objects and grasps above, on and beside them (some backed off, some far out): collisions and clearances
    are those of every point against every box; with a grid held to a few cubes too (larger cubes)."""
    from bt_grasp.collision import grasp_check

    monkeypatch.setattr(grasp_check, "GRID_CUBES", cubes)
    rng = np.random.default_rng(11)
    table = np.column_stack([rng.uniform(0.2, 0.9, (6000, 2)) - [0, 0.35], rng.normal(0.0, 0.001, 6000)])
    objects = rng.uniform(-0.04, 0.04, (1500, 3)) + rng.choice([[0.5, 0.0, 0.04], [0.6, 0.2, 0.05], [0.3, -0.2, 0.03]], 1500)
    points = np.vstack([table, objects])
    T = np.repeat(np.eye(4)[None], 300, axis=0)
    T[:, :3, :3] = random_rotations(300, rng)
    T[:, :3, 3] = rng.uniform([0.1, -0.5, -0.05], [1.0, 0.5, 0.4], (300, 3))
    model = robotiq_2f140(0.08)
    result = check_grasps(T, points, model, max_clearance=0.03)
    collides, clearance = _brute_force(T, points, model, 0.03)
    np.testing.assert_array_equal(result.collides, collides)
    np.testing.assert_allclose(result.clearance, clearance, rtol=0, atol=1e-12)
    assert 0.1 < collides.mean() < 0.9 and (clearance[~collides] < 0.03).any()  # both kinds, and clearances below the cap


def test_a_cloud_with_a_non_finite_point_is_refused_by_the_unchecked_approach_test():
    from bt_grasp.collision import clear_along_approach

    with pytest.raises(ValueError, match="non-finite"):
        clear_along_approach(np.eye(4)[None], np.array([0.05]), np.array([[0.0, 0.0, np.nan], [0.1, 0.0, 0.0]]))
