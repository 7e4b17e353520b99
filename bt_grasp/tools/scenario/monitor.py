"""A cell whose devices record every command and every observed state change, for checks over a whole run.

:func:`monitored` wraps a cell's arm, gripper and camera (after fault
injection, so that what is recorded is what the tree saw and did).  Each
record is an event ``{"event": "device", "device", "call", "tick", "time",
...}`` handed to the cell's event sinks, and so to the run log; ``tick`` is
the tick during which it happened (the runner reports tick ``k`` once it
is over).

While the arm runs a trajectory the tap also records the gripper's opening
after every tick where it changed (``gripper`` ``width`` events), and each
``execute`` says where the trajectory's final straight TCP line begins
(``line_from``, seconds into it): together they tell how open the fingers
were when the hand came onto the approach line.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from behaviours.cell import MIN_VALID_DEPTH
from bt_grasp.motion import JointTrajectory
from hal.interfaces import Arm, Camera, Cell, DeviceFault, Gripper, GripperStatus, MotionStatus, RGBDFrame

#: Joint displacement below which a trajectory does not move the arm, radians.
STILL_RAD = 1e-4
#: How far off a straight line the TCP may pass and still be on it, metres.
STRAIGHT_TOL = 0.001
#: Change of the gripper's opening that is recorded during a motion, metres.
WIDTH_STEP = 0.0005


def straight_tail_start(points: np.ndarray, tol: float = STRAIGHT_TOL) -> int:
    """The index of the first of ``points`` (K, 3), metres, from which every later one lies within ``tol`` of the straight
    line from there to the last point: where a motion's final straight line begins (K - 1 when it has none).

    A later start of a straight tail starts a straight tail too, so the first is found by bisection."""
    rel = np.asarray(points, dtype=np.float64) - points[-1]
    dist = np.linalg.norm(rel, axis=1)

    def straight_from(s: int) -> bool:
        if dist[s] <= tol:
            return True
        along = rel[s:] @ (rel[s] / dist[s])
        off = np.sqrt(np.maximum(dist[s:] ** 2 - along ** 2, 0.0))
        return bool(np.all((off <= tol) & (along >= -tol) & (along <= dist[s] + tol)))

    lo, hi = 0, len(rel) - 1  # straight_from(hi) holds
    while lo < hi:
        mid = (lo + hi) // 2
        if straight_from(mid):
            hi = mid
        else:
            lo = mid + 1
    return hi


class _Tap:
    """The shared record keeper: counts ticks from the runner's events, reports device events to the cell."""

    def __init__(self, cell: Cell):
        self.cell = cell
        self.tick = 1
        self.gripper: Gripper | None = None
        self.moving_until = -math.inf  # when the arm's last trajectory is due to end, seconds of the cell's clock
        self._width: float | None = None

    def on_event(self, event: dict[str, Any]) -> None:
        if event.get("event") == "tick":
            self.tick = int(event["tick"]) + 1
            if self.gripper is not None and self.cell.clock.now() <= self.moving_until:
                self._sample_width(int(event["tick"]))

    def motion_started(self, duration: float, width: float | None) -> None:
        """The arm took a trajectory of ``duration`` seconds with the fingers at ``width`` (recorded with it)."""
        self.moving_until = float(self.cell.clock.now()) + duration
        self._width = width

    def _sample_width(self, tick: int) -> None:
        try:
            width = round(float(self.gripper.width()), 6)  # type: ignore[union-attr]
        except DeviceFault:
            return
        if self._width is None or abs(width - self._width) >= WIDTH_STEP:
            self._width = width
            self.cell.report({"event": "device", "device": "gripper", "call": "width", "tick": tick,
                              "time": round(float(self.cell.clock.now()), 9), "width": width})

    def record(self, device: str, call: str, **detail: Any) -> None:
        self.cell.report({"event": "device", "device": device, "call": call, "tick": self.tick,
                          "time": round(float(self.cell.clock.now()), 9), **detail})


class MonitoredArm(Arm):
    """Records ``execute`` (goal, whether it moves, its duration, where its final straight TCP line begins, the gripper's
    opening then: None when the gripper did not answer), ``stop``, ``reset`` and status changes.

    Args:
        kinematics: the cell's, for the TCP along the trajectory (``fk``).
    """

    def __init__(self, inner: Arm, gripper: Gripper, tap: _Tap, kinematics: Any):
        self.inner, self.gripper, self.tap, self.kinematics = inner, gripper, tap, kinematics
        self._last: MotionStatus | None = None

    def joint_positions(self) -> np.ndarray:
        return self.inner.joint_positions()

    def tool0_pose(self) -> np.ndarray:
        return self.inner.tool0_pose()

    def execute(self, trajectory: JointTrajectory) -> None:
        moves = bool(np.abs(trajectory.positions - trajectory.positions[0]).max() > STILL_RAD)
        try:
            width: float | None = round(float(self.gripper.width()), 6)
        except DeviceFault:  # a gripper that does not answer (a twin's URCap faulted): recorded as unknown, the motion unchanged
            width = None
        tcp = self.kinematics.fk(trajectory.positions)[:, :3, 3]
        self.tap.record("arm", "execute", goal=[round(float(v), 6) for v in trajectory.positions[-1]], moves=moves,
                        duration=round(float(trajectory.duration), 6), gripper_width=width,
                        line_from=round(straight_tail_start(tcp) * trajectory.dt, 6))
        self.tap.motion_started(float(trajectory.duration), width)
        self.inner.execute(trajectory)

    def status(self) -> MotionStatus:
        status = self.inner.status()
        if status is not self._last:
            self._last = status
            self.tap.record("arm", "status", state=status.value)
        return status

    def stop(self) -> None:
        self.tap.record("arm", "stop")
        self.inner.stop()

    def reset(self) -> None:
        self.tap.record("arm", "reset")
        self.inner.reset()

    def __getattr__(self, name: str) -> Any:  # envelope, kinematics ... of the backend
        return getattr(self.inner, name)


class MonitoredGripper(Gripper):
    """Records every ``move`` command."""

    def __init__(self, inner: Gripper, tap: _Tap):
        self.inner, self.tap = inner, tap

    def move(self, width: float, speed: float, force: float) -> None:
        self.tap.record("gripper", "move", width=round(float(width), 6), force=round(float(force), 3))
        self.inner.move(width, speed, force)

    def width(self) -> float:
        return self.inner.width()

    def status(self) -> GripperStatus:
        return self.inner.status()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class MonitoredCamera(Camera):
    """Records each capture: ``ok`` false for no frame or a frame whose depth is unusable."""

    def __init__(self, inner: Camera, tap: _Tap):
        self.inner, self.tap = inner, tap

    def capture(self) -> RGBDFrame:
        try:
            frame = self.inner.capture()
        except DeviceFault as exc:
            self.tap.record("camera", "capture", ok=False, reason=str(exc))
            raise
        valid = float(np.mean(np.isfinite(frame.depth) & (frame.depth > 0)))
        self.tap.record("camera", "capture", ok=valid >= MIN_VALID_DEPTH, valid=round(valid, 4))
        return frame

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


def monitored(cell: Cell) -> tuple[Cell, _Tap]:
    """A copy of ``cell`` whose devices record what happens, and the tap whose ``on_event`` the runner must be given."""
    out = dataclasses.replace(cell)
    tap = _Tap(out)
    out.gripper = MonitoredGripper(cell.gripper, tap)
    out.arm = MonitoredArm(cell.arm, cell.gripper, tap, cell.kinematics)
    tap.gripper = cell.gripper
    out.camera = MonitoredCamera(cell.camera, tap)
    return out, tap
