"""The dashboard server (port 29999) of the emulated UR controller: one command a line, one answer a line.

On connection the server greets (``Connected: Universal Robots Dashboard
Server``).  The commands ur_rtde's ``DashboardClient`` and our backend send are
answered with the strings a CB3 controller (PolyScope 3.15) answers: power
on and off, brake release, unlock protective stop (refused until
:attr:`~hal.emulated.ur_controller.EmulatedURController.unlock_delay` after the
stop), close popup and safety popup, robotmode, safetymode, safetystatus,
programState, running, PolyscopeVersion, get robot model, stop, pause, play,
quit, shutdown, restart safety, addToLog, popup, load.  A command the CB3
dashboard does not know (``is in remote control``, ``get serial number``: the
e-Series' 5.6 and later) is answered ``could not understand: '<command>'``, as
the controller does; an e-Series controller (:data:`~hal.emulated.ur_controller.E_SERIES`) answers those two, its
remote control always on.
"""

from __future__ import annotations

import socket
from typing import TYPE_CHECKING

from hal.emulated.server import Connection

if TYPE_CHECKING:
    from hal.emulated.ur_controller import EmulatedURController

PORT = 29999
GREETING = "Connected: Universal Robots Dashboard Server"


class DashboardConnection(Connection):
    """One dashboard client."""

    def __init__(self, sock: socket.socket, peer: tuple[str, int], controller: "EmulatedURController"):
        super().__init__(sock, peer, controller.frozen)
        self.controller = controller

    def serve(self) -> None:
        self.send((GREETING + "\n").encode())
        for line in self.lines():
            command = line.strip()
            self.controller.log_dashboard(command)
            self.send((answer_command(self.controller, command) + "\n").encode())
            if command == "quit":
                return


def answer_command(controller: "EmulatedURController", command: str) -> str:
    """The controller's answer to one dashboard command (its effects applied)."""
    c = controller
    word, _, argument = command.partition(" ")
    if command == "power on":
        return "Powering on" if c.power_on() else "Failed to execute: power on"
    if command == "power off":
        c.power_off()
        return "Powering off"
    if command == "brake release":
        return "Brake releasing" if c.brake_release() else "Failed to execute: brake release"
    if command == "unlock protective stop":
        return c.unlock_protective_stop()
    if command == "close popup":
        return "closing popup"
    if command == "close safety popup":
        return "closing safety popup"
    if command == "robotmode":
        return f"Robotmode: {c.robot_mode_name()}"
    if command == "safetymode":
        return f"Safetymode: {c.safety_mode_name()}"
    if command == "safetystatus":
        return f"Safetystatus: {c.safety_mode_name()}"
    if command == "programState":
        return f"{c.program_state_name()} {c.program_name or 'null'}"
    if command == "running":
        return f"Program running: {'true' if c.program_running else 'false'}"
    if command == "PolyscopeVersion":
        return c.version.polyscope
    if command == "get robot model":
        return "UR5"
    if command == "get loaded program":
        return "No program loaded"
    if command == "isProgramSaved":
        return "false None"
    if command == "stop":
        return "Stopped" if c.stop_program() else "Failed to execute: stop"
    if command == "pause":
        return "Pausing program" if c.pause_program() else "Failed to execute: pause"
    if command == "play":
        return "Starting program" if c.resume_program() else "Failed to execute: play"
    if command == "quit":
        return "Disconnected"
    if command == "shutdown":
        c.power_off()
        return "Shutting down"
    if command == "restart safety":
        c.restart_safety()
        return "Restarting safety"
    if c.version.major >= 5 and command == "is in remote control":
        return "true"  # the e-Series' remote-control mode is not modelled: always on
    if c.version.major >= 5 and command == "get serial number":
        return "20185500001"
    if word == "addToLog":
        return "Added log message"
    if word == "popup":
        return "showing popup"
    if word == "load":
        return f"File not found: {argument}"
    return f"could not understand: '{command}'"
