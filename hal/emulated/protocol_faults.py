"""Faults at the protocol: a fault schedule (the format of :mod:`hal.faults`) carried out by a twin's emulators.

On a twin cell (:mod:`hal.emulated.twin`) the faults that a real device shows
on its wire are not faked by wrappers around the backends: the emulators
produce them, and the real backends meet them as they would on a real cell.
:data:`PROTOCOL_FAULTS` says, for each ``(device, kind)`` of a schedule, which
emulator of the twin takes it (``gripper``: :class:`~hal.emulated.robotiq.EmulatedRobotiq`,
``camera``: :class:`~hal.emulated.realsense.EmulatedD435`, ``controller``: the
emulated UR controller) and how it starts and ends there:

========================  ==========  ==========================================================
fault                     emulator    at the protocol
========================  ==========  ==========================================================
camera dropped_frame      camera      ``stop``: no frames arrive (the backend's wait times out)
camera invalid_depth      camera      ``invalid_depth``: every depth pixel reads 0
camera holes              camera      ``holes``: a ``fraction`` of the depth pixels reads 0
gripper no_response       gripper     ``fault`` 9: the gripper beneath the URCap does not answer it:
                                      motions are not carried out, FLT reads 9
gripper stall             gripper     ``stall``: the fingers hold, ignore motions, FLT reads 14
gripper fault             gripper     ``fault``: FLT reads ``code``, motions are not carried out
gripper disconnect        gripper     every open URCap connection is closed (once)
arm protective_stop       controller  a protective stop, in RTDE's safety mode (once)
arm frozen                controller  the controller answers nothing on any port while it lasts
arm disconnect            controller  the connections on ``port`` (``dashboard`` or ``script``) close (once);
                                      the RTDE port's (``rtde``, or every port) is refused: ur_rtde 1.6.5
                                      crashes on it (:data:`RTDE_DROPS`)
========================  ==========  ==========================================================

A fault starts at ``at`` on the twin cell's clock (its wall clock, from the
moment the cell was opened, the gripper activated first as on a real cell;
a fault at 0 is in effect before the camera's backend opens) and ends when ``duration`` has passed,
or, for the camera's, once ``count`` captures have really met it: a capture
that raised (no frameset) for ``dropped_frame``, a frame with no valid depth
for ``invalid_depth``, a capture returned while it lasted for ``holes``
(a good frameset taken before the fault began may still wait in the
backend's syncer, and a capture that returns it does not count).  The arm's
protective stop takes ``motion`` and ``progress`` as in the simulated cell:
part-way through the ``motion``-th trajectory sent (``motion: 0``: at ``at``).

Adding a fault kind an emulator offers is one entry in
:data:`PROTOCOL_FAULTS` (and the kind in :data:`hal.faults.KINDS`).  Kinds
with no entry (the camera's stale frames, the arm's refusals and lag, the
gripper's slip, the detector's misses) are not faults at a protocol: the
caller injects them with :func:`hal.faults.inject_faults` around the
backends, as on any cell.

Every fault is reported to the cell's event sinks as
``{"event": "fault", "time", "device", "kind", "detail"}``, as
:mod:`hal.faults` reports its own, on the thread that ticks the tree (at the
next clock step or device call), stamped with the moment it took effect;
the arm's protective stop is handed on once the arm's backend reports it
(its status: RTDE's safety mode, up to a controller cycle after the
controller entered it), so that, as in simulation, where the stop and its
report are one, the tree meets the report and the stopped arm in one tick.
"""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from bt_grasp.motion import JointTrajectory
from hal.emulated import ur_dashboard, ur_rtde_server, ur_script
from hal.emulated.robotiq import FAULT_NO_COMMUNICATION, FAULT_OVERCURRENT
from hal.faults import FaultSpec
from hal.interfaces import Arm, Camera, Cell, DeviceFault, MotionStatus, RGBDFrame

#: How often the schedule's thread looks at the clock and the arm's motions, seconds.
POLL = 0.002
#: The controller's ports by the names a schedule's ``port`` gives (None: every port, the controller's own None).
CONTROLLER_PORTS: dict[str | None, tuple[int | None, ...]] = {None: (None,), "rtde": (ur_rtde_server.PORT,), "dashboard": (ur_dashboard.PORT,),
                                                              "script": tuple(ur_script.PORTS)}

