"""``bt-grasp calibrate``: hand-eye calibration of the wrist camera on the real cell (``board`` to print, ``record``, then ``solve``)."""

from __future__ import annotations

import argparse
import json
import re
import sys
from typing import Any

from bt_grasp.tools.cli.common import (EXIT_FAILED, EXIT_OK, BadInput, input_file, input_folder, number, open_real_cell, output_file,
                                       output_folder)

#: Fewest poses that determine the mount (more, spread wider, give a better one: 10 to 20).
MIN_POSES = 3


def squares(text: str) -> tuple[int, int]:
    """An argparse ``type=`` for ``COLUMNSxROWS`` (``9x6``): the board's squares along its x and y."""
    found = re.fullmatch(r"\s*(\d{1,3})\s*[xX]\s*(\d{1,3})\s*", text)
    if not found:
        raise argparse.ArgumentTypeError(f"must be COLUMNSxROWS, the board's squares (not inner corners) such as 9x6, got {text!r}")
    return int(found[1]), int(found[2])


def board_arguments(g: Any) -> None:
    """The options that describe a board (``--board`` and its size)."""
    from bt_grasp.calibration_target import BOARD_KINDS

    g.add_argument("--board", choices=BOARD_KINDS, help="the kind of board")
    g.add_argument("--squares", type=squares, metavar="COLSxROWS", help="its squares along its x and y, e.g. 9x6 (a chessboard: one "
                                                                          "odd, one even)")
    g.add_argument("--square", type=number(float, above=0), metavar="METRES", help="the side of a square as printed, metres (measure it)")
    g.add_argument("--marker", type=number(float, above=0), metavar="METRES", help="ChArUco: the side of a marker, metres")
    g.add_argument("--dictionary", metavar="NAME", help="ChArUco: the markers' ArUco dictionary (default DICT_4X4_50)")


def add_parser(sub: Any) -> None:
    p = sub.add_parser("calibrate", help="hand-eye calibration of the wrist camera on the real cell (docs/hardware.md)")
    steps = p.add_subparsers(dest="step", required=True, metavar="STEP")
    q = steps.add_parser("board", help="write a picture of a board to print (the board that record's options describe)")
    board_arguments(q)
    q.add_argument("--out", required=True, metavar="FILE", help="the PNG to write")
    q.add_argument("--dpi", type=number(int, min=72, max=2400), default=300, help="the printer's dots per inch (default 300)")
    q.set_defaults(func=cmd_calibrate_board)
    q = steps.add_parser("record", help="record flange poses and images of a fixed board, the arm moved by hand (teach mode), and find "
                                        "the board in each image")
    q.add_argument("--cell", required=True, metavar="FILE", help="the cell file")
    q.add_argument("--out", required=True, help="folder for recording.json and the images")
    q.add_argument("--poses", type=number(int, min=MIN_POSES, max=1000), default=15,
                   help=f"how many poses to record (default 15; at least {MIN_POSES}); with --board, poses where the board is found")
    board_arguments(q.add_argument_group("the board, found in each image with OpenCV (leave --board out to find it yourself and "
                                         "solve with --targets)"))
    q.set_defaults(func=cmd_calibrate_record)
    q = steps.add_parser("solve", help="the mount T_tool0_cam from a recording")
    q.add_argument("recording", help="the folder of `calibrate record`")
    q.add_argument("--targets", help="JSON: image file name -> T_cam_target as a 4x4 list, the board's pose in each image (default: "
                                     "the poses that record found with --board)")
    q.set_defaults(func=cmd_calibrate_solve)


def board_option(args: argparse.Namespace) -> Any:
    """The :class:`~bt_grasp.calibration_target.BoardSpec` of record's board options, or None without ``--board``.

    Raises:
        BadInput: options missing, left over or nonsensical.
    """
    from bt_grasp.calibration_target import BoardSpec

    given = [f"--{name}" for name in ("squares", "square", "marker", "dictionary") if getattr(args, name) is not None]
    if args.board is None:
        if given:
            raise BadInput(f"{', '.join(given)} describe the board for --board: give --board chessboard or --board charuco too")
        return None
    missing = [f"--{name}" for name in ("squares", "square") + (("marker",) if args.board == "charuco" else ()) if getattr(args, name) is None]
    if missing:
        raise BadInput(f"--board {args.board} needs {' and '.join(missing)}")
    extra = {"marker": args.marker} if args.board == "charuco" else {}
    if args.dictionary is not None:
        extra["dictionary"] = args.dictionary
    if args.board == "chessboard" and (args.marker is not None or args.dictionary is not None):
        raise BadInput("--marker and --dictionary describe a ChArUco board, not a chessboard")
    try:
        return BoardSpec(args.board, *args.squares, args.square, **extra)
    except ValueError as exc:
        raise BadInput(f"--board {args.board}: {exc}") from None


