"""Object families like real parts (hal.sim.families, ``bt-grasp objects``): watertight meshes within their size and mass
ranges, resting stably, deterministic for a seed, train and test sets that share no mesh, a manifest that
mesh_objects reads back, and bad options refused with one line."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import trimesh

from bt_grasp.tools.cli import main
from bt_grasp.yamlsrc import FileErrors
from hal.sim.families import FAMILIES, MATERIALS, MAX_NARROWEST, SIZE_RANGE, generate_part, write_family
from hal.sim.objects import MANIFEST, mesh_objects
from hal.sim.parts import ear_clip, extrude, lathe

#: Parts of each family checked (the first of their streams).
PER_FAMILY = 3


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """PER_FAMILY parts of every family, written as ``bt-grasp objects generate --family all`` writes them."""
    folder = tmp_path_factory.mktemp("families")
    parts = write_family(folder, "all", PER_FAMILY, seed=0, split="train")
    return folder, parts


def _mesh_hash(mesh) -> str:
    return hashlib.sha256(np.round(np.asarray(mesh.vertices), 7).tobytes() + np.asarray(mesh.faces).tobytes()).hexdigest()


def test_every_familys_meshes_are_watertight_and_within_their_size_and_mass_ranges(generated):
    folder, parts = generated
    assert sorted({p.family for p in parts}) == sorted(FAMILIES) and len(parts) == PER_FAMILY * len(FAMILIES)
    for part in parts:
        fam = FAMILIES[part.family]
        mesh = trimesh.load(folder / f"{part.name}.obj", force="mesh")  # as the cell reads it back
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, part.name
        extents = np.asarray(mesh.extents)
        assert fam.size[0] - 1e-6 <= extents.max() <= fam.size[1] + 1e-6, (part.name, extents)
        assert SIZE_RANGE[0] - 1e-6 <= extents.max() <= SIZE_RANGE[1] + 1e-6
        assert extents.min() <= MAX_NARROWEST, (part.name, extents)  # the 2F-140 takes it across some side
        density = MATERIALS[part.material].density
        assert part.material in fam.materials and part.density == density
        assert fam.mass[0] <= mesh.volume * density <= fam.mass[1], (part.name, mesh.volume * density)
        assert part.mass == pytest.approx(mesh.volume * density, rel=1e-4)
        assert part.name.startswith(part.family + "_") and part.name == f"{part.family}_{part.index:03d}"


def test_every_part_rests_in_the_object_frame_on_a_face_that_holds_it(generated):
    """Lowest point at z = 0, x-y centre at the origin; its centre of mass above the hull of what touches the table."""
    folder, parts = generated
    for part in parts:
        mesh = trimesh.load(folder / f"{part.name}.obj", force="mesh")
        lo, hi = mesh.bounds
        assert lo[2] == pytest.approx(0.0, abs=1e-6) and np.allclose((lo[:2] + hi[:2]) / 2, 0.0, atol=1e-6), part.name
        touching = mesh.vertices[mesh.vertices[:, 2] < 1e-6 * mesh.extents.max() + 1e-9][:, :2]
        assert len(touching) >= 3, part.name
        from scipy.spatial import ConvexHull

        support = ConvexHull(touching).equations  # (E, 3): a x + b y + c <= 0 inside the supporting polygon
        assert np.all(support[:, :2] @ mesh.center_mass[:2] + support[:, 2] < 0.0), part.name  # would not tip over


def test_the_families_have_their_shapes(generated):
    """Each family is what it says: concave where it should be, low and long where it should be, hollow vessels."""
    folder, parts = generated
    for part in parts:
        mesh = part.mesh
        x, y, z = part.extents
        solidity = mesh.volume / mesh.convex_hull.volume
        if part.family in ("bracket_l", "bracket_u", "bracket_z", "clamp", "gear_shaft", "ring"):
            assert solidity < 0.9, (part.name, solidity)
        if part.family == "vessel":
            assert solidity < 0.5, (part.name, solidity)  # thin-walled: mostly the inside
            assert z == max(part.extents)  # standing on its base
        if part.family == "plate":
            assert z <= 0.12 * max(x, y), part.name  # low and flat
        if part.family == "long_part":
            assert max(x, y) >= 3.0 * z and max(x, y) >= 2.0 * min(x, y), part.name  # lying flat, far longer than high
        if part.family == "extrusion":  # its holes: the mesh's genus (through holes) is at least one
            assert mesh.euler_number <= 0, part.name


def test_generation_is_deterministic_for_a_seed_and_a_larger_count_keeps_the_first_parts(tmp_path):
    a = write_family(tmp_path / "a", "gear_shaft", 1, seed=7)
    b = write_family(tmp_path / "b", "gear_shaft", 2, seed=7)
    assert (tmp_path / "a" / "gear_shaft_000.obj").read_bytes() == (tmp_path / "b" / "gear_shaft_000.obj").read_bytes()
    assert (tmp_path / "a" / MANIFEST).read_text().split("gear_shaft_000:")[1] in (tmp_path / "b" / MANIFEST).read_text()
    assert a[0].mass == b[0].mass and _mesh_hash(a[0].mesh) != _mesh_hash(b[1].mesh)
    assert _mesh_hash(generate_part("vessel", 0, seed=7).mesh) != _mesh_hash(generate_part("vessel", 0, seed=8).mesh)


def test_the_train_and_test_sets_share_no_mesh():
    """The shipped seeds (seed 0 of each split, as the README generates them): no mesh, and no part of the same family and
    size, in both."""
    train = [generate_part(f, k, seed=0, split="train") for f in FAMILIES for k in range(2)]
    test = [generate_part(f, k, seed=0, split="test") for f in FAMILIES for k in range(2)]
    assert not {_mesh_hash(p.mesh) for p in train} & {_mesh_hash(p.mesh) for p in test}
    for a in train:
        for b in test:
            assert a.family != b.family or not np.allclose(a.extents, b.extents, atol=1e-4), (a.name, b.name)


def test_mesh_objects_reads_the_manifests_masses_and_keeps_other_classes_entries(tmp_path):
    first = write_family(tmp_path, "ring", 2, seed=3)
    second = write_family(tmp_path, "bracket_z", 1, seed=3)  # into the same folder: the rings' entries stay
    objects = mesh_objects(tmp_path)
    assert sorted(objects) == sorted(p.name for p in first + second)
    for part in first + second:
        spec = objects[part.name]
        assert spec.mass == pytest.approx(part.mass, rel=1e-5) and spec.density == part.density
        volume = trimesh.load(spec.mesh_path, force="mesh").volume
        assert spec.mass == pytest.approx(volume * MATERIALS[part.material].density, rel=1e-4)


def test_a_manifest_with_a_bad_mass_or_neither_mass_nor_density_is_refused_with_its_line(tmp_path):
    write_family(tmp_path, "ring", 1)
    (tmp_path / MANIFEST).write_text("ring_000: {mass: -0.2, family: ring}\n")
    with pytest.raises(FileErrors, match=r"objects\.yaml:1:\d+: ring_000\.mass: must be a mass in kg above 0"):
        mesh_objects(tmp_path)
    (tmp_path / MANIFEST).write_text("ring_000: {family: ring}\n")
    with pytest.raises(FileErrors, match=r"ring_000: gives neither 'density' \(kg/m\^3\) nor 'mass' \(kg\)"):
        mesh_objects(tmp_path)
    (tmp_path / MANIFEST).write_text("ring_000: {mass: 0.2, size: [0.1, 0.1]}\n")
    with pytest.raises(FileErrors, match=r"ring_000\.size: must be a list of 3 numbers"):
        mesh_objects(tmp_path)
    (tmp_path / MANIFEST).write_text("ring_000: {mass: 0.2, colour: red}\n")
    with pytest.raises(FileErrors, match="unknown key 'colour'"):
        mesh_objects(tmp_path)
    (tmp_path / MANIFEST).write_text("ring_000: {mass: 0.2, family: ring, seed: 4}\n")
    assert mesh_objects(tmp_path)["ring_000"].mass == 0.2  # a user's weighed mass stands


def test_ear_clipping_with_holes_covers_the_polygon_less_its_holes_and_the_lathe_closes_a_cup():
    square = np.array([[0, 0], [0.1, 0], [0.1, 0.06], [0, 0.06]], float)
    a = 2 * np.pi * np.arange(12) / 12
    holes = [np.column_stack([0.03 + 0.01 * np.cos(a), 0.03 + 0.01 * np.sin(a)]),
             np.column_stack([0.07 + 0.012 * np.cos(a), 0.03 + 0.012 * np.sin(a)])[::-1]]  # either winding
    pts = np.vstack([square, *holes])
    tri = pts[ear_clip(square, holes)]
    u, v = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    area = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]).sum() / 2
    hole_area = sum(6 * r**2 * np.sin(2 * np.pi / 12) for r in (0.01, 0.012))  # regular 12-gons: (n/2) r^2 sin(2 pi / n)
    assert area == pytest.approx(0.006 - hole_area, rel=1e-9)
    prism = extrude(square, 0.02, holes)
    assert prism.is_watertight and prism.volume == pytest.approx(area * 0.02, rel=1e-9) and prism.euler_number == -2  # two holes
    cup = lathe(np.array([0.03, 0.03, 0.027, 0.027]), np.array([0.0, 0.08, 0.08, 0.003]), 0.0, 0.003)
    n = 64
    polygon = n / 2 * np.sin(2 * np.pi / n)  # the area of a regular n-gon of unit radius
    assert cup.is_watertight and cup.volume == pytest.approx(polygon * (0.03**2 * 0.08 - 0.027**2 * 0.077), rel=1e-9)


def test_the_command_writes_the_set_and_its_manifest_and_draws_it(tmp_path, capsys):
    out = tmp_path / "set"
    assert main(["objects", "generate", "--family", "plate", "--count", "2", "--seed", "5", "--split", "test", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "plate_000.obj" in printed and "plate_001.obj" in printed and f"{MANIFEST} (2 parts, test split, seed 5)" in printed
    objects = mesh_objects(out)
    assert sorted(objects) == ["plate_000", "plate_001"]
    manifest = (out / MANIFEST).read_text()
    assert "family: plate" in manifest and "split: test" in manifest and "seed: 5" in manifest
    assert main(["objects", "families"]) == 0
    listed = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in listed] == list(FAMILIES)
    assert main(["objects", "picture", str(out), "--out", str(tmp_path / "set.png")]) == 0
    from PIL import Image

    with Image.open(tmp_path / "set.png") as image:
        assert image.size[0] > 300 and len(np.unique(np.asarray(image.convert("L")))) > 20  # drawn, shaded


@pytest.mark.parametrize("argv, message", [
    (["--family", "braket_l"], r"^bt-grasp: --family 'braket_l': no such family \(did you mean 'bracket_l'\?\)"),
    (["--family", "ring", "--count", "0"], r"argument --count: must be a whole number of at least 1, got '0'"),
    (["--family", "ring", "--split", "validation"], r"argument --split: invalid choice: 'validation'"),
    (["--family", "ring", "--seed", "-1"], r"argument --seed: must be"),
    (["--family", "ring", "--out", "{file}"], r"^bt-grasp: --out '.*f\.txt' is a file, not a folder$"),
])
def test_bad_options_are_exit_2_with_one_line(tmp_path, capsys, argv, message):
    import re

    (tmp_path / "f.txt").write_text("a file\n")
    argv = [a.replace("{file}", str(tmp_path / "f.txt")) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "out")]
    assert main(["objects", "generate", *argv]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert re.search(message, err[-1]), err
    assert not err[-1].startswith("usage") and not (tmp_path / "out").exists()  # nothing written


def test_a_manifest_that_is_not_a_mapping_is_refused_before_anything_is_written(tmp_path, capsys):
    (tmp_path / MANIFEST).write_text("- a list\n")
    assert main(["objects", "generate", "--family", "ring", "--out", str(tmp_path)]) == 2
    assert "the manifest there is not a mapping" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.obj"))


def test_a_set_never_replaces_another_sets_parts_or_the_users_meshes(tmp_path, capsys):
    out = str(tmp_path)
    assert main(["objects", "generate", "--family", "ring", "--out", out]) == 0
    before = (tmp_path / "ring_000.obj").read_bytes()
    assert main(["objects", "generate", "--family", "ring", "--out", out]) == 0  # the same set again: the same part
    assert (tmp_path / "ring_000.obj").read_bytes() == before
    assert main(["objects", "generate", "--family", "ring", "--split", "test", "--out", out]) == 2
    assert "ring_000 there is a part of the train split, seed 0: the test split's, seed 0, would replace it" in capsys.readouterr().err
    trimesh.creation.box((0.05, 0.04, 0.03)).export(tmp_path / "plate_000.stl")
    assert main(["objects", "generate", "--family", "plate", "--out", out]) == 2
    assert "plate_000.stl there is not a generated part" in capsys.readouterr().err
    assert (tmp_path / "ring_000.obj").read_bytes() == before and not (tmp_path / "plate_000.obj").exists()
