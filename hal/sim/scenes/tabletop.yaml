# The thesis' first cell: objects on a table in front of the UR5, one bin per class.
name: tabletop
description: Objects at random, without overlap, on a table in reach; six bins at known positions, one per class.
furniture:
  - {name: table, box: [1.5, 1.3, 0.04], at: [0.25, 0.0, -0.02], rgba: [0.55, 0.42, 0.3, 1.0]}
bins:
  - {class: bar_clamp, at: [0.20, -0.42]}
  - {class: gear_box, at: [0.40, -0.42]}
  - {class: nozzle, at: [0.60, -0.42]}
  - {class: part_1, at: [0.20, 0.42]}
  - {class: part_3, at: [0.40, 0.42]}
  - {class: vase, at: [0.60, 0.42]}
bin_size: [0.17, 0.17, 0.06]
placement:
  lo: [0.38, -0.22]
  hi: [0.66, 0.22]
  z: 0.0
  min_separation: 0.13
  count: 4
observe:
  eye: [0.52, 0.0, 0.58]
  target: [0.52, 0.0, 0.0]
light: 1.0
success: bin