def cmd_calibrate_board(args: argparse.Namespace) -> int:
    """Write a board's picture at the printer's resolution, with the margin a detector needs, and say how to print it."""
    from PIL import Image

    from bt_grasp.calibration_target import board_image
    from bt_grasp.files import replacing

    board = board_option(args)
    if board is None:
        raise BadInput("--board chessboard or --board charuco: which board to draw")
    out = output_file(args.out, "--out")
    if out.suffix.lower() != ".png":
        raise BadInput(f"--out '{args.out}': the picture is a PNG: name it .png")
    dots = round(board.square / 0.0254 * args.dpi)
    if dots < 8:
        raise BadInput(f"--square {board.square:g} m is {dots} dots at {args.dpi} dpi: too small to print (at least 8 dots a square)")
    picture = board_image(board, dots)
    out.parent.mkdir(parents=True, exist_ok=True)
    with replacing(out) as temporary:
        Image.fromarray(picture).save(temporary, dpi=(args.dpi, args.dpi))
    height, width = (n / args.dpi * 25.4 for n in picture.shape)
    print(f"{out}: a {board.describe()}, {width:.0f} x {height:.0f} mm with its margin; print it at {args.dpi} dpi without scaling "
          f"(squares of {dots / args.dpi * 25.4:.2f} mm), then measure a square and give that to record's --square")
    return EXIT_OK


