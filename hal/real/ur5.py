"""The UR5 through ur_rtde: the controller's Real-Time Data Exchange (port 30004) and its dashboard (port 29999).

Connect (:meth:`URArm.connect`): an ``RTDEReceiveInterface`` (the robot's
state, refreshed by ur_rtde at the control rate), an ``RTDEControlInterface``
(ur_rtde uploads its control script, which executes ``servoJ`` and the rest)
and a ``DashboardClient`` (to unlock a protective stop).  The TCP
(``T_tool0_tcp`` as the controller's pose vector ``[x, y, z, rx, ry, rz]``)
and the payload (mass in kg, centre of gravity in the flange frame, metres)
are set at once.

Run (:meth:`URArm.execute`): the trajectory passes the safety envelope against
the measured joints before anything is sent; a streaming thread then sends one
``servoJ`` per sample at the trajectory's period (8 ms, the CB3 controller's
125 Hz; ``RTDEControlInterface`` is opened at that frequency, and its
``initPeriod``/``waitPeriod`` time the loop), reads the safety mode every
period, and after the last sample sends ``servoStop`` and waits until the
measured joints settle at the trajectory's end.

Stop (:meth:`URArm.stop`): the thread streams a stop trajectory from the last
commanded sample (:func:`~bt_grasp.motion.plan_stop`: the deceleration and
jerk bounded by the envelope's limits), then ``servoStop``.

Faults: a safety mode other than normal or reduced (a protective stop, a
safeguard stop, an emergency stop, a violation, a fault) makes the status
``PROTECTIVE_STOP`` whether or not the arm was moving (the controller has
already stopped it), and nothing is sent until :meth:`URArm.reset`.  A
``servoJ`` the controller refuses (ur_rtde returns ``False``: its control
script is not running) ends the motion as ``STOPPED`` with the reason in
:attr:`URArm.last_error`; ``execute`` then refuses to start
(:class:`~hal.interfaces.DeviceFault`) until the script runs again.  A
controller that stops answering (ur_rtde raises) is ``PROTECTIVE_STOP`` too,
while streaming or not: nothing is sent to an arm whose state is unknown.
So is a lost connection: ur_rtde's ``RTDEReceiveInterface`` keeps handing out
its last data once its socket is gone, so every reading first asks the
receive and control interfaces' ``isConnected()``.

Reset (:meth:`URArm.reset`): an interface whose connection is lost is
reconnected first (``reconnect()`` on the receive and control interfaces,
``connect()`` on the dashboard; ur_rtde's control ``reconnect`` uploads its
script again).  A protective stop is unlocked through the dashboard; the
controller leaves it on a later update (8 ms at the CB3's 125 Hz), so the
safety mode is polled, once a controller cycle, until it reads normal or
reduced; a stopped control script is uploaded again (``reuploadScript``
returns once it is sent, before the controller runs it), and
``isProgramRunning`` is polled until it runs.  Each wait is bounded by
``reset_timeout`` seconds of the wall clock (the controller's own time, not
the cell's); past it, ``reset`` raises :class:`~hal.interfaces.DeviceFault`
saying what did not happen.

Nothing here is verified on a physical robot: the tests drive it through a
recording seam that has the method names and signatures of ur_rtde's classes
(``tests/test_ur5.py``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import numpy as np
from scipy.spatial.transform import Rotation

from bt_grasp.geometry import invert, pose
from bt_grasp.motion import JointTrajectory, SafetyEnvelope, plan_stop
from hal.interfaces import Arm, DeviceFault, MotionStatus

#: The controller's safety modes (RTDE ``safety_mode``) in which the arm may move.
MOVING_SAFETY_MODES = {1: "normal", 2: "reduced"}
#: The others, by the names of UR's RTDE guide.
STOPPED_SAFETY_MODES = {
    3: "protective stop", 4: "recovery", 5: "safeguard stop", 6: "system emergency stop", 7: "robot emergency stop",
    8: "violation", 9: "fault", 10: "validate joint id", 11: "undefined safety mode", 12: "automatic mode safeguard stop",
    13: "three-position enabling stop",
}
#: How close (radians) the measured joints must come to a trajectory's end for it to have arrived.
ARRIVAL_TOLERANCE = 0.005
#: How long after the last sample the arm may take to arrive, seconds.
SETTLE_TIMEOUT = 2.0
#: How long :meth:`URArm.reset` waits, wall-clock seconds, for the controller to leave a protective stop once it is
#: unlocked, and again for ur_rtde's control script to run once it is uploaded (ur_rtde's own wait for its script is 5 s).
RESET_TIMEOUT = 5.0
#: How long one ur_rtde call of the streaming thread (a servoJ, the servoStop that waits for the control script's
#: acknowledgement) may take, seconds, before the controller counts as not answering: the arm's state is then unknown.
CALL_TIMEOUT = 1.0
#: The safety modes :meth:`URArm.reset` waits out after an unlock; the others need a person (an emergency stop to be
#: released, a safeguard to be closed, the arm moved back within its limits) or a restart of the controller.
UNLOCKABLE_SAFETY_MODES = {3: "protective stop"}

T = TypeVar("T")


def pose_from_vector(v: Any) -> np.ndarray:
    """A 4x4 pose from the controller's pose vector ``[x, y, z, rx, ry, rz]`` (metres, rotation vector in radians)."""
    v = np.asarray(v, dtype=np.float64)
    if v.shape != (6,) or not np.all(np.isfinite(v)):
        raise DeviceFault("arm", f"the controller sent a pose {list(v.reshape(-1))}, not 6 finite numbers")
    return pose(Rotation.from_rotvec(v[3:]).as_matrix(), v[:3])


