"""A calibration board in the simulated cell, and arm poses that show it to the wrist camera (hand-eye tests).

:func:`place_board` adds a thin static box whose front face carries the
board's picture (:func:`bt_grasp.calibration_target.board_image`) as a
texture, at a known pose ``T_base_board`` (the board frame of
:mod:`bt_grasp.calibration_target`: origin at the pattern's top-left corner,
z into the board).  :func:`board_views` draws camera poses around the board
(distance, tilt and roll varied) and turns them into arm joints with the
cell's inverse kinematics; :func:`show_joints` puts the arm there and lets
one camera frame period pass, so that the next capture is a new frame.
Normal scenes never hold a board.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pybullet as p

from bt_grasp.calibration_target import BoardSpec, board_image
from bt_grasp.geometry import invert, look_at, quat_xyzw_from_matrix, rot_x
from hal.sim.cell import SimCell
from hal.sim.world import TIME_STEP, SimWorld

#: White margin round the pattern, in squares.
MARGIN_SQUARES = 0.6
#: How far above the image's centre a view puts the board's centre, as a fraction of half the image's height (the open
#: fingers hide the bottom of the wrist camera's image).
HIGHER = 0.3


def _board_obj(width: float, height: float, margin: float, thickness: float) -> str:
    """OBJ text of the board's box in the board frame: the front face (z = 0, normal -z) textured with the whole picture,
    the other faces with its white margin."""
    x0, y0, x1, y1 = -margin, -margin, width + margin, height + margin
    corners = [(x, y, z) for z in (0.0, thickness) for y in (y0, y1) for x in (x0, x1)]  # index = 4 z + 2 y + x
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in corners]
    lines += ["vt 0 1", "vt 1 1", "vt 0 0", "vt 1 0", "vt 0.002 0.998"]  # the picture's corners (OBJ's v up), then a margin texel
    lines += ["vn 0 0 -1", "vn 0 0 1", "vn -1 0 0", "vn 1 0 0", "vn 0 -1 0", "vn 0 1 0"]
    lines.append("f 1/1/1 3/3/1 4/4/1 2/2/1")  # front, wound anticlockwise seen from -z
    for normal, face in ((2, (5, 6, 8, 7)), (3, (1, 5, 7, 3)), (4, (2, 4, 8, 6)), (5, (1, 2, 6, 5)), (6, (3, 7, 8, 4))):
        lines.append("f " + " ".join(f"{v}/5/{normal}" for v in face))
    return "\n".join(lines) + "\n"


def place_board(world: SimWorld, board: BoardSpec, T_base_board: np.ndarray, pixels_per_square: int = 64,
                thickness: float = 0.003) -> int:
    """Add the board to the world at ``T_base_board`` (4, 4), its front face at the board frame's z = 0; its body id.

    Args:
        pixels_per_square: the texture's resolution (the wrist camera sees a 30 mm square at 0.5 m as about 37 pixels).
        thickness: metres, behind the front face (along the board's z).
    """
    import cv2

    c = world.client
    width, height = board.size
    margin = MARGIN_SQUARES * board.square
    with tempfile.TemporaryDirectory(prefix="bt_grasp_board_") as folder:  # pybullet reads both files at once
        mesh, picture = Path(folder) / "board.obj", Path(folder) / "board.png"
        mesh.write_text(_board_obj(width, height, margin, thickness))
        cv2.imwrite(str(picture), board_image(board, pixels_per_square, MARGIN_SQUARES))
        visual = p.createVisualShape(p.GEOM_MESH, fileName=str(mesh), rgbaColor=[1, 1, 1, 1], physicsClientId=c)
        texture = p.loadTexture(str(picture), physicsClientId=c)
    centre = [width / 2, height / 2, thickness / 2]
    collision = p.createCollisionShape(p.GEOM_BOX, halfExtents=[width / 2 + margin, height / 2 + margin, thickness / 2],
                                       collisionFramePosition=centre, physicsClientId=c)
    T = np.asarray(T_base_board, dtype=np.float64)
    body = p.createMultiBody(0.0, collision, visual, basePosition=T[:3, 3].tolist(), baseOrientation=quat_xyzw_from_matrix(T[:3, :3]).tolist(),
                             physicsClientId=c)
    p.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=c)
    return body


def board_views(cell: SimCell, T_base_board: np.ndarray, board: BoardSpec, count: int, seed: int = 0,
                distance: tuple[float, float] = (0.38, 0.5), tilt_deg: tuple[float, float] = (12.0, 32.0),
                roll_deg: float = 35.0) -> np.ndarray:
    """(count, 6) arm joints, radians, from which the wrist camera sees the whole board from varied directions.

    Each view looks at a point near the board's centre from ``distance`` metres, its optical axis tilted from the board's
    normal by ``tilt_deg`` towards a direction that turns round the board from view to view, the board's x along the
    image's x turned by up to ``roll_deg``, and the board's centre above the image's centre (:data:`HIGHER`, clear of the
    fingers); views out of the arm's reach are drawn again.

    Raises:
        ValueError: the board is out of the arm's reach (no view found in 50 draws per view).
    """
    assert cell.kinematics is not None and cell.observe_joints is not None
    rng = np.random.default_rng([seed, 11])
    T = np.asarray(T_base_board, dtype=np.float64)
    centre = T[:3, :3] @ np.array([*np.array(board.size) / 2, 0.0]) + T[:3, 3]
    normal, side, up = -T[:3, 2], T[:3, 0], -T[:3, 1]  # out of the board's front; the board's x; the board's -y
    lift = rot_x(-np.arctan(HIGHER * cell.camera.spec.height / (2 * cell.camera.intrinsics.fy)))  # type: ignore[attr-defined]
    views: list[np.ndarray] = []
    for k in range(count):
        for _ in range(50):
            azimuth = 2 * np.pi * (k + rng.uniform(-0.3, 0.3)) / count
            tilt = np.radians(rng.uniform(*tilt_deg))
            towards = np.cos(azimuth) * side + np.sin(azimuth) * np.cross(normal, side)
            eye = centre + rng.uniform(*distance) * (np.cos(tilt) * normal + np.sin(tilt) * towards)
            roll = np.radians(rng.uniform(-roll_deg, roll_deg))
            T_base_cam = look_at(eye, centre + rng.uniform(-0.02, 0.02, 3) * [1, 1, 0], right_hint=np.cos(roll) * up + np.sin(roll) * side)
            T_base_cam[:3, :3] = T_base_cam[:3, :3] @ lift
            solutions = cell.kinematics.ik(T_base_cam @ invert(cell.T_tcp_cam), q_ref=cell.observe_joints)
            if solutions.reachable[0]:
                views.append(solutions.best()[0])
                break
        else:
            raise ValueError(f"no view of the board at {np.round(centre, 3).tolist()} m is in the arm's reach")
    return np.array(views)


def show_joints(cell: SimCell, q: np.ndarray) -> None:
    """Put the arm at ``q`` (6,) at once and let one camera frame period of simulated time pass (the arm held there)."""
    assert cell.world is not None
    cell.arm.set_joints(np.asarray(q, dtype=np.float64))  # type: ignore[attr-defined]
    for _ in range(int(np.ceil(1.0 / (cell.world.camera_spec.fps * TIME_STEP)))):
        cell.world.step()
