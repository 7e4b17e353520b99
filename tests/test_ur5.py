"""The UR5 backend through a recording seam over ur_rtde's interfaces.

Every call the backend makes goes through :class:`Seam`, which looks the
method up on ur_rtde's own classes (``rtde_control.RTDEControlInterface``,
``rtde_receive.RTDEReceiveInterface``, ``dashboard_client.DashboardClient``),
checks the arguments against the signature ur_rtde's bindings declare, records
the call, and hands it to :class:`FakeController`, a controller that follows
``servoJ`` exactly and can be made to stop itself.
"""

from __future__ import annotations

import datetime
import re
import threading
import time
from typing import Any

import numpy as np
import pytest

dashboard_client = pytest.importorskip("dashboard_client")
rtde_control = pytest.importorskip("rtde_control")
rtde_receive = pytest.importorskip("rtde_receive")

from bt_grasp.collision import tcp_in_flange_frame  # noqa: E402
from bt_grasp.kinematics import UR5Kinematics  # noqa: E402
from bt_grasp.motion import EnvelopeViolation, JointTrajectory, SafetyEnvelope, finite_differences, plan_joint_motion  # noqa: E402
from hal.interfaces import DeviceFault, MotionStatus  # noqa: E402
import hal.real.ur5 as ur5_module  # noqa: E402
from hal.real.ur5 import URArm, pose_from_vector, vector_from_pose  # noqa: E402

