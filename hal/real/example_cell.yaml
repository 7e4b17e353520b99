# A real cell: a UR5 (CB3), a Robotiq 2F-140 on its URCap, a RealSense D435 on the wrist.
# Copy this file, set the addresses, the serial number and the calibrated mount, and measure the rest in your cell.
# Lengths in metres, angles in radians, poses in the arm's base frame (the controller's "Base" feature).
# Read by hal/real/cell.py (load_cell_config); the procedure is docs/hardware.md.
name: lab-ur5
arm:
  backend: ur_rtde
  host: 192.168.1.10          # the controller's address (Settings > System > Network on the pendant)
  payload:                    # the 2F-140, the D435 and their mount
    mass: 1.15                # kg
    cog: [0.0, 0.0, 0.07]     # centre of gravity in the flange frame, m
  lookahead_time: 0.1         # servoJ: s, 0.03 to 0.2
  gain: 300                   # servoJ: 100 to 2000
gripper:
  backend: robotiq_urcap      # the URCap's socket on the controller (port 63352)
  # host: 192.168.1.10        # default: the arm's
  timeout: 1.0                # s per reply
  open_position: 0            # register values at the ends of the stroke (the URCap's auto-calibration)
  closed_position: 255
camera:
  backend: realsense
  serial: "000000000000"      # rs-enumerate-devices -s
  width: 640
  height: 480
  fps: 30
  filters:                    # librealsense post-processing of depth (optional)
    spatial: {magnitude: 2, smooth_alpha: 0.5, smooth_delta: 20}
    hole_filling: {mode: 1}
  mount:                      # T_tool0_cam: the colour optical frame in the flange frame.
    xyz: [0.0, 0.12, -0.03]   # the design's nominal mount; replace by `bt-grasp calibrate solve`'s result
    rpy: [-0.2443, 0.0, 3.1416]
speed_scaling: 0.25           # fraction of the UR5's joint speeds; `bt-grasp run --speed` overrides it
workspace:                    # the box the TCP must stay in (the safety envelope)
  lo: [-0.2, -0.7, 0.02]
  hi: [0.9, 0.7, 0.8]
home: [3.1416, -1.5708, 1.5708, -1.5708, -1.5708, 0.0]
observe: [2.8586, -1.8111, 1.6116, -1.6063, -1.5032, 2.8666]   # the camera over the table
bins:                         # drop points above the bins: {class: C}, {classes: [C, D]} or {class: any} (every class no bin names;
  - {class: any, at: [0.4, 0.42, 0.18]}   # several may be given, the first is used); {name: N} to name one (default: its class)
obstacles:                    # boxes the arm must not touch (centre, extents, roll-pitch-yaw)
  - {name: table, size: [1.5, 1.3, 0.04], at: [0.25, 0.0, -0.02]}
