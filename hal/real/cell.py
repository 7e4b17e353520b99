"""The real cell: one YAML file names each device's backend and the cell's geometry; :func:`connect_cell` opens them.

A cell file (every length in metres, every angle in radians, poses in the
arm's base frame, the controller's base frame)::

    name: lab-ur5
    arm: {backend: ur_rtde, host: 192.168.1.10, payload: {mass: 1.15, cog: [0, 0, 0.07]}}
    gripper: {backend: robotiq_urcap}            # host: the arm's; port 63352
    camera:
      backend: realsense
      serial: "123456789012"
      width: 640
      height: 480
      fps: 30
      filters: {spatial: {magnitude: 2}, hole_filling: {mode: 1}}
      mount: {xyz: [0.0, -0.087, 0.026], rpy: [0.0, 0.0, 3.14159]}   # T_tool0_cam, from `bt-grasp calibrate solve`
    speed_scaling: 0.25                          # of the UR5's joint speeds; the default, whatever the file says, unless --speed
    workspace: {lo: [-0.8, -0.8, 0.0], hi: [0.8, 0.8, 0.9]}
    home: [3.1416, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
    observe: [3.1416, -1.2, 1.4, -1.77, -1.5708, 0.0]
    bins: [{class: any, at: [0.0, 0.55, 0.25]}]  # drop points; {class: C} or {classes: [C, D]}, {name: N}
    obstacles: [{name: table, size: [1.2, 0.8, 0.05], at: [0.6, 0.0, -0.025]}]

A bin takes the classes it names (``class`` or ``classes``); a bin of class ``any`` takes every class no bin
names, and several may be given (``MoveToBin`` drops in the first).  Bins are named after their class
(``any``, ``any_2``) unless ``name`` says otherwise.  The cell knows only their drop points
(:class:`hal.interfaces.Bins`); it lays out none of its own.

Every problem of a file is reported with its line (:class:`CellFileError`): besides each value's type, the ranges the
devices document (servoJ's ``lookahead_time`` 0.03 to 0.2 s and ``gain`` 100 to 2000, a reply timeout above 0, a port,
an address), a camera mount on the wrist, and bins whose drop points lie in the workspace and the arm's reach, a class
in one bin only.
``examples/cell.yaml`` is a complete file; ``docs/hardware.md`` the procedure.

A *twin* cell (``hal/real/twin_cell.yaml``, ``docs/emulator.md``) has a ``twin`` key,
``twin: {scene: tabletop, seed: 0, speed: 1.0}``: its devices are the same backends, pointed at emulators
(:mod:`hal.emulated`) backed by one simulated cell of that scene (a packaged scene, or a scene file relative
to the cell file) stepping in real time (``speed`` simulated seconds per wall second).  The emulators choose
their loopback address, so the arm and gripper give no ``host`` or ``port``; the geometry (``workspace``,
``home``, ``observe``, ``bins``, ``obstacles``) is the simulated scene's, so the file gives none of it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from bt_grasp.collision import Obstacle, camera_pose_in_grasp_frame, tcp_in_flange_frame
from bt_grasp.geometry import invert, pose
from bt_grasp.kinematics import UR5Kinematics, view_from_joints
from bt_grasp.motion import MotionLimits, SafetyEnvelope
from bt_grasp.clock import WallClock
from bt_grasp.specs import ROBOTIQ_2F140, UR5
from bt_grasp.yamlsrc import Diagnostic, FileErrors, Reader, YMap, load_yaml, read_source
from hal.interfaces import Bin, Bins, Cell, DeviceFault, ObservationView, bin_names, read_bin_classes
from hal.real.realsense import RealSenseD435, RealSenseSettings
from hal.real.robotiq import URCAP_PORT, Robotiq2F140, RobotiqCalibration, URCapConnection
from hal.real.ur5 import URArm

#: The backends each device may name.
BACKENDS = {"arm": ("ur_rtde",), "gripper": ("robotiq_urcap",), "camera": ("realsense",)}
#: Speed scaling a real cell starts at unless told otherwise.
DEFAULT_SPEED_SCALING = 0.25
#: The documented ranges of servoJ's tuning (ur_rtde): lookahead time, seconds, and gain.
LOOKAHEAD_TIME = (0.03, 0.2)
GAIN = (100.0, 2000.0)
#: A device's reply timeout, seconds.
TIMEOUT = (0.01, 30.0)
#: The camera mount's offset from the flange, metres, at most (a wrist camera).
MAX_MOUNT_OFFSET = 0.3
#: Horizontal distance of a bin's drop point from the base axis, metres (the UR5 reaches 0.85 m).
BIN_REACH = (0.15, 0.85)
#: A twin's real-time factor, simulated seconds per wall second.
TWIN_SPEED = (0.1, 1.0)
#: The keys a twin cell's simulated scene gives instead of the file.
TWIN_GEOMETRY = ("workspace", "home", "observe", "bins", "obstacles")


class CellFileError(FileErrors):
    """A cell file is missing or malformed (every problem, located)."""


def nominal_mount() -> np.ndarray:
    """``T_tool0_cam`` of the design's D435 mount (:mod:`bt_grasp.specs`): the starting point for a calibration."""
    return tcp_in_flange_frame() @ camera_pose_in_grasp_frame()


