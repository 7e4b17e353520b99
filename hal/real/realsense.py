"""The wrist RealSense D435 through pyrealsense2.

Connect (:meth:`RealSenseD435.open`): a ``pyrealsense2.pipeline`` on the
camera with the given serial number (any D435 when none is given), colour
(``rgb8``) and depth (``z16``) at the configured resolution and rate.

Capture (:meth:`RealSenseD435.capture`): the first frameset that holds both
streams and was exposed after the request (below), within the timeout; the optional librealsense post-processing
filters on its depth (in Intel's recommended order: to disparity, spatial,
temporal, back to depth, hole filling); depth aligned to colour
(``pyrealsense2.align``); depth in metres from the frame's own depth units
(the device's depth scale, 1 mm on a D435 by default); intrinsics from the
colour stream's profile (the aligned depth shares them; the D435's colour
distortion coefficients are left out, as they are near zero); the camera pose
``T_base_cam = T_base_tool0 @ T_tool0_cam`` from the arm's measured flange pose
read as the frame arrives and the calibrated mount transform.  The arm should
be at rest while the trees observe (they do): the pose is read within one frame
period of the exposure, not interpolated to it.

Fresh frames only: librealsense queues framesets until they are asked for
(the pipeline's and the syncer's frame queues; a D435 at 30 FPS has one or
two waiting, a slow producer such as the twin's renderer more, and older),
and a frameset exposed before the request, while the arm still moved, would
be registered with the pose at the request.  So a capture drops (1) every
frameset already waiting when it is asked (``poll_for_frames``: it arrived
before the request), and (2) every frameset that comes later but whose
frames are stamped before the request by more than ``stale_tolerance``
seconds.  Stamps are read in the frame's own time domain: ``global_time`` (a
D400's default: the device's clock mapped by librealsense onto the host's)
and ``system_time`` (the host's clock at arrival, where the device sends no
timestamps) are milliseconds of the host's clock, compared with the request's
``time.time()``; a ``hardware_clock`` stamp (the device's own clock, not the
host's) is compared with the frame's ``time_of_arrival`` metadata (the host's
clock) where the device has it, and else only with the device stamps of the
framesets that were waiting (a later frame is newer than they are).

Faults: no complete, fresh frameset within the timeout (a cable pulled, the camera
gone) is a :class:`~hal.interfaces.DeviceFault` of the ``camera``; frames
whose depth is all invalid arrive as such and the trees' ``Observe`` refuses
them.

Verified against librealsense's ``software_device`` with synthetic frames
(``tests/test_realsense.py``), not on a physical camera.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hal.interfaces import Arm, Camera, CameraIntrinsics, DeviceFault, RGBDFrame

#: The filters a cell file may name, with the options each takes (cell-file name -> ``pyrealsense2.option`` name).
FILTER_OPTIONS: dict[str, dict[str, str]] = {
    "spatial": {"magnitude": "filter_magnitude", "smooth_alpha": "filter_smooth_alpha", "smooth_delta": "filter_smooth_delta",
                "holes_fill": "holes_fill"},
    "temporal": {"smooth_alpha": "filter_smooth_alpha", "smooth_delta": "filter_smooth_delta", "persistence": "holes_fill"},
    "hole_filling": {"mode": "holes_fill"},
}


def _rs() -> Any:
    try:
        import pyrealsense2
    except ImportError as exc:
        hint = "install the system's libusb-1.0 (Debian: libusb-1.0-0)" if "libusb" in str(exc) else "pip install 'bt-grasp[hardware]'"
        raise DeviceFault("camera", f"pyrealsense2 cannot be imported ({exc}): {hint}") from None
    return pyrealsense2


@dataclass(frozen=True)
class RealSenseSettings:
    """How to open the camera.

    Attributes:
        serial: the camera's serial number (None: the first D435 found).
        width, height: image size, pixels (both streams).
        fps: frame rate, frames per second.
        filters: depth post-processing, filter name (``spatial``,
            ``temporal``, ``hole_filling``) -> its options (see :data:`FILTER_OPTIONS`).
        timeout: seconds to wait for a frameset.
        stale_tolerance: how long before the request, seconds of the host's
            clock, a frame may be stamped and still be taken (the error of
            librealsense's device-to-host clock mapping, about a millisecond).
    """

    serial: str | None = None
    width: int = 640
    height: int = 480
    fps: int = 30
    filters: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    timeout: float = 1.0
    stale_tolerance: float = 0.005

    def __post_init__(self) -> None:
        for name, options in self.filters.items():
            if name not in FILTER_OPTIONS:
                raise ValueError(f"unknown depth filter {name!r} (known: {', '.join(FILTER_OPTIONS)})")
            unknown = set(options) - set(FILTER_OPTIONS[name])
            if unknown:
                raise ValueError(f"depth filter {name!r}: unknown option(s) {', '.join(sorted(unknown))} (known: {', '.join(FILTER_OPTIONS[name])})")
        if self.width <= 0 or self.height <= 0 or self.fps <= 0 or self.timeout <= 0:
            raise ValueError(f"camera size, rate and timeout must be positive, got {self.width}x{self.height} at {self.fps} FPS, {self.timeout} s")
        if not self.stale_tolerance >= 0:
            raise ValueError(f"the camera's stale_tolerance must be 0 s or more, got {self.stale_tolerance}")


def make_filters(filters: Mapping[str, Mapping[str, float]]) -> list[Any]:
    """The librealsense processing blocks for a :attr:`RealSenseSettings.filters` mapping, in Intel's order."""
    rs = _rs()
    made = {"spatial": rs.spatial_filter, "temporal": rs.temporal_filter, "hole_filling": rs.hole_filling_filter}

    def configured(name: str) -> Any:
        block = made[name]()
        for key, value in filters[name].items():
            block.set_option(getattr(rs.option, FILTER_OPTIONS[name][key]), float(value))
        return block

    smoothing = [name for name in ("spatial", "temporal") if name in filters]
    blocks = [rs.disparity_transform(True), *map(configured, smoothing), rs.disparity_transform(False)] if smoothing else []
    if "hole_filling" in filters:
        blocks.append(configured("hole_filling"))
    return blocks


class RealSenseD435(Camera):
    """The HAL camera over pyrealsense2 (see the module's description).

    Args:
        frames: what gives framesets: ``wait_for_frames(timeout_ms)`` (a started
            ``pyrealsense2.pipeline``, or a ``pyrealsense2.syncer`` fed by sensors).
        arm: the arm the camera rides on (its ``tool0_pose`` at capture time).
        T_tool0_cam: (4, 4) the calibrated mount: the colour optical frame in the flange frame.
        clock: the cell's clock (``now()``), for the frames' stamps.
        filters: depth processing blocks applied before alignment (:func:`make_filters`).
        timeout: seconds to wait for a complete, fresh frameset.
        stale_tolerance: seconds before the request a frame may be stamped and still be taken (see the module).
    """

    def __init__(self, frames: Any, arm: Arm, T_tool0_cam: np.ndarray, clock: Any, filters: Sequence[Any] = (), timeout: float = 1.0,
                 stale_tolerance: float = 0.005):
        rs = _rs()
        self.frames, self.arm, self.clock = frames, arm, clock
        self.T_tool0_cam = np.asarray(T_tool0_cam, dtype=np.float64)
        self.filters, self.timeout, self.stale_tolerance = list(filters), float(timeout), float(stale_tolerance)
        #: Framesets dropped by the last capture as older than its request (waiting at it, or stamped before it).
        self.dropped = 0
        self._align = rs.align(rs.stream.color)
        self.pipeline: Any = None
        self.sensors: list[Any] = []

    @classmethod
    def open(cls, settings: RealSenseSettings, arm: Arm, T_tool0_cam: np.ndarray, clock: Any, device: Any = None) -> "RealSenseD435":
        """Start a pipeline on the camera of ``settings``; or, given a ``device`` (a ``pyrealsense2.device`` in hand, such as
        the ``software_device`` of :mod:`hal.emulated.realsense`, which librealsense's pipeline does not enumerate), open
        its depth and colour sensors with the profiles of ``settings`` and sync them.

        Raises:
            DeviceFault: no such camera, or it does not stream the requested profile.
        """
        rs = _rs()
        if device is not None:
            return cls._open_sensors(settings, device, arm, T_tool0_cam, clock)
        config = rs.config()
        if settings.serial:
            config.enable_device(str(settings.serial))
        config.enable_stream(rs.stream.depth, settings.width, settings.height, rs.format.z16, settings.fps)
        config.enable_stream(rs.stream.color, settings.width, settings.height, rs.format.rgb8, settings.fps)
        pipeline = rs.pipeline()
        try:
            pipeline.start(config)
        except RuntimeError as exc:
            which = f"serial {settings.serial}" if settings.serial else "any serial"
            raise DeviceFault("camera", f"cannot start the D435 ({which}, {settings.width}x{settings.height} at {settings.fps} FPS): {exc}") from None
        camera = cls(pipeline, arm, T_tool0_cam, clock, make_filters(settings.filters), settings.timeout, settings.stale_tolerance)
        camera.pipeline = pipeline
        return camera

    @classmethod
    def _open_sensors(cls, settings: RealSenseSettings, device: Any, arm: Arm, T_tool0_cam: np.ndarray, clock: Any) -> "RealSenseD435":
        rs = _rs()
        serial = device.get_info(rs.camera_info.serial_number) if device.supports(rs.camera_info.serial_number) else "?"
        if settings.serial and settings.serial != serial:
            raise DeviceFault("camera", f"the device handed in has serial {serial}, not the cell file's {settings.serial}")
        syncer, started = rs.syncer(), []
        try:
            for kind, fmt in ((rs.stream.depth, rs.format.z16), (rs.stream.color, rs.format.rgb8)):
                found = [(sensor, profile) for sensor in device.query_sensors() for profile in sensor.get_stream_profiles()
                         if profile.stream_type() == kind and profile.format() == fmt and profile.fps() == settings.fps
                         and profile.is_video_stream_profile()
                         and (profile.as_video_stream_profile().width(), profile.as_video_stream_profile().height()) == (settings.width, settings.height)]
                if not found:
                    raise DeviceFault("camera", f"device {serial} streams no {kind} {fmt} at {settings.width}x{settings.height}, {settings.fps} FPS")
                sensor, profile = found[0]
                sensor.open(profile)
                sensor.start(syncer)
                started.append(sensor)
        except DeviceFault:
            raise
        except RuntimeError as exc:
            raise DeviceFault("camera", f"cannot start device {serial}: {exc}") from None
        finally:
            if len(started) < 2:
                for sensor in started:
                    sensor.stop()
                    sensor.close()
        camera = cls(syncer, arm, T_tool0_cam, clock, make_filters(settings.filters), settings.timeout, settings.stale_tolerance)
        camera.sensors = started
        return camera

    def capture(self) -> RGBDFrame:
        """The first complete frameset exposed after this call (see the module), filtered, aligned and posed."""
        requested = time.time()  # the host's clock: librealsense's system_time and global_time domains
        waiting: dict[Any, float] = {}  # stream -> the newest hardware-clock stamp among the framesets waiting, ms
        hardware_clock, self.dropped = _rs().timestamp_domain.hardware_clock, 0
        while frameset := self.frames.poll_for_frames():
            self.dropped += 1
            for frame in (frameset.get_depth_frame(), frameset.get_color_frame()):
                if frame and frame.get_frame_timestamp_domain() == hardware_clock:
                    kind = frame.get_profile().stream_type()
                    waiting[kind] = max(waiting.get(kind, -np.inf), frame.get_timestamp())
        deadline = time.monotonic() + self.timeout
        while True:
            left_ms = int((deadline - time.monotonic()) * 1000)
            try:
                if left_ms <= 0:
                    raise RuntimeError("timed out")
                frameset = self.frames.wait_for_frames(left_ms)
            except RuntimeError as exc:
                dropped = f", {self.dropped} older than the request dropped" if self.dropped else ""
                raise DeviceFault("camera", f"no colour and depth frameset within {self.timeout:.2f} s ({exc}{dropped})") from None
            frames = (frameset.get_depth_frame(), frameset.get_color_frame())
            if not all(frames):
                continue
            if any(self._exposed_before(frame, requested, waiting) for frame in frames):
                self.dropped += 1
                continue
            break
        T_base_cam = self.arm.tool0_pose() @ self.T_tool0_cam
        try:
            for block in self.filters:
                frameset = block.process(frameset).as_frameset()
            aligned = self._align.process(frameset)
            depth, colour = aligned.get_depth_frame(), aligned.get_color_frame()
            i = colour.get_profile().as_video_stream_profile().get_intrinsics()
        except RuntimeError as exc:  # librealsense's processing blocks raise RuntimeError
            raise DeviceFault("camera", f"frameset {frameset.get_frame_number()} could not be filtered and aligned ({exc})") from None
        intrinsics = CameraIntrinsics(int(i.width), int(i.height), float(i.fx), float(i.fy), float(i.ppx), float(i.ppy))
        depth_m = np.asanyarray(depth.get_data()).astype(np.float32) * np.float32(depth.get_units())
        rgb = np.array(np.asanyarray(colour.get_data()), dtype=np.uint8)
        return RGBDFrame(rgb, depth_m, intrinsics, T_base_cam, float(self.clock.now()), int(colour.get_frame_number()))

    def _exposed_before(self, frame: Any, requested: float, waiting: Mapping[Any, float]) -> bool:
        """Whether ``frame`` was exposed before the request at ``requested`` (host seconds since the epoch), by its stamp
        in its own time domain (the module's rule); ``waiting``: per stream, the newest hardware-clock stamp (ms) of the
        framesets that were waiting at the request."""
        rs = _rs()
        domain, stamp_ms = frame.get_frame_timestamp_domain(), frame.get_timestamp()
        if domain in (rs.timestamp_domain.system_time, rs.timestamp_domain.global_time):
            return stamp_ms / 1000.0 < requested - self.stale_tolerance
        if frame.supports_frame_metadata(rs.frame_metadata_value.time_of_arrival):
            return frame.get_frame_metadata(rs.frame_metadata_value.time_of_arrival) / 1000.0 < requested - self.stale_tolerance
        newest_waiting = waiting.get(frame.get_profile().stream_type())
        return newest_waiting is not None and stamp_ms <= newest_waiting

    def close(self) -> None:
        if self.pipeline is not None:
            self.pipeline.stop()
            self.pipeline = None
        for sensor in self.sensors:
            sensor.stop()
            sensor.close()
        self.sensors = []
