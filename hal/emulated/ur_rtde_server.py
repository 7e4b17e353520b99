"""The RTDE protocol (port 30004) of the emulated UR controller, version 2, as UR's RTDE guide describes it.

Every message is ``uint16 size`` (header included), ``uint8 type``, payload,
big-endian.  The client negotiates the protocol version (``V``), asks the
controller version (``v``), sets up output recipes (``O``: a frequency and
variable names; the answer is a recipe id and the variables' types, or
``NOT_FOUND`` for a variable the controller does not have) and input recipes
(``I``: the answer is a recipe id and the types; ``IN_USE`` for a register
another client already writes), then starts (``S``) and pauses (``P``) the data
synchronisation.  Started, the controller sends a data package (``U``: the
recipe id, then each variable) per output recipe at the recipe's frequency;
the client's data packages write the inputs of an input recipe, applied when
received.  The controller sends a text message (``M``) where a request was
refused while the client was streaming.

What the variables report is :class:`~hal.emulated.ur_controller.EmulatedURController`'s
(:meth:`~hal.emulated.ur_controller.EmulatedURController.output_value`); this
module only speaks the protocol.
"""

from __future__ import annotations

import logging
import socket
import struct
import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from hal.emulated.server import Connection

if TYPE_CHECKING:
    from hal.emulated.ur_controller import EmulatedURController

log = logging.getLogger(__name__)

PORT = 30004
PROTOCOL_VERSION = 2

REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")

#: RTDE types and their big-endian packing.
TYPE_FORMATS = {
    "BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
    "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I",
}

#: The warning level of the text messages the emulator sends (the guide's levels: 0 exception, 1 error, 2 warning, 3 info).
WARNING = 2


def _registers(prefix: str) -> dict[str, str]:
    out = {f"{prefix}_int_register_{i}": "INT32" for i in range(48)}
    out.update({f"{prefix}_double_register_{i}": "DOUBLE" for i in range(48)})
    out.update({f"{prefix}_bit_registers0_to_31": "UINT32", f"{prefix}_bit_registers32_to_63": "UINT32"})
    out.update({f"{prefix}_bit_register_{i}": "BOOL" for i in range(64, 128)})
    return out


#: The outputs of a CB3 controller at 3.15 (the RTDE guide's list), by name: their RTDE type.
OUTPUTS: dict[str, str] = {
    "timestamp": "DOUBLE", "target_q": "VECTOR6D", "target_qd": "VECTOR6D", "target_qdd": "VECTOR6D",
    "target_current": "VECTOR6D", "target_moment": "VECTOR6D", "actual_q": "VECTOR6D", "actual_qd": "VECTOR6D",
    "actual_current": "VECTOR6D", "joint_control_output": "VECTOR6D", "actual_TCP_pose": "VECTOR6D",
    "actual_TCP_speed": "VECTOR6D", "actual_TCP_force": "VECTOR6D", "target_TCP_pose": "VECTOR6D",
    "target_TCP_speed": "VECTOR6D", "actual_digital_input_bits": "UINT64", "joint_temperatures": "VECTOR6D",
    "actual_execution_time": "DOUBLE", "robot_mode": "INT32", "joint_mode": "VECTOR6INT32", "safety_mode": "INT32",
    "safety_status": "INT32", "actual_tool_accelerometer": "VECTOR3D", "speed_scaling": "DOUBLE",
    "target_speed_fraction": "DOUBLE", "actual_momentum": "DOUBLE", "actual_main_voltage": "DOUBLE",
    "actual_robot_voltage": "DOUBLE", "actual_robot_current": "DOUBLE", "actual_joint_voltage": "VECTOR6D",
    "actual_digital_output_bits": "UINT64", "runtime_state": "UINT32", "elbow_position": "VECTOR3D",
    "elbow_velocity": "VECTOR3D", "robot_status_bits": "UINT32", "safety_status_bits": "UINT32",
    "analog_io_types": "UINT32", "standard_analog_input0": "DOUBLE", "standard_analog_input1": "DOUBLE",
    "standard_analog_output0": "DOUBLE", "standard_analog_output1": "DOUBLE", "io_current": "DOUBLE",
    "tool_mode": "UINT32", "tool_analog_input_types": "UINT32", "tool_analog_input0": "DOUBLE",
    "tool_analog_input1": "DOUBLE", "tool_output_voltage": "INT32", "tool_output_current": "DOUBLE",
    "tool_temperature": "DOUBLE", "tcp_force_scalar": "DOUBLE", "payload": "DOUBLE", "payload_cog": "VECTOR3D",
    "payload_inertia": "VECTOR6D", "script_control_line": "UINT32",
    **_registers("output"), **_registers("input"),
}

