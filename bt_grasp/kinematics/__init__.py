"""UR5 forward and closed-form inverse kinematics, batched."""

from bt_grasp.kinematics.ur5 import IKSolutions, UR5Kinematics, dh_transforms
from bt_grasp.kinematics.views import view_from_joints

__all__ = ["IKSolutions", "UR5Kinematics", "dh_transforms", "view_from_joints"]
