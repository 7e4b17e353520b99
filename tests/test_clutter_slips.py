"""The causes of failed picks in a pile, each with its fix: a look taken while an object still rolls, and pads that close
above an object's widest part (a cylinder lying on its side, squeezed out of the hand as it lifts)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from behaviours import default_registry
from behaviours.sixdof import FilterGrasps
from bt_grasp.grasping import GraspSet
from bt_grasp.grasping.sixdof import widens_beyond_fingertips
from bt_grasp.perception import voxel_downsample
from bt_grasp.planning.clutter import depth_change
from bt_grasp.tree import Runner, load_tree
from hal.sim.cell import make_sim_cell

RADIUS = 0.042  # the vase's body
HALF_PAD = 0.0325  # half the 2F-140's pad length: the fingertips lie this far beyond the TCP


def lying_cylinder(noise: float = 0.0013, seed: int = 0) -> np.ndarray:
    """The upper half of a cylinder of :data:`RADIUS` lying on the table along y (what a camera above sees), with depth
    noise, voxel-downsampled as an object's cloud is."""
    rng = np.random.default_rng(seed)
    angle, y = rng.uniform(0.0, np.pi, 20000), rng.uniform(-0.05, 0.05, 20000)
    points = np.stack([RADIUS * np.cos(angle), y, RADIUS + RADIUS * np.sin(angle)], axis=1)
    points[:, 2] += rng.normal(0.0, noise, len(points))
    return voxel_downsample(points, 0.003)


def top_down_grasp(points: np.ndarray, tips_z: float) -> GraspSet:
    """A grasp from above closing along x whose fingertips reach down to ``tips_z``, centred on the points between its
    pads and as wide as they are (as the geometric sampler makes them)."""
    tcp_z = tips_z + HALF_PAD
    between = (np.abs(points[:, 1]) <= 0.0135) & (np.abs(points[:, 2] - tcp_z) <= HALF_PAD)
    x = points[between, 0]
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # closing along x, approach straight down
    T[:3, 3] = [(x.max() + x.min()) / 2, 0.0, tcp_z]
    return GraspSet.of(T[None], np.array([np.ptp(x)]), np.array([1.0]), source="test")


@pytest.mark.parametrize("above_equator, flagged", [(0.02, True), (0.015, True), (0.0, False), (-0.01, False)])
def test_pads_above_a_lying_cylinders_widest_part_are_flagged_and_those_past_it_are_not(above_equator, flagged):
    points = lying_cylinder()
    grasp = top_down_grasp(points, RADIUS + above_equator)
    assert widens_beyond_fingertips(grasp, points, probe=0.02).tolist() == [flagged]
    assert not widens_beyond_fingertips(grasp, points, probe=0.0).any()  # 0: the test is off


def test_a_box_whose_walls_go_straight_down_past_the_fingertips_is_not_flagged():
    rng = np.random.default_rng(1)
    walls = np.concatenate([np.stack([np.full(3000, side * 0.03), rng.uniform(-0.02, 0.02, 3000), rng.uniform(0.0, 0.06, 3000)], axis=1)
                            for side in (-1.0, 1.0)])
    top = np.stack([rng.uniform(-0.03, 0.03, 3000), rng.uniform(-0.02, 0.02, 3000), np.full(3000, 0.06)], axis=1)
    points = voxel_downsample(np.concatenate([walls, top]), 0.003)
    assert not widens_beyond_fingertips(top_down_grasp(points, 0.04), points, probe=0.02).any()


def test_the_filter_drops_the_grasps_above_the_widest_part_only_when_undercut_is_set():
    points = lying_cylinder()
    high, low = top_down_grasp(points, RADIUS + 0.02), top_down_grasp(points, RADIUS - 0.01)
    grasps = GraspSet.of(np.concatenate([high.poses, low.poses]), np.concatenate([high.widths, low.widths]), np.array([0.9, 0.8]),
                         source="test").of_object(points)
    R_now = np.diag([1.0, -1.0, -1.0])
    off = FilterGrasps("f", {"min_score": 0.5, "max_angle": 60.0, "angle_weight": 0.5, "top_k": 10, "undercut": 0.0, "lever_weight": 0.0})
    on = FilterGrasps("f", {"min_score": 0.5, "max_angle": 60.0, "angle_weight": 0.5, "top_k": 10, "undercut": 0.02, "lever_weight": 0.0})
    assert len(off._filter(grasps, R_now)[0]) == 2
    kept, total = on._filter(grasps, R_now)
    assert total == 2 and len(kept) == 1 and kept.poses[0, 2, 3] == pytest.approx(low.poses[0, 2, 3])
    assert any("widens" in r.reason and r.count == 1 for r in kept.rejections)


def test_depth_change_counts_the_blocks_a_moved_object_changed_and_not_the_sensors_noise():
    rng = np.random.default_rng(2)
    table = np.full((480, 640), 0.6)
    before, after = table.copy(), table.copy()
    before[200:260, 300:360] = 0.55  # a 5 cm high object, then 1 cm further right (about 16 pixels)
    after[200:260, 316:376] = 0.55
    noisy = [d + rng.normal(0.0, 0.0014, d.shape) for d in (table, table)]
    assert depth_change(noisy[0], noisy[1]) == 0  # two looks at a still scene differ by the noise only
    assert depth_change(before, after) == 2 * (60 // 4) * (16 // 4)  # the blocks it left and the blocks it came to
    holes = after.copy()
    holes[:, 316:376] = 0.0  # depth missing where it moved to: those blocks are not compared
    assert depth_change(before, holes) == (60 // 4) * (16 // 4)
    with pytest.raises(ValueError, match="one shape"):
        depth_change(before, after[:, :600])
    with pytest.raises(ValueError, match="step must be positive"):
        depth_change(before, after, step=0.0)


LOOK = """
root:
  sequence: look
  children:
    - behaviour: Observe
    - behaviour: AwaitStill
      params: {interval: 0.2, max_wait: 3.0}
"""


def _look(tmp_path: Path, cell, roll: bool) -> tuple[str, int, np.ndarray]:
    """Run the look on ``cell``; with ``roll``, the vase is sent rolling first.  The result's status, the looks
    AwaitStill took (frames captured after Observe's), and the depth of the frame it left."""
    (tmp_path / "look.yaml").write_text(LOOK)
    world = cell.ground_truth.world
    if roll:
        body = cell.ground_truth.body_of("vase")
        p.resetBaseVelocity(body, [0.35, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=world.client)
    frames = []
    capture = cell.camera.capture

    def counted():
        frames.append(capture())
        return frames[-1]

    cell.camera.capture = counted
    tree = load_tree(tmp_path / "look.yaml", default_registry())
    runner = Runner(tree, cell.clock, tick_rate=25, max_time=10, seed=0, setup_kwargs={"cell": cell})
    result = runner.run()
    return result.status, len(frames) - 1, runner.blackboard.get("/frame").depth


def test_a_look_waits_for_a_rolling_object_to_stop_and_a_still_scene_takes_one_more_look(tmp_path):
    cell = make_sim_cell("tabletop", seed=3)
    try:
        status, looks, _ = _look(tmp_path, cell, roll=False)
        assert status == "SUCCESS" and looks == 1
        status, looks, depth = _look(tmp_path, cell, roll=True)
        assert status == "SUCCESS" and looks >= 2
        cell.clock.advance_to(cell.clock.now() + 1.0)
        assert depth_change(depth, cell.camera.capture().depth) <= 4  # the frame it left shows the scene as it stays
    finally:
        cell.close()
