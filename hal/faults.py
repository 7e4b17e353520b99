"""Fault injection on any backend: wrappers around a cell's devices that misbehave on a schedule.

A schedule is data, a list of entries such as::

    - {device: camera, kind: dropped_frame, at: 1.0, duration: 0.5}
    - {device: arm, kind: protective_stop, motion: 2, progress: 0.5}
    - {device: gripper, kind: slip, after: 1.5}
    - {device: world, kind: target_moved, at: 2.0, offset: [0.05, 0.0]}

``at`` is a time of the cell's clock in seconds (default 0), ``duration`` how
long a fault lasts (default: for ever), ``count`` how many calls it affects
(default: every call while it lasts).  The kinds:

========  ================  ==============================================================
device    kind              effect
========  ================  ==============================================================
camera    dropped_frame     ``capture`` raises DeviceFault
camera    invalid_depth     frames come with all-invalid (zero) depth
camera    stale_frame       ``capture`` returns the last frame taken before the fault began
camera    holes             a ``fraction`` (default 0.3) of depth pixels, in blobs, read 0
arm       protective_stop   part-way (``progress``, default 0.5) through the ``motion``-th
                            trajectory started after ``at`` (default the first), the arm
                            stops and reports a protective stop until ``reset``; with
                            ``motion: 0``, at ``at`` whatever the arm is doing (still,
                            while the tree plans)
arm       refuse_start      ``execute`` raises DeviceFault
arm       lag               trajectories start ``delay`` seconds (default 0.5) late
arm       disconnect        the controller closes its clients' connections on ``port``
                            (``rtde``, ``dashboard``, ``script``; default every port)
arm       frozen            the controller stops answering (no data, no replies) while it lasts
gripper   no_response       commands are ignored and the status reads FAULT
gripper   stall             the fingers stop where they are and the status reads FAULT
gripper   slip              ``after`` seconds (default 1) after the gripper reports an
                            object, it opens 2 cm with minimum force: the object slips
                            (every hold while the fault lasts, or ``count`` holds)
gripper   disconnect        the URCap closes every open connection
gripper   fault             the fault register reads ``code`` (default 14, overcurrent)
detector  miss              the detector finds nothing (or not ``target``, when given)
world     target_moved      the object ``target`` (default: the first) moves by ``offset`` (x, y),
                            unless it lies in a bin or in the hand (a part bumped where it lies)
world     light             the light level becomes ``level``
world     fence             walls ``height`` (default 8 cm) high stand ``gap`` (default 2 cm)
                            around ``target`` (default: the first) until ``duration`` ends:
                            every top-down grasp of it is in collision (none around one
                            in a bin or in the hand)
========  ================  ==============================================================

World faults need a cell that can change its world (the simulated cell).
Faults at the protocol (:data:`PROTOCOL_KINDS`: dropped connections, a
controller that stops answering, a fault code) exist only where there is a
protocol: a twin cell carries them out at its emulators
(:mod:`hal.emulated.protocol_faults`, which also carries out the camera's
dropped frames, invalid depth and holes, the gripper's silence and stall,
and the arm's protective stop at the emulators instead of in these wrappers).
Every injected fault is reported to the cell's event sinks (and so to the
run log) as ``{"event": "fault", "time", "device", "kind", "detail"}``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from bt_grasp.motion import JointTrajectory
from bt_grasp.specs import ROBOTIQ_2F140
from hal.interfaces import Arm, Camera, Cell, DeviceFault, Gripper, GripperStatus, MotionStatus, RGBDFrame

KINDS: dict[str, tuple[str, ...]] = {
    "camera": ("dropped_frame", "invalid_depth", "stale_frame", "holes"),
    "arm": ("protective_stop", "refuse_start", "lag", "disconnect", "frozen"),
    "gripper": ("no_response", "stall", "slip", "disconnect", "fault"),
    "detector": ("miss",),
    "world": ("target_moved", "light", "fence"),
}
_PARAMS = {"at", "duration", "count", "fraction", "motion", "progress", "delay", "after", "target", "offset", "level", "gap", "height",
           "code", "port"}
#: Kinds that only a cell with protocols to fault can carry out (a twin: :mod:`hal.emulated.protocol_faults`).
PROTOCOL_KINDS = frozenset({("arm", "disconnect"), ("arm", "frozen"), ("gripper", "disconnect"), ("gripper", "fault")})
#: The controller's ports a dropped connection may name.
ARM_PORTS = ("rtde", "dashboard", "script")


@dataclass(frozen=True)
class FaultSpec:
    """One scheduled fault (see the module's table for the kinds and their parameters)."""

    device: str
    kind: str
    at: float = 0.0
    duration: float = math.inf
    count: int | None = None
    params: Mapping[str, Any] = field(default_factory=dict)

    def active(self, t: float) -> bool:
        return self.at <= t < self.at + self.duration

    @classmethod
    def from_dict(cls, entry: Mapping[str, Any], where: str = "fault") -> "FaultSpec":
        """A fault from a schedule entry.

        Raises:
            ValueError: naming ``where``, for an unknown device, kind or key, or a bad value.
        """
        if not isinstance(entry, Mapping):
            raise ValueError(f"{where}: a fault is a mapping with 'device' and 'kind', got {entry!r}")
        device, kind = entry.get("device"), entry.get("kind")
        if device not in KINDS:
            raise ValueError(f"{where}: unknown device {device!r} (one of {', '.join(KINDS)})")
        if kind not in KINDS[device]:
            raise ValueError(f"{where}: unknown {device} fault {kind!r} (one of {', '.join(KINDS[device])})")
        unknown = set(entry) - _PARAMS - {"device", "kind"}
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {', '.join(sorted(unknown))} (allowed: {', '.join(sorted(_PARAMS))})")
        for key in ("at", "duration", "fraction", "progress", "delay", "after", "level", "gap", "height"):
            if key in entry and (not isinstance(entry[key], (int, float)) or isinstance(entry[key], bool) or entry[key] < 0):
                raise ValueError(f"{where}: '{key}' must be a non-negative number, got {entry[key]!r}")
        for key, least in (("count", 1), ("motion", 0)):
            if key in entry and (not isinstance(entry[key], int) or isinstance(entry[key], bool) or entry[key] < least):
                raise ValueError(f"{where}: '{key}' must be an integer of at least {least}, got {entry[key]!r}")
        if "code" in entry and (not isinstance(entry["code"], int) or isinstance(entry["code"], bool) or not 1 <= entry["code"] <= 255):
            raise ValueError(f"{where}: 'code' must be a fault code from 1 to 255, got {entry['code']!r}")
        if "port" in entry and entry["port"] not in ARM_PORTS:
            raise ValueError(f"{where}: 'port' must be one of {', '.join(ARM_PORTS)}, got {entry['port']!r}")
        if "offset" in entry and (not isinstance(entry["offset"], (list, tuple)) or len(entry["offset"]) != 2):
            raise ValueError(f"{where}: 'offset' must be [dx, dy] in metres, got {entry['offset']!r}")
        params = {k: v for k, v in entry.items() if k not in ("device", "kind", "at", "duration", "count")}
        return cls(device, kind, float(entry.get("at", 0.0)), float(entry.get("duration", math.inf)), entry.get("count"), params)


def parse_schedule(entries: Sequence[Mapping[str, Any]], where: str = "faults") -> list[FaultSpec]:
    """Faults from a list of schedule entries (``ValueError`` names the bad entry)."""
    if not isinstance(entries, Sequence) or isinstance(entries, (str, bytes)):
        raise ValueError(f"{where}: a fault schedule is a list of faults, got {entries!r}")
    return [FaultSpec.from_dict(e, f"{where}[{i}]") for i, e in enumerate(entries)]


class WorldControl(Protocol):
    """What a cell offers for world faults (the simulated cell implements it)."""

    def move_object(self, name: str | None, dx: float, dy: float) -> tuple[str, str]: ...

    def set_light(self, level: float) -> None: ...

    def fence_object(self, name: str | None, gap: float, height: float) -> tuple[str, list[int], str]: ...

    def remove_fence(self, walls: list[int]) -> None: ...


class _Injector:
    """Shared bookkeeping: the clock, the faults of one device, their call counts, and reporting."""

    def __init__(self, device: str, faults: Sequence[FaultSpec], cell: Cell):
        self.device = device
        self.faults = [f for f in faults if f.device == device]
        self.cell = cell
        self.calls: dict[int, int] = {}
        self.reported: set[int] = set()

    def now(self) -> float:
        return float(self.cell.clock.now())

    def firing(self, kind: str) -> FaultSpec | None:
        """The first fault of ``kind`` active now that still has calls left (counting this call)."""
        t = self.now()
        for i, f in enumerate(self.faults):
            if f.kind != kind or not f.active(t):
                continue
            used = self.calls.get(i, 0)
            if f.count is not None and used >= f.count:
                continue
            self.calls[i] = used + 1
            self.report(i, f)
            return f
        return None

    def report(self, index: int, fault: FaultSpec, detail: str = "") -> None:
        """Report a fault entry the first time it takes effect."""
        if index in self.reported:
            return
        self.reported.add(index)
        self.cell.report({"event": "fault", "time": round(self.now(), 9), "device": fault.device, "kind": fault.kind,
                          "detail": detail or ", ".join(f"{k}={v}" for k, v in fault.params.items())})


class FaultyCamera(Camera):
    """A camera that drops frames, loses its depth, repeats old frames or grows holes on schedule."""

    def __init__(self, inner: Camera, injector: _Injector):
        self.inner, self.injector = inner, injector
        self._history: list[RGBDFrame] = []

    def capture(self) -> RGBDFrame:
        inj = self.injector
        if inj.firing("dropped_frame"):
            raise DeviceFault("camera", "no frame arrived (injected: dropped frame)")
        stale = inj.firing("stale_frame")
        if stale is not None:
            older = [f for f in self._history if f.stamp < stale.at]
            if older:
                return older[-1]
        frame = self.inner.capture()
        if not self._history or self._history[-1].index != frame.index:
            self._history = (self._history + [frame])[-30:]
        if inj.firing("invalid_depth"):
            frame = dataclasses.replace(frame, depth=np.zeros_like(frame.depth))
        holes = inj.firing("holes")
        if holes is not None:
            frame = dataclasses.replace(frame, depth=_with_holes(frame.depth, float(holes.params.get("fraction", 0.3)), frame.index))
        return frame


def _with_holes(depth: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """Zero out blobs of a depth image (coarse random cells, upsampled) covering about ``fraction`` of it."""
    rng = np.random.default_rng([seed, 4])
    h, w = depth.shape
    cells = rng.random((math.ceil(h / 16), math.ceil(w / 16))) < fraction
    mask = np.kron(cells, np.ones((16, 16), dtype=bool))[:h, :w]
    out = depth.copy()
    out[mask] = 0.0
    return out


class FaultyArm(Arm):
    """An arm that stops itself part-way, refuses to start, or starts late on schedule."""

    def __init__(self, inner: Arm, injector: _Injector):
        self.inner, self.injector = inner, injector
        self.envelope = inner.envelope
        self.motions = 0
        self._started = 0.0
        self._duration = 0.0
        self._pending: tuple[JointTrajectory, float] | None = None
        self._stopped = False

    def joint_positions(self) -> np.ndarray:
        return self.inner.joint_positions()

    def tool0_pose(self) -> np.ndarray:
        return self.inner.tool0_pose()

    def execute(self, trajectory: JointTrajectory) -> None:
        inj = self.injector
        if self._stopped:
            raise DeviceFault("arm", "in a protective stop: reset it before moving")
        if inj.firing("refuse_start"):
            raise DeviceFault("arm", "refused to start the trajectory (injected)")
        self.envelope.check(trajectory, current=self.joint_positions())
        self.motions += 1
        lag = inj.firing("lag")
        if lag is not None:
            self._pending = (trajectory, inj.now() + float(lag.params.get("delay", 0.5)))
            return
        self._start(trajectory)

    def _start(self, trajectory: JointTrajectory) -> None:
        self.inner.execute(trajectory)
        self._started, self._duration = self.injector.now(), trajectory.duration

    def status(self) -> MotionStatus:
        inj = self.injector
        if self._stopped:
            return MotionStatus.PROTECTIVE_STOP
        if self._pending is not None:
            trajectory, start_at = self._pending
            if inj.now() < start_at:
                return MotionStatus.MOVING
            self._pending = None
            self._start(trajectory)
        status = self.inner.status()
        if status is MotionStatus.MOVING:
            t = inj.now()
            for i, f in enumerate(inj.faults):
                if f.kind != "protective_stop" or t < f.at or i in inj.calls:
                    continue
                if self.motions == int(f.params.get("motion", 1)) and t - self._started >= float(f.params.get("progress", 0.5)) * self._duration:
                    inj.calls[i] = 1
                    inj.report(i, f, f"motion {self.motions}, {t - self._started:.3f} s in")
                    self.inner.stop()
                    self._stopped = True
                    return MotionStatus.PROTECTIVE_STOP
        return status

    def stop(self) -> None:
        self._pending = None
        self.inner.stop()

    def stop_itself(self, index: int, fault: FaultSpec) -> None:
        """A protective stop at the fault's time, whatever the arm is doing (``motion: 0``; the cell's clock calls this)."""
        if index in self.injector.calls:
            return
        self.injector.calls[index] = 1
        status = self.inner.status()
        self.injector.report(index, fault, f"at t={self.injector.now():.3f} s, the arm {status.value}")
        if status is MotionStatus.MOVING:
            self.inner.stop()
        self._pending = None
        self._stopped = True

    def reset(self) -> None:
        self._stopped = False
        self.inner.reset()


class FaultyGripper(Gripper):
    """A gripper that ignores commands, stalls, or lets its object slip on schedule."""

    def __init__(self, inner: Gripper, injector: _Injector, force_min: float = 10.0):
        self.inner, self.injector = inner, injector
        self.force_min = force_min
        self._faulted = False
        self._holding_since: float | None = None
        self._slipped = False

    def move(self, width: float, speed: float, force: float) -> None:
        inj = self.injector
        if inj.firing("no_response"):
            self._faulted = True
            return
        self._faulted = False
        self._holding_since, self._slipped = None, False
        self.inner.move(width, speed, force)

    def width(self) -> float:
        return self.inner.width()

    def status(self) -> GripperStatus:
        inj = self.injector
        if self._faulted:
            return GripperStatus.FAULT
        status = self.inner.status()
        if status is GripperStatus.MOVING and inj.firing("stall"):
            self.inner.move(min(self.inner.width(), ROBOTIQ_2F140.stroke), ROBOTIQ_2F140.speed_min, self.force_min)
            self._faulted = True
            return GripperStatus.FAULT
        if status is GripperStatus.OBJECT_DETECTED and not self._slipped:
            now = inj.now()
            self._holding_since = now if self._holding_since is None else self._holding_since
            for i, f in enumerate(inj.faults):
                slips = inj.calls.get(i, 0)
                if f.kind == "slip" and f.active(now) and slips < (f.count or math.inf) and now - self._holding_since >= float(f.params.get("after", 1.0)):
                    inj.calls[i] = slips + 1
                    inj.report(i, f, f"after holding {now - self._holding_since:.3f} s")
                    self.inner.move(min(self.inner.width() + 0.02, ROBOTIQ_2F140.stroke), 0.1, self.force_min)
                    self._slipped = True
        return status


class FaultyDetector:
    """A detector (anything with ``classes`` and ``detect(rgb, depth)``) that misses on schedule."""

    def __init__(self, inner: Any, injector: _Injector):
        self.inner, self.injector = inner, injector
        self.classes = inner.classes

    def detect(self, rgb: np.ndarray, depth: np.ndarray) -> list[Any]:
        detections = self.inner.detect(rgb, depth)
        fault = self.injector.firing("miss")
        if fault is None:
            return detections
        target = fault.params.get("target")
        return [d for d in detections if target is not None and d.cls != target]


def inject_faults(cell: Cell, schedule: Sequence[FaultSpec | Mapping[str, Any]]) -> Cell:
    """A cell whose devices misbehave as the schedule says (the clock, bins and event sinks are shared).

    World faults are applied as the clock passes their time, so the returned
    cell's clock wraps the original's.

    Raises:
        ValueError: a bad schedule entry, or world faults for a cell without :class:`WorldControl`.
    """
    faults = [f if isinstance(f, FaultSpec) else FaultSpec.from_dict(f, f"faults[{i}]") for i, f in enumerate(schedule)]
    world_faults = [f for f in faults if f.device == "world"]
    if world_faults and not all(hasattr(cell, m) for m in ("move_object", "set_light", "fence_object", "remove_fence")):
        raise ValueError("world faults (target_moved, light, fence) need a cell that controls its world: the simulated cell")
    protocol = sorted({f"{f.device} {f.kind}" for f in faults if (f.device, f.kind) in PROTOCOL_KINDS})
    if protocol:
        raise ValueError(f"{', '.join(protocol)}: a fault at the protocol, for a twin cell (bt-grasp scenario --cell hal/real/twin_cell.yaml)")
    out = dataclasses.replace(cell)
    out.camera = FaultyCamera(cell.camera, _Injector("camera", faults, out))
    out.arm = FaultyArm(cell.arm, _Injector("arm", faults, out))
    out.gripper = FaultyGripper(cell.gripper, _Injector("gripper", faults, out))
    if any(f.device == "detector" for f in faults):
        inner_wrap = cell.wrap_detector
        out.wrap_detector = lambda detector: FaultyDetector(inner_wrap(detector), _Injector("detector", faults, out))
    arm: FaultyArm = out.arm  # type: ignore[assignment]
    timed_stops = [i for i, f in enumerate(arm.injector.faults) if f.kind == "protective_stop" and int(f.params.get("motion", 1)) == 0]
    if world_faults or timed_stops:
        out.clock = _WorldFaultClock(cell.clock, _Injector("world", faults, out), out, timed_stops)  # type: ignore[arg-type]
    return out


class _WorldFaultClock:
    """The cell's clock, applying world faults, and the arm's stops at a time, once their time has come."""

    def __init__(self, inner: Any, injector: _Injector, cell: Any, timed_stops: Sequence[int] = ()):
        self.inner, self.injector, self.cell = inner, injector, cell
        self.timed_stops = list(timed_stops)  # indices of the arm's faults that stop it at a time (motion: 0)
        self.done: set[int] = set()
        self.fences: dict[int, list[int]] = {}  # fault index -> walls standing

    def now(self) -> float:
        return float(self.inner.now())

    def advance_to(self, t: float) -> None:
        self.inner.advance_to(t)
        arm = self.cell.arm
        for i in self.timed_stops:
            if self.now() >= arm.injector.faults[i].at:
                arm.stop_itself(i, arm.injector.faults[i])
        for i in [i for i in self.fences if not self.injector.faults[i].active(self.now())]:
            self.cell.remove_fence(self.fences.pop(i))
        for i, f in enumerate(self.injector.faults):
            if i in self.done or self.now() < f.at:
                continue
            self.done.add(i)
            if f.kind == "fence":
                name, self.fences[i], stays = self.cell.fence_object(f.params.get("target"), float(f.params.get("gap", 0.02)),
                                                                     float(f.params.get("height", 0.08)))
                self.injector.report(i, f, f"no walls around {name}: {stays}" if stays else
                                     f"walls around {name}" + (f" for {f.duration:g} s" if math.isfinite(f.duration) else ""))
            elif f.kind == "target_moved":
                dx, dy = (float(v) for v in f.params.get("offset", (0.05, 0.0)))
                name, stayed = self.cell.move_object(f.params.get("target"), dx, dy)
                self.injector.report(i, f, f"{name} moved by ({dx}, {dy}) m" if not stayed else f"{name} not moved: {stayed}")
            else:
                self.cell.set_light(float(f.params.get("level", 0.3)))
                self.injector.report(i, f, f"light level {f.params.get('level', 0.3)}")
