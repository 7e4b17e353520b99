"""A user's mesh as the physics sees it: convex parts (not the hull), mass and inertia of the closed volume, a cache."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest
import trimesh

from bt_grasp.yamlsrc import FileErrors
from hal.sim.decompose import MeshError, physical_mesh
from hal.sim.objects import mesh_objects
from hal.sim.parts import FAMILIES, ear_clip, extrude, write_concave_parts

#: The issue's U: 12 cm wide, an 8 cm gap, walls 7.1 cm high on a 1 cm base.
U_PROFILE = np.array([[0, 0], [0.12, 0], [0.12, 0.071], [0.10, 0.071], [0.10, 0.01], [0.02, 0.01], [0.02, 0.071], [0, 0.071]])


@pytest.fixture(autouse=True)
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("BT_GRASP_CACHE", str(tmp_path / "cache"))


@pytest.fixture
def u_mesh(tmp_path):
    path = tmp_path / "u_part.obj"
    extrude(U_PROFILE, 0.05).export(path)
    return path


def _finger_in_gap(collision_file, client) -> float:
    """Signed distance between the U (its collision shape from the file) and a 2F-140 finger (2 x 2.7 cm) lowered to 3 cm
    into the middle of its gap; negative: they overlap."""
    col = p.createCollisionShape(p.GEOM_MESH, fileName=str(collision_file), physicsClientId=client)
    body = p.createMultiBody(0.3, col, -1, basePosition=[0, 0, 0], physicsClientId=client)
    finger = p.createMultiBody(0.0, p.createCollisionShape(p.GEOM_BOX, halfExtents=[0.01, 0.0135, 0.02], physicsClientId=client), -1,
                               basePosition=[0.0, 0.0, 0.05], physicsClientId=client)  # from 3 to 7 cm above the base's underside
    points = p.getClosestPoints(body, finger, 0.05, physicsClientId=client)
    p.removeBody(finger, physicsClientId=client)
    p.removeBody(body, physicsClientId=client)
    return min(pt[8] for pt in points) if points else 0.05


def test_a_finger_goes_into_the_gap_of_a_decomposed_u_and_not_into_its_hull(u_mesh):
    shape = physical_mesh(u_mesh)
    assert shape.parts >= 3  # two walls and a base at least
    client = p.connect(p.DIRECT)
    try:
        assert _finger_in_gap(shape.collision, client) > 0.005  # clear of the base (1 cm) and of the walls (1 cm each side)
        assert _finger_in_gap(shape.visual, client) < -0.01  # the true mesh as one dynamic shape: its convex hull, solid
        col = p.createCollisionShape(p.GEOM_MESH, fileName=str(shape.collision), physicsClientId=client)
        body = p.createMultiBody(0.3, col, -1, physicsClientId=client)
        hit = p.rayTest([0.0, 0.0, 0.5], [0.0, 0.0, -0.1], physicsClientId=client)[0]
        assert hit[0] == body and hit[3][2] == pytest.approx(0.01, abs=0.004)  # down the gap onto the base, not the hull's top
    finally:
        p.disconnect(client)


def test_the_simulated_cell_spawns_a_users_u_with_its_gap(tmp_path, u_mesh):
    """Loaded through the cell as a user's object: a ray down the middle of the gap meets the base, 1 cm above the table."""
    from hal.sim.cell import make_sim_cell

    cell = make_sim_cell("tabletop", mesh_objects(tmp_path), target="u_part", seed=0)
    try:
        c = cell.world.client
        for _ in range(120):
            cell.world.step()
        T = cell.ground_truth.object_pose("u_part")
        top = T[:3, 3] + [0.0, 0.0, 0.5]
        hit = p.rayTest(top.tolist(), (T[:3, 3] - [0.0, 0.0, 0.05]).tolist(), physicsClientId=c)[0]
        assert hit[3][2] - T[2, 3] == pytest.approx(0.01, abs=0.005)
    finally:
        cell.close()


