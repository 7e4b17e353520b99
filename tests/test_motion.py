"""Trajectories: ruckig joint motion, straight Cartesian segments, and the safety envelope (property-based)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from bt_grasp.collision import tcp_in_flange_frame
from bt_grasp.kinematics import UR5Kinematics
from bt_grasp.motion import (
    CONTROL_PERIOD,
    EnvelopeViolation,
    JointTrajectory,
    MotionLimits,
    PlanningError,
    SafetyEnvelope,
    cartesian_joint_path,
    finite_differences,
    limit_ratio,
    plan_blended_motion,
    plan_cartesian_path,
    plan_joint_motion,
    plan_joints_into_line,
    plan_line_into_blended,
    quickest_turn,
    rest_to_rest_time,
    via_velocities,
)

HOME = np.array([0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0])
KIN = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())
ENVELOPE = SafetyEnvelope(kinematics=KIN)


def test_joint_motion_reaches_each_waypoint_within_limits():
    waypoints = np.stack([HOME, HOME + [0.6, 0.3, -0.4, 0.2, 0.1, -1.0], HOME])
    traj = plan_joint_motion(waypoints)
    assert np.array_equal(traj.start, HOME) and np.array_equal(traj.end, HOME)
    assert limit_ratio(traj.positions, traj.dt, MotionLimits()) <= 1 + 1e-6
    passes = np.abs(traj.positions - waypoints[1]).max(axis=1).min()
    assert passes < 1e-9  # it stops exactly at the middle waypoint
    ENVELOPE.check(traj, current=HOME)


def test_joint_motion_is_time_optimal_for_one_joint():
    # a long move of one joint: cruise at vmax, so duration ~ distance / vmax + vmax / amax + amax / jmax
    goal = HOME.copy()
    goal[0] += 3.0
    traj = plan_joint_motion(np.stack([HOME, goal]))
    vmax, amax, jmax = 2 * np.pi / 2, 8.0, 80.0
    ideal = 3.0 / vmax + vmax / amax + amax / jmax
    assert ideal - 1e-9 <= traj.duration <= ideal + 2 * CONTROL_PERIOD


def test_speed_scaling_slows_the_motion():
    goal = HOME + 0.5
    fast = plan_joint_motion(np.stack([HOME, goal]))
    slow = plan_joint_motion(np.stack([HOME, goal]), MotionLimits(speed_scaling=0.25))
    assert slow.duration > 3.5 * fast.duration


def test_bad_waypoints_are_planning_errors():
    with pytest.raises(PlanningError, match="non-finite"):
        plan_joint_motion(np.stack([HOME, HOME * np.nan]))
    with pytest.raises(PlanningError, match="shape"):
        plan_joint_motion(np.zeros((2, 5)))
    with pytest.raises(ValueError, match="speed_scaling"):
        MotionLimits(speed_scaling=0.0)


def test_cartesian_segment_is_a_straight_line_within_limits():
    start = KIN.fk(HOME)
    goal = start.copy()
    goal[:3, 3] += [0.05, -0.08, -0.12]
    traj = plan_cartesian_path(KIN, HOME, goal)
    tcp = KIN.fk(traj.positions)[:, :3, 3]
    direction = (goal[:3, 3] - start[:3, 3]) / np.linalg.norm(goal[:3, 3] - start[:3, 3])
    off_line = np.linalg.norm(np.cross(tcp - start[:3, 3], direction), axis=1)
    assert off_line.max() < 1e-6
    np.testing.assert_allclose(KIN.fk(traj.end), goal, atol=1e-9)
    assert limit_ratio(traj.positions, traj.dt, MotionLimits()) <= 1.0
    ENVELOPE.check(traj, current=HOME)


def test_a_tight_cartesian_segment_is_as_straight_within_the_limits_and_no_slower():
    start = KIN.fk(HOME)
    goal = start.copy()
    goal[:3, 3] += [0.0, 0.05, -0.2]
    conservative, tight = plan_cartesian_path(KIN, HOME, goal), plan_cartesian_path(KIN, HOME, goal, tight=True)
    assert tight.duration <= conservative.duration
    assert 0.97 <= limit_ratio(tight.positions, tight.dt, MotionLimits()) <= 1.0  # brought up to the limits
    tcp = KIN.fk(tight.positions)[:, :3, 3]
    direction = (goal[:3, 3] - start[:3, 3]) / np.linalg.norm(goal[:3, 3] - start[:3, 3])
    assert np.linalg.norm(np.cross(tcp - start[:3, 3], direction), axis=1).max() < 1e-6
    ENVELOPE.check(tight, current=HOME)


def test_cartesian_segment_to_an_unreachable_pose_fails():
    goal = KIN.fk(HOME)
    goal[:3, 3] = [1.5, 0.0, 0.3]
    with pytest.raises(PlanningError, match="unreachable"):
        plan_cartesian_path(KIN, HOME, goal)


def test_cartesian_segment_refuses_an_ik_branch_jump():
    # a straight line from one wrist branch's pose to a pose only the other branch reaches smoothly
    q = np.array([0.0, -1.2, 1.2, -1.5, 0.02, 0.0])
    goal = KIN.fk(np.array([0.0, -1.2, 1.2, -1.5, -0.02, 0.0]))
    goal[:3, :3] = KIN.fk(np.array([0.0, -1.2, 1.2, -1.5, -0.3, 2.5]))[:3, :3]
    with pytest.raises(PlanningError):
        plan_cartesian_path(KIN, q, goal, max_joint_step=0.05)


def test_a_fast_but_continuous_wrist_near_its_singularity_is_followed_with_shorter_steps():
    # q5 near 0: on 2 mm steps the wrist turns 0.103 rad, just over the limit; on 1 mm steps half that
    q = np.array([3.0274, -1.4569, 1.321, -1.9703, -0.0068, 0.0])
    goal = KIN.fk(q)
    goal[:3, 3] += 0.08 * np.array([-0.9743, -0.1995, -0.1043])
    trajectory = plan_cartesian_path(KIN, q, goal)
    ENVELOPE.check(trajectory, current=q)
    assert np.allclose(KIN.fk(trajectory.end), goal, atol=1e-6)
    tcp = KIN.fk(trajectory.positions)[:, :3, 3]
    off_line = np.linalg.norm(np.cross(tcp - tcp[0], goal[:3, 3] - tcp[0]), axis=1) / np.linalg.norm(goal[:3, 3] - tcp[0])
    assert off_line.max() < 2e-3  # still the straight line between the IK samples


def test_a_wrist_flip_is_refused_however_short_the_step():
    q = np.array([2.7352, -1.4713, 1.3312, -1.8065, -0.0419, 0.0])  # the line passes through q5 = 0: q4 and q6 swap by pi
    goal = KIN.fk(q)
    goal[:3, 3] += 0.08 * np.array([0.0834, -0.6609, 0.7459])
    with pytest.raises(PlanningError, match=r"IK branch changes at .* mm step\)"):
        plan_cartesian_path(KIN, q, goal)


# ------------------------------------------------------------ blended motion
#: How close (radians, every joint) a blended motion passes each waypoint: ruckig ends each segment exactly on a sample.
WAYPOINT_TOLERANCE = 1e-9


def _waypoint_samples(traj: JointTrajectory, waypoints: np.ndarray) -> list[int]:
    """The sample of ``traj`` nearest each waypoint, searching forward from the previous one's."""
    found, start = [], 0
    for w in waypoints:
        gaps = np.abs(traj.positions[start:] - w).max(axis=1)
        k = start + int(np.argmin(gaps))
        assert gaps[k - start] <= WAYPOINT_TOLERANCE, f"the motion passes {gaps[k - start]:.3g} rad from waypoint {w.round(3).tolist()}"
        found.append(k)
        start = k
    return found


