"""The D435 backend against librealsense's ``software_device``: synthetic frames with known intrinsics and extrinsics.

The software device has a depth sensor (z16, depth units of 0.1 mm, not the
D435's default 1 mm, so that the scale is read, not assumed) and a colour
sensor (rgb8) with other intrinsics, 15 mm to the side of the depth sensor
as on a D435.  Frames go through librealsense's own syncer, filters and
alignment; the test checks what the backend makes of them against the
geometry it was fed.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import pytest

try:
    import pyrealsense2 as rs
except ImportError as exc:  # the wheel loads the system's libusb-1.0 (Debian: libusb-1.0-0), which .ci/run installs
    pytest.skip(f"pyrealsense2 cannot be imported ({exc})", allow_module_level=True)

from bt_grasp.geometry import pose, rot_z  # noqa: E402
from hal.interfaces import DeviceFault  # noqa: E402
from hal.real.realsense import RealSenseD435, RealSenseSettings, make_filters  # noqa: E402

W, H = 128, 96
DEPTH_UNITS = 0.0001
DEPTH_K = (100.0, 100.0, 63.5, 47.5)  # fx, fy, cx, cy
COLOUR_K = (115.0, 114.0, 66.0, 45.0)
BASELINE = 0.015  # depth -> colour, metres along x


def _intrinsics(k: tuple[float, float, float, float], size: tuple[int, int] = (W, H)) -> "rs.intrinsics":
    i = rs.intrinsics()
    i.width, i.height = size
    i.fx, i.fy, i.ppx, i.ppy = k
    i.model, i.coeffs = rs.distortion.none, [0.0] * 5
    return i


class SoftwareD435:
    """A software device with a depth and a colour sensor feeding a syncer."""

    def __init__(self, size: tuple[int, int] = (W, H), depth_k: tuple[float, ...] = DEPTH_K, colour_k: tuple[float, ...] = COLOUR_K,
                 baseline: float = BASELINE):
        self.size = size
        self.device = rs.software_device()
        self.depth_sensor, self.colour_sensor = self.device.add_sensor("Stereo Module"), self.device.add_sensor("RGB Camera")
        self.depth_profile = self._stream(self.depth_sensor, rs.stream.depth, 0, rs.format.z16, 2, depth_k, size)
        self.colour_profile = self._stream(self.colour_sensor, rs.stream.color, 1, rs.format.rgb8, 3, colour_k, size)
        self.depth_sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNITS)
        extrinsics = rs.extrinsics()
        extrinsics.rotation, extrinsics.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [baseline, 0.0, 0.0]
        self.depth_profile.register_extrinsics_to(self.colour_profile, extrinsics)
        self.device.create_matcher(rs.matchers.default)
        self.syncer = rs.syncer()
        for sensor, profile in ((self.depth_sensor, self.depth_profile), (self.colour_sensor, self.colour_profile)):
            sensor.open(profile)
            sensor.start(self.syncer)
        self.count = 0

    @staticmethod
    def _stream(sensor, kind, uid, fmt, bpp, k, size):
        stream = rs.video_stream()
        stream.type, stream.index, stream.uid = kind, 0, uid
        stream.width, stream.height, stream.fps, stream.bpp, stream.fmt = size[0], size[1], 30, bpp, fmt
        stream.intrinsics = _intrinsics(k, size)
        return sensor.add_video_stream(stream)

    def feed(self, depth_m: np.ndarray, rgb: np.ndarray, stamp_ms: float | None = None,
             domain: "rs.timestamp_domain" = rs.timestamp_domain.hardware_clock) -> None:
        """One frameset; stamped ``stamp_ms`` in ``domain`` (default: the device's clock at 30 FPS from 0)."""
        stamp_ms = self.count * 1000.0 / 30 if stamp_ms is None else stamp_ms
        raw = np.round(depth_m / DEPTH_UNITS).astype(np.uint16)
        for sensor, profile, pixels, bpp in ((self.depth_sensor, self.depth_profile, raw, 2), (self.colour_sensor, self.colour_profile, rgb, 3)):
            frame = rs.software_video_frame()
            frame.pixels, frame.bpp, frame.stride = np.ascontiguousarray(pixels), bpp, bpp * self.size[0]
            frame.timestamp, frame.domain, frame.frame_number = stamp_ms, domain, self.count
            frame.profile = profile.as_video_stream_profile()
            if bpp == 2:
                frame.depth_units = DEPTH_UNITS
            sensor.on_video_frame(frame)
        self.count += 1

    def close(self):
        for sensor in (self.depth_sensor, self.colour_sensor):
            sensor.stop()
            sensor.close()


class StillArm:
    """The flange pose the camera asks of its arm (the arm itself is tested in test_ur5.py)."""

    T = pose(rot_z(0.3), (0.4, -0.1, 0.5))

    def tool0_pose(self) -> np.ndarray:
        return self.T


class Clock:
    def now(self) -> float:
        return 12.5


MOUNT = pose(rot_z(np.pi / 2), (0.0, -0.09, 0.04))
#: A box face 0.6 m in front of the depth sensor, half-extents 5 x 4 cm, on a wall 1 m away.
NEAR, FAR, HALF = 0.6, 1.0, (0.05, 0.04)


def depth_scene(holes: bool = False) -> np.ndarray:
    fx, fy, cx, cy = DEPTH_K
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    x, y = NEAR * (u - cx) / fx, NEAR * (v - cy) / fy
    depth = np.where((np.abs(x) <= HALF[0]) & (np.abs(y) <= HALF[1]), NEAR, FAR)
    if holes:
        depth[30:45, 10:30] = 0.0  # on the wall, left of the box face
    return depth


def colour_scene() -> np.ndarray:
    rgb = np.zeros((H, W, 3), np.uint8)
    rgb[:, : W // 2] = (200, 10, 10)
    rgb[:, W // 2 :] = (10, 10, 200)
    return rgb


@pytest.fixture
def device():
    d = SoftwareD435()
    yield d
    d.close()


class FeedOnRequest:
    """The device's syncer, fed by the next of ``feeds`` each time the camera waits: after ``capture`` was asked for a
    frameset (and dropped what was waiting), as frames come from a streaming camera.  (The syncer holds one frameset,
    the newest: its queue size is 1.)"""

    def __init__(self, syncer: "rs.syncer", *feeds: Callable[[], None]):
        self.syncer, self.feeds = syncer, list(feeds)

    def poll_for_frames(self) -> "rs.composite_frame":
        return self.syncer.poll_for_frames()

    def wait_for_frames(self, timeout_ms: int) -> "rs.composite_frame":
        if self.feeds:
            self.feeds.pop(0)()
        return self.syncer.wait_for_frames(timeout_ms)


def capture(device: SoftwareD435, camera: RealSenseD435, depth: np.ndarray, rgb: np.ndarray):
    def feed() -> None:
        for _ in range(3):  # the syncer pairs frames once both streams have started
            device.feed(depth, rgb)

    camera.frames = FeedOnRequest(device.syncer, feed)
    return camera.capture()


def test_depth_is_aligned_to_colour_in_metres_with_the_colour_intrinsics(device):
    camera = RealSenseD435(device.syncer, StillArm(), MOUNT, Clock(), timeout=2.0)
    rgb = colour_scene()
    frame = capture(device, camera, depth_scene(), rgb)
    i = frame.intrinsics
    assert (i.width, i.height) == (W, H) and np.allclose((i.fx, i.fy, i.cx, i.cy), COLOUR_K)
    assert frame.depth.dtype == np.float32 and frame.depth.shape == (H, W)
    assert np.array_equal(frame.rgb, rgb)
    assert np.allclose(frame.T_base_cam, StillArm.T @ MOUNT) and frame.stamp == 12.5
    # where the box face must appear in the colour image: its corners moved into the colour frame and projected
    fx, fy, cx, cy = COLOUR_K
    u_lo, u_hi = fx * (-HALF[0] + BASELINE) / NEAR + cx, fx * (HALF[0] + BASELINE) / NEAR + cx
    v_lo, v_hi = fy * -HALF[1] / NEAR + cy, fy * HALF[1] / NEAR + cy
    u, v = np.meshgrid(np.arange(W), np.arange(H))
    inside = (u > u_lo + 2) & (u < u_hi - 2) & (v > v_lo + 2) & (v < v_hi - 2)
    assert np.allclose(frame.depth[inside], NEAR, atol=1e-3)
    near = np.abs(frame.depth - NEAR) < 0.01
    assert abs(u[near].mean() - (u_lo + u_hi) / 2) < 1.0 and abs(v[near].mean() - (v_lo + v_hi) / 2) < 1.0
    outside = ((u < u_lo - 3) | (u > u_hi + 3) | (v < v_lo - 3) | (v > v_hi + 3)) & (frame.depth > 0)
    assert outside.sum() > 0.5 * (W * H - inside.sum()) and np.allclose(frame.depth[outside], FAR, atol=1e-3)


def test_hole_filling_fills_what_the_plain_frame_leaves_empty(device):
    plain = RealSenseD435(device.syncer, StillArm(), MOUNT, Clock(), timeout=2.0)
    holes = capture(device, plain, depth_scene(holes=True), colour_scene())
    filled = RealSenseD435(device.syncer, StillArm(), MOUNT, Clock(), make_filters({"hole_filling": {"mode": 1}}), timeout=2.0)
    frame = capture(device, filled, depth_scene(holes=True), colour_scene())
    hole = np.zeros((H, W), bool)
    hole[28:40, 9:27] = True  # well inside the hole once in colour pixels
    assert (holes.depth[hole] == 0).all()
    assert (frame.depth[hole] > 0).all() and np.allclose(frame.depth[hole], FAR, atol=2e-3)


def test_smoothing_filters_run_in_intels_order(device):
    blocks = make_filters({"hole_filling": {}, "temporal": {"smooth_alpha": 0.4}, "spatial": {"magnitude": 2}})
    kinds = [type(b).__name__ for b in blocks]
    assert kinds == ["disparity_transform", "spatial_filter", "temporal_filter", "disparity_transform", "hole_filling_filter"]
    assert blocks[1].get_option(rs.option.filter_magnitude) == 2
    camera = RealSenseD435(device.syncer, StillArm(), MOUNT, Clock(), blocks, timeout=2.0)
    frame = capture(device, camera, depth_scene(), colour_scene())
    assert np.isclose(np.median(frame.depth[frame.depth > 0]), FAR, atol=0.01)


def test_no_frames_is_a_camera_fault(device):
    camera = RealSenseD435(device.syncer, StillArm(), MOUNT, Clock(), timeout=0.2)
    with pytest.raises(DeviceFault, match="camera: no colour and depth frameset within 0.20 s"):
        camera.capture()


def test_bad_filter_settings_are_named():
    with pytest.raises(ValueError, match="unknown depth filter 'median'"):
        RealSenseSettings(filters={"median": {}})
    with pytest.raises(ValueError, match="'spatial': unknown option"):
        RealSenseSettings(filters={"spatial": {"radius": 3}})


def test_framesets_waiting_at_the_request_are_dropped(device):
    camera = RealSenseD435(device.syncer, StillArm(), MOUNT, Clock(), timeout=2.0)
    before = np.full((H, W, 3), 77, np.uint8)
    for _ in range(3):  # exposed and queued before the capture is asked for (the arm may still have been moving)
        device.feed(depth_scene(), before)
    frame = capture(device, camera, depth_scene(), colour_scene())
    assert np.array_equal(frame.rgb, colour_scene()) and frame.index >= 3 and camera.dropped >= 1


@pytest.mark.parametrize("domain", [rs.timestamp_domain.system_time, rs.timestamp_domain.global_time])
def test_framesets_stamped_before_the_request_are_skipped(device, domain):
    """Frames that arrive after the request but were exposed 0.4 s before it (a slow producer's latency) are skipped."""
    camera = RealSenseD435(device.syncer, StillArm(), MOUNT, Clock(), timeout=2.0)
    old, new = np.full((H, W, 3), 77, np.uint8), colour_scene()

    def feed(rgb: np.ndarray, delay_ms: float) -> Callable[[], None]:
        def fed() -> None:
            stamp = time.time() * 1000.0 + delay_ms  # the stamps a frame period (33 ms) apart, as the syncer's matcher expects
            for k in range(3):
                device.feed(depth_scene(), rgb, stamp + 33.0 * k, domain)

        return fed

    camera.frames = FeedOnRequest(device.syncer, feed(old, -400.0), feed(new, 0.0))
    frame = camera.capture()
    assert np.array_equal(frame.rgb, new) and frame.index >= 3 and camera.dropped >= 1


def test_only_framesets_older_than_the_request_is_a_camera_fault(device):
    camera = RealSenseD435(device.syncer, StillArm(), MOUNT, Clock(), timeout=0.3)
    domain = rs.timestamp_domain.system_time

    def feed() -> None:
        stamp = time.time() * 1000.0 - 1000.0
        for k in range(4):
            device.feed(depth_scene(), colour_scene(), stamp + 33.0 * k, domain)

    camera.frames = FeedOnRequest(device.syncer, feed)
    with pytest.raises(DeviceFault, match=r"no colour and depth frameset within 0.30 s \(.*, [1-9]\d* older than the request dropped\)"):
        camera.capture()


def test_a_negative_stale_tolerance_is_refused():
    with pytest.raises(ValueError, match="stale_tolerance must be 0 s or more"):
        RealSenseSettings(stale_tolerance=-0.1)