def vector_from_pose(T: np.ndarray) -> list[float]:
    """The controller's pose vector ``[x, y, z, rx, ry, rz]`` of a 4x4 pose."""
    return [*map(float, T[:3, 3]), *map(float, Rotation.from_matrix(T[:3, :3]).as_rotvec())]


@dataclass(frozen=True)
class URSafetyState:
    """What the controller says of its safety (RTDE).

    Attributes:
        safety_mode: the RTDE safety mode (1 normal, 2 reduced, 3 protective stop ...; see :data:`STOPPED_SAFETY_MODES`).
        protective_stop: the controller reports a protective stop.
        emergency_stop: the controller reports an emergency stop.
        runtime_state: the RTDE runtime state of the program (1 stopped, 2 playing, ...).
    """

    safety_mode: int
    protective_stop: bool
    emergency_stop: bool
    runtime_state: int

    @property
    def stopped(self) -> bool:
        """The arm stopped itself and must not be commanded."""
        return self.protective_stop or self.emergency_stop or self.safety_mode not in MOVING_SAFETY_MODES

    def describe(self) -> str:
        mode = MOVING_SAFETY_MODES.get(self.safety_mode) or STOPPED_SAFETY_MODES.get(self.safety_mode, f"mode {self.safety_mode}")
        flags = [name for name, on in (("protective stop", self.protective_stop), ("emergency stop", self.emergency_stop)) if on]
        return f"safety: {mode}" + (f" ({', '.join(flags)})" if flags else "")


