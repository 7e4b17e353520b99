"""The twin: the real backends (URCap socket, pyrealsense2) against the emulators of one simulated cell in real time."""

from __future__ import annotations

import dataclasses
import socket
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyrealsense2", reason="the D435 emulator is a pyrealsense2 software device")

from bt_grasp.clock import WallClock  # noqa: E402
from hal.emulated.realsense import CellCopy, EmulatedD435, world_state  # noqa: E402
from hal.emulated.realtime import RealTimeWorld  # noqa: E402
from hal.emulated.robotiq import FAULT_NOT_ACTIVATED, FAULT_OVERCURRENT, EmulatedRobotiq  # noqa: E402
from hal.interfaces import DeviceFault, GripperStatus, MotionStatus  # noqa: E402
from hal.real.cell import CellFileError, load_cell_config  # noqa: E402
from hal.real.realsense import RealSenseD435, RealSenseSettings  # noqa: E402
from hal.real.robotiq import Robotiq2F140, URCapConnection  # noqa: E402
from hal.sim.cell import make_sim_cell  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TWIN_FILE = ROOT / "hal" / "real" / "twin_cell.yaml"


@pytest.fixture
def world():
    """The tabletop with the vase, stepping in real time."""
    cell = make_sim_cell("tabletop", target="vase", seed=0)
    realtime = RealTimeWorld(cell.world)
    realtime.start()
    yield cell, realtime
    realtime.stop()
    cell.close()


@pytest.fixture
def gripper(world):
    cell, realtime = world
    emulator = EmulatedRobotiq(cell.gripper, realtime.lock, lambda: cell.world.time, port=0)
    yield emulator, Robotiq2F140(URCapConnection("127.0.0.1", emulator.port, timeout=0.3))
    emulator.close()


def wait_for(gripper: Robotiq2F140, seconds: float = 5.0) -> GripperStatus:
    deadline = time.monotonic() + seconds
    while gripper.status() is GripperStatus.MOVING and time.monotonic() < deadline:
        time.sleep(0.02)
    return gripper.status()


def test_the_backend_activates_and_moves_the_simulated_fingers(gripper):
    emulator, backend = gripper
    backend.move(0.05, 0.1, 40.0)  # before activation: nothing moves, the fault register says why
    assert emulator.answer("GET FLT") == f"FLT {FAULT_NOT_ACTIVATED}" and backend.status() is GripperStatus.FAULT
    backend.activate()
    assert emulator.answer("GET STA") == "STA 3"
    backend.move(0.06, 0.25, 40.0)
    assert wait_for(backend) is GripperStatus.ARRIVED and backend.width() == pytest.approx(0.06, abs=0.002)
    assert emulator.answer("GET PRE") == f"PRE {backend.position_of(0.06)}" and emulator.answer("GET FLT") == "FLT 0"
    assert emulator.answer("SET POS 300") == "ack" and emulator.answer("GET NOPE") == "?" and emulator.answer("SET ACT x") == "?"


def test_protocol_faults_reach_the_backend(gripper):
    emulator, backend = gripper
    backend.activate()
    emulator.inject("stall")
    backend.move(0.02, 0.1, 40.0)  # acknowledged, and ignored: the motor stalled
    assert backend.status() is GripperStatus.FAULT and emulator.answer("GET FLT") == f"FLT {FAULT_OVERCURRENT}"
    emulator.clear()
    emulator.inject("no_response")
    with pytest.raises(DeviceFault, match="gripper: .*got no reply"):
        backend.width()
    emulator.clear()
    assert backend.width() == pytest.approx(0.14, abs=0.002)  # a new connection
    emulator.inject("drop")
    with pytest.raises(DeviceFault, match="gripper"):
        backend.width()
    assert backend.width() == pytest.approx(0.14, abs=0.002)
    with pytest.raises(ValueError, match="unknown gripper protocol fault 'melt'"):
        emulator.inject("melt")