@settings(max_examples=60, deadline=None)
@given(steps=arrays(np.float64, st.tuples(st.integers(1, 5), st.just(6)), elements=st.floats(-0.8, 0.8)),
       scaling=st.sampled_from([1.0, 0.5, 0.25]))
def test_a_blended_motion_passes_every_waypoint_in_order_within_the_limits_from_rest_to_rest(steps, scaling):
    waypoints = np.concatenate([HOME[None], HOME + np.cumsum(steps, axis=0)])
    limits = MotionLimits(speed_scaling=scaling)
    traj = plan_blended_motion(waypoints, limits)
    assert np.array_equal(traj.start, waypoints[0]) and np.abs(traj.end - waypoints[-1]).max() <= WAYPOINT_TOLERANCE
    samples = _waypoint_samples(traj, waypoints)
    assert samples == sorted(samples)
    assert limit_ratio(traj.positions, traj.dt, limits) <= 1 + 1e-6  # with rest before the first sample and after the last
    v = traj.velocities()
    vmax, amax, _ = limits.scaled()
    # at rest at both ends: the first and last central differences are at most what one period of the acceleration limit gives
    assert np.all(np.abs(v[[0, -1]]) <= amax * traj.dt)
    assert traj.duration <= plan_joint_motion(waypoints, limits).duration + 1e-9  # never slower than stopping at each waypoint


