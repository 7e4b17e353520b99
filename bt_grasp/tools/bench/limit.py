"""The limit of an attempt: a lower bound on the time its arm and gripper need, at the hardware's published limits.

The bench records, for every attempt, what its arm and gripper did
(:class:`~bt_grasp.tools.bench.recording.MotionRecorder`: the joint samples of every trajectory the arm
executed, as far as it executed them, and every gripper command with the
opening it started and ended at), and :func:`attempt_limit` turns that into
the time the same attempt would need if

* the arm went through **the same joint positions, in the same order**
  (every executed sample at 125 Hz: the poses of its joint motions and of its
  straight lines), at the UR5's own limits (:data:`bt_grasp.specs.UR5`:
  ``max_velocity``, the published 180 deg/s, and the ``max_acceleration`` and
  ``max_jerk`` the safety envelope uses; the cell's ``speed_scaling`` is not
  applied), **with no stop between them**, except where the attempt needed the
  arm still (a *rest*, below);
* the gripper moved each opening it moved **at its rated speed**
  (``ROBOTIQ_2F140.speed_max``), and only the gripper actions that ran while
  the arm stood still count (one that ran while the arm moved is hidden
  behind the motion);
* sensing and computation took no time (at the limit they run while the arm
  moves; the bench's measured attempt counts them, see
  :mod:`bt_grasp.tools.bench.timeline`).

**Rests.** The arm's samples are cut into *legs* at every pause between two
trajectories in which the gripper acted (a serial gripper action) or the
camera took a frame: there the attempt needed the arm at rest, so the bound
has it start and end each leg at rest (velocity and acceleration zero).
Within a leg it may pass every sample with any velocity.

**Why it is a lower bound** (every motion through a leg's samples that
respects the limits takes at least :func:`leg_limit`): the leg's bound is the
larger of two bounds, each a property of every such motion.

1. *Per joint* (:func:`joint_limit`).  Where a joint's sample sequence turns
   back (a local extreme of the sequence), any motion through the samples has
   an instant of zero velocity of that joint at or beyond that extreme (the
   extreme of the motion over the interval between the neighbouring turns),
   and those instants are in order.  Between two of them the joint covers at
   least the distance between the turns, starting and ending at zero
   velocity.  Its velocity ``t`` seconds after the start is then at most
   ``min(V, g_s(t), g_e(T - t))``, where ``g`` is how fast it can be after
   ``t`` seconds from zero velocity: ``A t`` with any acceleration (a turn),
   ``J t^2 / 2`` up to ``A / J`` and ``A t - A^2 / 2J`` after with zero
   acceleration (the start or end of a leg).  The stretch takes at least the
   ``T`` at which that envelope's area is the distance; a stretch that starts
   and ends at rest (a joint that does not turn within the leg) takes exactly
   ruckig's time-optimal rest-to-rest time instead (the jerk-limited optimum
   ruckig computes).  The joint's stretches add up; the leg takes at least
   the slowest joint's sum.
2. *Synchronised* (:func:`path_limit`).  All joints reach sample ``k`` at the
   same instant ``t_k``.  From sample ``k`` to ``k + 1`` the arm needs at least
   ``max_i |dq_i| / V_i``; and ``t_k`` is at least the time joint ``i`` needs to
   travel, from rest, the path length it has travelled by sample ``k``
   (``|v| <= min(V, g_rest(t))``), for every joint; likewise from ``k`` to the
   end.  The leg takes at least ``max_k`` of the two sides' sum.

A single rest-to-rest move is then exactly ruckig's time for it; a sequence
of samples is never slower than ruckig's time stopping at each; and since the
arm executed the samples within the same limits (the envelope checked every
trajectory), the bound is never more than the time the arm really moved.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_grasp.specs import ROBOTIQ_2F140, UR5, Robotiq2F140Spec, UR5Spec

#: Joint changes smaller than this, radians, are not a move (samples of an arm at rest).
STILL = 1e-9
#: Bisection steps of the inverses below (each halves the bracket: 60 steps reach a double's precision).
BISECTIONS = 60


@dataclass(frozen=True)
class JointLimits:
    """One joint's limits, with ruckig's names: rad/s, rad/s^2, rad/s^3."""

    max_velocity: float
    max_acceleration: float
    max_jerk: float

    def __post_init__(self) -> None:
        for name in ("max_velocity", "max_acceleration", "max_jerk"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number above 0, got {value!r}")


def arm_limits(spec: UR5Spec = UR5) -> tuple[JointLimits, ...]:
    """Each joint's limits from the arm's figures (``spec``: velocity published, acceleration and jerk the envelope's)."""
    return tuple(JointLimits(v, a, j) for v, a, j in zip(spec.max_velocity, spec.max_acceleration, spec.max_jerk))


def _travel(t: np.ndarray, lim: JointLimits, rest: np.ndarray) -> np.ndarray:
    """The farthest a joint travels in ``t`` s (array) from an instant of zero velocity, radians: the area over [0, t] of the
    fastest it can move ``s`` s after it, ``min(V, A s)`` with any acceleration, ``min(V, J s^2 / 2)`` up to ``A / J`` and
    ``min(V, A s - A^2 / 2J)`` after from rest (zero acceleration too, where ``rest``)."""
    v, a, j = lim.max_velocity, lim.max_acceleration, lim.max_jerk
    t = np.maximum(t, 0.0)
    # free: A t^2 / 2 until it reaches V at V / A, then V per second
    tv_free = v / a
    free = np.where(t <= tv_free, a * t * t / 2, v * v / (2 * a) + v * (t - tv_free))
    # from rest: J t^3 / 6 until A / J, then A t - A^2 / 2J until it reaches V at tv, then V per second
    ta = a / j
    if v <= a * a / (2 * j):  # the velocity limit is reached in the first jerk phase
        tv = math.sqrt(2 * v / j)
        at_tv = j * tv**3 / 6
        rest_area = np.where(t <= tv, j * t**3 / 6, at_tv + v * (t - tv))
    else:
        tv = v / a + a / (2 * j)

        def ramp(s: np.ndarray | float) -> np.ndarray | float:
            return a**3 / (6 * j * j) + a / 2 * (s * s - ta * ta) - a * a / (2 * j) * (s - ta)

        rest_area = np.where(t <= ta, j * t**3 / 6, np.where(t <= tv, ramp(t), ramp(tv) + v * (t - tv)))
    return np.where(rest, rest_area, free)


def _invert(f: Any, target: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The smallest ``t`` in [0, hi] with ``f(t) >= target`` (``f`` increasing, elementwise), from below: the lower end of the
    last bracket, so never more than the exact inverse."""
    lo = np.zeros_like(target)
    hi = np.array(hi, dtype=np.float64)
    for _ in range(BISECTIONS):
        mid = (lo + hi) / 2
        short = f(mid) < target
        lo, hi = np.where(short, mid, lo), np.where(short, hi, mid)
    return lo


def _rise_time(c: np.ndarray, lim: JointLimits, rest: np.ndarray) -> np.ndarray:
    """How soon a joint can be moving at ``c`` <= V (array) after an instant of zero velocity, from rest where ``rest``
    (see :func:`_travel`), seconds."""
    v, a, j = lim.max_velocity, lim.max_acceleration, lim.max_jerk
    c = np.clip(c, 0.0, v)
    from_rest = np.where(c <= a * a / (2 * j), np.sqrt(2 * c / j), (c + a * a / (2 * j)) / a)
    return np.where(rest, from_rest, c / a)


def stretch_time(distance: np.ndarray, lim: JointLimits, rest_start: np.ndarray, rest_end: np.ndarray) -> np.ndarray:
    """The least time, seconds, for a joint to travel ``distance`` radians (array) between two instants of zero velocity,
    each at rest (zero acceleration too) where ``rest_start`` / ``rest_end``: the ``T`` at which the area under
    ``min(V, reach from the start, reach back from the end)`` is the distance.

    The envelope rises to a peak ``c`` and falls back: rising takes ``t_s(c)`` and falling ``t_e(c)``, covering
    ``travel(t_s) + travel(t_e)``; past ``c = V`` it cruises.  ``c`` is found by bisection and its lower end kept, so the
    time is never more than the envelope's."""
    distance = np.abs(np.asarray(distance, dtype=np.float64))
    v = lim.max_velocity

    def covered(c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ts, te = _rise_time(c, lim, rest_start), _rise_time(c, lim, rest_end)
        return _travel(ts, lim, rest_start) + _travel(te, lim, rest_end), ts + te

    full, full_time = covered(np.full_like(distance, v))
    lo, hi = np.zeros_like(distance), np.full_like(distance, v)
    for _ in range(BISECTIONS):
        mid = (lo + hi) / 2
        short = covered(mid)[0] < distance
        lo, hi = np.where(short, mid, lo), np.where(short, hi, mid)
    return np.where(distance >= full, full_time + (distance - full) / v, covered(lo)[1])


def rest_to_rest_time(distance: float, lim: JointLimits) -> float:
    """ruckig's time-optimal time for one joint to move ``distance`` radians from rest to rest (velocity and acceleration
    zero at both ends), seconds."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory

    if abs(distance) <= STILL:
        return 0.0
    inp = InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [abs(float(distance))]
    inp.current_velocity = inp.current_acceleration = inp.target_velocity = inp.target_acceleration = [0.0]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [lim.max_velocity], [lim.max_acceleration], [lim.max_jerk]
    trajectory = Trajectory(1)
    result = Ruckig(1).calculate(inp, trajectory)
    if result not in (Result.Working, Result.Finished):
        raise ValueError(f"ruckig could not time a rest-to-rest move of {distance!r} rad: {result}")
    return float(trajectory.duration)


def turning_points(x: np.ndarray) -> np.ndarray:
    """The values of a joint's sample sequence ``x`` (N,) where it turns back, with its first and last: (M,), M >= 1."""
    x = np.asarray(x, dtype=np.float64)
    steps = np.diff(x)
    moving = np.abs(steps) > STILL
    if not moving.any():
        return x[:1].copy()
    kept = np.concatenate([[x[0]], x[1:][moving]])
    direction = np.sign(np.diff(kept))
    turns = np.nonzero(direction[1:] != direction[:-1])[0] + 1
    return kept[np.concatenate([[0], turns, [len(kept) - 1]])]


def joint_limit(x: np.ndarray, lim: JointLimits) -> float:
    """Bound 1 for one joint: the least time, seconds, for it to pass through its samples ``x`` (N,) radians in order,
    starting and ending at rest, never stopping but where it turns back (see the module's docstring)."""
    points = turning_points(x)
    distances = np.abs(np.diff(points))
    if len(distances) == 0:
        return 0.0
    if len(distances) == 1:
        return rest_to_rest_time(float(distances[0]), lim)
    rest_start = np.zeros(len(distances), dtype=bool)
    rest_end = np.zeros(len(distances), dtype=bool)
    rest_start[0] = rest_end[-1] = True
    times = stretch_time(distances, lim, rest_start, rest_end)
    return float(times.sum())


def path_limit(q: np.ndarray, limits: Sequence[JointLimits]) -> float:
    """Bound 2: the least time, seconds, for all joints to pass through the samples ``q`` (N, J) radians together, in
    order, from rest to rest (see the module's docstring)."""
    q = np.asarray(q, dtype=np.float64)
    if len(q) < 2:
        return 0.0
    vmax = np.array([lim.max_velocity for lim in limits])
    steps = np.abs(np.diff(q, axis=0))  # (N-1, J)
    step_time = (steps / vmax).max(axis=1)  # (N-1,)
    travelled = np.concatenate([np.zeros((1, q.shape[1])), np.cumsum(steps, axis=0)])  # (N, J) path length of each joint so far
    left = travelled[-1] - travelled
    rest = np.ones(len(q), dtype=bool)
    from_start = np.zeros(len(q))
    to_end = np.zeros(len(q))
    for i, lim in enumerate(limits):
        hi = travelled[-1, i] / lim.max_velocity + 2 * (lim.max_velocity / lim.max_acceleration + lim.max_acceleration / lim.max_jerk) + 1.0
        hi_all = np.full(len(q), hi)
        from_start = np.maximum(from_start, _invert(lambda t, lim=lim: _travel(t, lim, rest), travelled[:, i], hi_all))
        to_end = np.maximum(to_end, _invert(lambda t, lim=lim: _travel(t, lim, rest), left[:, i], hi_all))
    # t_k >= t_{k-1} + step_{k-1}, and t_k >= the time from rest to sample k, for every joint; likewise towards the end
    forward = from_start.copy()
    for k in range(1, len(q)):
        forward[k] = max(forward[k], forward[k - 1] + step_time[k - 1])
    backward = to_end.copy()
    for k in range(len(q) - 2, -1, -1):
        backward[k] = max(backward[k], backward[k + 1] + step_time[k])
    return float((forward + backward).max())


def leg_limit(q: np.ndarray, limits: Sequence[JointLimits] | None = None) -> float:
    """The least time, seconds, for the arm to pass through the joint samples ``q`` (N, 6) radians in order, from rest to
    rest, with no stop between (the larger of :func:`joint_limit`'s slowest joint and :func:`path_limit`)."""
    limits = arm_limits() if limits is None else tuple(limits)
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != len(limits) or not np.all(np.isfinite(q)):
        raise ValueError(f"joint samples must be a finite (N, {len(limits)}) array, got shape {q.shape}")
    if len(q) < 2:
        return 0.0
    per_joint = max(joint_limit(q[:, i], lim) for i, lim in enumerate(limits))
    return max(per_joint, path_limit(q, limits))


@dataclass
class ArmMotion:
    """One trajectory the arm executed: its samples, as far as it went.

    Attributes:
        start: the cell's clock when it was sent, seconds.
        positions: (K, 6) the samples it executed, radians.
        end: the cell's clock when the arm reported it over (arrived, stopped, or a protective stop), seconds.
    """

    start: float
    positions: np.ndarray
    end: float


@dataclass
class GripperAction:
    """One gripper command, as it ran.

    Attributes:
        start, end: the cell's clock when it was sent and when the gripper reported it over, seconds.
        opening_start, opening_end: the measured opening at those times, metres.
    """

    start: float
    end: float
    opening_start: float
    opening_end: float

    @property
    def travel(self) -> float:
        """How far the fingers moved, metres (0 for an opening the gripper could not read)."""
        moved = abs(self.opening_end - self.opening_start)
        return moved if math.isfinite(moved) else 0.0


@dataclass(frozen=True)
class AttemptLimit:
    """The limit of one attempt (:func:`attempt_limit`), seconds.

    Attributes:
        arm_s: the arm's legs at its limits, with no stop but the rests.
        gripper_s: the gripper actions that ran with the arm still, at the rated speed.
        legs: how many legs the arm's samples were cut into.
    """

    arm_s: float
    gripper_s: float
    legs: int

    @property
    def total_s(self) -> float:
        return self.arm_s + self.gripper_s


def _still_between(motions: Sequence[ArmMotion], t0: float, t1: float) -> bool:
    """Whether no arm motion ran at any time in (t0, t1)."""
    return not any(m.start < t1 - 1e-9 and m.end > t0 + 1e-9 for m in motions)


def attempt_limit(motions: Sequence[ArmMotion], gripper: Sequence[GripperAction], frames: Sequence[float] = (),
                  arm: UR5Spec = UR5, hand: Robotiq2F140Spec = ROBOTIQ_2F140) -> AttemptLimit:
    """The limit of an attempt from what its arm and gripper did (see the module's docstring).

    Args:
        motions: the arm's trajectories, in the order it executed them.
        gripper: the gripper's commands, in order.
        frames: the times the camera took the frames the attempt used, seconds of the cell's clock.
        arm, hand: the hardware's figures.
    """
    limits = arm_limits(arm)
    serial = [g for g in gripper if _still_between(motions, g.start, g.end)]
    rests = [g.start for g in serial] + [t for t in frames if _still_between(motions, t, t)]
    legs: list[list[np.ndarray]] = [[]]
    previous_end = -math.inf
    for motion in motions:
        if legs[-1] and any(previous_end - 1e-9 <= t <= motion.start + 1e-9 for t in rests):
            legs.append([])
        legs[-1].append(np.asarray(motion.positions, dtype=np.float64))
        previous_end = motion.end
    arm_s = sum(leg_limit(np.concatenate(leg), limits) for leg in legs if leg)
    gripper_s = sum(g.travel for g in serial) / hand.speed_max
    return AttemptLimit(arm_s, gripper_s, sum(1 for leg in legs if leg))