def mount_from_xyz_rpy(xyz: Any, rpy: Any) -> np.ndarray:
    """A pose from a translation (m) and fixed-axis roll, pitch, yaw (rad): ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    return pose(Rotation.from_euler("xyz", rpy).as_matrix(), xyz)


def xyz_rpy_from_pose(T: np.ndarray) -> tuple[list[float], list[float]]:
    """The inverse of :func:`mount_from_xyz_rpy`."""
    return [float(x) for x in T[:3, 3]], [float(a) for a in Rotation.from_matrix(T[:3, :3]).as_euler("xyz")]


@dataclass(frozen=True)
class ArmConfig:
    """The UR5: its controller's address, the payload (kg; centre of gravity in the flange frame, m) and servoJ's tuning."""

    host: str
    payload_mass: float = ROBOTIQ_2F140.mass + 0.15
    payload_cog: tuple[float, float, float] = (0.0, 0.0, 0.07)
    lookahead_time: float = 0.1
    gain: float = 300.0
    backend: str = "ur_rtde"


@dataclass(frozen=True)
class GripperConfig:
    """The 2F-140 through its URCap: address (None: the arm's), port, reply timeout (s), and the stroke's register ends."""

    host: str | None = None
    port: int = URCAP_PORT
    timeout: float = 1.0
    calibration: RobotiqCalibration = field(default_factory=RobotiqCalibration)
    backend: str = "robotiq_urcap"


@dataclass(frozen=True)
class CameraConfig:
    """The D435: how to open it, and ``T_tool0_cam`` (4, 4), the colour optical frame in the flange frame."""

    settings: RealSenseSettings
    T_tool0_cam: np.ndarray
    backend: str = "realsense"


@dataclass(frozen=True)
class TwinSettings:
    """The simulated cell behind a twin's emulators: a scene (a packaged name, or a scene file's path resolved against
    the cell file), the seed of its placement and sensor noise, and the real-time factor (simulated s per wall s)."""

    scene: str = "tabletop"
    seed: int = 0
    speed: float = 1.0


@dataclass(frozen=True)
class CellConfig:
    """A cell file, read and checked (see the module's description)."""

    file: str
    name: str
    arm: ArmConfig
    gripper: GripperConfig
    camera: CameraConfig
    speed_scaling: float
    workspace_lo: tuple[float, float, float]
    workspace_hi: tuple[float, float, float]
    home: np.ndarray
    observe: np.ndarray
    bins: Bins
    obstacles: list[Obstacle]
    twin: TwinSettings | None = None
    """Set for a twin cell: its devices are emulated (:mod:`hal.emulated.twin`), its geometry is the scene's."""


def _mapping(r: Reader, data: YMap, key: str, allowed: tuple[str, ...], required: bool = True) -> YMap | None:
    m = data.get(key)
    if m is None and not required:
        return None
    if not isinstance(m, YMap):
        r.error(data.value_marks.get(key, data.mark), key, f"missing or not a mapping {{{', '.join(allowed)}}}")
        return None
    r.check_keys(m, key, allowed)
    return m


def _host(r: Reader, m: YMap, where: str, required: bool) -> str | None:
    """An address (a host name, an IPv4 or IPv6 address), checked; None when absent and not required."""
    import re

    host = r.get(m, "host", where, "str", ... if required else None)
    if host is None:
        return None
    if not host or len(host) > 253 or not re.fullmatch(r"[A-Za-z0-9]([A-Za-z0-9.\-:]*[A-Za-z0-9])?|\[[0-9A-Fa-f:.]+\]", host):
        r.error(m.value_marks["host"], f"{where}.host", f"must be a host name or an IP address, got {host!r:.60}")
        return None
    return host


def _ranged(r: Reader, m: YMap, key: str, where: str, kind: str, default: Any, lo: float, hi: float, unit: str = "") -> Any:
    """A number of ``m`` in ``[lo, hi]`` (its default when absent); None (reported) when not."""
    value = r.get(m, key, where, kind, default)
    if value is not None and not lo <= value <= hi:
        r.error(m.value_marks.get(key, m.mark), f"{where}.{key}" if where else key, f"must be from {lo:g} to {hi:g}{unit}, got {value!r}")
        return None
    return value


def _backend(r: Reader, m: YMap, device: str) -> None:
    backend = r.get(m, "backend", device, "str")
    if backend is not None and backend not in BACKENDS[device]:
        r.error(m.value_marks["backend"], f"{device}.backend", f"unknown {device} backend {backend!r} (known: {', '.join(BACKENDS[device])})")


def _joints(r: Reader, data: YMap, key: str) -> np.ndarray:
    q = r.get(data, key, "", "vector", length=6)
    if q is not None:
        outside = [j for j in range(6) if not UR5.joint_lower[j] <= q[j] <= UR5.joint_upper[j]]
        if outside:
            r.error(data.value_marks[key], key, f"joint {outside[0]} at {q[outside[0]]} rad is outside the UR5's limits")
    return np.array(q if q is not None else [0.0] * 6)


def _twin(r: Reader, data: YMap, file: str) -> TwinSettings | None:
    """The ``twin`` key, checked: a scene that loads, a seed, a speed in :data:`TWIN_SPEED`; and no key the scene gives."""
    tm = _mapping(r, data, "twin", ("scene", "seed", "speed"), required=False)
    if tm is None:
        return None
    from hal.sim.scene import PACKAGED, SceneError, load_scene

    scene = r.get(tm, "scene", "twin", "str", "tabletop")
    if scene is not None and scene not in PACKAGED:
        resolved = Path(file).parent / scene
        if not resolved.is_file():
            r.error(tm.value_marks["scene"], "twin.scene", f"no scene '{scene}' (a packaged scene: {', '.join(PACKAGED)}; or a scene file "
                                                           f"relative to the cell file, looked for at {resolved})")
            scene = None
        else:
            try:
                load_scene(resolved)
                scene = str(resolved)
            except SceneError as exc:
                r.error(tm.value_marks["scene"], "twin.scene", f"scene file '{scene}': {exc.diagnostics[0]}")
                scene = None
    seed = r.get(tm, "seed", "twin", "int", 0)
    if seed is not None and seed < 0:
        r.error(tm.value_marks["seed"], "twin.seed", f"must be a non-negative integer, got {seed}")
    speed = _ranged(r, tm, "speed", "twin", "float", 1.0, *TWIN_SPEED, " simulated seconds per wall second")
    for key in TWIN_GEOMETRY:
        if key in data:
            r.error(data.key_marks.get(key, data.mark), key, "a twin cell takes it from its simulated scene (twin.scene): remove it")
    for device, keys in (("arm", ("host",)), ("gripper", ("host", "port"))):
        m = data.get(device)
        for key in keys:
            if isinstance(m, YMap) and key in m:
                r.error(m.key_marks.get(key, m.mark), f"{device}.{key}", "a twin's emulators choose their own loopback address: remove it")
    if scene is None or seed is None or speed is None:
        return None
    return TwinSettings(scene, int(seed), float(speed))


def load_cell_config(path: str | Path) -> CellConfig:
    """Read and check a cell file.

    Raises:
        CellFileError: the file is missing or malformed; every problem, with its line.
    """
    file = str(path)
    if not Path(path).exists():
        raise CellFileError([Diagnostic(file, 0, 0, "", f"no cell file '{file}'")])
    try:
        data = load_yaml(read_source(path, "cell file", file), file)
    except FileErrors as exc:
        raise CellFileError(exc.diagnostics) from None
    if not isinstance(data, YMap):
        raise CellFileError([Diagnostic(file, 1, 1, "", "a cell file is a mapping (see hal/real/example_cell.yaml)")])
    r = Reader(file)
    r.check_keys(data, "", ("name", "arm", "gripper", "camera", "speed_scaling", "workspace", "home", "observe", "bins", "obstacles", "twin"))
    name = r.get(data, "name", "", "str", Path(path).stem)
    twin = _twin(r, data, file)
    is_twin = "twin" in data

    arm = ArmConfig(host="")
    am = _mapping(r, data, "arm", ("backend", "host", "payload", "lookahead_time", "gain"))
    if am is not None:
        _backend(r, am, "arm")
        kwargs: dict[str, Any] = {"host": "" if is_twin else _host(r, am, "arm", required=True) or ""}
        pm = _mapping(r, am, "payload", ("mass", "cog"), required=False)
        if pm is not None:
            kwargs["payload_mass"] = r.get(pm, "mass", "arm.payload", "float", arm.payload_mass)
            kwargs["payload_cog"] = r.get(pm, "cog", "arm.payload", "vector", arm.payload_cog, length=3)
            if kwargs["payload_mass"] is not None and not 0.0 <= kwargs["payload_mass"] <= UR5.payload:
                r.error(pm.value_marks["mass"], "arm.payload.mass", f"must be between 0 and the UR5's {UR5.payload} kg, got {kwargs['payload_mass']}")
            if kwargs["payload_cog"] is not None and max(abs(v) for v in kwargs["payload_cog"]) > 0.5:
                r.error(pm.value_marks["cog"], "arm.payload.cog", f"must be within 0.5 m of the flange, got {list(kwargs['payload_cog'])}")
        kwargs["lookahead_time"] = _ranged(r, am, "lookahead_time", "arm", "float", arm.lookahead_time, *LOOKAHEAD_TIME, " s")
        kwargs["gain"] = _ranged(r, am, "gain", "arm", "float", arm.gain, *GAIN)
        arm = ArmConfig(**{k: v for k, v in kwargs.items() if v is not None})

    gripper = GripperConfig()
    gm = _mapping(r, data, "gripper", ("backend", "host", "port", "timeout", "open_position", "closed_position"))
    if gm is not None:
        _backend(r, gm, "gripper")
        ends = (r.get(gm, "open_position", "gripper", "int", 0), r.get(gm, "closed_position", "gripper", "int", 255))
        calibration = RobotiqCalibration()
        if None not in ends:
            try:
                calibration = RobotiqCalibration(*ends)
            except ValueError as exc:
                r.error(gm.mark, "gripper", str(exc))
        port = _ranged(r, gm, "port", "gripper", "int", URCAP_PORT, 1, 65535)
        timeout = _ranged(r, gm, "timeout", "gripper", "float", 1.0, *TIMEOUT, " s")
        gripper = GripperConfig(None if is_twin else _host(r, gm, "gripper", required=False), port or URCAP_PORT, timeout or 1.0, calibration)

    camera = CameraConfig(RealSenseSettings(), nominal_mount())
    cm = _mapping(r, data, "camera", ("backend", "serial", "width", "height", "fps", "filters", "timeout", "mount"))
    if cm is not None:
        _backend(r, cm, "camera")
        serial = cm.get("serial")
        if serial is not None and not isinstance(serial, (str, int)):
            r.error(cm.value_marks["serial"], "camera.serial", f"must be the camera's serial number, got {serial!r}")
        filters = cm.get("filters", YMap())
        if not isinstance(filters, YMap) or not all(isinstance(v, YMap) or v is None for v in filters.values()):
            r.error(cm.value_marks.get("filters", cm.mark), "camera.filters", "must map filter names to their options, e.g. {hole_filling: {mode: 1}}")
            filters = {}
        settings = RealSenseSettings()
        if isinstance(serial, str) and not serial.strip().isalnum():
            r.error(cm.value_marks["serial"], "camera.serial", f"must be the camera's serial number (rs-enumerate-devices -s), got {serial!r:.40}")
        sizes = (_ranged(r, cm, "width", "camera", "int", 640, 1, 1920), _ranged(r, cm, "height", "camera", "int", 480, 1, 1080),
                 _ranged(r, cm, "fps", "camera", "int", 30, 1, 90), _ranged(r, cm, "timeout", "camera", "float", 1.0, *TIMEOUT, " s"))
        if None not in sizes:
            try:
                settings = RealSenseSettings(None if serial is None else str(serial), sizes[0], sizes[1], sizes[2],
                                             {k: dict(v or {}) for k, v in filters.items()}, sizes[3])
            except ValueError as exc:
                r.error(cm.mark, "camera", str(exc))
        mount = _mapping(r, cm, "mount", ("xyz", "rpy"), required=not is_twin)  # a twin's camera sits where the design puts it
        T_tool0_cam = nominal_mount()
        if mount is not None:
            xyz, rpy = r.get(mount, "xyz", "camera.mount", "vector", length=3), r.get(mount, "rpy", "camera.mount", "vector", length=3)
            if xyz is not None and float(np.linalg.norm(xyz)) > MAX_MOUNT_OFFSET:
                r.error(mount.value_marks["xyz"], "camera.mount.xyz", f"the camera must sit within {MAX_MOUNT_OFFSET:g} m of the flange "
                                                                      f"(a wrist camera), got {list(xyz)} ({float(np.linalg.norm(xyz)):.3g} m)")
            elif xyz is not None and rpy is not None:
                T_tool0_cam = mount_from_xyz_rpy(xyz, rpy)
        camera = CameraConfig(settings, T_tool0_cam)

    speed = r.get(data, "speed_scaling", "", "float", DEFAULT_SPEED_SCALING)
    if speed is not None and not 0.0 < speed <= 1.0:
        r.error(data.value_marks["speed_scaling"], "speed_scaling", f"must be in (0, 1], got {speed}")
    if is_twin:  # the geometry is the simulated scene's (hal.emulated.twin fills it in when the twin starts)
        if r.diags:
            raise CellFileError(r.diags)
        return CellConfig(file, name, arm, gripper, camera, float(speed), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), np.zeros(6), np.zeros(6),
                          Bins(), [], twin)
    lo = hi = (0.0, 0.0, 0.0)
    wm = _mapping(r, data, "workspace", ("lo", "hi"))
    if wm is not None:
        lo, hi = r.get(wm, "lo", "workspace", "vector", length=3) or lo, r.get(wm, "hi", "workspace", "vector", length=3) or hi
        if not all(a < b for a, b in zip(lo, hi)):
            r.error(wm.mark, "workspace", f"lo {list(lo)} must be below hi {list(hi)} on every axis")
        elif max(abs(v) for v in (*lo, *hi)) > 2.0:
            r.error(wm.mark, "workspace", f"must lie within 2 m of the base (the UR5 reaches 0.85 m), got lo {list(lo)}, hi {list(hi)}")
    home, observe = _joints(r, data, "home"), _joints(r, data, "observe")
    if "observe" in data.value_marks and not r.diags:
        kinematics = UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame())
        try:  # a realigning tree keeps the observation's line of sight: the camera must look down at the table there
            view_from_joints(kinematics, observe, invert(kinematics.T_tool0_tcp) @ camera.T_tool0_cam)
        except ValueError as exc:
            r.error(data.value_marks["observe"], "observe", str(exc))

    entries: list[tuple[str | None, tuple[str, ...], tuple[float, float, float]]] = []
    named: dict[str, str] = {}
    for where, item in r.mappings(data, "bins", ("name", "class", "classes", "at")):
        at = r.get(item, "at", where, "vector", length=3)
        classes = read_bin_classes(r, item, where)
        if at is not None:
            distance = float(np.hypot(at[0], at[1]))
            if not BIN_REACH[0] <= distance <= BIN_REACH[1]:
                r.error(item.value_marks["at"], f"{where}.at", f"the drop point {list(at)} is {distance:.2f} m from the base axis: the arm "
                                                               f"drops from {BIN_REACH[0]:g} to {BIN_REACH[1]:g} m")
            elif wm is not None and not all(a <= v <= b for a, v, b in zip(lo, at, hi)):
                r.error(item.value_marks["at"], f"{where}.at", f"the drop point {list(at)} is outside the workspace {list(lo)} to {list(hi)}")
            for c in classes:
                if c in named:
                    r.error(item.mark, where, f"class '{c}' has two bins ({named[c]} and {where}): a class goes to one bin")
                named.setdefault(c, where)
            entries.append((r.get(item, "name", where, "str", None), classes, at))
    if "bins" not in data or (isinstance(data.get("bins"), list) and not data["bins"]):
        r.error(data.value_marks.get("bins", data.mark), "bins", "a cell needs at least one bin: bins: [{class: any, at: [x, y, z]}]")
    names = bin_names([(n, c) for n, c, _ in entries])
    for n in sorted({n for n in names if names.count(n) > 1}):
        r.error(data.value_marks.get("bins", data.mark), "bins", f"bin name {n!r} is given more than once")
    bins = Bins(tuple(Bin(n, c, pose(t=at)) for n, (_, c, at) in zip(names, entries))) if not r.diags else Bins()
    obstacles = []
    for where, item in r.mappings(data, "obstacles", ("name", "size", "at", "rpy")):
        size, at = r.get(item, "size", where, "vector", length=3), r.get(item, "at", where, "vector", length=3)
        rpy = r.get(item, "rpy", where, "vector", (0.0, 0.0, 0.0), length=3)
        if size is not None and min(size) <= 0:
            r.error(item.value_marks["size"], f"{where}.size", f"extents must be positive, got {list(size)}")
        elif size is not None and at is not None and rpy is not None:
            obstacles.append(Obstacle(r.get(item, "name", where, "str", where) or where, size, mount_from_xyz_rpy(at, rpy)))
    if r.diags:
        raise CellFileError(r.diags)
    return CellConfig(file, name, arm, gripper, camera, float(speed), lo, hi, home, observe, bins, obstacles)


