"""``bt-grasp calibrate``: hand-eye calibration of the wrist camera on the real cell (``record``, then ``solve``)."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from bt_grasp.tools.cli.common import EXIT_FAILED, EXIT_OK, BadInput, input_file, input_folder, number, open_real_cell, output_folder


def add_parser(sub: Any) -> None:
    p = sub.add_parser("calibrate", help="hand-eye calibration of the wrist camera on the real cell (docs/hardware.md)")
    steps = p.add_subparsers(dest="step", required=True, metavar="STEP")
    q = steps.add_parser("record", help="record flange poses and images of a fixed target, the arm moved by hand (teach mode)")
    q.add_argument("--cell", required=True, metavar="FILE", help="the cell file")
    q.add_argument("--out", required=True, help="folder for recording.json and the images")
    q.add_argument("--poses", type=number(int, min=3, max=1000), default=15, help="how many poses to record (default 15; at least 3)")
    q.set_defaults(func=cmd_calibrate_record)
    q = steps.add_parser("solve", help="the mount T_tool0_cam from a recording and the target's pose in each image")
    q.add_argument("recording", help="the folder of `calibrate record`")
    q.add_argument("--targets", required=True, help="JSON: image file name -> T_cam_target as a 4x4 list (e.g. from OpenCV's solvePnP)")
    q.set_defaults(func=cmd_calibrate_solve)


def cmd_calibrate_record(args: argparse.Namespace) -> int:
    """Record flange poses and camera frames of a fixed calibration target, the arm moved by hand (teach mode)."""
    import numpy as np
    from PIL import Image

    from hal.interfaces import DeviceFault

    if args.poses < 3:
        raise BadInput(f"--poses must be at least 3, got {args.poses}")
    input_file(args.cell, "--cell")
    out = output_folder(args.out)
    cell = open_real_cell(args.cell)
    out.mkdir(parents=True, exist_ok=True)
    poses: list[dict[str, Any]] = []
    intrinsics: dict[str, Any] = {}
    try:
        cell.arm.free_drive(True)
        for i in range(args.poses):
            answer = input(f"pose {i + 1}/{args.poses}: move the arm by hand until the camera sees the whole target from a new "
                           "direction, let go, then press Enter (q to finish): ")
            if answer.strip().lower() == "q":
                break
            frame = cell.camera.capture()
            name = f"pose_{i:02d}"
            Image.fromarray(frame.rgb).save(out / f"{name}.png")
            np.save(out / f"{name}_depth.npy", frame.depth)
            intrinsics = {k: getattr(frame.intrinsics, k) for k in ("width", "height", "fx", "fy", "cx", "cy")}
            poses.append({"image": f"{name}.png", "depth": f"{name}_depth.npy", "joints": cell.arm.joint_positions().tolist(),
                          "T_base_tool0": cell.arm.tool0_pose().tolist()})
            print(f"  recorded {name}", file=sys.stderr)
    except DeviceFault as exc:
        print(f"bt-grasp: {exc}", file=sys.stderr)
        return EXIT_FAILED
    finally:
        try:
            cell.arm.free_drive(False)
        finally:
            (out / "recording.json").write_text(json.dumps({"cell": args.cell, "intrinsics": intrinsics, "poses": poses}, indent=1))
            cell.close()
    print(f"{len(poses)} poses in {out / 'recording.json'}; estimate the target's pose in each image (docs/hardware.md), "
          f"then: bt-grasp calibrate solve {out} --targets TARGETS.json")
    return EXIT_OK if len(poses) >= 3 else EXIT_FAILED


def cmd_calibrate_solve(args: argparse.Namespace) -> int:
    """Solve the mount ``T_tool0_cam`` from a recording and the target's pose in each of its images."""
    import numpy as np

    from bt_grasp.calibration import solve_hand_eye
    from hal.real.cell import xyz_rpy_from_pose

    recording = input_folder(args.recording, "recording") / "recording.json"
    targets = input_file(args.targets, "--targets")
    input_file(str(recording), "recording")
    try:
        poses = json.loads(recording.read_text())["poses"]
        by_image = json.loads(targets.read_text())
        used = [p for p in poses if p["image"] in by_image]
        result = solve_hand_eye(np.array([p["T_base_tool0"] for p in used]), np.array([by_image[p["image"]] for p in used]))
    except (ValueError, KeyError, TypeError) as exc:
        raise BadInput(f"cannot solve from '{recording}' and '{targets}': {exc}") from None
    xyz, rpy = xyz_rpy_from_pose(result.T_tool0_cam)
    print(f"# {result.poses} poses ({len(poses) - len(used)} without a target pose left out); the target's implied pose in the "
          f"base frame varies by {result.position_residual * 1000:.1f} mm and {np.degrees(result.rotation_residual):.2f} deg (RMS)")
    print("  mount:")
    print(f"    xyz: [{', '.join(f'{v:.5f}' for v in xyz)}]")
    print(f"    rpy: [{', '.join(f'{v:.5f}' for v in rpy)}]")
    if result.position_residual > 0.005 or result.rotation_residual > np.radians(1.0):
        print("bt-grasp: the residual is large (over 5 mm or 1 deg): check the target's poses and record more, wider-spread poses",
              file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK
