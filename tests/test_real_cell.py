"""The real cell: its file, and a tree run through `bt-grasp run --cell` on the real backends.

The backends talk to stand-ins of the devices: the UR5 backend to the
recording seam over ur_rtde's interfaces (test_ur5.py), the 2F-140 backend over
TCP to the loopback URCap server (test_robotiq.py), the D435 backend to
librealsense's software device (test_realsense.py).  Device faults come back
as the failure codes the scenario trees already handle.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import py_trees
import pytest
import yaml

from bt_grasp.calibration import solve_hand_eye
from bt_grasp.tools.cli import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, main
from bt_grasp.motion import MotionLimits
from bt_grasp.clock import WallClock
from bt_grasp.geometry import axis_angle, invert, pose, random_rotations, rot_x, rot_z, rotation_angle
from hal.real.cell import CellFileError, assemble_cell, envelope_for, load_cell_config, mount_from_xyz_rpy
from hal.interfaces import DeviceFault
from hal.real.robotiq import Robotiq2F140, URCapConnection
from tests.conftest import REPO
from tests.test_robotiq import FakeURCap

EXAMPLE = REPO / "hal" / "real" / "example_cell.yaml"


def test_the_example_cell_file_loads():
    config = load_cell_config(EXAMPLE)
    assert config.arm.host == "192.168.1.10" and config.camera.settings.serial == "000000000000"
    assert config.speed_scaling == 0.25 and config.bins.names() == ["any"] and config.obstacles[0].name == "table"
    assert np.allclose(config.camera.T_tool0_cam[:3, :3].T @ config.camera.T_tool0_cam[:3, :3], np.eye(3))


@pytest.mark.parametrize("change, message", [
    (("backend: ur_rtde", "backend: urscript"), "cell.yaml:7:12: arm.backend: unknown arm backend 'urscript' (known: ur_rtde)"),
    (("  host: 192.168.1.10 ", "  hots: 192.168.1.10 "), "unknown key 'hots'"),
    (("speed_scaling: 0.25", "speed_scaling: 1.5"), "speed_scaling: must be in (0, 1], got 1.5"),
    (("    hole_filling: {mode: 1}", "    median: {size: 3}"), "unknown depth filter 'median'"),
    (("  lo: [-0.2, -0.7, 0.02]", "  lo: [1.2, -0.7, 0.02]"), "workspace: lo [1.2, -0.7, 0.02] must be below hi"),
    (("home: [3.1416, -1.5708, 1.5708,", "home: [3.1416, -1.5708, 4.0,"), "home: joint 2 at 4.0 rad is outside the UR5's limits"),
    (("    mass: 1.15 ", "    mass: 7.0 "), "arm.payload.mass: must be between 0 and the UR5's 5.0 kg, got 7.0"),
])
def test_malformed_cell_files_get_located_errors(tmp_path, change, message):
    text = EXAMPLE.read_text()
    assert change[0] in text
    path = tmp_path / "cell.yaml"
    path.write_text(text.replace(change[0], change[1], 1))
    with pytest.raises(CellFileError) as info:
        load_cell_config(path)
    assert message in str(info.value)


def test_run_refuses_a_cell_it_cannot_reach_and_mixed_options(tmp_path, capsys):
    path = tmp_path / "cell.yaml"
    path.write_text(EXAMPLE.read_text().replace("192.168.1.10", "127.0.0.1"))  # nothing listens there
    tree = str(REPO / "trees" / "pick_tabletop.yaml")
    assert main(["run", tree, "--cell", str(path), "--yes"]) == EXIT_BAD_INPUT
    assert "cannot connect to the UR controller at 127.0.0.1" in capsys.readouterr().err
    assert main(["run", tree, "--cell", str(path), "--scene", "tabletop"]) == EXIT_BAD_INPUT
    assert main(["run", tree, "--yes"]) == EXIT_BAD_INPUT


TREE = """\
name: move_look_grip
root:
  sequence: task
  children:
    - {behaviour: MoveToJoints, name: to_observe, params: {pose: observe}}
    - {behaviour: Observe, name: look}
    - {behaviour: Grip, name: open, params: {action: open}}
    - {behaviour: Grip, name: close, params: {action: close}}