def test_the_decomposition_is_cached_by_content(tmp_path, u_mesh):
    first = physical_mesh(u_mesh)
    again = physical_mesh(u_mesh)
    assert first.seconds > 0 and again.seconds == 0.0 and again.collision == first.collision
    other = tmp_path / "other.obj"
    extrude(U_PROFILE * [1.0, 1.2], 0.05).export(other)
    assert physical_mesh(other).collision != first.collision


def test_mass_and_inertia_come_from_the_closed_volume_and_the_manifests_density(tmp_path):
    box = trimesh.creation.box((0.10, 0.04, 0.02))
    box.export(tmp_path / "brick.stl")
    (tmp_path / "objects.yaml").write_text("brick: {density: 2700}\n")
    spec = mesh_objects(tmp_path)["brick"]
    assert spec.mass is None and spec.density == 2700
    shape = physical_mesh(spec.mesh_path)
    assert shape.volume == pytest.approx(0.10 * 0.04 * 0.02, rel=1e-6)
    assert shape.centre_of_mass == pytest.approx([0.0, 0.0, 0.01], abs=1e-9)
    expected = sorted(np.array([0.04**2 + 0.02**2, 0.10**2 + 0.02**2, 0.10**2 + 0.04**2]) / 12)  # per kg, about the centre
    assert np.sort(shape.inertia_principal) == pytest.approx(expected, rel=1e-6)

    from hal.sim.cell import make_sim_cell

    cell = make_sim_cell("tabletop", mesh_objects(tmp_path), target="brick", seed=0)
    try:
        body = cell.world.objects[0].body
        info = p.getDynamicsInfo(body, -1, physicsClientId=cell.world.client)
        assert info[0] == pytest.approx(2700 * 0.10 * 0.04 * 0.02, rel=1e-6)  # mass, kg
        assert sorted(info[2]) == pytest.approx(sorted(np.array(expected) * info[0]), rel=1e-4)  # principal inertia, kg m^2
    finally:
        cell.close()


def test_a_manifest_naming_no_mesh_or_a_bad_density_is_refused_with_its_line(tmp_path):
    trimesh.creation.box((0.05, 0.05, 0.05)).export(tmp_path / "cube.obj")
    (tmp_path / "objects.yaml").write_text("cube: {density: -3}\nmug: {density: 900}\n")
    with pytest.raises(FileErrors) as info:
        mesh_objects(tmp_path)
    text = str(info.value)
    assert "objects.yaml:1:" in text and "density" in text and "objects.yaml:2:" in text and "no mesh of class 'mug'" in text


def test_open_meshes_are_closed_or_refused_with_the_reason(tmp_path):
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    small_hole = trimesh.Trimesh(box.vertices, box.faces[1:])  # one triangle missing: filled
    small_hole.export(tmp_path / "nearly.obj")
    assert physical_mesh(tmp_path / "nearly.obj").repairs == "filled holes"
    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    open_bowl = trimesh.Trimesh(sphere.vertices, sphere.faces[sphere.triangles_center[:, 2] < 0.01])  # its top cut away
    open_bowl.export(tmp_path / "bowl.obj")
    with pytest.raises(MeshError, match="bowl.obj': is open"):
        physical_mesh(tmp_path / "bowl.obj")
    (tmp_path / "noise.obj").write_bytes(b"\x00\x01garbage" * 10)
    with pytest.raises(MeshError, match="noise.obj"):
        physical_mesh(tmp_path / "noise.obj")


def test_the_generated_concave_parts_are_closed_and_concave(tmp_path):
    paths = write_concave_parts(tmp_path, seed=3)
    assert [p.stem for p in paths] == list(FAMILIES)
    for path in paths:
        mesh = trimesh.load(path, force="mesh")
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, path.name
        assert mesh.volume < 0.9 * mesh.convex_hull.volume, path.name  # concave: the hull adds at least a tenth
        assert min(mesh.extents[:2]) < 0.14  # the 2F-140 takes it across one side
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert len(ear_clip(square)) == 2
    with pytest.raises(ValueError, match="counter-clockwise"):
        ear_clip(square[::-1])
