name: printer_protective_stop_in_approach
description: "a protective stop half-way into the printer: nothing moves after it (the tree's back-out is refused), and the run ends protective_stop"
tree: ../../trees/pick_printer.yaml
scene: printer
seed: 1
target: nozzle
faults:
  - {device: arm, kind: protective_stop, motion: 3, progress: 0.5}
expect:
  status: FAILURE
  error: protective_stop
  node: back_out
  starts: {ApproachGrasp: {min: 1, max: 1}, back_out: {min: 1, max: 1}}
