"""``bt-grasp twin``: the real backends against emulators of the devices backed by the simulated cell (docs/emulator.md).

``twin jitter`` measures the UR5's path in real time: our backend (hal/real/ur5.py, over the real ur_rtde) streams
planned trajectories back and forth to the emulated controller (hal/emulated) for ``--seconds`` of streaming, then
enters ``--stops`` protective stops in the controller during a motion.  It prints the interval between servoJ
commands as the controller receives them (p50, p99, max), the tracking error between the joints the controller
commanded and the simulated arm's (each controller cycle while servoing), and the time from a protective stop in the
controller to our backend reporting it (``URArm.status()`` polled every 0.5 ms).
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from bt_grasp.tools.cli.common import EXIT_OK, SEED, BadInput, check_scene, number, output_file

#: The back-and-forth motion streamed from the scene's observation joints, rad.
STROKE = (0.4, -0.2, 0.3, 0.3, 0.3, -0.4)
#: Wall seconds into a motion at which a measured protective stop is entered.
STOP_AFTER = 0.3
#: How often the backend's status is polled while waiting for it to see a stop, s.
POLL = 0.0005


def add_parser(sub: Any) -> None:
    p = sub.add_parser("twin", help="the real backends against emulated devices backed by the simulated cell")
    twin = p.add_subparsers(dest="twin_command", required=True, metavar="TWIN_COMMAND")
    q = twin.add_parser("jitter", help="the UR5's real-time figures through ur_rtde and the emulated controller: servoJ interval, "
                                       "tracking error, protective stop to backend")
    q.add_argument("--seconds", type=number(float, above=0, max=3600), default=60.0, help="seconds of streaming to measure (default 60)")
    q.add_argument("--stops", type=number(int, min=0, max=100), default=5, help="protective stops to time (default 5)")
    q.add_argument("--scene", default="tabletop", help="tabletop, printer, or a scene file (default tabletop)")
    q.add_argument("--seed", type=SEED, default=0)
    q.add_argument("--version", choices=("CB3", "e-Series"), default="CB3", help="the controller emulated (default CB3, 125 Hz)")
    q.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    q.set_defaults(func=cmd_twin_jitter)


@dataclass(frozen=True)
class Spread:
    """Percentiles of a sample (its unit in the field that holds it)."""

    n: int
    p50: float
    p99: float
    max: float

    @classmethod
    def of(cls, values: Any) -> "Spread":
        v = np.asarray(values, dtype=np.float64)
        if v.size == 0:
            return cls(0, float("nan"), float("nan"), float("nan"))
        return cls(int(v.size), float(np.percentile(v, 50)), float(np.percentile(v, 99)), float(v.max()))


@dataclass(frozen=True)
class JitterReport:
    """The real-time figures of the UR5 through the emulated controller.

    Attributes:
        host: the loopback address of the controller.
        version: the controller emulated.
        streamed: seconds of streaming measured (wall).
        trajectories: trajectories streamed.
        interval_ms: the interval between consecutive servoJ packages as received, within a trajectory, ms.
        tracking_rad: |commanded - measured| joints, largest joint, per controller cycle while servoing, rad.
        stop_to_backend_ms: from a protective stop in the controller to ``URArm.status()`` reporting it, ms.
        pacing: the simulated world's pacing over the run (:meth:`~hal.emulated.realtime.Overruns.describe`).
        nominal_ms: the backend's servo period, ms.
    """

    host: str
    version: str
    streamed: float
    trajectories: int
    interval_ms: Spread
    tracking_rad: Spread
    stop_to_backend_ms: Spread
    pacing: str
    nominal_ms: float

    def lines(self) -> list[str]:
        i, e, s = self.interval_ms, self.tracking_rad, self.stop_to_backend_ms
        return [
            f"emulated UR {self.version} controller at {self.host}: {self.streamed:.1f} s streamed, {self.trajectories} trajectories, "
            f"{i.n + self.trajectories} servoJ",
            f"servoJ interval as received: p50 {i.p50:.3f} ms, p99 {i.p99:.3f} ms, max {i.max:.3f} ms (nominal {self.nominal_ms:.3f} ms)",
            f"tracking error, commanded - measured joints: p50 {e.p50:.5f} rad, p99 {e.p99:.5f} rad, max {e.max:.5f} rad "
            f"({e.n} controller cycles)",
            f"protective stop to backend: p50 {s.p50:.2f} ms, p99 {s.p99:.2f} ms, max {s.max:.2f} ms ({s.n} stops)",
            f"simulated world pacing: {self.pacing}",
        ]


def measure(seconds: float, stops: int, scene: str = "tabletop", seed: int = 0, version: str = "CB3") -> JitterReport:
    """Run the measurement (see the module's description)."""
    from bt_grasp.collision import tcp_in_flange_frame
    from bt_grasp.kinematics import UR5Kinematics
    from bt_grasp.motion import SafetyEnvelope, plan_joint_motion
    from hal.emulated.ur_host import TwinHost
    from hal.interfaces import MotionStatus
    from hal.real.cell import ArmConfig
    from hal.real.ur5 import URArm

    envelope = SafetyEnvelope(kinematics=UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame()))
    with TwinHost(scene=scene, seed=seed, version=version, unlock_delay=0.5) as ur:
        assert ur.host is not None
        config = ArmConfig(host=ur.host)
        arm = URArm.connect(config.host, envelope, config.payload_mass, config.payload_cog, lookahead_time=config.lookahead_time,
                            gain=config.gain)
        try:
            q0 = arm.joint_positions()
            ends = [q0 + np.array(STROKE), q0]
            windows: list[tuple[int, int]] = []
            streamed, k = 0.0, 0
            first_error = len(ur.measurements().tracking_errors)
            while streamed < seconds:
                trajectory = plan_joint_motion(np.stack([arm.joint_positions(), ends[k % 2]]))
                before = len(ur.measurements().servo_receipts)
                started = time.monotonic()
                arm.execute(trajectory)
                if arm.wait(trajectory.duration + 30.0) is not MotionStatus.SUCCEEDED:
                    events = ur.measurements().safety_events
                    why = f"; the controller: {events[-1].reason}" if events else ""
                    raise RuntimeError(f"a measured trajectory did not arrive ({arm.last_error}{why})")
                streamed += time.monotonic() - started
                windows.append((before, len(ur.measurements().servo_receipts)))
                k += 1
            m = ur.measurements()
            receipts = np.array(m.servo_receipts)
            intervals = np.concatenate([np.diff(receipts[a:b]) for a, b in windows]) * 1e3
            tracking = m.tracking_errors[first_error:]
            latencies = [_time_a_stop(ur, arm, ends, plan_joint_motion) for _ in range(stops)]
            pacing = ur.measurements().overruns.describe()
        finally:
            arm.close()
    return JitterReport(ur.host or "", version, streamed, len(windows), Spread.of(intervals), Spread.of(tracking),
                        Spread.of(latencies), pacing, 1e3 * envelope.dt)


