"""Hand-eye calibration on rendered frames of a board in the simulated cell: OpenCV finds the board, our Park-Martin solver
and OpenCV's calibrateHandEye recover the camera mount that the simulation uses; ``bt-grasp calibrate record`` and
``solve`` do the same through the command line."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from bt_grasp.calibration import mount_difference, opencv_hand_eye, solve_hand_eye
from bt_grasp.calibration_target import BoardNotFound, BoardSpec, board_image, detect_board
from bt_grasp.geometry import invert, pose, rot_z
from bt_grasp.tools.cli import main
from bt_grasp.tools.cli.common import EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK
from hal.real.cell import mount_from_xyz_rpy
from hal.sim.calibration_board import board_views, place_board, show_joints
from hal.sim.cell import make_sim_cell

#: The board lies face up on the table, turned 0.3 rad, its x along the base's x and its z (into the board) down.
T_BASE_BOARD = pose(rot_z(0.3) @ np.diag([1.0, -1.0, -1.0]), (0.45, 0.05, 0.003))
CHESSBOARD = BoardSpec("chessboard", 9, 6, 0.025)
CHARUCO = BoardSpec("charuco", 9, 6, 0.025, marker=0.018, dictionary="DICT_4X4_50")
#: The bounds of the issue: the mount within 2 mm and 0.2 degrees.
MM, DEG = 0.002, np.radians(0.2)


@pytest.fixture
def board_cell():
    """A simulated cell with nothing on the table but a board; the cell and its true mount T_tool0_cam."""
    made = []

    def make(board: BoardSpec, pixels_per_square: int = 64):
        cell = make_sim_cell("tabletop", classes=[], seed=0)
        made.append(cell)
        place_board(cell.world, board, T_BASE_BOARD, pixels_per_square)
        X = cell.kinematics.T_tool0_tcp @ cell.T_tcp_cam
        assert np.allclose(cell.camera.camera_pose(), cell.arm.tool0_pose() @ X, atol=1e-6)  # the mount the simulation renders from
        return cell, X

    yield make
    for cell in made:
        cell.close()


def test_boards_are_checked_and_round_trip():
    assert BoardSpec.from_json(CHARUCO.to_json()) == CHARUCO and BoardSpec.from_json(CHESSBOARD.to_json()) == CHESSBOARD
    assert CHESSBOARD.inner_corners == (8, 5) and CHESSBOARD.corner_points()[1].tolist() == [0.05, 0.025, 0.0]
    for bad, message in [(dict(kind="chessboard", columns=8, rows=6, square=0.02), "odd number of squares one way"),
                         (dict(kind="charuco", columns=9, rows=6, square=0.02, marker=0.02), "below the square size"),
                         (dict(kind="charuco", columns=9, rows=6, square=0.02, marker=0.01, dictionary="DICT_9X9_1"), "unknown ArUco"),
                         (dict(kind="charuco", columns=12, rows=10, square=0.02, marker=0.01), "more than DICT_4X4_50 holds"),
                         (dict(kind="chessboard", columns=9, rows=6, square=2.0), "from 0.001 to 0.5 m"),
                         (dict(kind="circles", columns=9, rows=6, square=0.02), "kind must be one of")]:
        with pytest.raises(ValueError, match=message):
            BoardSpec(**bad)
    with pytest.raises(ValueError, match="a board is an object"):
        BoardSpec.from_json({"kind": "chessboard", "columns": 9})
    picture = board_image(CHESSBOARD, pixels_per_square=20, margin_squares=0.5)
    assert picture.shape == (6 * 20 + 20, 9 * 20 + 20) and picture[15, 15] == 0 and picture[15, 35] == 255 and picture[5, 5] == 255
    with pytest.raises(BoardNotFound, match="no 8 x 5 grid"):
        detect_board(np.full((480, 640, 3), 128, np.uint8), np.eye(3), CHESSBOARD)


def test_hand_eye_on_rendered_chessboard_frames_recovers_the_simulated_mount_and_agrees_with_opencv(board_cell):
    cell, X = board_cell(CHESSBOARD)
    flanges, seen = [], []
    for q in board_views(cell, T_BASE_BOARD, CHESSBOARD, 12, seed=1):
        show_joints(cell, q)
        frame = cell.camera.capture()
        found = detect_board(frame.rgb, frame.intrinsics.matrix, CHESSBOARD)
        truth = invert(frame.T_base_cam) @ T_BASE_BOARD  # the board frame is the same for every view: the detector's order is fixed
        apart, angle = mount_difference(found.T_cam_target, truth)
        assert apart < 0.0015 and angle < np.radians(0.3) and found.corners == 40 and found.reprojection_px < 0.5
        flanges.append(cell.arm.tool0_pose())
        seen.append(found.T_cam_target)
    flanges, seen = np.array(flanges), np.array(seen)
    ours = solve_hand_eye(flanges, seen)
    assert ours.poses == 12 and ours.position_residual < 0.001 and ours.rotation_residual < np.radians(0.2)
    park, daniilidis = opencv_hand_eye(flanges, seen, "park"), opencv_hand_eye(flanges, seen, "daniilidis")
    for T in (ours.T_tool0_cam, park, daniilidis):
        apart, angle = mount_difference(T, X)
        assert apart < MM and angle < DEG, (apart, np.degrees(angle))
    apart, angle = mount_difference(ours.T_tool0_cam, park)  # the same method: the same answer
    assert apart < 1e-5 and angle < 1e-6
    apart, angle = mount_difference(ours.T_tool0_cam, daniilidis)  # another method: close
    assert apart < 0.001 and angle < np.radians(0.1)
    with pytest.raises(ValueError, match="unknown hand-eye method"):
        opencv_hand_eye(flanges, seen, "guess")


def test_calibrate_record_finds_a_charuco_board_in_each_frame_and_solve_recovers_the_mount(board_cell, tmp_path, monkeypatch, capsys):
    cell, X = board_cell(CHARUCO)
    views = list(board_views(cell, T_BASE_BOARD, CHARUCO, 10, seed=2))
    away = views[0] + np.array([1.2, 0, 0, 0, 0, 0])  # the base turned: the camera looks past the board
    moves = [views[0], away] + views[1:]
    teaching = []
    cell.arm.free_drive = teaching.append  # teach mode, as the real arm's

    def by_hand(prompt):  # the person moves the arm while it is in teach mode
        assert teaching[-1] is True
        show_joints(cell, moves.pop(0))
        return ""

    monkeypatch.setattr("builtins.input", by_hand)
    monkeypatch.setattr("bt_grasp.tools.cli.calibrate.open_real_cell", lambda path: cell)
    (tmp_path / "cell.yaml").write_text("the cell is opened by the test\n")
    out = tmp_path / "calib"
    code = main(["calibrate", "record", "--cell", str(tmp_path / "cell.yaml"), "--out", str(out), "--poses", "10", "--board", "charuco",
                 "--squares", "9x6", "--square", "0.025", "--marker", "0.018"])
    err = capsys.readouterr().err
    assert code == EXIT_OK, err
    assert teaching == [True, False] and not moves
    assert err.count("not recorded:") == 1 and "ChArUco corners (0 of 27 markers" in err and err.count("recorded pose_") == 10
    recording = json.loads((out / "recording.json").read_text())
    assert recording["board"] == CHARUCO.to_json() and len(recording["poses"]) == 10 and (out / "pose_09.png").is_file()
    for p in recording["poses"]:  # the board's pose in each image, in the board frame the simulation placed
        apart, angle = mount_difference(np.array(p["T_cam_target"]), invert(np.array(p["T_base_tool0"]) @ X) @ T_BASE_BOARD)
        assert apart < 0.002 and angle < np.radians(0.4) and p["corners"] >= 30

    assert main(["calibrate", "solve", str(out)]) == EXIT_OK
    text = capsys.readouterr().out
    assert "10 poses (0 without a target pose left out), the target's poses found by record (charuco 9 x 6 squares of 25 mm" in text
    numbers = [np.array(yaml.safe_load(line.split(":", 1)[1])) for line in text.splitlines() if line.strip().startswith(("xyz", "rpy"))]
    apart, angle = mount_difference(mount_from_xyz_rpy(*numbers), X)
    assert apart < MM and angle < DEG, (apart, np.degrees(angle))


def test_too_few_frames_with_the_board_is_a_clear_failure(tmp_path, monkeypatch, capsys):
    cell = make_sim_cell("tabletop", classes=[], seed=0)  # no board in the cell
    cell.arm.free_drive = lambda on: None
    answers = ["", "", "q"]
    monkeypatch.setattr("builtins.input", lambda prompt: answers.pop(0))
    monkeypatch.setattr("bt_grasp.tools.cli.calibrate.open_real_cell", lambda path: cell)
    (tmp_path / "cell.yaml").write_text("the cell is opened by the test\n")
    code = main(["calibrate", "record", "--cell", str(tmp_path / "cell.yaml"), "--out", str(tmp_path / "calib"), "--board", "chessboard",
                 "--squares", "9x6", "--square", "0.025"])
    err = capsys.readouterr().err
    assert code == EXIT_FAILED
    assert err.count("not recorded: no 8 x 5 grid of chessboard corners") == 2
    assert "bt-grasp: 0 poses recorded (2 frames without the board skipped); the mount needs at least 3" in err
    assert json.loads((tmp_path / "calib" / "recording.json").read_text())["poses"] == []
    assert main(["calibrate", "solve", str(tmp_path / "calib")]) == EXIT_BAD_INPUT
    assert "holds no board poses (it was recorded without --board): give them with --targets" in capsys.readouterr().err


@pytest.mark.parametrize("options, message", [
    (["--board", "charuco", "--squares", "9x6", "--square", "0.025"], "--board charuco needs --marker"),
    (["--squares", "9x6"], "--squares describe the board for --board"),
    (["--board", "chessboard", "--squares", "8x6", "--square", "0.025"], "odd number of squares one way and an even number the other"),
    (["--board", "chessboard", "--squares", "9x6", "--square", "0.025", "--marker", "0.01"], "--marker and --dictionary describe a ChArUco"),
    (["--board", "charuco", "--squares", "9x6", "--square", "0.025", "--marker", "0.03"], "below the square size"),
    (["--board", "charuco", "--squares", "9x6", "--square", "0.025", "--marker", "0.02", "--dictionary", "DICT_4X4"], "unknown ArUco"),
    (["--board", "chessboard", "--squares", "9by6", "--square", "0.025"], "must be COLUMNSxROWS"),
])
def test_board_options_that_make_no_board_are_refused_before_the_cell_opens(options, message, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr("bt_grasp.tools.cli.calibrate.open_real_cell", lambda path: pytest.fail("the cell was opened"))
    code = main(["calibrate", "record", "--cell", str(tmp_path / "none.yaml"), "--out", str(tmp_path / "calib"), *options])
    assert code == EXIT_BAD_INPUT
    assert message in capsys.readouterr().err


def test_calibrate_board_writes_a_printable_board_that_the_detector_finds(tmp_path, capsys):
    from PIL import Image

    out = tmp_path / "board.png"
    assert main(["calibrate", "board", "--board", "charuco", "--squares", "9x6", "--square", "0.025", "--marker", "0.018", "--out", str(out),
                 "--dpi", "150"]) == EXIT_OK
    assert "print it at 150 dpi without scaling (squares of 25.06 mm)" in capsys.readouterr().out
    with Image.open(out) as picture:
        assert picture.size == (9 * 148 + 2 * 74, 6 * 148 + 2 * 74)  # 148 dots a square (OpenCV draws it at twice that), a margin of half a square
        assert round(picture.info["dpi"][0]) == 150
        grey = np.array(picture)
    f = 1000.0
    found = detect_board(grey, np.array([[f, 0, grey.shape[1] / 2], [0, f, grey.shape[0] / 2], [0, 0, 1]]), CHARUCO)
    assert found.corners == 40 and found.reprojection_px < 0.1 and abs(found.T_cam_target[2, 2] - 1.0) < 1e-6  # seen face on
    assert main(["calibrate", "board", "--board", "chessboard", "--squares", "9x6", "--square", "0.025", "--out", str(tmp_path / "b.jpg")]) == 2
    assert "the picture is a PNG" in capsys.readouterr().err
