"""The figures of the hardware, in one place (SI units: metres, radians, seconds, newtons).

Kinematics, collision models, the safety envelope and the simulated cell all
read these; nothing else hard-codes a dimension of the UR5, the Robotiq
2F-140 or the RealSense D435.  Published figures are marked as such; the
others are planning choices, documented where they are made.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class UR5Spec:
    """UR5 (CB3) standard Denavit-Hartenberg parameters and limits.

    Frame ``i`` follows ``A_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``; frame 0
    is the ``base`` frame (z up) and frame 6 is ``tool0`` (the flange).

    Attributes:
        a, d, alpha: DH parameters (published), metres and radians.
        joint_lower, joint_upper: joint position limits in radians: +-2 pi
            (published), the elbow +-pi (the usual planning limit).
        max_velocity: rad/s per joint (published: 180 deg/s).
        max_acceleration, max_jerk: rad/s^2 and rad/s^3 per joint.  UR does
            not publish these; they are conservative planning limits.
        reach: metres (published).
        payload: the most the flange may carry, kg (published).
        protective_stop_unlock: seconds after a protective stop before the
            controller lets it be unlocked (published: 5 s; the dashboard's
            ``unlock protective stop`` is refused before).
    """

    a: tuple[float, ...] = (0.0, -0.425, -0.39225, 0.0, 0.0, 0.0)
    d: tuple[float, ...] = (0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823)
    alpha: tuple[float, ...] = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
    joint_lower: tuple[float, ...] = (-2 * math.pi, -2 * math.pi, -math.pi, -2 * math.pi, -2 * math.pi, -2 * math.pi)
    joint_upper: tuple[float, ...] = (2 * math.pi, 2 * math.pi, math.pi, 2 * math.pi, 2 * math.pi, 2 * math.pi)
    max_velocity: tuple[float, ...] = (math.pi,) * 6
    max_acceleration: tuple[float, ...] = (8.0,) * 6
    max_jerk: tuple[float, ...] = (80.0,) * 6
    reach: float = 0.85
    payload: float = 5.0
    protective_stop_unlock: float = 5.0
    shoulder_offset: float = 0.13585
    elbow_offset: float = 0.0165

    @property
    def lower(self) -> np.ndarray:
        return np.array(self.joint_lower)

    @property
    def upper(self) -> np.ndarray:
        return np.array(self.joint_upper)


@dataclass(frozen=True)
class Robotiq2F140Spec:
    """Robotiq 2F-140 figures (published), and the TCP offset.

    Attributes:
        stroke: maximum opening between the pads, metres.
        force_min, force_max: grip force, newtons.
        speed_min, speed_max: closing speed, m/s.
        mass: kilograms.  payload: kilograms.
        pad_width, pad_length: pad size across and along the approach, metres.
        tcp_offset: distance from ``tool0`` to the TCP (the centre between the
            pads) along the flange's z axis, metres.
        body_length: from the flange to the finger roots, metres.
        body_width, body_depth: housing size across (closing direction) and
            perpendicular to the fingers, metres.
        finger_thickness: finger and pad thickness in the closing direction, metres.
    """

    stroke: float = 0.140
    force_min: float = 10.0
    force_max: float = 125.0
    speed_min: float = 0.030
    speed_max: float = 0.250
    mass: float = 1.0
    payload: float = 2.5
    pad_width: float = 0.027
    pad_length: float = 0.065
    tcp_offset: float = 0.200
    body_length: float = 0.120
    body_width: float = 0.150
    body_depth: float = 0.070
    finger_thickness: float = 0.020

    def check_command(self, width: float, speed: float, force: float) -> None:
        """Raise ``ValueError`` naming the first of a command's opening (m), speed (m/s) or force (N) outside the gripper's ranges."""
        for name, value, lo, hi in (("width", width, 0.0, self.stroke), ("speed", speed, self.speed_min, self.speed_max),
                                    ("force", force, self.force_min, self.force_max)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and lo - 1e-12 <= value <= hi + 1e-12):
                raise ValueError(f"gripper {name} {value!r} is outside the 2F-140's range {lo} to {hi}")


@dataclass(frozen=True)
class D435Spec:
    """Intel RealSense D435 figures (published) and the default wrist mount.

    Attributes:
        depth_fov_deg: horizontal and vertical depth field of view, degrees.
        color_fov_deg: horizontal and vertical colour field of view, degrees.
        min_depth: metres; nearer surfaces read as invalid (0).
        max_depth: metres; the useful range of the simulated sensor.
        size: housing (x, y, z) in the camera frame, metres.
        mount_distance: how far behind the TCP the camera sits along the approach
            axis, metres (the thesis: about 23 cm).
        mount_offset: how far beside the gripper axis, metres (a project choice:
            enough for the camera to see past the housing).
        mount_tilt_deg: tilt of the optical axis towards the gripper axis, degrees (the thesis: 14).
    """

    depth_fov_deg: tuple[float, float] = (85.0, 57.0)
    color_fov_deg: tuple[float, float] = (69.4, 42.5)
    min_depth: float = 0.105
    max_depth: float = 3.0
    width: int = 640
    height: int = 480
    fps: float = 30.0
    size: tuple[float, float, float] = (0.090, 0.025, 0.025)
    mount_distance: float = 0.23
    mount_offset: float = 0.12
    mount_tilt_deg: float = 14.0


@dataclass(frozen=True)
class CellSpec:
    """The whole cell's hardware."""

    arm: UR5Spec = field(default_factory=UR5Spec)
    gripper: Robotiq2F140Spec = field(default_factory=Robotiq2F140Spec)
    camera: D435Spec = field(default_factory=D435Spec)


UR5 = UR5Spec()
ROBOTIQ_2F140 = Robotiq2F140Spec()
D435 = D435Spec()