def test_the_camera_backend_reads_the_simulated_camera_through_the_software_device(world):
    cell, realtime = world
    copy = CellCopy("tabletop", "default", tuple(o.cls for o in cell.world.objects), 0)
    def state():
        with realtime.lock:
            return world_state(cell.world)

    emulator = EmulatedD435(state, copy, serial="000000000007", fps=30)

    class Arm:
        def tool0_pose(self) -> np.ndarray:
            with realtime.lock:
                return cell.arm.tool0_pose()

    try:
        with pytest.raises(DeviceFault, match="serial 000000000007, not the cell file's 123"):
            RealSenseD435.open(RealSenseSettings("123"), Arm(), np.eye(4), WallClock(), device=emulator.device)
        # a generous frame timeout: on two loaded cores the CPU renderer may take seconds for the first fresh frameset
        camera = RealSenseD435.open(RealSenseSettings("000000000007", timeout=8.0), Arm(), np.eye(4), WallClock(), device=emulator.device)
        with realtime.lock:
            reference = cell.camera.render(0)  # the arm stands still: the same view
        frame = camera.capture()
        i, k = frame.intrinsics, reference.intrinsics  # librealsense keeps them in single precision
        assert (i.width, i.height) == (k.width, k.height) and np.allclose((i.fx, i.fy, i.cx, i.cy), (k.fx, k.fy, k.cx, k.cy), rtol=1e-6)
        both = (frame.depth > 0) & (reference.depth > 0)
        assert both.mean() > 0.9 and np.median(np.abs(frame.depth[both] - reference.depth[both])) < 0.003
        assert np.abs(frame.rgb.astype(int) - reference.rgb.astype(int)).mean() < 5.0  # the sensor noise differs per frame
        emulator.inject("invalid_depth")
        time.sleep(0.5)
        # the frames were stamped (global_time) when their world state was read: none from before the fault is taken
        assert not (camera.capture().depth > 0).any()
        emulator.clear()
        emulator.inject("stop")
        time.sleep(0.5)
        camera.timeout = 1.0  # the stream has stopped: no frameset comes, however long the wait
        with pytest.raises(DeviceFault, match="camera: no colour and depth frameset"):
            camera.capture()
        camera.timeout = 8.0
        emulator.clear()
        assert (camera.capture().depth > 0).mean() > 0.9  # frames come back once the fault ends
        camera.close()
    finally:
        emulator.close()


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "cell.yaml"
    path.write_text(text)
    return path


def test_twin_cell_files_are_checked_with_lines(tmp_path):
    config = load_cell_config(TWIN_FILE)
    assert config.twin is not None and config.twin.scene == "tabletop" and config.speed_scaling == 1.0
    bad = write(tmp_path, "twin: {scene: nowhere.yaml, seed: -1, speed: 3}\narm: {host: 10.0.0.1}\nbins: []\n")
    with pytest.raises(CellFileError) as caught:
        load_cell_config(bad)
    text = str(caught.value)
    assert f"{bad}:1:" in text and "no scene 'nowhere.yaml'" in text and "twin.seed: must be a non-negative integer" in text
    assert "twin.speed: must be from 0.1 to 1" in text
    assert f"{bad}:2:" in text and "arm.host: a twin's emulators choose their own loopback address" in text
    assert f"{bad}:3:" in text and "bins: a twin cell takes it from its simulated scene" in text


def test_a_pick_through_the_twin_succeeds(capsys):
    """The vase, picked through the URCap socket and the software device in real time (about 10 s)."""
    from bt_grasp.tools.cli import main

    code = main(["run", "pick_tabletop", "--cell", str(TWIN_FILE), "--target", "vase", "--quiet"])
    err = capsys.readouterr().err
    assert code == 0, err[-2000:]
    assert "twin: success" in err


def test_no_free_port_is_an_os_error_not_a_hang(world):
    cell, realtime = world
    taken = socket.create_server(("127.0.0.1", 0))
    try:
        with pytest.raises(OSError):
            EmulatedRobotiq(cell.gripper, realtime.lock, lambda: cell.world.time, port=taken.getsockname()[1])
    finally:
        taken.close()


# ------------------------------------------------------------------ faults at the protocol
class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def advance_to(self, t: float) -> None:
        self.t = max(self.t, t)