#: The outputs an e-Series controller (5.9 and later) has besides (a CB3 answers them NOT_FOUND).
E_SERIES_OUTPUTS: dict[str, str] = {"ft_raw_wrench": "VECTOR6D"}

#: The inputs a client may write, by name: their RTDE type.
INPUTS: dict[str, str] = {
    "speed_slider_mask": "UINT32", "speed_slider_new_fraction": "DOUBLE", "standard_digital_output_mask": "UINT8",
    "standard_digital_output": "UINT8", "configurable_digital_output_mask": "UINT8", "configurable_digital_output": "UINT8",
    "tool_digital_output_mask": "UINT8", "tool_digital_output": "UINT8", "standard_analog_output_mask": "UINT8",
    "standard_analog_output_type": "UINT8", "standard_analog_output_0": "DOUBLE", "standard_analog_output_1": "DOUBLE",
    "external_force_torque": "VECTOR6D", **_registers("input"),
}


def pack_message(kind: int, payload: bytes = b"") -> bytes:
    """One RTDE message: size (header included), type, payload."""
    return struct.pack(">HB", len(payload) + 3, kind) + payload


def text_message(text: str, source: str = "emulated controller", level: int = WARNING) -> bytes:
    """An RTDE text message (protocol 2: length-prefixed message and source, then the warning level)."""
    body, src = text.encode()[:255], source.encode()[:255]
    return pack_message(TEXT_MESSAGE, struct.pack(">B", len(body)) + body + struct.pack(">B", len(src)) + src + struct.pack(">B", level))


@dataclass
class OutputRecipe:
    """An output recipe: its id, variable names, the controller cycles between packages, and its packing."""

    id: int
    names: list[str]
    every: int
    packer: struct.Struct = field(init=False)

    def __post_init__(self) -> None:
        self.packer = struct.Struct(">B" + "".join(TYPE_FORMATS[{**OUTPUTS, **E_SERIES_OUTPUTS}[n]] for n in self.names))


@dataclass
class InputRecipe:
    """An input recipe: its id, variable names and unpacking."""

    id: int
    names: list[str]
    unpacker: struct.Struct = field(init=False)

    def __post_init__(self) -> None:
        self.unpacker = struct.Struct(">" + "".join(TYPE_FORMATS[INPUTS[n]] for n in self.names))

    def decode(self, payload: bytes) -> dict[str, Any]:
        """The inputs of a data package's payload (after its recipe id), by name; vectors as lists."""
        flat = list(self.unpacker.unpack(payload))
        out: dict[str, Any] = {}
        for name in self.names:
            width = {"VECTOR6D": 6, "VECTOR3D": 3, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}.get(INPUTS[name], 1)
            out[name] = flat[:width] if width > 1 else flat[0]
            del flat[:width]
        return out


