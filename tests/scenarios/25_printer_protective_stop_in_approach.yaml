name: printer_protective_stop_in_approach
description: "a protective stop half-way into the printer: the run stops there, inside the printer, and says so"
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
