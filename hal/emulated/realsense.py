"""An emulated D435: a ``pyrealsense2.software_device`` streaming the simulated camera's frames.

:class:`EmulatedD435` is a librealsense software device that looks like the
wrist D435 to :class:`hal.real.realsense.RealSenseD435`: a ``Stereo Module``
with a ``z16`` depth stream and the read-only ``depth_units`` option (the
D435's 1 mm by default), an ``RGB Camera`` with an ``rgb8`` colour stream,
both at the simulated camera's resolution with its intrinsics
(:class:`~hal.sim.devices.SimCamera`), the depth-to-colour extrinsics
registered (identity: the simulated camera renders depth in the colour
optical frame, as the D435's aligned depth is), and the device's name and
serial number registered so that the backend can tell it by its serial.

Frames: a feeding thread takes, at most ``fps`` times a wall second, the
state of the live world (:class:`WorldState`: every joint of the robot, every
object's pose, the light level; the twin asks its host process for it,
:mod:`hal.emulated.ur_host`), hands it to a renderer process, and pushes the
rendered depth (quantised to the depth units) and colour into the two
sensors with the same frame number and timestamp, as a D435 with global
time on stamps them: in librealsense's ``global_time`` domain, milliseconds
of the host's clock (``time.time()``) at the moment the world's state was
read (the middle of the request for it), which is the frame's exposure.  So
the backend's rule for stale frames (:mod:`hal.real.realsense`: a frame
stamped before the capture was asked for is dropped) sees a frame that was
still in the renderer at the request for what it is, and a capture pairs its
frame with the arm's pose after the request.  The renderer process holds its own copy of the
cell (:func:`hal.sim.cell.make_sim_cell` with the same scene, classes and
seed: the same bodies, colours and noise) and renders it with
:meth:`~hal.sim.devices.SimCamera.render`: pybullet's CPU renderer holds
Python's GIL for tens of milliseconds a frame, which in the world's own
process would hold up the physics and the arm's control.  The rate is the
stream's ``fps`` or what the renderer manages, whichever is lower
(:attr:`EmulatedD435.frames`, :meth:`EmulatedD435.rate`).

Faults at the device (:meth:`EmulatedD435.inject`): ``stop`` (no frames
arrive: the backend's wait for a frameset times out), ``invalid_depth``
(depth all zero), ``holes`` (a ``fraction`` of the depth pixels, in blobs,
read zero); :meth:`EmulatedD435.clear` ends them.

Not modelled: the infrared streams, the depth sensor's own lens and its
baseline to the colour camera (depth is rendered from the colour camera),
auto-exposure, frame drops of a loaded USB bus, librealsense's metadata.
"""

from __future__ import annotations

import multiprocessing
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p

from hal.faults import _with_holes
from hal.interfaces import CameraIntrinsics
from hal.sim.world import SimWorld

#: The D435's default depth units, metres per z16 count.
DEPTH_UNITS = 0.001
#: The device faults :meth:`EmulatedD435.inject` takes.
FAULT_KINDS = ("stop", "invalid_depth", "holes")
#: Seconds the renderer process is given to build its copy of the cell, and to render one frame.
RENDERER_START_TIMEOUT, RENDER_TIMEOUT = 120.0, 30.0


@dataclass(frozen=True)
class WorldState:
    """What a render of the world depends on that changes while it runs.

    Attributes:
        time: the world's simulated time, seconds.
        joints: the position of each of the robot's joints (radians or metres), by joint index.
        objects: each object's base position (m) and orientation (quaternion x, y, z, w), in the world's order.
        light: the light level, 0 to 1.
    """

    time: float
    joints: tuple[float, ...]
    objects: tuple[tuple[tuple[float, float, float], tuple[float, float, float, float]], ...]
    light: float


def world_state(world: SimWorld) -> WorldState:
    """The state of a world now (hold its lock while calling this from another thread)."""
    c, robot = world.client, world.robot
    joints = tuple(float(s[0]) for s in p.getJointStates(robot, range(p.getNumJoints(robot, physicsClientId=c)), physicsClientId=c))
    objects = tuple(p.getBasePositionAndOrientation(o.body, physicsClientId=c) for o in world.objects)
    return WorldState(float(world.time), joints, tuple((tuple(a), tuple(b)) for a, b in objects), float(world.light))  # type: ignore[misc]


