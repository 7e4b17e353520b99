"""Hand-eye calibration of the wrist camera: ``T_tool0_cam`` from flange poses and the target's poses in the camera.

Eye in hand: a calibration target (a checkerboard or ChArUco board) stands
still in the cell while the arm shows it to the camera from N poses.  For
every pose i the flange pose ``T_base_tool0[i]`` is measured by the arm and
the target's pose ``T_cam_target[i]`` is estimated from the image (OpenCV's
``solvePnP`` on the board's corners, with the recorded intrinsics), so that

    T_base_target = T_base_tool0[i] @ X @ T_cam_target[i]    for every i,

with ``X = T_tool0_cam`` unknown.  Between two poses i, j this gives
``A X = X B`` with ``A = inv(T_base_tool0[j]) @ T_base_tool0[i]`` and
``B = T_cam_target[j] @ inv(T_cam_target[i])``.  :func:`solve_hand_eye`
solves it over all pairs: the rotation by Park and Martin's least squares on
the rotations' logarithms (the closed form ``R = (M^T M)^(-1/2) M^T``), then
the translation by linear least squares on ``(R_A - I) t = R t_B - t_A``.  The
residual is how far the target's implied pose in the base frame moves from
pose to pose: millimetres and degrees that say whether the data are good.
:func:`opencv_hand_eye` solves the same data with OpenCV's
``calibrateHandEye`` (Park-Martin, Tsai-Lenz, Horaud, Andreff or Daniilidis),
an independent check of the result; :func:`mount_difference` compares two
mounts.  The target's poses come from :mod:`bt_grasp.calibration_target`.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np
from scipy.spatial.transform import Rotation

from bt_grasp.geometry import check_poses, invert, pose, rotation_angle

#: OpenCV's hand-eye methods by name.
OPENCV_METHODS = ("park", "tsai", "horaud", "andreff", "daniilidis")


@dataclass(frozen=True)
class HandEyeResult:
    """A solved calibration.

    Attributes:
        T_tool0_cam: (4, 4) the camera's optical frame in the flange frame.
        position_residual: RMS distance of the target's implied base-frame positions from their mean, metres.
        rotation_residual: RMS angle of the target's implied base-frame orientations from their mean, radians.
        poses: how many poses were used.
    """

    T_tool0_cam: np.ndarray
    position_residual: float
    rotation_residual: float
    poses: int


def _checked(T_base_tool0: np.ndarray, T_cam_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    T_base_tool0 = check_poses(np.asarray(T_base_tool0, dtype=np.float64), "T_base_tool0")
    T_cam_target = check_poses(np.asarray(T_cam_target, dtype=np.float64), "T_cam_target")
    if T_base_tool0.shape != T_cam_target.shape or T_base_tool0.ndim != 3 or len(T_base_tool0) < 3:
        raise ValueError(f"hand-eye calibration needs the same number (at least 3) of flange and target poses; "
                         f"got {T_base_tool0.shape[:-2]} and {T_cam_target.shape[:-2]}")
    return T_base_tool0, T_cam_target


def solve_hand_eye(T_base_tool0: np.ndarray, T_cam_target: np.ndarray) -> HandEyeResult:
    """``T_tool0_cam`` from N >= 3 flange poses and the target's poses in the camera (both (N, 4, 4)).

    Raises:
        ValueError: fewer than 3 poses, shapes that differ, poses that are not
            rigid, or motions that do not determine the rotation (all about one axis).
    """
    T_base_tool0, T_cam_target = _checked(T_base_tool0, T_cam_target)
    pairs = list(combinations(range(len(T_base_tool0)), 2))
    A = np.array([invert(T_base_tool0[j]) @ T_base_tool0[i] for i, j in pairs])
    B = np.array([T_cam_target[j] @ invert(T_cam_target[i]) for i, j in pairs])
    alpha = Rotation.from_matrix(A[:, :3, :3]).as_rotvec()
    beta = Rotation.from_matrix(B[:, :3, :3]).as_rotvec()
    M = beta.T @ alpha  # sum of beta_k alpha_k^T
    w, V = np.linalg.eigh(M.T @ M)
    if w.min() < 1e-8 * max(w.max(), 1e-12):
        raise ValueError("the poses' rotations do not determine the camera's orientation: rotate the flange about at least two different axes")
    R = V @ np.diag(w**-0.5) @ V.T @ M.T
    lhs = (A[:, :3, :3] - np.eye(3)).reshape(-1, 3)
    rhs = (np.einsum("ij,kj->ki", R, B[:, :3, 3]) - A[:, :3, 3]).reshape(-1)
    t = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    X = pose(R, t)
    targets = T_base_tool0 @ X @ T_cam_target
    position = float(np.sqrt(np.mean(np.sum((targets[:, :3, 3] - targets[:, :3, 3].mean(axis=0)) ** 2, axis=1))))
    mean = Rotation.from_matrix(targets[:, :3, :3]).mean()
    angles = (Rotation.from_matrix(targets[:, :3, :3]) * mean.inv()).magnitude()
    return HandEyeResult(X, position, float(np.sqrt(np.mean(angles**2))), len(T_base_tool0))


def opencv_hand_eye(T_base_tool0: np.ndarray, T_cam_target: np.ndarray, method: str = "daniilidis") -> np.ndarray:
    """(4, 4) ``T_tool0_cam`` by OpenCV's ``calibrateHandEye`` from the same data as :func:`solve_hand_eye`.

    Args:
        method: one of :data:`OPENCV_METHODS` (OpenCV's ``CALIB_HAND_EYE_<METHOD>``).

    Raises:
        ValueError: as :func:`solve_hand_eye`, or an unknown method.
    """
    import cv2

    if method not in OPENCV_METHODS:
        raise ValueError(f"unknown hand-eye method {method!r} (known: {', '.join(OPENCV_METHODS)})")
    T_base_tool0, T_cam_target = _checked(T_base_tool0, T_cam_target)
    try:
        R, t = cv2.calibrateHandEye(T_base_tool0[:, :3, :3], T_base_tool0[:, :3, 3], T_cam_target[:, :3, :3], T_cam_target[:, :3, 3],
                                    method=getattr(cv2, f"CALIB_HAND_EYE_{method.upper()}"))
    except cv2.error as exc:
        raise ValueError(f"OpenCV's {method} hand-eye solver failed: {str(exc).strip().splitlines()[-1]}") from None
    if not np.isfinite(R).all() or not np.isfinite(t).all():
        raise ValueError(f"OpenCV's {method} hand-eye solver found no mount (the poses' rotations do not determine it)")
    return pose(R, np.ravel(t))


def mount_difference(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """How far apart two mounts (4, 4) are: the distance of their origins, metres, and the angle between them, radians."""
    return float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])), float(rotation_angle(T_a[:3, :3], T_b[:3, :3]))
