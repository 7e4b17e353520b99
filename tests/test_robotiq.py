"""The 2F-140 backend against a loopback server that speaks the URCap's socket protocol."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from hal.interfaces import DeviceFault, GripperStatus
from hal.real.robotiq import Robotiq2F140, RobotiqCalibration, URCapConnection


class FakeURCap:
    """A TCP server on localhost that answers like the URCap: a simulated 2F-140 behind ``SET``/``GET``.

    ``object_at``: the position register where an object stops the fingers
    (None: nothing between them). ``mode``: ``normal``, ``slow`` (replies
    after ``delay`` s), ``garbage`` (answers nonsense) or ``drop`` (closes the
    connection after ``drop_after`` requests).
    """

    def __init__(self, object_at: int | None = None, mode: str = "normal", delay: float = 0.5, drop_after: int = 3):
        self.vars = {"ACT": 0, "GTO": 0, "POS": 0, "PRE": 0, "SPE": 0, "FOR": 0, "STA": 0, "OBJ": 3, "FLT": 0}
        self.object_at, self.mode, self.delay, self.drop_after = object_at, mode, delay, drop_after
        self.requests: list[str] = []
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _step(self) -> None:
        v = self.vars
        if v["STA"] == 1:
            v["STA"] = 3  # activation completes on the next status read
        if v["ACT"] == 1 and v["STA"] == 0:
            v["STA"] = 1
        if v["GTO"] != 1 or v["OBJ"] != 0:
            return
        target = v["PRE"]
        if self.object_at is not None and v["POS"] < self.object_at <= target:
            target = self.object_at
        step = 40 if target > v["POS"] else -40
        v["POS"] = target if abs(target - v["POS"]) <= 40 else v["POS"] + step
        if v["POS"] == target:
            v["OBJ"] = 2 if target != v["PRE"] else 3

    def _answer(self, line: str) -> str:
        words = line.split()
        if words[:1] == ["SET"] and len(words) % 2 == 1:
            for name, value in zip(words[1::2], words[2::2]):
                if name == "POS":
                    self.vars["PRE"], self.vars["OBJ"] = int(value), 0
                else:
                    self.vars[name] = int(value)
            return "ack"
        if words[:1] == ["GET"] and len(words) == 2 and words[1] in self.vars:
            self._step()
            return f"{words[1]} {self.vars[words[1]]}"
        return "?"

    def _serve(self) -> None:
        while True:
            try:
                conn, _ = self.server.accept()
            except OSError:
                return
            with conn:
                buffer = b""
                while True:
                    try:
                        data = conn.recv(1024)
                    except OSError:
                        break
                    if not data:
                        break
                    buffer += data
                    while b"\n" in buffer:
                        line, _, buffer = buffer.partition(b"\n")
                        self.requests.append(line.decode())
                        if self.mode == "drop" and len(self.requests) > self.drop_after:
                            conn.close()
                            break
                        if self.mode == "slow":
                            time.sleep(self.delay)
                        reply = "garbage!" if self.mode == "garbage" else self._answer(line.decode())
                        try:
                            conn.sendall(reply.encode() + b"\n")
                        except OSError:
                            break
                    else:
                        continue
                    break

    def close(self) -> None:
        self.server.close()


@pytest.fixture
def urcap():
    servers = []

    def make(**kwargs):
        server = FakeURCap(**kwargs)
        servers.append(server)
        return server, Robotiq2F140(URCapConnection("127.0.0.1", server.port, timeout=0.2))

    yield make
    for s in servers:
        s.close()


def test_activation_and_units(urcap):
    server, gripper = urcap()
    gripper.activate()
    assert "SET ACT 1" in server.requests and server.vars["STA"] == 3
    assert gripper.position_of(0.14) == 0 and gripper.position_of(0.0) == 255 and gripper.position_of(0.07) == 128
    assert gripper.width_of(0) == pytest.approx(0.14) and gripper.width_of(255) == 0.0 and gripper.width_of(300) == 0.0
    calibrated = Robotiq2F140(gripper.connection, calibration=RobotiqCalibration(3, 227))
    assert calibrated.position_of(0.14) == 3 and calibrated.width_of(227) == 0.0
    with pytest.raises(ValueError, match="open < closed"):
        RobotiqCalibration(200, 100)


def test_a_move_is_one_set_with_the_mapped_registers(urcap):
    server, gripper = urcap()
    gripper.move(0.07, 0.25, 125.0)
    assert server.requests[-1] == "SET POS 128 SPE 255 FOR 255 GTO 1"
    gripper.move(0.0, 0.03, 10.0)
    assert server.requests[-1] == "SET POS 255 SPE 0 FOR 0 GTO 1"
    with pytest.raises(ValueError, match="speed"):
        gripper.move(0.05, 0.5, 40.0)


def test_closing_on_an_object_and_arriving_empty(urcap):
    server, gripper = urcap(object_at=160)
    gripper.move(0.0, 0.1, 40.0)
    statuses = [gripper.status() for _ in range(12)]
    assert statuses[0] is GripperStatus.MOVING and statuses[-1] is GripperStatus.OBJECT_DETECTED
    assert gripper.width() == pytest.approx(0.14 * (255 - 160) / 255)
    gripper.move(0.14, 0.1, 40.0)  # opening: nothing in the way
    while gripper.status() is GripperStatus.MOVING:
        pass
    assert gripper.status() is GripperStatus.ARRIVED and gripper.width() == pytest.approx(0.14)


def test_a_reported_fault_reads_as_fault(urcap):
    server, gripper = urcap()
    server.vars["FLT"] = 5
    assert gripper.status() is GripperStatus.FAULT


def test_a_slow_reply_is_a_gripper_fault(urcap):
    _, gripper = urcap(mode="slow", delay=0.5)
    with pytest.raises(DeviceFault, match="gripper: .*got no reply"):
        gripper.move(0.1, 0.1, 40.0)
    assert gripper.status() is GripperStatus.FAULT


def test_garbage_is_a_gripper_fault(urcap):
    _, gripper = urcap(mode="garbage")
    with pytest.raises(DeviceFault, match="not 'ack'"):
        gripper.move(0.1, 0.1, 40.0)
    with pytest.raises(DeviceFault, match="not 'POS <integer>'"):
        gripper.width()


def test_a_dropped_connection_is_a_fault_and_the_next_request_reconnects(urcap):
    server, gripper = urcap(mode="drop", drop_after=2)
    gripper.width()
    gripper.width()
    with pytest.raises(DeviceFault, match="closed the connection|got no reply"):
        gripper.width()
    server.mode = "normal"
    assert gripper.width() == pytest.approx(0.14)  # a new connection


def test_no_server_is_a_gripper_fault():
    probe = socket.create_server(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    gripper = Robotiq2F140(URCapConnection("127.0.0.1", port, timeout=0.2))
    with pytest.raises(DeviceFault, match="gripper"):
        gripper.move(0.1, 0.1, 40.0)
