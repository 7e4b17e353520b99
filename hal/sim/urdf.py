"""The URDF of the simulated UR5 with its Robotiq 2F-140 and wrist D435, generated from the project's figures.

Nothing is copied from a vendor's description: joints come from the DH
parameters of :class:`~bt_grasp.specs.UR5Spec`, link geometry from
:func:`~bt_grasp.collision.arm.ur5_link_shapes`, the gripper from
:func:`~bt_grasp.collision.gripper.robotiq_2f140` and the camera mount from
:func:`~bt_grasp.collision.gripper.camera_pose_in_grasp_frame`, so the
simulated robot and the planner's models are the same geometry.

URDF link ``link_i`` is DH frame ``i-1`` turned by joint ``i``; the fixed part
``Tz(d) Tx(a) Rx(alpha)`` of DH row ``i-1`` is the origin of joint ``i``, and
``tool0`` is DH frame 6.  The 2F-140 is modelled with two prismatic fingers
(the real one's linkage moves its pads on an arc; the pads stay parallel in
both), each travelling half the stroke.
"""

from __future__ import annotations

import math

import numpy as np

from bt_grasp.collision.arm import LinkShape, ur5_link_shapes
from bt_grasp.collision.gripper import camera_pose_in_grasp_frame, robotiq_2f140, tcp_in_flange_frame
from bt_grasp.specs import D435, ROBOTIQ_2F140, UR5, D435Spec, Robotiq2F140Spec, UR5Spec

#: Masses in kilograms of the UR5's links (published), then of the gripper's parts.
UR5_LINK_MASSES = (4.0, 3.7, 8.393, 2.275, 1.219, 1.219, 0.1879)
PAD_FRICTION = 1.0
"""Lateral friction of the finger pads (silicone-like rubber on plastic or metal: about 0.8 to 1.2)."""