def test_a_blended_motion_along_a_line_of_waypoints_does_not_stop_at_them():
    waypoints = HOME + np.linspace(0.0, 1.0, 5)[:, None] * np.array([1.5, 0.5, -0.8, 0.2, 0.1, 0.3])
    blended, stopping = plan_blended_motion(waypoints), plan_joint_motion(waypoints)
    assert blended.duration < 0.6 * stopping.duration
    v = blended.velocities()
    for k in _waypoint_samples(blended, waypoints)[1:-1]:
        assert np.abs(v[k]).max() > 1.0  # it passes the inner waypoints moving, not at rest
    ENVELOPE.check(blended, current=HOME)


def test_a_blended_motion_comes_to_rest_at_the_waypoints_it_is_told_to():
    waypoints = HOME + np.linspace(0.0, 1.0, 4)[:, None] * np.array([1.5, 0.5, -0.8, 0.2, 0.1, 0.3])
    traj = plan_blended_motion(waypoints, rests=[2])
    v = traj.velocities()
    k1, k2 = _waypoint_samples(traj, waypoints)[1:3]
    assert np.abs(v[k1]).max() > 1.0 and np.abs(v[k2]).max() <= 8.0 * traj.dt  # on through the first, at rest at the second (within a sample)
    assert limit_ratio(traj.positions, traj.dt, MotionLimits()) <= 1 + 1e-6
    assert traj.duration <= plan_joint_motion(waypoints).duration
    with pytest.raises(PlanningError, match="inner waypoint"):
        plan_blended_motion(waypoints, rests=[3])


def test_via_velocities_are_zero_at_the_ends_and_where_a_joint_turns_back():
    waypoints = np.stack([HOME, HOME + [0.5, 0.2, 0.0, 0.1, 0.0, 0.0], HOME + [1.0, 0.0, 0.3, 0.2, 0.0, 0.0]])
    v = via_velocities(waypoints)
    assert np.all(v[[0, -1]] == 0.0)
    assert v[1, 0] > 0 and v[1, 3] > 0  # joints 0 and 3 go on the same way
    assert v[1, 1] == 0.0 and v[1, 2] == 0.0 and v[1, 4] == 0.0  # joint 1 turns back, joint 2 starts, joint 4 stands still
    assert np.all(np.abs(v) <= np.array(MotionLimits().max_velocity))


def test_bad_blended_waypoints_are_planning_errors():
    with pytest.raises(PlanningError, match="non-finite"):
        plan_blended_motion(np.stack([HOME, HOME * np.nan, HOME]))
    with pytest.raises(PlanningError, match="shape"):
        plan_blended_motion(np.zeros((3, 5)))
    assert plan_blended_motion(HOME[None]).duration == 0.0