Q0 = np.array([np.pi, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
Q1 = Q0 + np.array([0.3, -0.2, 0.25, 0.1, 0.2, -0.3])


def _split_params(text: str) -> list[str]:
    """Top-level comma split of a pybind11 parameter list (defaults hold brackets)."""
    parts, depth, current = [], 0, ""
    for ch in text:
        depth += ch in "[(<"
        depth -= ch in "])>"
        if ch == "," and depth == 0:
            parts.append(current.strip())
            current = ""
        else:
            current += ch
    return [p for p in parts + [current.strip()] if p]


def binding_signature(cls: type, name: str) -> list[tuple[str, str, bool]]:
    """(name, type, has_default) of each parameter after ``self``, read off ur_rtde's pybind11 docstring."""
    doc = (getattr(cls, name).__doc__ or "").strip().splitlines()[0]
    m = re.match(rf"{name}\(self: [\w.]+(?:, (.*))?\) -> .*$", doc)
    assert m, f"cannot read {cls.__name__}.{name}'s signature from {doc!r}"
    params = []
    for p in _split_params(m.group(1) or ""):
        head, _, default = p.partition(" = ")
        pname, _, ptype = head.partition(": ")
        params.append((pname, ptype, bool(default)))
    return params


def _conforms(value: Any, ptype: str) -> bool:
    if ptype == "float":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if ptype == "int":
        return isinstance(value, int) and not isinstance(value, bool)
    if ptype == "bool":
        return isinstance(value, bool)
    if ptype == "str":
        return isinstance(value, str)
    if ptype == "list[float]":
        return isinstance(value, list) and all(_conforms(v, "float") for v in value)
    if ptype == "datetime.timedelta":
        return isinstance(value, datetime.timedelta)
    raise AssertionError(f"the seam does not know ur_rtde's type {ptype!r}")


class Seam:
    """Stands where a ur_rtde interface stands: checks each call against the real binding, records it, forwards it."""

    def __init__(self, real: type, handler: Any, log: list[tuple[str, tuple]]):
        self._real, self._handler, self._log = real, handler, log

    def __getattr__(self, name: str) -> Any:
        if not hasattr(self._real, name):
            raise AttributeError(f"ur_rtde's {self._real.__name__} has no method {name!r}")
        params = binding_signature(self._real, name)

        def call(*args: Any) -> Any:
            required = sum(not d for _, _, d in params)
            assert required <= len(args) <= len(params), f"{name}{args}: ur_rtde takes {required} to {len(params)} arguments"
            for value, (pname, ptype, _) in zip(args, params):
                assert _conforms(value, ptype), f"{name}: argument {pname}={value!r} is not {ptype}"
            self._log.append((name, args))
            return getattr(self._handler, name)(*args)

        return call


class FakeController:
    """A UR controller that tracks servoJ exactly; ``protective_stop_after``: servoJ calls before it stops itself.

    As a real controller's, its changes show on a later update, not at once: an
    unlocked protective stop reads as one for ``unlock_updates`` more safety-mode
    reads, an uploaded script as not running for ``script_start_reads`` more
    ``isProgramRunning`` reads (None: never).  Each interface has its own
    connection (:class:`Interface`); a lost one keeps handing out the last data,
    as ur_rtde's receive interface does; ``reachable`` False makes reconnecting fail.
    """

    def __init__(self, q: np.ndarray, protective_stop_after: int | None = None, script_dies_after: int | None = None, sleep: float = 0.0,
                 unlock_updates: int | None = 2, script_start_reads: int | None = 2):
        self.q = np.asarray(q, dtype=float).copy()
        self.safety_mode, self.protective, self.emergency, self.running = 1, False, False, True
        self.tcp = [0.0] * 6
        self.servo_calls, self.teaching = 0, False
        self.protective_stop_after, self.script_dies_after, self.sleep = protective_stop_after, script_dies_after, sleep
        self.unlock_updates, self.script_start_reads = unlock_updates, script_start_reads
        self.unlocking: int | None = None  # safety-mode reads left before an unlock shows
        self.starting: int | None = None  # isProgramRunning reads left before an uploaded script runs
        self.connected = {"control": True, "receive": True, "dashboard": True}
        self.reachable, self.reconnects = True, []
        self.kin = UR5Kinematics()
        self.lock = threading.Lock()

    # RTDEControlInterface
    def setTcp(self, tcp: list) -> bool:
        self.tcp = list(tcp)
        return True

    def setPayload(self, mass: float, cog: list) -> bool:
        return 0.0 <= mass <= 5.0

    def isProgramRunning(self) -> bool:
        if self.starting is not None:
            if self.starting == 0:
                self.starting, self.running = None, True
            else:
                self.starting -= 1
        return self.running

    def initPeriod(self) -> datetime.timedelta:
        return datetime.timedelta(seconds=time.monotonic())

    def waitPeriod(self, t_start: datetime.timedelta) -> None:
        time.sleep(self.sleep)

    def servoJ(self, q: list, speed: float, acceleration: float, t: float, lookahead: float, gain: float) -> bool:
        with self.lock:
            if not self.running:
                return False
            self.servo_calls += 1
            if self.protective_stop_after is not None and self.servo_calls > self.protective_stop_after:
                self.safety_mode, self.protective, self.running = 3, True, False  # the controller stops; the script ends
                return False
            if self.script_dies_after is not None and self.servo_calls > self.script_dies_after:
                self.running = False
                return False
            self.q = np.array(q)
            return True

    def servoStop(self, a: float) -> bool:
        return True

    def reuploadScript(self) -> bool:
        self.running, self.starting = False, self.script_start_reads  # sent; it runs on a later cycle
        if self.starting is None:
            self.starting = -1  # never
        return True

    def stopScript(self) -> None:
        self.running = False

    def disconnect(self) -> None:
        pass

    def teachMode(self) -> bool:
        self.teaching = True
        return True

    def endTeachMode(self) -> bool:
        self.teaching = False
        return True

    # RTDEReceiveInterface
    def getActualQ(self) -> list:
        return self.q.tolist()

    def getActualTCPPose(self) -> list:
        return vector_from_pose(self.kin.fk_tool0(self.q) @ pose_from_vector(self.tcp))

    def getSafetyMode(self) -> int:
        if self.unlocking is not None:
            if self.unlocking == 0:
                self.unlocking, self.safety_mode, self.protective = None, 1, False
            else:
                self.unlocking -= 1
        return self.safety_mode

    def isProtectiveStopped(self) -> bool:
        return self.protective

    def isEmergencyStopped(self) -> bool:
        return self.emergency

    def getRuntimeState(self) -> int:
        return 2 if self.running else 1

    # DashboardClient
    def closeSafetyPopup(self) -> None:
        pass

    def unlockProtectiveStop(self) -> None:
        if self.protective and not self.emergency:
            self.unlocking = -1 if self.unlock_updates is None else self.unlock_updates


class Interface:
    """One of ur_rtde's interfaces to a :class:`FakeController`: its own connection; every other call is the controller's."""

    def __init__(self, controller: FakeController, which: str):
        self.controller, self.which = controller, which

    def isConnected(self) -> bool:
        return self.controller.connected[self.which]

    def reconnect(self) -> bool:  # the RTDE interfaces
        if not self.controller.reachable:
            raise RuntimeError("connect: Connection refused")  # what ur_rtde's boost socket raises
        self.controller.connected[self.which] = True
        self.controller.reconnects.append(self.which)
        if self.which == "control":  # ur_rtde's control interface uploads its script again on reconnecting
            self.controller.reuploadScript()
        return True

    def connect(self, timeout_ms: int = 2000) -> None:  # the dashboard
        self.reconnect()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.controller, name)


def make_arm(controller: FakeController, **kwargs: Any) -> tuple[URArm, list[tuple[str, tuple]]]:
    log: list[tuple[str, tuple]] = []
    envelope = SafetyEnvelope(kinematics=UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame()))
    arm = URArm(Seam(rtde_control.RTDEControlInterface, Interface(controller, "control"), log),
                Seam(rtde_receive.RTDEReceiveInterface, Interface(controller, "receive"), log),
                Seam(dashboard_client.DashboardClient, Interface(controller, "dashboard"), log), envelope, **kwargs)
    arm.configure_tool(1.1, (0.0, 0.0, 0.06))
    return arm, log