class Recorder:
    """An emulator that records what it was asked (the methods the schedule calls)."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []

    def __getattr__(self, name: str):
        return lambda *args: self.calls.append((name, *args))


def schedule(*entries: dict):
    from hal.faults import parse_schedule

    return parse_schedule(list(entries))


def frame(depth_value: float):
    from hal.interfaces import CameraIntrinsics, RGBDFrame

    return RGBDFrame(np.zeros((2, 2, 3), np.uint8), np.full((2, 2), depth_value, np.float32), CameraIntrinsics(2, 2, 1, 1, 1, 1),
                     np.eye(4), 0.0, 0)


def test_the_schedule_starts_and_ends_faults_at_the_emulators_on_the_clock():
    from hal.emulated.protocol_faults import ProtocolFaults

    gripper, camera, clock = Recorder(), Recorder(), FakeClock()
    emulators = {"gripper": gripper, "camera": camera}.get
    faults = ProtocolFaults(schedule({"device": "camera", "kind": "dropped_frame", "count": 2},
                                     {"device": "gripper", "kind": "stall", "at": 1.0, "duration": 0.5},
                                     {"device": "gripper", "kind": "disconnect", "at": 2.0},
                                     {"device": "camera", "kind": "holes", "at": 2.0, "fraction": 0.2}), emulators, clock)
    try:
        assert camera.calls == [("inject", "stop")] and gripper.calls == []  # due at once: in effect before anything opens
        faults.captured(frame(0.5), None)  # a good frameset that waited in the syncer: it does not count
        faults.captured(None, DeviceFault("camera", "no frameset"))
        assert camera.calls == [("inject", "stop")]
        faults.captured(None, DeviceFault("camera", "no frameset"))  # the second real failure ends it
        assert camera.calls == [("inject", "stop"), ("clear", "stop")]
        clock.t = 1.2
        faults.step()
        assert gripper.calls == [("inject", "stall")]
        clock.t = 1.6
        faults.step()
        assert gripper.calls == [("inject", "stall"), ("clear", "stall")]
        clock.t = 2.0
        faults.step()
        assert gripper.calls[-1] == ("drop_connections",) and camera.calls[-1] == ("inject", "holes", 0.2)
    finally:
        faults.close()


def test_a_protective_stop_part_way_through_a_motion_and_the_reports_on_the_ticking_thread():
    from bt_grasp.motion import JointTrajectory
    from hal.emulated.protocol_faults import ProtocolFaults

    controller, clock = Recorder(), FakeClock()
    faults = ProtocolFaults(schedule({"device": "arm", "kind": "protective_stop", "motion": 2, "progress": 0.5}),
                            {"controller": controller}.get, clock)
    sent = JointTrajectory(np.zeros((11, 6)), 0.1)  # 1 s
    try:
        faults.executed(sent)
        clock.t = 0.9
        faults.step()
        assert controller.calls == []  # the first motion: not the one named
        faults.executed(sent)
        clock.t = 1.3
        faults.step()
        assert controller.calls == []
        clock.t = 1.41
        faults.step()
        assert controller.calls == [("protective_stop", "injected by the fault schedule")]
        cell = make_sim_cell("tabletop", target="vase", seed=0)
        try:
            events: list[dict] = []
            cell.events.append(events.append)
            faults.attach(cell)  # the reports waiting are handed on now, on this thread: not a stop the arm has not shown
            assert events == []
            faults.arm_reported(MotionStatus.MOVING)
            faults.flush()
            assert events == []
            faults.arm_reported(MotionStatus.PROTECTIVE_STOP)  # the backend shows it: handed on at the next step
            faults.flush()
            assert events == [{"event": "fault", "time": 1.41, "device": "arm", "kind": "protective_stop",
                               "detail": "at the controller emulator: motion 2, 0.510 s in"}]
        finally:
            cell.close()
    finally:
        faults.close()


def test_the_controllers_faults_name_its_ports():
    from hal.emulated.protocol_faults import ProtocolFaults

    controller, clock = Recorder(), FakeClock()
    faults = ProtocolFaults(schedule({"device": "arm", "kind": "frozen", "duration": 1.0},
                                     {"device": "arm", "kind": "disconnect", "port": "script"},
                                     {"device": "arm", "kind": "disconnect", "port": "dashboard"}), {"controller": controller}.get, clock)
    try:
        assert controller.calls == [("freeze",), ("drop_connections", 30001), ("drop_connections", 30002), ("drop_connections", 30003),
                                    ("drop_connections", 29999)]
        clock.t = 1.0
        faults.step()
        assert controller.calls[-1] == ("thaw",)
    finally:
        faults.close()


def test_a_schedule_the_twin_cannot_carry_out_is_refused_by_name():
    from hal.emulated.protocol_faults import check_schedule, split_schedule
    from hal.faults import inject_faults

    gripper_only = {"gripper": Recorder()}.get
    with pytest.raises(ValueError, match="arm frozen: the twin has no emulated controller to carry it out"):
        check_schedule(schedule({"device": "arm", "kind": "frozen"}), gripper_only)
    for port in ({}, {"port": "rtde"}):  # ur_rtde's control interface does not survive it: refused, not faked
        with pytest.raises(ValueError, match="arm disconnect on (every port|rtde): not carried out: ur_rtde 1.6.5's control interface"):
            check_schedule(schedule({"device": "arm", "kind": "disconnect", **port}), {"controller": Recorder()}.get)
    with pytest.raises(ValueError, match="gripper stall: 'count' is for the camera's faults"):
        check_schedule(schedule({"device": "gripper", "kind": "stall", "count": 1}), gripper_only)
    at_protocol, around = split_schedule(schedule({"device": "gripper", "kind": "slip"}, {"device": "camera", "kind": "invalid_depth"}))
    assert [f.kind for f in at_protocol] == ["invalid_depth"] and [f.kind for f in around] == ["slip"]
    with pytest.raises(ValueError, match="faults\\[0\\]: 'port' must be one of rtde, dashboard, script"):
        schedule({"device": "arm", "kind": "disconnect", "port": "serial"})
    with pytest.raises(ValueError, match="'code' must be a fault code from 1 to 255"):
        schedule({"device": "gripper", "kind": "fault", "code": 0})
    cell = make_sim_cell("tabletop", target="vase", seed=0)
    try:
        with pytest.raises(ValueError, match="gripper disconnect: a fault at the protocol, for a twin cell"):
            inject_faults(cell, schedule({"device": "gripper", "kind": "disconnect"}))
    finally:
        cell.close()


def test_a_faulted_gripper_carries_out_no_motion(gripper):
    from hal.emulated.robotiq import FAULT_NO_COMMUNICATION

    emulator, backend = gripper
    backend.activate()
    emulator.inject("fault", FAULT_NO_COMMUNICATION)
    emulator.inject("stall")
    backend.move(0.02, 0.1, 40.0)
    assert backend.status() is GripperStatus.FAULT and backend.width() == pytest.approx(0.14, abs=0.002)
    emulator.clear("stall")
    assert emulator.answer("GET FLT") == f"FLT {FAULT_NO_COMMUNICATION}"  # one fault ended, the other stands
    emulator.clear("fault")
    backend.move(0.10, 0.25, 40.0)
    assert wait_for(backend) is GripperStatus.ARRIVED and backend.width() == pytest.approx(0.10, abs=0.002)


@pytest.mark.twin_slow
def test_protective_stop_scenarios_through_the_twin(capsys):
    """The matrix's protective stops 07 and 08, entered in the UR controller emulator and read by URArm through RTDE, end
    as in simulation (about 25 s).  25 is not here: its reaction_ticks 0 races the RTDE cycle (docs/emulator.md)."""
    from bt_grasp.tools.cli import main

    scenarios = ROOT / "tests" / "scenarios"
    names = ("07_protective_stop_in_approach", "08_protective_stop_in_transport")
    code = main(["scenario", *(str(scenarios / f"{name}.yaml") for name in names), "--cell", str(TWIN_FILE)])
    out = capsys.readouterr().out
    assert code == 0, out[-3000:]
    assert "2 of 2 scenarios passed through the twin" in out


@pytest.mark.twin_slow
def test_a_controller_that_stops_answering_ends_the_run_as_a_protective_stop(tmp_path, capsys):
    """The UR controller frozen for 1 s during the pick (a twin-only fault): ur_rtde's servoStop waits for a script that
    no longer answers, URArm reads that as a protective stop after its CALL_TIMEOUT, and the run ends there with the
    arm still (about 15 s).  Before URArm timed its streaming calls, the run ended 40 s later with the arm reported moving."""
    from bt_grasp.tools.cli import main

    scenario = tmp_path / "controller_freezes.yaml"
    scenario.write_text(f"""name: controller_freezes
