name: printer_protective_stop_in_approach
description: "a protective stop half-way into the printer: the watch beside the attempt ends it in the same tick, so nothing is even tried after it (no back-out), and the run ends protective_stop at the approach"
tree: ../../trees/pick_printer.yaml
scene: printer
seed: 1
target: nozzle
faults:
  - {device: arm, kind: protective_stop, motion: 3, progress: 0.5}
expect:
  status: FAILURE
  error: protective_stop
  node: ApproachGrasp
  reaction_ticks: 0
  starts: {ApproachGrasp: {min: 1, max: 1}, back_out: {max: 0}}