def sent(log: list[tuple[str, tuple]], name: str = "servoJ") -> list[tuple]:
    return [args for n, args in log if n == name]


def test_the_seam_refuses_what_ur_rtde_would():
    log: list = []
    control = Seam(rtde_control.RTDEControlInterface, FakeController(Q0), log)
    with pytest.raises(AssertionError, match="is not list"):
        control.servoJ(np.zeros(6), 0.0, 0.0, 0.008, 0.1, 300.0)  # a numpy array is not what the binding declares
    with pytest.raises(AssertionError, match="takes"):
        control.servoJ([0.0] * 6, 0.0, 0.0)
    with pytest.raises(AttributeError, match="no method"):
        control.servoJoints([0.0] * 6)
    assert log == []


def test_connect_sets_the_tcp_and_payload_and_reads_the_flange_pose():
    controller = FakeController(Q0)
    arm, log = make_arm(controller)
    assert np.allclose(pose_from_vector(sent(log, "setTcp")[0][0]), tcp_in_flange_frame())
    assert sent(log, "setPayload") == [(1.1, [0.0, 0.0, 0.06])]
    assert np.allclose(arm.tool0_pose(), UR5Kinematics().fk_tool0(Q0), atol=1e-9)
    assert np.allclose(arm.joint_positions(), Q0)
    with pytest.raises(DeviceFault, match="refused the payload"):
        arm.configure_tool(12.0, (0.0, 0.0, 0.0))


def test_a_trajectory_is_streamed_sample_by_sample_then_servo_stops():
    controller = FakeController(Q0)
    arm, log = make_arm(controller)
    trajectory = plan_joint_motion(np.stack([Q0, Q1]))
    arm.execute(trajectory)
    assert arm.wait(10.0) is MotionStatus.SUCCEEDED
    streamed = sent(log)
    assert len(streamed) == len(trajectory.positions)
    assert np.allclose([args[0] for args in streamed], trajectory.positions)
    assert all(args[3] == trajectory.dt and args[4] == arm.lookahead_time and args[5] == arm.gain for args in streamed)
    names = [n for n, _ in log]
    assert names.index("servoStop") > max(i for i, n in enumerate(names) if n == "servoJ")