#: The arm's ``disconnect`` ports that drop the RTDE connection, which the twin refuses: ur_rtde 1.6.5's control
#: interface does not survive it (its reconnection starts a second receive thread on the socket: a segfault).
RTDE_DROPS = (None, "rtde")


@dataclass(frozen=True)
class ProtocolFault:
    """How one kind of fault is carried out by an emulator of the twin.

    Attributes:
        emulator: the twin's attribute holding the emulator (``gripper``, ``camera``, ``controller``).
        start: starts the fault on the emulator, given the fault's entry.
        end: ends it (None: the fault is an event, over once started).
        counts: for a camera fault, whether a capture met it: ``counts(frame, error)`` with the frame returned
            (None when the capture raised) and the :class:`DeviceFault` raised (None when it returned).
    """

    emulator: str
    start: Callable[[Any, FaultSpec], Any]
    end: Callable[[Any], None] | None = None
    counts: Callable[[RGBDFrame | None, DeviceFault | None], bool] | None = None


def _no_valid_depth(frame: RGBDFrame | None, error: DeviceFault | None) -> bool:
    return frame is not None and not bool((frame.depth > 0).any())


#: The faults a twin's emulators carry out (see the module's description), by ``(device, kind)`` of a schedule.
PROTOCOL_FAULTS: dict[tuple[str, str], ProtocolFault] = {
    ("camera", "dropped_frame"): ProtocolFault("camera", lambda d, f: d.inject("stop"), lambda d: d.clear("stop"),
                                               lambda frame, error: error is not None),
    ("camera", "invalid_depth"): ProtocolFault("camera", lambda d, f: d.inject("invalid_depth"), lambda d: d.clear("invalid_depth"),
                                               _no_valid_depth),
    ("camera", "holes"): ProtocolFault("camera", lambda d, f: d.inject("holes", float(f.params.get("fraction", 0.3))),
                                       lambda d: d.clear("holes"), lambda frame, error: frame is not None),
    ("gripper", "no_response"): ProtocolFault("gripper", lambda g, f: g.inject("fault", FAULT_NO_COMMUNICATION), lambda g: g.clear("fault")),
    ("gripper", "stall"): ProtocolFault("gripper", lambda g, f: g.inject("stall"), lambda g: g.clear("stall")),
    ("gripper", "fault"): ProtocolFault("gripper", lambda g, f: g.inject("fault", int(f.params.get("code", FAULT_OVERCURRENT))), lambda g: g.clear("fault")),
    ("gripper", "disconnect"): ProtocolFault("gripper", lambda g, f: g.drop_connections()),
    ("arm", "protective_stop"): ProtocolFault("controller", lambda c, f: c.protective_stop("injected by the fault schedule")),
    ("arm", "frozen"): ProtocolFault("controller", lambda c, f: c.freeze(), lambda c: c.thaw()),
    ("arm", "disconnect"): ProtocolFault("controller", lambda c, f: [c.drop_connections(port) for port in CONTROLLER_PORTS[f.params.get("port")]]),
}


def split_schedule(faults: Sequence[FaultSpec]) -> tuple[list[FaultSpec], list[FaultSpec]]:
    """The faults the emulators carry out (:data:`PROTOCOL_FAULTS`), and the others (for :func:`hal.faults.inject_faults`)."""
    at_protocol = [f for f in faults if (f.device, f.kind) in PROTOCOL_FAULTS]
    return at_protocol, [f for f in faults if (f.device, f.kind) not in PROTOCOL_FAULTS]


