"""Motion: jerk-limited joint and Cartesian trajectories (ruckig), and the safety envelope."""

from bt_grasp.motion.envelope import EnvelopeViolation, SafetyEnvelope
from bt_grasp.motion.trajectory import (
    CONTROL_PERIOD,
    JointTrajectory,
    MotionLimits,
    PlanningError,
    cartesian_joint_path,
    finite_differences,
    limit_ratio,
    plan_blended_motion,
    plan_cartesian_path,
    plan_joint_motion,
    plan_joints_into_line,
    plan_line_into_blended,
    plan_stop,
    quickest_turn,
    rest_to_rest_time,
    via_velocities,
)

__all__ = [
    "CONTROL_PERIOD", "EnvelopeViolation", "JointTrajectory", "MotionLimits", "PlanningError", "SafetyEnvelope", "cartesian_joint_path",
    "finite_differences", "limit_ratio", "plan_blended_motion", "plan_cartesian_path", "plan_joint_motion", "plan_joints_into_line", "plan_line_into_blended", "plan_stop", "quickest_turn",
    "rest_to_rest_time", "via_velocities",
]
