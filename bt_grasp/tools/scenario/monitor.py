"""A cell whose devices record every command and every observed state change, for checks over a whole run.

:func:`monitored` wraps a cell's arm, gripper and camera (after fault
injection, so that what is recorded is what the tree saw and did).  Each
record is an event ``{"event": "device", "device", "call", "tick", "time",
...}`` handed to the cell's event sinks, and so to the run log; ``tick`` is
the tick during which it happened (the runner reports tick ``k`` once it
is over).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from behaviours.cell import MIN_VALID_DEPTH
from bt_grasp.motion import JointTrajectory
from hal.interfaces import Arm, Camera, Cell, DeviceFault, Gripper, GripperStatus, MotionStatus, RGBDFrame

#: Joint displacement below which a trajectory does not move the arm, radians.
STILL_RAD = 1e-4


class _Tap:
    """The shared record keeper: counts ticks from the runner's events, reports device events to the cell."""

    def __init__(self, cell: Cell):
        self.cell = cell
        self.tick = 1

    def on_event(self, event: dict[str, Any]) -> None:
        if event.get("event") == "tick":
            self.tick = int(event["tick"]) + 1

    def record(self, device: str, call: str, **detail: Any) -> None:
        self.cell.report({"event": "device", "device": device, "call": call, "tick": self.tick,
                          "time": round(float(self.cell.clock.now()), 9), **detail})


class MonitoredArm(Arm):
    """Records ``execute`` (goal, whether it moves, the gripper's opening then: None when the gripper did not answer), ``stop``,
    ``reset`` and status changes."""

    def __init__(self, inner: Arm, gripper: Gripper, tap: _Tap):
        self.inner, self.gripper, self.tap = inner, gripper, tap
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
        self.tap.record("arm", "execute", goal=[round(float(v), 6) for v in trajectory.positions[-1]], moves=moves,
                        duration=round(float(trajectory.duration), 6), gripper_width=width)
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
    out.arm = MonitoredArm(cell.arm, cell.gripper, tap)
    out.camera = MonitoredCamera(cell.camera, tap)
    return out, tap
