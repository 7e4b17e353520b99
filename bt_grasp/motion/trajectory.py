"""Joint trajectories and jerk-limited planning with ruckig.

One trajectory type, :class:`JointTrajectory`, flows from the planners to the
safety envelope and the HAL: joint positions sampled at the control rate,
starting and ending at rest.  Velocities and accelerations are derived from
the positions, never stored beside them, so that what is checked is what is
executed.

* :func:`plan_joint_motion`: time-optimal, jerk-limited joint motion through
  waypoints with ruckig (each segment time-optimal, synchronised across
  joints; the community edition of ruckig has no intermediate waypoints, so
  the arm comes to rest at each waypoint).
* :func:`plan_blended_motion`: the same through intermediate waypoints without
  stopping at them: ruckig segments joined at via velocities (target
  velocities at the joins, :func:`via_velocities`) that every segment can meet.
* :func:`plan_line_into_blended`: a straight line (a lift) that flows without
  stopping into a blended joint motion, in one trajectory.
* :func:`plan_joints_into_line`: its mirror, a joint motion that comes into a
  straight line (an approach) at speed.
* :func:`plan_cartesian_path`: a straight line of the TCP (position linear,
  orientation along the geodesic) through IK at fine steps, keeping one IK
  branch (a jump between branches is an error), time-parameterised by ruckig
  on the path parameter and then slowed, if needed, until every joint's
  velocity, acceleration and jerk is within its limits.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
from ruckig import ControlInterface, DurationDiscretization, InputParameter, Result, Ruckig, RuckigError, Trajectory

from bt_grasp.geometry import rotation_angle, slerp_rotation
from bt_grasp.kinematics.ur5 import UR5Kinematics
from bt_grasp.specs import UR5, UR5Spec

#: UR5 (CB3) controller period, seconds (125 Hz).
CONTROL_PERIOD = 0.008
#: How many times a Cartesian step whose joint change is too large is halved before it counts as an IK branch change.
REFINEMENTS = 4


class PlanningError(RuntimeError):
    """A motion could not be planned (unreachable pose, IK branch jump, ruckig failure)."""


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint limits of a motion, with names as in ruckig.

    Attributes:
        max_velocity: (6,) rad/s.
        max_acceleration: (6,) rad/s^2.
        max_jerk: (6,) rad/s^3.
        speed_scaling: in (0, 1]: velocity limits scale by it, accelerations
            by its square and jerks by its cube (a slower motion of the same shape).
    """

    max_velocity: tuple[float, ...] = UR5.max_velocity
    max_acceleration: tuple[float, ...] = UR5.max_acceleration
    max_jerk: tuple[float, ...] = UR5.max_jerk
    speed_scaling: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.speed_scaling <= 1.0:
            raise ValueError(f"speed_scaling must be in (0, 1], got {self.speed_scaling}")
        for name in ("max_velocity", "max_acceleration", "max_jerk"):
            values = np.asarray(getattr(self, name), dtype=np.float64)
            if values.shape != (6,) or not np.all(np.isfinite(values)) or np.any(values <= 0):
                raise ValueError(f"{name} must be 6 positive finite values, got {getattr(self, name)}")

    @classmethod
    def from_spec(cls, spec: UR5Spec = UR5, speed_scaling: float = 1.0) -> "MotionLimits":
        return cls(spec.max_velocity, spec.max_acceleration, spec.max_jerk, speed_scaling)

    def scaled(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Velocity, acceleration and jerk limits (each (6,)) after speed scaling."""
        s = self.speed_scaling
        return np.array(self.max_velocity) * s, np.array(self.max_acceleration) * s**2, np.array(self.max_jerk) * s**3


@dataclass(frozen=True)
class JointTrajectory:
    """Joint positions sampled every ``dt`` seconds.

    Attributes:
        positions: (K, 6) radians; sample k is at time ``k * dt``.
        dt: the control period, seconds.
    """

    positions: np.ndarray
    dt: float = CONTROL_PERIOD

    @property
    def duration(self) -> float:
        return (len(self.positions) - 1) * self.dt

    @property
    def times(self) -> np.ndarray:
        return np.arange(len(self.positions)) * self.dt

    @property
    def start(self) -> np.ndarray:
        return self.positions[0]

    @property
    def end(self) -> np.ndarray:
        return self.positions[-1]

    def velocities(self) -> np.ndarray:
        """(K, 6) rad/s by central differences (at rest before and after)."""
        q = np.concatenate([self.positions[:1], self.positions, self.positions[-1:]])
        return (q[2:] - q[:-2]) / (2 * self.dt)

    def at_time(self, t: float) -> np.ndarray:
        """(6,) positions at time ``t`` (linear between samples, clamped to the ends)."""
        s = min(max(t / self.dt, 0.0), len(self.positions) - 1.0)
        k = min(int(s), len(self.positions) - 2) if len(self.positions) > 1 else 0
        if len(self.positions) == 1:
            return self.positions[0].copy()
        f = s - k
        return (1 - f) * self.positions[k] + f * self.positions[k + 1]

    def then(self, other: "JointTrajectory") -> "JointTrajectory":
        """This trajectory followed by ``other``, which must start where this one ends."""
        if other.dt != self.dt:
            raise ValueError(f"cannot join trajectories sampled at {self.dt} s and {other.dt} s")
        if np.abs(other.start - self.end).max() > 1e-9:
            raise ValueError(f"the next trajectory starts {np.abs(other.start - self.end).max():.3g} rad away from this one's end")
        return JointTrajectory(np.concatenate([self.positions, other.positions[1:]]), self.dt)


def _ruckig_segment(start: np.ndarray, goal: np.ndarray, vmax: np.ndarray, amax: np.ndarray, jmax: np.ndarray, dt: float,
                    start_velocity: np.ndarray | None = None, goal_velocity: np.ndarray | None = None,
                    start_acceleration: np.ndarray | None = None, goal_acceleration: np.ndarray | None = None) -> np.ndarray:
    """Samples (K, dofs) of one time-optimal segment, duration a multiple of dt: from rest (or ``start_velocity`` and
    ``start_acceleration``, zero by default) to rest (or ``goal_velocity`` and ``goal_acceleration``, zero by default),
    velocities in units per second, accelerations in units per second squared."""
    dofs = len(start)
    inp = InputParameter(dofs)
    inp.current_position = start.tolist()
    inp.current_velocity = [0.0] * dofs if start_velocity is None else np.asarray(start_velocity, dtype=np.float64).tolist()
    inp.current_acceleration = [0.0] * dofs if start_acceleration is None else np.asarray(start_acceleration, dtype=np.float64).tolist()
    inp.target_position = goal.tolist()
    inp.target_velocity = [0.0] * dofs if goal_velocity is None else np.asarray(goal_velocity, dtype=np.float64).tolist()
    inp.target_acceleration = [0.0] * dofs if goal_acceleration is None else np.asarray(goal_acceleration, dtype=np.float64).tolist()
    inp.max_velocity = vmax.tolist()
    inp.max_acceleration = amax.tolist()
    inp.max_jerk = jmax.tolist()
    inp.duration_discretization = DurationDiscretization.Discrete
    otg = Ruckig(dofs, dt)
    traj = Trajectory(dofs)
    try:
        result = otg.calculate(inp, traj)
    except RuckigError as exc:
        raise PlanningError(f"ruckig rejected the segment: {str(exc).strip()}") from None
    if result not in (Result.Working, Result.Finished):
        raise PlanningError(f"ruckig could not plan the segment: {result}")
    steps = max(int(round(traj.duration / dt)), 0)
    samples = np.array([traj.at_time(k * dt)[0] for k in range(steps + 1)], dtype=np.float64)
    samples[-1] = goal
    return samples


def plan_stop(position: np.ndarray, velocity: np.ndarray, limits: MotionLimits = MotionLimits(), dt: float = CONTROL_PERIOD,
              acceleration: np.ndarray | None = None) -> JointTrajectory:
    """The quickest jerk-limited stop from ``position`` moving at ``velocity`` (both (6,)), to rest.

    The deceleration is bounded by the limits (without speed scaling: a stop
    uses what the arm can do).  ``acceleration`` (6,): the current
    acceleration, for a stop that joins a commanded stream smoothly (default 0).
    The first sample is ``position``.
    """
    position, velocity = np.asarray(position, dtype=np.float64), np.asarray(velocity, dtype=np.float64)
    current_acceleration = np.zeros(6) if acceleration is None else np.asarray(acceleration, dtype=np.float64)
    if not np.abs(velocity).max() > 1e-9:
        return JointTrajectory(position[None].copy(), dt)
    vmax, amax, jmax = (np.array(x) for x in (limits.max_velocity, limits.max_acceleration, limits.max_jerk))
    inp = InputParameter(6)
    inp.control_interface = ControlInterface.Velocity
    inp.current_position, inp.current_velocity, inp.current_acceleration = position.tolist(), np.clip(velocity, -vmax, vmax).tolist(), np.clip(current_acceleration, -amax, amax).tolist()
    inp.target_velocity, inp.target_acceleration = [0.0] * 6, [0.0] * 6
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = vmax.tolist(), amax.tolist(), jmax.tolist()
    traj = Trajectory(6)
    try:
        Ruckig(6, dt).calculate(inp, traj)
    except RuckigError as exc:
        raise PlanningError(f"ruckig could not plan the stop: {str(exc).strip()}") from None
    steps = max(int(math.ceil(traj.duration / dt)), 1)
    return JointTrajectory(np.array([traj.at_time(min(k * dt, traj.duration))[0] for k in range(steps + 1)]), dt)


def _checked_waypoints(waypoints: np.ndarray) -> np.ndarray:
    """``waypoints`` as a (W, 6) float64 array of finite joints, radians, W >= 1.

    Raises:
        PlanningError: another shape, or a value that is not finite.
    """
    waypoints = np.asarray(waypoints, dtype=np.float64)
    if waypoints.ndim != 2 or waypoints.shape[1] != 6 or len(waypoints) < 1:
        raise PlanningError(f"waypoints must have shape (W, 6) with W >= 1, got {waypoints.shape}")
    if not np.all(np.isfinite(waypoints)):
        raise PlanningError("waypoints contain non-finite values")
    return waypoints


def plan_joint_motion(waypoints: np.ndarray, limits: MotionLimits = MotionLimits(), dt: float = CONTROL_PERIOD) -> JointTrajectory:
    """Jerk-limited joint motion from the first waypoint through the others, at rest at each.

    Args:
        waypoints: (W, 6) joint positions in radians, the first being the current joints.
        limits: velocity, acceleration and jerk limits.
        dt: sampling period, seconds.

    Raises:
        PlanningError: ruckig fails, or a waypoint is not finite.
    """
    waypoints = _checked_waypoints(waypoints)
    vmax, amax, jmax = limits.scaled()
    traj = JointTrajectory(waypoints[:1].copy(), dt)
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        traj = traj.then(JointTrajectory(_ruckig_segment(a, b, vmax, amax, jmax, dt), dt))
    return traj


#: Fractions of the via velocities :func:`plan_blended_motion` tries (0: at rest at every waypoint, as :func:`plan_joint_motion`).
BLEND_SCALES = (1.0, 0.7, 0.4, 0.0)


def via_velocities(waypoints: np.ndarray, limits: MotionLimits = MotionLimits()) -> np.ndarray:
    """Joint velocities (W, 6), rad/s, at which a blended motion passes its waypoints (W, 6), radians.

    Zero at the first and the last waypoint, and for a joint that turns back at a waypoint (or stands still on one side
    of it).  Elsewhere the joints keep their directions along the mean of their mean velocities over the two
    neighbouring segments (each timed rest to rest), scaled up together until one joint reaches its cap: the velocity it
    could reach from rest over the shorter of its two segments (with the acceleration and jerk limits), or its velocity
    limit.  The joints thus keep their proportions (the path stays near the waypoints' polyline), and each segment can
    meet the velocities at its ends.
    """
    waypoints = np.asarray(waypoints, dtype=np.float64)
    v = np.zeros_like(waypoints)
    if len(waypoints) < 3:
        return v
    vmax, amax, jmax = limits.scaled()
    d = np.diff(waypoints, axis=0)
    durations = np.array([max((len(_ruckig_segment(a, b, vmax, amax, jmax, CONTROL_PERIOD)) - 1) * CONTROL_PERIOD, CONTROL_PERIOD)
                          for a, b in zip(waypoints[:-1], waypoints[1:])])
    mean = d / durations[:, None]
    d_in, d_out = d[:-1], d[1:]
    c = amax / (2 * jmax)  # the jerk-limited distance from rest to speed v is v^2 / (2 amax) + v c
    reach = amax * (np.sqrt(c**2 + 2 * np.minimum(np.abs(d_in), np.abs(d_out)) / amax) - c)
    cap = np.minimum(vmax, reach)
    direction = np.where(d_in * d_out > 0, (mean[:-1] + mean[1:]) / 2, 0.0)
    moving = np.abs(direction) > 1e-12
    factor = np.where(moving, cap / np.where(moving, np.abs(direction), 1.0), np.inf).min(axis=1, initial=np.inf)
    v[1:-1] = direction * np.where(np.isfinite(factor), factor, 0.0)[:, None]
    return v


def _quickest_within_limits(plans: Sequence[Callable[[], JointTrajectory]], limits: MotionLimits, dt: float, what: str,
                            rest_before: bool = True, last_failure_raises: bool = False) -> JointTrajectory:
    """The quickest of several candidate plans of one motion whose samples stay within the limits (:func:`limit_ratio`).

    Args:
        plans: each builds one candidate (raising :class:`PlanningError` where it cannot).
        limits, dt: what the candidates are checked against, and their sampling period, seconds.
        what: the motion, for the error ("no motion {what} stays within the limits").
        rest_before: whether the motion starts at rest (its first samples' differences are checked from rest).
        last_failure_raises: the last candidate's failure is the error itself when no other was found (the last is the
            plan every other one relaxes: its failure says why the motion cannot be planned at all).

    Raises:
        PlanningError: no candidate could be planned within the limits.
    """
    best: JointTrajectory | None = None
    failure = ""
    for plan in plans:
        try:
            trajectory = plan()
        except PlanningError as exc:
            if last_failure_raises and best is None and plan is plans[-1]:
                raise
            failure = str(exc)
            continue
        if limit_ratio(trajectory.positions, dt, limits, rest_before=rest_before) <= 1.0 + 1e-6 and (
                best is None or trajectory.duration < best.duration):
            best = trajectory
    if best is None:
        raise PlanningError(f"no motion {what} stays within the limits ({failure or 'every plan too fast'})")
    return best


def plan_blended_motion(waypoints: np.ndarray, limits: MotionLimits = MotionLimits(), dt: float = CONTROL_PERIOD,
                        rests: Sequence[int] = (), start_velocity: np.ndarray | None = None,
                        start_acceleration: np.ndarray | None = None) -> JointTrajectory:
    """Jerk-limited joint motion from the first waypoint through the others without stopping at the inner ones.

    Each segment is time-optimal with ruckig from one waypoint's via velocity to the next's (:func:`via_velocities`,
    at zero acceleration), so velocity and acceleration are continuous at the joins and the jerk stays within its limit;
    the motion starts and ends at rest and passes every waypoint exactly at a sample.  The via velocities are tried at
    each of :data:`BLEND_SCALES` and the quickest plan is kept (the last, 0, stops at every waypoint): a blended
    motion is never slower than :func:`plan_joint_motion` through the same waypoints.  Between waypoints the joints
    need not follow straight lines: check the trajectory, not the waypoints, for collisions.

    Args:
        waypoints: (W, 6) joint positions, radians, the first being the current joints.
        limits: velocity, acceleration and jerk limits.
        dt: sampling period, seconds.
        rests: indices of inner waypoints where the motion comes to rest for an instant (a drop point: the arm still
            for the release, and on at once, without the settling and the next command a separate motion needs).
        start_velocity, start_acceleration: (6,) rad/s and rad/s^2 at the first waypoint, for a motion that goes on
            from the end of another (:func:`plan_line_into_blended`); at rest by default.  The returned trajectory
            then starts moving: check it joined to what comes before.

    Raises:
        PlanningError: a waypoint is not finite, a rest is not an inner waypoint, or ruckig fails even at rest at every
            waypoint.
    """
    waypoints = _checked_waypoints(waypoints)
    vmax, amax, jmax = limits.scaled()
    via = via_velocities(waypoints, limits)
    for k in rests:
        if not 0 < k < len(waypoints) - 1:
            raise PlanningError(f"a rest must be an inner waypoint (1 to {len(waypoints) - 2}), got {k}")
        via[k] = 0.0
    moving_start = start_velocity is not None or start_acceleration is not None

    def plan(scale: float) -> JointTrajectory:
        traj = JointTrajectory(waypoints[:1].copy(), dt)
        for k in range(len(waypoints) - 1):
            v0, a0 = (start_velocity, start_acceleration) if k == 0 else (scale * via[k], None)
            segment = _ruckig_segment(waypoints[k], waypoints[k + 1], vmax, amax, jmax, dt, v0, scale * via[k + 1], a0)
            traj = traj.then(JointTrajectory(segment, dt))
        return traj

    scales = BLEND_SCALES if np.any(via[1:-1]) else (0.0,)  # every inner waypoint at rest: one plan, whatever the scale
    return _quickest_within_limits([partial(plan, scale) for scale in scales], limits, dt, "through the waypoints (blended)",
                                   rest_before=not moving_start, last_failure_raises=True)


def finite_differences(positions: np.ndarray, dt: float, rest_before: bool = True,
                       rest_after: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Velocity, acceleration and jerk by finite differences, with the arm at rest before and after.

    For positions sampled from a motion whose jerk stays within J, the third
    difference divided by dt^3 is a weighted mean of the jerk, so it stays
    within J too (and likewise for velocity and acceleration): these bounds
    can be compared with the limits directly.  ``rest_before``/``rest_after``
    false: the samples are a part of a longer motion that is still moving at
    that end, and only the differences of the samples themselves count there.
    """
    before = np.repeat(positions[:1], 3 if rest_before else 0, axis=0)
    after = np.repeat(positions[-1:], 3 if rest_after else 0, axis=0)
    q = np.concatenate([before, positions, after])
    v = np.diff(q, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    j = np.diff(a, axis=0) / dt
    return v, a, j


def limit_ratio(positions: np.ndarray, dt: float, limits: MotionLimits, rest_before: bool = True, rest_after: bool = True) -> float:
    """How many times too fast the sampled motion is: max over joints of v/vmax, sqrt(a/amax), cbrt(j/jmax) (at rest
    before and after the samples unless told otherwise, as :func:`finite_differences`)."""
    vmax, amax, jmax = limits.scaled()
    v, a, j = finite_differences(positions, dt, rest_before, rest_after)
    ratios = [np.max(np.abs(v) / vmax, initial=0.0), np.sqrt(np.max(np.abs(a) / amax, initial=0.0)),
              np.cbrt(np.max(np.abs(j) / jmax, initial=0.0))]
    return float(max(ratios))


def plan_cartesian_path(
    kinematics: UR5Kinematics,
    q_start: np.ndarray,
    T_base_tcp_goal: np.ndarray,
    limits: MotionLimits = MotionLimits(),
    dt: float = CONTROL_PERIOD,
    linear_step: float = 0.002,
    angular_step: float = math.radians(1.0),
    max_joint_step: float = 0.1,
    tight: bool = False,
) -> JointTrajectory:
    """A straight-line TCP motion from the pose at ``q_start`` to ``T_base_tcp_goal``, from rest to rest.

    Args:
        kinematics: the arm's kinematics (with the TCP offset).
        q_start: (6,) current joints, radians.
        T_base_tcp_goal: (4, 4) goal TCP pose in the base frame.
        limits: joint velocity, acceleration and jerk limits.
        dt: sampling period, seconds.
        linear_step, angular_step, max_joint_step: as :func:`cartesian_joint_path`.
        tight: time the line up to the joints' limits: the profile along the path is also sped up until its fastest
            joint is within :data:`TIGHT_RATIO` of a limit (False: the conservative first guess, slowed only where it
            is too fast).

    Raises:
        PlanningError: a pose on the line is unreachable, or the IK branch jumps.
    """
    path = cartesian_joint_path(kinematics, q_start, T_base_tcp_goal, linear_step, angular_step, max_joint_step)
    return _time_parameterise(path, limits, dt, tight).trajectory


def cartesian_joint_path(
    kinematics: UR5Kinematics,
    q_start: np.ndarray,
    T_base_tcp_goal: np.ndarray,
    linear_step: float = 0.002,
    angular_step: float = math.radians(1.0),
    max_joint_step: float = 0.1,
) -> np.ndarray:
    """The joints (P, 6), radians, of a straight TCP line from the pose at ``q_start`` to ``T_base_tcp_goal`` at fine
    steps, one IK branch all the way (not yet timed).

    Args:
        kinematics: the arm's kinematics (with the TCP offset).
        q_start: (6,) current joints, radians.
        T_base_tcp_goal: (4, 4) goal TCP pose in the base frame.
        linear_step, angular_step: IK spacing along the line, metres and radians.
        max_joint_step: largest joint change between IK steps, radians.  A
            larger change is looked at more closely: the step is halved (up to
            :data:`REFINEMENTS` times) until every part of it is within the
            limit; near a singularity the joints move fast but continuously, so
            halving the step halves the change, while a change of IK branch
            stays as large however short the step.

    Raises:
        PlanningError: a pose on the line is unreachable, or the IK branch jumps.
    """
    q_start = np.asarray(q_start, dtype=np.float64)
    T0 = kinematics.fk(q_start)
    T1 = np.asarray(T_base_tcp_goal, dtype=np.float64)
    distance = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
    angle = float(rotation_angle(T0[:3, :3], T1[:3, :3]))
    steps = max(int(math.ceil(distance / linear_step)), int(math.ceil(angle / angular_step)), 1)

    def line_poses(u: np.ndarray) -> np.ndarray:
        """Poses (N, 4, 4) at fractions ``u`` (N,) of the line: position linear, orientation slerped."""
        poses = np.repeat(np.eye(4)[None], len(u), axis=0)
        poses[:, :3, :3] = slerp_rotation(T0[:3, :3], T1[:3, :3], u)
        poses[:, :3, 3] = T0[:3, 3] + u[:, None] * (T1[:3, 3] - T0[:3, 3])
        return poses

    s = np.linspace(0.0, 1.0, steps + 1)
    solutions = kinematics.ik(line_poses(s[1:]), q_ref=q_start)
    path = [q_start]

    def nearest(q_valid: np.ndarray, q_prev: np.ndarray) -> tuple[np.ndarray, float]:
        # the same turn as the previous joints: shift each candidate by whole turns towards it
        candidates = q_valid + np.rint((q_prev - q_valid) / (2 * np.pi)) * 2 * np.pi
        jumps = np.abs(candidates - q_prev).max(axis=1)
        best = int(np.argmin(jumps))
        return candidates[best], float(jumps[best])

    def refine(u0: float, u1: float, q_prev: np.ndarray, depth: int) -> list[np.ndarray]:
        """Joints at the midpoint and the end of the stretch [u0, u1] of the line, each within max_joint_step of the last."""
        u_mid = 0.5 * (u0 + u1)
        out = []
        for u in (u_mid, u1):
            sol = kinematics.ik(line_poses(np.array([u])), q_ref=q_prev)
            if not sol.valid[0].any():
                raise PlanningError(f"the pose at {u:.1%} of the straight line is unreachable")
            q, jump = nearest(sol.q[0][sol.valid[0]], q_prev)
            if jump > max_joint_step:
                if depth >= REFINEMENTS:
                    raise PlanningError(f"IK branch changes at {u:.1%} of the straight line ({jump:.3f} rad jump in a "
                                        f"{distance / steps / 2**depth * 1000:.2f} mm step)")
                out += refine(u - (u_mid - u0), u, q_prev, depth + 1)
                q = out[-1]
            else:
                out.append(q)
            q_prev = q
        return out

    for k in range(steps):
        valid = solutions.valid[k]
        if not valid.any():
            raise PlanningError(f"pose {k + 1} of {steps} on the straight line is unreachable")
        q, jump = nearest(solutions.q[k][valid], path[-1])
        if jump > max_joint_step:
            path += refine(s[k], s[k + 1], path[-1], 1)
        else:
            path.append(q)
    return np.array(path)


def rest_to_rest_time(start: np.ndarray, goal: np.ndarray, limits: MotionLimits = MotionLimits()) -> float:
    """Seconds of the time-optimal jerk-limited joint motion from rest at ``start`` to rest at ``goal`` (both (6,),
    radians), without sampling it."""
    vmax, amax, jmax = limits.scaled()
    inp = InputParameter(6)
    inp.current_position, inp.target_position = np.asarray(start, dtype=np.float64).tolist(), np.asarray(goal, dtype=np.float64).tolist()
    inp.current_velocity = inp.current_acceleration = inp.target_velocity = inp.target_acceleration = [0.0] * 6
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = vmax.tolist(), amax.tolist(), jmax.tolist()
    traj = Trajectory(6)
    try:
        Ruckig(6, CONTROL_PERIOD).calculate(inp, traj)
    except RuckigError as exc:
        raise PlanningError(f"ruckig rejected the segment: {str(exc).strip()}") from None
    return float(traj.duration)


#: Turns about the vertical (radians) :func:`quickest_turn` tries: every 15 degrees.
TURNS = tuple(np.radians(np.arange(-180, 180, 15)))


def quickest_turn(kinematics: UR5Kinematics, q_from: np.ndarray, T_base_tcp_goal: np.ndarray, q_next: np.ndarray | None,
                  limits: MotionLimits = MotionLimits(), turns: Sequence[float] = TURNS) -> tuple[np.ndarray, float]:
    """The joints (6,), radians, at the goal pose turned about the vertical through its TCP, and the turn (radians),
    that make the way from ``q_from`` to it and on to ``q_next`` (None: none) quickest, each leg timed rest to rest.

    For a pose where the turn about the vertical does not matter (a drop over a bin: the tool's yaw is free), the
    wrist then need not undo on the way on what it kept on the way there.  The turns tried are ``turns`` (0, the
    pose as given, among them by default); of each, the IK solution nearest ``q_from``.

    Raises:
        PlanningError: no turn of the pose is in reach.
    """
    T = np.asarray(T_base_tcp_goal, dtype=np.float64)
    angles = np.asarray(turns, dtype=np.float64)
    c, s = np.cos(angles), np.sin(angles)
    Rz = np.zeros((len(angles), 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, -s, s, c, 1.0
    poses = np.repeat(T[None], len(angles), axis=0)
    poses[:, :3, :3] = Rz @ T[:3, :3]
    solutions = kinematics.ik(poses, q_ref=q_from)
    best: tuple[float, np.ndarray, float] | None = None
    for k, angle in enumerate(angles):
        if not solutions.valid[k].any():
            continue
        candidates = solutions.q[k][solutions.valid[k]]
        candidates = candidates + np.rint((q_from - candidates) / (2 * np.pi)) * 2 * np.pi  # the turn nearest q_from
        candidates = candidates[np.all((candidates >= np.array(UR5.joint_lower)) & (candidates <= np.array(UR5.joint_upper)), axis=1)]
        if len(candidates) == 0:
            continue
        q = candidates[int(np.argmin(np.abs(candidates - q_from).max(axis=1)))]
        time = rest_to_rest_time(q_from, q, limits) + (rest_to_rest_time(q, q_next, limits) if q_next is not None else 0.0)
        if best is None or time < best[0] - 1e-9:
            best = (time, q, float(angle))
    if best is None:
        raise PlanningError(f"the pose at {np.round(T[:3, 3], 3).tolist()} m is out of reach at every turn about the vertical")
    return best[1], best[2]


#: Fractions of the peak speed a line reaches from rest to rest at which :func:`plan_line_into_blended` tries to leave it
#: (and :func:`plan_joints_into_line` to enter it); at rest is always tried too.
LINE_EXIT_FRACTIONS = (1.25, 1.0, 0.75, 0.5)


def plan_line_into_blended(
    line_path: np.ndarray,
    waypoints: np.ndarray,
    limits: MotionLimits = MotionLimits(),
    dt: float = CONTROL_PERIOD,
    rests: Sequence[int] = (),
) -> JointTrajectory:
    """A straight TCP line from rest (a lift from the grasp) that flows, without stopping, into a blended joint motion
    through ``waypoints`` to rest, in one trajectory.

    The line (its joints from :func:`cartesian_joint_path`, timed up to the limits) is left at a fraction of the peak
    speed it reaches from rest to rest and at its acceleration there, and the joint motion (:func:`plan_blended_motion`) starts from that state, so velocity and
    acceleration are continuous at the join.  Each of :data:`LINE_EXIT_FRACTIONS` is tried and the quickest plan within
    the limits is kept (at rest at the line's end is tried too: never slower than the two motions one after the other).
    Along the line the TCP is exactly on it; past its end the joints go on where the velocity carries them first, so
    check the whole trajectory for collisions.

    Args:
        line_path: (P, 6) joints, radians, of the line at fine steps (:func:`cartesian_joint_path`), the first
            being the current joints, at rest.
        waypoints: (W, 6) joints, radians, the joint motion passes after the line, the last one at rest.
        limits: velocity, acceleration and jerk limits.
        dt: sampling period, seconds.
        rests: indices into ``waypoints`` of those where the motion comes to rest for an instant.

    Raises:
        PlanningError: a waypoint is not finite, or no plan stays within the limits.
    """
    waypoints = np.asarray(waypoints, dtype=np.float64)
    path = np.asarray(line_path, dtype=np.float64)
    if waypoints.ndim != 2 or waypoints.shape[1] != 6 or len(waypoints) < 1:
        raise PlanningError(f"waypoints after the line must have shape (W, 6) with W >= 1, got {waypoints.shape}")
    if path.ndim != 2 or path.shape[1] != 6 or len(path) < 1:
        raise PlanningError(f"the line's joints must have shape (P, 6) with P >= 1, got {path.shape}")
    at_rest = _time_parameterise(path, limits, dt, tight=True)

    def plan(fraction: float) -> JointTrajectory:
        line = _time_parameterise(path, limits, dt, tight=True, end_rate=fraction * at_rest.peak_rate) if fraction else at_rest
        moving = fraction > 0.0 and len(line.trajectory.positions) > 1
        after = plan_blended_motion(np.concatenate([line.trajectory.end[None], waypoints]), limits, dt,
                                    rests=[k + 1 for k in rests],
                                    start_velocity=line.end_velocity if moving else None,
                                    start_acceleration=line.end_acceleration if moving else None)
        return line.trajectory.then(after)

    return _quickest_within_limits([partial(plan, f) for f in (*LINE_EXIT_FRACTIONS, 0.0)], limits, dt,
                                   "from the line into the waypoints")


def plan_joints_into_line(
    q_start: np.ndarray,
    line_path: np.ndarray,
    limits: MotionLimits = MotionLimits(),
    dt: float = CONTROL_PERIOD,
) -> JointTrajectory:
    """A jerk-limited joint motion from rest at ``q_start`` that comes into a straight TCP line (an approach from the
    pre-grasp) at speed, and the line to rest, in one trajectory.

    The mirror of :func:`plan_line_into_blended`: the line (timed up to the limits) is entered at a fraction of the
    peak speed it reaches from rest to rest and at its acceleration there, and the joint motion (ruckig, time-optimal) ends in that state at the
    line's first joints, so velocity and acceleration are continuous at the join.  Each of
    :data:`LINE_EXIT_FRACTIONS` is tried and the quickest plan within the limits is kept (at rest at the line's start
    is tried too: never slower than the two motions one after the other).  Along the line the TCP is exactly on it;
    before it the joint motion arrives along the line's direction, so check the whole trajectory for collisions.

    Args:
        q_start: (6,) current joints, radians, at rest.
        line_path: (P, 6) joints, radians, of the line at fine steps (:func:`cartesian_joint_path`), ending at rest.
        limits: velocity, acceleration and jerk limits.
        dt: sampling period, seconds.

    Raises:
        PlanningError: malformed joints, or no plan stays within the limits.
    """
    q_start = np.asarray(q_start, dtype=np.float64)
    path = np.asarray(line_path, dtype=np.float64)
    if q_start.shape != (6,) or not np.all(np.isfinite(q_start)):
        raise PlanningError(f"the start must be 6 finite joints, got {q_start.tolist()}")
    if path.ndim != 2 or path.shape[1] != 6 or len(path) < 1 or not np.all(np.isfinite(path)):
        raise PlanningError(f"the line's joints must be finite, of shape (P, 6) with P >= 1, got {path.shape}")
    vmax, amax, jmax = limits.scaled()
    at_rest = _time_parameterise(path, limits, dt, tight=True)

    def plan(fraction: float) -> JointTrajectory:
        line = _time_parameterise(path, limits, dt, tight=True, start_rate=fraction * at_rest.peak_rate) if fraction else at_rest
        moving = fraction > 0.0 and len(line.trajectory.positions) > 1
        before = _ruckig_segment(q_start, path[0], vmax, amax, jmax, dt,
                                 goal_velocity=line.start_velocity if moving else None,
                                 goal_acceleration=line.start_acceleration if moving else None)
        return JointTrajectory(before, dt).then(line.trajectory)

    return _quickest_within_limits([partial(plan, f) for f in (*LINE_EXIT_FRACTIONS, 0.0)], limits, dt, "into the line")


#: How near its limits (the ratio of :func:`limit_ratio`) a ``tight`` Cartesian timing brings the fastest joint.
TIGHT_RATIO = 0.97


@dataclass(frozen=True)
class TimedPath:
    """A joint path timed along its arc length (:func:`_time_parameterise`).

    Attributes:
        trajectory: the samples.
        end_velocity, end_acceleration: (6,) rad/s and rad/s^2 at the last sample (zero for a path timed to rest).
        start_velocity, start_acceleration: (6,) the same at the first sample (zero for a path timed from rest).
        peak_rate: the highest speed along the path's arc length, joint-space radians per second.
    """

    trajectory: JointTrajectory
    end_velocity: np.ndarray
    end_acceleration: np.ndarray
    start_velocity: np.ndarray
    start_acceleration: np.ndarray
    peak_rate: float


def _time_parameterise(path: np.ndarray, limits: MotionLimits, dt: float, tight: bool = False, end_rate: float = 0.0,
                       start_rate: float = 0.0) -> TimedPath:
    """Follow a dense joint path (P, 6) with a jerk-limited profile of its arc length, slowed until within limits (and,
    ``tight``, sped up until within :data:`TIGHT_RATIO` of them).  ``end_rate``: the path is left at that speed along
    its arc length (joint-space radians per second, at most the profile's speed limit; 0: at rest), at zero
    acceleration along the path, for a motion that goes on from there; ``start_rate`` likewise: the path is entered at
    that speed (from a motion that came into it); the limits are then checked on the samples themselves at that end."""
    from scipy.interpolate import CubicSpline

    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    if seg.sum() < 1e-12:
        return TimedPath(JointTrajectory(path[:1].copy(), dt), np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6), 0.0)
    u = np.concatenate([[0.0], np.cumsum(seg)])
    spline = CubicSpline(u, path, axis=0)
    vmax, amax, jmax = limits.scaled()
    # along the arc length every joint moves at most 1 rad per unit, so these are safe first guesses
    profile_limits = np.array([vmax.min(), amax.min(), jmax.min()])
    within: TimedPath | None = None
    # a speed at an end that the path cannot take is given up on sooner: slowing the profile does not help it
    for _ in range(8 if end_rate == start_rate == 0.0 else 4):
        rate, entry = min(end_rate, profile_limits[0]), min(start_rate, profile_limits[0])
        s_samples = _ruckig_segment(np.array([0.0]), np.array([u[-1]]), *profile_limits[:, None], dt, start_velocity=np.array([entry]),
                                    goal_velocity=np.array([rate]))[:, 0]
        positions = spline(np.clip(s_samples, 0.0, u[-1]))
        positions[0], positions[-1] = path[0], path[-1]
        ratio = limit_ratio(positions, dt, limits, rest_before=entry == 0.0, rest_after=rate == 0.0)
        if ratio <= 1.0:
            # the joints' velocity and acceleration at the ends, at the rates there and zero acceleration along the path
            within = TimedPath(JointTrajectory(positions, dt), spline(u[-1], 1) * rate, spline(u[-1], 2) * rate**2,
                               spline(0.0, 1) * entry, spline(0.0, 2) * entry**2, float(np.abs(np.diff(s_samples)).max(initial=0.0) / dt))
            if not tight or ratio >= TIGHT_RATIO:
                return within
        profile_limits = profile_limits / np.array([ratio, ratio**2, ratio**3]) * 0.98
    if within is not None:
        return within
    raise PlanningError(f"could not time the Cartesian path within the joint limits (still {ratio:.2f} times too fast)")
