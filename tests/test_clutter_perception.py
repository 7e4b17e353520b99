"""Perception in contact: touching objects come out as separate detections, and the collision checks keep a neighbour
that touches the target in the cloud, so that a grasp whose fingers would pass through it is rejected.

The scenes are the tabletop's, with one object pushed against another in the simulator (ground truth, test-only), then
left to settle; the contact is checked with pybullet's contact points before anything is asserted.
"""

from __future__ import annotations

import json

import numpy as np
import pybullet as p
import pytest

from bt_grasp.geometry import pose
from bt_grasp.grasping import GraspSet
from bt_grasp.grasping.planar import MIN_TCP_HEIGHT
from tests.conftest import REPO


def _touching(classes: list[str], seed: int):
    """A tabletop cell with the given classes, the second object pushed until it touches the first, settled; the cell,
    the two objects' names and the frame seen from the observation pose."""
    from hal.sim.cell import make_sim_cell

    cell = make_sim_cell("tabletop", classes=classes, seed=seed)
    world, truth = cell.world, cell.ground_truth
    a, b = truth.object_names()[:2]
    A, B = truth.body_of(a), truth.body_of(b)
    for _ in range(30):  # move b straight towards a's nearest point until they meet
        nearest = min(p.getClosestPoints(A, B, 1.0, physicsClientId=world.client), key=lambda c: c[8])
        if nearest[8] < 0.001:
            break
        towards = np.subtract(nearest[5], nearest[6])[:2]
        world.shift_object(b, *(towards / np.linalg.norm(towards) * (nearest[8] + 0.001)))
    world.settle(0.5)
    assert p.getContactPoints(A, B, physicsClientId=world.client), f"{a} and {b} do not touch"
    return cell, a, b, cell.camera.capture()


def _best_iou(detections, cls: str, truth: np.ndarray) -> float:
    return max([np.count_nonzero(d.mask & truth) / np.count_nonzero(d.mask | truth) for d in detections if d.cls == cls] or [0.0])


@pytest.fixture(scope="module")
def detector():
    from bt_grasp.detection import SegmentationDetector

    return SegmentationDetector(REPO / "weights" / "detector.pt")


@pytest.mark.parametrize("classes, seed", [(["vase", "gear_box"], 4), (["nozzle", "part_1"], 7), (["bar_clamp", "bar_clamp"], 6)])
def test_touching_objects_come_out_as_separate_detections(detector, classes, seed):
    """Two touching objects, of different classes (the default detector) or of one (one resting against the other: a step
    in depth between them; the detector cutting along depth steps), give two detections of their classes, each mask
    covering its own object (IoU at least 0.6), not both; without the cut two of one class make one region."""
    from bt_grasp.detection import SegmentationDetector
    from bt_grasp.detection.detector import SPLIT_JUMP

    cell, a, b, frame = _touching(classes, seed)
    try:
        seg = cell.ground_truth.segmentation(frame.index)
        same = classes[0] == classes[1]
        cutting = SegmentationDetector(REPO / "weights" / "detector.pt", split_jump=SPLIT_JUMP) if same else detector
        found = cutting.detect(frame.rgb, frame.depth)
        for index, (name, cls) in enumerate(zip((a, b), classes)):
            assert _best_iou(found, cls, seg == index) >= 0.6, f"{name}: {[(d.cls, int(d.mask.sum())) for d in found]}"
        if same:
            merged = detector.detect(frame.rgb, frame.depth)
            assert max(_best_iou(merged, classes[0], seg == i) for i in (0, 1)) < 0.6
    finally:
        cell.close()


