# The tabletop cell with the vase standing on the gear box: a covered target, for tests/scenarios/27_covered_target.yaml.
name: covered_gear_box
description: The tabletop, its objects at random, the vase then stood on the gear box, 2 cm off its centre.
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
stack:
  - {object: vase, lies_on: gear_box, offset: [0.02, 0.0]}
