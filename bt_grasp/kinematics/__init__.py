"""UR5 forward and closed-form inverse kinematics, batched."""

from bt_grasp.kinematics.ur5 import IKSolutions, UR5Kinematics, dh_transforms

__all__ = ["IKSolutions", "UR5Kinematics", "dh_transforms"]