tree: {ROOT / 'trees' / 'pick_tabletop.yaml'}
scene: tabletop
seed: 3
target: nozzle
faults:
  - {{device: arm, kind: frozen, at: 4.0, duration: 1.0}}
expect:
  status: FAILURE
  error: protective_stop
""")
    code = main(["scenario", str(scenario), "--cell", str(TWIN_FILE)])
    out = capsys.readouterr().out
    assert code == 0, out[-3000:]
    assert "PASS  controller_freezes  (FAILURE, protective_stop" in out


@pytest.mark.twin_slow
def test_gripper_and_camera_scenarios_through_the_twin(capsys):
    """The matrix's gripper stall, and one dropped frame the tree looks past, through the emulators (about 15 s)."""
    from bt_grasp.tools.cli import main

    scenarios = ROOT / "tests" / "scenarios"
    code = main(["scenario", str(scenarios / "10_gripper_stalls.yaml"), str(scenarios / "12_camera_drops_a_frame.yaml"), "--cell", str(TWIN_FILE)])
    out = capsys.readouterr().out
    assert code == 0, out[-3000:]
    assert "PASS  gripper_stalls  (FAILURE, gripper_fault" in out and "PASS  camera_drops_a_frame  (SUCCESS" in out


def test_scenario_cell_options_are_checked(capsys):
    from bt_grasp.tools.cli import main

    scenario = str(ROOT / "tests" / "scenarios" / "10_gripper_stalls.yaml")
    assert main(["scenario", scenario, "--cell", str(ROOT / "hal" / "real" / "example_cell.yaml")]) == 2
    assert "not a twin cell file" in capsys.readouterr().err
    assert main(["scenario", "--random", "2", "--cell", str(TWIN_FILE)]) == 2
    assert "--cell: the scenario files run through a twin, not the fault soak" in capsys.readouterr().err
    world = str(ROOT / "tests" / "scenarios" / "05_target_outside_window.yaml")  # refused before the twin starts
    assert main(["scenario", world, "--cell", str(TWIN_FILE)]) == 2
    assert "SKIP  target_outside_window  (not through the twin: world faults" in capsys.readouterr().out


