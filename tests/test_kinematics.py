"""UR5 kinematics: FK against the DH product, IK round trips, singularities, and the ikpy reference."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from bt_grasp.collision import tcp_in_flange_frame
from bt_grasp.geometry import rotation_angle
from bt_grasp.kinematics import UR5Kinematics, dh_transforms
from bt_grasp.specs import UR5


def wrapped_gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Largest per-joint angle difference modulo 2 pi."""
    return np.abs(np.angle(np.exp(1j * (a - b)))).max(axis=-1)


def away_from_singularities(kin: UR5Kinematics, rng, n: int) -> np.ndarray:
    q = rng.uniform(kin.lower / 2, kin.upper / 2, size=(4 * n, 6))
    q[:, 2] = rng.uniform(-np.pi, np.pi, size=4 * n)
    T = kin.fk_tool0(q)
    wrist_centre = T[:, :3, 3] - UR5.d[5] * T[:, :3, 2]
    r = np.hypot(wrist_centre[:, 0], wrist_centre[:, 1])
    keep = (np.abs(np.sin(q[:, 4])) > 0.05) & (np.abs(np.sin(q[:, 2])) > 0.05) & (r > UR5.d[3] + 0.02)
    return q[keep][:n]


def test_closed_form_fk_equals_the_dh_product():
    kin = UR5Kinematics()
    q = np.random.default_rng(0).uniform(-6, 6, size=(500, 6))
    A = dh_transforms(q, kin.d, kin.a, kin.alpha)
    T = np.eye(4)
    for i in range(6):
        T = T @ A[:, i]
    np.testing.assert_allclose(kin.fk_tool0(q), T, atol=1e-12)
    np.testing.assert_allclose(kin.link_frames(q)[:, 6], T, atol=1e-12)


def test_fk_of_every_ik_solution_is_the_pose_for_10000_poses():
    kin = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())
    rng = np.random.default_rng(1)
    q = away_from_singularities(kin, rng, 10_000)
    assert len(q) == 10_000
    T = kin.fk(q)
    sol = kin.ik(T, q_ref=q)
    assert sol.reachable.all()
    T_back = kin.fk(np.where(sol.valid[..., None], sol.q, 0.0))[sol.valid]
    target = np.repeat(T[:, None], 8, axis=1)[sol.valid]
    assert np.abs(T_back[:, :3, 3] - target[:, :3, 3]).max() < 1e-8
    assert rotation_angle(T_back[:, :3, :3], target[:, :3, :3]).max() < 1e-7  # arccos resolution: about 1e-8 rad
    assert np.abs(T_back[:, :3, :3] - target[:, :3, :3]).max() < 1e-8
    # the joints the pose came from are among the solutions, nearest the reference
    assert (wrapped_gap(sol.q[:, 0], q) < 1e-7).all()
    assert (sol.count == 8).mean() > 0.5


def test_solutions_are_ranked_and_inside_the_limits():
    kin = UR5Kinematics()
    rng = np.random.default_rng(2)
    q = away_from_singularities(kin, rng, 200)
    ref = np.zeros(6)
    sol = kin.ik(kin.fk(q), q_ref=ref)
    d = sol.distance
    assert np.all(np.diff(np.where(np.isinf(d), 1e9, d), axis=1) >= 0)
    valid_q = sol.q[sol.valid]
    assert np.all(valid_q >= kin.lower) and np.all(valid_q <= kin.upper)
    assert np.all(np.abs(valid_q - ref) <= np.pi + 1e-9)  # each joint wrapped to the turn nearest the reference


@pytest.mark.parametrize("q5", [0.0, np.pi, -np.pi])
def test_wrist_singularity_keeps_q6_of_the_reference(q5):
    kin = UR5Kinematics()
    rng = np.random.default_rng(3)
    q = rng.uniform(-2.5, 2.5, size=(300, 6))
    q[:, 4] = q5
    T = kin.fk(q)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = kin.ik(T, q_ref=q)
    assert sol.reachable.all()
    assert not np.isnan(sol.q[sol.valid]).any()
    best = sol.best()
    np.testing.assert_allclose(best[:, 5], q[:, 5], atol=1e-9)
    np.testing.assert_allclose(kin.fk(best), T, atol=1e-9)


