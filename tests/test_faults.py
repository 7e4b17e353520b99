"""Each fault kind is injected on the simulated cell, observed, and reported."""

from __future__ import annotations

import numpy as np
import pytest

from bt_grasp.motion import plan_joint_motion
from hal.faults import FaultSpec, inject_faults, parse_schedule
from hal.interfaces import DeviceFault, GripperStatus, MotionStatus
from hal.sim.cell import make_sim_cell
from hal.sim.scripted import grip, pick, reference_grasp, wait


def faulty(schedule, **kwargs):
    base = make_sim_cell("tabletop", seed=kwargs.pop("seed", 3), target=kwargs.pop("target", "vase"), **kwargs)
    events: list[dict] = []
    base.events.append(events.append)
    return base, inject_faults(base, schedule), events


def kinds(events):
    return [(e["device"], e["kind"]) for e in events]


def test_dropped_frames_raise_inside_their_window_only():
    base, cell, events = faulty([{"device": "camera", "kind": "dropped_frame", "at": 0.1, "duration": 0.2}])
    cell.camera.capture()
    cell.clock.advance_to(0.15)
    with pytest.raises(DeviceFault, match="dropped frame"):
        cell.camera.capture()
    cell.clock.advance_to(0.35)
    assert cell.camera.capture().stamp >= 0.3
    assert events == [{"event": "fault", "time": pytest.approx(0.15, abs=0.01), "device": "camera", "kind": "dropped_frame", "detail": ""}]
    base.close()


def test_invalid_depth_for_a_number_of_frames():
    base, cell, events = faulty([{"device": "camera", "kind": "invalid_depth", "count": 2}])
    depths = []
    for k in range(3):
        cell.clock.advance_to(k * 0.05)
        depths.append(cell.camera.capture().depth)
    assert not depths[0].any() and not depths[1].any() and (depths[2] > 0).mean() > 0.8
    assert kinds(events) == [("camera", "invalid_depth")]
    base.close()


def test_stale_frames_repeat_the_last_one_before_the_fault():
    base, cell, _ = faulty([{"device": "camera", "kind": "stale_frame", "at": 0.2, "duration": 1.0}])
    first = cell.camera.capture()
    cell.clock.advance_to(0.5)
    assert cell.camera.capture().index == first.index
    cell.clock.advance_to(1.3)
    assert cell.camera.capture().index > first.index
    base.close()


def test_holes_in_the_depth():
    base, cell, _ = faulty([{"device": "camera", "kind": "holes", "fraction": 0.4}])
    clean = base.camera.capture()
    holed = cell.camera.capture()
    assert (holed.depth == 0).mean() > (clean.depth == 0).mean() + 0.25
    base.close()