class RTDEConnection(Connection):
    """One RTDE client of the emulated controller."""

    def __init__(self, sock: socket.socket, peer: tuple[str, int], controller: "EmulatedURController"):
        super().__init__(sock, peer, controller.frozen)
        self.controller = controller
        self.version = 0
        self.outputs: list[OutputRecipe] = []
        self.inputs: dict[int, InputRecipe] = {}
        self.started = False
        self.lock = threading.Lock()

    # ------------------------------------------------------------ reading
    def serve(self) -> None:
        buffer = b""
        while True:
            data = self.recv()
            if not data:
                return
            buffer += data
            while len(buffer) >= 3:
                size, kind = struct.unpack_from(">HB", buffer)
                if size < 3:
                    log.warning("RTDE client %s sent a message of size %d: dropping it", self.peer, size)
                    return
                if len(buffer) < size:
                    break
                payload, buffer = buffer[3:size], buffer[size:]
                self.handle(kind, payload)

    def handle(self, kind: int, payload: bytes) -> None:
        """Answer one message of the client."""
        if kind == REQUEST_PROTOCOL_VERSION:
            (requested,) = struct.unpack(">H", payload[:2])
            accepted = requested == PROTOCOL_VERSION
            self.version = requested if accepted else self.version
            self.send(pack_message(REQUEST_PROTOCOL_VERSION, struct.pack(">B", accepted)))
        elif kind == GET_URCONTROL_VERSION:
            self.send(pack_message(GET_URCONTROL_VERSION, struct.pack(">4I", *self.controller.version.rtde)))
        elif self.version != PROTOCOL_VERSION:
            log.warning("RTDE client %s sent message %r before negotiating protocol version 2: ignored", self.peer, chr(kind))
        elif kind == SETUP_OUTPUTS:
            self._setup_outputs(payload)
        elif kind == SETUP_INPUTS:
            self._setup_inputs(payload)
        elif kind == START:
            with self.lock:
                self.started = bool(self.outputs)
            self.send(pack_message(START, struct.pack(">B", self.started)))
        elif kind == PAUSE:
            with self.lock:
                self.started = False
            self.send(pack_message(PAUSE, struct.pack(">B", 1)))
        elif kind == DATA_PACKAGE:
            self._data(payload)
        else:
            self.send(text_message(f"RTDE: unknown message type {kind}"))

    def _setup_outputs(self, payload: bytes) -> None:
        (frequency,) = struct.unpack(">d", payload[:8])
        names = [n for n in payload[8:].decode(errors="replace").split(",") if n]
        known = {**OUTPUTS, **E_SERIES_OUTPUTS} if self.controller.version.major >= 5 else OUTPUTS
        types = [known.get(n, "NOT_FOUND") for n in names]
        rate = self.controller.version.rate
        valid = names and "NOT_FOUND" not in types and 0.0 < frequency <= rate
        with self.lock:
            recipe_id = len(self.outputs) + 1 if valid else 0
            if valid:
                self.outputs.append(OutputRecipe(recipe_id, names, max(1, round(rate / frequency))))
        if names and "NOT_FOUND" not in types and not 0.0 < frequency <= rate:
            log.warning("RTDE client %s asked for outputs at %g Hz; the controller sends at most %g Hz", self.peer, frequency, rate)
        self.send(pack_message(SETUP_OUTPUTS, struct.pack(">B", recipe_id) + ",".join(types).encode()))

    def _setup_inputs(self, payload: bytes) -> None:
        names = [n for n in payload.decode(errors="replace").split(",") if n]
        types = [INPUTS.get(n, "NOT_FOUND") for n in names]
        types = [("IN_USE" if t != "NOT_FOUND" and not self.controller.claim_input(n, self) else t) for n, t in zip(names, types)]
        valid = names and all(t in TYPE_FORMATS for t in types)
        with self.lock:
            recipe_id = len(self.inputs) + 1 if valid else 0
            if valid:
                self.inputs[recipe_id] = InputRecipe(recipe_id, names)
        self.send(pack_message(SETUP_INPUTS, struct.pack(">B", recipe_id) + ",".join(types).encode()))

    def _data(self, payload: bytes) -> None:
        recipe = self.inputs.get(payload[0]) if payload else None
        if recipe is None or len(payload) - 1 != recipe.unpacker.size:
            self.send(text_message(f"RTDE: a data package for input recipe {payload[:1].hex() or '?'} that was not set up "
                                   "or does not match it: ignored"))
            return
        self.controller.apply_inputs(recipe.decode(payload[1:]))

    # ------------------------------------------------------------ publishing
    def publish(self, cycle: int, value: Any) -> None:
        """Send the data packages due at controller cycle ``cycle``; ``value(name)`` is an output's value now."""
        with self.lock:
            due = [r for r in self.outputs if cycle % r.every == 0] if self.started else []
        for recipe in due:
            flat: list[Any] = [recipe.id]
            for name in recipe.names:
                v = value(name)
                flat.extend(v) if isinstance(v, (list, tuple)) else flat.append(v)
            self.send(pack_message(DATA_PACKAGE, recipe.packer.pack(*flat)))

    def close(self) -> None:
        super().close()
        self.controller.release_inputs(self)