class URArm(Arm):
    """The HAL arm over ur_rtde's interfaces (see the module's description).

    Args:
        control: an ``rtde_control.RTDEControlInterface`` opened at ``1 / envelope.dt`` Hz.
        receive: an ``rtde_receive.RTDEReceiveInterface``.
        dashboard: a connected ``dashboard_client.DashboardClient`` (for :meth:`reset`).
        envelope: the safety envelope every trajectory must pass; its
            kinematics carries the TCP, its limits bound the stop.
        lookahead_time: ``servoJ``'s look-ahead, seconds (0.03 to 0.2; more is smoother and lags more).
        gain: ``servoJ``'s proportional gain (100 to 2000).
        stop_deceleration: ``servoStop``'s deceleration once the stream ends, rad/s^2.
        reset_timeout: how long :meth:`reset` waits for each of the controller's changes (see :data:`RESET_TIMEOUT`), s.
    """

    def __init__(self, control: Any, receive: Any, dashboard: Any, envelope: SafetyEnvelope,
                 lookahead_time: float = 0.1, gain: float = 300.0, stop_deceleration: float = 2.0,
                 reset_timeout: float = RESET_TIMEOUT):
        if not 0.03 <= lookahead_time <= 0.2 or not 100.0 <= gain <= 2000.0:
            raise ValueError(f"servoJ needs lookahead_time in [0.03, 0.2] s and gain in [100, 2000]; got {lookahead_time} and {gain}")
        if not reset_timeout > 0.0:
            raise ValueError(f"reset_timeout must be a positive number of seconds, got {reset_timeout}")
        self.reset_timeout = float(reset_timeout)
        self.control, self.receive, self.dashboard, self.envelope = control, receive, dashboard, envelope
        self.lookahead_time, self.gain, self.stop_deceleration = float(lookahead_time), float(gain), float(stop_deceleration)
        self.last_error: str | None = None
        self._lock = threading.Lock()
        self._status = MotionStatus.IDLE
        self._stop_requested = threading.Event()
        self._thread: threading.Thread | None = None
        self._call: tuple[str, float] | None = None  # the streaming thread's ur_rtde call under way: (name, monotonic start)
        self._unanswered = threading.Event()  # a call took longer than CALL_TIMEOUT: the stream sends nothing more

    @classmethod
    def connect(cls, host: str, envelope: SafetyEnvelope, payload_mass: float, payload_cog: tuple[float, float, float],
                **kwargs: Any) -> "URArm":
        """Open the three interfaces to the controller at ``host``, then set the TCP and the payload.

        Raises:
            DeviceFault: ur_rtde is not installed, the controller does not answer, or refuses the TCP or payload.
        """
        try:
            import dashboard_client
            import rtde_control
            import rtde_receive
        except ImportError as exc:
            raise DeviceFault("arm", f"ur_rtde is not installed ({exc}): pip install 'bt-grasp[hardware]'") from None
        frequency = 1.0 / envelope.dt
        try:
            receive = rtde_receive.RTDEReceiveInterface(host, frequency)
            control = rtde_control.RTDEControlInterface(host, frequency)
            dashboard = dashboard_client.DashboardClient(host)
            dashboard.connect()
        except RuntimeError as exc:
            raise DeviceFault("arm", f"cannot connect to the UR controller at {host}: {exc}") from None
        arm = cls(control, receive, dashboard, envelope, **kwargs)
        arm.configure_tool(payload_mass, payload_cog)
        return arm

    def configure_tool(self, payload_mass: float, payload_cog: tuple[float, float, float]) -> None:
        """Set the controller's TCP (the envelope's ``T_tool0_tcp``) and payload (kg; centre of gravity in the flange frame, m)."""
        T_tool0_tcp = self.envelope.kinematics.T_tool0_tcp
        if not self.control.setTcp(vector_from_pose(T_tool0_tcp)):
            raise DeviceFault("arm", "the controller refused the TCP")
        if not self.control.setPayload(float(payload_mass), [float(c) for c in payload_cog]):
            raise DeviceFault("arm", f"the controller refused the payload ({payload_mass} kg at {list(payload_cog)})")

    # ---------------------------------------------------------------- state
    @staticmethod
    def _connected(interface: Any) -> bool:
        """ur_rtde's ``isConnected()``; an interface that raises asking it is not connected."""
        try:
            return bool(interface.isConnected())
        except RuntimeError:
            return False

    def _lost_connections(self) -> list[str]:
        """The RTDE interfaces (``receive``, ``control``) whose connection to the controller is lost."""
        return [which for which, interface in (("receive", self.receive), ("control", self.control)) if not self._connected(interface)]

    def _receive(self, name: str) -> Any:
        """One reading of the receive interface; a lost connection is the arm's DeviceFault (its last data is stale)."""
        if not self._connected(self.receive):
            raise DeviceFault("arm", f"the RTDE receive connection to the controller is lost ({name} would be its last data): "
                                     "reset reconnects")
        try:
            return getattr(self.receive, name)()
        except RuntimeError as exc:  # ur_rtde raises RuntimeError when the controller stops answering
            raise DeviceFault("arm", f"no answer from the controller ({name}: {exc})") from None

    def joint_positions(self) -> np.ndarray:
        q = np.asarray(self._receive("getActualQ"), dtype=np.float64)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise DeviceFault("arm", f"the controller sent joints {list(q)}, not 6 finite numbers")
        return q

    def tool0_pose(self) -> np.ndarray:
        """``T_base_tool0`` from the controller's measured TCP pose (the TCP set on connection)."""
        return pose_from_vector(self._receive("getActualTCPPose")) @ invert(self.envelope.kinematics.T_tool0_tcp)

    def safety_state(self) -> URSafetyState:
        """The controller's safety state. Raises DeviceFault when the controller does not answer or a connection to it is lost."""
        if not self._connected(self.control):
            raise DeviceFault("arm", "the RTDE control connection to the controller is lost (nothing can be sent): reset reconnects")
        read = self._receive
        return URSafetyState(int(read("getSafetyMode")), bool(read("isProtectiveStopped")), bool(read("isEmergencyStopped")),
                             int(read("getRuntimeState")))

    def status(self) -> MotionStatus:
        """The motion's state; an arm that stopped itself, or a controller that no longer answers, is ``PROTECTIVE_STOP``
        until :meth:`reset` (nothing is sent to an arm whose state is unknown)."""
        call = self._call
        if call is not None and time.monotonic() - call[1] > CALL_TIMEOUT:
            self._unanswered.set()
            self._finish(MotionStatus.PROTECTIVE_STOP, f"the controller has not answered ur_rtde's {call[0]} for "
                                                       f"{time.monotonic() - call[1]:.1f} s (more than {CALL_TIMEOUT} s)")
        with self._lock:
            status = self._status
        if status is not MotionStatus.PROTECTIVE_STOP:
            try:
                safety = self.safety_state()
            except DeviceFault as exc:
                self._finish(MotionStatus.PROTECTIVE_STOP, str(exc))
                return MotionStatus.PROTECTIVE_STOP
            if safety.stopped:
                with self._lock:
                    self._status, self.last_error = MotionStatus.PROTECTIVE_STOP, safety.describe()
                return MotionStatus.PROTECTIVE_STOP
        return status

    # ---------------------------------------------------------------- motion
    def execute(self, trajectory: JointTrajectory) -> None:
        status = self.status()
        if status is MotionStatus.PROTECTIVE_STOP:
            raise DeviceFault("arm", f"stopped by the controller, or out of touch with it ({self.last_error}): "
                                     "a person must clear it, then reset")
        if status is MotionStatus.MOVING:
            raise DeviceFault("arm", "already executing a trajectory: stop it first")
        self.envelope.check(trajectory, current=self.joint_positions())  # before anything is sent
        if not self.control.isProgramRunning():
            raise DeviceFault("arm", "ur_rtde's control script is not running on the controller (stopped on the pendant?): reconnect")
        self._stop_requested.clear()
        with self._lock:
            self._status, self.last_error = MotionStatus.MOVING, None
        self._thread = threading.Thread(target=self._stream, args=(trajectory,), name="ur5-servoj", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Ask the stream to decelerate to a stop (bounded by the envelope's limits); returns at once."""
        self._stop_requested.set()

    def wait(self, timeout: float | None = None) -> MotionStatus:
        """Block until the current motion has ended (tools and tests; the trees poll :meth:`status`)."""
        if self._thread is not None:
            self._thread.join(timeout)
        return self.status()

    def free_drive(self, on: bool) -> None:
        """Let a person move the arm by hand (the controller's teach mode), or hold it where it stands again.

        Raises:
            DeviceFault: a trajectory is streaming, or the controller refuses.
        """
        if on and self._thread is not None and self._thread.is_alive():
            raise DeviceFault("arm", "cannot enter teach mode while a trajectory is streaming")
        if not (self.control.teachMode() if on else self.control.endTeachMode()):
            raise DeviceFault("arm", f"the controller refused to {'enter' if on else 'leave'} teach mode")

    def reset(self) -> None:
        """Reconnect what is disconnected, clear a protective stop through the dashboard and restart ur_rtde's control
        script, waiting (up to :attr:`reset_timeout` s each) for the safety mode to be normal and the script to run.

        Raises:
            DeviceFault: an interface does not reconnect; the controller is
                still stopped (an emergency stop must be released by a person;
                a protective stop can be unlocked only 5 s after it happened);
                or the script does not restart in time.
        """
        if self._thread is not None and self._thread.is_alive():
            raise DeviceFault("arm", "cannot reset while a trajectory is streaming" + (
                f" (its ur_rtde call {self._call[0] if self._call else ''} has not returned: the controller does not answer)"
                if self._unanswered.is_set() else ""))
        self._reconnect()
        safety = self.safety_state()
        if (safety.protective_stop or safety.safety_mode in UNLOCKABLE_SAFETY_MODES) and not safety.emergency_stop:
            try:
                self.dashboard.closeSafetyPopup()
                self.dashboard.unlockProtectiveStop()
            except RuntimeError as exc:  # ur_rtde raises with the dashboard's reply when the controller refuses the unlock
                raise DeviceFault("arm", f"the controller refused to unlock the protective stop ({exc})") from None
            safety = self._await(self.safety_state, lambda state: not state.stopped)
            if safety.stopped:
                raise DeviceFault("arm", f"still stopped {self.reset_timeout:g} s after the unlock ({safety.describe()})")
        if safety.stopped:
            raise DeviceFault("arm", f"still stopped after the reset ({safety.describe()}): a person must clear it first")
        try:
            if not self.control.isProgramRunning():
                if not self.control.reuploadScript():
                    raise DeviceFault("arm", "the controller did not take ur_rtde's control script (reuploadScript failed)")
                if not self._await(self.control.isProgramRunning, bool):
                    raise DeviceFault("arm", f"ur_rtde's control script did not start within {self.reset_timeout:g} s of its upload")
        except RuntimeError as exc:
            raise DeviceFault("arm", f"no answer from the controller while restarting ur_rtde's control script ({exc})") from None
        self._unanswered.clear()
        with self._lock:
            self._status, self.last_error = MotionStatus.IDLE, None

    def _reconnect(self) -> None:
        """Reconnect each interface whose connection is lost (ur_rtde's ``reconnect``; the dashboard's ``connect``)."""
        interfaces = {"receive": self.receive, "control": self.control}
        try:
            for which in self._lost_connections():
                if not interfaces[which].reconnect():
                    raise DeviceFault("arm", f"the RTDE {which} interface did not reconnect to the controller")
            if not self.dashboard.isConnected():
                self.dashboard.connect()
        except RuntimeError as exc:  # ur_rtde raises when the controller cannot be reached
            raise DeviceFault("arm", f"cannot reconnect to the controller ({exc})") from None

    def _await(self, read: Callable[[], T], done: Callable[[T], bool]) -> T:
        """Poll ``read`` once a controller cycle until ``done`` holds of its value or :attr:`reset_timeout` s pass;
        the last value read."""
        deadline = time.monotonic() + self.reset_timeout
        while True:
            value = read()
            if done(value) or time.monotonic() > deadline:
                return value
            time.sleep(self.envelope.dt)

    def _stream(self, trajectory: JointTrajectory) -> None:
        """The streaming thread; a connection lost on the way ends it as a protective stop (the arm's state is unknown)."""
        try:
            self._stream_samples(trajectory)
        except (RuntimeError, DeviceFault) as exc:
            try:
                if self.control.isConnected():  # a stop, where the control connection still stands
                    self.control.servoStop(self.stop_deceleration)
            except RuntimeError:
                pass  # nothing more can be sent: the arm holds the last target it was sent
            self._finish(MotionStatus.PROTECTIVE_STOP, f"the connection to the controller was lost while streaming ({exc})")

    def _stream_samples(self, trajectory: JointTrajectory) -> None:
        """One servoJ per sample, a decelerating tail on a stop request, then servoStop."""
        dt, c = trajectory.dt, self.control
        samples = trajectory.positions
        k, stopping = 0, False
        outcome, error = MotionStatus.SUCCEEDED, None
        while k < len(samples):
            t_start = c.initPeriod()
            safety = self.safety_state()
            if safety.stopped:
                self._finish(MotionStatus.PROTECTIVE_STOP, safety.describe())
                return
            if self._stop_requested.is_set() and not stopping:
                stopping, outcome = True, MotionStatus.STOPPED
                if k == 0:
                    break
                # from the last sample sent, at the velocity and acceleration the stream had reached
                sent = samples[max(k - 3, 0):k]
                sent = np.concatenate([np.repeat(sent[:1], 3 - len(sent), axis=0), sent])
                velocity, acceleration = (sent[2] - sent[1]) / dt, (sent[2] - 2 * sent[1] + sent[0]) / dt**2
                samples, k = plan_stop(sent[2], velocity, self.envelope.limits, dt, acceleration).positions, 1
                if k >= len(samples):
                    break
            if self._unanswered.is_set():
                return  # the controller stopped answering a call: status() reports it, nothing more is sent
            if not self._watched("servoJ", [float(x) for x in samples[k]], 0.0, 0.0, dt, self.lookahead_time, self.gain):
                self._watched("servoStop", self.stop_deceleration)
                self._finish(MotionStatus.STOPPED, f"the controller refused servoJ at sample {k} (its control script stopped)")
                return
            c.waitPeriod(t_start)
            k += 1
        if self._unanswered.is_set():
            return
        self._watched("servoStop", self.stop_deceleration)
        end, deadline = samples[-1], time.monotonic() + SETTLE_TIMEOUT
        while outcome is MotionStatus.SUCCEEDED:
            gap = float(np.abs(self.joint_positions() - end).max())
            if gap < ARRIVAL_TOLERANCE:
                break
            if time.monotonic() > deadline:
                outcome, error = MotionStatus.STOPPED, f"the arm stopped {gap:.4f} rad from the trajectory's end"
                break
            time.sleep(dt)
        safety = self.safety_state()
        if safety.stopped:
            outcome, error = MotionStatus.PROTECTIVE_STOP, safety.describe()
        self._finish(outcome, error)

    def _watched(self, name: str, *args: Any) -> Any:
        """One ur_rtde call of the streaming thread, timed by :meth:`status` (:data:`CALL_TIMEOUT`)."""
        self._call = (name, time.monotonic())
        try:
            return getattr(self.control, name)(*args)
        finally:
            self._call = None

    def _finish(self, status: MotionStatus, error: str | None) -> None:
        """Set the motion's outcome; a protective stop stands until :meth:`reset` (a call that returned late cannot
        turn a controller that did not answer into a finished motion)."""
        with self._lock:
            if self._status is MotionStatus.PROTECTIVE_STOP and status is not MotionStatus.PROTECTIVE_STOP:
                return
            self._status, self.last_error = status, error

    def close(self) -> None:
        """Stop any motion, stop ur_rtde's script and disconnect."""
        self.stop()
        self.wait(timeout=5.0)
        self.control.stopScript()
        for interface in (self.control, self.receive, self.dashboard):
            interface.disconnect()