#: A grasp low over the table in front of the arm, and the joints a carry passes after a lift from it (a bin, then back).
GRASP_JOINTS = HOME + [0.3, 0.3, 0.3, -0.7, 0.0, 0.0]
CARRY = np.stack([HOME + [1.5, 0.1, 0.0, 0.0, 0.0, 0.3], HOME + [0.5, 0.0, 0.0, 0.0, 0.0, 0.0]])


@pytest.mark.parametrize("rise", [0.2, 0.05])
def test_a_lift_flows_into_the_carry_straight_within_the_limits_and_quicker_than_stopping(rise):
    start = KIN.fk(GRASP_JOINTS)
    top = start.copy()
    top[2, 3] += rise
    line = cartesian_joint_path(KIN, GRASP_JOINTS, top)
    flowing = plan_line_into_blended(line, CARRY, rests=[0])
    ENVELOPE.check(flowing, current=GRASP_JOINTS)
    assert limit_ratio(flowing.positions, flowing.dt, MotionLimits()) <= 1 + 1e-6  # from rest to rest
    lift = plan_cartesian_path(KIN, GRASP_JOINTS, top, tight=True)
    apart = lift.duration + plan_blended_motion(np.concatenate([lift.end[None], CARRY]), rests=[1]).duration
    assert flowing.duration <= apart + 1e-9
    samples = _waypoint_samples(flowing, np.concatenate([line[-1:], CARRY]))
    tcp = KIN.fk(flowing.positions[: samples[0] + 1])[:, :3, 3]
    assert np.abs(tcp[:, :2] - start[:2, 3]).max() < 1e-3 and np.all(np.diff(tcp[:, 2]) >= -1e-9)  # straight up to the top
    v = flowing.velocities()
    if rise == 0.2:
        assert flowing.duration < apart - 0.1  # a long lift is left at speed, not at rest
        assert np.abs(v[samples[0]]).max() > 0.5
    assert np.abs(v[samples[1]]).max() <= 8.0 * flowing.dt  # still for an instant over the bin


def test_a_line_into_a_blended_motion_refuses_malformed_joints():
    with pytest.raises(PlanningError, match="waypoints after the line"):
        plan_line_into_blended(np.stack([HOME, HOME]), np.zeros((2, 5)))
    with pytest.raises(PlanningError, match="line's joints"):
        plan_line_into_blended(np.zeros((0, 6)), CARRY)
    with pytest.raises(PlanningError, match="non-finite"):
        plan_line_into_blended(np.stack([HOME, HOME + 0.01]), CARRY * np.nan)


def test_a_motion_flows_into_the_approach_straight_within_the_limits_and_quicker_than_stopping():
    grasp = KIN.fk(GRASP_JOINTS)
    pregrasp = grasp.copy()
    pregrasp[2, 3] += 0.12
    q_pre = KIN.ik(pregrasp, q_ref=GRASP_JOINTS).best()[0]
    line = cartesian_joint_path(KIN, q_pre, grasp)
    start = HOME + [-0.5, 0.0, 0.1, -0.2, 0.3, 0.4]
    flowing = plan_joints_into_line(start, line)
    ENVELOPE.check(flowing, current=start)
    assert limit_ratio(flowing.positions, flowing.dt, MotionLimits()) <= 1 + 1e-6
    apart = plan_joint_motion(np.stack([start, q_pre])).duration + plan_cartesian_path(KIN, q_pre, grasp, tight=True).duration
    assert flowing.duration < apart - 0.05
    (k,) = _waypoint_samples(flowing, q_pre[None])
    assert np.abs(flowing.velocities()[k]).max() > 0.3  # through the pre-grasp moving
    tcp = KIN.fk(flowing.positions[k:])[:, :3, 3]
    assert np.abs(tcp[:, :2] - grasp[:2, 3]).max() < 1e-3 and np.all(np.diff(tcp[:, 2]) <= 1e-9)  # then straight down
    np.testing.assert_allclose(KIN.fk(flowing.end), grasp, atol=1e-9)
    with pytest.raises(PlanningError, match="6 finite joints"):
        plan_joints_into_line(start[:5], line)


