name: protective_stop_in_transport
description: "a protective stop on the way to the bin: no further motion"
tree: ../../trees/pick_tabletop.yaml
scene: tabletop
seed: 3
target: nozzle
faults:
  - {device: arm, kind: protective_stop, motion: 5, progress: 0.3}
expect:
  status: FAILURE
  error: protective_stop
  node: to_bin
  starts: {to_bin: {max: 1}}