def _time_a_stop(ur: Any, arm: Any, ends: list[np.ndarray], plan: Any) -> float:
    """Enter a protective stop in the controller during a motion; ms until the backend reports it.  Clears it after."""
    from hal.interfaces import MotionStatus

    here = arm.joint_positions()
    goal = max(ends, key=lambda end: float(np.abs(here - end).max()))  # towards the farther end: the arm is moving
    arm.execute(plan(np.stack([here, goal])))
    time.sleep(STOP_AFTER)
    ur.protective_stop("entered by bt-grasp twin jitter (the path a contact's stop takes)")
    while arm.status() is not MotionStatus.PROTECTIVE_STOP:
        time.sleep(POLL)
    seen = time.monotonic()
    event = ur.measurements().safety_events[-1]
    arm.wait(5.0)
    # the controller's unlock delay in this measurement (0.5 s), on its own clock: the simulated one
    _wait(lambda: arm.receive.getTimestamp() > event.sim_time + 0.52, "the controller's unlock delay to pass")
    arm.dashboard.unlockProtectiveStop()
    _wait(lambda: arm.receive.getSafetyMode() == 1, "the controller to leave the protective stop")
    arm.reset()  # restarts ur_rtde's control script
    _wait(arm.control.isProgramRunning, "ur_rtde's control script to run again")
    return 1e3 * (seen - event.wall_time)


def _wait(condition: Any, what: str, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise RuntimeError(f"waited {timeout:g} s for {what}")
        time.sleep(0.005)


def cmd_twin_jitter(args: argparse.Namespace) -> int:
    import importlib.util

    if importlib.util.find_spec("rtde_control") is None:
        raise BadInput("bt-grasp twin needs ur_rtde: pip install 'bt-grasp[hardware]'")
    check_scene(args.scene)  # a bad scene is said here, not by the controller's process
    out = output_file(args.json) if args.json else None
    report = measure(args.seconds, args.stops, args.scene, args.seed, args.version)
    for line in report.lines():
        print(line)
    if out is not None:
        out.write_text(json.dumps(asdict(report), indent=2) + "\n")
        print(f"wrote {out}")
    return EXIT_OK