def test_elbow_singularity_gives_coinciding_branches():
    kin = UR5Kinematics()
    q = np.array([[0.3, -1.0, 0.0, -1.2, 1.1, 0.4]])
    sol = kin.ik(kin.fk(q), q_ref=q[0])
    assert sol.reachable.all()
    pairs = sol.q[0][sol.valid[0]]
    elbow_zero = pairs[np.abs(pairs[:, 2]) < 1e-6]
    assert len(elbow_zero) >= 2 and np.allclose(elbow_zero[0], elbow_zero[1], atol=1e-6)


def test_shoulder_singularity_gives_coinciding_branches():
    kin = UR5Kinematics()
    # a flange pose whose wrist centre lies exactly d4 from the base axis
    q = np.array([0.2, -1.3, 1.4, -0.5, 1.0, 0.3])
    T = kin.fk_tool0(q)
    wc = T[:3, 3] - UR5.d[5] * T[:3, 2]
    r = np.hypot(wc[0], wc[1])
    T[:2, 3] *= 1.0  # keep the orientation; move the wrist centre onto the d4 cylinder
    T[:2, 3] += (UR5.d[3] / r - 1.0) * wc[:2]
    sol = kin.ik(T)
    assert sol.reachable.all() and not np.isnan(sol.q[sol.valid]).any()
    q1 = sol.q[0][sol.valid[0]][:, 0]
    assert np.ptp(np.angle(np.exp(1j * q1))) < 1e-4  # both shoulder branches give the same q1


def test_unreachable_poses_have_no_solution_and_raise_no_warning():
    kin = UR5Kinematics()
    T = np.repeat(np.eye(4)[None], 3, axis=0)
    T[0, :3, 3] = [2.0, 0.0, 0.5]  # beyond the reach
    T[1, :3, 3] = [0.0, 0.0, 0.3]  # on the base axis, inside the d4 cylinder
    T[2, :3, 3] = [0.0, 0.05, 0.089159]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = kin.ik(T)
    assert not sol.valid.any() and np.isnan(sol.best()).all()


def test_ikpy_solutions_are_among_ours():
    from bt_grasp.kinematics.reference import IkpyReference

    kin, reference = UR5Kinematics(), IkpyReference()
    rng = np.random.default_rng(4)
    q = away_from_singularities(kin, rng, 15)
    checked = 0
    for qq in q:
        T = kin.fk_tool0(qq)
        found = reference.ik(T, qq + rng.normal(scale=0.2, size=6))
        if np.abs(kin.fk_tool0(found) - T).max() > 1e-6:
            continue  # ikpy did not converge: nothing to compare
        checked += 1
        sol = kin.ik(T, q_ref=found)
        assert wrapped_gap(sol.q[0][sol.valid[0]], found).min() < 1e-5
    assert checked >= 10


def test_the_pose_check_accepts_and_refuses_as_numpys_allclose_and_det_would():
    """check_poses' own closeness test and determinant decide as ``np.allclose`` and ``np.linalg.det`` do: on proper
    rotations, and on ones perturbed by a hair under and over the tolerance (bottom row, orthonormality, a mirror)."""
    from scipy.spatial.transform import Rotation

    from bt_grasp.geometry import check_poses

    atol = 1e-6
    rng = np.random.default_rng(3)
    T = np.tile(np.eye(4), (200, 1, 1))
    T[:, :3, :3] = Rotation.random(200, random_state=4).as_matrix()
    T[:, :3, 3] = rng.normal(size=(200, 3))

    def numpys(T: np.ndarray) -> bool:
        R = T[..., :3, :3]
        return (np.allclose(T[..., 3, :], [0.0, 0.0, 0.0, 1.0], atol=atol) and np.allclose(np.swapaxes(R, -1, -2) @ R, np.eye(3), atol=atol)
                and np.allclose(np.linalg.det(R), 1.0, atol=atol))

    cases = [T, T[0]]
    for scale in (0.3, 0.9, 1.1, 3.0):
        for row, col in ((3, 0), (3, 3), (0, 0), (1, 2)):
            bent = T.copy()
            bent[7, row, col] += scale * atol
            cases.append(bent)
    mirrored = T.copy()
    mirrored[5, :3, 0] *= -1.0
    cases.append(mirrored)
    verdicts = []
    for case in cases:
        try:
            check_poses(case, atol=atol)
            verdicts.append(True)
        except ValueError:
            verdicts.append(False)
        assert verdicts[-1] == numpys(case)
    assert True in verdicts and False in verdicts
