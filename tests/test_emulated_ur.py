"""The emulated UR controller (hal/emulated) driven by the real ur_rtde 1.6.5, and our URArm over it.

The controller and its simulated cell run in a child process
(:class:`~hal.emulated.ur_host.TwinHost`: ur_rtde holds the GIL while it
waits for the controller), on a free loopback address 127.0.x.y.  No timing
assertions: the jitter is measured by ``bt-grasp twin jitter``.
"""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest

dashboard_client = pytest.importorskip("dashboard_client")
rtde_control = pytest.importorskip("rtde_control")
rtde_receive = pytest.importorskip("rtde_receive")

from bt_grasp.collision import tcp_in_flange_frame  # noqa: E402
from bt_grasp.kinematics import UR5Kinematics  # noqa: E402
from bt_grasp.motion import SafetyEnvelope, plan_joint_motion  # noqa: E402
from hal.emulated.realtime import RealTimeWorld  # noqa: E402
from hal.emulated.ur_host import TwinHost  # noqa: E402
from hal.interfaces import MotionStatus  # noqa: E402
from hal.real.ur5 import URArm, pose_from_vector  # noqa: E402

FREQUENCY = 125.0


def wait_for(condition, timeout: float = 10.0, step: float = 0.01) -> bool:
    """Poll ``condition`` until it holds (True) or ``timeout`` wall seconds pass (False)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(step)
    return False


def envelope() -> SafetyEnvelope:
    return SafetyEnvelope(kinematics=UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame()))


@pytest.fixture(scope="module")
def ur():
    with TwinHost(unlock_delay=0.5) as process:
        yield process


@pytest.fixture(scope="module")
def arm(ur):
    arm = URArm.connect(ur.host, envelope(), 1.1, (0.0, 0.0, 0.06))
    yield arm
    arm.close()


def test_the_receive_interface_reads_the_simulated_arm(ur, arm):
    receive = rtde_receive.RTDEReceiveInterface(ur.host, FREQUENCY)
    try:
        q = np.array(receive.getActualQ())
        assert np.allclose(q, ur.arm_joints(), atol=2e-3)  # the arm holds still: one cycle apart at most
        T_base_tcp = pose_from_vector(receive.getActualTCPPose())  # the TCP our backend set on connection
        assert np.allclose(T_base_tcp, UR5Kinematics().fk_tool0(q) @ tcp_in_flange_frame(), atol=1e-3)
        assert receive.getSafetyMode() == 1 and not receive.isProtectiveStopped() and receive.getRuntimeState() == 2
        assert receive.getRobotMode() == 7
    finally:
        receive.disconnect()
    with pytest.raises(RuntimeError, match="no_such_variable"):  # the controller answers NOT_FOUND
        rtde_receive.RTDEReceiveInterface(ur.host, FREQUENCY, ["actual_q", "no_such_variable"])
    with pytest.raises(RuntimeError, match="ft_raw_wrench"):  # an e-Series variable: a CB3 does not have it
        rtde_receive.RTDEReceiveInterface(ur.host, FREQUENCY, ["actual_q", "ft_raw_wrench"])


def test_the_control_script_was_uploaded_and_the_tool_set(ur, arm):
    assert arm.control.isProgramRunning()
    dashboard = dashboard_client.DashboardClient(ur.host)
    dashboard.connect()
    try:
        assert dashboard.polyscopeVersion() == "3.15.7.106331"
        assert dashboard.robotmode() == "Robotmode: RUNNING" and dashboard.safetymode() == "Safetymode: NORMAL"
        assert dashboard.programState() == "PLAYING rtde_control" and dashboard.running()
    finally:
        dashboard.disconnect()
    assert not ur.measurements().refusals


def test_urarm_executes_a_planned_trajectory_through_the_emulator(ur, arm):
    q0 = arm.joint_positions()
    q1 = q0 + np.array([0.25, -0.15, 0.2, 0.1, 0.15, -0.2])
    trajectory = plan_joint_motion(np.stack([q0, q1]))
    before = len(ur.measurements().servo_receipts)
    arm.execute(trajectory)
    assert arm.wait(20.0) is MotionStatus.SUCCEEDED, arm.last_error
    assert np.abs(ur.arm_joints() - q1).max() < 0.005  # the simulated arm arrived, not only the controller's report
    m = ur.measurements()
    assert len(m.servo_receipts) - before >= len(trajectory.positions)
    assert max(m.tracking_errors) < 0.05 and not m.safety_events
    arm.execute(plan_joint_motion(np.stack([arm.joint_positions(), q0])))  # back, for the tests after
    assert arm.wait(20.0) is MotionStatus.SUCCEEDED, arm.last_error


def test_a_program_that_is_not_ur_rtdes_is_refused_and_the_script_runs_on(ur, arm):
    with socket.create_connection((ur.host, 30002), timeout=5.0) as s:
        s.sendall(b"def wave():\n  movej([0, -1.57, 0, 0, 0, 0])\nend\n")
    assert wait_for(lambda: any("'wave'" in r for r in ur.measurements().refusals))
    assert arm.control.isProgramRunning()


def test_a_frozen_controller_and_a_dropped_rtde_connection():
    """ur_rtde 1.6.5's receive interface sees the drop (not connected, its data no longer fresh) and reconnects on
    request.  (Its control interface reconnects by itself from its receive thread, which starts a second receive
    thread on the same socket: it crashes the process, so it is not dropped here.)"""
    with TwinHost() as ur:
        receive = rtde_receive.RTDEReceiveInterface(ur.host, FREQUENCY)
        try:
            ur.freeze()  # the controller stops answering: no data packages, the dashboard silent
            time.sleep(0.05)
            frozen = receive.getTimestamp()
            time.sleep(0.3)
            assert receive.getTimestamp() == frozen
            with socket.create_connection((ur.host, 29999), timeout=0.2) as s, pytest.raises(socket.timeout):
                s.recv(100)  # no greeting (ur_rtde's reads give up after 2.5 s: a longer freeze disconnects its clients)
            ur.thaw()
            assert wait_for(lambda: receive.getTimestamp() > frozen)
            assert ur.drop_connections(30004) == 1
            assert wait_for(lambda: not receive.isConnected())
            assert receive.reconnect() and receive.isConnected()
            stamp = receive.getTimestamp()
            assert wait_for(lambda: receive.getTimestamp() > stamp)  # fresh data after the reconnection
        finally:
            receive.disconnect()


def test_contact_with_the_table_is_a_protective_stop_that_the_dashboard_unlocks():
    with TwinHost(unlock_delay=0.5) as ur:
        arm = URArm.connect(ur.host, envelope(), 1.1, (0.0, 0.0, 0.06))
        try:
            q = arm.joint_positions()
            kinematics = arm.envelope.kinematics
            T_base_tcp = kinematics.fk(q)
            T_base_tcp[2, 3] -= 0.45  # straight down, under the table's top: what the envelope refuses, the controller's safety acts
            down = kinematics.ik(T_base_tcp, q_ref=q).best()[0]
            for k in range(1, 1000):
                t = arm.control.initPeriod()
                target = q + (down - q) * min(k / 375, 1.0)  # 3 s to get there
                if not arm.control.servoJ([float(x) for x in target], 0.0, 0.0, 0.008, 0.1, 300.0):
                    break  # the script ended: the controller stopped
                arm.control.waitPeriod(t)
            events = ur.measurements().safety_events
            assert len(events) == 1 and events[0].mode == 3, events
            assert events[0].reason.startswith("contact: finger") and "against table" in events[0].reason, events
            assert arm.status() is MotionStatus.PROTECTIVE_STOP and "protective stop" in arm.last_error
            assert arm.receive.isProtectiveStopped()
            dashboard = dashboard_client.DashboardClient(ur.host)
            dashboard.connect()
            with pytest.raises(RuntimeError, match="5s after occurrence"):  # too soon
                dashboard.unlockProtectiveStop()
            # the unlock delay runs on the controller's clock (the simulated one: behind the wall clock on a loaded machine)
            assert wait_for(lambda: arm.receive.getTimestamp() > events[0].sim_time + 0.5 + 0.02)
            dashboard.unlockProtectiveStop()
            assert wait_for(lambda: arm.receive.getSafetyMode() == 1)
            arm.reset()  # our backend: safety normal, the script uploaded again
            assert arm.status() is MotionStatus.IDLE and wait_for(arm.control.isProgramRunning)
            dashboard.powerOff()
            assert dashboard.robotmode() == "Robotmode: POWER_OFF" and not dashboard.running()
            dashboard.powerOn()
            dashboard.brakeRelease()
            assert dashboard.robotmode() == "Robotmode: RUNNING"
            dashboard.disconnect()
        finally:
            arm.close()


def test_an_e_series_controller_at_500_hz_and_the_commands_it_refuses():
    with TwinHost(version="e-Series") as ur:
        receive = rtde_receive.RTDEReceiveInterface(ur.host)  # no frequency: ur_rtde takes the e-Series' 500 Hz
        control = rtde_control.RTDEControlInterface(ur.host)  # on 5.6 and later it asks the serial number and remote control
        try:
            assert control.isProgramRunning() and control.setTcp([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
            stamp = receive.getTimestamp()
            assert wait_for(lambda: receive.getTimestamp() > stamp + 0.1)
            dashboard = dashboard_client.DashboardClient(ur.host)
            dashboard.connect()
            assert dashboard.isInRemoteControl() and dashboard.polyscopeVersion().startswith("5.11")
            dashboard.disconnect()
            assert not control.setPayload(7.0, [0.0, 0.0, 0.05])  # beyond the UR5's 5 kg: the script's runtime error
            assert control.reuploadScript() and wait_for(control.isProgramRunning)
            assert not control.moveJ(receive.getActualQ())  # not implemented: refused, the script stops
            refusals = ur.measurements().refusals
            assert any("set_payload(7.0 kg)" in r for r in refusals) and any("moveJ (code 1)" in r for r in refusals)
        finally:
            control.disconnect()
            receive.disconnect()


def test_the_real_time_world_steps_paced_and_reports_a_failing_step():
    from hal.sim.cell import make_sim_cell

    cell = make_sim_cell("tabletop", seed=0)
    try:
        with pytest.raises(ValueError, match="speed"):
            RealTimeWorld(cell.world, speed=0.0)
        realtime = RealTimeWorld(cell.world, speed=2.0)
        t0 = realtime.time
        realtime.start()
        assert realtime.wait_until(t0 + 0.2, timeout=10.0)
        realtime.stop()
        realtime.stop()  # idempotent
        assert realtime.overruns.steps >= 48 and not realtime.running

        def broken(t: float) -> None:
            raise ZeroDivisionError("a controller's bug")

        cell.world.controllers.append(broken)
        realtime.start()
        assert not realtime.wait_until(realtime.time + 10.0, timeout=10.0)  # the thread ended on the error
        with pytest.raises(RuntimeError, match="a step raised") as info:
            realtime.stop()
        assert isinstance(info.value.__cause__, ZeroDivisionError)
    finally:
        cell.close()


@pytest.fixture()
def bare_controller():
    """An emulated controller in this process, with ur_rtde's control script started in it as an upload would (no client:
    the tests write RTDE input packages themselves, as the RTDE server hands them over)."""
    from hal.emulated.ur_controller import EmulatedURController
    from hal.emulated.ur_script import Program
    from hal.sim.cell import make_sim_cell

    cell = make_sim_cell("tabletop", seed=0)
    realtime = RealTimeWorld(cell.world)
    controller = EmulatedURController(cell.arm, realtime, unlock_delay=0.5)
    controller.start()
    realtime.start()
    controller.receive_program(Program("def", "rtde_control", "def rtde_control():\n  def rtde_cmd():\n"
                                       "    return read_input_integer_reg(0)\n  end\nend\n", 30002))
    try:
        yield controller
    finally:
        controller.stop()
        realtime.stop()
        cell.close()


def servo_package(q: np.ndarray) -> dict:
    """The input registers of one servoJ as ur_rtde writes them: code 11, q, speed, acceleration, 8 ms, look-ahead, gain."""
    return {"input_int_register_0": 11, **{f"input_double_register_{k}": float(x) for k, x in enumerate(q)},
            "input_double_register_6": 0.0, "input_double_register_7": 0.0, "input_double_register_8": 0.008,
            "input_double_register_9": 0.1, "input_double_register_10": 300.0}


def stream(controller, targets: np.ndarray, stall_every: int = 0) -> None:
    """Hand ``targets`` to the controller one package per 8 ms; every ``stall_every`` packages, the whole emulator stalls
    (its lock held: no physics step, no controller cycle) while the next 25 arrive, as on a loaded machine."""
    k = 0
    while k < len(targets):
        if stall_every and k % stall_every == 0:
            with controller.lock:
                for q in targets[k:k + 25]:
                    controller.apply_inputs(servo_package(q))
                time.sleep(0.2)
            k += 25
            continue
        controller.apply_inputs(servo_package(targets[k]))
        time.sleep(0.008)
        k += 1


def test_an_emulator_that_falls_behind_plays_every_target_and_stops_nothing(bare_controller):
    ur = bare_controller
    q0 = ur.arm.joint_positions()
    targets = q0 + np.outer(np.linspace(0.0, 1.0, 151)[1:], [0.4, -0.2, 0.3, 0.3, 0.3, -0.4])  # about 1 rad/s at most
    stream(ur, targets, stall_every=50)
    assert wait_for(lambda: float(np.abs(ur.arm.joint_positions() - targets[-1]).max()) < 0.005)
    assert ur.safety_events == [], ur.safety_events
    assert len(ur.servo_receipts) == len(targets) and max(ur.tracking_errors) < 0.5 * ur.tracking_limit


def test_a_client_whose_stream_jumps_is_protectively_stopped(bare_controller):
    ur = bare_controller
    q0 = ur.arm.joint_positions()
    path = q0 + np.outer(np.linspace(0.0, 0.4, 101)[1:], [1.0, 0.0, 0.0, 0.0, 0.0, 0.0])  # 0.5 rad/s on the base joint
    stream(ur, np.concatenate([path[:30], path[70:]]))  # a client sampling its path on the clock, 0.32 s late
    assert wait_for(lambda: ur.safety_events)
    assert ur.safety_events[0].reason.startswith("tracking error"), ur.safety_events
    assert ur.safety_mode_name() == "PROTECTIVE_STOP" and not ur.program_running


def test_the_measurement_command_refuses_a_nonsensical_option(capsys):
    from bt_grasp.tools.cli import main

    assert main(["twin", "jitter", "--seconds", "0"]) == 2
    assert "--seconds: must be a finite number above 0" in capsys.readouterr().err