def cmd_calibrate_record(args: argparse.Namespace) -> int:
    """Record flange poses and camera frames of a fixed calibration board, the arm moved by hand (teach mode), the board's
    pose found in each frame (with ``--board``)."""
    import numpy as np
    from PIL import Image

    from bt_grasp.calibration_target import BoardNotFound, detect_board
    from bt_grasp.files import replacing, write_text
    from hal.interfaces import DeviceFault

    board = board_option(args)
    input_file(args.cell, "--cell")
    out = output_folder(args.out)
    cell = open_real_cell(args.cell)
    out.mkdir(parents=True, exist_ok=True)
    poses: list[dict[str, Any]] = []
    intrinsics: dict[str, Any] = {}
    missed = 0
    if board is not None:
        print(f"looking for a {board.describe()} in each frame", file=sys.stderr)
    try:
        cell.arm.free_drive(True)
        while len(poses) < args.poses:
            try:
                answer = input(f"pose {len(poses) + 1}/{args.poses}: move the arm by hand until the camera sees the whole board from a "
                               "new direction, let go, then press Enter (q to finish): ")
            except EOFError:
                answer = "q"
            if answer.strip().lower() == "q":
                break
            frame = cell.camera.capture()
            name = f"pose_{len(poses):02d}"
            entry: dict[str, Any] = {"image": f"{name}.png", "depth": f"{name}_depth.npy", "joints": cell.arm.joint_positions().tolist(),
                                     "T_base_tool0": cell.arm.tool0_pose().tolist()}
            seen = ""
            if board is not None:
                try:
                    found = detect_board(frame.rgb, frame.intrinsics.matrix, board)
                except BoardNotFound as exc:
                    missed += 1
                    print(f"  not recorded: {exc}; move the arm and press Enter again", file=sys.stderr)
                    continue
                entry |= {"T_cam_target": found.T_cam_target.tolist(), "corners": found.corners,
                          "reprojection_px": round(found.reprojection_px, 4)}
                seen = f": board found, {found.describe()}"
            with replacing(out / entry["image"]) as image:
                Image.fromarray(frame.rgb).save(image)
            with replacing(out / entry["depth"]) as depth:
                np.save(depth, frame.depth)
            intrinsics = {k: getattr(frame.intrinsics, k) for k in ("width", "height", "fx", "fy", "cx", "cy")}
            poses.append(entry)
            print(f"  recorded {name}{seen}", file=sys.stderr)
    except DeviceFault as exc:
        print(f"bt-grasp: {exc}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        try:
            cell.arm.free_drive(False)
        finally:
            recording = {"cell": args.cell, "intrinsics": intrinsics} | ({"board": board.to_json()} if board else {}) | {"poses": poses}
            write_text(out / "recording.json", json.dumps(recording, indent=1))
            cell.close()
    if len(poses) < MIN_POSES:
        print(f"bt-grasp: {len(poses)} poses recorded" + (f" ({missed} frame{'' if missed == 1 else 's'} without the board skipped)" if board else "")
              + f"; the mount needs at least {MIN_POSES} (10 to 20, tilted about different axes, give a good one): record again",
              file=sys.stderr)
        return EXIT_FAILED
    if board is None:
        print(f"{len(poses)} poses in {out / 'recording.json'}; estimate the target's pose in each image (docs/hardware.md), "
              f"then: bt-grasp calibrate solve {out} --targets TARGETS.json")
    else:
        print(f"{len(poses)} poses with the board in {out / 'recording.json'} ({missed} frame{'' if missed == 1 else 's'} without it skipped); "
              f"then: bt-grasp calibrate solve {out}")
    return EXIT_OK


def cmd_calibrate_solve(args: argparse.Namespace) -> int:
    """Solve the mount ``T_tool0_cam`` from a recording and the target's pose in each of its images (found by record, or
    given by ``--targets``), and check it against OpenCV's Daniilidis (dual quaternion) solution of the same data."""
    import numpy as np

    from bt_grasp.calibration import mount_difference, opencv_hand_eye, solve_hand_eye
    from bt_grasp.calibration_target import BoardSpec
    from hal.real.cell import xyz_rpy_from_pose

    recording = input_folder(args.recording, "recording") / "recording.json"
    targets = None if args.targets is None else input_file(args.targets, "--targets")
    input_file(str(recording), "recording")
    try:
        data = json.loads(recording.read_text())
        poses = data["poses"]
        board = BoardSpec.from_json(data["board"]) if "board" in data else None
        by_image = json.loads(targets.read_text()) if targets is not None else {p["image"]: p["T_cam_target"] for p in poses
                                                                                   if "T_cam_target" in p}
        if not by_image:
            raise BadInput(f"'{recording}' holds no board poses (it was recorded without --board): give them with --targets TARGETS.json")
        used = [p for p in poses if p["image"] in by_image]
        flanges, seen = np.array([p["T_base_tool0"] for p in used]), np.array([by_image[p["image"]] for p in used])
        result = solve_hand_eye(flanges, seen)
        other = opencv_hand_eye(flanges, seen, "daniilidis")
    except (ValueError, KeyError, TypeError) as exc:
        source = f"'{recording}'" + ("" if targets is None else f" and '{targets}'")
        raise BadInput(f"cannot solve from {source}: {exc}") from None
    xyz, rpy = xyz_rpy_from_pose(result.T_tool0_cam)
    apart, angle = mount_difference(result.T_tool0_cam, other)
    origin = f"--targets {targets}" if targets is not None else f"found by record ({board.describe()})" if board else "in the recording"
    print(f"# {result.poses} poses ({len(poses) - len(used)} without a target pose left out), the target's poses {origin}")
    print(f"# the target's implied pose in the base frame varies by {result.position_residual * 1000:.1f} mm and "
          f"{np.degrees(result.rotation_residual):.2f} deg (RMS); OpenCV's Daniilidis solution is {apart * 1000:.2f} mm and "
          f"{np.degrees(angle):.3f} deg from this one")
    print("  mount:")
    print(f"    xyz: [{', '.join(f'{v:.5f}' for v in xyz)}]")
    print(f"    rpy: [{', '.join(f'{v:.5f}' for v in rpy)}]")
    if result.position_residual > 0.005 or result.rotation_residual > np.radians(1.0):
        print("bt-grasp: the residual is large (over 5 mm or 1 deg): check the target's poses and record more, wider-spread poses",
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK
