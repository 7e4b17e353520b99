# A twin cell: the real backends (ur_rtde, the URCap socket, pyrealsense2) pointed at emulators backed by one simulated
# cell stepping in real time (hal/emulated/twin.py, docs/emulator.md).
#   bt-grasp run trees/pick_tabletop.yaml --cell hal/real/twin_cell.yaml --target vase
# Read by hal/real/cell.py (load_cell_config). The geometry (workspace, home, observe, bins, obstacles) is the simulated
# scene's, and the emulators choose a free loopback address, so neither is given here.
name: twin-tabletop
twin:
  scene: tabletop             # a packaged scene (tabletop, printer, pile, packed) or a scene file relative to this file
  seed: 0                     # the scene's placement and the sensor noise
  speed: 1.0                  # simulated seconds per wall second
arm:
  backend: ur_rtde
  lookahead_time: 0.1         # servoJ: s, 0.03 to 0.2
  gain: 300                   # servoJ: 100 to 2000
gripper:
  backend: robotiq_urcap
  timeout: 1.0                # s per reply
camera:
  backend: realsense
  serial: "000000000001"      # the emulated device's
  width: 640
  height: 480
  fps: 30                     # at most; the emulator streams as fast as its renderer manages below that
  timeout: 2.0                 # s per frameset: the twin renders at about 5-7 FPS on shared cores (a real D435: 30)
speed_scaling: 1.0            # the simulated cell's: a twin run moves as a simulated run does