"""


class Feeder:
    """Feeds the software D435 at about 30 FPS while a tree runs."""

    def __init__(self, device, depth, rgb):
        self.device, self.depth, self.rgb = device, depth, rgb
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self):
        while not self.stop.wait(1 / 30):
            self.device.feed(self.depth, self.rgb)


@pytest.fixture
def stand_ins(monkeypatch):
    """Make `connect_cell` open the three real backends on their stand-ins; yields a function that installs them."""
    from tests import test_realsense as trs
    from tests import test_ur5 as tur

    servers, devices, feeders = [], [], []

    def install(protective_stop_after=None, gripper_mode="normal", frames=True, stdin_tty=False, scene=None):
        """``scene``: (depth in metres, rgb, (fx, fy, cx, cy)) the camera sees instead of the box on a wall."""
        config = load_cell_config(EXAMPLE)
        controller = tur.FakeController(config.home, protective_stop_after=protective_stop_after)
        server = FakeURCap(object_at=150, mode=gripper_mode, drop_after=8)  # after activation and the first reading
        if scene is None:
            device, depth, rgb = trs.SoftwareD435(), trs.depth_scene(), trs.colour_scene()
        else:
            depth, rgb, k = scene
            device = trs.SoftwareD435((depth.shape[1], depth.shape[0]), k, k, 0.0)
        servers.append(server)
        devices.append(device)
        made = {"controller": controller}

        def connect(config, speed, target=None):  # connect_cell's target: a twin's only
            arm, log = tur.make_arm(controller)
            arm.envelope = envelope_for(config)
            gripper = Robotiq2F140(URCapConnection("127.0.0.1", server.port, timeout=0.2), calibration=config.gripper.calibration)
            gripper.activate()
            clock = WallClock()
            camera = trs.RealSenseD435(device.syncer, arm, config.camera.T_tool0_cam, clock, timeout=0.3)
            made.update(log=log, cell=assemble_cell(config, arm, gripper, camera, clock,
                                                      MotionLimits(speed_scaling=config.speed_scaling if speed is None else speed)))
            return made["cell"]

        monkeypatch.setattr("hal.real.cell.connect_cell", connect)
        monkeypatch.setattr("sys.stdin.isatty", lambda: stdin_tty, raising=False)
        if frames:
            feeder = Feeder(device, depth, rgb)
            feeders.append(feeder)
            feeder.thread.start()
        return made

    yield install
    for feeder in feeders:
        feeder.stop.set()
        feeder.thread.join()
    for device in devices:
        device.close()
    for server in servers:
        server.close()


@pytest.fixture
def real_cell(stand_ins, tmp_path):
    """`bt-grasp run --cell` of a small tree on the stand-ins: returns the exit code, what was made, and the run log."""

    def run(args=("--yes",), **faults):
        made = stand_ins(**faults)
        tree, log = tmp_path / "tree.yaml", tmp_path / "run.jsonl"
        tree.write_text(TREE)
        code = main(["run", str(tree), "--cell", str(EXAMPLE), "--log", str(log), *args])
        return code, made, log.read_text() if log.exists() else ""

    return run


def _servo_targets(made):
    return np.array([args[0] for name, args in made["log"] if name == "servoJ"])


def test_a_tree_runs_on_the_real_backends_at_reduced_speed(real_cell):
    code, made, log = real_cell()
    assert code == EXIT_OK, log[-2000:]
    streamed = _servo_targets(made)
    config = made["cell"].config
    assert np.allclose(streamed[-1], config.observe, atol=1e-9)
    peak = np.abs(np.diff(streamed, axis=0)).max() / 0.008
    assert peak <= np.pi * 0.25 * 1.001  # 25% of the UR5's joint speed
    assert '"result":{"status":"SUCCESS"' in log


def test_without_confirmation_nothing_moves(real_cell, capsys):
    code, made, _ = real_cell(args=())
    assert code == EXIT_BAD_INPUT and "not confirmed: nothing moved" in capsys.readouterr().err
    assert len(_servo_targets(made)) == 0


@pytest.mark.parametrize("fault, code", [
    ({"protective_stop_after": 30}, "protective_stop"),
    ({"gripper_mode": "drop"}, "gripper_fault"),
    ({"frames": False}, "camera_fault"),
])
def test_device_faults_become_the_trees_failure_codes(real_cell, fault, code):
    exit_code, made, log = real_cell(**fault)
    assert exit_code == EXIT_FAILED
    assert f'"status":"FAILURE","error":"{code}"' in log, log[-2000:]


def test_calibration_is_recorded_by_hand_and_solved_back_to_the_mount(stand_ins, tmp_path, monkeypatch, capsys):
    made = stand_ins()
    controller = made["controller"]
    rng = np.random.default_rng(4)
    home = controller.q.copy()

    def by_hand(prompt):  # the person moves the arm while it is in teach mode
        assert controller.teaching
        controller.q = home + rng.uniform(-0.35, 0.35, 6)
        return ""

    monkeypatch.setattr("builtins.input", by_hand)
    out = tmp_path / "calib"
    assert main(["calibrate", "record", "--cell", str(EXAMPLE), "--out", str(out), "--poses", "8"]) == EXIT_OK
    assert not controller.teaching
    recording = json.loads((out / "recording.json").read_text())
    assert len(recording["poses"]) == 8 and (out / "pose_00.png").is_file() and recording["intrinsics"]["width"] == 128
    # the target's pose in each image, as a board detector would estimate it, seen through a mount 1 cm and 2 degrees off the file's
    X = load_cell_config(EXAMPLE).camera.T_tool0_cam @ pose(rot_x(np.radians(2.0)), (0.01, 0.0, 0.0))
    T_base_target = pose(rot_z(0.4), (0.5, 0.3, 0.0))
    targets = {p["image"]: (invert(np.array(p["T_base_tool0"]) @ X) @ T_base_target).tolist() for p in recording["poses"]}
    (tmp_path / "targets.json").write_text(json.dumps(targets))
    capsys.readouterr()
    assert main(["calibrate", "solve", str(out), "--targets", str(tmp_path / "targets.json")]) == EXIT_OK
    text = capsys.readouterr().out
    numbers = [np.array(yaml.safe_load(line.split(":", 1)[1])) for line in text.splitlines() if line.strip().startswith(("xyz", "rpy"))]
    assert np.allclose(mount_from_xyz_rpy(*numbers), X, atol=2e-5)  # printed to 5 decimals
    assert "0.0 mm" in text


def test_hand_eye_recovers_the_mount_from_noisy_poses_and_refuses_too_few_rotations():
    rng = np.random.default_rng(0)
    X, T_base_target = pose(rot_z(np.pi / 2) @ rot_x(-0.2), (0.0, 0.1, -0.03)), pose(rot_z(0.3), (0.5, 0.1, 0.0))
    flanges = np.array([pose(random_rotations(1, rng)[0], (0.4, 0.0, 0.5) + rng.uniform(-0.2, 0.2, 3)) for _ in range(12)])
    seen = np.array([invert(T @ X) @ T_base_target for T in flanges])
    noisy = np.array([pose(axis_angle(rng.normal(size=3), np.radians(0.1)) @ S[:3, :3], S[:3, 3] + rng.normal(0, 0.0005, 3)) for S in seen])
    result = solve_hand_eye(flanges, noisy)
    assert np.abs(result.T_tool0_cam[:3, 3] - X[:3, 3]).max() < 0.002
    assert np.degrees(rotation_angle(result.T_tool0_cam[:3, :3], X[:3, :3])) < 0.3
    assert 0.0 < result.position_residual < 0.003 and result.poses == 12
    about_z = np.array([pose(rot_z(a), (0.4, 0.0, 0.5)) for a in (0.0, 0.5, 1.0, 1.5)])
    with pytest.raises(ValueError, match="at least two different axes"):
        solve_hand_eye(about_z, np.array([invert(T @ X) @ T_base_target for T in about_z]))
    with pytest.raises(ValueError, match="at least 3"):
        solve_hand_eye(flanges[:2], seen[:2])


def test_closing_the_cell_closes_every_device_even_when_one_fails(stand_ins):
    made = stand_ins()
    from hal.real.cell import connect_cell  # the stand-ins' connect

    config = load_cell_config(EXAMPLE)
    cell = connect_cell(config, 0.25)
    controller = made["controller"]
    controller.stopScript = lambda: (_ for _ in ()).throw(RuntimeError("the controller is gone"))
    with pytest.raises(DeviceFault, match="arm: could not be closed cleanly .*the controller is gone"):
        cell.close()
    assert cell.gripper.connection._sock is None  # the URCap session closed all the same


def _real_cell_on_stand_ins(stand_ins):
    """The real cell (hal.real.cell.RealCell) of the example file, its devices on their stand-ins."""
    import hal.real.cell as real

    made = stand_ins()
    return real.connect_cell(load_cell_config(EXAMPLE), None), made


def _box_mask(frame):
    """The box face of the stand-in camera's scene (0.6 m away, against a wall at 1 m), in the aligned frame."""
    mask = (frame.depth > 0) & (frame.depth < 0.8)
    assert mask.sum() > 50
    return mask


