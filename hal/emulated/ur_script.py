"""The script interfaces (ports 30001, 30002, 30003) of the emulated UR controller, and ur_rtde's control script.

A client sends URScript text.  A program is a top-level ``def NAME():`` (or a
secondary ``sec NAME():``) up to its ``end`` at the first column; a line outside
a program is a single script command.  The emulator executes no URScript: it
recognises the control script ur_rtde's ``RTDEControlInterface`` uploads (the
program ``rtde_control`` with its ``rtde_cmd()`` register loop) and runs
:class:`ControlScript`, the emulation of that script's register protocol; any
other program or command is logged and refused (the running program goes on).

The register protocol (ur_rtde's ``scripts/rtde_control.script``, read, not
copied): ``input_int_register_0`` (plus the register offset ur_rtde injects: 0,
or 24 with the upper-range flag) carries a command code, the other input
registers its arguments; the script answers on ``output_int_register_0``: 1
ready for a command, 2 done with it.  The real-time commands (servoJ and the
other streaming ones) are taken every cycle and answered ready at once (servoJ:
each package the client sent since the last cycle, one target each, so that a
late cycle of the emulator loses none and an early one repeats none); any
other command is taken once, answered done, and not taken again until the
client clears the command register (code 0).  Code 255 ends the script.
"""

from __future__ import annotations

import logging
import re
import socket
from dataclasses import dataclass
from typing import TYPE_CHECKING

from hal.emulated.server import Connection

if TYPE_CHECKING:
    from hal.emulated.ur_controller import EmulatedURController

log = logging.getLogger(__name__)

#: The primary (10 Hz state), secondary and real-time (125 Hz state) client interfaces: all three take script text.
PORTS = (30001, 30002, 30003)

READY, DONE = 1, 2
STOP_SCRIPT = 255
#: The commands the script processes every cycle without waiting for a clear (its "realtime commands").
REALTIME_COMMANDS = {6, 9, 10, 11, 24, 25, 26, 27, 38, 58}
#: ur_rtde's command codes by name (``RTDE::RobotCommand::Type``), for logs and refusals.
COMMAND_NAMES = {
    0: "no command", 1: "moveJ", 2: "moveJ_IK", 3: "moveL", 4: "moveL_FK", 6: "forceMode", 7: "forceModeStop",
    8: "zeroFtSensor", 9: "speedJ", 10: "speedL", 11: "servoJ", 12: "servoC", 13: "setStandardDigitalOut",
    14: "setToolDigitalOut", 15: "speedStop", 16: "servoStop", 17: "setPayload", 18: "teachMode", 19: "endTeachMode",
    20: "forceModeSetDamping", 21: "forceModeSetGainScaling", 22: "setSpeedSlider", 23: "setAnalogOutput", 24: "servoL",
    25: "toolContact", 26: "getStepTime", 27: "getActualJointPositionsHistory", 28: "getTargetWaypoint", 29: "setTcp",
    30: "getInverseKinematics", 31: "triggerProtectiveStop", 33: "stopL", 34: "stopJ", 35: "setWatchdog",
    36: "isPoseWithinSafetyLimits", 37: "isJointsWithinSafetyLimits", 38: "getJointTorques", 39: "poseTrans",
    40: "getTCPOffset", 41: "jogStart", 42: "jogStop", 43: "getForwardKinematics", 44: "getForwardKinematics",
    45: "movePath", 46: "getInverseKinematics", 47: "isSteady", 48: "setConfigurableDigitalOut",
    49: "setInputIntRegister", 50: "setInputDoubleRegister", 51: "moveUntilContact", 52: "freedriveMode",
    53: "endFreedriveMode", 54: "getFreedriveStatus", 55: "setExternalForceTorque", 56: "ftRtdeInputEnable",
    57: "enableExternalFtSensor", 58: "getActualToolFlangePose", 59: "setGravity",
    60: "getInverseKinematicsHasSolution", 61: "getInverseKinematicsHasSolution", 62: "startContactDetection",
    63: "stopContactDetection", 64: "readContactDetection", 255: "stopScript",
}
_PROGRAM_START = re.compile(r"^(def|sec)\s+(\w+)\s*\(\s*\)\s*:")


@dataclass(frozen=True)
class Program:
    """A program received on a script port: ``def`` or ``sec``, its name, its text, and the port it came on."""

    kind: str
    name: str
    text: str
    port: int

    @property
    def is_rtde_control(self) -> bool:
        """This is ur_rtde's control script (the program its RTDEControlInterface uploads)."""
        return self.kind == "def" and self.name == "rtde_control" and "def rtde_cmd():" in self.text and "read_input_integer_reg(0)" in self.text

    def register_offset(self) -> int:
        """The register offset ur_rtde injected after ``# int register offset`` (0 or 24)."""
        m = re.search(r"# int register offset\n\s*(\d+)", self.text)
        return int(m.group(1)) if m else 0