def _grasps_beside(cell, target: str, neighbour: str) -> GraspSet:
    """Two top-down grasps on the target's centre as wide as it: the first closing towards the neighbour (a finger comes
    down on it), the second across (both fingers clear of it)."""
    truth, client = cell.ground_truth, cell.world.client
    centre, other = truth.object_pose(target)[:3, 3], truth.object_pose(neighbour)[:3, 3]
    lo, hi = (np.asarray(v) for v in p.getAABB(truth.body_of(target), physicsClientId=client))
    towards = (other - centre)[:2] / np.linalg.norm((other - centre)[:2])
    poses = []
    for closing in (towards, np.array([-towards[1], towards[0]])):
        x, z = np.array([*closing, 0.0]), np.array([0.0, 0.0, -1.0])  # the grasp frame: x closing, z the approach (down)
        R = np.column_stack([x, np.cross(z, x), z])
        poses.append(pose(R, (centre[0], centre[1], max(MIN_TCP_HEIGHT, hi[2] - 0.03))))
    width = float(np.max(hi[:2] - lo[:2]))
    return GraspSet.of(np.stack(poses), np.array([width, width]))


@pytest.mark.parametrize("tree", [
    "root:\n  behaviour: FilterCollisions\n",
    "root:\n  sequence: check\n  children:\n    - behaviour: WorkspaceCloud\n    - behaviour: CloudCollisions\n",
], ids=["planar", "6dof"])
def test_a_grasp_through_a_touching_neighbour_is_rejected_and_one_clear_of_it_kept(load, tree):
    """The planar (FilterCollisions, on the frame's cloud) and the 6-DoF check (WorkspaceCloud, CloudCollisions): the
    neighbour touching the target stays in the cloud, so the grasp with a finger coming down on it is dropped and the
    one across it kept."""
    from bt_grasp.tree import Runner

    cell, target, neighbour, frame = _touching(["gear_box", "vase"], 4)  # the vase, 12 cm tall, against the 4.5 cm gear box
    try:
        grasps = _grasps_beside(cell, target, neighbour)
        runner = Runner(load(tree, blackboard={"frame": frame, "grasps": grasps}), setup_kwargs={"cell": object()})
        assert runner.run().succeeded
        kept = runner.blackboard.get("/grasps")
        assert len(kept) == 1 and np.allclose(kept.poses[0], grasps.poses[1])
        assert kept.rejections[-1].count == 1 and kept.rejections[-1].stage == "collision"
    finally:
        cell.close()


def test_a_pile_data_set_and_the_detectors_ap_per_occlusion_level(tmp_path, capsys):
    """``dataset detection --placement pile`` renders the packaged pile with each object's occlusion; ``train detector
    --evaluate`` prints the shipped weights' AP overall and per occlusion level on it, and a training's card shows them;
    a placement the scene does not have, and weights that are not there, are one line and exit code 2."""
    from bt_grasp.tools.cli import main

    data = tmp_path / "pile"
    assert main(["dataset", "detection", "--placement", "pile", "--images", "2", "--seed", "3", "--out", str(data)]) == 0
    coco = json.loads((data / "annotations.json").read_text())
    assert json.loads((data / "meta.json").read_text())["placement"] == "pile"
    assert {a["image_id"] for a in coco["annotations"]} == {0, 1} and all("occlusion" in a for a in coco["annotations"])
    capsys.readouterr()
    assert main(["train", "detector", "--evaluate", str(REPO / "weights" / "detector.pt"), "--data", str(data)]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["images"] == 2 and list(figures["by_occlusion"]) == ["0-25%", "25-50%", "50-75%", ">75%"]
    assert sum(v["objects"] for v in figures["by_occlusion"].values()) == len(coco["annotations"])
    weights = tmp_path / "detector.pt"
    assert main(["train", "detector", "--data", str(data), "--out", str(weights), "--epochs", "1", "--width", "4"]) == 0
    assert "| occlusion | objects | mAP@0.5 | mAP@0.5:0.95 |" in (tmp_path / "detector.pt.md").read_text()
    capsys.readouterr()
    assert main(["dataset", "detection", "--scene", "pile", "--placement", "spread", "--images", "1", "--out", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "scene 'pile' lays its objects out as 'pile'" in err
    assert main(["train", "detector", "--evaluate", str(tmp_path / "none.pt"), "--data", str(data)]) == 2
    assert "--evaluate" in capsys.readouterr().err