def test_the_quickest_turn_over_a_point_keeps_it_and_the_tool_axis_and_is_no_slower_than_none():
    # over a bin as a carry from the table reaches it (the wrist keeping the tool's yaw as the base turns), then back
    q_bin = HOME + [0.6, 0.1, -0.2, 0.1, 0.0, 0.6]
    start, after = q_bin - [0.59, 0.26, -0.72, 0.46, 0.0, 0.59], q_bin + [-0.74, -0.85, 0.85, -0.23, 0.07, -1.99]
    goal = KIN.fk(q_bin)
    q, turn = quickest_turn(KIN, start, goal, after)
    T = KIN.fk(q)
    np.testing.assert_allclose(T[:3, 3], goal[:3, 3], atol=1e-6)
    np.testing.assert_allclose(T[:3, 2], goal[:3, 2], atol=1e-6)  # the same tool axis, turned about the vertical only
    unturned = KIN.ik(goal, q_ref=start).best()[0]
    turned_time = rest_to_rest_time(start, q) + rest_to_rest_time(q, after)
    assert turn != 0.0 and turned_time < rest_to_rest_time(start, unturned) + rest_to_rest_time(unturned, after) - 0.2  # the wrist's turn back saved
    assert rest_to_rest_time(HOME, HOME) == 0.0
    with pytest.raises(PlanningError, match="out of reach"):
        far = goal.copy()
        far[:3, 3] = [3.0, 0.0, 0.5]
        quickest_turn(KIN, start, far, None)


# ------------------------------------------------------------ envelope
def violations(q: np.ndarray, dt: float, current: np.ndarray | None) -> bool:
    """An independent statement of the envelope's rules: True when any is broken."""
    if not np.all(np.isfinite(q)):
        return True
    if current is not None and np.abs(q[0] - current).max() > ENVELOPE.start_tolerance:
        return True
    if np.any(q < np.array(ENVELOPE.lower)) or np.any(q > np.array(ENVELOPE.upper)):
        return True
    padded = np.concatenate([[q[0]] * 3, q, [q[-1]] * 3])
    v = np.diff(padded, axis=0) / dt
    a = np.diff(padded, n=2, axis=0) / dt**2
    j = np.diff(padded, n=3, axis=0) / dt**3
    lim = ENVELOPE.limits
    slack = 1 + ENVELOPE.tolerance
    if (np.abs(v) > np.array(lim.max_velocity) * slack).any() or (np.abs(a) > np.array(lim.max_acceleration) * slack).any():
        return True
    if (np.abs(j) > np.array(lim.max_jerk) * slack).any():
        return True
    tcp = KIN.fk(q)[:, :3, 3]
    return bool(np.any(tcp < ENVELOPE.workspace_lo) or np.any(tcp > ENVELOPE.workspace_hi))


def passes(traj: JointTrajectory, current: np.ndarray | None = None) -> bool:
    try:
        ENVELOPE.check(traj, current)
    except EnvelopeViolation:
        return False
    return True


def _trajectories(draw_steps, scale: float, start: np.ndarray, special: list) -> np.ndarray:
    q = start + np.cumsum(np.asarray(draw_steps) * scale, axis=0)
    for k, j, value in special:
        q[k % len(q), j] = value
    return q


trajectories = st.builds(
    _trajectories,
    arrays(np.float64, st.tuples(st.integers(1, 40), st.just(6)), elements=st.floats(-1, 1)),
    st.sampled_from([0.0, 1e-7, 1e-6, 1e-5, 1e-4, 1e-2, 1.0]),
    arrays(np.float64, (6,), elements=st.floats(-6.5, 6.5)),
    st.lists(st.tuples(st.integers(0, 39), st.integers(0, 5), st.sampled_from([np.nan, np.inf, -np.inf, 7.0, -7.0])), max_size=1),
)