SHIPPED_TREES = sorted(p for p in (REPO / "trees").rglob("*.yaml") if "subtrees" not in p.parts and p.name != "example.yaml")


@pytest.mark.parametrize("tree_file", SHIPPED_TREES, ids=lambda p: p.relative_to(REPO / "trees").as_posix())
def test_every_shipped_trees_behaviours_set_up_and_update_on_the_real_cell(stand_ins, tmp_path, tree_file):
    """Every leaf of every shipped tree goes through setup and a first update against the real cell class on its
    stand-ins, with its inputs on the blackboard: none touches what only the simulator has (it would raise, and be an
    ``exception``); the oracle, which reads the simulator's ground truth by nature, refuses the real cell at setup, saying so."""
    from behaviours import default_registry
    from bt_grasp.grasping import GraspSet, PlannedGrasp
    from bt_grasp.perception import estimate_normals, frame_cloud
    from bt_grasp.tree import Blackboard, load_tree
    from bt_grasp.tree.errors import ErrorCode
    from bt_grasp.tree.work import InlineWork

    registry = default_registry()
    params = {"decisions": str(tmp_path / "decisions")} if "decisions" in tree_file.read_text() else {}
    tree = load_tree(tree_file, registry, params=params, blackboard={"target": "vase"})
    cell, _ = _real_cell_on_stand_ins(stand_ins)
    try:
        frame = cell.camera.capture()
        mask = _box_mask(frame)
        cloud = frame_cloud(frame, mask)
        q = cell.arm.joint_positions()
        T_tcp = cell.kinematics.fk(q)
        T_grasp = T_tcp.copy()
        T_grasp[:3, 3] += T_tcp[:3, 2] * 0.05
        values = {"target": "vase", "frame": frame, "target_mask": mask, "detections": [], "object_cloud": cloud,
                  "object_normals": estimate_normals(cloud, frame.T_base_cam[:3, 3]), "workspace_cloud": frame_cloud(frame, stride=2),
                  "grasps": GraspSet.of(T_grasp[None], [0.05]), "grasp": PlannedGrasp(T_grasp, 0.05, q, q, 0.05, 0.07)}
        blackboard = Blackboard()
        leaves = [node for node in tree.objects if not node.children]
        for leaf in leaves:
            for port in (*type(leaf).reads, *type(leaf).writes):
                if port.default in values and port.name in getattr(leaf, "_keys", {}):
                    blackboard.set(leaf.key(port.name), values[port.default])
        kwargs = {"blackboard": blackboard, "clock": cell.clock, "seed": 0, "work": InlineWork(), "cell": cell}
        for leaf in leaves:
            if type(leaf).__name__ == "GenerateGrasps" and leaf.param["planner"] == "oracle":
                with pytest.raises(ValueError, match="needs the simulated cell"):
                    leaf.setup(**kwargs)
                continue
            leaf.setup(**kwargs)
            list(leaf.tick())  # initialise and a first update
            assert leaf.failure is None or leaf.failure.code is not ErrorCode.EXCEPTION, f"{leaf.path}: {leaf.failure.message}"
            leaf.stop(py_trees.common.Status.INVALID)  # a motion it started is stopped before the next leaf
            deadline = time.monotonic() + 2.0
            while cell.arm.status().value == "moving" and time.monotonic() < deadline:
                time.sleep(0.01)
    finally:
        cell.close()


