# VGN's packed scene (Breyer et al., CoRL 2020) in the tabletop cell: objects standing upright, close together, not touching.
name: packed
description: Five objects standing close together in a 0.39 m workspace on the table, six bins at known positions, one per class.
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
  kind: packed
  count: 5
  attempts: 40                  # VGN tries 12 times; its objects are scaled down to 0.7-0.9, ours are not
  lo: [0.325, -0.195]           # the workspace: VGN's 0.30 m square scaled by the 2F-140's finger depth (x 1.3), 0.39 m
  hi: [0.715, 0.195]
  # the other defaults, VGN's scaled: the objects stand over its middle 0.18 m
  z: 0.0
observe:                        # higher than the tabletop's and looking back, so that the fingers hide none of the workspace
  eye: [0.52, 0.0, 0.8]
  target: [0.425, 0.0, 0.0]
light: 1.0
success: bin
