"""The safety envelope every motion passes before any backend sees it.

:meth:`SafetyEnvelope.check` takes a :class:`~bt_grasp.motion.trajectory.JointTrajectory`
and raises :class:`EnvelopeViolation` unless every sample is finite, inside
the joint limits, with the TCP inside the workspace box, and every finite
difference of the positions (velocity, acceleration, jerk, with the arm at
rest before the first sample and after the last) within its limit.  The
positions themselves are checked, not any velocities a caller may claim, so a
trajectory cannot lie its way through.  The same check runs in simulation and
on hardware: the HAL's arm refuses what has not passed it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bt_grasp.kinematics.ur5 import UR5Kinematics
from bt_grasp.motion.trajectory import CONTROL_PERIOD, JointTrajectory, MotionLimits, finite_differences
from bt_grasp.specs import UR5


class EnvelopeViolation(ValueError):
    """A trajectory was refused by the safety envelope; nothing moved.

    Attributes:
        kind: ``shape``, ``non_finite``, ``period``, ``start``, ``position``,
            ``velocity``, ``acceleration``, ``jerk`` or ``workspace``.
        sample: index of the first offending sample (-1 when not about one sample).
        joint: index of the offending joint or axis (-1 when not about one).
        value, limit: the offending value and the limit it broke.
    """

    def __init__(self, kind: str, message: str, sample: int = -1, joint: int = -1, value: float = float("nan"), limit: float = float("nan")):
        super().__init__(message)
        self.kind, self.sample, self.joint, self.value, self.limit = kind, sample, joint, value, limit


@dataclass(frozen=True)
class SafetyEnvelope:
    """Limits no commanded motion may exceed.

    Attributes:
        kinematics: for the TCP position of every sample.
        limits: velocity, acceleration and jerk limits (speed scaling is not
            applied: the envelope holds the arm's own limits).
        lower, upper: (6,) joint position limits, radians.
        workspace_lo, workspace_hi: (3,) corners of the box the TCP must stay
            in, base frame, metres.
        dt: the control period trajectories must be sampled at, seconds.
        start_tolerance: how far (radians) the first sample may be from the
            arm's current joints.
        tolerance: relative slack on the derivative limits (rounding).
    """

    kinematics: UR5Kinematics = field(default_factory=UR5Kinematics)
    limits: MotionLimits = field(default_factory=MotionLimits)
    lower: tuple[float, ...] = UR5.joint_lower
    upper: tuple[float, ...] = UR5.joint_upper
    workspace_lo: tuple[float, float, float] = (-0.9, -0.9, -0.05)
    workspace_hi: tuple[float, float, float] = (0.9, 0.9, 1.0)
    dt: float = CONTROL_PERIOD
    start_tolerance: float = 1e-3
    tolerance: float = 1e-6

    def check(self, trajectory: JointTrajectory, current: np.ndarray | None = None) -> None:
        """Raise :class:`EnvelopeViolation` unless ``trajectory`` is safe to execute from ``current`` joints."""
        q = getattr(trajectory, "positions", None)
        dt = getattr(trajectory, "dt", None)
        if not isinstance(q, np.ndarray) or q.ndim != 2 or q.shape[1] != 6 or len(q) < 1 or q.dtype.kind != "f":
            shape = getattr(q, "shape", type(q).__name__)
            raise EnvelopeViolation("shape", f"trajectory positions must be a float array of shape (K, 6), K >= 1; got {shape}")
        if not isinstance(dt, float) or not np.isfinite(dt) or abs(dt - self.dt) > 1e-12:
            raise EnvelopeViolation("period", f"trajectory is sampled every {dt!r} s; the controller runs every {self.dt} s")
        bad = ~np.isfinite(q)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise EnvelopeViolation("non_finite", f"sample {k} joint {j} is {q[k, j]}", int(k), int(j))
        if current is not None:
            gap = np.abs(q[0] - np.asarray(current, dtype=np.float64))
            if not np.all(np.isfinite(gap)) or gap.max() > self.start_tolerance:
                j = int(np.nanargmax(gap)) if np.any(np.isfinite(gap)) else 0
                raise EnvelopeViolation("start", f"trajectory starts {gap[j]:.4f} rad from the arm's joint {j}", 0, j, float(gap[j]), self.start_tolerance)
        lower, upper = np.array(self.lower), np.array(self.upper)
        for kind, mask in (("position", q < lower), ("position", q > upper)):
            if mask.any():
                k, j = np.argwhere(mask)[0]
                limit = lower[j] if q[k, j] < lower[j] else upper[j]
                raise EnvelopeViolation(kind, f"sample {k} joint {j} at {q[k, j]:.4f} rad is outside [{lower[j]:.4f}, {upper[j]:.4f}]", int(k), int(j), float(q[k, j]), float(limit))
        vmax, amax, jmax = (np.array(x) for x in (self.limits.max_velocity, self.limits.max_acceleration, self.limits.max_jerk))
        v, a, jk = finite_differences(q, self.dt)
        for kind, values, limit in (("velocity", v, vmax), ("acceleration", a, amax), ("jerk", jk, jmax)):
            over = np.abs(values) > limit * (1 + self.tolerance)
            if over.any():
                k, j = np.argwhere(over)[0]
                sample = int(max(min(k - 3, len(q) - 1), 0))
                raise EnvelopeViolation(kind, f"joint {j} {kind} {values[k, j]:.4g} exceeds {limit[j]:.4g} near sample {sample}", sample, int(j), float(values[k, j]), float(limit[j]))
        tcp = self.kinematics.fk(q)[:, :3, 3]
        lo, hi = np.array(self.workspace_lo), np.array(self.workspace_hi)
        outside = (tcp < lo) | (tcp > hi)
        if outside.any():
            k, axis = np.argwhere(outside)[0]
            raise EnvelopeViolation("workspace", f"sample {k}: TCP {np.round(tcp[k], 4).tolist()} m leaves the workspace box {lo.tolist()} to {hi.tolist()}", int(k), int(axis), float(tcp[k, axis]))