@settings(max_examples=300, deadline=None)
@given(q=trajectories, with_current=st.booleans())
def test_random_trajectories_pass_only_when_every_rule_holds(q, with_current):
    current = q[0].copy() if with_current and np.all(np.isfinite(q[0])) else None
    traj = JointTrajectory(q, CONTROL_PERIOD)
    assert passes(traj, current) == (not violations(q, CONTROL_PERIOD, current))


@settings(max_examples=100, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["spike", "nan", "shift", "stretch", "teleport", "start"]),
)
def test_tampered_planned_trajectories_never_pass(seed, kind):
    rng = np.random.default_rng(seed)
    goal = np.clip(HOME + rng.uniform(-1, 1, 6), -6, 6)
    q = plan_joint_motion(np.stack([HOME, goal])).positions.copy()
    k = int(rng.integers(1, len(q) - 1))
    if kind == "spike":
        q[k, rng.integers(6)] += rng.choice([-1, 1]) * rng.uniform(0.01, 1.0)
    elif kind == "nan":
        q[k, rng.integers(6)] = rng.choice([np.nan, np.inf, -np.inf])
    elif kind == "shift":  # a limit broken by moving everything far out
        q[:, 0] += 20.0
    elif kind == "stretch":  # the same path played three times faster
        q = q[::3]
        q[-1] = goal
    elif kind == "teleport":
        q = np.concatenate([q[:k], q[k:] + 0.2])
    current = HOME + (0.5 if kind == "start" else 0.0)
    assert not passes(JointTrajectory(q, CONTROL_PERIOD), current)


def test_malformed_trajectories_are_refused_with_their_kind():
    good = plan_joint_motion(np.stack([HOME, HOME + 0.1]))
    cases = [
        (JointTrajectory(good.positions[:, :5], CONTROL_PERIOD), "shape"),
        (JointTrajectory(good.positions.astype(np.int64), CONTROL_PERIOD), "shape"),
        (JointTrajectory(good.positions.tolist(), CONTROL_PERIOD), "shape"),  # type: ignore[arg-type]
        (JointTrajectory(np.zeros((0, 6)), CONTROL_PERIOD), "shape"),
        (JointTrajectory(good.positions, 0.002), "period"),
        (JointTrajectory(good.positions, float("nan")), "period"),
        (object(), "shape"),
    ]
    for traj, kind in cases:
        with pytest.raises(EnvelopeViolation) as info:
            ENVELOPE.check(traj)  # type: ignore[arg-type]
        assert info.value.kind == kind


def test_a_violation_names_the_sample_and_joint():
    q = plan_joint_motion(np.stack([HOME, HOME + 0.2])).positions.copy()
    q[40, 2] += 0.05
    with pytest.raises(EnvelopeViolation) as info:
        ENVELOPE.check(JointTrajectory(q, CONTROL_PERIOD), HOME)
    assert info.value.kind == "velocity" and info.value.joint == 2 and abs(info.value.sample - 40) <= 1


def test_the_workspace_box_is_enforced():
    low = np.array([0.0, -0.3, 2.2, -1.9, -1.57, 0.0])  # TCP under the table
    assert KIN.fk(low)[2, 3] < ENVELOPE.workspace_lo[2]
    traj = plan_joint_motion(np.stack([HOME, low]))
    with pytest.raises(EnvelopeViolation) as info:
        ENVELOPE.check(traj, HOME)
    assert info.value.kind == "workspace"


def test_finite_differences_bound_the_true_derivatives():
    traj = plan_joint_motion(np.stack([HOME, HOME + 1.0]))
    v, a, j = finite_differences(traj.positions, traj.dt)
    assert np.abs(v).max() <= np.pi * (1 + 1e-9) and np.abs(a).max() <= 8 * (1 + 1e-6) and np.abs(j).max() <= 80 * (1 + 1e-6)