@pytest.mark.parametrize("problem", ["too_fast", "wrong_start", "outside_workspace"])
def test_nothing_is_sent_that_the_envelope_rejects(problem):
    controller = FakeController(Q0)
    arm, log = make_arm(controller)
    if problem == "too_fast":
        trajectory = JointTrajectory(np.linspace(Q0, Q1, 10), 0.008)
    elif problem == "wrong_start":
        trajectory = plan_joint_motion(np.stack([Q0 + 0.05, Q1]))
    else:
        down = Q0.copy()
        down[1], down[2] = -0.2, 0.2  # shoulder lowered far: the TCP dives under the table
        trajectory = plan_joint_motion(np.stack([Q0, down]))
    with pytest.raises(EnvelopeViolation):
        arm.execute(trajectory)
    assert sent(log) == [] and arm.status() is MotionStatus.IDLE


def test_stop_decelerates_within_the_limits():
    controller = FakeController(Q0, sleep=0.001)
    arm, log = make_arm(controller)
    trajectory = plan_joint_motion(np.stack([Q0, Q0 + np.array([2.5, 0.0, 0.0, 0.0, 0.0, 0.0])]))  # 1.2 s: at full speed after a third
    arm.execute(trajectory)
    while controller.servo_calls < len(trajectory.positions) // 3:
        time.sleep(0.001)
    arm.stop()
    assert arm.wait(10.0) is MotionStatus.STOPPED
    streamed = np.array([args[0] for args in sent(log)])
    assert len(streamed) < len(trajectory.positions)
    v, a, j = finite_differences(streamed, trajectory.dt)
    limits = arm.envelope.limits
    assert np.all(np.abs(v) <= np.array(limits.max_velocity) * 1.001)
    assert np.all(np.abs(a) <= np.array(limits.max_acceleration) * 1.001)
    assert np.abs(streamed[-1] - streamed[-2]).max() < 1e-5  # at rest at the end (below 1.3 mrad/s)
    assert not np.allclose(streamed[-1], Q1, atol=1e-3)


def test_a_protective_stop_ends_the_stream_and_blocks_motion_until_reset():
    controller = FakeController(Q0, protective_stop_after=40)
    arm, log = make_arm(controller)
    arm.execute(plan_joint_motion(np.stack([Q0, Q1])))
    assert arm.wait(10.0) is MotionStatus.PROTECTIVE_STOP
    assert len(sent(log)) == 41 and "protective stop" in arm.last_error
    before = len(log)
    with pytest.raises(DeviceFault, match="stopped by the controller"):
        arm.execute(plan_joint_motion(np.stack([arm.joint_positions(), Q0])))
    assert sent(log[before:]) == []
    controller.protective_stop_after = None
    arm.reset()
    assert sent(log, "unlockProtectiveStop") and sent(log, "reuploadScript")
    assert arm.status() is MotionStatus.IDLE
    arm.execute(plan_joint_motion(np.stack([arm.joint_positions(), Q0])))
    assert arm.wait(10.0) is MotionStatus.SUCCEEDED


