"""An independent numeric IK of the same UR5, through ikpy (a test and benchmark reference only).

The chain is built from the same DH parameters as
:class:`~bt_grasp.kinematics.ur5.UR5Kinematics`: joint ``i`` rotates about z,
then the fixed transform ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` follows.  ikpy is
imported here only, and is part of the ``dev`` extra.
"""

from __future__ import annotations

import numpy as np

from bt_grasp.specs import UR5, UR5Spec


class IkpyReference:
    """ikpy's numeric IK of the UR5 flange (tool0) pose.

    Args:
        spec: the DH parameters.
    """

    def __init__(self, spec: UR5Spec = UR5):
        from ikpy.chain import Chain
        from ikpy.link import OriginLink, URDFLink

        links = [OriginLink()]
        previous = (0.0, 0.0, 0.0)  # the fixed transform (a, d, alpha) of the previous DH row
        for i in range(6):
            a, d, alpha = previous
            links.append(URDFLink(f"joint_{i + 1}", origin_translation=np.array([a, 0.0, d]), origin_orientation=np.array([alpha, 0.0, 0.0]),
                                  rotation=np.array([0.0, 0.0, 1.0]), bounds=(spec.joint_lower[i], spec.joint_upper[i])))
            previous = (spec.a[i], spec.d[i], spec.alpha[i])
        a, d, alpha = previous
        links.append(URDFLink("tool0", origin_translation=np.array([a, 0.0, d]), origin_orientation=np.array([alpha, 0.0, 0.0]), joint_type="fixed"))
        self.chain = Chain(links, active_links_mask=[False] + [True] * 6 + [False])

    def fk(self, q: np.ndarray) -> np.ndarray:
        """``T_base_tool0`` (4, 4) of joints (6,)."""
        return np.asarray(self.chain.forward_kinematics([0.0, *np.asarray(q, dtype=np.float64), 0.0]))

    def ik(self, T_base_tool0: np.ndarray, q_init: np.ndarray) -> np.ndarray:
        """Joints (6,) that ikpy finds for a flange pose, from an initial guess (6,)."""
        T = np.asarray(T_base_tool0, dtype=np.float64)
        full = self.chain.inverse_kinematics(
            target_position=T[:3, 3], target_orientation=T[:3, :3], orientation_mode="all",
            initial_position=[0.0, *np.asarray(q_init, dtype=np.float64), 0.0],
        )
        return np.asarray(full[1:7])