@pytest.mark.twin_slow
def test_a_bench_attempt_through_the_twin_is_judged_from_its_simulator(tmp_path):
    """One attempt of the tabletop tree on the vase through the twin, on the bench's attempt seed (about 15 s)."""
    from bt_grasp.tools.bench.attempt import AttemptSpec, run_attempt
    from bt_grasp.tools.bench.runner import BenchSettings

    spec = AttemptSpec(str(ROOT / "trees" / "pick_tabletop.yaml"), "tabletop", "default", "vase", 0, 0, cell=str(TWIN_FILE))
    plain = BenchSettings((spec.tree,), "tabletop", "default", ("vase",), 1, 0)
    assert "cell" not in plain.to_dict()  # a plain bench's settings, and so its folders, are as before
    assert dataclasses.replace(plain, cell=spec.cell).specs()[0] == spec
    result = run_attempt(spec)
    assert result.seed == spec.attempt_seed and result.outcome == "success", result.message
    assert result.frames >= 1 and result.motion_s > 0


def test_bench_cell_options_are_checked(tmp_path, capsys):
    from bt_grasp.tools.cli import main

    base = ["bench", "--tree", "pick_tabletop", "--out", str(tmp_path / "b")]
    assert main([*base, "--cell", str(ROOT / "hal" / "real" / "example_cell.yaml")]) == 2
    assert "not a twin cell file" in capsys.readouterr().err
    assert main([*base, "--cell", str(TWIN_FILE), "--objects", "random:3"]) == 2
    assert "a twin's scene has the default objects" in capsys.readouterr().err
    assert main([*base, "--cell", str(TWIN_FILE), "--protocol", "clutter"]) == 2
    assert "not clutter rounds" in capsys.readouterr().err