class ScriptConnection(Connection):
    """A client of a script port: frames programs and single commands and hands them to the controller."""

    def __init__(self, sock: socket.socket, peer: tuple[str, int], controller: "EmulatedURController", port: int):
        super().__init__(sock, peer, controller.frozen)
        self.controller, self.port = controller, port

    def serve(self) -> None:
        program: list[str] = []
        kind = name = ""
        for line in self.lines():
            if not program:
                m = _PROGRAM_START.match(line)
                if m:
                    program, kind, name = [line], m.group(1), m.group(2)
                elif line.strip():
                    self.controller.refuse_script(f"a single script command on port {self.port} ({line.strip()[:60]!r})")
                continue
            program.append(line)
            if line.rstrip() == "end":
                self.controller.receive_program(Program(kind, name, "\n".join(program) + "\n", self.port))
                program = []


class ControlScript:
    """The register protocol of ur_rtde's control script, one controller cycle at a time (:meth:`cycle`).

    Args:
        controller: what the commands act on.
        offset: the register offset (0, or 24 with ur_rtde's upper-range flag).
    """

    def __init__(self, controller: "EmulatedURController", offset: int = 0):
        self.controller, self.offset = controller, int(offset)
        self.executing = False
        self.commands: dict[str, int] = {}
        """How many times each command was processed, by name."""
        controller.write_output_int(self.offset, READY)

    def _int(self, i: int) -> int:
        return int(self.controller.input_value(f"input_int_register_{self.offset + i}"))

    def _float(self, i: int) -> float:
        return float(self.controller.input_value(f"input_double_register_{self.offset + i}"))

    def _floats(self, first: int, n: int) -> list[float]:
        return [self._float(first + k) for k in range(n)]

    def cycle(self) -> bool:
        """One pass of the script's main loop; False when the script ends (stopScript, or a command it cannot run)."""
        c = self.controller
        self._servo_targets()
        cmd = self._int(0)
        if cmd in REALTIME_COMMANDS:
            running = self.process(cmd)
            c.write_output_int(self.offset, READY)
            return running
        if cmd == 0:
            self.executing = False
            c.write_output_int(self.offset, READY)
            return True
        if self.executing:
            return True
        self.executing = True
        return self.process(cmd)

    def _servo_targets(self) -> None:
        """Every servoJ package received since the last cycle, in order, before the command that came after them (a
        servoStop read in the same cycle stops after them): q (6), speed, acceleration (unused by servoj), time,
        look-ahead time, gain."""
        for package in self.controller.take_servo_packages():
            value = [float(package.get(f"input_double_register_{self.offset + k}", 0.0)) for k in range(11)]
            self.controller.servo_joints(value[:6], value[8], value[9], value[10])

    def process(self, cmd: int) -> bool:
        """Run one command; False ends the script."""
        c, name = self.controller, COMMAND_NAMES.get(cmd, f"command {cmd}")
        self.commands[name] = self.commands.get(name, 0) + 1
        if cmd == STOP_SCRIPT:
            return False
        if cmd == 11:  # servoJ: its packages were taken at the cycle's start (_servo_targets)
            pass
        elif cmd in (15, 16):  # speedStop, servoStop: deceleration
            c.stop_streamed(self._float(0))
        elif cmd in (33, 34):  # stopL, stopJ: deceleration, async (the script waits for the stop unless async)
            c.stop_streamed(self._float(0))
        elif cmd == 17:  # setPayload: mass, centre of gravity (all zero: keep the current one)
            if not c.set_payload(self._float(0), self._floats(1, 3)):
                return False
        elif cmd in (18, 19):
            c.set_teach_mode(cmd == 18)
        elif cmd == 26:  # getStepTime: the controller's cycle, to output_double_register_0
            c.write_output_double(self.offset, 1.0 / c.version.rate)
        elif cmd == 29:  # setTcp: the TCP in the flange frame, a pose vector
            c.set_tcp(self._floats(0, 6))
        elif cmd == 31:
            c.protective_stop("triggerProtectiveStop (protective_stop() in the control script)")
        else:
            c.refuse_script(f"ur_rtde's control script sent {name} (code {cmd}), which the emulator does not implement; "
                            "the script stops as on a runtime error")
            return False
        if cmd not in REALTIME_COMMANDS:
            c.write_output_int(self.offset, DONE)
        return True