def test_a_call_the_controller_never_answers_is_a_protective_stop_and_nothing_more_is_sent(monkeypatch):
    """A controller that stops answering while a trajectory streams (ur_rtde's call blocks): status() reads a
    protective stop once the call has taken CALL_TIMEOUT, the stream sends nothing after the call returns late, the
    late return does not turn the stop into a finished motion, and reset waits for the stream to end."""
    monkeypatch.setattr(ur5_module, "CALL_TIMEOUT", 0.05)
    controller = FakeController(Q0)
    answer = threading.Event()
    servo = controller.servoJ

    def servo_j_that_hangs(*args: Any) -> bool:
        if controller.servo_calls == 20:
            answer.wait(10.0)
        return servo(*args)

    controller.servoJ = servo_j_that_hangs  # type: ignore[method-assign]
    arm, log = make_arm(controller)
    arm.execute(plan_joint_motion(np.stack([Q0, Q1])))
    deadline = time.monotonic() + 10.0
    while arm.status() is not MotionStatus.PROTECTIVE_STOP and time.monotonic() < deadline:
        time.sleep(0.01)
    assert arm.status() is MotionStatus.PROTECTIVE_STOP and "has not answered ur_rtde's servoJ" in arm.last_error
    with pytest.raises(DeviceFault, match="has not returned: the controller does not answer"):
        arm.reset()
    answer.set()
    arm.wait(10.0)
    assert len(sent(log)) == 21 and sent(log, "servoStop") == []  # the late call, and nothing after it
    assert arm.status() is MotionStatus.PROTECTIVE_STOP
    arm.reset()
    assert arm.status() is MotionStatus.IDLE
    arm.execute(plan_joint_motion(np.stack([arm.joint_positions(), Q0])))
    assert arm.wait(10.0) is MotionStatus.SUCCEEDED


def test_a_stop_while_idle_is_seen_and_an_emergency_stop_is_not_reset():
    controller = FakeController(Q0)
    arm, _ = make_arm(controller)
    controller.safety_mode, controller.emergency = 7, True
    assert arm.status() is MotionStatus.PROTECTIVE_STOP
    assert "robot emergency stop" in arm.last_error
    with pytest.raises(DeviceFault, match="still stopped"):
        arm.reset()


def test_a_refused_servoj_stops_the_motion_and_refuses_the_next():
    controller = FakeController(Q0, script_dies_after=25)
    arm, log = make_arm(controller)
    arm.execute(plan_joint_motion(np.stack([Q0, Q1])))
    assert arm.wait(10.0) is MotionStatus.STOPPED
    assert "refused servoJ" in arm.last_error
    with pytest.raises(DeviceFault, match="control script is not running"):
        arm.execute(plan_joint_motion(np.stack([arm.joint_positions(), Q0])))


def test_a_controller_that_stops_answering_is_a_protective_stop():
    controller = FakeController(Q0)
    arm, log = make_arm(controller)
    calls = {"n": 0}
    servo = controller.servoJ

    def servo_then_drop(*args):
        calls["n"] += 1
        if calls["n"] > 30:
            raise RuntimeError("RTDE control: connection lost")
        return servo(*args)

    controller.servoJ = servo_then_drop
    arm.execute(plan_joint_motion(np.stack([Q0, Q1])))
    assert arm.wait(10.0) is MotionStatus.PROTECTIVE_STOP and "connection to the controller was lost" in arm.last_error
    idle = FakeController(Q0)
    arm, _ = make_arm(idle)
    idle.getSafetyMode = lambda: (_ for _ in ()).throw(RuntimeError("RTDE receive: timeout"))
    assert arm.status() is MotionStatus.PROTECTIVE_STOP and "no answer from the controller" in arm.last_error
    idle.getActualQ = idle.getSafetyMode
    with pytest.raises(DeviceFault, match="arm: no answer from the controller"):
        arm.joint_positions()



def test_reset_waits_for_the_controller_to_leave_the_stop_and_run_the_script():
    controller = FakeController(Q0, protective_stop_after=10, unlock_updates=6, script_start_reads=4)
    arm, log = make_arm(controller)
    arm.execute(plan_joint_motion(np.stack([Q0, Q1])))
    assert arm.wait(10.0) is MotionStatus.PROTECTIVE_STOP
    controller.protective_stop_after = None
    arm.reset()
    names = [n for n, _ in log]
    unlocked = names.index("unlockProtectiveStop")
    uploaded = names.index("reuploadScript")
    assert names[unlocked:uploaded].count("getSafetyMode") >= 7  # read until the unlock showed
    assert names[uploaded:].count("isProgramRunning") >= 5 and controller.running  # read until the script ran
    assert arm.status() is MotionStatus.IDLE
    arm.execute(plan_joint_motion(np.stack([arm.joint_positions(), Q0])))  # taken at once: the script runs
    assert arm.wait(10.0) is MotionStatus.SUCCEEDED