def apply_state(world: SimWorld, state: WorldState) -> None:
    """Put a copy of a world (the same bodies) into a state of :func:`world_state`."""
    c = world.client
    for j, q in enumerate(state.joints):
        p.resetJointState(world.robot, j, q, 0.0, physicsClientId=c)
    for obj, (position, orientation) in zip(world.objects, state.objects):
        p.resetBasePositionAndOrientation(obj.body, position, orientation, physicsClientId=c)
    world.light = state.light


@dataclass(frozen=True)
class CellCopy:
    """How to build a copy of a simulated cell in another process: the same scene, classes in order, and seed."""

    scene: Any
    objects: str
    classes: tuple[str, ...]
    seed: int


def _renderer(conn: Any, copy: CellCopy) -> None:
    """The renderer process: build the copy, then answer each (index, state) with the frame's (depth, rgb)."""
    from hal.sim.cell import make_sim_cell
    from hal.sim.objects import resolve_object_set

    cell = make_sim_cell(copy.scene, resolve_object_set(copy.objects, copy.seed), classes=list(copy.classes), seed=copy.seed)
    try:
        conn.send(("ready", cell.camera.intrinsics))
        while True:
            request = conn.recv()
            if request is None:
                return
            index, state = request
            apply_state(cell.world, state)
            frame = cell.camera.render(index)
            conn.send((frame.depth, frame.rgb))
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        return
    finally:
        cell.close()