def check_schedule(faults: Sequence[FaultSpec], emulators: Callable[[str], Any]) -> None:
    """Refuse a schedule the twin cannot carry out.

    Args:
        faults: faults of :data:`PROTOCOL_FAULTS`.
        emulators: the twin's emulator of a name (None where the twin has none).

    Raises:
        ValueError: naming the fault: an emulator the twin lacks, a dropped RTDE connection (:data:`RTDE_DROPS`), or a
            ``count`` on a fault that counts no captures.
    """
    for f in faults:
        entry = PROTOCOL_FAULTS[(f.device, f.kind)]
        if emulators(entry.emulator) is None:
            raise ValueError(f"{f.device} {f.kind}: the twin has no emulated {entry.emulator} to carry it out")
        if (f.device, f.kind) == ("arm", "disconnect") and f.params.get("port") in RTDE_DROPS:
            raise ValueError(f"arm disconnect on {f.params.get('port') or 'every port'}: not carried out: ur_rtde 1.6.5's control interface "
                             "reconnects a dropped RTDE connection from its own receive thread and starts a second one on the same "
                             "socket, which crashes the process (docs/emulator.md); give port: dashboard or script")
        if f.count is not None and entry.counts is None:
            raise ValueError(f"{f.device} {f.kind}: 'count' is for the camera's faults (captures that met them); give 'duration'")


class _Active:
    """One fault of the schedule and where it stands."""

    def __init__(self, index: int, spec: FaultSpec, entry: ProtocolFault):
        self.index, self.spec, self.entry = index, spec, entry
        self.started_at: float | None = None
        self.ended = False
        self.met = 0  # captures that met it

    @property
    def timed(self) -> bool:
        """Whether it starts at a time (else part-way through a motion: the arm's protective stop with ``motion`` >= 1)."""
        return not (self.spec.kind == "protective_stop" and int(self.spec.params.get("motion", 1)) >= 1)


class ProtocolFaults:
    """A fault schedule carried out by a twin's emulators (see the module's description).

    Args:
        faults: faults of :data:`PROTOCOL_FAULTS` (checked by :func:`check_schedule`).
        emulators: the twin's emulator of a name (``gripper``, ``camera``, ``controller``).
        clock: the twin cell's clock (``now()``, seconds).
    """

    def __init__(self, faults: Sequence[FaultSpec], emulators: Callable[[str], Any], clock: Any):
        check_schedule(faults, emulators)
        self.emulators, self.clock = emulators, clock
        self.faults = [_Active(i, f, PROTOCOL_FAULTS[(f.device, f.kind)]) for i, f in enumerate(faults)]
        self.motions: list[tuple[float, float]] = []
        """(start on the clock, duration) of each trajectory the arm was sent, s."""
        self._guard = threading.Lock()
        self._pending: list[dict[str, Any]] = []
        self._awaiting_arm: list[dict[str, Any]] = []  # protective stops' reports, until the arm's backend shows them
        self._report: Callable[[dict[str, Any]], None] | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="protocol-faults", daemon=True)
        self.step()  # what is due at once (a fault at 0) is in effect before the backends open
        self._thread.start()

    # ------------------------------------------------------------ the schedule
    def step(self) -> None:
        """Start and end what is due now (the thread calls this every :data:`POLL` seconds)."""
        with self._guard:
            now = float(self.clock.now())
            for a in self.faults:
                if a.started_at is None and now >= a.spec.at and self._due(a, now):
                    self._start(a, now)
                elif a.started_at is not None and not a.ended and now >= (a.spec.at if a.timed else a.started_at) + a.spec.duration:
                    self._end(a)

    def _due(self, a: _Active, now: float) -> bool:
        if a.timed:
            return True
        motion = int(a.spec.params.get("motion", 1))
        if len(self.motions) < motion:
            return False
        started, duration = self.motions[motion - 1]
        return started >= a.spec.at and now - started >= float(a.spec.params.get("progress", 0.5)) * duration

    def _start(self, a: _Active, now: float) -> None:
        a.entry.start(self.emulators(a.entry.emulator), a.spec)
        a.started_at = now
        a.ended = a.entry.end is None
        detail = ", ".join(f"{k}={v}" for k, v in a.spec.params.items())
        if not a.timed:
            started, _ = self.motions[int(a.spec.params.get("motion", 1)) - 1]
            detail = f"motion {a.spec.params.get('motion', 1)}, {now - started:.3f} s in"
        event = {"event": "fault", "time": round(now, 9), "device": a.spec.device, "kind": a.spec.kind,
                 "detail": f"at the {a.entry.emulator} emulator" + (f": {detail}" if detail else "")}
        (self._awaiting_arm if (a.spec.device, a.spec.kind) == ("arm", "protective_stop") else self._pending).append(event)

    def _end(self, a: _Active) -> None:
        assert a.entry.end is not None
        a.entry.end(self.emulators(a.entry.emulator))
        a.ended = True

    def _watch(self) -> None:
        while not self._stop.wait(POLL):
            self.step()
            if all(a.ended for a in self.faults):
                return

    # ------------------------------------------------------------ what the cell saw
    def captured(self, frame: RGBDFrame | None, error: DeviceFault | None) -> None:
        """A capture's outcome: the camera's faults it met count towards their ``count``."""
        with self._guard:
            for a in self.faults:
                counts = a.entry.counts
                if a.started_at is None or a.ended or counts is None or a.spec.count is None or not counts(frame, error):
                    continue
                a.met += 1
                if a.met >= a.spec.count:
                    self._end(a)

    def executed(self, trajectory: JointTrajectory) -> None:
        """A trajectory the arm was sent (the protective stops part-way through one are timed from it)."""
        with self._guard:
            self.motions.append((float(self.clock.now()), float(trajectory.duration)))

    def arm_reported(self, status: MotionStatus) -> None:
        """The arm's backend reported ``status``: a protective stop it shows is handed on with the next :meth:`flush`."""
        if status is MotionStatus.PROTECTIVE_STOP:
            with self._guard:
                self._pending.extend(self._awaiting_arm)
                self._awaiting_arm.clear()

    def flush(self) -> None:
        """Hand the faults that took effect to the cell's event sinks (on the caller's thread)."""
        with self._guard:
            pending, self._pending = self._pending, []
            report = self._report
        if report is not None:
            for event in pending:
                report(event)
        elif pending:
            with self._guard:
                self._pending[:0] = pending

    def attach(self, cell: Cell) -> Cell:
        """A copy of ``cell`` whose camera and arm tell the schedule what they did, and whose clock hands on the faults'
        reports (the devices behave as the cell's own)."""
        out = dataclasses.replace(cell)
        out.camera = _TellingCamera(cell.camera, self)
        out.arm = _TellingArm(cell.arm, self)
        out.clock = _ReportingClock(cell.clock, self)
        self._report = out.report
        self.flush()
        return out

    def close(self) -> None:
        """Stop the schedule's thread (faults in effect stay so: the emulators stop with the twin)."""
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=1.0)


