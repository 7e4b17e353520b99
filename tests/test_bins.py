"""Bins as data: several `any` bins, bins laid out for a set of any number of classes, and one assignment read by
the tree's choice of bin (MoveToBin) and the bench's judge."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from bt_grasp.geometry import pose
from hal.interfaces import Bin, Bins
from hal.real.cell import CellFileError, load_cell_config
from hal.sim.bins import drop_reachable, working_area
from hal.sim.cell import make_sim_cell
from hal.sim.objects import DEFAULT_CLASSES, default_objects, mesh_objects
from hal.sim.scene import SceneError, load_scene
from conftest import REPO

ORACLE = str(REPO / "trees" / "oracle_tabletop.yaml")
#: Ten procedural classes: boxes (full extents) and cylinders (radius, height) of different sizes, metres.
BOXES = {"box_1": (0.05, 0.04, 0.05), "box_2": (0.06, 0.045, 0.07), "box_3": (0.08, 0.05, 0.04), "box_4": (0.045, 0.045, 0.09),
         "box_5": (0.07, 0.035, 0.06)}
CANS = {"can_1": (0.02, 0.06), "can_2": (0.025, 0.09), "can_3": (0.03, 0.05), "can_4": (0.035, 0.07), "can_5": (0.018, 0.10)}


def ten_classes(folder: Path) -> Path:
    """A folder of ten OBJ meshes, one class each (five boxes, five cylinders)."""
    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    for name, extents in BOXES.items():
        trimesh.creation.box(extents=extents).export(folder / f"{name}.obj")
    for name, (radius, height) in CANS.items():
        trimesh.creation.cylinder(radius=radius, height=height, sections=32).export(folder / f"{name}.obj")
    return folder


def _bin(name: str, *classes: str, x: float = 0.0) -> Bin:
    return Bin(name, classes, pose(t=(x, 0.4, 0.18)))


def test_a_class_goes_to_its_own_bin_else_to_an_any_bin_and_every_any_bin_takes_it():
    bins = Bins((_bin("vase", "vase"), _bin("any", x=0.2), _bin("any_2", x=0.4), _bin("small", "nozzle", "part_3", x=0.6)))
    assert [b.name for b in bins.taking("vase")] == ["vase"] and bins.bin_for("vase").name == "vase"
    assert [b.name for b in bins.taking("nozzle")] == ["small"] and bins.bin_for("part_3").name == "small"
    assert [b.name for b in bins.taking("mug")] == ["any", "any_2"] and bins.bin_for("mug").name == "any"
    spread = Bins(bins.bins, (("mug", "any_2"),))
    assert spread.bin_for("mug").name == "any_2" and spread.bin_for("vase").name == "vase"
    assert Bins((_bin("vase", "vase"),)).bin_for("mug") is None and Bins((_bin("vase", "vase"),)).taking("mug") == ()
    with pytest.raises(ValueError, match="does not take it"):
        Bins(bins.bins, (("mug", "vase"),))
    with pytest.raises(ValueError, match="unique"):
        Bins((_bin("any"), _bin("any")))


def _scene(tmp_path: Path, bins: str) -> Path:
    text = (REPO / "hal" / "sim" / "scenes" / "tabletop.yaml").read_text()
    head, rest = text.split("bins:\n", 1)
    rest = rest[rest.index("bin_size:"):]
    path = tmp_path / "scene.yaml"
    path.write_text(head + bins + rest)
    return path


def test_a_scene_names_bins_by_class_classes_or_any_and_several_any_bins_stay_apart(tmp_path):
    scene = load_scene(_scene(tmp_path, "bins:\n  - {class: any, at: [0.2, -0.42]}\n  - {class: any, at: [0.4, -0.42]}\n"
                                        "  - {name: small, classes: [nozzle, part_3], at: [0.6, -0.42]}\n  - {class: any, at: [0.2, 0.42]}\n"))
    assert [(b.name, b.classes) for b in scene.bins] == [("any", ()), ("any_2", ()), ("small", ("nozzle", "part_3")), ("any_3", ())]
    c = make_sim_cell(scene, seed=2, target="vase")
    try:
        assert c.bins is c.world.bins  # the one assignment: the cell's (MoveToBin) and the world's (ground truth)
        assert c.bins.names() == ["any", "any_2", "small", "any_3"]
        assert {n for n in (o.name for o in c.obstacles) if n.endswith("/floor")} == {f"bin/{n}/floor" for n in c.bins.names()}
        assert c.bins.bin_for("nozzle").name == "small" and [b.name for b in c.bins.taking("vase")] == ["any", "any_2", "any_3"]
        # the classes the scene leaves to its any bins are spread over them, in the set's order
        assert [c.bins.bin_for(cls).name for cls in ("bar_clamp", "gear_box", "part_1", "vase")] == ["any", "any_2", "any_3", "any"]
    finally:
        c.close()
    with pytest.raises(SceneError, match="not both"):
        load_scene(_scene(tmp_path, "bins:\n  - {class: vase, classes: [vase], at: [0.2, -0.42]}\n"))
    with pytest.raises(SceneError, match="more than once"):
        load_scene(_scene(tmp_path, "bins:\n  - {name: a, at: [0.2, -0.42]}\n  - {name: a, at: [0.4, -0.42]}\n"))
    assert load_scene(_scene(tmp_path, "bins: auto\n")).bins == ()


def _drop(c, name: str, b: Bin) -> None:
    """Put an object, upright, in a bin, and let it settle."""
    w = c.world
    body = c.ground_truth.body_of(name)
    x, y = b.footprint.centre
    p.resetBasePositionAndOrientation(body, [x, y, 0.03], [0, 0, 0, 1], physicsClientId=w.client)
    c.clock.advance_to(c.clock.now() + 1.0)


def test_the_judge_counts_the_target_in_any_of_several_any_bins_and_another_object_there_as_wrong(tmp_path):
    from bt_grasp.tools.bench.attempt import judge

    scene = load_scene(_scene(tmp_path, "bins:\n  - {class: any, at: [0.2, -0.42]}\n  - {class: any, at: [0.4, -0.42]}\n"
                                        "  - {class: any, at: [0.6, -0.42]}\n"))
    for k in range(3):
        c = make_sim_cell(scene, seed=5, classes=["vase", "part_3"])
        try:
            assert judge(c, "vase", "none") == "grasp_failure"  # on the table
            _drop(c, "vase", c.bins.bins[k])  # the bin MoveToBin chose, or another any bin
            assert c.ground_truth.bin_of("vase") is c.bins.bins[k] and c.ground_truth.in_bin("vase")
            assert judge(c, "vase", "none") == "success"
        finally:
            c.close()
    c = make_sim_cell(scene, seed=5, classes=["vase", "part_3"])
    try:
        _drop(c, "part_3", c.bins.bins[2])
        assert judge(c, "vase", "none") == "wrong_object"
    finally:
        c.close()


def test_a_user_class_in_a_bin_named_for_another_class_is_counted_by_the_bin_it_was_given(tmp_path):
    from bt_grasp.tools.bench.attempt import judge

    objects = mesh_objects(ten_classes(tmp_path / "ten"))
    c = make_sim_cell("tabletop", objects, seed=3, classes=["box_1", "box_2"])
    try:
        assert c.bins.bin_for("box_1").name == "bar_clamp" and c.bins.bin_for("box_1").classes == ("box_1",)
        _drop(c, "box_1", c.bins.get("gear_box"))  # box_2's bin
        assert not c.ground_truth.in_bin("box_1") and c.ground_truth.in_bin("box_1", "box_2")
        assert judge(c, "box_1", "none") == "grasp_failure"
        _drop(c, "box_1", c.bins.get("bar_clamp"))
        assert judge(c, "box_1", "none") == "success"
    finally:
        c.close()


def test_the_default_six_keep_their_bins_on_the_packaged_scenes():
    spec = load_scene("tabletop")
    c = make_sim_cell("tabletop", seed=0)
    try:
        assert c.bins.names() == list(DEFAULT_CLASSES) and len(c.obstacles) == 1 + 5 * 6
        for b in spec.bins:
            mine = c.bins.bin_for(b.name)
            assert mine.name == b.name and mine.classes == (b.name,) and c.bins.taking(b.name) == (mine,)
            assert np.array_equal(mine.T_base_drop, pose(t=(b.at[0], b.at[1], spec.bin_size[2] + 0.12)))
            assert mine.footprint.centre == tuple(b.at) and mine.footprint.extents == tuple(spec.bin_size[:2])
    finally:
        c.close()
    c = make_sim_cell("printer", seed=0)
    try:
        assert c.bins.names() == ["any"] and all(c.bins.bin_for(cls).name == "any" for cls in DEFAULT_CLASSES)
    finally:
        c.close()


def test_ten_classes_get_a_bin_each_on_the_packaged_tabletop_within_reach(tmp_path):
    objects = mesh_objects(ten_classes(tmp_path / "ten"))
    c = make_sim_cell("tabletop", objects, seed=0, target="can_5")
    try:
        assert not c.bins.note and len(c.bins) == 10
        assigned = [c.bins.bin_for(cls) for cls in objects]
        assert all(b is not None for b in assigned) and len({b.name for b in assigned}) == 10
        assert [b.name for b in assigned[:6]] == list(DEFAULT_CLASSES)  # the scene's bins first, in the file's order
        reachable = drop_reachable(c.kinematics)
        area = working_area(c.scene)
        for b in c.bins.bins[6:]:
            assert b.name.startswith("auto_") and reachable(b.T_base_drop)
            (x, y), (sx, sy) = b.footprint.centre, b.footprint.extents
            assert not any(b.footprint.holds(px, py) for px, py in area) and abs(y) + sy / 2 < 0.65  # on the table
        centres = [b.footprint.centre for b in c.bins]
        for i, a in enumerate(centres):  # no two overlap
            assert all(max(abs(a[0] - o[0]), abs(a[1] - o[1])) >= 0.2 - 1e-9 for o in centres[i + 1:])
    finally:
        c.close()
    scene = load_scene(_scene(tmp_path, "bins: auto\n"))
    c = make_sim_cell(scene, objects, seed=0, target="can_5")
    try:
        assert len(c.bins) == 10 and all(b.name.startswith("auto_") for b in c.bins) and not c.bins.note
    finally:
        c.close()


def test_a_class_left_without_room_is_reported_by_move_to_bin(tmp_path):
    from behaviours import default_registry
    from bt_grasp.tree import Runner, load_tree

    scene = _scene(tmp_path, "bins:\n  - {class: vase, at: [0.6, 0.42]}\n")
    text = scene.read_text().replace("[1.5, 1.3, 0.04], at: [0.25, 0.0, -0.02]", "[0.7, 1.3, 0.04], at: [0.5, 0.0, -0.02]")
    scene.write_text(text)  # a table only as wide as the placement region and the vase's bin
    c = make_sim_cell(load_scene(scene), default_objects(), seed=1, target="part_3")
    try:
        assert c.bins.bin_for("part_3") is None and "part_3" in c.bins.note
        drop = tmp_path / "drop.yaml"
        drop.write_text("name: drop\nblackboard:\n  target: part_3\nroot:\n  behaviour: MoveToBin\n")
        tree = load_tree(str(drop), default_registry())
        result = Runner(tree, c.clock, tick_rate=25, max_time=60, setup_kwargs={"cell": c}).run()
        assert result.status == "FAILURE" and "no bin takes class 'part_3'" in result.message and "no room" in result.message
    finally:
        c.close()


def test_a_real_cell_file_names_several_any_bins_and_bins_for_several_classes(tmp_path):
    text = (REPO / "hal" / "real" / "example_cell.yaml").read_text()
    head, rest = text.split("bins:", 1)
    rest = rest[rest.index("obstacles:"):]
    path = tmp_path / "cell.yaml"
    path.write_text(head + "bins:\n  - {class: any, at: [0.4, 0.42, 0.18]}\n  - {class: any, at: [0.2, 0.42, 0.18]}\n"
                    "  - {name: parts, classes: [nozzle, part_3], at: [0.4, -0.42, 0.18]}\n" + rest)
    config = load_cell_config(path)
    assert config.bins.names() == ["any", "any_2", "parts"]
    assert config.bins.bin_for("nozzle").name == "parts" and [b.name for b in config.bins.taking("vase")] == ["any", "any_2"]
    assert np.allclose(config.bins.bin_for("vase").T_base_drop[:3, 3], [0.4, 0.42, 0.18])
    path.write_text(head + "bins:\n  - {name: a, at: [0.4, 0.42, 0.18]}\n  - {name: a, at: [0.2, 0.42, 0.18]}\n" + rest)
    with pytest.raises(CellFileError, match="more than once"):
        load_cell_config(path)


def test_the_report_counts_exactly_the_runs_that_ended_success_with_the_object_in_a_bin_that_takes_its_class(tmp_path, monkeypatch):
    """The oracle tree over a 10-class set on the packaged tabletop, one attempt per class: the bench's successes are
    the runs whose tree ended SUCCESS with the object in a bin that takes its class, which is the bin MoveToBin chose."""
    import bt_grasp.tree
    from bt_grasp.tools.bench import BenchSettings, read_results, run_bench
    from bt_grasp.tools.bench import attempt as attempt_module

    folder = ten_classes(tmp_path / "ten")
    seen: dict[str, dict] = {}
    statuses: list[str] = []

    class Recording(bt_grasp.tree.Runner):
        def run(self, *args, **kwargs):
            result = super().run(*args, **kwargs)
            statuses.append(result.status)
            return result

    judge = attempt_module.judge

    def recording_judge(cell, target, error):
        truth = cell.ground_truth
        name = next(n for n in truth.object_names() if truth.object_class(n) == target)
        inside = truth.bin_of(name)
        seen[target] = {"status": statuses[-1], "inside": inside.name if inside else None, "chosen": cell.bins.bin_for(target).name,
                        "taking": [b.name for b in cell.bins.taking(target)], "in_bin": truth.in_bin(name)}
        return judge(cell, target, error)

    monkeypatch.setattr(bt_grasp.tree, "Runner", Recording)
    monkeypatch.setattr(attempt_module, "judge", recording_judge)
    classes = tuple(sorted(BOXES) + sorted(CANS))
    settings = BenchSettings((ORACLE,), "tabletop", str(folder), classes, 1, 0)
    report = run_bench(settings, tmp_path / "out", workers=1)  # one worker: this process, where the doubles are
    records = {r["object"]: r for r in read_results(tmp_path / "out" / "results.jsonl")}
    assert set(records) == set(classes) == set(seen)
    expected = {cls for cls, s in seen.items() if s["status"] == "SUCCESS" and s["inside"] in s["taking"]}
    assert {cls for cls, r in records.items() if r["outcome"] == "success"} == expected
    assert report["trees"]["oracle_tabletop"]["successes"] == len(expected) >= 5, {c: (r["outcome"], r["error"], r["message"][:80], seen[c]) for c, r in records.items()}
    for cls in expected:  # where it was counted is where the tree dropped it
        assert seen[cls]["inside"] == seen[cls]["chosen"] and seen[cls]["in_bin"]
    assert Counter(s["chosen"].startswith("auto_") for s in seen.values()) == Counter({False: 6, True: 4})