class EmulatedD435:
    """The software device and its feeding thread (see the module's description).

    Args:
        state: the live world's state now (called for every frame; :func:`world_state` under the world's lock, or a
            request to the process that steps it); a RuntimeError ends the stream (the world is gone).
        copy: how the renderer process builds its copy of the cell.
        serial: the serial number the device registers.
        fps: the streams' rate, frames per second.
        depth_units: metres per depth count.

    Raises:
        RuntimeError: the renderer process did not start.
    """

    def __init__(self, state: Callable[[], WorldState], copy: CellCopy, serial: str = "000000000000", fps: int = 30,
                 depth_units: float = DEPTH_UNITS):
        import pyrealsense2 as rs

        self.state, self.serial, self.fps, self.depth_units = state, str(serial), int(fps), float(depth_units)
        self.frames = 0
        """Framesets pushed so far."""
        context = multiprocessing.get_context("spawn")  # a fresh interpreter: no pybullet client or threads inherited
        self._conn, child = context.Pipe()
        self._process = context.Process(target=_renderer, args=(child, copy), name="d435-renderer", daemon=True)
        self._process.start()
        child.close()
        try:
            if not self._conn.poll(RENDERER_START_TIMEOUT):
                raise EOFError(f"no answer within {RENDERER_START_TIMEOUT:g} s")
            _, self.intrinsics = self._conn.recv()
        except EOFError as exc:
            self._process.kill()
            raise RuntimeError(f"the D435 emulator's renderer process did not start ({exc or 'it exited'})") from None
        self.device = rs.software_device()
        self.device.register_info(rs.camera_info.name, "Intel RealSense D435 (emulated)")
        self.device.register_info(rs.camera_info.serial_number, self.serial)
        self.depth_sensor, self.colour_sensor = self.device.add_sensor("Stereo Module"), self.device.add_sensor("RGB Camera")
        self.depth_profile = self._stream(self.depth_sensor, rs.stream.depth, 0, rs.format.z16, 2)
        self.colour_profile = self._stream(self.colour_sensor, rs.stream.color, 1, rs.format.rgb8, 3)
        self.depth_sensor.add_read_only_option(rs.option.depth_units, self.depth_units)
        extrinsics = rs.extrinsics()
        extrinsics.rotation, extrinsics.translation = [1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0], [0.0, 0.0, 0.0]
        self.depth_profile.register_extrinsics_to(self.colour_profile, extrinsics)
        self.device.create_matcher(rs.matchers.default)
        self._faults: dict[str, float] = {}
        self._guard = threading.Lock()
        self._stop = threading.Event()
        self._started = time.monotonic()
        self._thread = threading.Thread(target=self._feed, name=f"d435-{self.serial}", daemon=True)
        self._thread.start()

    def _stream(self, sensor: Any, kind: Any, uid: int, fmt: Any, bpp: int) -> Any:
        import pyrealsense2 as rs

        k: CameraIntrinsics = self.intrinsics
        i = rs.intrinsics()
        i.width, i.height, i.fx, i.fy, i.ppx, i.ppy = k.width, k.height, k.fx, k.fy, k.cx, k.cy
        i.model, i.coeffs = rs.distortion.none, [0.0] * 5
        stream = rs.video_stream()
        stream.type, stream.index, stream.uid = kind, 0, uid
        stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = k.width, k.height, self.fps, bpp, fmt
        stream.intrinsics = i
        return sensor.add_video_stream(stream)

    # ------------------------------------------------------------ faults
    def inject(self, kind: str, fraction: float = 0.3) -> None:
        """Start a device fault (:data:`FAULT_KINDS`); ``fraction`` is the share of depth pixels ``holes`` zeroes.

        Raises:
            ValueError: an unknown kind, or a fraction outside [0, 1].
        """
        if kind not in FAULT_KINDS:
            raise ValueError(f"unknown camera device fault {kind!r} (known: {', '.join(FAULT_KINDS)})")
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"a hole fraction is from 0 to 1, got {fraction}")
        with self._guard:
            self._faults[kind] = float(fraction)

    def clear(self, kind: str | None = None) -> None:
        """End one fault (``kind``), or every one."""
        with self._guard:
            if kind is None:
                self._faults.clear()
            else:
                self._faults.pop(kind, None)

    def rate(self) -> float:
        """Framesets pushed per wall second since the device started."""
        return self.frames / max(time.monotonic() - self._started, 1e-9)

    # ------------------------------------------------------------ the stream
    def _feed(self) -> None:
        period, index = 1.0 / self.fps, 0
        next_at = time.monotonic()
        while not self._stop.is_set():
            delay = next_at - time.monotonic()
            if delay > 0 and self._stop.wait(delay):
                return
            next_at = max(next_at + period, time.monotonic())
            with self._guard:
                faults = dict(self._faults)
            if "stop" in faults:
                continue
            try:
                asked = time.time()
                state = self.state()
                exposed = 0.5 * (asked + time.time())  # the host's clock when the state was read, about
                self._conn.send((index, state))
                if not self._conn.poll(RENDER_TIMEOUT):
                    return
                depth, rgb = self._conn.recv()
            except (EOFError, OSError, RuntimeError):
                return  # the renderer or the world is gone (closing): no more frames, as from an unplugged camera
            if "invalid_depth" in faults:
                depth = np.zeros_like(depth)
            if "holes" in faults:
                depth = _with_holes(depth, faults["holes"], index)
            if not self._stop.is_set():
                self._push(index, exposed, depth, rgb)
            index += 1

    def _push(self, index: int, exposed: float, depth: np.ndarray, rgb: np.ndarray) -> None:
        """Push one frameset: ``exposed`` is its exposure on the host's clock, seconds since the epoch (``global_time``)."""
        import pyrealsense2 as rs

        raw = np.round(np.asarray(depth, dtype=np.float64) / self.depth_units).clip(0, 65535).astype(np.uint16)
        width = self.intrinsics.width
        for sensor, profile, pixels, bpp in ((self.depth_sensor, self.depth_profile, raw, 2),
                                             (self.colour_sensor, self.colour_profile, np.ascontiguousarray(rgb, dtype=np.uint8), 3)):
            frame = rs.software_video_frame()
            frame.pixels, frame.bpp, frame.stride = np.ascontiguousarray(pixels), bpp, bpp * width
            frame.timestamp, frame.domain, frame.frame_number = exposed * 1000.0, rs.timestamp_domain.global_time, index
            frame.profile = profile.as_video_stream_profile()
            if bpp == 2:
                frame.depth_units = self.depth_units
            sensor.on_video_frame(frame)
        self.frames += 1

    def close(self) -> None:
        """Stop the stream and the renderer process."""
        self._stop.set()
        self._thread.join(timeout=RENDER_TIMEOUT)
        try:
            self._conn.send(None)
        except (OSError, BrokenPipeError):
            pass
        self._process.join(timeout=5.0)
        if self._process.is_alive():
            self._process.kill()
        self._conn.close()
