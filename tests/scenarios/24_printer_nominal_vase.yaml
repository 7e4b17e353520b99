name: printer_nominal_vase
description: "the vase on the printer's bed, nothing injected: taken out through the open front with a 6-DoF grasp, dropped in the bin"
tree: ../../trees/pick_printer.yaml
scene: printer
seed: 0
target: vase
faults: []
expect:
  status: SUCCESS
  outcome: success
