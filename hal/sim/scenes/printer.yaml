# The thesis' second cell: a desktop FDM printer with its open side towards the robot.
# A top-down grasp hits the frame or the gantry; grasps must come in through the open side.
name: printer
description: The enclosure of a desktop FDM printer (frame, side and back walls, top, gantry, bed) on a table, open towards the robot, with objects on its bed.
furniture:
  - {name: table, box: [1.5, 1.3, 0.04], at: [0.25, 0.0, -0.02], rgba: [0.55, 0.42, 0.3, 1.0]}
  - {name: printer/base, box: [0.42, 0.44, 0.06], at: [0.760, 0.0, 0.03], rgba: [0.2, 0.2, 0.22, 1.0]}
  - {name: printer/bed, box: [0.30, 0.30, 0.008], at: [0.740, 0.0, 0.094], rgba: [0.1, 0.1, 0.1, 1.0]}
  - {name: printer/bed_support, box: [0.04, 0.04, 0.03], at: [0.740, 0.0, 0.075], rgba: [0.3, 0.3, 0.3, 1.0]}
  - {name: printer/left_wall, box: [0.42, 0.01, 0.46], at: [0.760, -0.215, 0.29], rgba: [0.8, 0.8, 0.82, 1.0]}
  - {name: printer/right_wall, box: [0.42, 0.01, 0.46], at: [0.760, 0.215, 0.29], rgba: [0.8, 0.8, 0.82, 1.0]}
  - {name: printer/back_wall, box: [0.01, 0.44, 0.46], at: [0.965, 0.0, 0.29], rgba: [0.8, 0.8, 0.82, 1.0]}
  - {name: printer/top, box: [0.42, 0.44, 0.02], at: [0.760, 0.0, 0.53], rgba: [0.2, 0.2, 0.22, 1.0]}
  - {name: printer/front_post_left, box: [0.02, 0.02, 0.46], at: [0.560, -0.2, 0.29], rgba: [0.2, 0.2, 0.22, 1.0]}
  - {name: printer/front_post_right, box: [0.02, 0.02, 0.46], at: [0.560, 0.2, 0.29], rgba: [0.2, 0.2, 0.22, 1.0]}
  - {name: printer/gantry, box: [0.04, 0.42, 0.03], at: [0.760, 0.0, 0.34], rgba: [0.25, 0.25, 0.27, 1.0]}
  - {name: printer/print_head, box: [0.06, 0.05, 0.07], at: [0.760, 0.1, 0.32], rgba: [0.7, 0.2, 0.2, 1.0]}
bins:
  - {class: any, at: [0.30, -0.42]}
bin_size: [0.22, 0.22, 0.06]
placement:
  lo: [0.68, -0.08]
  hi: [0.80, 0.08]
  z: 0.098
  min_separation: 0.12
  count: 1
observe:
  eye: [0.40, 0.0, 0.36]
  target: [0.74, 0.0, 0.12]
light: 0.9
success: removed
interior: {lo: [0.55, -0.21, 0.06], hi: [0.96, 0.21, 0.52]}