def test_realign_runs_on_the_real_backends(stand_ins, tmp_path):
    """Realign on the real cell: the view over the target from the cell's observation view and calibrated mount, planned
    off the tick and streamed to the UR5 backend."""
    from behaviours import default_registry
    from bt_grasp.tree import Runner
    from bt_grasp.tree.loader import load_tree

    cell, made = _real_cell_on_stand_ins(stand_ins)
    try:
        frame = cell.camera.capture()
        tree_file = tmp_path / "realign.yaml"
        tree_file.write_text("name: realign\nroot:\n  behaviour: Realign\n")
        tree = load_tree(tree_file, default_registry(), blackboard={"frame": frame, "target_mask": _box_mask(frame)})
        result = Runner(tree, cell.clock, tick_rate=25.0, max_time=30.0, setup_kwargs={"cell": cell}).run()
        assert result.succeeded, result.message
        streamed = _servo_targets(made)
        assert len(streamed) > 10 and np.allclose(streamed[-1], cell.arm.joint_positions(), atol=5e-3)
        assert not np.allclose(streamed[-1], load_cell_config(EXAMPLE).observe, atol=1e-3)  # it moved to another view
    finally:
        cell.close()


def test_the_planar_pick_realigns_on_the_real_backends(stand_ins, tmp_path):
    """`bt-grasp run trees/pick_tabletop.yaml --cell ...` on the three real backends, the camera's stand-in showing what
    the simulated wrist camera sees with the target pushed to the edge of the view: the tree detects it, finds it outside
    GG-CNN's window, and realigns (a view planned from the real cell's observation view and mount, streamed to the UR5)."""
    from hal.sim.cell import make_sim_cell

    sim = make_sim_cell("tabletop", target="nozzle", seed=3)
    try:
        assert sim.move_object(None, 0.0, 0.29) == (sim.world.objects[0].name, "")
        frame = sim.camera.capture()
    finally:
        sim.close()
    i = frame.intrinsics
    made = stand_ins(scene=(frame.depth, frame.rgb, (i.fx, i.fy, i.cx, i.cy)))
    log = tmp_path / "run.jsonl"
    code = main(["run", str(REPO / "trees" / "pick_tabletop.yaml"), "--cell", str(EXAMPLE), "--yes", "--target", "nozzle",
                 "--param", f"decisions={tmp_path}", "--max-time", "20", "--log", str(log), "--quiet"])
    assert code in (EXIT_OK, EXIT_FAILED)
    changes = [c for line in log.read_text().splitlines() for c in json.loads(line).get("status", []) if json.loads(line)["event"] == "tick"]
    realigned = [c for c in changes if c[0].endswith("/realign/Realign")]
    assert any(status == "SUCCESS" for _, status, _ in realigned), realigned
    assert len(_servo_targets(made)) > 10
