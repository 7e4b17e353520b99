"""Where the wrist camera looks with the arm at given joints (the observation view of a cell)."""

from __future__ import annotations

import numpy as np

from bt_grasp.kinematics.ur5 import UR5Kinematics


def view_from_joints(kinematics: UR5Kinematics, q: np.ndarray, T_tcp_cam: np.ndarray, plane_z: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Where the camera looks from and at with the arm at ``q`` (6,): its eye, and where its optical axis meets the
    horizontal plane ``z = plane_z`` (base frame, metres).

    Raises:
        ValueError: the optical axis does not point down towards the plane.
    """
    T_base_cam = kinematics.fk(np.asarray(q, dtype=np.float64)) @ T_tcp_cam
    eye, axis = T_base_cam[:3, 3], T_base_cam[:3, 2]
    if axis[2] > -1e-3 or eye[2] <= plane_z:
        raise ValueError(f"with the arm at the observation joints the camera (at {np.round(eye, 3).tolist()} m, looking along "
                         f"{np.round(axis, 3).tolist()}) does not look down at the plane z = {plane_z} m")
    return eye, eye + axis * (plane_z - eye[2]) / axis[2]
