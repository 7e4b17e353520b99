"""Clutter scenes (VGN's pile and packed placements): deterministic for a seed, at rest, in the workspace, upright when
packed, the count placed reported; their scene errors located.

The worlds here place three objects (the packaged scenes place five) so that the file runs in seconds.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from hal.sim import world as sim_world
from hal.sim.objects import default_objects
from hal.sim.scene import PACKED_REGION, SceneError, load_scene
from hal.sim.world import REST_ANGULAR_SPEED, REST_LINEAR_SPEED, GroundTruth, SimWorld

SCENES = Path(__file__).resolve().parents[1] / "hal" / "sim" / "scenes"


def small_scene(tmp_path: Path, kind: str, count: int = 3):
    """The packaged ``kind`` scene with ``count`` objects, as a file of its own."""
    path = tmp_path / f"{kind}_{count}.yaml"
    path.write_text((SCENES / f"{kind}.yaml").read_text().replace("count: 5", f"count: {count}", 1))
    return load_scene(path)


@pytest.fixture(scope="module")
def worlds(tmp_path_factory):
    """Built once: for pile and packed, seed 1 twice and seed 2; closed at the end."""
    tmp = tmp_path_factory.mktemp("clutter")
    built = {(kind, seed, i): SimWorld(small_scene(tmp, kind), default_objects(), seed=seed)
             for kind in ("pile", "packed") for seed, i in ((1, 0), (1, 1), (2, 0))}
    yield built
    for w in built.values():
        w.close()


def poses(world: SimWorld) -> dict[str, np.ndarray]:
    truth = GroundTruth(world)
    return {name: truth.object_pose(name) for name in truth.object_names()}


@pytest.mark.parametrize("kind", ["pile", "packed"])
def test_a_placement_is_the_same_for_a_seed_and_differs_between_seeds(worlds, kind):
    first, again, other = poses(worlds[kind, 1, 0]), poses(worlds[kind, 1, 1]), poses(worlds[kind, 2, 0])
    assert list(first) == list(again)
    for name in first:
        assert np.abs(first[name] - again[name]).max() <= 1e-9, name
    assert list(first) != list(other) or any(np.abs(first[n] - other[n]).max() > 1e-3 for n in first)


@pytest.mark.parametrize("kind", ["pile", "packed"])
def test_after_placement_every_object_is_at_rest(worlds, kind):
    world = worlds[kind, 2, 0]
    assert world.at_rest()
    for o in world.objects:
        linear, angular = p.getBaseVelocity(o.body, physicsClientId=world.client)
        assert np.linalg.norm(linear) < REST_LINEAR_SPEED and np.linalg.norm(angular) < REST_ANGULAR_SPEED, o.name


@pytest.mark.parametrize("kind", ["pile", "packed"])
def test_the_objects_lie_in_the_workspace_and_the_pile_box_is_gone(worlds, kind):
    world = worlds[kind, 1, 0]
    pl = world.scene.placement
    for name, T in poses(world).items():
        x, y, z = T[:3, 3]
        assert pl.lo[0] <= x <= pl.hi[0] and pl.lo[1] <= y <= pl.hi[1] and z >= pl.z - 0.02, name
    bodies = {p.getBodyUniqueId(i, physicsClientId=world.client) for i in range(p.getNumBodies(physicsClientId=world.client))}
    assert bodies == set(world.furniture.values()) | {world.robot} | {o.body for o in world.objects}  # no box wall left


def test_a_pile_is_a_pile_and_a_packed_set_stands_upright_in_the_middle(worlds):
    pile, packed = poses(worlds["pile", 1, 0]), poses(worlds["packed", 1, 0])
    assert any(T[2, 2] < 0.9 for T in pile.values())  # dropped at random orientations: some lie on their side
    pl = worlds["packed", 1, 0].scene.placement
    lo, hi = pl.subregion(PACKED_REGION)
    for name, T in packed.items():
        assert T[2, 2] > np.cos(np.radians(3)), name  # upright: the object's z within 3 degrees of the table's normal
        assert lo[0] - 0.01 <= T[0, 3] <= hi[0] + 0.01 and lo[1] - 0.01 <= T[1, 3] <= hi[1] + 0.01, name


@pytest.mark.parametrize("kind", ["pile", "packed"])
def test_the_count_placed_is_reported(worlds, kind):
    world = worlds[kind, 1, 0]
    report = GroundTruth(world).placement()
    assert report.kind == kind and len(report.requested) == 3 and len(set(report.requested)) == 3  # distinct classes
    assert list(report.placed) == GroundTruth(world).object_names()
    assert report.placed_count + len(report.removed) + len(report.unplaced) == 3
    accounted = [o.cls for o in world.objects] + list(report.removed) + list(report.unplaced)
    assert sorted(accounted) == sorted(report.requested)


def test_an_object_that_leaves_the_workspace_is_taken_away_and_not_counted(tmp_path):
    world = SimWorld(small_scene(tmp_path, "packed", 2), default_objects(), seed=3)
    try:
        gone = world.objects[0]
        world.shift_object(gone.name, 1.0, 0.0)  # off the workspace, onto the table beyond it
        removed: list[str] = []
        assert world.wait_until_rest(1.0, removed) is not None
        assert removed == [gone.cls] and gone.name not in GroundTruth(world).object_names()
    finally:
        world.close()


def test_the_spread_placement_is_reported_too():
    world = SimWorld(load_scene("tabletop"), default_objects(), seed=0)
    try:
        report = GroundTruth(world).placement()
        assert report.kind == "spread" and report.placed_count == 4 and report.removed == () and world.at_rest()
    finally:
        world.close()


def test_a_placement_that_never_comes_to_rest_is_drawn_again_then_refused(tmp_path, monkeypatch):
    monkeypatch.setattr(sim_world, "REST_LINEAR_SPEED", 0.0)  # nothing is ever at rest
    monkeypatch.setattr(sim_world, "SETTLE_TIMEOUT", 0.05)
    scene = small_scene(tmp_path, "packed", 1)
    with pytest.raises(SceneError, match=rf"packed_1\.yaml:15:3: placement: the packed of 1 objects did not come to rest within 0\.05 s "
                                         rf"of simulated time in {sim_world.PLACEMENT_DRAWS} draws \(seed 0"):
        SimWorld(scene, default_objects(), seed=0)


def test_more_objects_than_classes_is_an_error_at_the_count(tmp_path):
    scene = small_scene(tmp_path, "pile", 7)
    with pytest.raises(SceneError, match=r"pile_7\.yaml:16:10: placement\.count: a pile of 7 objects draws 7 distinct classes"):
        SimWorld(scene, default_objects(), seed=0)


def test_a_clutter_workspace_defaults_to_vgns_scaled_square_under_the_camera(tmp_path):
    """Without lo and hi, the workspace is a CLUTTER_WORKSPACE square under the eye, seen from there unless the camera looks
    straight down (the fingers then hide the side towards the robot); the box and the drop height are VGN's, scaled."""
    from hal.sim.scene import CLUTTER_WORKSPACE, PILE_BOX_FRACTION, PILE_BOX_HEIGHT, PILE_DROP_HEIGHT

    text = (SCENES / "pile.yaml").read_text().replace("  lo: [0.325, -0.195]", "").replace("  hi: [0.715, 0.195]\n", "")
    (tmp_path / "s.yaml").write_text(text.replace("target: [0.425, 0.0, 0.0]", "target: [0.52, 0.0, 0.0]"))
    with pytest.raises(SceneError, match=r"s\.yaml:\d+:3: observe: .* behind the gripper's fingers"):
        load_scene(tmp_path / "s.yaml")
    (tmp_path / "s.yaml").write_text(text)
    pl = load_scene(tmp_path / "s.yaml").placement
    assert CLUTTER_WORKSPACE == pytest.approx(0.39) and pl.centre == pytest.approx((0.52, 0.0))
    assert pl.hi[0] - pl.lo[0] == pytest.approx(CLUTTER_WORKSPACE) and pl.hi[1] - pl.lo[1] == pytest.approx(CLUTTER_WORKSPACE)
    assert pl.box == pytest.approx((PILE_BOX_FRACTION * CLUTTER_WORKSPACE,) * 2 + (PILE_BOX_HEIGHT,))
    assert pl.drop_height == pytest.approx(PILE_DROP_HEIGHT) == pytest.approx(0.26)