@dataclass
class RealCell(Cell):
    """A :class:`~hal.interfaces.Cell` of real devices, opened by :func:`connect_cell`."""

    config: CellConfig | None = None

    def close(self) -> None:
        """Stop the arm and disconnect it, then the gripper and the camera: each is closed even when one before it fails.

        Raises:
            DeviceFault: the first device that could not be closed (the others were closed all the same).
        """
        first: Exception | None = None
        for name, device in (("arm", self.arm), ("gripper", self.gripper), ("camera", self.camera)):
            try:
                device.close()
            except Exception as exc:  # a dead connection must not leave the other devices open
                first = first or DeviceFault(name, f"could not be closed cleanly ({type(exc).__name__}: {exc})")
        if first is not None:
            raise first


def envelope_for(config: CellConfig) -> SafetyEnvelope:
    """The safety envelope of a cell: the UR5's limits, the workspace box, the 2F-140's TCP."""
    return SafetyEnvelope(kinematics=UR5Kinematics(T_tool0_tcp=tcp_in_flange_frame()), workspace_lo=config.workspace_lo,
                          workspace_hi=config.workspace_hi)


def connect_cell(config: CellConfig, speed_scaling: float | None = None, target: str | None = None) -> RealCell:
    """Open the arm, the gripper (activating it) and the camera of a cell file; nothing moves.  A twin cell's file
    starts its simulated cell and emulators first (:func:`hal.emulated.twin.connect_twin`).

    Args:
        config: the cell file.
        speed_scaling: overrides the file's (in (0, 1]).
        target: a twin's simulated scene places this class first (a real cell has what it has).

    Raises:
        ValueError: a speed scaling outside (0, 1]; nothing was opened.
        DeviceFault: a device cannot be opened; those already open are closed again.
    """
    limits = MotionLimits(speed_scaling=config.speed_scaling if speed_scaling is None else float(speed_scaling))  # checked before anything opens
    if config.twin is not None:
        from hal.emulated.twin import connect_twin

        return connect_twin(config, limits, target)
    return open_cell(config, limits)