class _TellingCamera(Camera):
    """The cell's camera, each capture's outcome told to the schedule."""

    def __init__(self, inner: Camera, faults: ProtocolFaults):
        self.inner, self.faults = inner, faults

    def capture(self) -> RGBDFrame:
        try:
            frame = self.inner.capture()
        except DeviceFault as exc:
            self.faults.captured(None, exc)
            self.faults.flush()
            raise
        self.faults.captured(frame, None)
        self.faults.flush()
        return frame

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class _TellingArm(Arm):
    """The cell's arm, each trajectory it is sent told to the schedule."""

    def __init__(self, inner: Arm, faults: ProtocolFaults):
        self.inner, self.faults = inner, faults
        self.envelope = inner.envelope

    def joint_positions(self) -> np.ndarray:
        return self.inner.joint_positions()

    def tool0_pose(self) -> np.ndarray:
        return self.inner.tool0_pose()

    def execute(self, trajectory: JointTrajectory) -> None:
        self.inner.execute(trajectory)
        self.faults.executed(trajectory)

    def status(self) -> MotionStatus:
        self.faults.flush()
        status = self.inner.status()
        self.faults.arm_reported(status)  # handed on at the next clock step or device call, as a simulated stop's report
        return status

    def stop(self) -> None:
        self.inner.stop()

    def reset(self) -> None:
        self.inner.reset()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)


class _ReportingClock:
    """The cell's clock, handing on the faults' reports as the run steps it."""

    def __init__(self, inner: Any, faults: ProtocolFaults):
        self.inner, self.faults = inner, faults
        self.realtime = getattr(inner, "realtime", False)

    def now(self) -> float:
        return float(self.inner.now())

    def advance_to(self, t: float) -> None:
        self.inner.advance_to(t)
        self.faults.flush()