@pytest.mark.parametrize("never", ["unlock", "script"])
def test_reset_fails_clearly_when_the_controller_does_not_follow(never):
    controller = FakeController(Q0, protective_stop_after=10, unlock_updates=None if never == "unlock" else 2,
                                script_start_reads=None if never == "script" else 2)
    arm, _ = make_arm(controller, reset_timeout=0.05)
    arm.execute(plan_joint_motion(np.stack([Q0, Q1])))
    assert arm.wait(10.0) is MotionStatus.PROTECTIVE_STOP
    message = "still stopped 0.05 s after the unlock" if never == "unlock" else "did not start within 0.05 s of its upload"
    with pytest.raises(DeviceFault, match=message):
        arm.reset()
    assert arm.status() is MotionStatus.PROTECTIVE_STOP


def test_a_refused_unlock_is_the_arms_fault():
    controller = FakeController(Q0)
    arm, _ = make_arm(controller)
    controller.safety_mode, controller.protective = 3, True

    def too_soon() -> None:
        raise RuntimeError("Unlock protective stop failure: Protective stop can only be unlocked 5s after occurrence")

    controller.unlockProtectiveStop = too_soon
    with pytest.raises(DeviceFault, match="refused to unlock the protective stop .*5s after occurrence"):
        arm.reset()


@pytest.mark.parametrize("which", ["receive", "control"])
def test_a_lost_connection_is_a_protective_stop_with_nothing_sent_and_reset_reconnects(which):
    controller = FakeController(Q0)
    arm, log = make_arm(controller)
    servo = controller.servoJ

    def servo_then_lose(*args: Any) -> bool:
        done = servo(*args)
        if controller.servo_calls == 30:
            controller.connected[which] = False  # ur_rtde keeps its last data; only isConnected() tells
        return done

    controller.servoJ = servo_then_lose
    arm.execute(plan_joint_motion(np.stack([Q0, Q1])))
    assert arm.wait(10.0) is MotionStatus.PROTECTIVE_STOP
    assert f"RTDE {which} connection to the controller is lost" in arm.last_error
    assert len(sent(log)) == 30  # not one servoJ after the loss
    before = len(log)
    with pytest.raises(DeviceFault, match="out of touch"):
        arm.execute(plan_joint_motion(np.stack([Q0, Q1])))
    assert sent(log[before:]) == [] and sent(log[before:], "servoStop") == []
    if which == "receive":
        with pytest.raises(DeviceFault, match="would be its last data"):
            arm.joint_positions()
    arm.reset()
    assert controller.reconnects == [which] and arm.status() is MotionStatus.IDLE
    arm.execute(plan_joint_motion(np.stack([arm.joint_positions(), Q0])))
    assert arm.wait(10.0) is MotionStatus.SUCCEEDED


def test_a_controller_that_cannot_be_reached_again_is_not_reset():
    controller = FakeController(Q0)
    arm, _ = make_arm(controller)
    controller.connected["receive"] = controller.connected["dashboard"] = False
    controller.reachable = False
    assert arm.status() is MotionStatus.PROTECTIVE_STOP
    with pytest.raises(DeviceFault, match="cannot reconnect to the controller .*Connection refused"):
        arm.reset()
    assert arm.status() is MotionStatus.PROTECTIVE_STOP
    controller.reachable = True
    arm.reset()
    assert sorted(controller.reconnects) == ["dashboard", "receive"] and arm.status() is MotionStatus.IDLE