ARM_JOINTS = tuple(f"joint_{i}" for i in range(1, 7))
FINGER_JOINTS = ("finger_left_joint", "finger_right_joint")


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll-pitch-yaw (fixed x, y, z) of a rotation matrix."""
    pitch = math.asin(max(-1.0, min(1.0, -R[2, 0])))
    if abs(R[2, 0]) < 1 - 1e-9:
        roll = math.atan2(R[2, 1], R[2, 2])
        yaw = math.atan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put it all in yaw
        roll, yaw = 0.0, math.atan2(-R[0, 1], R[1, 1])
    return roll, pitch, yaw


def _origin(T: np.ndarray) -> str:
    x, y, z = (float(v) for v in T[:3, 3])
    r, p, w = _rpy(T[:3, :3])
    return f'<origin xyz="{x:.9f} {y:.9f} {z:.9f}" rpy="{r:.9f} {p:.9f} {w:.9f}"/>'


def _geometry(kind: str, size: tuple[float, ...]) -> str:
    if kind == "cylinder":
        return f'<geometry><cylinder radius="{size[0]:.6f}" length="{size[1]:.6f}"/></geometry>'
    return f'<geometry><box size="{size[0]:.6f} {size[1]:.6f} {size[2]:.6f}"/></geometry>'


def _dh_fixed(spec: UR5Spec, row: int) -> np.ndarray:
    a, d, alpha = spec.a[row], spec.d[row], spec.alpha[row]
    c, s = math.cos(alpha), math.sin(alpha)
    return np.array([[1, 0, 0, a], [0, c, -s, 0], [0, s, c, d], [0, 0, 0, 1]], dtype=np.float64)


def _link(name: str, mass: float, shapes: list[tuple[str, tuple[float, ...], np.ndarray]], rgba: str, friction: float | None = None) -> str:
    parts = [f'<link name="{name}">']
    if friction is not None:
        parts.append(f'<contact><lateral_friction value="{friction}"/><spinning_friction value="0.005"/></contact>')
    extent = 0.05
    inertia = max(mass * extent * extent / 6.0, 1e-6)
    parts.append(f'<inertial><origin xyz="0 0 0"/><mass value="{mass}"/><inertia ixx="{inertia:.3e}" iyy="{inertia:.3e}" izz="{inertia:.3e}" ixy="0" ixz="0" iyz="0"/></inertial>')
    for kind, size, T in shapes:
        geometry = _geometry(kind, size)
        parts.append(f"<visual>{_origin(T)}{geometry}<material name=\"{name}_m\"><color rgba=\"{rgba}\"/></material></visual>")
        parts.append(f"<collision>{_origin(T)}{geometry}</collision>")
    parts.append("</link>")
    return "".join(parts)


def robot_urdf(spec: UR5Spec = UR5, gripper: Robotiq2F140Spec = ROBOTIQ_2F140, camera: D435Spec = D435) -> str:
    """The URDF text of the arm, gripper and camera."""
    shapes = ur5_link_shapes(spec)
    by_frame: dict[int, list[LinkShape]] = {}
    for s in shapes:
        by_frame.setdefault(s.frame, []).append(s)
    out = ['<?xml version="1.0"?>', '<robot name="ur5_2f140_d435">']
    grey, blue, black = "0.75 0.75 0.78 1", "0.25 0.45 0.7 1", "0.15 0.15 0.15 1"
    # base_link is frame 0; link_i carries the shapes of DH frame i at the fixed part of row i-1
    out.append(_link("base_link", UR5_LINK_MASSES[0], [(s.kind, s.size, s.T_frame_shape) for s in by_frame.get(0, [])], grey))
    for i in range(1, 7):
        D = _dh_fixed(spec, i - 1)
        link_shapes = [(s.kind, s.size, D @ s.T_frame_shape) for s in by_frame.get(i, [])]
        out.append(_link(f"link_{i}", UR5_LINK_MASSES[i], link_shapes, blue if i in (2, 3) else grey))
        parent = "base_link" if i == 1 else f"link_{i - 1}"
        origin = np.eye(4) if i == 1 else _dh_fixed(spec, i - 2)
        out.append(
            f'<joint name="joint_{i}" type="revolute"><parent link="{parent}"/><child link="link_{i}"/>{_origin(origin)}'
            f'<axis xyz="0 0 1"/><limit lower="{spec.joint_lower[i - 1]}" upper="{spec.joint_upper[i - 1]}" effort="150" velocity="{spec.max_velocity[i - 1]}"/>'
            '<dynamics damping="0.0" friction="0.0"/></joint>'
        )
    out.append(_link("tool0", 0.001, [], grey))
    out.append(f'<joint name="tool0_joint" type="fixed"><parent link="link_6"/><child link="tool0"/>{_origin(_dh_fixed(spec, 5))}</joint>')
    # gripper housing and camera on the flange, fingers sliding along the flange's x
    T_tool0_tcp = tcp_in_flange_frame(gripper)
    model = robotiq_2f140(0.0, gripper, camera)
    boxes = {b.name: b for b in model.boxes}
    housing = [("box", tuple(boxes[n].size), T_tool0_tcp @ _translation(boxes[n].center)) for n in ("palm", "camera_bracket")]
    out.append(_link("gripper_base", gripper.mass - 0.2, housing, black))
    out.append('<joint name="gripper_joint" type="fixed"><parent link="tool0"/><child link="gripper_base"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>')
    for side, sign in (("left", -1.0), ("right", 1.0)):
        finger = boxes[f"finger_{side}"]
        centre = finger.center.copy()  # at opening 0 the inner face is on the TCP plane x = 0
        out.append(_link(f"finger_{side}", 0.1, [("box", tuple(finger.size), _translation(centre))], black, friction=PAD_FRICTION))
        out.append(
            f'<joint name="finger_{side}_joint" type="prismatic"><parent link="gripper_base"/><child link="finger_{side}"/>{_origin(T_tool0_tcp)}'
            f'<axis xyz="{sign} 0 0"/><limit lower="0" upper="{gripper.stroke / 2}" effort="{gripper.force_max}" velocity="{gripper.speed_max / 2}"/>'
            '<dynamics damping="0.0" friction="0.0"/></joint>'
        )
    T_tool0_cam = T_tool0_tcp @ camera_pose_in_grasp_frame(gripper, camera)
    out.append(_link("camera_link", 0.072, [("box", camera.size, np.eye(4))], "0.6 0.6 0.62 1"))
    out.append(f'<joint name="camera_joint" type="fixed"><parent link="tool0"/><child link="camera_link"/>{_origin(T_tool0_cam)}</joint>')
    out.append("</robot>")
    return "\n".join(out)


def _translation(t: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = t
    return T