def open_cell(config: CellConfig, limits: MotionLimits, camera_device: Any = None,
              activated: Callable[[WallClock], None] | None = None) -> RealCell:
    """Open the devices at the addresses of a cell file: the arm over ur_rtde (TCP and payload set), the gripper over its
    URCap (activated), the camera; nothing moves.  :func:`connect_cell` for a real cell, :mod:`hal.emulated.twin` for a twin.

    Args:
        config: the cell file (a twin's with its emulators' address and its scene's geometry filled in).
        limits: the planning limits.
        camera_device: a ``pyrealsense2.device`` in hand to open instead of the connected camera of the file's serial
            (the twin's software device).
        activated: called with the cell's clock once the gripper is activated, before the camera opens (the twin
            starts its fault schedule there).

    Raises:
        DeviceFault: a device cannot be opened; those already open are closed again (as on any other error).
    """
    envelope = envelope_for(config)
    opened: list[Any] = []
    try:
        a = config.arm
        arm = URArm.connect(a.host, envelope, a.payload_mass, a.payload_cog, lookahead_time=a.lookahead_time, gain=a.gain)
        opened.append(arm)
        g = config.gripper
        gripper = Robotiq2F140(URCapConnection(g.host or a.host, g.port, g.timeout), calibration=g.calibration)
        opened.append(gripper)
        gripper.activate()
        clock = WallClock()
        if activated is not None:
            activated(clock)
        camera = RealSenseD435.open(config.camera.settings, arm, config.camera.T_tool0_cam, clock, device=camera_device)
    except BaseException:
        for device in reversed(opened):
            device.close()
        raise
    return assemble_cell(config, arm, gripper, camera, clock, limits)


def assemble_cell(config: CellConfig, arm: URArm, gripper: Robotiq2F140, camera: RealSenseD435, clock: Any,
                  limits: MotionLimits) -> RealCell:
    """The cell around opened devices: the file's joints, bins and obstacles, the arm's kinematics, the planning limits."""
    kinematics = arm.envelope.kinematics
    T_tcp_cam = invert(kinematics.T_tool0_tcp) @ config.camera.T_tool0_cam
    eye, target = view_from_joints(kinematics, config.observe, T_tcp_cam)  # checked when the file is read
    return RealCell(arm=arm, gripper=gripper, camera=camera, clock=clock, bins=config.bins, home=config.home.copy(),
                    obstacles=list(config.obstacles), observe_joints=config.observe.copy(), kinematics=kinematics,
                    observe_view=ObservationView(eye, target), T_tcp_cam=T_tcp_cam, limits=limits, config=config)
