"""Bad input, scenes, meshes and object folders: exit 2, no traceback, a message at the scene file's line or naming the mesh.

Scene cases run ``bt-grasp sim snapshot --scene FILE``, mesh and folder cases ``bt-grasp sim snapshot --objects DIR``;
every one is refused while the files are read and checked, before a world is built.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.bad_inputs import Bad, check, ids

TABLETOP = (Path(__file__).resolve().parents[1] / "hal" / "sim" / "scenes" / "tabletop.yaml").read_text()
S = r"{tmp}/s\.yaml"


def scene(name: str, old: str, new: str, message: str, files: dict | None = None) -> Bad:
    """The packaged tabletop with ``old`` replaced by ``new`` (``old`` must be in it)."""
    assert old in TABLETOP, old
    return Bad("scene", name, ("sim", "snapshot", "--scene", "{tmp}/s.yaml", "--out", "{tmp}/o"), message,
               {"s.yaml": TABLETOP.replace(old, new, 1), **(files or {})})


SCENES_DIR = Path(__file__).resolve().parents[1] / "hal" / "sim" / "scenes"
PILE, PACKED = (SCENES_DIR / "pile.yaml").read_text(), (SCENES_DIR / "packed.yaml").read_text()


def clutter(name: str, base: str, old: str, new: str, message: str) -> Bad:
    """The packaged pile or packed scene (``base``) with ``old`` replaced by ``new`` (``old`` must be in it)."""
    assert old in base, old
    return Bad("scene", name, ("sim", "snapshot", "--scene", "{tmp}/s.yaml", "--out", "{tmp}/o"), message, {"s.yaml": base.replace(old, new, 1)})


def scene_file(name: str, content, message: str) -> Bad:
    return Bad("scene", name, ("sim", "snapshot", "--scene", "{tmp}/s.yaml", "--out", "{tmp}/o"), message,
               {"s.yaml": content} if content is not None else {})


def write_mesh(make):
    def write(path: Path) -> None:
        make().export(path)
    return write


def box(*extents):
    import trimesh

    return lambda: trimesh.creation.box(extents)


def obj_text(vertices, faces) -> str:
    return "".join(f"v {x} {y} {z}\n" for x, y, z in vertices) + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces)


def nan_box(path: Path) -> None:
    import trimesh

    b = trimesh.creation.box((0.05, 0.05, 0.05))
    v = b.vertices.copy()
    v[0, 0] = np.nan
    path.write_text(obj_text(v, b.faces))


def inf_box(path: Path) -> None:
    import trimesh

    b = trimesh.creation.box((0.05, 0.05, 0.05))
    v = b.vertices.copy()
    v[3, 2] = np.inf
    path.write_text(obj_text(v, b.faces))


def open_bowl(path: Path) -> None:
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    trimesh.Trimesh(sphere.vertices, sphere.faces[sphere.triangles_center[:, 2] < 0.01]).export(path)


def flat(path: Path) -> None:
    path.write_text(obj_text([(0, 0, 0), (0.05, 0, 0), (0, 0.05, 0), (0.05, 0.05, 0)], [(0, 1, 2), (1, 3, 2)]))


def mesh(name: str, files: dict, message: str, folder: str = "m") -> Bad:
    return Bad("mesh", name, ("sim", "snapshot", "--objects", f"{{tmp}}/{folder}", "--out", "{tmp}/o"), message, files)


def sparse(size: int):
    def write(path: Path) -> None:
        with open(path, "wb") as f:
            f.truncate(size)
    return write


M = r"--objects {tmp}/m: mesh '{tmp}/m/"
GOOD_BOX = write_mesh(box(0.05, 0.05, 0.05))

SCENES = [
    scene("eye-on-target", "eye: [0.52, 0.0, 0.58]", "eye: [0.52, 0.0, 0.0]", S + r":\d+:3: observe: the eye \[0\.52, 0\.0, 0\.0\] is 0\.000 m from its target"),
    scene("eye-below-target", "eye: [0.52, 0.0, 0.58]", "eye: [0.52, 0.0, -0.3]", S + r":\d+:3: observe: the eye .* must be above its target"),
    scene("eye-out-of-reach", "eye: [0.52, 0.0, 0.58]", "eye: [2.5, 0.0, 0.58]", S + r":\d+:3: observe: the eye \[2\.5, 0\.0, 0\.58\] is out of the arm's reach"),
    scene("eye-not-reachable", "eye: [0.52, 0.0, 0.58]", "eye: [0.8, 0.0, 0.9]", S + r":\d+:3: observe: .*(out of reach|out of the arm's reach)"),
    scene("eye-nan", "eye: [0.52, 0.0, 0.58]", "eye: [.nan, 0.0, 0.58]", S + r":\d+:8: observe\.eye: must be a list of 3 finite numbers"),
    scene("eye-two-numbers", "eye: [0.52, 0.0, 0.58]", "eye: [0.52, 0.0]", S + r":\d+:8: observe\.eye: must be a list of 3 numbers"),
    scene("observe-missing", "observe:\n  eye: [0.52, 0.0, 0.58]\n  target: [0.52, 0.0, 0.0]\n", "", S + r":\d+:\d+: observe: missing or not a mapping"),
    scene("objects-cannot-be-placed-apart", "count: 4", "count: 30", S + r":\d+:3: placement: 30 objects 0\.13 m apart do not fit .*holds 12"),
    scene("separation-zero", "min_separation: 0.13", "min_separation: 0", S + r":\d+:19: placement\.min_separation: must be positive"),
    scene("separation-negative", "min_separation: 0.13", "min_separation: -0.1", S + r":\d+:19: placement\.min_separation: must be positive"),
    scene("count-zero", "count: 4", "count: 0", S + r":\d+:10: placement\.count: must be at least 1"),
    scene("count-huge", "count: 4", "count: 100000", S + r":\d+:10: placement\.count: must be at most 50"),
    scene("count-float", "count: 4", "count: 2.5", S + r":\d+:10: placement\.count: must be an integer"),
    scene("placement-3-m-away", "  lo: [0.38, -0.22]\n  hi: [0.66, 0.22]", "  lo: [3.0, -0.22]\n  hi: [3.3, 0.22]",
          S + r":\d+:3: placement: the placement region reaches .* m from the robot's base axis: out of the arm's 0\.85 m reach"),
    scene("placement-over-base", "  lo: [0.38, -0.22]\n  hi: [0.66, 0.22]\n", "  lo: [-0.1, -0.1]\n  hi: [0.1, 0.1]\n",
          S + r":\d+:3: placement: the placement region .* lies over the robot's base"),
    scene("placement-inverted", "  lo: [0.38, -0.22]\n  hi: [0.66, 0.22]", "  lo: [0.66, 0.22]\n  hi: [0.38, -0.22]", S + r":\d+:3: placement: lo .* must be below hi"),
    scene("placement-z-high", "  z: 0.0\n", "  z: 5.0\n", S + r":\d+:6: placement\.z: must be a surface height"),
    scene("placement-z-inf", "  z: 0.0\n", "  z: .inf\n", S + r":\d+:6: placement\.z: must be a finite number"),
    scene("no-bins-at-all", "bins:\n", "bins: none\nold_bins:\n", S + r":\d+:\d+: bins: must be a list of bins or 'auto'"),
    scene("bin-size-negative", "bin_size: [0.17, 0.17, 0.06]", "bin_size: [-0.17, 0.17, 0.06]", S + r":\d+:11: bin_size: a bin's inner extents must be"),
    scene("bin-size-tiny", "bin_size: [0.17, 0.17, 0.06]", "bin_size: [0.01, 0.01, 0.06]", S + r":\d+:11: bin_size: a bin's inner extents must be"),
    scene("bin-size-nan", "bin_size: [0.17, 0.17, 0.06]", "bin_size: [0.17, .nan, 0.06]", S + r":\d+:11: bin_size: must be a list of 3 finite numbers"),
    scene("bin-wall-zero", "bin_size: [0.17, 0.17, 0.06]", "bin_size: [0.17, 0.17, 0.0]", S + r":\d+:11: bin_size: .*wall"),
    scene("two-bins-for-one-class", "{class: gear_box, at: [0.40, -0.42]}", "{class: vase, at: [0.40, -0.42]}", S + r":12:5: bins\[5\]: class 'vase' has two bins \(bins\[1\] and bins\[5\]\)"),
    scene("bins-overlap", "{class: gear_box, at: [0.40, -0.42]}", "{class: gear_box, at: [0.25, -0.42]}", S + r":8:5: bins\[1\]: bin 'gear_box' .* overlaps bin 'bar_clamp'"),
    scene("bin-in-placement-region", "{class: gear_box, at: [0.40, -0.42]}", "{class: gear_box, at: [0.50, 0.0]}", S + r":8:5: bins\[1\]: .* stands in the placement region"),
    scene("bin-3-m-away", "{class: gear_box, at: [0.40, -0.42]}", "{class: gear_box, at: [3.0, -0.42]}", S + r":8:5: bins\[1\]: bin 'gear_box' .* m from the robot's base axis"),
    scene("bin-in-furniture", "rgba: [0.55, 0.42, 0.3, 1.0]}\n", "rgba: [0.55, 0.42, 0.3, 1.0]}\n  - {name: post, box: [0.1, 0.1, 0.3], at: [0.40, -0.42, 0.15]}\n",
          S + r":9:5: bins\[1\]: bin 'gear_box' .* stands inside the furniture 'post'"),
    scene("bin-both-class-and-classes", "{class: gear_box, at: [0.40, -0.42]}", "{class: gear_box, classes: [a], at: [0.40, -0.42]}", S + r":8:5: bins\[1\]: give 'class' or 'classes', not both"),
    scene("bin-classes-empty", "{class: gear_box, at: [0.40, -0.42]}", "{classes: [], at: [0.40, -0.42]}", S + r":8:\d+: bins\[1\]\.classes: must be a non-empty list"),
    scene("bin-names-twice", "{class: gear_box, at: [0.40, -0.42]}", "{name: parts, class: gear_box, at: [0.40, -0.42]}\n  - {name: parts, class: part_9, at: [0.20, -0.62]}", S + r":\d+:\d+: bins: bin name 'parts' is given more than once"),
    scene("bin-unknown-key", "{class: gear_box, at: [0.40, -0.42]}", "{class: gear_box, at: [0.40, -0.42], size: 3}", S + r":8:\d+: bins\[1\]: unknown key 'size'"),
    scene("nan-box", "box: [1.5, 1.3, 0.04]", "box: [.nan, 1.3, 0.04]", S + r":5:\d+: furniture\[0\]\.box: must be a list of 3 finite numbers"),
    scene("box-zero", "box: [1.5, 1.3, 0.04]", "box: [1.5, 0, 0.04]", S + r":5:\d+: furniture\[0\]\.box: extents must be positive"),
    scene("furniture-at-inf", "at: [0.25, 0.0, -0.02]", "at: [.inf, 0.0, -0.02]", S + r":5:\d+: furniture\[0\]\.at: must be a list of 3 finite numbers"),
    scene("rgba-out-of-range", "rgba: [0.55, 0.42, 0.3, 1.0]", "rgba: [2, 0.42, 0.3, 1.0]", S + r":5:\d+: furniture\[0\]\.rgba: each of red"),
    scene("mesh-missing", "box: [1.5, 1.3, 0.04]", "mesh: nowhere.stl", S + r":5:\d+: furniture\[0\]\.mesh: mesh file 'nowhere\.stl' not found"),
    scene("mesh-a-folder", "box: [1.5, 1.3, 0.04]", "mesh: parts", S + r":5:\d+: furniture\[0\]\.mesh: mesh 'parts' is a folder", {"parts/a.txt": "x"}),
    scene("mesh-not-obj-or-stl", "box: [1.5, 1.3, 0.04]", "mesh: table.ply", S + r":5:\d+: furniture\[0\]\.mesh: .*not an OBJ or STL", {"table.ply": "ply\n"}),
    scene("mesh-scale-negative", "box: [1.5, 1.3, 0.04]", "mesh: t.stl, scale: -1", S + r":5:\d+: furniture\[0\]\.scale: must be positive",
          {"t.stl": write_mesh(box(1.5, 1.3, 0.04))}),
    scene("light-above-one", "light: 1.0", "light: 2", S + r":\d+:8: light: must be between 0 and 1"),
    scene("light-nan", "light: 1.0", "light: .nan", S + r":\d+:8: light: must be a finite number"),
    scene("success-unknown", "success: bin", "success: dropped", S + r":\d+:10: success: must be 'bin' or 'removed'"),
    scene("removed-without-interior", "success: bin", "success: removed", S + r":\d+:\d+: interior: success 'removed' needs 'interior"),
    scene("interior-inverted", "success: bin", "success: removed\ninterior: {lo: [1, 1, 1], hi: [0, 0, 0]}", S + r":\d+:\d+: interior: lo .* must be below hi"),
    scene("unknown-key", "light: 1.0", "light: 1.0\nlights: 2", S + r":\d+:1: unknown key 'lights'"),
    scene("name-missing", "name: tabletop\n", "", S + r":\d+:1: missing 'name'"),
    clutter("placement-kind-unknown", PILE, "kind: pile", "kind: heap", S + r":15:9: placement\.kind: must be spread, pile or packed, got 'heap'"),
    clutter("placement-kind-a-number", PILE, "kind: pile", "kind: 3", S + r":15:9: placement\.kind: must be a string"),
    clutter("pile-with-min-separation", PILE, "  count: 5\n", "  count: 5\n  min_separation: 0.1\n",
            S + r":17:3: placement\.min_separation: applies to a spread placement, not to kind 'pile'"),
    clutter("packed-with-a-box", PACKED, "  count: 5\n", "  count: 5\n  box: [0.3, 0.3, 0.1]\n", S + r":17:3: placement\.box: applies to a pile placement, not to kind 'packed'"),
    clutter("spread-with-attempts", TABLETOP, "  count: 4\n", "  count: 4\n  attempts: 9\n", S + r":\d+:3: placement\.attempts: applies to a packed placement, not to kind 'spread'"),
    clutter("pile-unknown-key", PILE, "  count: 5\n", "  count: 5\n  boxes: 2\n", S + r":17:3: placement: unknown key 'boxes'"),
    clutter("pile-box-negative", PILE, "  count: 5\n", "  count: 5\n  box: [0.3, -0.3, 0.1]\n", S + r":17:8: placement\.box: a pile's box .* must be positive"),
    clutter("pile-box-two-numbers", PILE, "  count: 5\n", "  count: 5\n  box: [0.3, 0.3]\n", S + r":17:8: placement\.box: must be a list of 3 numbers"),
    clutter("pile-box-wider-than-workspace", PILE, "  count: 5\n", "  count: 5\n  box: [0.5, 0.3, 0.1]\n",
            S + r":17:8: placement\.box: the pile's box \[0\.5, 0\.3, 0\.1\] is wider than the workspace \(0\.39 x 0\.39 m\)"),
    clutter("pile-drop-too-low", PILE, "  count: 5\n", "  count: 5\n  drop_height: 0.01\n", S + r":17:16: placement\.drop_height: must be 0\.05 to 1\.0 m"),
    clutter("pile-drop-nan", PILE, "  count: 5\n", "  count: 5\n  drop_height: .nan\n", S + r":17:16: placement\.drop_height: must be a finite number"),
    clutter("packed-attempts-below-count", PACKED, "attempts: 40", "attempts: 3", S + r":17:13: placement\.attempts: must be from count \(5\)"),
    clutter("packed-attempts-float", PACKED, "attempts: 40", "attempts: 4.5", S + r":17:13: placement\.attempts: must be an integer"),
    clutter("clutter-lo-without-hi", PILE, "  hi: [0.715, 0.195]\n", "", S + r":15:3: placement: give both 'lo' and 'hi'"),
    clutter("clutter-more-than-the-classes", PILE, "count: 5", "count: 7", S + r":16:10: placement\.count: a pile of 7 objects draws 7 distinct classes .* has 6"),
    clutter("clutter-workspace-behind-the-fingers", PILE, "  eye: [0.52, 0.0, 0.8]\n  target: [0.425, 0.0, 0.0]", "  eye: [0.52, 0.0, 0.58]\n  target: [0.52, 0.0, 0.0]",
            S + r":\d+:3: observe: the camera at the eye .* does not see all of the workspace .* behind the gripper's fingers"),
    clutter("clutter-workspace-outside-the-image", PACKED, "  hi: [0.715, 0.195]", "  hi: [0.8, 0.195]",
            S + r":\d+:3: observe: the camera .* does not see all of the workspace .* outside the image"),
    scene("stack-not-a-list", "success: bin", "success: bin\nstack: vase", S + r":25:8: stack: must be a list of mappings"),
    scene("stack-key-on", "success: bin", "success: bin\nstack:\n  - {object: vase, on: gear_box}",
          S + r":26:\d+: stack\[0\]: YAML reads the key 'on' as true: write 'lies_on: NAME'"),
    scene("stack-without-lies-on", "success: bin", "success: bin\nstack:\n  - {object: vase}", S + r":26:5: stack\[0\]: missing 'lies_on'"),
    scene("stack-on-itself", "success: bin", "success: bin\nstack:\n  - {object: vase, lies_on: vase}",
          S + r":26:\d+: stack\[0\]\.lies_on: 'vase' cannot lie on itself"),
    scene("stack-laid-twice", "success: bin", "success: bin\nstack:\n  - {object: vase, lies_on: gear_box}\n  - {object: vase, lies_on: nozzle}",
          S + r":27:\d+: stack\[1\]\.object: 'vase' is already laid on something \(stack\[0\]\)"),
    scene("stack-offset-far", "success: bin", "success: bin\nstack:\n  - {object: vase, lies_on: gear_box, offset: [1.0, 0.0]}",
          S + r":26:\d+: stack\[0\]\.offset: must be within 0\.2 m of the object below"),
    scene("stack-yaw-nan", "success: bin", "success: bin\nstack:\n  - {object: vase, lies_on: gear_box, yaw: .nan}",
          S + r":26:\d+: stack\[0\]\.yaw: must be a finite number"),
    scene_file("a-list", "- name: x\n", S + r":1:1: a scene file is a mapping"),
    scene_file("empty", "", S + r":1:1: a scene file is a mapping"),
    scene_file("nul-byte", b"name: t\x00\n", S + r":1:8: .*U\+0000 \(NUL\)"),
    scene_file("too-large", sparse(3 << 20), S + r":0:0: scene file .* bytes, more than"),
    scene_file("syntax", "name: [t\n", S + r":\d+:\d+: YAML syntax"),
    Bad("scene", "a-folder", ("sim", "snapshot", "--scene", "{tmp}/scenes", "--out", "{tmp}/o"), r"{tmp}/scenes:0:0: .*is a folder, not a file",
        {"scenes/a.yaml": TABLETOP}),
    Bad("scene", "missing", ("sim", "snapshot", "--scene", "{tmp}/nope.yaml", "--out", "{tmp}/o"), r"{tmp}/nope\.yaml:0:0: no scene file"),
    Bad("scene", "unknown-name", ("sim", "snapshot", "--scene", "kitchen", "--out", "{tmp}/o"), r"kitchen:0:0: no scene file 'kitchen' \(packaged scenes"),
    Bad("scene", "dev-zero", ("sim", "snapshot", "--scene", "/dev/zero", "--out", "{tmp}/o"), r"/dev/zero:0:0: .*a device"),
    Bad("scene", "tree-names-a-bad-scene", ("validate", "{tmp}/t.yaml"), r"{tmp}/t\.yaml:1:8: scene file 's\.yaml': .*observe: the eye",
        {"t.yaml": "scene: s.yaml\nroot: {behaviour: SucceedAfter, params: {ticks: 1}}\n",
         "s.yaml": TABLETOP.replace("eye: [0.52, 0.0, 0.58]", "eye: [0.52, 0.0, 0.0]")}),
]

MESHES = [
    mesh("obj-beside-stl", {"m/x.obj": GOOD_BOX, "m/x.stl": GOOD_BOX}, r"--objects {tmp}/m: class 'x' has 2 meshes \(x\.obj, x\.stl\)"),
    mesh("obj-beside-upper-obj", {"m/x.obj": GOOD_BOX, "m/x.OBJ": GOOD_BOX}, r"--objects {tmp}/m: class 'x' has 2 meshes"),
    mesh("random-bytes-obj", {"m/r.obj": np.random.default_rng(0).bytes(600)}, M + r"r\.obj': (holds no triangles|cannot be read)"),
    mesh("random-bytes-stl", {"m/r.stl": np.random.default_rng(1).bytes(600)}, M + r"r\.stl': (holds no triangles|cannot be read)"),
    mesh("empty-stl", {"m/e.stl": b""}, M + r"e\.stl': (holds no triangles|cannot be read)"),
    mesh("empty-obj", {"m/e.obj": ""}, M + r"e\.obj': (holds no triangles|cannot be read)"),
    mesh("broken-obj-face", {"m/b.obj": "v 0 0 0\nv 1 0 0\nf 1 2 7\n"}, M + r"b\.obj': (cannot be read as OBJ|has faces naming vertices)"),
    mesh("broken-ascii-stl", {"m/b.stl": "solid x\n facet normal 0 0 1\n garbage\nendsolid\n"}, M + r"b\.stl': (holds no triangles|cannot be read)"),
    mesh("nan-vertex", {"m/n.obj": nan_box}, M + r"n\.obj': has vertices that are not finite numbers"),
    mesh("inf-vertex", {"m/n.obj": inf_box}, M + r"n\.obj': has vertices that are not finite numbers"),
    mesh("open", {"m/bowl.obj": open_bowl}, M + r"bowl\.obj': is open .* close it"),
    mesh("flat", {"m/flat.obj": flat}, M + r"flat\.obj': (is open|encloses no volume)"),
    mesh("ten-metres", {"m/big.obj": write_mesh(box(10, 10, 10))}, M + r"big\.obj': is 10 m at its longest, more than the 0\.5 m .*millimetres"),
    mesh("one-millimetre", {"m/tiny.obj": write_mesh(box(0.001, 0.001, 0.001))}, M + r"tiny\.obj': is 1 mm at its longest, smaller than the 10 mm"),
    mesh("too-wide-to-grasp", {"m/crate.stl": write_mesh(box(0.3, 0.3, 0.3))}, M + r"crate\.stl': is 30 cm across its narrowest side, wider than the 2F-140's 14 cm"),
    mesh("a-folder-named-obj", {"m/x.obj/readme.txt": "x"}, M + r"x\.obj': is a folder, not a mesh file"),
    mesh("too-large-file", {"m/huge.stl": sparse(65 << 20)}, M + r"huge\.stl': is .* bytes, more than"),
    mesh("class-any", {"m/any.obj": GOOD_BOX}, M + r"any\.obj': its class name 'any' is reserved"),
    mesh("class-with-space", {"m/my part.obj": GOOD_BOX}, M + r"my part\.obj': its class name 'my part' is not a name"),
    mesh("folder-is-a-file", {"m": "v 0 0 0\n"}, r"--objects {tmp}/m: '{tmp}/m' is a file, not a folder of meshes"),
    mesh("folder-missing", {}, r"--objects {tmp}/m: object directory '{tmp}/m' does not exist"),
    mesh("folder-empty", {"m/readme.txt": "no meshes"}, r"--objects {tmp}/m: object directory '{tmp}/m' has no \.obj or \.stl mesh"),
    mesh("manifest-bad-density", {"m/x.obj": GOOD_BOX, "m/objects.yaml": "x: {density: -3}\n"}, r"{tmp}/m/objects\.yaml:1:\d+: x\.density: must be a density"),
    mesh("manifest-unknown-class", {"m/x.obj": GOOD_BOX, "m/objects.yaml": "mug: {density: 900}\n"}, r"{tmp}/m/objects\.yaml:1:1: mug: no mesh of class 'mug'"),
    mesh("manifest-nan-density", {"m/x.obj": GOOD_BOX, "m/objects.yaml": "x: {density: .nan}\n"}, r"{tmp}/m/objects\.yaml:1:\d+: x\.density: must be a finite number"),
    mesh("manifest-nul-byte", {"m/x.obj": GOOD_BOX, "m/objects.yaml": b"x: {density: 9\x0000}\n"}, r"{tmp}/m/objects\.yaml:1:\d+: .*U\+0000"),
    mesh("manifest-a-folder", {"m/x.obj": GOOD_BOX, "m/objects.yaml/a": "x"}, r"{tmp}/m/objects\.yaml:0:0: .*is a folder"),
    mesh("manifest-a-list", {"m/x.obj": GOOD_BOX, "m/objects.yaml": "- x\n"}, r"{tmp}/m/objects\.yaml:1:1: the manifest is a mapping"),
    Bad("mesh", "random-not-a-number", ("sim", "snapshot", "--objects", "random:abc", "--out", "{tmp}/o"), r"--objects random:abc: random:N takes"),
    Bad("mesh", "random-zero", ("sim", "snapshot", "--objects", "random:0", "--out", "{tmp}/o"), r"--objects random:0: random:N takes"),
]

CASES = SCENES + MESHES


@pytest.mark.parametrize("case", CASES, ids=ids(CASES))
def test_bad_scene_or_mesh(case, tmp_path, monkeypatch):
    monkeypatch.setenv("BT_GRASP_CACHE", str(tmp_path / "cache"))
    check(case, tmp_path)


def test_the_table_is_large_and_every_case_distinct():
    assert len(SCENES) >= 40 and len(MESHES) >= 25
    assert len(set(ids(CASES))) == len(CASES)


def test_a_repaired_mesh_is_loaded_with_a_warning(tmp_path, capsys):
    import trimesh

    from hal.sim.objects import mesh_objects

    b = trimesh.creation.box((0.05, 0.05, 0.05))
    trimesh.Trimesh(b.vertices, b.faces[1:]).export(tmp_path / "nearly.obj")
    assert list(mesh_objects(tmp_path)) == ["nearly"]
    assert "nearly.obj': filled holes" in capsys.readouterr().err


def test_the_packaged_scenes_pass_their_checks():
    from hal.sim.scene import check_geometry, load_scene

    for name in ("tabletop", "printer", "pile", "packed"):
        assert check_geometry(load_scene(name)) == []