def test_protective_stop_part_way_through_a_motion():
    base, cell, events = faulty([{"device": "arm", "kind": "protective_stop", "motion": 1, "progress": 0.5}])
    q = cell.arm.joint_positions()
    goal = q + np.array([2.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    cell.arm.execute(plan_joint_motion(np.stack([q, goal])))
    assert wait(cell, cell.arm, MotionStatus.MOVING) is MotionStatus.PROTECTIVE_STOP
    cell.clock.advance_to(cell.clock.now() + 1.0)
    assert 1.2 < cell.arm.joint_positions()[0] - q[0] < 2.3  # braked from full speed, short of the goal at 2.5
    with pytest.raises(DeviceFault, match="protective stop"):
        cell.arm.execute(plan_joint_motion(np.stack([cell.arm.joint_positions(), q])))
    cell.arm.reset()
    assert cell.arm.status() is not MotionStatus.PROTECTIVE_STOP
    assert kinds(events) == [("arm", "protective_stop")]
    base.close()


def test_refusal_to_start_and_lagging_start():
    base, cell, events = faulty([
        {"device": "arm", "kind": "refuse_start", "count": 1},
        {"device": "arm", "kind": "lag", "delay": 0.5},
    ])
    q = cell.arm.joint_positions()
    traj = plan_joint_motion(np.stack([q, q + 0.2]))
    with pytest.raises(DeviceFault, match="refused"):
        cell.arm.execute(traj)
    cell.arm.execute(traj)
    cell.clock.advance_to(cell.clock.now() + 0.3)
    assert cell.arm.status() is MotionStatus.MOVING
    np.testing.assert_allclose(cell.arm.joint_positions(), q, atol=1e-3)  # not started yet
    assert wait(cell, cell.arm, MotionStatus.MOVING) is MotionStatus.SUCCEEDED
    np.testing.assert_allclose(cell.arm.joint_positions(), q + 0.2, atol=2e-3)
    assert kinds(events) == [("arm", "refuse_start"), ("arm", "lag")]
    base.close()


def test_gripper_not_responding_and_stalling():
    base, cell, events = faulty([{"device": "gripper", "kind": "no_response", "count": 1}])
    width = cell.gripper.width()
    cell.gripper.move(0.02, 0.1, 40.0)
    cell.clock.advance_to(cell.clock.now() + 0.5)
    assert cell.gripper.status() is GripperStatus.FAULT and abs(cell.gripper.width() - width) < 1e-3
    assert grip(cell, 0.05) is GripperStatus.ARRIVED  # the next command is answered
    base.close()
    base, cell, events = faulty([{"device": "gripper", "kind": "stall", "at": 0.1}])
    cell.gripper.move(0.0, 0.05, 40.0)
    assert wait(cell, cell.gripper, GripperStatus.MOVING) is GripperStatus.FAULT
    assert cell.gripper.width() > 0.05
    assert kinds(events) == [("gripper", "stall")]
    base.close()


def test_the_object_slips_after_some_seconds_of_holding():
    base, cell, events = faulty([{"device": "gripper", "kind": "slip", "after": 0.5}], seed=1)
    T, width = reference_grasp(base, "vase")
    assert pick(cell, T, width) is GripperStatus.OBJECT_DETECTED
    cell.clock.advance_to(cell.clock.now() + 1.5)
    cell.gripper.status()
    cell.clock.advance_to(cell.clock.now() + 1.0)
    assert not base.ground_truth.in_contact_with_fingers("vase")
    assert base.ground_truth.object_pose("vase")[2, 3] < 0.06  # fell from 20 cm up back to the table (perhaps on its side)
    assert kinds(events) == [("gripper", "slip")]
    base.close()


def test_world_faults_move_the_target_and_dim_the_light():
    base, cell, events = faulty([
        {"device": "world", "kind": "target_moved", "at": 0.2, "offset": [0.04, -0.02]},
        {"device": "world", "kind": "light", "at": 0.5, "level": 0.2},
    ])
    before = base.ground_truth.object_pose("vase")
    bright = cell.camera.capture().rgb.mean()
    cell.clock.advance_to(0.3)
    np.testing.assert_allclose(base.ground_truth.object_pose("vase")[:2, 3] - before[:2, 3], [0.04, -0.02], atol=2e-3)
    cell.clock.advance_to(0.6)
    assert cell.camera.capture().rgb.mean() < 0.4 * bright
    assert kinds(events) == [("world", "target_moved"), ("world", "light")]
    base.close()


def test_a_target_in_a_bin_is_not_moved():
    base, cell, events = faulty([{"device": "world", "kind": "target_moved", "at": 0.2, "offset": [0.1, 0.0]}])
    bin_xy = base.bins.bin_for("vase").T_base_drop[:2, 3]
    base.world.shift_object("vase", *(bin_xy - base.ground_truth.object_pose("vase")[:2, 3]))  # laid in its bin
    cell.clock.advance_to(0.1)
    before = base.ground_truth.object_pose("vase")[:3, 3]
    assert base.ground_truth.bin_of("vase") is not None
    cell.clock.advance_to(0.3)
    np.testing.assert_allclose(base.ground_truth.object_pose("vase")[:3, 3], before, atol=2e-3)
    assert [e["detail"] for e in events] == ["vase not moved: it lies in a bin"]
    base.close()


def test_bad_schedules_name_the_entry():
    cases = [
        ([{"device": "toaster", "kind": "x"}], "faults[0]: unknown device 'toaster'"),
        ([{"device": "camera", "kind": "explode"}], "faults[0]: unknown camera fault 'explode'"),
        ([{"device": "arm", "kind": "lag", "delay": -1}], "faults[0]: 'delay' must be a non-negative number"),
        ([{"device": "arm", "kind": "lag"}, {"device": "arm", "kind": "lag", "colour": 1}], "faults[1]: unknown key(s) colour"),
        ([{"device": "camera", "kind": "holes", "count": 0}], "faults[0]: 'count' must be an integer of at least 1"),
        ("camera", "a fault schedule is a list"),
    ]
    for schedule, message in cases:
        with pytest.raises(ValueError) as info:
            parse_schedule(schedule)
        assert str(info.value).startswith(message) or message in str(info.value)
    assert parse_schedule([{"device": "arm", "kind": "lag", "at": 2}])[0] == FaultSpec("arm", "lag", 2.0, params={})
