"""Rigid transforms: 4x4 float64 homogeneous matrices, batched as (N, 4, 4).

A pose is named ``T_<to>_<from>``: ``T_base_cam`` maps points in camera
coordinates into the base frame, so ``T_base_cam @ T_cam_grasp`` is
``T_base_grasp``.  Point arrays carry their frame: ``points_cam`` (M, 3).
Quaternions appear only at library boundaries; pybullet's are scalar-last
``(x, y, z, w)``, and :func:`quat_xyzw_from_matrix` / :func:`matrix_from_quat_xyzw`
convert at that boundary.
"""

from __future__ import annotations

import numpy as np


def check_poses(T: np.ndarray, name: str = "T", atol: float = 1e-6) -> np.ndarray:
    """Validate one pose (4, 4) or a batch (N, 4, 4) and return it as float64.

    Raises:
        ValueError: wrong shape, non-finite entries, a bottom row other than
            ``[0, 0, 0, 1]``, or a rotation that is not orthonormal with det +1.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape[-2:] != (4, 4) or T.ndim not in (2, 3):
        raise ValueError(f"{name} must have shape (4, 4) or (N, 4, 4), got {T.shape}")
    if not np.all(np.isfinite(T)):
        raise ValueError(f"{name} has non-finite entries")
    if not _all_close(T[..., 3, :], np.array([0.0, 0.0, 0.0, 1.0]), atol):
        raise ValueError(f"{name} has a bottom row other than [0, 0, 0, 1]")
    R = T[..., :3, :3]
    should_be_identity = np.swapaxes(R, -1, -2) @ R
    if not _all_close(should_be_identity, np.eye(3), atol) or not _all_close(_det3(R), np.array(1.0), atol):
        raise ValueError(f"{name} has a rotation part that is not a proper rotation (orthonormal, det +1)")
    return T


def _all_close(a: np.ndarray, b: np.ndarray, atol: float, rtol: float = 1e-5) -> bool:
    """``np.allclose(a, b, rtol, atol)`` for finite ``a`` (``|a - b| <= atol + rtol |b|`` everywhere), without its
    per-element temporaries (a third of the time of a check of ten thousand poses)."""
    return bool(np.all(np.abs(a - b) <= atol + rtol * np.abs(b)))


def _det3(R: np.ndarray) -> np.ndarray:
    """Determinants of (..., 3, 3) matrices by the rule of Sarrus (numpy's LU per matrix is ten times slower on a batch;
    the two differ by a few 1e-16)."""
    return (R[..., 0, 0] * (R[..., 1, 1] * R[..., 2, 2] - R[..., 1, 2] * R[..., 2, 1])
            - R[..., 0, 1] * (R[..., 1, 0] * R[..., 2, 2] - R[..., 1, 2] * R[..., 2, 0])
            + R[..., 0, 2] * (R[..., 1, 0] * R[..., 2, 1] - R[..., 1, 1] * R[..., 2, 0]))


def check_points(points: np.ndarray, name: str = "points") -> np.ndarray:
    """Validate an (M, 3) array of points and return it as float64 (M may be 0)."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{name} must have shape (M, 3), got {points.shape}")
    if not np.all(np.isfinite(points)):
        raise ValueError(f"{name} has non-finite coordinates")
    return points


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms (..., 4, 4): ``invert(T_a_b)`` is ``T_b_a``."""
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    out = np.zeros_like(T)
    Rt = np.swapaxes(R, -1, -2)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, t)
    out[..., 3, 3] = 1.0
    return out


def transform_points(T_a_b: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Points (M, 3) in frame b expressed in frame a."""
    T_a_b = np.asarray(T_a_b, dtype=np.float64)
    return np.asarray(points_b) @ T_a_b[:3, :3].T + T_a_b[:3, 3]


def pose(R: np.ndarray | None = None, t: np.ndarray | None = None) -> np.ndarray:
    """A 4x4 pose from a rotation (3, 3) and a translation (3,)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if t is not None:
        T[:3, 3] = t
    return T


def look_at(eye: np.ndarray, target: np.ndarray, right_hint: np.ndarray = np.array([1.0, 0.0, 0.0])) -> np.ndarray:
    """``T_base_cam`` of an optical frame (z forward, x right, y down) at ``eye`` looking at ``target``.

    The image's x axis is ``z x right_hint`` (for a camera looking down from
    above the robot's workspace, image-down points towards the robot).
    """
    eye, target = np.asarray(eye, dtype=np.float64), np.asarray(target, dtype=np.float64)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, right_hint)
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    return pose(np.column_stack([x, np.cross(z, x), z]), eye)


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about a unit ``axis`` by ``angle`` radians (Rodrigues)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> np.ndarray:
    """Angle in radians of the rotation between R_a and R_b, batched over leading axes."""
    R_rel = np.swapaxes(R_a, -1, -2) @ R_b
    cos = (np.trace(R_rel, axis1=-2, axis2=-1) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))


def random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    """n uniformly distributed rotations (n, 3, 3)."""
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return matrix_from_quat_xyzw(q)


def matrix_from_quat_xyzw(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) from scalar-last unit quaternions (..., 4), as pybullet gives them."""
    q = np.asarray(q, dtype=np.float64)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def quat_xyzw_from_matrix(R: np.ndarray) -> np.ndarray:
    """Scalar-last unit quaternion (4,) of a rotation matrix (3, 3), with w >= 0."""
    R = np.asarray(R, dtype=np.float64)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, 0.25 * s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = np.empty(4)
        q[i] = 0.25 * s
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
        q[3] = (R[k, j] - R[j, k]) / s
    q /= np.linalg.norm(q)
    return q if q[3] >= 0 else -q


def slerp_rotation(R0: np.ndarray, R1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rotations (K, 3, 3) along the geodesic from R0 (s=0) to R1 (s=1)."""
    R_rel = R0.T @ R1
    angle = float(rotation_angle(np.eye(3), R_rel))
    s = np.asarray(s, dtype=np.float64)
    if angle < 1e-12:
        return np.repeat(R0[None], len(s), axis=0)
    axis = np.array([R_rel[2, 1] - R_rel[1, 2], R_rel[0, 2] - R_rel[2, 0], R_rel[1, 0] - R_rel[0, 1]])
    if np.linalg.norm(axis) < 1e-9:  # angle near pi: axis from the symmetric part
        M = (R_rel + np.eye(3)) / 2.0
        axis = M[:, int(np.argmax(np.diag(M)))]
    return np.stack([R0 @ axis_angle(axis, angle * si) for si in s])


def project_points(points_base: np.ndarray, K: np.ndarray, T_base_cam: np.ndarray) -> np.ndarray:
    """(M, 2) pixel coordinates (u, v) of base-frame points in a camera with matrix ``K`` at ``T_base_cam`` (NaN behind it)."""
    T_cam_base = invert(np.asarray(T_base_cam, dtype=np.float64))
    c = np.asarray(points_base, dtype=np.float64).reshape(-1, 3) @ T_cam_base[:3, :3].T + T_cam_base[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.column_stack([K[0, 0] * c[:, 0] / c[:, 2] + K[0, 2], K[1, 1] * c[:, 1] / c[:, 2] + K[1, 2]])
    uv[c[:, 2] <= 0] = np.nan
    return uv
