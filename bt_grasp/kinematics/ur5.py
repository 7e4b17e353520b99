"""UR5 forward and closed-form inverse kinematics, batched in numpy.

Frames follow the standard Denavit-Hartenberg convention of
:class:`~bt_grasp.specs.UR5Spec`: ``base`` (frame 0, z up) to ``tool0``
(frame 6, the flange).  A tool offset ``T_tool0_tcp`` (the gripper's TCP)
is a constructor parameter, so ``fk`` and ``ik`` speak of the TCP.

Inverse kinematics gives, for each pose, all of the up to eight solutions
(shoulder left/right x wrist up/down x elbow up/down), each verified by
forward kinematics, wrapped into the joint limits and ranked by distance
from a reference joint vector (usually the current joints).

Singularities:

* *wrist* (``sin q5 = 0``: joints 4 and 6 aligned): ``q6`` is not determined;
  it is set to the reference's ``q6`` and ``q4`` absorbs the rest, so the
  solution is valid and free of NaNs; the two wrist branches coincide.
* *shoulder* (the wrist centre at distance ``d4`` from the base z axis): the
  two shoulder branches coincide; closer than ``d4`` there is no solution.
* *elbow* (arm stretched or folded, ``cos q3 = +-1``): the two elbow
  branches coincide; beyond the reach there is no solution.

Coinciding branches are returned as separate, equal solutions.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bt_grasp.geometry import invert
from bt_grasp.specs import UR5, UR5Spec

TWO_PI = 2.0 * np.pi


def dh_transforms(theta: np.ndarray, d: np.ndarray, a: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """DH transforms ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` (..., 4, 4) for joint angles (...)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    T = np.zeros(np.shape(theta) + (4, 4))
    T[..., 0, 0] = ct
    T[..., 0, 1] = -st * ca
    T[..., 0, 2] = st * sa
    T[..., 0, 3] = a * ct
    T[..., 1, 0] = st
    T[..., 1, 1] = ct * ca
    T[..., 1, 2] = -ct * sa
    T[..., 1, 3] = a * st
    T[..., 2, 1] = sa
    T[..., 2, 2] = ca
    T[..., 2, 3] = d
    T[..., 3, 3] = 1.0
    return T


@dataclass(frozen=True)
class IKSolutions:
    """Inverse kinematics of N poses.

    Attributes:
        q: (N, 8, 6) joint angles in radians, NaN where invalid; valid
            solutions first, nearest the reference first.
        valid: (N, 8) whether each solution exists and passed the FK check.
        distance: (N, 8) Euclidean joint-space distance from the reference, inf where invalid.
    """

    q: np.ndarray
    valid: np.ndarray
    distance: np.ndarray

    @property
    def count(self) -> np.ndarray:
        """(N,) number of valid solutions per pose."""
        return self.valid.sum(axis=1)

    @property
    def reachable(self) -> np.ndarray:
        """(N,) whether each pose has at least one solution."""
        return self.valid[:, 0]

    def best(self) -> np.ndarray:
        """(N, 6) the solution nearest the reference, NaN rows where unreachable."""
        return self.q[:, 0, :]


class UR5Kinematics:
    """Forward and inverse kinematics of a UR5 with a tool.

    Args:
        spec: the arm's DH parameters and joint limits.
        T_tool0_tcp: (4, 4) pose of the TCP in the flange frame (identity: the flange itself).
    """

    def __init__(self, spec: UR5Spec = UR5, T_tool0_tcp: np.ndarray | None = None):
        self.spec = spec
        self.a = np.array(spec.a)
        self.d = np.array(spec.d)
        self.alpha = np.array(spec.alpha)
        self.lower = spec.lower
        self.upper = spec.upper
        self.T_tool0_tcp = np.eye(4) if T_tool0_tcp is None else np.asarray(T_tool0_tcp, dtype=np.float64)
        self.T_tcp_tool0 = invert(self.T_tool0_tcp)

    # ------------------------------------------------------------------ FK
    def link_frames(self, q: np.ndarray) -> np.ndarray:
        """Poses of frames 0 (base) to 6 (tool0) in the base frame, (..., 7, 4, 4)."""
        q = np.asarray(q, dtype=np.float64)
        A = dh_transforms(q, self.d, self.a, self.alpha)  # (..., 6, 4, 4)
        frames = np.empty(q.shape[:-1] + (7, 4, 4))
        frames[..., 0, :, :] = np.eye(4)
        for i in range(6):
            frames[..., i + 1, :, :] = frames[..., i, :, :] @ A[..., i, :, :]
        return frames

    def fk_tool0(self, q: np.ndarray) -> np.ndarray:
        """``T_base_tool0`` (..., 4, 4) for joint vectors (..., 6) in radians (closed form, elementwise)."""
        q = np.asarray(q, dtype=np.float64)
        a2, a3 = self.a[1], self.a[2]
        d1, d4, d5, d6 = self.d[0], self.d[3], self.d[4], self.d[5]
        q1, q2, q5, q6 = q[..., 0], q[..., 1], q[..., 4], q[..., 5]
        q23 = q2 + q[..., 2]
        q234 = q23 + q[..., 3]
        c1, s1, c2, s2 = np.cos(q1), np.sin(q1), np.cos(q2), np.sin(q2)
        c5, s5, c6, s6 = np.cos(q5), np.sin(q5), np.cos(q6), np.sin(q6)
        c23, s23, c234, s234 = np.cos(q23), np.sin(q23), np.cos(q234), np.sin(q234)
        u = c234 * c5 * c6 - s234 * s6  # shared terms of the first two rows
        v = -c234 * c5 * s6 - s234 * c6
        w = a2 * c2 + a3 * c23 - c234 * d6 * s5 + d5 * s234  # reach in the arm's plane
        T = np.zeros(q.shape[:-1] + (4, 4))
        T[..., 0, 0] = c1 * u + s1 * s5 * c6
        T[..., 0, 1] = c1 * v - s1 * s5 * s6
        T[..., 0, 2] = -c1 * c234 * s5 + s1 * c5
        T[..., 0, 3] = c1 * w + s1 * (c5 * d6 + d4)
        T[..., 1, 0] = s1 * u - c1 * s5 * c6
        T[..., 1, 1] = s1 * v + c1 * s5 * s6
        T[..., 1, 2] = -s1 * c234 * s5 - c1 * c5
        T[..., 1, 3] = s1 * w - c1 * (c5 * d6 + d4)
        T[..., 2, 0] = c234 * s6 + s234 * c5 * c6
        T[..., 2, 1] = c234 * c6 - s234 * c5 * s6
        T[..., 2, 2] = -s234 * s5
        T[..., 2, 3] = d1 + a2 * s2 + a3 * s23 - c234 * d5 - d6 * s234 * s5
        T[..., 3, 3] = 1.0
        return T

    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_base_tcp`` (..., 4, 4) for joint vectors (..., 6) in radians."""
        return self.fk_tool0(q) @ self.T_tool0_tcp

    # ------------------------------------------------------------------ IK
    def ik(self, T_base_tcp: np.ndarray, q_ref: np.ndarray | None = None, tol: float = 1e-7) -> IKSolutions:
        """All IK solutions of poses (N, 4, 4) (a single (4, 4) is a batch of one), ranked by distance from ``q_ref``.

        Args:
            T_base_tcp: TCP poses in the base frame.
            q_ref: (6,) or (N, 6) reference joints in radians (default zeros):
                each angle is wrapped (+-2 pi) to the value nearest it within
                the limits, solutions are sorted by distance from it, and at a
                wrist singularity q6 takes its value.
            tol: FK check tolerance, metres and radians; solutions off by more are dropped.
        """
        T = np.asarray(T_base_tcp, dtype=np.float64)
        T = T.reshape(-1, 4, 4) @ self.T_tcp_tool0
        n = T.shape[0]
        ref = np.zeros((n, 6)) if q_ref is None else np.broadcast_to(np.asarray(q_ref, dtype=np.float64), (n, 6))
        q, ok = self._closed_form(T, ref)  # (N, 8, 6), (N, 8)
        q = self._wrap(q, ref)
        ok &= np.all((q >= self.lower - 1e-12) & (q <= self.upper + 1e-12), axis=-1)
        # verify the candidates by forward kinematics: position, and the x and z
        # axes (which fix the rotation), each within tol
        rows, cols = np.nonzero(ok)
        T_check = self.fk_tool0(q[rows, cols])
        err = np.abs(T_check[:, :3, [0, 2, 3]] - T[rows][:, :3, [0, 2, 3]]).max(axis=(-1, -2))
        ok[rows, cols] = err <= tol
        dist = np.where(ok, np.linalg.norm(q - ref[:, None, :], axis=-1), np.inf)
        order = np.argsort(dist, axis=1, kind="stable")
        q = np.take_along_axis(q, order[..., None], axis=1)
        ok = np.take_along_axis(ok, order, axis=1)
        dist = np.take_along_axis(dist, order, axis=1)
        q = np.where(ok[..., None], q, np.nan)
        return IKSolutions(q, ok, dist)

    def _wrap(self, q: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Shift each angle by a multiple of 2 pi to the value nearest the reference, inside the limits."""
        r = ref[:, None, :]
        cand = q + np.rint((r - q) / TWO_PI) * TWO_PI
        # if the nearest copy leaves the limits, step one turn back inside
        cand = np.where(cand > self.upper, cand - TWO_PI, cand)
        cand = np.where(cand < self.lower, cand + TWO_PI, cand)
        return cand

    def _closed_form(self, T: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The 8 branch solutions (N, 8, 6) of flange poses (N, 4, 4), and which exist (N, 8).

        Branch index ``4 * shoulder + 2 * wrist + elbow``.  q1, q5, q6 and
        q2+q3+q4 depend on the shoulder and wrist branches only, so they are
        solved on (N, 4) and the elbow doubles them at the end.
        """
        a2, a3 = self.a[1], self.a[2]
        d1, d4, d5, d6 = self.d[0], self.d[3], self.d[4], self.d[5]
        n = T.shape[0]
        eps = 1e-10
        # q1: the wrist centre p05 satisfies p05x sin q1 - p05y cos q1 = d4
        p = T[:, :3, 3]
        p05 = p - d6 * T[:, :3, 2]
        r = np.hypot(p05[:, 0], p05[:, 1])
        ratio = d4 / np.maximum(r, 1e-300)
        phi = np.arcsin(np.clip(ratio, -1.0, 1.0))
        psi = np.arctan2(p05[:, 1], p05[:, 0])
        q1 = np.stack([psi + phi, psi + np.pi - phi], axis=1)  # (N, 2)
        s1, c1 = np.sin(q1), np.cos(q1)
        # q5: p06x sin q1 - p06y cos q1 = d4 + d6 cos q5
        c5 = ((p[:, 0, None] * s1 - p[:, 1, None] * c1) - d4) / d6  # (N, 2)
        ok4 = np.repeat((ratio <= 1.0 + eps)[:, None] & (np.abs(c5) <= 1.0 + eps), 2, axis=1)  # (N, 4)
        Q1 = np.repeat(q1, 2, axis=1)
        s1, c1, c5 = np.repeat(s1, 2, axis=1), np.repeat(c1, 2, axis=1), np.repeat(c5, 2, axis=1)
        # |sin q5| from the rotation: the base z1 axis seen in the tool frame is
        # z1 . x6 = s5 c6, z1 . y6 = -s5 s6.  This is well conditioned where
        # arccos(c5) is not (rounding of 1e-16 in c5 gives 1e-8 rad near q5 = 0).
        X, Y = T[:, :3, 0], T[:, :3, 1]
        zx = s1 * X[:, 0, None] - c1 * X[:, 1, None]
        zy = s1 * Y[:, 0, None] - c1 * Y[:, 1, None]
        s5 = np.hypot(zx, zy) * np.tile([1.0, -1.0], 2)
        Q5 = np.arctan2(s5, c5)
        c5 = np.cos(Q5)
        wrist_singular = np.abs(s5) < 1e-10
        s5 = np.where(wrist_singular, 0.0, s5)
        safe_s5 = np.where(wrist_singular, 1.0, s5)
        Q6 = np.where(wrist_singular, ref[:, 5, None], np.arctan2(-zy / safe_s5, zx / safe_s5))
        c6, s6 = np.cos(Q6), np.sin(Q6)
        # q2 + q3 + q4 from the third column, or, where cos q5 is the larger, from the third row
        T02, T12, T22 = T[:, 0, 2, None], T[:, 1, 2, None], T[:, 2, 2, None]
        T20, T21 = T[:, 2, 0, None], T[:, 2, 1, None]
        by_s5 = np.abs(s5) >= np.abs(c5)
        safe_c5 = np.where(by_s5, 1.0, c5)
        c234 = np.where(by_s5, -(c1 * T02 + s1 * T12) / safe_s5, s6 * T20 + c6 * T21)
        s234 = np.where(by_s5, -T22 / safe_s5, (c6 * T20 - s6 * T21) / safe_c5)
        Q234 = np.arctan2(s234, c234)
        c234, s234 = np.cos(Q234), np.sin(Q234)
        # planar 2R chain of joints 2 and 3, in frame 1
        px = c1 * p[:, 0, None] + s1 * p[:, 1, None] + c234 * d6 * s5 - d5 * s234
        py = p[:, 2, None] - d1 + c234 * d5 + d6 * s234 * s5
        c3 = (px * px + py * py - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
        acos3 = np.arccos(np.clip(c3, -1.0, 1.0))
        Q3 = np.stack([acos3, -acos3], axis=2).reshape(n, 8)
        ok = np.repeat(ok4 & (np.abs(c3) <= 1.0 + eps), 2, axis=1)
        px8, py8 = np.repeat(px, 2, axis=1), np.repeat(py, 2, axis=1)
        Q2 = np.arctan2(py8, px8) - np.arctan2(a3 * np.sin(Q3), a2 + a3 * np.cos(Q3))
        q = np.empty((n, 8, 6))
        q[..., 0] = np.repeat(Q1, 2, axis=1)
        q[..., 1] = Q2
        q[..., 2] = Q3
        q[..., 3] = np.repeat(Q234, 2, axis=1) - Q2 - Q3
        q[..., 4] = np.repeat(Q5, 2, axis=1)
        q[..., 5] = np.repeat(Q6, 2, axis=1)
        return q, ok  # angles in no particular turn: _wrap places them
